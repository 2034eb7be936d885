"""Crash safety: SIGKILL in the middle of a stage, a full disk, a read-only output folder and a damaged
part.  Reruns give every row exactly once with the same values (and bytes) as an uninterrupted run;
errors are one line that says what to do; nothing already written is damaged."""
import contextlib
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from artuv_bench.cli import main
from artuv_bench.config import load_config
from artuv_bench.curate import runner
from artuv_bench.geometry.shapes import bent_strip, cube_six_islands, cylinder_three_islands, mirrored_pair
from artuv_bench.io.store import check_files
from artuv_bench.io.writers import save

ROOT = Path(__file__).resolve().parent.parent
KEYS = {"sources": "object_id", "ingest": "object_id"}
N_OBJECTS = 16


def make_many(root: Path, n: int = N_OBJECTS) -> Path:
    """``n`` small artist-UV objects (one shard each with shard_size = 1)."""
    makers = [lambda k: bent_strip(8 + k, 3 + k % 3, 1.0 + 0.1 * k), lambda k: cylinder_three_islands(8 + k),
              lambda k: mirrored_pair(3 + k % 4), lambda k: cube_six_islands()]
    for k in range(n):
        save(makers[k % len(makers)](k), root / f"obj{k:02d}.glb")
    return root


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_many(tmp_path_factory.mktemp("many"))


@pytest.fixture(scope="module")
def toml(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "small.toml"
    path.write_text("[run]\nshard_size = 1\n[score]\nresolution = 64\n")
    return path


@pytest.fixture(scope="module")
def reference(corpus, toml, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    runner.curate(corpus, out, load_config(toml), progress=False)
    return out


def all_files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def tables(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/part-*.parquet"))}


def assert_same_tables(out: Path, ref: Path) -> None:
    """Every row exactly once, the same values, and byte-identical Parquet parts."""
    stages = sorted(p.name for p in ref.iterdir() if p.is_dir() and list(p.glob("part-*.parquet")))
    for name in stages:
        key = KEYS.get(name, "island_id")
        got = pq.read_table(out / name).to_pandas().sort_values(key, ignore_index=True)
        want = pq.read_table(ref / name).to_pandas().sort_values(key, ignore_index=True)
        assert not got[key].duplicated().any(), f"{name}: a row appears twice"
        pd.testing.assert_frame_equal(got, want, check_exact=True, obj=name)
    assert tables(out) == tables(ref)
    assert not [p for p in out.rglob("*.tmp")], "temp files left behind"


def assert_consistent(out: Path) -> None:
    """Every completed part matches what its marker recorded, and reads back."""
    for marker in out.glob("*/_markers/*.json"):
        m = json.loads(marker.read_text())
        missing, damaged = check_files(out, m["files"])
        assert not damaged and not missing, marker
        for rel in m["files"]:
            pq.read_table(out / rel)


def one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("artuv-bench: error: ")
    for n in needles:
        assert n in err, err
    return err


def shards_run(out: Path) -> dict[str, int]:
    return {s: json.loads((out / s / "_stats.json").read_text())["shards_run"] for s in runner.BY_NAME}


# -- SIGKILL -----------------------------------------------------------------------------------------------

def test_sigkill_in_the_middle_of_a_stage_then_rerun_gives_the_same_tables(corpus, toml, reference, tmp_path):
    out = tmp_path / "killed"
    log = open(tmp_path / "log.txt", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "artuv_bench.cli", "curate", str(corpus), "--out", str(out),
                             "--config", str(toml), "--jobs", "2", "--quiet"], cwd=ROOT, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    stage = out / "unwrap"
    markers = stage / "_markers"
    deadline = time.monotonic() + 240
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            if markers.is_dir() and any(p.name.startswith("part-") for p in os.scandir(markers)):
                os.killpg(proc.pid, signal.SIGKILL)  # the driver and its loky workers, mid-stage
                break
            time.sleep(0.002)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
        log.close()
    assert proc.returncode == -signal.SIGKILL, (tmp_path / "log.txt").read_text()[-2000:]
    done = len(list(markers.glob("part-*.json")))
    assert 0 < done < N_OBJECTS, f"not killed mid-stage: {done} of {N_OBJECTS} unwrap shards complete"
    assert not (out / "score").exists() or not list((out / "score").glob("part-*.parquet"))

    summary = runner.curate(corpus, out, load_config(toml), progress=False)
    assert [summary[s]["shards_run"] for s in ("ingest", "split", "filter")] == [0, 0, 0]
    assert summary["unwrap"]["shards_run"] == N_OBJECTS - done  # exactly the unfinished shards
    assert_same_tables(out, reference)
    assert_consistent(out)


# -- disk full ----------------------------------------------------------------------------------------------

def test_disk_full_in_the_middle_of_a_stage_is_one_clear_line_and_damages_nothing(corpus, toml, reference,
                                                                                  tmp_path, monkeypatch, capsys):
    out = tmp_path / "full"
    real_fsync, calls = os.fsync, {"n": 0}

    def fsync(fd):  # the 100th durable write finds the disk full (well into the pipeline)
        calls["n"] += 1
        if calls["n"] >= 100:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    args = ["curate", str(corpus), "--out", str(out), "--config", str(toml), "--quiet"]
    assert main(args) == 2
    one_line_error(capsys, "no space left on the device", "rerun the same command", "completed parts are kept")
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert not list(out.rglob("*.tmp"))
    assert_consistent(out)
    completed = {out / rel: (out / rel).stat().st_mtime_ns for m in out.glob("*/_markers/*.json")
                 for rel in json.loads(m.read_text())["files"]}
    assert len(completed) > N_OBJECTS
    assert main(args) == 0
    capsys.readouterr()
    assert_same_tables(out, reference)
    assert all(p.stat().st_mtime_ns == t for p, t in completed.items()), "completed parts were rewritten"


def _mount_tmpfs(path: Path, size: str) -> None:
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("mounting a tmpfs needs root")
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                       text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")


@pytest.fixture
def tmpfs(tmp_path):
    mounted = []

    def mount(name: str, size: str) -> Path:
        path = tmp_path / name
        _mount_tmpfs(path, size)
        mounted.append(path)
        return path

    yield mount
    for path in mounted:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_real_full_filesystem(corpus, toml, reference, tmpfs, capsys):
    """A 600 KiB tmpfs fills up during the run; after it is made larger, the rerun completes."""
    disk = tmpfs("small-disk", "600k")
    out = disk / "out"
    args = ["curate", str(corpus), "--out", str(out), "--config", str(toml), "--quiet"]
    assert main(args) == 2
    one_line_error(capsys, "no space left on the device", "No space left on device")
    assert_consistent(out)
    assert list(out.glob("*/part-*.parquet")), "the disk filled before any part was written"
    subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
    assert main(args) == 0
    capsys.readouterr()
    assert_same_tables(out, reference)


# -- read-only output -------------------------------------------------------------------------------------

def test_a_read_only_output_folder_is_refused_before_anything_changes(corpus, toml, reference, tmp_path, tmpfs,
                                                                      capsys):
    if os.geteuid() != 0:  # as root, chmod does not stop writes; a read-only mount does
        out = tmp_path / "ro"
        shutil.copytree(reference, out)
        for p in [out, *out.rglob("*")]:
            if p.is_dir():
                p.chmod(0o555)
    else:
        out = tmpfs("ro", "16m") / "out"
        shutil.copytree(reference, out)
        subprocess.run(["mount", "-o", "remount,ro", str(out.parent)], check=True)
    before = all_files(out)
    try:
        assert main(["curate", str(corpus), "--out", str(out), "--config", str(toml), "--force", "--quiet"]) == 2
        one_line_error(capsys, f"cannot write to {out}", "make it writable or choose another --out")
        assert all_files(out) == before  # not even --force deleted anything
    finally:
        for p in [out, *out.rglob("*")]:
            if p.is_dir() and os.geteuid() != 0:
                p.chmod(0o755)


def test_permission_denied_in_a_stage_folder_mid_run(corpus, toml, reference, tmp_path, monkeypatch, capsys):
    out = tmp_path / "denied"
    shutil.copytree(reference, out)
    for stage in ("score", "select", "validate", "dataset"):  # these stages still to do
        shutil.rmtree(out / stage)
    real = tempfile.mkstemp

    def mkstemp(*a, dir=None, **kw):
        if dir is not None and Path(dir).name == "score":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(Path(dir) / "x.tmp"))
        return real(*a, dir=dir, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    args = ["curate", str(corpus), "--out", str(out), "--config", str(toml), "--quiet"]
    assert main(args) == 2
    one_line_error(capsys, f"cannot write to {out / 'score'}", "Permission denied", "make it writable")
    assert_consistent(out)
    monkeypatch.setattr(tempfile, "mkstemp", real)
    assert main(args) == 0
    capsys.readouterr()
    assert shards_run(out)["unwrap"] == 0 and shards_run(out)["score"] == N_OBJECTS
    assert shards_run(out)["validate"] == N_OBJECTS
    assert_same_tables(out, reference)


# -- damaged parts ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("victim,damage", [("split/part-00003.parquet", "garbage"),
                                           ("dataset/part-00005.parquet", "truncate")])
def test_a_damaged_part_stops_the_run_naming_it_and_deleting_it_redoes_only_that_shard(
        corpus, toml, reference, tmp_path, capsys, victim, damage):
    out = tmp_path / "damaged"
    shutil.copytree(reference, out)
    path = out / victim
    size = path.stat().st_size
    path.write_bytes(os.urandom(size) if damage == "garbage" else path.read_bytes()[: size // 2])
    before = all_files(out)
    args = ["curate", str(corpus), "--out", str(out), "--config", str(toml), "--quiet"]
    assert main(args) == 2
    one_line_error(capsys, str(path), "is damaged", "delete the damaged file(s) and rerun the same command")
    assert all_files(out) == before  # the run stopped before writing anything
    path.unlink()  # what the message says to do
    assert main(args) == 0
    capsys.readouterr()
    redone = {"split": 1} if victim.startswith("split") else {"select": 1}
    assert {s: n for s, n in shards_run(out).items() if n} == redone
    assert_same_tables(out, reference)


def test_a_damaged_marker_means_the_part_is_redone(corpus, toml, reference, tmp_path):
    out = tmp_path / "marker"
    shutil.copytree(reference, out)
    (out / "filter" / "_markers" / "part-00002.json").write_bytes(b"\x00\xffnot json")
    summary = runner.curate(corpus, out, load_config(toml), progress=False)
    assert summary["filter"]["shards_run"] == 1 and summary["unwrap"]["shards_run"] == 0
    assert_same_tables(out, reference)


def test_sigterm_stops_the_workers_too(tmp_path):
    """A plain SIGTERM used to end the parent only: its loky workers went on computing under init."""
    import signal
    import subprocess
    import sys
    import time

    import psutil

    from artuv_bench.io.embedded import write_embedded

    src = write_embedded(tmp_path / "src")
    for k in range(6):  # enough shards for the workers to be busy when the signal comes
        write_embedded(tmp_path / "src" / f"copy{k}")
    cmd = [sys.executable, "-m", "artuv_bench.cli", "curate", str(src), "--out", str(tmp_path / "run"),
           "--jobs", "2", "--quiet", "--set", "run.shard_size=1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(p.pid)
    workers = []
    deadline = time.time() + 120
    while time.time() < deadline and not workers and p.poll() is None:
        workers = [c for c in parent.children(recursive=True) if "loky" in " ".join(c.cmdline()).lower()]
        time.sleep(0.2)
    assert workers, "the curation finished before its workers could be seen"
    p.send_signal(signal.SIGTERM)
    _out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "interrupted" in err and "Traceback" not in err
    gone, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive, f"workers still running after SIGTERM: {[w.pid for w in alive]}"


def test_the_one_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path, monkeypatch):
    from artuv_bench.io.store import atomic_file, atomic_write

    target = tmp_path / "a" / "file.bin"
    assert atomic_write(target, b"old")["bytes"] == 3
    with pytest.raises(ZeroDivisionError):
        with atomic_file(target) as fh:
            fh.write(b"half of the new")
            1 / 0
    assert target.read_bytes() == b"old" and sorted(p.name for p in target.parent.iterdir()) == ["file.bin"]
    synced = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd) or real(fd))
    with atomic_file(target) as fh:
        fh.write(b"new")
    assert target.read_bytes() == b"new" and len(synced) == 1
    assert sorted(p.name for p in target.parent.iterdir()) == ["file.bin"]
