"""Blender's Minimum Stretch (SLIM) through ``bpy``: one chart per call, or many charts in one call.

``bpy`` is imported on first use, once per process, and the scene is reset to
factory settings with no objects.  Each chart is built (with ``foreach_set``) into the one
mesh of one reused object, emptied first by ``clear_geometry`` (see :func:`_holder`), is
unwrapped in edit mode and read back per loop.  Blender reports a failed unwrap only as a console warning
and still returns ``{'FINISHED'}``: :func:`..check_uv` catches what it leaves.

Operators are called through :func:`operator`, without the view-layer updates ``bpy.ops``
wraps around every call (see there).
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import UnwrapError, require

_BPY = None       # the module, once the scene is reset
_OPS_CALL = None  # _bpy.ops.call (None where it is missing), looked up with the module


def _clean_inherited_path() -> None:
    """Drop Blender's script folders from ``sys.path`` before the first ``import bpy``.

    A parent process that imported ``bpy`` has them on its path, and loky hands
    that path to its workers; there ``scripts/modules/bpy`` would shadow the real
    module and fail with "No module named '_bpy'".
    """
    import sys

    if "bpy" not in sys.modules:
        def blenders(p: str) -> bool:
            p = p.replace("\\", "/")
            return "/scripts/" in p and ("/bpy/" in p or "blender" in p.lower())

        sys.path[:] = [p for p in sys.path if not blenders(p)]


def _bpy():
    global _BPY, _OPS_CALL
    if _BPY is None:
        _clean_inherited_path()
        bpy = require("bpy", "Blender's UV operators (Minimum Stretch, the Blender methods, the concave packer)")
        bpy.ops.wm.read_factory_settings(use_empty=True)
        _OPS_CALL = _raw_call()
        _BPY = bpy
    return _BPY


def operator(idname: str, **props) -> set:
    """Call the operator ``idname`` (``"uv.unwrap"``) as ``bpy.ops.uv.unwrap(**props)`` does, without
    the depsgraph evaluation of the view layer that ``bpy.ops`` runs before and after every call.

    Nothing here reads evaluated data: the operators work on the original mesh (the edit-mode
    BMesh) and the UVs are read from the original mesh, so those evaluations only cost time: a
    mesh swapped onto the object made the first one rebuild the depsgraph's relations and evaluate
    the new mesh, and the one after leaving edit mode evaluated a mesh about to be deleted.  They
    were a quarter of the per-island loop at 10 iterations (the 12,598 base-mesh islands: 34.4 s
    with them, 26.2 s without), and without them every unwrap-stage row is the same bit for bit
    (all 31,024 curated islands of the base and realistic corpora), as are the Blender methods and
    the concave packer on five FAM meshes (``tests/test_unwrap.py`` checks real islands, Smart
    Project, Angle Based and the packer against ``bpy.ops``).  ``_bpy.ops.call`` is the function
    ``bpy.ops`` itself calls; where it is missing, ``bpy.ops`` is used.
    """
    bpy = _bpy()
    if _OPS_CALL is None:
        module, name = idname.split(".")
        return getattr(getattr(bpy.ops, module), name)(**props)
    return _OPS_CALL(idname, props)


def _raw_call():
    try:
        from _bpy import ops
    except ImportError:
        return None
    return getattr(ops, "call", None)


def build_mesh(bpy, V: np.ndarray, F: np.ndarray, name: str = "chart", me=None):
    """A mesh of ``V (n,3)``, ``F (m,3)``: a new one named ``name``, or ``me`` emptied and refilled.

    Positions and corner vertices are written through their attributes (``position``,
    ``.corner_vert``), which take the array as it is; ``vertices.foreach_set("co")`` and
    ``loops.foreach_set("vertex_index")`` write the same values item by item (for a chart of 150
    triangles: 3 and 3.5 us against 13 and 56 us).  Face offsets need only ``loop_start``: the last
    offset is the loop count, so every ``loop_total`` is then 3.  The mesh is the same, array for
    array (``tests/test_unwrap.py``).  Blender marks added elements selected.
    """
    if me is None:
        me = bpy.data.meshes.new(name)
    else:
        me.clear_geometry()  # every element and attribute (UV layers, seams) goes; the datablock stays
    me.vertices.add(len(V))
    me.loops.add(F.size)
    me.polygons.add(len(F))
    co = np.ascontiguousarray(V, dtype=np.float32).ravel()
    corners = np.ascontiguousarray(F, dtype=np.int32).ravel()
    position, corner_vert = me.attributes.get("position"), me.attributes.get(".corner_vert")
    if position is not None and corner_vert is not None and len(position.data) == len(V) \
            and len(corner_vert.data) == F.size:
        position.data.foreach_set("vector", co)
        corner_vert.data.foreach_set("value", corners)
    else:  # (an element count Blender did not take, or a Blender without these names)
        me.vertices.foreach_set("co", co)
        me.loops.foreach_set("vertex_index", corners)
    me.polygons.foreach_set("loop_start", _loop_starts(len(F)))
    me.update(calc_edges=True)
    return me


_STARTS = np.zeros(0, dtype=np.int32)


def _loop_starts(m: int) -> np.ndarray:
    """``loop_start`` ``0, 3, 6, ...`` of ``m`` triangles: a view of an array kept for the largest mesh
    so far, not a new array per chart."""
    global _STARTS
    if len(_STARTS) < m:
        _STARTS = np.arange(0, 3 * max(m, 2 * len(_STARTS), 1024), 3, dtype=np.int32)
    return _STARTS[:m]


def _holder(bpy):
    """One scene object, active and selected, reused for every chart with its one mesh.

    Each chart is built into that mesh (:func:`build_mesh` with ``me``), so no mesh is made,
    swapped onto the object and deleted per chart.  That was 4% of the per-island loop at 10
    iterations (base-mesh islands: 0.58 s deleting meshes, 0.15 s swapping, against 0.13 s
    emptying one), and the UVs are the same bit for bit on all 31,024 curated islands of the
    base and realistic corpora.  Looked up by name, so a scene reset elsewhere only makes a new one.
    """
    ob = bpy.data.objects.get("artuv_chart")
    if ob is None:
        ob = bpy.data.objects.new("artuv_chart", bpy.data.meshes.new("artuv_chart"))
        bpy.context.scene.collection.objects.link(ob)
    layer = bpy.context.view_layer.objects
    if layer.active != ob:
        layer.active = ob
    if not ob.select_get():
        ob.select_set(True)
    return ob


def uv_operator(V: np.ndarray, F: np.ndarray, operate, *, seams: np.ndarray | None = None,
                loop_uv: np.ndarray | None = None) -> np.ndarray:
    """Run UV operators on the chart mesh, built from ``V (n,3)``, ``F (m,3)``, in edit mode, everything selected.

    ``operate(bpy)`` calls the operators; ``seams`` (``(s, 2)`` vertex pairs) are
    marked as seams, ``loop_uv (3m, 2)`` preloads the UV layer.  Returns the
    layer's UVs per loop, ``(3m, 2) float64`` (loop ``3f + c`` is corner ``c`` of face ``f``).
    Raises :class:`UnwrapError` ``blender_mesh_invalid`` if Blender changed the counts.
    """
    bpy = _bpy()
    ob = _holder(bpy)
    try:
        me = _chart_mesh(bpy, V, F, ob.data, seams, loop_uv)
        operator("object.mode_set", mode="EDIT")
        operator("mesh.select_all", action="SELECT")
        operate(bpy)
        operator("object.mode_set", mode="OBJECT")
        out = np.zeros(2 * len(me.loops), dtype=np.float32)
        me.uv_layers.active.data.foreach_get("uv", out)
    finally:
        if ob.mode != "OBJECT":
            operator("object.mode_set", mode="OBJECT")
    return out.reshape(-1, 2).astype(np.float64)


def _chart_mesh(bpy, V: np.ndarray, F: np.ndarray, me, seams: np.ndarray | None = None,
                loop_uv: np.ndarray | None = None):
    """``me`` refilled with the chart (:func:`build_mesh`), its ``seams`` marked and a ``UVMap`` layer
    (preloaded with ``loop_uv``); :class:`UnwrapError` ``blender_mesh_invalid`` if Blender changed
    the counts."""
    me = build_mesh(bpy, V, F, me=me)
    if len(me.vertices) != len(V) or len(me.polygons) != len(F):
        raise UnwrapError("blender_mesh_invalid", "Blender changed the vertex or face count")
    if seams is not None and len(seams):
        from ..geometry.charts import edge_keys
        ev = np.zeros(2 * len(me.edges), dtype=np.int32)
        me.edges.foreach_get("vertices", ev)
        me.edges.foreach_set("use_seam", np.isin(edge_keys(ev, len(V)), edge_keys(seams, len(V))))
    me.uv_layers.new(name="UVMap")
    if loop_uv is not None:
        me.uv_layers.active.data.foreach_set("uv", np.ascontiguousarray(loop_uv, dtype=np.float32).ravel())
    return me


def _minimum_stretch_props(iterations: int) -> dict:
    """The ``uv.unwrap`` properties of every Minimum Stretch solve (one chart per call or per turn)."""
    return dict(method="MINIMUM_STRETCH", iterations=int(iterations), margin=0.0, fill_holes=False,
                correct_aspect=False)


def _timed_minimum_stretch(iterations: int, timing: dict):
    """The ``operate`` of :func:`uv_operator` for Minimum Stretch: one ``bpy.ops.uv.unwrap``, its
    seconds stored in ``timing["s"]``."""
    props = _minimum_stretch_props(iterations)

    def operate(bpy):
        t0 = time.perf_counter()
        operator("uv.unwrap", **props)
        timing["s"] = time.perf_counter() - t0
    return operate


def minimum_stretch(V: np.ndarray, F: np.ndarray, iterations: int = 10) -> tuple[np.ndarray, float]:
    """Unwrap one chart; returns ``(uv (n, 2), seconds inside bpy.ops.uv.unwrap)``.

    The chart is a mesh of its own, so its boundary (the island boundary) is the
    only cut Blender sees; no interior edge is a seam.
    """
    timing = {}
    loop_uv = uv_operator(V, F, _timed_minimum_stretch(iterations, timing))
    return _vertex_uv_checked(len(V), np.asarray(F), loop_uv), timing["s"]


def minimum_stretch_each(charts: list[tuple[np.ndarray, np.ndarray]], iterations: int = 10) -> list:
    """:func:`minimum_stretch` of every chart ``(V, F)``, in order: per chart ``(uv (n, 2), seconds
    inside bpy.ops.uv.unwrap, seconds of its whole call)``, or the exception its call raised (a
    failed call does not stop the others).

    The solves are :func:`loop_uvs_each` (one ``uv.unwrap`` per chart, with the chart as the whole
    edit mesh, as in :func:`minimum_stretch`); the per-loop UVs of all charts are then gathered to
    their vertices and checked for a vertex with two UVs in one pass (:func:`vertex_uvs`), which
    gives each chart the bits and the verdict of its own pass.
    """
    loops, out = loop_uvs_each(charts, iterations)
    done = [i for i, lu in enumerate(loops) if not isinstance(lu, Exception)]
    uvs = vertex_uvs([charts[i] for i in done], [loops[i] for i in done])
    res = list(loops)
    for i, uv in zip(done, uvs):
        res[i] = uv if isinstance(uv, Exception) else (uv, *out[i])
    return res


def loop_uvs_each(charts: list[tuple[np.ndarray, np.ndarray]], iterations: int = 10) -> tuple[list, list]:
    """One Minimum Stretch ``uv.unwrap`` per chart ``(V, F)``, in order, with edit mode entered once:
    ``(loop UVs, times)``, per chart its UVs per loop ``(3m, 2) float64`` (what :func:`uv_operator`
    returns) or the exception raised instead, and ``(seconds inside uv.unwrap, seconds of its whole
    turn)``.

    :func:`uv_operator` enters edit mode and leaves it for every chart: the mesh is converted to
    the edit BMesh on the way in and back on the way out.  Here the holder stays in edit mode and
    each chart is put into its edit BMesh by the same conversion, ``BMesh.from_mesh`` of the chart
    built (as there) into a scratch mesh, after ``BMesh.clear``; the UVs come back by
    ``BMesh.to_mesh`` into a second scratch mesh.  The unwrap sees the same BMesh, so every chart's
    UVs are those of :func:`uv_operator` bit for bit (``tests/test_unwrap.py``; all 31,024 curated
    islands of the base and realistic corpora at 10 iterations, docs/performance.md).  Blender
    selects the elements it adds, so the chart is selected without ``mesh.select_all``; the first
    chart of each call checks that (see :data:`_SELECT_ALL`).

    Per chart at 10 iterations (3,000 realistic islands): 0.16-0.19 ms outside ``uv.unwrap``,
    against 0.27-0.31 ms for :func:`uv_operator` (which stays the one-chart path: the convergence
    rounds, the Blender methods, the packer).
    """
    bpy = _bpy()
    import bmesh

    ob = _holder(bpy)
    src, dst = _scratch(bpy, "artuv_chart_in"), _scratch(bpy, "artuv_chart_out")
    props = _minimum_stretch_props(iterations)
    clock, from_edit_mesh, update_edit_mesh = time.perf_counter, bmesh.from_edit_mesh, bmesh.update_edit_mesh
    edit = ob.data
    loops, times = [], []
    select = _SELECT_ALL  # whether each chart needs mesh.select_all (None: as the first chart shows)
    try:
        operator("object.mode_set", mode="EDIT")
    except Exception as exc:  # noqa: BLE001 (no chart can be unwrapped: each gets the reason)
        return [exc] * len(charts), [(0.0, 0.0)] * len(charts)
    try:
        for V, F in charts:
            t0 = clock()
            s = 0.0
            try:
                me = _chart_mesh(bpy, V, F, src)
                bm = from_edit_mesh(edit)
                bm.clear()
                bm.from_mesh(me)
                update_edit_mesh(edit, loop_triangles=True, destructive=True)
                if select is None:  # the first chart: are added faces selected, as Blender makes them?
                    select = not all(f.select for f in bm.faces)
                if select:
                    operator("mesh.select_all", action="SELECT")
                t1 = clock()
                operator("uv.unwrap", **props)
                s = clock() - t1
                bm.to_mesh(dst)
                uv = dst.attributes["UVMap"].data
                out = np.zeros(2 * len(uv), dtype=np.float32)
                uv.foreach_get("vector", out)
                loops.append(out.reshape(-1, 2).astype(np.float64))
            except Exception as exc:  # noqa: BLE001 (returned, for the caller to record)
                loops.append(exc)
            times.append((s, clock() - t0))
    finally:
        if ob.mode != "OBJECT":
            operator("object.mode_set", mode="OBJECT")
    return loops, times


#: whether :func:`loop_uvs_each` selects each chart with ``mesh.select_all``; None: only where the
#: first chart's added faces are not already selected (Blender 5.0.1 selects elements it adds)
_SELECT_ALL = None


def _scratch(bpy, name: str):
    """A mesh datablock of no object, looked up by name (a scene reset elsewhere only makes a new one)."""
    me = bpy.data.meshes.get(name)
    return me if me is not None else bpy.data.meshes.new(name)


def vertex_uvs(charts: list, loop_uvs: list) -> list:
    """Per chart ``(V (n, 3), F (m, 3))`` and its loop UVs ``(3m, 2)``: the UV of each vertex ``(n, 2)``
    (the last of its loops), or the :class:`UnwrapError` ``blender_split_vertex`` when one of its
    loops is more than 1e-6 away from it (the chart is not a disk for Blender), or the exception
    the gathering raised (an index outside the chart).

    Charts whose faces index their own vertices, none empty, are done in one pass over all of
    them: each value is per loop or per vertex and the largest gap per chart is exact, so each
    chart gets the bits and the verdict of its own pass, which the others get one by one.
    """
    from ..geometry import faces_inside

    out: list = [None] * len(charts)
    faces = [np.asarray(F) for _, F in charts]
    inside = faces_inside(faces, [len(V) for V, _ in charts])
    together = []
    for i, ((V, _), F, lu) in enumerate(zip(charts, faces, loop_uvs)):
        if inside[i] and len(lu) == F.size:
            together.append(i)
            continue
        try:  # one by one: an empty chart, or one whose gathering raises
            out[i] = _vertex_uv_checked(len(V), F, lu)
        except Exception as exc:  # noqa: BLE001 (returned, for the caller to record)
            out[i] = exc
    if together:
        n = np.array([len(charts[i][0]) for i in together], dtype=np.int64)
        m3 = np.array([faces[i].size for i in together], dtype=np.int64)
        at = np.r_[0, np.cumsum(n)]
        gF = np.concatenate([faces[i].reshape(-1) + o for i, o in zip(together, at[:-1].tolist())])
        L = np.concatenate([loop_uvs[i] for i in together])
        uv = np.zeros((int(at[-1]), 2))
        uv[gF] = L
        gap = np.maximum.reduceat(np.abs(uv[gF] - L).max(axis=1), np.r_[0, np.cumsum(m3)[:-1]]).tolist()
        bounds = at.tolist()
        for k, i in enumerate(together):
            out[i] = _split(gap[k]) or uv[bounds[k]:bounds[k + 1]]
    return out


def _vertex_uv_checked(n: int, F: np.ndarray, loop_uv: np.ndarray) -> np.ndarray:
    uv = np.zeros((n, 2))
    uv[F.ravel()] = loop_uv
    err = _split(np.abs(uv[F.ravel()] - loop_uv).max(initial=0.0))
    if err:
        raise err
    return uv


def _split(gap: float) -> UnwrapError | None:
    if gap > 1e-6:  # (NaN is not: a NaN layout is refused by check_uv)
        return UnwrapError("blender_split_vertex", "a chart vertex received two UVs (the chart is not a disk)")
    return None


def normalise_like_single(uv: np.ndarray) -> np.ndarray:
    """``uv (k, 2)`` of one island of a many-chart call, placed as a call of its own places it.

    Blender's unwrap ends with ``pack_islands`` (rotation "any", margin 0; ``GEO_uv_pack``):
    each island is turned to its minimum-area bounding box and stood up (taller than wide),
    the packer may turn it +90 degrees more, and all share one scale.  Alone, an island stays
    standing, its box from the origin with the larger side 1.  So: stand a wide island up, move
    its box to the origin, scale its larger side to 1.  This does not recover a half turn: the
    solver's own orientation differs between the two calls (see :func:`minimum_stretch_many`).
    """
    ext = np.ptp(uv, axis=0)
    turned = uv if ext[1] >= ext[0] else np.c_[uv[:, 1], -uv[:, 0]]
    return (turned - turned.min(axis=0)) / max(float(ext.max()), 1e-300)


def minimum_stretch_many(charts: list[tuple[np.ndarray, np.ndarray]], iterations: int = 10
                         ) -> tuple[list, float]:
    """Unwrap many charts ``[(V (n_i, 3), F (m_i, 3))]`` in one Blender call: ``([uv | None], seconds)``.

    The charts become one mesh of disjoint components, unwrapped by one ``bpy.ops.uv.unwrap``;
    each is mapped by :func:`normalise_like_single`.  None for a chart the call left non-finite
    or with a vertex of two UVs: the caller unwraps it alone, so it gets exactly the reason a
    call of its own gives.

    Not equal to one call per chart.  Blender 5.0.1's result for a chart depends on the other
    charts of the call (measured: a chart alone and the same chart with one more two-triangle
    chart in the call differ by up to 2% of the chart's size after the best similarity; with a
    single-triangle chart beside it they agree to float32 rounding).  SLIM itself runs chart by
    chart (``intern/slim``: ``MatrixTransfer::parametrize``), so the coupling is in how the
    parametrizer builds and orders the charts; it is not undone here.  It depends on what else is in
    the call and where (abacus.glb's first island, 10 iterations, scale-free energy: alone 6.8349;
    a single triangle after it 6.8349; a two-triangle chart after it 6.5825 at any size from 0.01
    to 100, and two single triangles after it the same 6.5825; a two-triangle chart before it
    6.8845).  At 100 iterations the first three are unchanged (6.8349, 6.8349, 6.5825): the call
    with the extra chart converges to another layout, it is not the same layout reached faster.
    """
    sizes = np.array([len(V) for V, _ in charts], dtype=np.int64)
    offsets = np.r_[0, np.cumsum(sizes)]
    V = np.vstack([v for v, _ in charts])
    F = np.vstack([f + o for (_, f), o in zip(charts, offsets)])
    timing = {}
    loop_uv = uv_operator(V, F, _timed_minimum_stretch(iterations, timing))
    out, lo = [], 0
    for v, f in charts:
        lu = loop_uv[lo:lo + f.size]
        lo += f.size
        uv = np.zeros((len(v), 2))
        uv[f.ravel()] = lu
        split = np.abs(uv[f.ravel()] - lu).max(initial=0.0)
        size = np.ptp(lu, axis=0).max(initial=0.0) if len(lu) else 0.0
        ok = np.isfinite(lu).all() and split <= 0.5e-6 * size  # the single call's 1e-6, at its scale 1
        out.append(normalise_like_single(uv) if ok else None)
    return out, timing["s"]
