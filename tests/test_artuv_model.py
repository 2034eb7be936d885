"""The ArtUV network: features, Horn alignment, each loss on hand-computable cases, shapes and
gradients for both configs, overfitting one island, exact resume, safe checkpoints, the method."""
import math
import pickle

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from artuv_bench.models.artuv import data as D
from artuv_bench.models.artuv import losses as L
from artuv_bench.models.artuv.features import aligned_target, canonical_uv, face_frames, island_features
from artuv_bench.models.artuv.model import ArtUVConfig, ArtUVNet
from artuv_bench.models.checkpoint import CheckpointError, save_checkpoint

TINY = dict(branch_dims={"uv0": 8, "pos": 8, "normal": 4, "curv": 4, "deg": 4}, sage_layers=2, width=32,
            enc_layers=1, heads=2, dec_layers=1, raster_resolution=16)


def grid(n=5, bend=0.0):
    """An n x n vertex grid on z = bend * x^2, with its flat layout as the UV."""
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.column_stack([xs.ravel(), ys.ravel(), bend * xs.ravel() ** 2])
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F), V[:, :2].copy()


def rot(theta):
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def tiny_cfg():
    return ArtUVConfig.from_dict({**ArtUVConfig.small().as_dict(), **TINY})


# ---------- features and alignment ----------

def test_canonical_uv_is_ccw_centred_area_one_and_invertible():
    V, F, uv = grid()
    uv = uv * [-3.0, 3.0] + 7.0                          # mirrored (clockwise), area 9
    c, centre, scale, mirrored = canonical_uv(uv, F)
    assert mirrored and scale == pytest.approx(3.0)
    assert np.allclose(c.mean(axis=0), 0) and L.signed_areas(torch.tensor(c), torch.tensor(F)).sum() == \
        pytest.approx(1.0)
    from artuv_bench.models.artuv.features import uncanonical_uv
    assert np.allclose(uncanonical_uv(c, centre, scale, mirrored), uv)


def test_aligned_target_undoes_a_rotation_and_a_mirror():
    V, F, uv = grid()
    q = uv @ rot(0.3).T
    # the artist UV is the same layout rotated by 1.1 rad, scaled and shifted: aligned into q's frame it is q
    p = uv @ rot(1.4).T * 5 + [2, -1]
    qc, *_ = canonical_uv(q, F)
    assert np.allclose(aligned_target(q, p, F), qc, atol=1e-9)
    # a mirrored artist island is matched by mirroring it back first
    assert np.allclose(aligned_target(q, p * [-1, 1], F), qc, atol=1e-9)
    # a genuinely different layout is not matched
    assert not np.allclose(aligned_target(q, p * [2, 1], F), qc, atol=1e-3)


def test_features_shapes_and_values():
    V, F, uv = grid(4)
    f = island_features(V * 10, F, uv)
    n, m = len(V), len(F)
    assert f.uv0.shape == (n, 2) and f.pos.shape == (n, 3) and f.normal.shape == (n, 3)
    assert f.curv.shape == (n, 2) and f.deg.shape == (n, 1) and f.face_minv.shape == (m, 4)
    assert f.face_area.sum() == pytest.approx(1.0, rel=1e-5)           # area-1 surface
    # flat grid: no curvature inside; interior valence 6
    interior = 5
    assert abs(f.curv[interior, 0]) < 1e-5 and abs(f.curv[interior, 1]) < 1e-5
    assert f.deg[interior, 0] == pytest.approx(1.0)
    E = f.edge_index
    assert E.shape == (2, 2 * (3 * 3 * 3 + 3 + 3))        # 33 edges of a 4x4 grid, both directions


# ---------- losses ----------

def test_recon_l1():
    t = torch.zeros(4, 2)
    assert float(L.recon_l1(t + 0.1, t)) == pytest.approx(0.1)
    assert float(L.recon_l1(t + torch.tensor([0.3, -0.1]), t)) == pytest.approx(0.2)


def test_distortion_zero_for_isometry_and_known_for_stretch():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    minv, area = face_frames(V, F)
    args = (torch.tensor(F), torch.tensor(minv), torch.tensor(area))
    iso = torch.tensor(V[:, :2] @ rot(0.7).T)
    assert float(L.distortion(iso, *args)) == pytest.approx(0.0, abs=1e-5)
    stretched = torch.tensor(V[:, :2] * [2.0, 1.0])         # s1 = 2, s2 = 1 on every face
    assert float(L.distortion(stretched, *args)) == pytest.approx(1.0, abs=1e-5)
    # area weighting: stretch only the first face's own vertex 0 region? use a uniform scale: s1 = s2
    assert float(L.distortion(torch.tensor(V[:, :2] * 3.0), *args)) == pytest.approx(0.0, abs=1e-5)


def test_flip_count_and_overlap_surrogate():
    uv = torch.tensor([[0, 0], [1, 0], [0, 1], [1, 1.0]])
    F = torch.tensor([[0, 1, 2], [1, 2, 3]])                # second face is clockwise: flipped, same area
    assert int(L.flip_count(uv, F)) == 1
    assert float(L.overlap_surrogate(uv, F)) == pytest.approx(1.0)
    good = torch.tensor([[0, 1, 2], [1, 3, 2]])
    assert int(L.flip_count(uv, good)) == 0 and float(L.overlap_surrogate(uv, good)) == 0.0


def test_soft_silhouette_covers_the_square_and_has_gradients():
    uv = torch.tensor([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]], requires_grad=True)
    F = torch.tensor([[0, 1, 2], [1, 3, 2]])
    img = L.soft_silhouette(uv, F, torch.zeros(2), torch.tensor(1.0), resolution=32, sigma_px=0.3)
    assert img.shape == (32, 32)
    assert float(img[10, 10]) > 0.99 and float(img[2, 2]) < 0.01   # away from the inner diagonal edge
    assert float(img.sum()) == pytest.approx(0.25 * 32 * 32, rel=0.03)   # the square's area in pixels
    img.sum().backward()
    assert uv.grad is not None and uv.grad.abs().sum() > 0
    # identical layouts: zero loss; disjoint: the two areas (as shares of the frame) both count
    same = L.silhouette(uv.detach(), uv.detach(), F, 32, 0.3)
    assert float(same) == pytest.approx(0.0, abs=1e-9)


def test_batched_losses_equal_per_island_losses():
    islands = [grid(4, bend) for bend in (0.0, 0.3, 0.8)]
    graphs = [D.to_graph(V, Fc, uv @ rot(0.2 * k).T, uv + 0.05 * np.sin(7 * uv))[0]
              for k, (V, Fc, uv) in enumerate(islands)]
    b = D.collate(graphs)
    torch.manual_seed(0)
    pred = b.y + 0.05 * torch.randn_like(b.y)
    cfg = tiny_cfg()
    got = L.batch_losses(pred, b, cfg)
    ref = {k: [] for k in L.TERMS}
    for g in range(3):
        v0, v1, f0, f1 = int(b.ptr[g]), int(b.ptr[g + 1]), int(b.face_ptr[g]), int(b.face_ptr[g + 1])
        P, Y, Fl = pred[v0:v1], b.y[v0:v1], b.face.t()[f0:f1] - v0
        ref["recon"].append(L.recon_l1(P, Y))
        ref["silhouette"].append(L.silhouette(P, Y, Fl, cfg.raster_resolution, cfg.raster_sigma_px))
        ref["distortion"].append(L.distortion(P, Fl, b.face_minv[f0:f1], b.face_area[f0:f1]))
        ref["overlap"].append(L.overlap_surrogate(P, Fl))
    for k in L.TERMS:
        assert float(got[k]) == pytest.approx(float(torch.stack(ref[k]).mean()), rel=1e-4, abs=1e-7)


# ---------- model ----------

@pytest.mark.parametrize("name", ["small", "paper"])
def test_shapes_and_gradients_flow(name):
    torch.manual_seed(0)
    cfg = ArtUVConfig.named(name)
    net = ArtUVNet(cfg)
    islands = [grid(4), grid(5, 0.5), grid(3)]
    b = D.collate([D.to_graph(V, F, uv, uv * 1.1)[0] for V, F, uv in islands])
    pred = net(b)
    assert pred.shape == (b.num_nodes, 2) and torch.isfinite(pred).all()
    out = L.batch_losses(pred, b, cfg)
    out["total"].backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()
            or p.grad.abs().sum() == 0]
    assert dead == []
    if name == "paper":
        assert cfg.width == 512 and cfg.enc_layers == 8 and cfg.heads == 8 and cfg.sage_layers == 5
        assert cfg.branch_dims == {"uv0": 128, "pos": 62, "normal": 32, "curv": 32, "deg": 32}


def test_prediction_does_not_depend_on_batch_composition():
    torch.manual_seed(0)
    net = ArtUVNet(tiny_cfg()).eval()
    a, b = D.to_graph(*grid(4))[0], D.to_graph(*grid(6, 0.4))[0]
    with torch.no_grad():
        alone = net(D.collate([a]))
        together = net(D.collate([a, b]))[:a.num_nodes]
    assert torch.allclose(alone, together, atol=1e-5)


def test_overfitting_one_island_drives_reconstruction_near_zero():
    torch.manual_seed(0)
    V, F, uv = grid(5, 0.6)
    target = uv @ rot(0.1).T + 0.08 * np.sin(5 * uv[:, ::-1])     # an "artist" adjustment of the layout
    g = D.to_graph(V, F, uv, target)[0]
    b = D.collate([g])
    cfg = tiny_cfg()
    net = ArtUVNet(cfg)
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=0.0)
    first = float(L.batch_losses(net(b), b, cfg)["recon"])
    for _ in range(250):
        out = L.batch_losses(net(b), b, cfg)
        opt.zero_grad()
        out["total"].backward()
        opt.step()
    last = float(L.batch_losses(net(b), b, cfg)["recon"])
    assert first > 0.03 and last < 0.15 * first


# ---------- data, training, resume ----------

def write_curated(folder, islands, objects):
    """A minimal curated folder (dataset/ and ingest/ tables) like ``artuv-bench curate`` writes."""
    (folder / "dataset").mkdir(parents=True)
    (folder / "ingest").mkdir(parents=True)
    rows = []
    for k, (oid, V, F, uv, q) in enumerate(islands):
        rows.append({"island_id": f"{oid}#p0i{k}", "object_id": oid, "vertices": V.ravel().tolist(),
                     "faces": F.ravel().astype(np.int32).tolist(), "uv": uv.ravel().tolist(),
                     "uv_minstretch": q.ravel().tolist()})
    pq.write_table(pa.Table.from_pylist(rows), folder / "dataset" / "part-0.parquet")
    pq.write_table(pa.Table.from_pylist([{"object_id": o, "sha256": s} for o, s in objects.items()]),
                   folder / "ingest" / "part-0.parquet")


def small_corpus(tmp_path, n_objects=6):
    islands, objects = [], {}
    for k in range(n_objects):
        V, F, uv = grid(4 + k % 3, 0.2 * k)
        oid = f"obj{k}.glb"
        objects[oid] = f"{k:064x}"
        islands.append((oid, V, F, uv + 0.05 * np.cos(4 * uv), uv @ rot(0.3 * k).T))
    write_curated(tmp_path / "cur", islands, objects)
    return tmp_path / "cur", objects


def test_training_excludes_test_objects(tmp_path, monkeypatch):
    cur, objects = small_corpus(tmp_path)
    test_sha = objects["obj2.glb"]
    got = D.load_islands(cur, exclude_sha256={test_sha})
    assert len(got) == 5 and all(i.object_sha256 != test_sha for i in got)
    # the default exclusion is the artuv benchmark's test split, asserted after filtering
    import artuv_bench.evaluation.benchmarks as B
    monkeypatch.setattr(B, "artuv_test_objects", lambda n=100: {test_sha})
    assert len(D.load_islands(cur)) == 5


def _train(cur, out, steps, **kw):
    from artuv_bench.models.artuv.train import TrainConfig, train
    return train(TrainConfig(data=str(cur), out=str(out), steps=steps, batch_size=2, val_fraction=0.3, val_every=2,
                             ckpt_every=2, progress=False, warmup=2, model_overrides=TINY, **{"val_pool": "", **kw}))


def test_training_resumes_to_the_same_state(tmp_path, monkeypatch):
    import artuv_bench.evaluation.benchmarks as B
    monkeypatch.setattr(B, "artuv_test_objects", lambda n=100: set())
    cur, _ = small_corpus(tmp_path)
    _train(cur, tmp_path / "straight", 6)
    import artuv_bench.models.artuv.train as T
    real_lr = T._lr

    def interrupt_at_step_5(step, cfg):              # a kill after the step-4 checkpoint
        if step == 4:
            raise KeyboardInterrupt
        return real_lr(step, cfg)
    monkeypatch.setattr(T, "_lr", interrupt_at_step_5)
    with pytest.raises(KeyboardInterrupt):
        _train(cur, tmp_path / "resumed", 6)
    monkeypatch.setattr(T, "_lr", real_lr)
    summary = _train(cur, tmp_path / "resumed", 6)      # picks up last.pt at step 4
    assert summary["steps_done"] == 6
    from artuv_bench.models.artuv.train import model_from_checkpoint
    a, _ = model_from_checkpoint(tmp_path / "straight" / "model.pt")
    b, _ = model_from_checkpoint(tmp_path / "resumed" / "model.pt")
    for (n, p), (_, q) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(p, q), n
    import pandas as pd
    la, lb = pd.read_csv(tmp_path / "straight" / "log.csv"), pd.read_csv(tmp_path / "resumed" / "log.csv")
    assert list(lb["step"]) == [1, 2, 3, 4, 5, 6]
    assert np.allclose(la["total"], lb["total"])
    assert (tmp_path / "straight" / "loss_curves.png").stat().st_size > 1000


def test_bad_checkpoints_give_clear_errors(tmp_path):
    from artuv_bench.models.artuv.train import model_from_checkpoint

    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError):
        model_from_checkpoint(garbage)
    with pytest.raises(CheckpointError, match="not found"):
        model_from_checkpoint(tmp_path / "missing.pt")
    other = tmp_path / "other.pt"
    save_checkpoint(other, {"format": "something-else", "model": {}})
    with pytest.raises(CheckpointError, match="not an ArtUV checkpoint"):
        model_from_checkpoint(other)
    wrong = tmp_path / "wrong.pt"
    save_checkpoint(wrong, {"format": "artuv-bench/artuv-model", "config": ArtUVConfig.small().as_dict(),
                            "model": ArtUVNet(tiny_cfg()).state_dict()})
    with pytest.raises(CheckpointError, match="do not fit"):
        model_from_checkpoint(wrong)

    sentinel = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import os
            return (os.system, (f"touch {sentinel}",))
    evil = tmp_path / "evil.pt"
    with open(evil, "wb") as fh:
        pickle.dump({"format": "artuv-bench/artuv-model", "x": Evil()}, fh)
    with pytest.raises(CheckpointError):
        model_from_checkpoint(evil)
    assert not sentinel.exists()


# ---------- the method ----------

def _tiny_weights(path):
    torch.manual_seed(0)
    cfg = tiny_cfg()
    save_checkpoint(path, {"format": "artuv-bench/artuv-model", "version": 1, "config": cfg.as_dict(),
                           "model": ArtUVNet(cfg).state_dict()})
    return path


def two_chart_mesh():
    from artuv_bench.geometry.mesh import Mesh
    V, F, uv = grid(5, 0.3)
    seams = np.array([[2, 7], [7, 12], [12, 17], [17, 22]])       # the column x = 0.5 cuts it in two
    return Mesh(V, F, name="grid"), seams


def test_artuv_method_refines_each_chart(tmp_path, monkeypatch):
    from artuv_bench.methods import get_method
    from artuv_bench.models.artuv import method as M
    mesh, seams = two_chart_mesh()
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")))
    out = m.unwrap(mesh, seams)                 # the tiny random network: every chart takes a branch
    assert out.UV.shape[1] == 2 and out.FUV.shape == mesh.F.shape and np.isfinite(out.UV).all()
    assert sum(m.stats[k] for k in ("artuv_refined_charts", "artuv_fallback_charts", "artuv_gated_charts")) == 2.0
    assert m.stats["artuv_small_charts"] == m.stats["artuv_skipped_charts"] == 0.0
    # the branch of every chart is recorded, in split_charts order, and agrees with the counts
    b = m.per_chart["branch"]
    assert len(b) == 2 and all(sum(b == k) == m.stats[f"artuv_{k}_charts"] for k in ("refined", "fallback", "gated"))
    assert list(m.per_chart["vertices"]) == [15, 15]
    # a prediction no more distorted than the initialisation (a similarity of it) is kept
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])
    monkeypatch.setattr(M, "predict_charts", lambda net, charts, **kw: [3 * Q @ turn.T for _, _, Q in charts])
    m.unwrap(mesh, seams)
    assert m.stats["artuv_refined_charts"] == 2.0 and m.stats["artuv_gated_charts"] == 0.0


def test_artuv_gate_refuses_a_prediction_more_distorted_than_its_input(tmp_path, monkeypatch):
    from artuv_bench.methods import get_method
    from artuv_bench.models.artuv import method as M
    mesh, seams = two_chart_mesh()
    monkeypatch.setattr(M, "predict_charts", lambda net, charts, **kw: [Q * [1.0, 1.6] for _, _, Q in charts])
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")))
    out = m.unwrap(mesh, seams)
    assert m.stats["artuv_gated_charts"] == 2.0 and m.stats["artuv_refined_charts"] == 0.0
    from artuv_bench.geometry import signed_areas_2d
    init = get_method("blender-minstretch").unwrap(mesh, seams)    # the same 10-iteration Minimum Stretch
    # the gated charts are the initialisation, moved side by side: every face keeps its UV area
    assert np.allclose(signed_areas_2d(out.UV, out.FUV), signed_areas_2d(init.UV, init.FUV), rtol=1e-6, atol=1e-12)
    # a stretch within a stated tolerance passes
    monkeypatch.setattr(M, "predict_charts", lambda net, charts, **kw: [Q * [1.0, 1.001] for _, _, Q in charts])
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")), gate_tolerance=0.05)
    m.unwrap(mesh, seams)
    assert m.stats["artuv_refined_charts"] == 2.0


def test_artuv_small_charts_keep_their_initialisation_unpredicted(tmp_path, monkeypatch):
    from artuv_bench.methods import get_method
    from artuv_bench.models.artuv import method as M
    mesh, seams = two_chart_mesh()
    seen = []
    monkeypatch.setattr(M, "predict_charts", lambda net, charts, **kw: seen.extend(charts) or [Q for _, _, Q in charts])
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")), min_vertices=10_000)
    m.unwrap(mesh, seams)
    assert seen == [] and m.stats["artuv_small_charts"] == 2.0 and m.stats["artuv_refined_charts"] == 0.0


def test_artuv_method_falls_back_when_the_prediction_folds(tmp_path, monkeypatch):
    from artuv_bench.methods import get_method
    from artuv_bench.models.artuv import method as M
    mesh, seams = two_chart_mesh()
    monkeypatch.setattr(M, "predict_charts", lambda net, charts, **kw: [Q * [-1.0, 1.0] for _, _, Q in charts])
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")))
    out = m.unwrap(mesh, seams)
    assert m.stats["artuv_fallback_charts"] == 2.0 and m.stats["artuv_refined_charts"] == 0.0
    from artuv_bench.geometry import signed_areas_2d
    assert (signed_areas_2d(out.UV, out.FUV) > 0).all()               # the initialisation, unfolded


def test_artuv_method_bad_weights_is_a_method_error(tmp_path):
    from artuv_bench.methods import MethodError, get_method
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 10)
    mesh, seams = two_chart_mesh()
    with pytest.raises(MethodError) as e:
        get_method("artuv", weights=str(bad)).unwrap(mesh, seams)
    assert e.value.reason == "bad_checkpoint"


def test_fold_check_catches_flips_and_self_overlap_without_flips():
    from artuv_bench.models.artuv.method import folds
    V, F, uv = grid(5)
    assert not folds(uv * 2 + 1, F, uv)                      # a similarity never folds
    flipped = uv.copy()
    flipped[12] = [0.9, 0.9]                                  # the centre vertex pulled across its neighbours
    assert folds(flipped, F, uv)
    # a strip bent round until its end lies on its start: every face keeps its winding, the chart overlaps itself
    t = np.linspace(0, 1.8 * np.pi, 25)
    Vs = np.column_stack([np.repeat(t, 2), np.tile([0.0, 0.2], 25), np.zeros(50)])
    Fs = np.array([[2 * i, 2 * i + 2, 2 * i + 1] for i in range(24)] + [[2 * i + 1, 2 * i + 2, 2 * i + 3] for i in range(24)])
    flat = Vs[:, :2]
    r = 1.0 - Vs[:, 1]
    rolled = np.column_stack([r * np.cos(Vs[:, 0] * 1.2), r * np.sin(Vs[:, 0] * 1.2)])   # 2.16 pi: past a full turn
    from artuv_bench.geometry import signed_areas_2d
    assert (np.sign(signed_areas_2d(rolled, Fs)) == np.sign(signed_areas_2d(flat, Fs))).all()
    assert folds(rolled, Fs, flat)
    # the same overlapping pair, over a larger area: new overlap too
    T = np.array([[0, 0], [1, 0], [0, 1]], float)
    F2 = np.array([[0, 1, 2], [3, 4, 5]])
    little, more = np.r_[T, T + [0.8, 0.0]], np.r_[T, T + [0.4, 0.0]]
    assert folds(more, F2, little) and not folds(little, F2, more) and not folds(little, F2, little)


def test_artuv_method_keeps_blenders_corners_on_a_chart_it_cannot_refine(tmp_path):
    """An annulus chart (not a disk): Blender cuts it its own way, so corner UVs are not one per chart
    vertex; the chart must keep Blender's layout exactly (no flips), counted as skipped."""
    import trimesh
    from artuv_bench.geometry import signed_areas_2d
    from artuv_bench.geometry.mesh import Mesh
    from artuv_bench.methods import get_method
    ring = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=0.3, sections=16)
    mesh = Mesh(np.asarray(ring.vertices), np.asarray(ring.faces), name="ring")
    m = get_method("artuv", weights=str(_tiny_weights(tmp_path / "w.pt")))
    out = m.unwrap(mesh, np.zeros((0, 2), np.int64))          # no seams: one closed chart
    assert out.FUV.shape == mesh.F.shape and np.isfinite(out.UV).all()
    assert m.stats["artuv_skipped_charts"] >= 1.0
    ref = get_method("blender-minstretch").unwrap(mesh, np.zeros((0, 2), np.int64))
    a = signed_areas_2d(out.UV, out.FUV)
    b = signed_areas_2d(ref.UV, ref.FUV)
    assert np.allclose(np.abs(a), np.abs(b), rtol=1e-6, atol=1e-12) and (np.sign(a) == np.sign(b)).all()


def test_identity_pool_adds_islands_minimum_stretch_already_gets_right(tmp_path):
    import pandas as pd

    from artuv_bench.config import load_config
    from artuv_bench.curate.runner import curate
    from artuv_bench.io.embedded import write_embedded
    from artuv_bench.models.artuv.data import IDENTITY_MIN_SSIM, load_islands

    out = tmp_path / "run"
    curate(write_embedded(tmp_path / "src"), out, load_config(overrides={"unwrap": {"iterations": 40}}),
           progress=False)
    kept = load_islands(out, exclude_sha256=set())
    both = load_islands(out, exclude_sha256=set(), pool="dataset+identity")
    half = load_islands(out, exclude_sha256=set(), pool="dataset+identity:0.5")
    score = pd.read_parquet(out / "score").set_index("island_id")
    good = score[(score["status"] == "ok") & (score["ssim"] >= IDENTITY_MIN_SSIM)]
    ids = {i.island_id for i in kept}
    extra = [i for i in both if i.island_id not in ids]
    assert ids <= {i.island_id for i in both}
    assert len(extra) == min(len(kept), len(good)) > 0
    assert all(score.loc[i.island_id, "ssim"] >= IDENTITY_MIN_SSIM for i in extra)
    assert len(half) - len(kept) == min(round(0.5 * len(kept)), len(good))
    with pytest.raises(ValueError, match="unknown pool"):
        load_islands(out, exclude_sha256=set(), pool="dataset+everything")


def test_loss_weights_calibrate_to_the_requested_shares_at_initialisation():
    from artuv_bench.models.artuv.model import ArtUVConfig
    from artuv_bench.models.artuv.train import calibrate_weights, loss_shares

    mcfg = ArtUVConfig.named("small")
    terms = {"recon": 0.1, "silhouette": 0.025, "distortion": 0.2, "overlap": 0.0}
    paper = loss_shares(terms, mcfg)   # the paper's weights on area-1 inputs: distortion is invisible
    assert paper["recon"] == pytest.approx(0.1 / (0.1 + 0.025 + 0.2e-4))
    assert paper["distortion"] < 2e-4 and paper["overlap"] == 0
    w = calibrate_weights(terms, {"recon": 0.5, "silhouette": 0.25, "distortion": 0.25}, mcfg)
    cal = ArtUVConfig.from_dict({**mcfg.as_dict(), **w})
    got = loss_shares(terms, cal)
    assert got["recon"] == pytest.approx(0.5) and got["distortion"] == pytest.approx(0.25)
    # the total is unchanged (the learning rate keeps its meaning); overlap, zero at init, keeps its weight
    total = lambda c: sum(getattr(c, f"w_{k}") * v for k, v in terms.items())  # noqa: E731
    assert total(cal) == pytest.approx(total(mcfg)) and "w_overlap" not in w
    assert calibrate_weights(terms, {}, mcfg) == {}
    with pytest.raises(ValueError, match="unknown loss terms"):
        calibrate_weights(terms, {"beauty": 1.0}, mcfg)


def test_evaluation_saves_the_branch_of_every_chart(tmp_path):
    from artuv_bench.evaluation.benchmarks import custom
    from artuv_bench.evaluation.evaluate import EvalConfig, evaluate
    from artuv_bench.geometry.shapes import cylinder_three_islands
    from artuv_bench.io.writers import save

    save(cylinder_three_islands(16), tmp_path / "bench" / "cyl.obj")
    cfg = EvalConfig("artuv", custom(tmp_path / "bench", protocol="given_seams"), None, out=tmp_path / "res",
                     timeout=300, options={"weights": str(_tiny_weights(tmp_path / "w.pt"))})
    rec = evaluate(cfg, progress=False)
    assert rec["counts"]["ok"] == 1
    saved = np.load(next((tmp_path / "res").rglob("_uv/cyl.npz")))
    import pandas as pd
    v = pd.read_parquet(rec["results"]).set_index("metric").value
    branches = saved["chart_branch"]
    assert v["load_seconds"] > 0 and v["runtime_s"] > 0          # the start-up is recorded, apart from the unwrap
    assert len(branches) == 3 and sum(v[f"artuv_{k}_charts"] for k in ("refined", "fallback", "gated", "small",
                                                                        "skipped")) == 3
    for k in ("refined", "fallback", "gated", "small", "skipped"):
        assert (branches == k).sum() == v[f"artuv_{k}_charts"]


def test_model_card_is_written_from_the_run(tmp_path, monkeypatch):
    import artuv_bench.evaluation.benchmarks as B
    from artuv_bench.models.artuv.card import write_card
    monkeypatch.setattr(B, "all_test_objects", lambda: set())
    cur, _ = small_corpus(tmp_path)
    _train(cur, tmp_path / "run", 4)
    text = write_card(tmp_path / "run", tmp_path / "card", name="tiny").read_text()
    assert (tmp_path / "card" / "tiny.pt").is_file()
    assert "pool `dataset`" in text and "quarter turn" in text and "canonical frame" in text
    assert "the paper's" in text and "islands better / worse" in text
    assert "`" + str(tmp_path) not in text               # no machine's absolute folders (made relative)


def test_inputs_from_another_curation_and_validation_on_every_island(tmp_path, monkeypatch):
    import pandas as pd

    from artuv_bench.config import load_config
    from artuv_bench.curate.runner import curate
    from artuv_bench.io.embedded import write_embedded
    from artuv_bench.models.artuv.data import load_islands

    src = write_embedded(tmp_path / "src")
    conv, ten = tmp_path / "conv", tmp_path / "ten"
    curate(src, conv, load_config(overrides={"unwrap": {"iterations": 40}}), progress=False)
    curate(src, ten, load_config(overrides={"unwrap": {"iterations": 10, "tolerance": 0}}), progress=False)
    own = {i.island_id: i for i in load_islands(conv, exclude_sha256=set())}
    other = {i.island_id: i for i in load_islands(conv, exclude_sha256=set(), init_from=ten)}
    assert set(other) <= set(own) and other
    unw = pd.read_parquet(ten / "unwrap").set_index("island_id")["uv_unwrap"]
    for iid, isl in other.items():   # the same islands and targets, the other curation's inputs
        assert np.array_equal(isl.uv_artist, own[iid].uv_artist)
        assert np.allclose(isl.uv_init, np.asarray(unw[iid], float).reshape(-1, 2))
    # a typo in a model override is an error, not a silent default
    import artuv_bench.evaluation.benchmarks as B
    monkeypatch.setattr(B, "all_test_objects", lambda: set())
    from artuv_bench.models.artuv.train import TrainConfig, train
    with pytest.raises(ValueError, match="unknown ArtUV config keys"):
        train(TrainConfig(data=str(conv), out=str(tmp_path / "bad"), steps=2, progress=False,
                          model_overrides={**TINY, "w_silhuette": 0}))
    # validation on every scored island of the validation objects, inputs from the other curation
    s = _train(conv, tmp_path / "run", 2, init_from=str(ten), val_pool="scored")
    assert s["init_from"] == str(ten) and s["input_iterations"]["max"] == 10
    assert s["n_val"] >= 1 and s["frame"] == "canonical" and s["augment"] == "quarter"
