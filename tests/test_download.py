"""``artuv-bench download`` against a loopback HTTP server (never the network)."""
import argparse
import csv
import hashlib
import http.server
import os
import re
import shutil
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench import download as dl

COMMIT = "0123456789abcdef0123456789abcdef01234567"
SHIPPED = Path(dl.__file__).parent / "data" / "manifest.csv"


# ------------------------------------------------------------------------------------------- fixtures


class _Handler(http.server.SimpleHTTPRequestHandler):
    """Serves the server's folder; records requests; can answer 503 a few times or stall per path."""

    def log_message(self, *args):  # keep pytest output clean
        pass

    def do_GET(self):
        srv = self.server
        with srv.lock:
            srv.requests.append(self.path)
            fail = srv.fail_first.get(self.path, 0)
            if fail:
                srv.fail_first[self.path] = fail - 1
        if fail:
            self.send_error(503, "try again")
            return
        if self.path in srv.stall:
            time.sleep(srv.stall[self.path])
        super().do_GET()


@pytest.fixture
def server(tmp_path):
    root = tmp_path / "srv"
    root.mkdir()
    httpd = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), lambda *a, **k: _Handler(*a, directory=str(root), **k))
    httpd.daemon_threads = True
    httpd.lock = threading.Lock()
    httpd.requests, httpd.fail_first, httpd.stall = [], {}, {}
    t = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    t.start()
    httpd.root = root
    httpd.base = f"http://127.0.0.1:{httpd.server_address[1]}"
    yield httpd
    httpd.shutdown()
    httpd.server_close()


def _row(file, repo, path, data, role="mesh", commit=COMMIT, **kw):
    return {"file": file, "object": Path(file).stem, "role": role, "source_repo": repo, "source_path": path,
            "commit": commit, "license": "CC0-1.0", "vertices": "", "faces": "", "uv_islands": "",
            "bytes": str(len(data)), "sha256": hashlib.sha256(data).hexdigest(), **kw}


def _publish(server, row, data):
    """Put ``data`` where the server answers ``row``'s URL: {owner}/{repo}/{commit}/{path}."""
    p = server.root.joinpath(*row["source_repo"].split("/"), row["commit"], *row["source_path"].split("/"))
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(data)
    return p


@pytest.fixture
def synthetic(server):
    """A small manifest over all three sets, published on the loopback server."""
    files = {
        ("fam/cube.obj", "someone/models", "data/cube.obj"): b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        ("fam/odd name#1.obj", "someone/models", "data/with space/odd name#1.obj"): b"v 0 0 1\n" * 50,
        ("artist/base-meshes/box.glb", "org/base-meshes", "models/box/box.glb"): os.urandom(3000),
        ("artist/base-meshes/LICENSE", "org/base-meshes", "LICENSE"): b"CC0\n",
        ("artist/misc/thing/thing.gltf", "org/misc", "assets/thing.gltf"): b'{"buffers":[{"uri":"thing.bin"}]}',
        ("artist/misc/thing/thing.bin", "org/misc", "assets/thing.bin"): os.urandom(5000),
    }
    rows, data = [], {}
    for (file, repo, path), b in files.items():
        r = _row(file, repo, path, b, role="buffer" if file.endswith(".bin") else "mesh")
        rows.append(r)
        data[file] = b
        _publish(server, r, b)
    return rows, data


def _get(which, **kw):
    kw.setdefault("progress", False)
    kw.setdefault("backoff", 0)
    kw.setdefault("retries", 1)
    kw.setdefault("timeout", 10)
    return dl.download(which, **kw)


def _statuses(summary):
    return {r.file: r.status for r in summary.results}


# ------------------------------------------------------------------------------------------- downloads


def test_full_download_verifies_and_lays_out_a_data_root(server, synthetic, tmp_path):
    rows, data = synthetic
    out = tmp_path / "out"
    s = _get(["all"], out=out, manifest=rows, base_url=server.base, jobs=3)
    assert s.ok and len(s.downloaded) == len(rows) and not s.skipped and not s.failed
    for f, b in data.items():
        assert (out / f).read_bytes() == b
    assert not list(out.rglob("*.part"))
    # the root is a valid data root: MANIFEST.csv lists exactly the rows, README says where files came from
    with open(out / "MANIFEST.csv", newline="") as fh:
        assert list(csv.DictReader(fh)) == rows
    readme = (out / "README.md").read_text()
    assert server.base in readme and "sha256" in readme
    # path segments were percent-encoded (space and #) and the server got exactly one request per file
    assert f"/someone/models/{COMMIT}/data/with%20space/odd%20name%231.obj" in server.requests
    assert len(server.requests) == len(rows)


def test_second_run_skips_everything(server, synthetic, tmp_path):
    rows, _ = synthetic
    out = tmp_path / "out"
    _get(["all"], out=out, manifest=rows, base_url=server.base)
    n = len(server.requests)
    s = _get(["all"], out=out, manifest=rows, base_url=server.base)
    assert s.ok and len(s.skipped) == len(rows) and not s.downloaded
    assert len(server.requests) == n  # no request at all


def test_sets_select_by_prefix(server, synthetic, tmp_path):
    rows, data = synthetic
    out = tmp_path / "out"
    s = _get(["misc"], out=out, manifest=rows, base_url=server.base)
    assert sorted(r.file for r in s.downloaded) == ["artist/misc/thing/thing.bin", "artist/misc/thing/thing.gltf"]
    assert not (out / "fam").exists()
    with open(out / "MANIFEST.csv", newline="") as fh:  # only what is present and verified
        assert [r["file"] for r in csv.DictReader(fh)] == [r["file"] for r in rows if r["file"].startswith("artist/misc/")]
    s = _get(["fam", "base-meshes"], out=out, manifest=rows, base_url=server.base)
    assert len(s.downloaded) == 4
    with open(out / "MANIFEST.csv", newline="") as fh:
        assert list(csv.DictReader(fh)) == rows


def test_corrupted_server_file_is_a_sha256_mismatch_and_not_left_on_disk(server, synthetic, tmp_path):
    rows, data = synthetic
    bad = next(r for r in rows if r["file"] == "artist/base-meshes/box.glb")
    _publish(server, bad, bytes(b ^ 0xFF for b in data[bad["file"]]))  # same size, wrong bytes
    out = tmp_path / "out"
    s = _get(["all"], out=out, manifest=rows, base_url=server.base)
    assert not s.ok
    assert [r.file for r in s.failed] == [bad["file"]]
    assert "sha256 mismatch" in s.failed[0].reason
    assert not (out / bad["file"]).exists()
    assert not list(out.rglob("*.part"))
    assert len(s.downloaded) == len(rows) - 1  # the others went on
    with open(out / "MANIFEST.csv", newline="") as fh:
        assert bad["file"] not in {r["file"] for r in csv.DictReader(fh)}
    assert "box.glb: sha256 mismatch" in s.format()


def test_404_is_reported_and_not_retried(server, synthetic, tmp_path):
    rows, _ = synthetic
    gone = rows[0]
    _publish(server, gone, b"").unlink()
    s = _get(["fam"], out=tmp_path / "out", manifest=rows, base_url=server.base, retries=3)
    assert [r.file for r in s.failed] == [gone["file"]]
    assert s.failed[0].reason.startswith("HTTP 404")
    assert s.failed[0].url.endswith(f"/someone/models/{COMMIT}/data/cube.obj")
    assert sum(p.endswith("/data/cube.obj") for p in server.requests) == 1


def test_interrupted_part_file_is_replaced(server, synthetic, tmp_path):
    rows, data = synthetic
    out = tmp_path / "out"
    target = out / "artist/misc/thing/thing.bin"
    target.parent.mkdir(parents=True)
    part = target.with_name("thing.bin.part")
    part.write_bytes(data["artist/misc/thing/thing.bin"][:1234])  # a previous run died here
    s = _get(["misc"], out=out, manifest=rows, base_url=server.base)
    assert s.ok and target.read_bytes() == data["artist/misc/thing/thing.bin"]
    assert not part.exists()


def test_wrong_local_file_is_downloaded_again(server, synthetic, tmp_path):
    rows, data = synthetic
    out = tmp_path / "out"
    _get(["fam"], out=out, manifest=rows, base_url=server.base)
    (out / "fam/cube.obj").write_bytes(b"edited locally\n")
    s = _get(["fam"], out=out, manifest=rows, base_url=server.base)
    assert _statuses(s) == {"fam/cube.obj": "downloaded", "fam/odd name#1.obj": "skipped"}
    assert (out / "fam/cube.obj").read_bytes() == data["fam/cube.obj"]


def test_transient_errors_are_retried_then_reported(server, synthetic, tmp_path):
    rows, data = synthetic
    path = f"/someone/models/{COMMIT}/data/cube.obj"
    server.fail_first[path] = 2
    s = _get(["fam"], out=tmp_path / "a", manifest=rows, base_url=server.base, retries=2)
    assert s.ok and next(r for r in s.results if r.file == "fam/cube.obj").attempts == 3
    server.fail_first[path] = 5
    s = _get(["fam"], out=tmp_path / "b", manifest=rows, base_url=server.base, retries=1)
    assert [r.file for r in s.failed] == ["fam/cube.obj"]
    assert "HTTP 503" in s.failed[0].reason and "after 2 attempts" in s.failed[0].reason


def test_timeout_is_reported(server, synthetic, tmp_path):
    rows, _ = synthetic
    server.stall[f"/someone/models/{COMMIT}/data/cube.obj"] = 2.0
    s = _get(["fam"], out=tmp_path / "out", manifest=rows, base_url=server.base, retries=0, timeout=0.3)
    assert [r.file for r in s.failed] == ["fam/cube.obj"]
    assert "timed out" in s.failed[0].reason
    assert not list((tmp_path / "out").rglob("*.part"))


def test_rows_without_a_source_or_hash_or_with_unsafe_paths_are_reported(server, synthetic, tmp_path):
    rows, data = synthetic
    extra = [
        {**rows[0], "file": "fam/nosource.obj", "source_repo": "", "source_path": "", "commit": ""},
        {**rows[0], "file": "fam/nocommit.obj", "commit": " "},
        {**rows[0], "file": "fam/nohash.obj", "sha256": ""},
        {**rows[0], "file": "fam/../../escape.obj"},
        {**rows[0], "file": "fam/dup.obj"}, {**rows[0], "file": "fam/dup.obj", "sha256": "0" * 64},
    ]
    out = tmp_path / "out"
    s = _get(["fam"], out=out, manifest=rows + extra, base_url=server.base)
    reasons = {r.file: r.reason for r in s.failed}
    assert reasons["fam/nosource.obj"].startswith("no source in the manifest (source_repo, source_path, commit")
    assert reasons["fam/nocommit.obj"] == "no source in the manifest (commit empty)"
    assert "no valid sha256" in reasons["fam/nohash.obj"]
    assert "unsafe path" in reasons["fam/../../escape.obj"]
    assert "duplicate" in reasons["fam/dup.obj"]
    assert len(s.downloaded) == 2 and not (tmp_path / "escape.obj").exists()
    # a row without a source is fine when its file is already there and verified
    shutil.copy(out / "fam/cube.obj", out / "fam/nosource.obj")
    s = _get(["fam"], out=out, manifest=rows + extra[:1], base_url=server.base)
    assert s.ok and _statuses(s)["fam/nosource.obj"] == "skipped"


def test_manifest_forms_path_dataframe_and_rows_agree(server, synthetic, tmp_path):
    rows, _ = synthetic
    path = tmp_path / "m.csv"
    path.write_text(dl.manifest_text(rows))
    df = pd.read_csv(path)  # NaN for empty cells, ints for bytes
    assert dl.load_manifest(path) == dl.load_manifest(df) == dl.load_manifest(rows) == rows
    with pytest.raises(ValueError, match="sha256"):
        dl.load_manifest([{"file": "a", "source_repo": "a/b", "source_path": "x", "commit": COMMIT}])
    with pytest.raises(ValueError, match="unknown set"):
        dl.select(rows, "nope")


def test_env_base_url_and_cli_handler(server, synthetic, tmp_path, monkeypatch, capsys):
    rows, data = synthetic
    manifest = tmp_path / "m.csv"
    manifest.write_text(dl.manifest_text(rows))
    monkeypatch.setenv(dl.BASE_URL_ENV, server.base + "/")
    assert dl.resolve_base_url() == server.base
    assert dl.resolve_base_url("https://mirror.example/raw") == "https://mirror.example/raw"
    p = argparse.ArgumentParser()
    dl.add_parser(p.add_subparsers(dest="command"))
    out = tmp_path / "out"
    args = p.parse_args(["download", "fam", "misc", "--out", str(out), "--manifest", str(manifest),
                         "--jobs", "2", "--backoff", "0", "--quiet"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "downloaded: 4" in text and "failed: 0" in text
    assert (out / "artist/misc/thing/thing.bin").read_bytes() == data["artist/misc/thing/thing.bin"]
    # failures make the exit status non-zero
    _publish(server, rows[0], b"corrupt")
    (out / rows[0]["file"]).unlink()
    args = p.parse_args(["download", "all", "--out", str(out), "--manifest", str(manifest), "--quiet",
                         "--backoff", "0", "--retries", "0"])
    assert args.func(args) == 1
    assert "sha256 mismatch" in capsys.readouterr().out
    # default --out is $ARTUV_BENCH_DATA, else ./data
    monkeypatch.setenv("ARTUV_BENCH_DATA", str(tmp_path / "root"))
    assert dl.default_out() == tmp_path / "root"
    monkeypatch.delenv("ARTUV_BENCH_DATA")
    assert dl.default_out() == Path("data")


def test_foreign_readme_is_left_alone(server, synthetic, tmp_path):
    rows, _ = synthetic
    out = tmp_path / "out"
    out.mkdir()
    (out / "README.md").write_text("# my own notes\n")
    _get(["fam"], out=out, manifest=rows, base_url=server.base)
    assert (out / "README.md").read_text() == "# my own notes\n"


def test_progress_bar_runs(server, synthetic, tmp_path, capsys):
    rows, _ = synthetic
    s = _get(["all"], out=tmp_path / "out", manifest=rows, base_url=server.base, progress=True)
    assert s.ok and "download" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- real manifest


def test_shipped_manifest_fam_set_maps_to_15_pinned_raw_github_urls(monkeypatch):
    monkeypatch.delenv(dl.BASE_URL_ENV, raising=False)
    rows = dl.load_manifest()
    fam = dl.plan("fam")
    assert len(fam) == 15 and all(r["role"] == "mesh" and not why for r, _url, why in fam)
    pat = re.compile(r"^https://raw\.githubusercontent\.com/[\w.-]+/[\w.-]+/[0-9a-f]{40}/[\w%./-]+\.(obj|ply)$")
    assert all(pat.match(url) for _r, url, _ in fam), [u for _r, u, _ in fam if not pat.match(u)]
    urls = {r["file"]: u for r, u, _ in fam}
    assert urls["fam/bunny.obj"] == ("https://raw.githubusercontent.com/AidenZhao/FlexPara/"
                                     "786440528c06e02af35a0a7a7cf4df79715a2e70/data/bunny.obj")
    assert len(dl.select(rows, "base-meshes")) == len([r for r in rows if r["file"].startswith("artist/base-meshes/")])
    sizes = {n: len(dl.select(rows, n)) for n in ("fam", "base-meshes", "misc")}
    assert sum(sizes.values()) == len(dl.select(rows, "all")) == len(rows)
    # every row of the shipped manifest can be fetched: a source, a pinned commit and a sha256
    assert [r["file"] for r, _u, why in dl.plan("all") if why] == []
    assert all(re.fullmatch(r"[0-9a-f]{40}", r["commit"]) and re.fullmatch(r"[0-9a-f]{64}", r["sha256"])
               for r in rows)
    # misc ships its buffers and materials with the meshes
    misc_roles = {r["file"]: r["role"] for r in dl.select(rows, "misc")}
    assert misc_roles["artist/misc/flight-helmet/FlightHelmet.bin"] == "buffer"
    assert misc_roles["artist/misc/spider/spider.mtl"] == "material"


def test_shipped_manifest_equals_the_data_roots(data):
    assert SHIPPED.read_bytes() == (data / "MANIFEST.csv").read_bytes()
    assert dl.manifest_text(dl.load_manifest()) == SHIPPED.read_text()  # our writer round-trips it


def test_real_files_download_from_their_source_paths(server, data, tmp_path):
    """A few real small files of the data root, served as their repositories would serve them."""
    want = ["artist/misc/spider/spider.obj", "artist/misc/spider/spider.mtl", "artist/misc/bob/bob_README.txt",
            "artist/base-meshes/360_twist.glb", "fam/cow.obj"]
    rows = [r for r in dl.load_manifest() if r["file"] in want]
    assert len(rows) == len(want)
    for r in rows:
        _publish(server, r, (data / r["file"]).read_bytes())
    out = tmp_path / "out"
    s = _get(["all"], out=out, manifest=rows, base_url=server.base)
    assert s.ok and len(s.downloaded) == len(want)
    for f in want:
        assert (out / f).read_bytes() == (data / f).read_bytes()
    assert f"/NVlabs/nvdiffrec/{rows[[r['file'] for r in rows].index('artist/misc/bob/bob_README.txt')]['commit']}" \
           "/data/bob/README.txt" in server.requests
