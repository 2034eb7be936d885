"""Property tests: mutated files never break the loader; the island splitter partitions the faces.

(a) Byte mutations and truncations of a small valid GLB and OBJ, and value mutations of the GLB's
JSON, end in primitives that satisfy the loader's contract or in a :class:`MeshError`, never in
another exception, and quickly (hypothesis' deadline).
(b) On random triangle soups with random corner UVs (degenerate and duplicate faces included), the
islands are a partition of the faces, the same on every call, and as many as the connected
components of a face adjacency built pairwise (not as the splitter builds it).
"""
import copy
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from artuv_bench.geometry.islands import face_island_labels, split_islands
from artuv_bench.geometry import weld
from artuv_bench.io.loaders import load_object
from artuv_bench.geometry.mesh import Mesh, MeshError
from tests import hostile

pytestmark = pytest.mark.filterwarnings("ignore:string or file could not be read:DeprecationWarning")  # trimesh
FUZZ = settings(max_examples=60, deadline=3000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
LIMITS = {"max_faces": 2000, "max_file_bytes": 1 << 20}
GOOD_GLB = hostile.good_glb()
GOOD_DOC, GOOD_BIN = hostile.gltf_doc(*hostile.grid_mesh(3))
GOOD_OBJ = hostile.good_obj().encode()
INTERESTING = [0, 1, 2, 3, 4, 12, 20, 255, 2**16, 2**31 - 1, 2**31, 2**32 - 1]


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory(prefix="artuv-fuzz-") as tmp:
        for name, data in (("warm.glb", GOOD_GLB), ("warm.obj", GOOD_OBJ)):
            (Path(tmp) / name).write_bytes(data)
            load_object(Path(tmp) / name)  # imports and first-call costs stay out of the deadline
        yield Path(tmp)


def check_load(path: Path) -> None:
    """The loader's contract: valid primitives, or a MeshError with a reason (anything else fails)."""
    try:
        prims = load_object(path, **LIMITS)
    except MeshError as exc:
        assert exc.reason and isinstance(exc.reason, str)
        return
    assert sum(len(p.F) for p in prims) > 0
    for p in prims:  # (a primitive whose faces were all degenerate stays, with no faces)
        assert np.isfinite(p.V).all() and (not len(p.F) or 0 <= p.F.min() and p.F.max() < len(p.V))
        if p.has_uv:
            assert np.isfinite(p.UV).all() and p.FUV.shape == p.F.shape
            assert not len(p.F) or 0 <= p.FUV.min() and p.FUV.max() < len(p.UV)


@st.composite
def mutated(draw, base: bytes) -> bytes:
    b = bytearray(base)
    for _ in range(draw(st.integers(0, 6))):
        if draw(st.booleans()):
            b[draw(st.integers(0, len(b) - 1))] = draw(st.integers(0, 255))
        else:  # a little-endian word: GLB lengths, types, versions
            pos = 4 * draw(st.integers(0, len(b) // 4 - 1))
            b[pos:pos + 4] = draw(st.sampled_from(INTERESTING)).to_bytes(4, "little")
    if draw(st.booleans()):
        del b[draw(st.integers(0, len(b))):]
    return bytes(b)


def leaves(obj, path=()):
    """Paths to every value in a JSON document (containers included)."""
    yield path
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for k, v in items:
        yield from leaves(v, path + (k,))


PATHS = [p for p in leaves(GOOD_DOC) if p]
JSON_VALUES = st.one_of(st.sampled_from(INTERESTING + [-1, 2**40, 0.5, None, True, "", "x", [], {}]),
                        st.integers(-5, 3000), st.sampled_from(["../x.bin", "http://127.0.0.1:9/b",
                                                                "data:;base64,AAAA", "data:;base64,@@",
                                                                "buffer.bin", "/etc/passwd"]),
                        st.just("DELETE"))


@st.composite
def mutated_doc(draw) -> bytes:
    doc = copy.deepcopy(GOOD_DOC)
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(PATHS))
        parent = doc
        try:
            for k in path[:-1]:
                parent = parent[k]
            value = draw(JSON_VALUES)
            if value == "DELETE":
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced the container
    data = bytearray(GOOD_BIN)
    if draw(st.booleans()):  # a float in the buffer: NaN, Inf, huge, or an index past the end
        pos = 4 * draw(st.integers(0, len(data) // 4 - 1))
        data[pos:pos + 4] = draw(st.sampled_from([b"\x00\x00\xc0\x7f", b"\x00\x00\x80\x7f", b"\xff\xff\x7f\x7f",
                                                  (999).to_bytes(4, "little")]))
    return hostile.glb(json.dumps(doc).encode(), bytes(data))


OBJ_LINES = st.one_of(
    st.tuples(st.integers(-20, 20), st.integers(-20, 20), st.integers(-20, 20)).map(
        lambda t: "f " + " ".join(map(str, t))),
    st.tuples(st.integers(-20, 20), st.integers(-20, 20), st.integers(-20, 20), st.integers(-20, 20)).map(
        lambda t: f"f {t[0]}/{t[1]} {t[2]}/{t[3]} {t[0]}/{t[3]}"),
    st.tuples(st.sampled_from(["0", "1", "-2.5", "nan", "inf", "-inf", "1e308", "x"]),
              st.sampled_from(["0", "1", "0.5"])).map(lambda t: f"v {t[0]} {t[1]} 0"),
    st.sampled_from(["vt 0.5 nan", "vt 2 2", "vn 0 0 1", "f", "f 1/2/3/4 5", "o part", "mtllib ../../etc/passwd",
                     "usemtl x", "#", "", "g", "f 1//1 2//1 3//1", "\x00\xff"]),
)


@st.composite
def mutated_obj(draw) -> bytes:
    lines = GOOD_OBJ.decode().splitlines()
    for _ in range(draw(st.integers(1, 5))):
        i = draw(st.integers(0, len(lines)))
        op = draw(st.sampled_from(["insert", "replace", "delete"]))
        if op == "insert" or not lines:
            lines.insert(i, draw(OBJ_LINES))
        elif op == "replace":
            lines[min(i, len(lines) - 1)] = draw(OBJ_LINES)
        else:
            del lines[min(i, len(lines) - 1)]
    return "\n".join(lines).encode("utf-8", "surrogateescape")


@FUZZ
@given(data=mutated(GOOD_GLB))
def test_mutated_glb_bytes_load_or_raise_mesh_error(folder, data):
    (folder / "m.glb").write_bytes(data)
    check_load(folder / "m.glb")


@FUZZ
@given(data=mutated_doc())
def test_mutated_glb_json_loads_or_raises_mesh_error(folder, data):
    (folder / "j.glb").write_bytes(data)
    check_load(folder / "j.glb")


@FUZZ
@given(data=mutated(GOOD_OBJ))
def test_mutated_obj_bytes_load_or_raise_mesh_error(folder, data):
    (folder / "m.obj").write_bytes(data)
    check_load(folder / "m.obj")


@FUZZ
@given(data=mutated_obj())
def test_mutated_obj_lines_load_or_raise_mesh_error(folder, data):
    (folder / "l.obj").write_bytes(data)
    check_load(folder / "l.obj")


# ------------------------------------------------------------------------------------ island splitter

@st.composite
def soups(draw) -> tuple[Mesh, float]:
    n = draw(st.integers(3, 10))
    m = draw(st.integers(1, 24))
    # positions on a small grid: equal positions (welded together) and -0.0 happen
    V = np.array(draw(st.lists(st.tuples(*[st.sampled_from([0.0, -0.0, 1.0, 2.0])] * 3), min_size=n, max_size=n)))
    F = np.array(draw(st.lists(st.tuples(*[st.integers(0, n - 1)] * 3), min_size=m, max_size=m)))  # degenerate too
    if draw(st.booleans()):  # duplicate faces, with their corner UVs or others
        F = np.concatenate([F, F[: draw(st.integers(1, m))]])
    corner_uv = np.array(draw(st.lists(st.sampled_from([0.0, -0.0, -1e-9, 0.25, 0.5, 0.5 + 1e-9]), min_size=6 * len(F),
                                       max_size=6 * len(F)))).reshape(-1, 3, 2)
    mesh = Mesh(V, F, corner_uv.reshape(-1, 2), np.arange(3 * len(F)).reshape(-1, 3))
    return mesh, draw(st.sampled_from([0.0, 1e-6]))


def reference_components(mesh: Mesh, uv_tol: float) -> int:
    """Connected components of the faces, adjacency built pair by pair in Python.

    Two faces touch when an edge of one and an edge of the other have the same two (welded position,
    UV) ends.  An edge's ends are unordered when their positions differ; an edge whose ends weld to
    one position (a degenerate face) keeps its corner order, as the splitter does.
    """
    index, _ = weld(mesh.V)
    pos = index[mesh.F]
    uv = mesh.corner_uv
    uv = np.round(uv / uv_tol) if uv_tol > 0 else uv + 0.0
    def edges(f):
        out = set()
        for k in range(3):
            a = (int(pos[f, k]), tuple(uv[f, k]))
            b = (int(pos[f, (k + 1) % 3]), tuple(uv[f, (k + 1) % 3]))
            out.add((a, b) if a[0] <= b[0] else (b, a))
        return out
    E = [edges(f) for f in range(len(mesh.F))]
    rows, cols = zip(*[(i, j) for i in range(len(E)) for j in range(i + 1, len(E)) if E[i] & E[j]] or [(0, 0)])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(E), len(E)))
    return connected_components(g, directed=False)[0]


@settings(max_examples=80, deadline=2000, derandomize=True, database=None)
@given(soup=soups())
def test_islands_partition_the_faces_like_an_independent_component_count(soup):
    mesh, uv_tol = soup
    islands = split_islands(mesh, uv_tol=uv_tol)
    faces = np.concatenate([isl.faces for isl in islands])
    assert np.array_equal(np.sort(faces), np.arange(len(mesh.F)))  # every face in exactly one island
    assert len(islands) == reference_components(mesh, uv_tol)
    again = split_islands(mesh, uv_tol=uv_tol)
    assert len(again) == len(islands)
    for a, b in zip(islands, again):  # deterministic, to the byte
        assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("V", "F", "UV", "faces"))
    assert [int(isl.faces[0]) for isl in islands] == sorted(int(isl.faces.min()) for isl in islands)
    for isl in islands:  # each island mesh reproduces its faces' positions and UVs
        assert np.array_equal(isl.V[isl.F], mesh.V[mesh.F[isl.faces]])
        if uv_tol == 0:
            assert np.array_equal(isl.UV[isl.F], mesh.corner_uv[isl.faces])
    index, _ = weld(mesh.V)
    labels = face_island_labels(index[mesh.F], mesh.corner_uv, uv_tol)
    assert [set(np.flatnonzero(labels == k)) for k in range(len(islands))] == [set(i.faces) for i in islands]
