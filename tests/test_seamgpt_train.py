"""SeamGPT training and the seamgpt seam provider: a tiny curated folder written here, test objects
excluded, exact resume, the CLI, charts that are disks, clear errors for bad checkpoints."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from artuv_bench.geometry.mesh import Mesh
from artuv_bench.methods import MethodError
from artuv_bench.geometry.charts import split_charts
from artuv_bench.models.checkpoint import CheckpointError, save_checkpoint
from artuv_bench.models.seamgpt.model import SeamGPT, SeamGPTConfig

TINY = dict(d_model=32, n_heads=4, blocks=(1, (1, 1, 1), 1), max_len=64, n_vertex_points=16, n_edge_points=16,
            enc_dim=16, enc_heads=2, enc_latents=4, enc_layers=1, n_fourier=2)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


# ------------------------------------------------------------------------------- a tiny curated folder

def box(sx=1.0, sy=1.0, sz=1.0):
    """A closed box, each side its own UV island (seams on all 12 edges)."""
    V = np.array([[x * sx, y * sy, z * sz] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F, FUV, UV = [], [], []
    for q in quads:
        o = len(UV)
        UV += [[0, 0], [1, 0], [1, 1], [0, 1]]
        F += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        FUV += [[o, o + 1, o + 2], [o, o + 2, o + 3]]
    return V, np.array(F), np.array(UV, float), np.array(FUV)


def tube(n=8, rings=3, h=1.0):
    """An open cylinder unwrapped with one vertical seam (its UV duplicates the first column)."""
    V = np.array([[math.cos(2 * math.pi * i / n), r * h / (rings - 1), math.sin(2 * math.pi * i / n)]
                  for r in range(rings) for i in range(n)])
    UV = np.array([[i / n, r / (rings - 1)] for r in range(rings) for i in range(n + 1)])
    F, FUV = [], []
    for r in range(rings - 1):
        for i in range(n):
            a, b, c, d = r * n + i, r * n + (i + 1) % n, (r + 1) * n + i, (r + 1) * n + (i + 1) % n
            ua, ub, uc, ud = r * (n + 1) + i, r * (n + 1) + i + 1, (r + 1) * (n + 1) + i, (r + 1) * (n + 1) + i + 1
            F += [[a, b, d], [a, d, c]]
            FUV += [[ua, ub, ud], [ua, ud, uc]]
    return V, np.array(F), UV, np.array(FUV)


def grid(n=4):
    """A flat square, one island (no seams)."""
    V = np.array([[i / (n - 1), 0.2 * (i / (n - 1)) ** 2, j / (n - 1)] for j in range(n) for i in range(n)])
    F = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = j * n + i, j * n + i + 1, (j + 1) * n + i, (j + 1) * n + i + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F), V[:, [0, 2]].copy(), np.array(F)


def write_obj(path, V, F, UV, FUV) -> None:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V] + [f"vt {u:.9g} {v:.9g}" for u, v in UV]
    lines += ["f " + " ".join(f"{a + 1}/{t + 1}" for a, t in zip(f, ft)) for f, ft in zip(F, FUV)]
    path.write_text("\n".join(lines) + "\n")


def sha256(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def corpus(root):
    """Five meshes with artist UVs and an ingest table; returns (curated folder, sha256 by name)."""
    meshes = {"box": box(), "slab": box(1.0, 0.3, 2.0), "tube": tube(), "tall_tube": tube(10, 4, 3.0),
              "grid": grid()}
    files = root / "files"
    files.mkdir(parents=True)
    rows, shas = [], {}
    for name, m in meshes.items():
        p = files / f"{name}.obj"
        write_obj(p, *m)
        shas[name] = sha256(p)
        rows.append({"object_id": f"files/{name}.obj", "path": str(p), "sha256": shas[name], "status": "ok"})
    rows.append({"object_id": "files/missing.obj", "path": str(files / "missing.obj"), "sha256": "0" * 64,
                 "status": "error"})
    cur = root / "curated"
    (cur / "ingest").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), cur / "ingest" / "part-0.parquet")
    return cur, shas


@pytest.fixture
def tiny_corpus(tmp_path, monkeypatch):
    import artuv_bench.evaluation.benchmarks as B

    cur, shas = corpus(tmp_path)
    monkeypatch.setattr(B, "artuv_test_objects", lambda n=100: {shas["tall_tube"]})  # "tall_tube" is a test object
    return cur, shas


def _train(cur, out, steps, **kw):
    from artuv_bench.models.seamgpt.train import TrainConfig, train

    cfg = dict(data=str(cur), out=str(out), steps=steps, batch_size=2, warmup=2, ckpt_every=2, val_every=3,
               val_fraction=0.3, seed=3, progress=False, threads=1, model_overrides=TINY)
    return train(TrainConfig(**{**cfg, **kw}))


# ------------------------------------------------------------------------------------------- training

def test_training_excludes_test_objects_and_truncates(tiny_corpus, tmp_path):
    from artuv_bench.models.seamgpt.data import TestObjectLeak, load_objects
    from artuv_bench.models.seamgpt.weights import model_from_checkpoint

    cur, shas = tiny_corpus
    objects, stats = load_objects(cur)
    assert sorted(o.object_id for o in objects) == sorted(f"files/{n}.obj" for n in ("box", "slab", "tube", "grid"))
    assert stats["excluded_test_objects"] == 1 and shas["tall_tube"] not in {o.sha256 for o in objects}
    assert issubclass(TestObjectLeak, AssertionError)
    by_id = {o.object_id: o for o in objects}
    assert len(by_id["files/box.obj"].seams) == 12 and len(by_id["files/grid.obj"].seams) == 0
    assert by_id["files/box.obj"].n_tokens == 2 + 6 * 12

    summary = _train(cur, tmp_path / "run", 4)
    assert summary["steps_done"] == 4
    d = summary["data"]
    assert d["objects"] == 4 and d["excluded_test_objects"] == 1 and d["n_train_objects"] + d["n_val_objects"] == 4
    assert d["objects_truncated"] >= 2                       # both boxes: 74 tokens > max_len 64
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["long_sequences"].startswith("truncated") and run["augmentation"]["rotation"] == "up"
    import pandas as pd
    log = pd.read_csv(tmp_path / "run" / "log.csv")
    assert list(log.columns[:4]) == ["step", "epoch", "loss", "token_acc"] and list(log["step"]) == [1, 2, 3, 4]
    assert ((log["token_acc"] >= 0) & (log["token_acc"] <= 1)).all() and (log["loss"] > 0).all()
    assert (tmp_path / "run" / "loss_curves.png").stat().st_size > 1000
    net, state = model_from_checkpoint(tmp_path / "run" / "model.pt")
    assert state["format"] == "artuv-bench/seamgpt-model" and "optimizer" not in state
    assert net.cfg == dataclasses.replace(SeamGPTConfig.small(), **TINY)


def test_augmented_examples_are_deterministic_and_consistent(tiny_corpus):
    from artuv_bench.models.seamgpt.tokens import EOS, SOS, detokenize, tokenize
    from artuv_bench.models.seamgpt.data import augment, example, load_objects
    from artuv_bench.models.seamgpt.train import TrainConfig
    from artuv_bench.models.seamgpt.weights import model_config

    cur, _ = tiny_corpus
    box_ = next(o for o in load_objects(cur)[0] if o.object_id == "files/box.obj")
    cfg = TrainConfig(data="", out="")
    mcfg = model_config("small", TINY)
    a = example(box_, np.random.default_rng([0, 5, 1]), cfg, mcfg)
    b = example(box_, np.random.default_rng([0, 5, 1]), cfg, mcfg)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2]
    assert a[0][0] == SOS and EOS not in a[0] and len(a[0]) <= 64 and (len(a[0]) - 1) % 6 == 0
    assert a[1].shape == (32, 7)
    # the augmented tokens decode back to exactly the artist seams on the augmented mesh
    W, F, seams = augment(box_, np.random.default_rng(7), cfg)
    assert np.abs(W).max() <= 0.5 + 1e-12
    got = detokenize(tokenize(W, seams), W, F, repair=False)
    assert {tuple(p) for p in np.sort(got, 1)} == {tuple(p) for p in np.sort(seams, 1)}
    # no augmentation: the object's own tokens
    plain = TrainConfig(data="", out="", rotation="none", scale=(1.0, 1.0), jitter=0.0)
    W0, _, s0 = augment(box_, np.random.default_rng(7), plain)
    assert np.array_equal(tokenize(W0, s0), tokenize(box_.W, box_.seams))


def test_training_resumes_to_the_same_state(tiny_corpus, tmp_path, monkeypatch):
    import artuv_bench.models.seamgpt.train as T
    from artuv_bench.models.seamgpt.weights import model_from_checkpoint

    cur, _ = tiny_corpus
    _train(cur, tmp_path / "straight", 6)
    real_lr = T._lr

    def interrupt_at_step_5(step, cfg):                 # a kill after the step-4 checkpoint
        if step == 4:
            raise KeyboardInterrupt
        return real_lr(step, cfg)
    monkeypatch.setattr(T, "_lr", interrupt_at_step_5)
    with pytest.raises(KeyboardInterrupt):
        _train(cur, tmp_path / "resumed", 6)
    monkeypatch.setattr(T, "_lr", real_lr)
    summary = _train(cur, tmp_path / "resumed", 6)      # picks up last.pt at step 4
    assert summary["steps_done"] == 6
    a, _ = model_from_checkpoint(tmp_path / "straight" / "model.pt")
    b, _ = model_from_checkpoint(tmp_path / "resumed" / "model.pt")
    for (n, p), (_, q) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(p, q), n
    import pandas as pd
    la, lb = pd.read_csv(tmp_path / "straight" / "log.csv"), pd.read_csv(tmp_path / "resumed" / "log.csv")
    assert list(lb["step"]) == [1, 2, 3, 4, 5, 6]
    assert np.array_equal(la["loss"], lb["loss"]) and np.array_equal(la["token_acc"], lb["token_acc"])
    va, vb = pd.read_csv(tmp_path / "straight" / "val.csv"), pd.read_csv(tmp_path / "resumed" / "val.csv")
    assert list(va["step"]) == list(vb["step"]) and np.array_equal(va["loss"], vb["loss"])
    # another model config in the same folder is refused
    with pytest.raises(ValueError, match="other data or another model config"):
        _train(cur, tmp_path / "resumed", 8, model_overrides={**TINY, "d_model": 64})


def test_cli_trains_seamgpt(tiny_corpus, tmp_path, capsys):
    from artuv_bench.cli import main

    cur, _ = tiny_corpus
    out = tmp_path / "cli"
    assert main(["train", "seamgpt", "--data", str(cur), "--out", str(out), "--steps", "1", "--batch-size", "2",
                 "--threads", "1", "--quiet"]) == 0
    assert "seamgpt small: 1 steps" in capsys.readouterr().out
    run = json.loads((out / "run.json").read_text())
    assert run["lr"] == 1e-3 and run["train"]["grad_clip"] == 0.5 and (out / "model.pt").is_file()


# ------------------------------------------------------------------------------------------- provider

def tiny_checkpoint(path, seed=0, **kw):
    from artuv_bench.models.seamgpt.weights import FORMAT

    torch.manual_seed(seed)
    cfg = dataclasses.replace(SeamGPTConfig.small(), **{**TINY, **kw})
    save_checkpoint(path, {"format": FORMAT, "version": 1, "config": cfg.to_dict(),
                           "model": SeamGPT(cfg).state_dict(), "step": 0, "model_name": "tiny"})
    return path


def closed_sphere(n=6):
    """A UV sphere (closed, genus 0): without seams its one chart is not a disk."""
    V = [[0, -1, 0]] + [[math.sin(math.pi * r / n) * math.cos(2 * math.pi * i / n), -math.cos(math.pi * r / n),
                         math.sin(math.pi * r / n) * math.sin(2 * math.pi * i / n)]
                        for r in range(1, n) for i in range(n)] + [[0, 1, 0]]
    top = len(V) - 1
    F = [[0, 1 + (i + 1) % n, 1 + i] for i in range(n)]
    for r in range(n - 2):
        for i in range(n):
            a, b = 1 + r * n + i, 1 + r * n + (i + 1) % n
            F += [[a, b, b + n], [a, b + n, a + n]]
    F += [[top, 1 + (n - 2) * n + i, 1 + (n - 2) * n + (i + 1) % n] for i in range(n)]
    return Mesh(np.array(V, float), np.array(F))


@pytest.mark.parametrize("decoding", [{"temperature": 0.0}, {"temperature": 1.0, "top_k": None, "seed": 2}])
def test_provider_charts_are_disks(tmp_path, decoding):
    from artuv_bench.geometry.cutgraph import repair_cuts
    from artuv_bench.models.seamgpt.provider import SeamGPTProvider
    from artuv_bench.evaluation.seam_providers import SeamProvider, seams_of

    p = SeamGPTProvider(weights=tiny_checkpoint(tmp_path / "tiny.pt"), max_len=32, **decoding)
    assert isinstance(p, SeamProvider) and p.info.name == "seamgpt" and p.info.repaired
    assert ("greedy" in p.info.version) == (decoding["temperature"] == 0) and "L32" in p.info.version
    for mesh in (closed_sphere(), Mesh(*tube()[:2]), Mesh(*box(1, 2, 3)[:2])):
        raw = p.seams(mesh)                                  # what the model wrote
        st = p.last_stats
        assert raw.dtype == np.int64 and raw.ndim == 2 and raw.shape[1] == 2 and st["seams_decoded"] == len(raw)
        assert 2 <= st["tokens"] <= 32 and st["seconds"] >= st["seconds_generate"] >= 0
        seams = seams_of(p, mesh)                            # what the worker uses: repaired once
        assert np.array_equal(seams, repair_cuts(mesh.V, mesh.F, raw))
        assert seams.dtype == np.int64 and seams.ndim == 2 and seams.shape[1] == 2
        assert all(c.is_disk for c in split_charts(mesh, seams))
        assert np.array_equal(repair_cuts(mesh.V, mesh.F, seams), seams)   # a second repair would add nothing
    assert np.array_equal(seams_of(p, mesh), seams)          # fixed condition seed: the same seams every call
    assert len(p.stats) == 7                                 # one per call: 3 meshes x 2, then 1


def test_provider_without_seams_still_makes_disks(tmp_path, monkeypatch):
    """A model that writes EOS at once: the repair alone cuts the closed sphere open."""
    from artuv_bench.models.seamgpt.provider import SeamGPTProvider
    from artuv_bench.evaluation.seam_providers import seams_of

    p = SeamGPTProvider(weights=tiny_checkpoint(tmp_path / "tiny.pt"))
    monkeypatch.setattr(p, "tokens", lambda mesh: np.array([1024, 1025]))
    mesh = closed_sphere()
    assert len(p.seams(mesh)) == 0
    seams = seams_of(p, mesh)
    assert p.last_stats["seams_decoded"] == 0 and len(seams) >= 2
    assert all(c.is_disk for c in split_charts(mesh, seams))


def test_bad_checkpoints_give_clear_errors(tmp_path, monkeypatch):
    from artuv_bench.models.seamgpt import provider as P
    from artuv_bench.models.seamgpt.weights import model_from_checkpoint
    from artuv_bench.evaluation.seam_providers import get_provider

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError):
        model_from_checkpoint(garbage)
    with pytest.raises(CheckpointError):
        P.SeamGPTProvider(weights=garbage)
    with pytest.raises(CheckpointError, match="not found"):
        model_from_checkpoint(tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    save_checkpoint(other, {"format": "artuv-bench/artuv-model", "config": {}, "model": {}})
    with pytest.raises(CheckpointError, match="not a SeamGPT checkpoint"):
        model_from_checkpoint(other)
    wrong = tiny_checkpoint(tmp_path / "wrong.pt")
    from artuv_bench.models.checkpoint import load_checkpoint
    state = load_checkpoint(wrong)
    state["config"] = {**state["config"], "d_model": 64}
    save_checkpoint(wrong, state)
    with pytest.raises(CheckpointError, match="do not fit"):
        model_from_checkpoint(wrong)
    bad_cfg = tmp_path / "bad_cfg.pt"
    save_checkpoint(bad_cfg, {**state, "config": {**state["config"], "no_such_field": 1}})
    with pytest.raises(CheckpointError, match="config is not valid"):
        model_from_checkpoint(bad_cfg)
    # no checkpoint at all: the registry says the provider is unavailable
    monkeypatch.setattr(P, "default_weights", lambda: tmp_path / "nowhere" / "seamgpt-small.pt")
    with pytest.raises(MethodError, match="provider_unavailable"):
        get_provider("seamgpt")
    with pytest.raises(MethodError, match="provider_unavailable"):
        get_provider("seamgpt", weights=str(tmp_path / "missing.pt"))
