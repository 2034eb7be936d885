"""Issue 15, "parse once": ingest hands its parse to split (curate/parsed.py), so a curation loads every
object file once; resumed runs, a missing or damaged hand-over and files changed after ingest still give
the tables of a split that parses the file itself."""
import collections
import copy
import os
import shutil
import sys
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench.io import loaders
from artuv_bench.curate import parsed, runner
from artuv_bench.curate.split import Split
from artuv_bench.geometry.shapes import bent_strip
from artuv_bench.io.store import rows_to_table, write_table
from artuv_bench.io.writers import save

# a curation that stops mattering after split: every island is a fragment, nothing is unwrapped
FAST = {"filter": {"min_vertices": 10 ** 9}}


@pytest.fixture
def loads(monkeypatch):
    """Every call of the loader, by path, from wherever it was imported."""
    calls = collections.Counter()
    real = loaders.load_object

    def counted(path, *a, **k):
        calls[os.path.realpath(path)] += 1
        return real(path, *a, **k)

    for mod in list(sys.modules.values()):
        if getattr(mod, "__name__", "").startswith("artuv_bench") and getattr(mod, "load_object", None) is real:
            monkeypatch.setattr(mod, "load_object", counted)
    return calls


def fast(cfg: dict) -> dict:
    out = copy.deepcopy(cfg)
    for section, values in FAST.items():
        out[section].update(values)
    return out


def parts(out: Path, *stages: str) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for s in stages for p in sorted((out / s).glob("part-*.parquet"))}


def ok_paths(out: Path) -> list[str]:
    ingest = pd.read_parquet(out / "ingest")
    return sorted(os.path.realpath(p) for p in ingest[ingest.status == "ok"].path)


def stop_before_split(monkeypatch):
    def stop(self, *a, **k):
        raise KeyboardInterrupt("stopped after ingest")
    monkeypatch.setattr(Split, "_split", stop)


def part_bytes(rows: list[dict], tmp: Path) -> bytes:
    """The bytes of a split part holding ``rows``."""
    path = tmp / "part.parquet"
    write_table(path, rows_to_table(rows, Split.schema), Split.schema)
    return path.read_bytes()


def reparsed_split_part(out: Path, shard: int, cfg: dict, tmp: Path) -> bytes:
    """Shard ``shard``'s split part as a split that parses every file itself writes it."""
    ingest = pd.read_parquet(out / "ingest" / f"part-{shard:05d}.parquet")
    return part_bytes(Split().process({"ingest": ingest}, cfg).rows, tmp)


def test_a_curation_parses_every_file_once(corpus, small_cfg, reference, loads, tmp_path):
    out = tmp_path / "once"
    runner.curate(corpus, out, fast(small_cfg), progress=False)
    assert ok_paths(out) and set(ok_paths(out)) <= set(loads)
    assert max(loads.values()) == 1, {p: n for p, n in loads.items() if n > 1}
    assert parts(out, "sources", "ingest", "split") == parts(reference[0], "sources", "ingest", "split")
    assert not list(out.rglob("*.npz")) and not list(out.rglob("*.tmp"))  # a finished run keeps no parse


def test_ingest_leaves_the_parse_and_a_resumed_run_uses_it(corpus, small_cfg, reference, monkeypatch, tmp_path):
    out = tmp_path / "resumed"
    cfg = fast(small_cfg)
    stop_before_split(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        runner.curate(corpus, out, cfg, progress=False)
    monkeypatch.undo()
    cached = sorted((out / "ingest" / parsed.FOLDER).glob("part-*.npz"))
    shards_ok = [p.name.replace(".parquet", ".npz") for p in sorted((out / "ingest").glob("part-*.parquet"))
                 if (pd.read_parquet(p).status == "ok").any()]
    assert shards_ok and [p.name for p in cached] == shards_ok  # one per shard with objects to split
    assert not list(out.glob("*/part-*.npz"))  # beside the tables, never among them
    counted = collections.Counter()
    real = loaders.load_object

    def counted_load(path, *a, **k):
        counted[os.path.realpath(path)] += 1
        return real(path, *a, **k)

    monkeypatch.setattr("artuv_bench.curate.split.load_object", counted_load)
    summary = runner.curate(corpus, out, cfg, progress=False)
    assert summary["ingest"]["shards_run"] == 0 and summary["split"]["shards_run"] == summary["split"]["shards"]
    assert not counted, "split parsed a file that ingest had parsed"
    assert parts(out, "ingest", "split") == parts(reference[0], "ingest", "split")


@pytest.mark.parametrize("damage", ["deleted", "garbage", "truncated", "flipped", "other_fingerprint"])
def test_without_a_usable_parse_split_parses_the_files_itself(corpus, small_cfg, reference, damage, monkeypatch,
                                                              tmp_path):
    out = tmp_path / damage
    cfg = fast(small_cfg)
    stop_before_split(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        runner.curate(corpus, out, cfg, progress=False)
    monkeypatch.undo()
    for p in (out / "ingest" / parsed.FOLDER).glob("part-*.npz"):
        if damage == "deleted":
            p.unlink()
        elif damage == "garbage":
            p.write_bytes(os.urandom(p.stat().st_size))
        elif damage == "truncated":
            p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
        elif damage == "flipped":  # inside a member: its CRC no longer matches
            data = bytearray(p.read_bytes())
            data[len(data) // 3] ^= 0xFF
            p.write_bytes(bytes(data))
    if damage == "other_fingerprint":  # an ingest part from another run than the parse beside it
        for m in (out / "ingest" / "_markers").glob("part-*.json"):
            m.write_text(m.read_text().replace('"fingerprint": "', '"fingerprint": "x'))
    calls = collections.Counter()
    real = loaders.load_object
    monkeypatch.setattr("artuv_bench.curate.split.load_object",
                        lambda path, *a, **k: calls.update([os.path.realpath(path)]) or real(path, *a, **k))
    if damage == "other_fingerprint":  # the runner would redo ingest (and its parse): split alone
        part = next(p for p in sorted((out / "ingest").glob("part-*.parquet"))
                    if (pd.read_parquet(p).status == "ok").any())
        shard = int(part.stem.split("-")[1])
        assert (out / "ingest" / parsed.FOLDER / f"{part.stem}.npz").is_file()
        assert parsed.Reader.open(out, shard) is None
        ingest = pd.read_parquet(part)
        rows = Split().process_shard({"ingest": ingest}, cfg, runner.Shard(out, shard, "fp")).rows
        assert sum(calls.values()) == (ingest.status == "ok").sum() > 0
        assert part_bytes(rows, tmp_path) == (reference[0] / "split" / part.name).read_bytes()
        return
    runner.curate(corpus, out, cfg, progress=False)
    if damage == "flipped":  # just the object whose entry it hit, in each shard
        assert set(calls) < set(ok_paths(out)) and calls and set(calls.values()) == {1}
    else:
        assert sorted(calls) == ok_paths(out) and set(calls.values()) == {1}
    assert parts(out, "ingest", "split") == parts(reference[0], "ingest", "split")


@pytest.mark.parametrize("change", ["touched", "same_size_and_mtime", "rewritten", "vanished"])
def test_a_file_changed_after_ingest_is_noticed(small_cfg, change, monkeypatch, tmp_path):
    src = tmp_path / "src"
    save(bent_strip(), src / "a.glb")
    save(bent_strip(12, 4, 1.5), src / "b.glb")
    victim = src / "a.glb"
    out = tmp_path / "out"
    cfg = fast(small_cfg)
    real_split, real_load = Split._split, loaders.load_object
    calls = collections.Counter()
    monkeypatch.setattr("artuv_bench.curate.split.load_object",
                        lambda path, *a, **k: calls.update([Path(path).name]) or real_load(path, *a, **k))
    expected = {}

    def change_then_split(self, inputs, cfg, cache):
        st = victim.stat()
        if change == "touched":
            os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
        elif change == "same_size_and_mtime":  # a copy that kept the size and mtime: only the bytes tell
            data = bytearray(victim.read_bytes())
            data[-4] ^= 0x01  # the BIN chunk's last word: a coordinate or index changes
            victim.write_bytes(bytes(data))
            os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns))
        elif change == "rewritten":
            save(bent_strip(20, 5, 2.0), victim)
        else:
            victim.unlink()
        expected["rows"] = real_split(self, inputs, cfg, None)  # a split that parses every file
        calls.clear()
        return real_split(self, inputs, cfg, cache)

    monkeypatch.setattr(Split, "_split", change_then_split)
    runner.curate(src, out, cfg, progress=False)
    assert calls == {"a.glb": 1}  # b.glb came from ingest's parse; a.glb was parsed again
    assert (out / "split" / "part-00000.parquet").read_bytes() == part_bytes(expected["rows"].rows, tmp_path)
    a = pd.read_parquet(out / "split").query("object_id == 'a.glb'")
    if change == "vanished":  # as before the hand-over: the load error of a file gone since ingest
        assert list(a.reason) == ["missing_file"] and list(a.status) == ["error"]
    elif change in ("touched", "rewritten"):
        assert (a.status == "ok").all() and len(a)


def test_real_files_are_parsed_once_with_the_tables_of_a_second_parse(data, cfg, loads, tmp_path):
    realistic = data / "artist" / "realistic"
    manifest = pd.read_csv(realistic / "MANIFEST.csv")
    picked = []
    for fmt in ("dae", "glb", "gltf", "obj"):
        files = sorted(f for f in manifest.file if f.lower().endswith("." + fmt))
        picked += files[:2]
    src = tmp_path / "src"
    for k, f in enumerate(picked):
        path = data / f
        dst = src / f"{k}-{path.parent.name}"
        dst.mkdir(parents=True)
        if path.suffix.lower() in (".gltf", ".obj"):  # copied with its .bin or .mtl (a link would point outside)
            for sib in path.parent.iterdir():
                if sib.is_file() and (sib == path or sib.suffix.lower() not in loaders.FORMATS):
                    shutil.copy2(sib, dst / sib.name)
        else:
            (dst / path.name).symlink_to(path)
    out = tmp_path / "out"
    c = fast(cfg)
    c["run"]["shard_size"] = 3
    runner.curate(src, out, c, progress=False)
    assert len(ok_paths(out)) == len(picked) == 8
    assert sorted(loads) == ok_paths(out) and set(loads.values()) == {1}
    n_shards = len(list((out / "ingest").glob("part-*.parquet")))
    for i in range(n_shards):
        assert (out / "split" / f"part-{i:05d}.parquet").read_bytes() == reparsed_split_part(out, i, c, tmp_path)
