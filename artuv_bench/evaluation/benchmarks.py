"""Benchmarks as validated data: name, version, pinned meshes, protocol, main metric.

- ``fam``: the 15 FAM shapes (geometry only); protocol ``full`` (the method cuts
  and flattens).  The paper reports distortion, runtime and fragments.
- ``artuv``: an ArtUV-200K-style test set: ``n`` artist-UV objects of the
  base-mesh corpus chosen by a fixed hash of their content (see
  :func:`artuv_split`), protocol ``given_seams`` (the artist's islands are the
  charts).  The paper reports distortion, utilization and an artist-level user
  study (we report measurable proxies instead).
- ``custom``: any folder of meshes, either protocol.

Mesh lists and sha256 come from the packaged manifest (``artuv_bench/data/manifest.csv``,
the same file as the data root's ``MANIFEST.csv``); a data root is checked
against them before a run.
"""
from __future__ import annotations

import csv
import hashlib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..geometry.mesh import Mesh

PROTOCOLS = ("full", "given_seams")
SPLIT_SALT = "artuv-bench/artuv-test/v1"


_HASHED: dict[tuple, str] = {}  # (path, size, mtime, inode) -> sha256, see file_sha256


def file_sha256(path: str | Path) -> str:
    """:func:`artuv_bench.io.store.sha256_file`, read once per process for a file whose size and
    modification time have not changed (a custom benchmark hashes its files when it is made, and
    its validation before an evaluation would read them all again)."""
    from ..io.store import sha256_file

    st = Path(path).stat()
    key = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns, st.st_ino)
    if key not in _HASHED:
        _HASHED[key] = sha256_file(path)
    return _HASHED[key]


@dataclass(frozen=True)
class BenchmarkMesh:
    name: str
    file: str          # relative to the data root (or absolute for custom benchmarks)
    sha256: str
    license: str = ""


@dataclass(frozen=True)
class Benchmark:
    name: str
    version: str
    protocol: str
    main_metric: str
    meshes: tuple[BenchmarkMesh, ...]
    description: str = ""
    packer: str = "xatlas"
    reported_metrics: tuple[str, ...] = ()
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}")
        names = [m.name for m in self.meshes]
        if len(set(names)) != len(names):
            raise ValueError(f"benchmark {self.name}: mesh names are not unique")

    def path(self, mesh: BenchmarkMesh, data_root: Path | None) -> Path:
        p = Path(mesh.file)
        return p if p.is_absolute() else Path(data_root or ".") / p

    def validate(self, data_root: Path | None) -> list[str]:
        """Problems with the local files (missing, wrong hash); empty when all is well."""
        problems = []
        for m in self.meshes:
            p = self.path(m, data_root)
            if not p.is_file():
                problems.append(f"{m.name}: {p} is missing")
            elif m.sha256 and file_sha256(p) != m.sha256:
                problems.append(f"{m.name}: {p} does not match the pinned sha256")
        return problems

    def summary(self) -> dict:
        return {"name": self.name, "version": self.version, "protocol": self.protocol,
                "main_metric": self.main_metric, "packer": self.packer, "meshes": len(self.meshes),
                "mesh_sha256": {m.name: m.sha256 for m in self.meshes},
                "mesh_files": {m.name: m.file for m in self.meshes}, "description": self.description}


def manifest_rows() -> list[dict]:
    with resources.files("artuv_bench.data").joinpath("manifest.csv").open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def fam() -> Benchmark:
    rows = [r for r in manifest_rows() if r["file"].startswith("fam/") and r["role"] == "mesh"]
    meshes = tuple(BenchmarkMesh(Path(r["file"]).stem, r["file"], r["sha256"], r["license"])
                   for r in sorted(rows, key=lambda r: r["file"]))
    return Benchmark(
        "fam", "1", "full", "distortion", meshes,
        "FAM benchmark shapes (closest public versions; see the data README); no seams given",
        packer="xatlas", reported_metrics=("distortion", "runtime_s", "fragments"))


def artuv_split(rows: list[dict], n: int) -> list[dict]:
    """The ``n`` objects with the smallest ``sha256(SPLIT_SALT + ':' + file sha256)``.

    Fixed by content, independent of file names and of the order of the corpus;
    models must not train on these objects (see :func:`artuv_test_objects`).
    """
    def rank(r):
        return hashlib.sha256(f"{SPLIT_SALT}:{r['sha256']}".encode()).hexdigest()
    return sorted(rows, key=rank)[:n]


def _artist_rows() -> list[dict]:
    return [r for r in manifest_rows() if r["file"].startswith("artist/base-meshes/") and r["role"] == "mesh"]


def artuv(n: int = 100) -> Benchmark:
    chosen = artuv_split(_artist_rows(), n)
    meshes = tuple(BenchmarkMesh(r["object"], r["file"], r["sha256"], r["license"])
                   for r in sorted(chosen, key=lambda r: r["object"]))
    return Benchmark(
        "artuv", f"1-n{n}", "given_seams", "distortion_scale_free", meshes,
        f"{n} artist-UV base meshes chosen by a salted content hash; the artist's UV islands are the charts",
        packer="xatlas", reported_metrics=("distortion", "utilization", "artist_level"),
        extra={"split_salt": SPLIT_SALT})


def artuv_test_objects(n: int = 100) -> set[str]:
    """sha256 of every artuv-benchmark test object (training code asserts it excludes them)."""
    return {r["sha256"] for r in artuv_split(_artist_rows(), n)}


#: realistic test meshes at most this heavy (evaluation time; the corpus median is about 1,000 faces)
REAL_MAX_FACES = 20000


def _realistic_rows() -> list[dict]:
    """The realistic corpus's meshes whose every primitive has UVs, at most :data:`REAL_MAX_FACES` faces."""
    with resources.files("artuv_bench.data").joinpath("realistic_manifest.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return [r for r in rows if r["role"] == "mesh" and r["uv_loaded"] == "all"
            and 0 < int(r["faces"] or 0) <= REAL_MAX_FACES]


def artuv_real(n: int = 40) -> Benchmark:
    """The realistic tier: ``n`` realistic artist models (furniture, props, buildings, vehicles)."""
    chosen = artuv_split(_realistic_rows(), n)
    meshes = tuple(BenchmarkMesh(r["object"].replace("/", "__"), r["file"], r["sha256"], r["license"])
                   for r in sorted(chosen, key=lambda r: r["object"]))
    return Benchmark(
        "artuv-real", f"1-n{n}", "given_seams", "distortion_scale_free", meshes,
        f"{n} realistic artist-UV models (at most {REAL_MAX_FACES} faces, UVs on every primitive) chosen by a "
        "salted content hash; the artist's UV islands are the charts",
        packer="xatlas", reported_metrics=(), extra={"split_salt": SPLIT_SALT, "max_faces": REAL_MAX_FACES})


def artuv_real_test_objects(n: int = 40) -> set[str]:
    """sha256 of every artuv-real test object."""
    return {r["sha256"] for r in artuv_split(_realistic_rows(), n)}


def all_test_objects() -> set[str]:
    """sha256 of the test objects of every benchmark with a held-out split (what training excludes)."""
    return artuv_test_objects() | artuv_real_test_objects()


#: benchmarks with a held-out test split of artist objects, by name
TEST_SPLITS = {"artuv": artuv_test_objects, "artuv-real": artuv_real_test_objects}


def excluded_objects(names) -> dict[str, str]:
    """``sha256 -> benchmark name`` of the test objects of the named benchmarks (curation leaves them out)."""
    out: dict[str, str] = {}
    for name in names:
        if name not in TEST_SPLITS:
            raise ValueError(f"unknown benchmark {name!r} in ingest.exclude_benchmarks; choose from {sorted(TEST_SPLITS)}")
        for sha in TEST_SPLITS[name]():
            out.setdefault(sha, name)
    return out


def custom(folder: str | Path, protocol: str = "full", name: str = "custom") -> Benchmark:
    from ..io.loaders import FORMATS
    from ..io.sources import walk_files

    folder = Path(folder).resolve()
    files = [p for p in walk_files(folder) if p.suffix.lower() in FORMATS and p.is_file()]  # symlinks followed
    meshes = tuple(BenchmarkMesh(p.relative_to(folder).with_suffix("").as_posix().replace("/", "__"), str(p),
                                 file_sha256(p)) for p in files)
    digest = hashlib.sha256("".join(m.sha256 for m in meshes).encode()).hexdigest()[:12]
    return Benchmark(name, digest, protocol, "distortion", meshes, f"meshes under {folder}",
                     packer="xatlas")


BENCHMARKS = {"fam": fam, "artuv": artuv, "artuv-real": artuv_real}


#: third-party benchmarks: entry points whose value is a factory returning a :class:`Benchmark`
ENTRY_POINT_GROUP = "artuv_bench.benchmarks"


def plugin_benchmarks() -> dict:
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name not in BENCHMARKS}


def get_benchmark(name: str, **kw) -> Benchmark:
    if name in BENCHMARKS:
        return BENCHMARKS[name](**kw)
    plugins = plugin_benchmarks()
    if name in plugins:
        bench = plugins[name].load()(**kw)
        if not isinstance(bench, Benchmark) or bench.name != name:
            raise ValueError(f"benchmark plugin {name!r} must return a Benchmark named {name!r}")
        return bench
    raise ValueError(f"unknown benchmark {name!r}; choose from {sorted(BENCHMARKS) + sorted(plugins)} or 'custom'")


def load_mesh(path: Path) -> Mesh:
    """All primitives of a file merged into one mesh (UVs kept when every primitive has them)."""
    from ..io.loaders import load_object

    prims = load_object(path)
    offs = np.cumsum([0] + [len(p.V) for p in prims])
    V = np.concatenate([p.V for p in prims])
    F = np.concatenate([p.F + o for p, o in zip(prims, offs)])
    if all(p.has_uv for p in prims):
        uoffs = np.cumsum([0] + [len(p.UV) for p in prims])
        UV = np.concatenate([p.UV for p in prims])
        FUV = np.concatenate([p.FUV + o for p, o in zip(prims, uoffs)])
        return Mesh(V, F, UV, FUV, name=path.stem)
    return Mesh(V, F, name=path.stem)
