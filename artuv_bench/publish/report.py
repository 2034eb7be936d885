"""The static visual report: ``leaderboards/report/index.html`` and a page per benchmark, opened from disk.

Per benchmark, per mesh (the first ``max_meshes`` by name), per method: the packed UV layout with
faces coloured by their 3D normal (as the paper's figures), the mesh rendered with a checkerboard
through its UVs, and a per-face distortion heat map on the mesh, with the metric values beside them,
in a grid (meshes as rows, methods as columns, one view at a time); plus one summary plot per
benchmark (distortion against utilization, one point per method).
Everything is drawn on the CPU: our numpy rasteriser (:mod:`artuv_bench.geometry.render`) for the images,
Pillow to write them, matplotlib for the plots.
"""
from __future__ import annotations

import html
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..geometry import face_normals, triangle_areas_3d
from ..geometry.render import rasterize, render_uv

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
    from ..metrics.jacobian import face_jacobians, singular_values

    J, valid = face_jacobians(V[F], corner_uv)
    s1, s2, _ = singular_values(J)
    a3 = triangle_areas_3d(V, F)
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


#: thumbnails in the grid, and the size every image is rendered at (opened on click)
THUMB, FULL = 160, 1024
VIEWS = {"layout": "UV layout (packed; faces coloured by 3D normal)", "checker": "checkerboard through the UVs",
         "heat": "per-face scale-free distortion |s1-s2|/sqrt(r) (magma, 0 to 1+)"}

_CSS = """body{font-family:sans-serif;margin:1.5em;color:#222}table{border-collapse:collapse}
td,th{border:1px solid #ccc;padding:3px;font-size:12px;vertical-align:top}th{background:#f4f4f4;position:sticky;top:0}
img.t{display:block;cursor:zoom-in}img.t.v{display:none}body.layout img.v.layout,body.checker img.v.checker,
body.heat img.v.heat{display:block}.m{font-family:monospace;white-space:pre;font-size:11px;color:#444}
.fail{color:#a00;font-size:11px;max-width:160px}#bar{margin:0.5em 0 1em}#bar label{margin-right:1.2em}
#zoom{display:none;position:fixed;inset:0;background:rgba(0,0,0,.88);z-index:9;cursor:zoom-out;
align-items:center;justify-content:center;flex-direction:column}#zoom.on{display:flex}
#zoom img{max-width:96vw;max-height:90vh;background:#fff}#zoom p{color:#eee;margin:.4em}"""

_JS = """const body=document.body,rows=[...document.querySelectorAll('tbody tr')];
function view(v){body.className=v;}
function filt(q){q=q.toLowerCase();rows.forEach(r=>{r.style.display=r.dataset.mesh.toLowerCase().includes(q)?'':'none';});}
function sortBy(){const m=document.getElementById('metric').value,e=document.getElementById('entry').value,
 dir=document.getElementById('dir').value==='asc'?1:-1,tb=document.querySelector('tbody');
 const key=r=>{if(m==='mesh')return r.dataset.mesh;const c=r.querySelector('td[data-entry="'+CSS.escape(e)+'"]');
  const x=c?parseFloat(c.dataset[m.replace(/_([a-z])/g,(_,a)=>a.toUpperCase())]):NaN;return isNaN(x)?null:x;};
 rows.sort((a,b)=>{const x=key(a),y=key(b);if(x===null)return 1;if(y===null)return -1;
  return (x<y?-1:x>y?1:0)*dir;}).forEach(r=>tb.appendChild(r));}
function zoom(img){const z=document.getElementById('zoom');z.querySelector('img').src=img.dataset.full;
 z.querySelector('p').textContent=img.alt;z.classList.add('on');}
document.getElementById('zoom').onclick=function(){this.classList.remove('on');history.replaceState(null,'',' ');};
document.querySelectorAll('img.t').forEach(i=>i.onclick=()=>zoom(i));
const h=new URLSearchParams(location.hash.slice(1));if(h.get('view'))view(h.get('view'));
if(h.get('zoom')){const i=document.getElementById(h.get('zoom'));if(i)zoom(i);}"""


def _write_image(img: np.ndarray, out: Path, rel: str) -> tuple[str, str]:
    """Save ``img`` (rendered at :data:`FULL`) and its :data:`THUMB` thumbnail; their paths relative to ``out``."""
    from PIL import Image

    _save(img, out / f"{rel}_full.png")
    full = Image.open(out / f"{rel}_full.png").convert("RGB")
    (out / f"{rel}_thumb.png").parent.mkdir(parents=True, exist_ok=True)
    full.resize((THUMB, THUMB), Image.Resampling.LANCZOS).save(out / f"{rel}_thumb.png", optimize=True)
    return f"{rel}_thumb.png", f"{rel}_full.png"


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def build_report(df: pd.DataFrame, results: Path, out: Path, reported: dict, max_meshes: int = 12,
                 gallery: Path | None = None) -> Path:
    """``out/index.html`` (the benchmarks, their summary plots, the curation gallery's link) and one
    page per benchmark, ``out/<benchmark>.html``: a grid with the meshes as rows and the methods as
    columns, one view at a time (layout, checkerboard, distortion), a filter by mesh name, a sort by
    any shown metric of any method, and every thumbnail opening at full size (1024 px) on click
    (or from the address: ``#view=heat&zoom=<image id>``).  Static HTML that opens from disk."""
    from ..evaluation.benchmarks import load_mesh
    from .results import fmt, load_runs

    out.mkdir(parents=True, exist_ok=True)
    runs = load_runs(results)
    files = {}
    for (b, _m, _c), r in runs.items():
        for mesh, f in r["benchmark"].get("mesh_files", {}).items():
            files[(b, mesh)] = f
    def head_of(title: str) -> str:
        return f"<!doctype html><html><head><meta charset='utf-8'><title>{title}</title><style>{_CSS}</style></head>"
    index = [head_of("artuv-bench report"), "<body>", "<h1>artuv-bench visual report</h1>",
             "<p>Generated from the results folder by <code>artuv-bench leaderboard</code>; the tables are in "
             "the Markdown files beside this folder. One page per benchmark:</p><ul>"]
    pages = []
    written: set[Path] = set()   # every picture of this build (the rest under a benchmark's folder is stale)
    for bench in sorted(df["benchmark"].unique()):
        d = df[df["benchmark"] == bench]
        summary_plot(df, bench, out / bench / "summary.png", reported.get(bench))
        written.add((out / bench / "summary.png").resolve())
        page = f"{_slug(bench)}.html"
        pages.append((bench, page))
        entries = sorted(d["entry"].unique())
        all_meshes = sorted(d["mesh"].unique())
        meshes = all_meshes[:max_meshes]
        parts = [head_of(f"artuv-bench report: {html.escape(bench)}"), "<body class='layout'>",
                 f"<p><a href='index.html'>all benchmarks</a></p><h1>{html.escape(bench)}</h1>",
                 f"<img src='{bench}/summary.png' alt='summary {html.escape(bench)}'>"]
        if len(all_meshes) > max_meshes:
            parts.append(f"<p>Showing {max_meshes} of {len(all_meshes)} meshes (first by name).</p>")
        opts = "".join(f"<option value='{v}'>{html.escape(t)}</option>" for v, t in VIEWS.items())
        metric_opts = "<option value='mesh'>mesh name</option>" + "".join(
            f"<option value='{m}'>{m}</option>" for m in SHOWN)
        entry_opts = "".join(f"<option>{html.escape(e)}</option>" for e in entries)
        parts.append(f"<div id='bar'><label>view <select onchange='view(this.value)'>{opts}</select></label>"
                     "<label>filter <input placeholder='mesh name' oninput='filt(this.value)'></label>"
                     f"<label>sort by <select id='metric' onchange='sortBy()'>{metric_opts}</select> of "
                     f"<select id='entry' onchange='sortBy()'>{entry_opts}</select> "
                     "<select id='dir' onchange='sortBy()'><option value='asc'>ascending</option>"
                     "<option value='desc'>descending</option></select></label>"
                     "<span>click a picture to enlarge it</span></div>")
        parts.append("<table><thead><tr><th>mesh</th>" + "".join(f"<th>{html.escape(e)}</th>" for e in entries)
                     + "</tr></thead><tbody>")
        for mesh in meshes:
            path = _mesh_file(bench, mesh, files)
            geo = load_mesh(path) if path is not None else None
            cells = []
            for entry in entries:
                g = d[(d["entry"] == entry) & (d["mesh"] == mesh)]
                cell_attr = f" data-entry='{html.escape(entry)}'"
                if g.empty:
                    cells.append(f"<td{cell_attr}>–</td>")
                    continue
                if (g["status"] == "failed").any():
                    r = g[g["status"] == "failed"].iloc[0]
                    cells.append(f"<td{cell_attr} class=fail>failed: {html.escape(str(r['reason']))}<br>"
                                 f"{html.escape(str(r['detail']))[:160]}</td>")
                    continue
                vals = g.set_index("metric")["value"]
                cell_attr += "".join(f" data-{m.replace('_', '-')}='{float(vals[m]):.6g}'" for m in SHOWN if m in vals)
                npz = Path(results) / bench / g["method"].iloc[0] / g["config"].iloc[0] / "_uv" / f"{mesh}.npz"
                imgs = ""
                if geo is not None and npz.is_file():
                    z = np.load(npz)
                    cu, raw = z["UV_packed"][z["FUV_packed"]], z["UV"][z["FUV"]]
                    rel = f"{bench}/{_slug(mesh)}/{_slug(entry)}"
                    rendered = {"layout": uv_layout(geo.V, geo.F, cu, size=FULL),
                                "checker": render_mesh(geo.V, geo.F, FULL, corner_uv=cu),
                                "heat": render_mesh(geo.V, geo.F, FULL, face_colour=heat_colours(
                                    face_distortion(geo.V, geo.F, raw)))}
                    for k, img in rendered.items():
                        thumb, full = _write_image(img, out, f"{rel}_{k}")
                        written.update({(out / thumb).resolve(), (out / full).resolve()})
                        iid = _slug(f"{mesh}--{entry}--{k}")
                        alt = html.escape(f"{mesh}, {entry}: {VIEWS[k]}")
                        imgs += (f"<img class='t v {k}' id='{iid}' src='{html.escape(thumb)}' "
                                 f"data-full='{html.escape(full)}' width={THUMB} height={THUMB} alt='{alt}'>")
                elif geo is None:
                    imgs = "<div class=m>mesh file not found under ARTUV_BENCH_DATA</div>"
                text = "\n".join(f"{m}: {fmt(float(vals[m]))}" for m in SHOWN if m in vals)
                cells.append(f"<td{cell_attr}>{imgs}<div class=m>{html.escape(text)}</div></td>")
            parts.append(f"<tr data-mesh='{html.escape(mesh)}'><th>{html.escape(mesh)}</th>{''.join(cells)}</tr>")
        parts += ["</tbody></table>", "<div id='zoom'><img alt=''><p></p></div>", f"<script>{_JS}</script>",
                  "</body></html>"]
        (out / page).write_text("\n".join(parts), encoding="utf-8")
        index.append(f"<li><a href='{page}'>{html.escape(bench)}</a>: {len(entries)} methods, "
                     f"{len(all_meshes)} meshes<br><img src='{bench}/summary.png' alt='summary {html.escape(bench)}'></li>")
    index.append("</ul>")
    if gallery is not None:
        rel = os.path.relpath(Path(gallery).resolve(), out.resolve())
        index.append(f"<p>The curation gallery of the training data: <a href='{html.escape(rel)}'>{html.escape(rel)}</a></p>")
    index.append("</body></html>")
    path = out / "index.html"
    path.write_text("\n".join(index), encoding="utf-8")
    _drop_stale_images(out, [b for b, _ in pages], written)
    return path


def _drop_stale_images(out: Path, benches: list[str], written: set[Path]) -> list[Path]:
    """Delete the ``.png`` files under ``out/<benchmark>/`` of the benchmarks just built that this build
    did not write (pictures of configurations that are gone: no page refers to them), and folders left
    empty.  Returns the deleted files.  Nothing outside those folders is touched."""
    gone = []
    for bench in benches:
        folder = out / bench
        if not folder.is_dir():
            continue
        for png in sorted(folder.rglob("*.png")):
            if png.resolve() not in written:
                png.unlink()
                gone.append(png)
        for d in sorted((p for p in folder.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
            if not any(d.iterdir()):
                d.rmdir()
    return gone
