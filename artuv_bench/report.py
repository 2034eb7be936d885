"""The static visual report: ``leaderboards/report/index.html`` with small PNGs, opened from disk.

Per benchmark, per mesh (the first ``max_meshes`` by name), per method: the packed UV layout with
faces coloured by their 3D normal (as the paper's figures), the mesh rendered with a checkerboard
through its UVs, and a per-face distortion heat map on the mesh, with the metric values beside them;
plus one summary plot per benchmark (distortion against utilization, one point per method).
Everything is drawn on the CPU: our numpy rasteriser (:mod:`artuv_bench.render`) for the images,
Pillow to write them, matplotlib for the plots.
"""
from __future__ import annotations

import html
import os
from pathlib import Path

import numpy as np
import pandas as pd

from .geometry import face_normals
from .render import rasterize, render_uv

SIZE = 128
VIEW = np.radians([20.0, -35.0])   # elevation, azimuth of the 3D views
SHOWN = ["distortion", "distortion_scale_free", "utilization", "fragments", "flipped_pct", "runtime_s"]


def _save(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    im = Image.fromarray(np.clip(img * 255, 0, 255).astype(np.uint8))
    im.quantize(colors=64, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def _view(V: np.ndarray) -> np.ndarray:
    el, az = VIEW
    Rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(el), -np.sin(el)], [0, np.sin(el), np.cos(el)]])
    # meshes are y-up: look along -z after turning y up into screen up
    P = (V - V.mean(0)) @ (Rx @ Rz).T
    return P


def render_mesh(V: np.ndarray, F: np.ndarray, size: int = SIZE, *, corner_uv: np.ndarray | None = None,
                face_colour: np.ndarray | None = None, checks: int = 12) -> np.ndarray:
    """Orthographic z-buffered render ``(size, size, 3)``: checkerboard through ``corner_uv (m,3,2)``
    or flat ``face_colour (m,3)``, Lambert-shaded, white background."""
    P = _view(V)
    lo, hi = P[:, :2].min(0), P[:, :2].max(0)
    scale = (size * 0.92) / max(float((hi - lo).max()), 1e-12)
    px = (P[:, :2] - (lo + hi) / 2) * scale + size / 2
    px[:, 1] = size - px[:, 1]
    tri = px[F]
    face, row, col = rasterize(tri, size)
    img = np.ones((size, size, 3))
    if len(face) == 0:
        return img
    # barycentric coordinates of each covered pixel centre
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    p = np.column_stack([col + 0.5, row + 0.5])
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    den = np.where(den == 0, 1e-300, den)
    w1 = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
    w2 = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
    w0 = 1 - w1 - w2
    z = P[:, 2][F]
    depth = w0 * z[face, 0] + w1 * z[face, 1] + w2 * z[face, 2]
    # nearest (largest z towards the viewer) wins
    order = np.lexsort((depth, row * size + col))
    pix = (row * size + col)[order]
    last = np.r_[pix[1:] != pix[:-1], True]
    sel = order[last]
    n = face_normals(V, F) @ np.array([0.3, 0.5, 0.81])
    shade = 0.35 + 0.65 * np.abs(n)
    if corner_uv is not None:
        uv = (w0[sel, None] * corner_uv[face[sel], 0] + w1[sel, None] * corner_uv[face[sel], 1]
              + w2[sel, None] * corner_uv[face[sel], 2])
        chk = (np.floor(uv[:, 0] * checks) + np.floor(uv[:, 1] * checks)) % 2
        colour = np.where(chk[:, None] > 0, [0.92, 0.55, 0.15], [0.15, 0.2, 0.3])
    else:
        colour = face_colour[face[sel]]
    img[row[sel], col[sel]] = colour * shade[face[sel], None]
    return img


def face_distortion(V, F, corner_uv) -> np.ndarray:
    """Per-face scale-free ArtUV distortion |s1 - s2| / sqrt(r) (r = total UV / 3D area); NaN if invalid."""
    from .metrics.jacobian import face_jacobians, singular_values

    J, valid = face_jacobians(V[F], corner_uv)
    s1, s2, _ = singular_values(J)
    a3 = 0.5 * np.linalg.norm(np.cross(V[F][:, 1] - V[F][:, 0], V[F][:, 2] - V[F][:, 0]), axis=1)
    r = np.nansum((s1 * s2 * a3)[valid]) / max(a3[valid].sum(), 1e-300)
    d = np.abs(s1 - s2) / np.sqrt(max(r, 1e-300))
    return np.where(valid, d, np.nan)


def heat_colours(values: np.ndarray, vmax: float = 1.0) -> np.ndarray:
    import matplotlib
    cmap = matplotlib.colormaps["magma"]
    t = np.clip(np.nan_to_num(values, nan=vmax) / vmax, 0, 1)
    return cmap(0.15 + 0.8 * t)[:, :3]


def uv_layout(V, F, corner_uv, size: int = SIZE) -> np.ndarray:
    UV = corner_uv.reshape(-1, 2)
    FF = np.arange(len(UV)).reshape(-1, 3)
    img = render_uv(UV, FF, size, style="normals", V=None, origin=np.zeros(2), scale=float(size),
                    colours=face_normals(V, F) * 0.5 + 0.5)
    covered = img.sum(axis=2) > 0
    bg = np.ones_like(img) * 0.97
    bg[covered] = img[covered]
    bg[[0, -1], :] = bg[:, [0, -1]] = 0.6  # the unit square's border
    return bg


def summary_plot(df: pd.DataFrame, bench: str, path: Path, rep: dict | None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[(df["benchmark"] == bench) & (df["status"] == "ok")]
    piv = ok.pivot_table(index="entry", columns="metric", values="value", aggfunc="mean")
    fig, ax = plt.subplots(figsize=(5.2, 3.6), dpi=100)
    x, y = "utilization", "distortion_scale_free"
    if x in piv and y in piv:
        for entry, r in piv.iterrows():
            ax.scatter(r[x], r[y], s=28)
            ax.annotate(entry, (r[x], r[y]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("utilization after the common packer (%) ↑")
    ax.set_ylabel("scale-free distortion ↓")
    ax.set_title(f"{bench}: one point per method (mean over meshes; ours only)", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _mesh_file(bench: str, mesh: str, runs_files: dict) -> Path | None:
    f = runs_files.get((bench, mesh))
    if not f:
        return None
    p = Path(f)
    if not p.is_absolute():
        p = Path(os.environ.get("ARTUV_BENCH_DATA", "")) / p
    return p if p.is_file() else None


def build_report(df: pd.DataFrame, results: Path, out: Path, reported: dict, max_meshes: int = 12) -> Path:
    from .benchmarks import load_mesh
    from .leaderboard import fmt, load_runs

    out.mkdir(parents=True, exist_ok=True)
    runs = load_runs(results)
    files = {}
    for (b, _m, _c), r in runs.items():
        for mesh, f in r["benchmark"].get("mesh_files", {}).items():
            files[(b, mesh)] = f
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>artuv-bench report</title>",
             "<style>body{font-family:sans-serif;margin:2em;color:#222}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:4px;font-size:12px;vertical-align:top}img{display:block}"
             ".m{font-family:monospace;white-space:pre}</style></head><body>",
             "<h1>artuv-bench visual report</h1>",
             "<p>Generated from the results folder by <code>artuv-bench leaderboard</code>. For each mesh and "
             "method: the packed UV layout (faces coloured by 3D normal), the mesh with a checkerboard through "
             "its UVs, and per-face scale-free distortion |s1-s2|/sqrt(r) on the mesh (magma, 0 to 1+).</p>"]
    for bench in sorted(df["benchmark"].unique()):
        d = df[df["benchmark"] == bench]
        summary_plot(df, bench, out / bench / "summary.png", reported.get(bench))
        parts += [f"<h2>{html.escape(bench)}</h2>", f"<img src='{bench}/summary.png' alt='summary {bench}'>"]
        meshes = sorted(d["mesh"].unique())[:max_meshes]
        if len(d["mesh"].unique()) > max_meshes:
            parts.append(f"<p>Showing {max_meshes} of {d['mesh'].nunique()} meshes (first by name).</p>")
        for mesh in meshes:
            path = _mesh_file(bench, mesh, files)
            parts.append(f"<h3>{html.escape(mesh)}</h3>")
            if path is None:
                parts.append("<p>mesh file not found under ARTUV_BENCH_DATA: no images</p>")
                continue
            geo = load_mesh(path)
            parts.append("<table><tr><th>method</th><th>UV layout</th><th>checkerboard</th>"
                         "<th>distortion</th><th>metrics</th></tr>")
            for entry in sorted(d["entry"].unique()):
                g = d[(d["entry"] == entry) & (d["mesh"] == mesh)]
                if g.empty:
                    continue
                if (g["status"] == "failed").any():
                    r = g[g["status"] == "failed"].iloc[0]
                    parts.append(f"<tr><td>{html.escape(entry)}</td><td colspan=3>failed: "
                                 f"{html.escape(str(r['reason']))}</td><td class=m>{html.escape(str(r['detail']))[:200]}</td></tr>")
                    continue
                cfg = g["config"].iloc[0]
                npz = Path(results) / bench / g["method"].iloc[0] / cfg / "_uv" / f"{mesh}.npz"
                if not npz.is_file():
                    continue
                z = np.load(npz)
                cu = z["UV_packed"][z["FUV_packed"]]
                raw = z["UV"][z["FUV"]]
                stem = f"{bench}/{mesh}/{entry.replace('/', '_').replace(' ', '_')}"
                imgs = {"uv": uv_layout(geo.V, geo.F, cu),
                        "checker": render_mesh(geo.V, geo.F, corner_uv=cu),
                        "heat": render_mesh(geo.V, geo.F, face_colour=heat_colours(face_distortion(geo.V, geo.F, raw)))}
                cells = []
                for k, img in imgs.items():
                    rel = f"{stem}_{k}.png"
                    _save(img, out / rel)
                    cells.append(f"<td><img src='{html.escape(rel)}' width={SIZE} height={SIZE} alt='{k}'></td>")
                vals = g.set_index("metric")["value"]
                text = "\n".join(f"{m}: {fmt(float(vals[m]))}" for m in SHOWN if m in vals)
                parts.append(f"<tr><td>{html.escape(entry)}</td>{''.join(cells)}<td class=m>{html.escape(text)}</td></tr>")
            parts.append("</table>")
    parts.append("</body></html>")
    index = out / "index.html"
    index.write_text("\n".join(parts), encoding="utf-8")
    return index
