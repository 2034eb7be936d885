"""``artuv-bench download`` against a loopback HTTP server (never the network)."""
import argparse
import csv
import hashlib
import http.server
import json
import os
import re
import shutil
import threading
import time
import urllib.parse
from pathlib import Path, PurePosixPath

import pandas as pd
import pytest

from artuv_bench.io import download as dl
from artuv_bench.cli import add_download_parser, build_parser

COMMIT = "0123456789abcdef0123456789abcdef01234567"
SHIPPED = Path(dl.__file__).parents[1] / "data" / "manifest.csv"
REALISTIC = Path(dl.__file__).parents[1] / "data" / "realistic_manifest.csv"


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
    p = build_parser()                                   # artuv-bench's own parser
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
    sizes = {n: len(dl.select(rows, n)) for n in ("fam", "base-meshes", "misc", "realistic")}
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
    assert dl.manifest_text(dl.load_manifest(SHIPPED)) == SHIPPED.read_text()  # our writer round-trips it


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


# ------------------------------------------------------------------------------------------- realistic set

#: A few small realistic rows: a space in the path, an uppercase .DAE, an OBJ with its .mtl, a glTF with
#: its .bin (companions must come along), a GLB.
REALISTIC_FEW = [
    "artist/realistic/Field-Robotics-Lab+dave/models/dave_robot_models/models/glider_wave/mesh/"
    "Wave Glider-Umbilical.dae",
    "artist/realistic/aws-robotics+aws-robomaker-racetrack-world/models/aws_robomaker_racetrack_Column_01/"
    "meshes/aws_Column_01_visual.DAE",
    "artist/realistic/Farama-Foundation+Miniworld/miniworld/meshes/key.obj",
    "artist/realistic/Farama-Foundation+Miniworld/miniworld/meshes/key.mtl",
    "artist/realistic/godotengine+godot-demo-projects/3d/truck_town/town/tree/scene.gltf",
    "artist/realistic/godotengine+godot-demo-projects/3d/truck_town/town/tree/scene.bin",
    "artist/realistic/godotengine+godot-demo-projects/3d/kinematic_character/models/cube.glb",
]


def _realistic_rows(files=None):
    rows = dl.load_manifest(REALISTIC)
    if files is None:
        return rows
    by_file = {r["file"]: r for r in rows}
    assert set(files) <= set(by_file), sorted(set(files) - set(by_file))
    return [r for r in rows if r["file"] in set(files)]


def test_shipped_realistic_rows_are_all_pinned_and_in_set_realistic():
    rows = _realistic_rows()
    assert len(rows) == 348
    assert {r["role"] for r in rows} == {"mesh", "buffer", "material"}
    assert sum(r["role"] == "mesh" for r in rows) == 314
    # every row can be fetched and verified: fail loudly, naming each row that lacks something
    lacking = [(r["file"], [c for c in ("source_repo", "source_path", "commit", "sha256", "bytes") if not r[c]])
               for r in rows]
    assert [x for x in lacking if x[1]] == []
    bad = [r["file"] for r in rows if not (
        re.fullmatch(r"[\w.-]+/[\w.-]+", r["source_repo"]) and re.fullmatch(r"[0-9a-f]{40}", r["commit"])
        and re.fullmatch(r"[0-9a-f]{64}", r["sha256"]) and r["bytes"].isdigit() and int(r["bytes"]) > 0
        and not dl.missing_source(r))]
    assert bad == []
    # the layout mirrors the source: artist/realistic/<owner>+<name>/<source_path>
    assert [r["file"] for r in rows
            if r["file"] != f"artist/realistic/{r['source_repo'].replace('/', '+')}/{r['source_path']}"] == []
    assert len({r["file"] for r in rows}) == len(rows)
    # the default manifest holds them (after the top-level rows), in set realistic and in all
    everything = dl.load_manifest()
    assert everything[-len(rows):] == rows
    assert dl.select(everything, "realistic") == rows
    assert all(r in dl.select(everything, "all") for r in rows[:5] + rows[-5:])
    assert {dl.folder_of(r["file"]) for r in rows} == {dl.FOLDERS[0]}
    assert [r["file"] for r, _u, why in dl.plan("realistic") if why] == []
    # a companion never travels alone: each .bin / .mtl sits beside a model file of the set
    dirs = {str(Path(r["file"]).parent) for r in rows if r["role"] == "mesh"}
    assert [r["file"] for r in rows if r["role"] != "mesh" and str(Path(r["file"]).parent) not in dirs] == []


def test_realistic_source_urls_are_raw_github_at_the_pinned_commit_with_quoted_paths(monkeypatch):
    monkeypatch.delenv(dl.BASE_URL_ENV, raising=False)
    plan = dl.plan("realistic")
    urls = {r["file"]: u for r, u, _why in plan}
    raw = "https://raw.githubusercontent.com"
    sofa = "Models/GlamVelvetSofa/glTF-Binary/GlamVelvetSofa.glb"
    assert urls[f"artist/realistic/DRx3D+glTF-Sample-Assets-OLD/{sofa}"] == \
        f"{raw}/DRx3D/glTF-Sample-Assets-OLD/02d48689ce60c8799207f180ae324997e974c956/{sofa}"
    # a space is %20 (never '+' or a raw space); the rest of the path is kept as is
    assert urls[REALISTIC_FEW[0]] == (f"{raw}/Field-Robotics-Lab/dave/e54ea16bdaf7d6dbb466cf141846a03f284a44dd/"
                                      "models/dave_robot_models/models/glider_wave/mesh/Wave%20Glider-Umbilical.dae")
    # GitHub paths are case-sensitive: an uppercase .DAE stays uppercase
    assert urls[REALISTIC_FEW[1]] == (f"{raw}/aws-robotics/aws-robomaker-racetrack-world/"
                                      "ea90fdd9bac48344198f7cb3031dcb418a741064/models/"
                                      "aws_robomaker_racetrack_Column_01/meshes/aws_Column_01_visual.DAE")
    assert sum(u.endswith(".DAE") for u in urls.values()) == 88
    assert sum("%20" in u for u in urls.values()) == 4
    # every URL decodes back to exactly <repo>/<commit>/<path> and holds only URL-safe characters
    for r, u, _why in plan:
        assert u.startswith(raw + "/") and re.fullmatch(r"[A-Za-z0-9._~%/:-]+", u), u
        assert urllib.parse.unquote(u[len(raw):]) == f"/{r['source_repo']}/{r['commit']}/{r['source_path']}"
    # odd characters a path might hold are quoted segment by segment, '/' kept as the separator
    odd = {"file": "artist/realistic/x", "source_repo": "o/n", "commit": COMMIT, "sha256": "0" * 64,
           "source_path": "a b/c#d?e%f+g&h;i=j@k'l(m)n[o].DAE"}
    assert dl.file_url(odd, "http://h") == ("http://h/o/n/" + COMMIT + "/a%20b/c%23d%3Fe%25f%2Bg%26h%3Bi%3Dj%40k"
                                            "%27l%28m%29n%5Bo%5D.DAE")


def test_realistic_rows_download_from_loopback_with_their_companions(server, data, tmp_path):
    """Real realistic files, served as their repositories would serve them, restricted to a few rows."""
    rows = _realistic_rows(REALISTIC_FEW)
    cow = [r for r in dl.load_manifest(SHIPPED) if r["file"] == "fam/cow.obj"]
    for r in rows + cow:
        _publish(server, r, (data / r["file"]).read_bytes())
    out = tmp_path / "out"
    s = _get(["realistic"], out=out, manifest=rows + cow, base_url=server.base, jobs=3)
    assert s.ok and sorted(x.file for x in s.downloaded) == sorted(REALISTIC_FEW)
    for f in REALISTIC_FEW:
        got = out / f
        assert got.read_bytes() == (data / f).read_bytes()
        assert dl.sha256_file(got) == next(r["sha256"] for r in rows if r["file"] == f)
    assert not (out / "fam").exists() and not list(out.rglob("*.part"))
    # the server saw the quoted space and the uppercase extension
    assert ("/Field-Robotics-Lab/dave/e54ea16bdaf7d6dbb466cf141846a03f284a44dd/models/dave_robot_models/models/"
            "glider_wave/mesh/Wave%20Glider-Umbilical.dae") in server.requests
    assert any(p.endswith("/meshes/aws_Column_01_visual.DAE") for p in server.requests)
    # the folder keeps its own MANIFEST.csv (the shipped columns and line ends) and README; the top-level
    # MANIFEST.csv does not list it
    folder = out / "artist/realistic"
    assert (folder / "MANIFEST.csv").read_bytes() == dl.manifest_text(rows, "\r\n").encode()
    with open(folder / "MANIFEST.csv", newline="") as fh:
        assert list(csv.DictReader(fh)) == rows
    readme = (folder / "README.md").read_text()
    assert readme.startswith(dl.README_MARKER) and f"the {len(rows)} of the {len(rows)} known files" in readme
    assert "download realistic" in readme and "godotengine/godot-demo-projects" in readme
    with open(out / "MANIFEST.csv", newline="") as fh:
        assert list(csv.DictReader(fh)) == []
    assert "artist/realistic/" in (out / "README.md").read_text()
    # another set later: the top-level manifest gains it, the folder's stays as it was
    before = (folder / "MANIFEST.csv").read_bytes()
    s = _get(["fam"], out=out, manifest=rows + cow, base_url=server.base)
    assert s.ok and [x.file for x in s.downloaded] == ["fam/cow.obj"]
    with open(out / "MANIFEST.csv", newline="") as fh:
        assert [r["file"] for r in csv.DictReader(fh)] == ["fam/cow.obj"]
    assert (folder / "MANIFEST.csv").read_bytes() == before
    # the companions make the models load: the glTF finds its buffer, the OBJ its material
    import trimesh
    tree = trimesh.load(out / REALISTIC_FEW[4], force="scene", process=False)
    assert sum(len(g.faces) for g in tree.geometry.values()) > 0
    key = trimesh.load(out / REALISTIC_FEW[2], force="scene", process=False)
    assert sum(len(g.faces) for g in key.geometry.values()) > 0
    # a second run fetches nothing and leaves a README of one's own alone
    (folder / "README.md").write_text("# my notes\n")
    n = len(server.requests)
    s = _get(["realistic"], out=out, manifest=rows + cow, base_url=server.base)
    assert s.ok and len(s.skipped) == len(rows) and len(server.requests) == n
    assert (folder / "README.md").read_text() == "# my notes\n"


def test_git_lfs_pointer_is_reported_as_such(server, tmp_path):
    real = os.urandom(4000)
    r = _row("artist/realistic/o+n/big.dae", "o/n", "big.dae", real)
    _publish(server, r, b"version https://git-lfs.github.com/spec/v1\noid sha256:" + b"0" * 64 + b"\nsize 4000\n")
    s = _get(["realistic"], out=tmp_path / "out", manifest=[r], base_url=server.base)
    assert [x.file for x in s.failed] == [r["file"]] and "Git LFS pointer" in s.failed[0].reason
    assert not (tmp_path / "out" / r["file"]).exists()
    # nothing of the folder is present: no folder manifest or README is written
    assert not (tmp_path / "out/artist/realistic/MANIFEST.csv").exists()
    assert not (tmp_path / "out/artist/realistic/README.md").exists()


def test_shipped_realistic_manifest_equals_the_shared_folders_and_its_files(data):
    shared = data / "artist/realistic/MANIFEST.csv"
    assert REALISTIC.read_bytes() == shared.read_bytes()
    rows = _realistic_rows()
    assert dl.manifest_text(rows, "\r\n") == REALISTIC.read_bytes().decode()  # the folder writer round-trips
    # every listed file is in the shared folder with the manifest's size and sha256 ...
    wrong = [r["file"] for r in rows if not (data / r["file"]).is_file()
             or (data / r["file"]).stat().st_size != int(r["bytes"]) or dl.sha256_file(data / r["file"]) != r["sha256"]]
    assert wrong == []
    # ... and the folder holds nothing else besides its MANIFEST.csv and README.md
    on_disk = {p.relative_to(data).as_posix() for p in (data / "artist/realistic").rglob("*") if p.is_file()}
    assert on_disk - {r["file"] for r in rows} == {"artist/realistic/MANIFEST.csv", "artist/realistic/README.md"}
    # the top-level shipped manifest does not list the folder, as in the shared layout
    assert not dl.select(dl.load_manifest(SHIPPED), "realistic")
    # companions are complete: every external glTF buffer is listed
    files = {r["file"] for r in rows}
    for r in rows:
        if r["file"].endswith(".gltf"):
            doc = json.loads((data / r["file"]).read_text(encoding="utf-8"))
            for b in doc.get("buffers", []):
                uri = b.get("uri", "")
                if uri and not uri.startswith("data:"):
                    assert str(PurePosixPath(r["file"]).parent / urllib.parse.unquote(uri)) in files, (r["file"], uri)


def test_complete_realistic_download_rebuilds_the_shared_folder(data, tmp_path):
    """All 348 files from a file:// mirror laid out as <owner>/<name>/<commit>/<path> (symlinks into the
    shared folder): the folder's MANIFEST.csv comes out byte for byte the shared one."""
    rows = _realistic_rows()
    mirror = tmp_path / "mirror"
    for repo, commit in {(r["source_repo"], r["commit"]) for r in rows}:
        link = mirror.joinpath(*repo.split("/"), commit)
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(data / "artist/realistic" / repo.replace("/", "+"), target_is_directory=True)
    out = tmp_path / "out"
    try:
        s = _get(["realistic"], out=out, base_url=mirror.as_uri(), jobs=2)
        assert s.ok, s.format()
        assert len(s.downloaded) == 348 and sum(x.bytes for x in s.downloaded) == 119_104_459
        assert (out / "artist/realistic/MANIFEST.csv").read_bytes() == \
            (data / "artist/realistic/MANIFEST.csv").read_bytes()
        assert "the 348 of the 348 known files" in (out / "artist/realistic/README.md").read_text()
        assert "314 model files" in (out / "artist/realistic/README.md").read_text()
    finally:
        shutil.rmtree(out, ignore_errors=True)


def test_download_help_names_the_realistic_set():
    p = argparse.ArgumentParser(prog="artuv-bench")
    d = add_download_parser(p.add_subparsers(dest="command"))
    text = d.format_help()
    assert "artuv-bench download realistic" in text and "realistic" in text.split("sets:")[1]
    assert p.parse_args(["download", "realistic"]).sets == ["realistic"]
