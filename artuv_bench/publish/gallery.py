"""The dataset gallery: a static HTML page over a curation run folder, opened from disk.

``build_gallery(run)`` writes ``run/gallery/index.html`` and ``run/gallery/thumbs/*.png``: the kept
islands (all of them up to ``max_kept``, a deterministic sample beyond that) and a deterministic
sample of ``rejected_per_reason`` rejected islands (or objects) for every reason of every stage.
Each card shows the artist UV layout beside the unwrap (Minimum Stretch) layout when one exists,
placed as the score stage placed them for SSIM (:func:`..metrics.similarity.placed`, with the run's
``[score] alignment`` and ``allow_reflection``) and drawn in one shared frame, faces coloured by their
3D normal; with the island id, object, source, SSIM, the unwrap's and score's other columns and the
reason it was rejected.

An island's fate is the first stage whose row for it is not ``ok`` (split, filter, unwrap, score,
select); objects rejected at ingest have no islands and get a card without pictures.  The page
filters by source and by kept / reason with a few lines of hand-written JavaScript; the filter is
also read from the address (``index.html#source=folder&reason=kept``) and the number of visible
cards is written into the page (``#visible-count``, ``body[data-visible]``).

Only small columns are read whole; geometry is read part by part, and only for the shown islands.
Stage tables are read by the columns they have, so columns a newer stage adds (or an older one
lacks) do no harm.  The output is byte-identical for the same run folder and arguments.
"""
from __future__ import annotations

import hashlib
import html
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..geometry import face_normals
from ..geometry.render import frame, render_uv
from .report import _save
from ..io.store import read_json

THUMB = 112
#: island stages in pipeline order; an island's fate is the first whose row is not ok
ISLAND_STAGES = ("split", "filter", "unwrap", "score", "select")
STAGE_ORDER = ("ingest", *ISLAND_STAGES)
KEPT = "kept"
#: score columns shown first; any other scalar column of the score (or unwrap) table is shown after them
SCORE_SHOWN = ("ssim", "l1_aligned", "rotation_deg", "reflected")
NOT_SHOWN = {"island_id", "object_id", "status", "reason", "error", "backend"}
BACKENDS = {"blender": "Minimum Stretch (Blender)", "slim": "SLIM (libigl)"}


@dataclass
class Card:
    key: str                  # island id, or object id for an object rejected at ingest
    object_id: str
    source: str
    stage: str                # the stage that rejected it ("select" for kept ones)
    reason: str               # KEPT or the stage's reason code
    detail: str = ""
    n_vertices: int = -1
    n_faces: int = -1
    score: dict = field(default_factory=dict)
    unwrap: dict = field(default_factory=dict)
    island: bool = True       # False: an object rejected at ingest (no islands, no pictures)
    pictures: list = field(default_factory=list)  # [(label, relative path or None, note)]


def _parts(run: Path, stage: str) -> list[Path]:
    return sorted((run / stage).glob("part-*.parquet"))


def _read(run: Path, stage: str, columns: list[str] | None = None, *, scalars: bool = False) -> pd.DataFrame:
    """A stage's rows with those of ``columns`` its parts have (``scalars``: every non-list column)."""
    tables = []
    for part in _parts(run, stage):
        pf = pq.ParquetFile(part)
        schema = pf.schema_arrow
        if scalars:
            cols = [f.name for f in schema if not (pa.types.is_list(f.type) or pa.types.is_large_list(f.type)
                                                   or pa.types.is_struct(f.type) or pa.types.is_map(f.type))]
        else:
            cols = [c for c in columns if c in schema.names]
        tables.append(pf.read(columns=cols))
    df = pa.concat_tables(tables, promote_options="permissive").to_pandas() if tables else pd.DataFrame()
    for c in ("status", "reason", "error"):
        if c not in df:
            df[c] = "ok" if c == "status" else ""
    return df


def _records(df: pd.DataFrame, key: str = "island_id") -> dict[str, dict]:
    if key not in df or not len(df):
        return {}
    return {r[key]: r for r in df.drop_duplicates(key).to_dict("records")}


def _sample(keys: list[str], n: int, seed: int) -> list[str]:
    """A deterministic sample of ``n`` keys (by a seeded hash, independent of row order), sorted."""
    if n < 0 or len(keys) <= n:
        return sorted(keys)
    rank = sorted(keys, key=lambda k: hashlib.sha256(f"{seed}\0{k}".encode()).hexdigest())
    return sorted(rank[:n])


def _text(x) -> str:
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else str(x)


def collect(run: Path) -> tuple[list[Card], dict]:
    """One card per island (and per object rejected at ingest), with its fate; and run facts."""
    run = Path(run)
    if not _parts(run, "ingest"):
        raise ValueError(f"{run} is not a curation run folder (no ingest/part-*.parquet): "
                         "run artuv-bench curate --out DIR first")
    base = ["island_id", "object_id", "status", "reason", "error"]
    ingest = _read(run, "ingest", ["object_id", "source", "status", "reason", "error"])
    from ..curate.card import source_group  # the dataset card's source groups (a folder's subfolders)

    source = {r["object_id"]: source_group(r["object_id"], _text(r.get("source")))
              for r in ingest.to_dict("records")}
    tables = {"split": _records(_read(run, "split", base + ["island", "n_vertices", "n_faces"])),
              "filter": _records(_read(run, "filter", base)),
              "unwrap": _records(_read(run, "unwrap", scalars=True)),
              "score": _records(_read(run, "score", scalars=True)),
              "select": _records(_read(run, "select", base + ["ssim"]))}
    cards = []
    for r in ingest.to_dict("records"):
        if r["status"] != "ok":
            cards.append(Card(r["object_id"], r["object_id"], source.get(r["object_id"], ""), "ingest",
                              _text(r["reason"]) or r["status"], _text(r["error"]), island=False))
    for iid in sorted(tables["split"]):
        s = tables["split"][iid]
        oid = _text(s.get("object_id"))
        card = Card(iid, oid, source.get(oid, ""), "", "", n_vertices=int(s.get("n_vertices", -1)),
                    n_faces=int(s.get("n_faces", -1)))
        for stage in ISLAND_STAGES:
            row = tables[stage].get(iid)
            if row is None:
                card.stage, card.reason, card.detail = stage, "not_processed", f"no {stage} row (run incomplete?)"
                break
            if stage in ("score", "unwrap"):
                setattr(card, stage, {k: v for k, v in row.items() if k not in NOT_SHOWN})
            if row["status"] != "ok":
                card.stage, card.reason, card.detail = stage, _text(row["reason"]) or row["status"], _text(row["error"])
                break
        else:
            card.stage, card.reason = "select", KEPT
        if "ssim" not in card.score and iid in tables["select"]:
            card.score["ssim"] = tables["select"][iid].get("ssim")
        cards.append(card)
    backends = sorted({_text(r.get("backend")) for r in tables["unwrap"].values()} - {""})
    cfg = (read_json(run / "run.json") or {}).get("config", {})
    facts = {"backend": backends[0] if len(backends) == 1 else "/".join(backends) or "",
             "allow_reflection": bool(cfg.get("score", {}).get("allow_reflection", True)),
             "alignment": str(cfg.get("score", {}).get("alignment", "rotate")),
             "ssim_range": (cfg.get("select", {}).get("ssim_min"), cfg.get("select", {}).get("ssim_max"))}
    return cards, facts


def _geometry(run: Path, stage: str, wanted: set[str], columns: list[str]) -> dict[str, dict]:
    """``{island_id: {column: value}}`` for the wanted islands, read one part at a time."""
    out: dict[str, dict] = {}
    for part in _parts(run, stage):
        pf = pq.ParquetFile(part)
        names = pf.schema_arrow.names
        if "island_id" not in names or not set(columns) <= set(names):
            continue
        ids = pf.read(columns=["island_id"]).column(0).to_pylist()
        at = [i for i, k in enumerate(ids) if k in wanted and k not in out]
        if not at:
            continue
        t = pf.read(columns=["island_id", *columns]).take(pa.array(at))
        for row in t.to_pylist():
            out.setdefault(row["island_id"], row)
    return out


def thumbnails(V: np.ndarray, F: np.ndarray, uv: np.ndarray, uv_unwrap: np.ndarray | None, *,
               size: int = THUMB, allow_reflection: bool = True, alignment: str = "rotate") -> list[np.ndarray]:
    """``[artist]`` or ``[artist, unwrap]`` placed as the score stage places them (:func:`placed`),
    ``(size, size, 3)`` each, in one shared frame (the unit square where the alignment uses it)."""
    from ..metrics.similarity import placed

    layouts, unit = [uv], False
    if uv_unwrap is not None and len(uv_unwrap) == len(uv) and np.isfinite(uv_unwrap).all():
        target, source, unit, _ = placed(uv_unwrap, uv, F, alignment, allow_reflection)
        layouts = [target, source]
    if unit:
        margin = 3
        scale = float(size - 2 * margin)
        origin = np.full(2, -margin / scale)
    else:
        origin, scale = frame(*layouts, resolution=size, margin_px=3)
    colours = face_normals(V, F) * 0.5 + 0.5
    imgs = []
    for L in layouts:
        img = render_uv(L, F, size, style="normals", origin=origin, scale=scale, colours=colours)
        covered = img.sum(axis=2) > 0
        bg = np.full_like(img, 0.97)
        if unit:  # the unit square's outline, under the layout
            a, b = margin - 1, size - margin
            bg[[a, b], a:b + 1] = bg[a:b + 1, [a, b]] = 0.75
        bg[covered] = img[covered]
        imgs.append(bg)
    return imgs


def _thumb_name(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8")).hexdigest()[:20]


def _render(run: Path, out: Path, cards: list[Card], facts: dict, size: int) -> set[str]:
    """Write the PNGs of the shown island cards; returns the thumbnail file names written."""
    wanted = {c.key for c in cards if c.island}
    geo = _geometry(run, "split", wanted, ["vertices", "faces", "uv"])
    unw = _geometry(run, "unwrap", {c.key for c in cards if c.stage in ("unwrap", "score", "select")}, ["uv_unwrap"])
    label = BACKENDS.get(facts["backend"], facts["backend"] or "unwrap")
    names = set()
    for c in cards:
        if not c.island:
            continue
        g = geo.get(c.key)
        if g is None or not g["faces"]:
            c.pictures = [("artist UV", None, "no geometry")]
            continue
        V = np.asarray(g["vertices"], dtype=np.float64).reshape(-1, 3)
        F = np.asarray(g["faces"], dtype=np.int64).reshape(-1, 3)
        uv = np.asarray(g["uv"], dtype=np.float64).reshape(-1, 2)
        um = unw.get(c.key, {}).get("uv_unwrap")
        um = np.asarray(um, dtype=np.float64).reshape(-1, 2) if um else None
        if not (np.isfinite(uv).all() and np.isfinite(V).all()) or (len(F) and (F.min() < 0 or F.max() >= len(uv))):
            c.pictures = [("artist UV", None, "non-finite or invalid geometry")]
            continue
        try:
            imgs = thumbnails(V, F, uv, um, size=size, allow_reflection=facts["allow_reflection"],
                              alignment=facts["alignment"])
        except Exception as exc:  # one bad island must not stop the page
            c.pictures = [("artist UV", None, f"not drawn: {type(exc).__name__}")]
            continue
        stem = _thumb_name(c.key)
        for img, (lab, tag) in zip(imgs, [("artist UV", "artist"), (label, "unwrap")]):
            name = f"{stem}-{tag}.png"
            _save(img, out / "thumbs" / name)
            names.add(name)
            c.pictures.append((lab, f"thumbs/{name}", ""))
        if len(imgs) == 1:
            c.pictures.append((label, None, "no unwrap" if c.stage in ("split", "filter") or um is None else
                               "unwrap not usable"))
    return names


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return f"{v:.3f}" if v == 0 or 1e-2 <= abs(v) < 1e4 else f"{v:.3g}"
    return html.escape(_text(v))


CSS = """body{font-family:sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 6px;font-size:12px}
td.n{text-align:right}.bar{position:sticky;top:0;background:#fff;padding:.5em 0;border-bottom:1px solid #ddd}
.grid{display:flex;flex-wrap:wrap;gap:8px;margin-top:1em}
.card{border:1px solid #ccc;border-radius:4px;padding:6px;width:240px;font-size:11px;background:#fafafa}
.card.kept{border-color:#3a8f4a}.card[hidden]{display:none}.pics{display:flex;gap:4px}
figure{margin:0;text-align:center}figcaption{font-size:10px;color:#555}img{display:block}
.none{width:112px;height:112px;display:flex;align-items:center;justify-content:center;background:#eee;color:#888}
.id{font-family:monospace;word-break:break-all;font-weight:bold}.why{color:#a33}.card.kept .why{color:#3a8f4a}
.m{color:#555}"""

#: the filter: state from the address (#source=..&reason=..) and the select boxes; hides cards, counts them
JS = """(function () {
  var cards = document.querySelectorAll('.card');
  var boxes = {source: document.getElementById('f-source'), reason: document.getElementById('f-reason')};
  var state = {source: '', reason: ''};
  function matches(d) {
    if (state.source && d.source !== state.source) return false;
    if (!state.reason) return true;
    if (state.reason === 'rejected') return d.reason !== 'kept';
    return d.reason === state.reason;
  }
  function apply() {
    var n = 0;
    for (var i = 0; i < cards.length; i++) {
      var show = matches(cards[i].dataset);
      cards[i].hidden = !show;
      if (show) n++;
    }
    document.getElementById('visible-count').textContent = String(n);
    document.body.setAttribute('data-visible', String(n));
  }
  function fromHash() {
    state = {source: '', reason: ''};
    var h = location.hash.replace(/^#/, '');
    h.split('&').forEach(function (kv) {
      var i = kv.indexOf('=');
      if (i < 0) return;
      var k = decodeURIComponent(kv.slice(0, i)), v = decodeURIComponent(kv.slice(i + 1).replace(/\\+/g, ' '));
      if (k in state) state[k] = v;
    });
    for (var k in boxes) {
      var box = boxes[k], known = false;
      for (var j = 0; j < box.options.length; j++) if (box.options[j].value === state[k]) known = true;
      if (!known) {
        var o = document.createElement('option');
        o.value = state[k];
        o.textContent = state[k] + ' (none here)';
        box.appendChild(o);
      }
      box.value = state[k];
    }
    apply();
  }
  function fromBoxes() {
    state = {source: boxes.source.value, reason: boxes.reason.value};
    var q = [];
    for (var k in state) if (state[k]) q.push(k + '=' + encodeURIComponent(state[k]));
    apply();
    if (location.hash.replace(/^#/, '') !== q.join('&')) location.hash = q.join('&');
  }
  boxes.source.addEventListener('change', fromBoxes);
  boxes.reason.addEventListener('change', fromBoxes);
  window.addEventListener('hashchange', fromHash);
  fromHash();
})();"""


def _card_html(c: Card, size: int) -> str:
    e = html.escape
    pics = []
    for lab, rel, note in c.pictures:
        inner = (f"<img src='{e(rel)}' width={size} height={size} alt='{e(lab)}' loading='lazy'>" if rel
                 else f"<div class=none>{e(note)}</div>")
        pics.append(f"<figure>{inner}<figcaption>{e(lab)}</figcaption></figure>")
    lines = [f"<div class=id>{e(c.key)}</div>"]
    if c.island:
        lines.append(f"<div class=m>object {e(c.object_id)} &middot; source {e(c.source) or '?'}</div>")
        lines.append(f"<div class=m>{c.n_vertices} vertices, {c.n_faces} faces</div>")
    else:
        lines.append(f"<div class=m>object rejected at ingest (no islands) &middot; source {e(c.source) or '?'}</div>")
    shown = [k for k in SCORE_SHOWN if k in c.score] + sorted(k for k in c.score if k not in SCORE_SHOWN)
    if shown:
        lines.append("<div class=m>" + " &middot; ".join(
            f"{'SSIM' if k == 'ssim' else e(k)} {_fmt(c.score[k])}" for k in shown) + "</div>")
    if c.unwrap:
        lines.append("<div class=m>unwrap: " + " &middot; ".join(
            f"{e(k)} {_fmt(c.unwrap[k])}" for k in sorted(c.unwrap)) + "</div>")
    why = "kept" if c.reason == KEPT else f"{e(c.stage)}: {e(c.reason)}"
    detail = f" &mdash; {e(c.detail[:160])}" if c.detail else ""
    lines.append(f"<div class=why>{why}{detail}</div>")
    cls = "card kept" if c.reason == KEPT else "card"
    return (f"<div class='{cls}' data-source='{e(c.source)}' data-reason='{e(c.reason)}' data-stage='{e(c.stage)}'>"
            f"<div class=pics>{''.join(pics)}</div>{''.join(lines)}</div>")


def build_gallery(run: str | Path, out: str | Path | None = None, *, rejected_per_reason: int = 12,
                  max_kept: int = 600, seed: int = 0, size: int = THUMB) -> dict:
    """Write ``out/index.html`` (default ``run/gallery``) and its thumbnails; returns counts and the path.

    ``max_kept`` (negative: no cap) and ``rejected_per_reason`` cap the cards; beyond a cap, a sample
    chosen by a hash of ``seed`` and the id (so the same on every run and independent of row order).
    """
    run = Path(run)
    out = Path(out) if out is not None else run / "gallery"
    cards, facts = collect(run)
    groups: dict[tuple[str, str], list[Card]] = {}
    for c in cards:
        groups.setdefault((c.stage, c.reason), []).append(c)
    kept = [c for c in cards if c.reason == KEPT]
    by_key = {c.key: c for c in cards}
    shown_kept = [by_key[k] for k in _sample([c.key for c in kept], max_kept, seed)]
    rejected_groups = sorted(((s, r) for s, r in groups if r != KEPT),
                             key=lambda sr: (STAGE_ORDER.index(sr[0]) if sr[0] in STAGE_ORDER else 99, sr))
    shown_rejected, summary = [], []
    for s, r in rejected_groups:
        g = {c.key: c for c in groups[(s, r)]}
        picked = [g[k] for k in _sample(list(g), rejected_per_reason, seed)]
        shown_rejected += picked
        summary.append((s, r, len(g), len(picked)))
    shown = shown_kept + shown_rejected
    out.mkdir(parents=True, exist_ok=True)
    names = _render(run, out, shown, facts, size)
    for stale in (out / "thumbs").glob("*.png") if (out / "thumbs").is_dir() else []:
        if stale.name not in names:
            stale.unlink()

    e = html.escape
    sources = sorted({c.source for c in shown})
    reasons: dict[str, list[str]] = {}
    for s, r, _n, _k in summary:
        reasons.setdefault(r, []).append(s)
    n_src = {s: sum(c.source == s for c in shown) for s in sources}
    n_rsn = {r: sum(c.reason == r for c in shown_rejected) for r in reasons}
    src_opts = "".join(f"<option value='{e(s)}'>{e(s) or '(none)'} ({n_src[s]})</option>" for s in sources)
    rsn_opts = "".join(f"<option value='{e(r)}'>{e(r)} ({e('/'.join(st))}, {n_rsn[r]})</option>"
                       for r, st in reasons.items())
    lo, hi = facts["ssim_range"]
    kept_note = (f"All {len(kept)} kept islands are shown" if len(shown_kept) == len(kept) else
                 f"Showing {len(shown_kept)} of {len(kept)} kept islands: a deterministic sample "
                 f"(seed {seed}; --max-kept to change)")
    rows = [f"<tr><td>select</td><td>kept</td><td class=n>{len(kept)}</td><td class=n>{len(shown_kept)}</td></tr>"]
    rows += [f"<tr><td>{e(s)}</td><td>{e(r)}</td><td class=n>{n}</td><td class=n>{k}</td></tr>"
             for s, r, n, k in summary]
    label = BACKENDS.get(facts["backend"], facts["backend"] or "the unwrap")
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>artuv-bench dataset gallery</title>",
        f"<style>{CSS}</style></head><body data-visible='{len(shown)}'>",
        "<h1>artuv-bench dataset gallery</h1>",
        f"<p>Made by <code>artuv-bench gallery</code> from a curation run. {e(kept_note)}; of the rejected, at "
        f"most {rejected_per_reason} per reason (a deterministic sample, seed {seed}; "
        "<code>--rejected-per-reason</code> to change). Each card: the artist UV layout and, when the island "
        f"was unwrapped, the {e(label)} layout, placed as the score stage placed them for SSIM (alignment "
        f"<code>{e(facts['alignment'])}</code>, reflection {'allowed' if facts['allow_reflection'] else 'off'}), "
        "both in one frame, faces coloured by their 3D normal."
        + (f" Kept: {lo} &le; SSIM &le; {hi}." if lo is not None and hi is not None else "") + "</p>",
        "<table><tr><th>stage</th><th>reason</th><th>in the run</th><th>shown</th></tr>" + "".join(rows) + "</table>",
        "<div class=bar><label>source <select id=f-source><option value=''>all</option>" + src_opts
        + "</select></label> <label>status <select id=f-reason><option value=''>all</option>"
        "<option value='kept'>kept</option><option value='rejected'>rejected (any reason)</option>" + rsn_opts
        + f"</select></label> <span id=visible-count>{len(shown)}</span> of {len(shown)} cards shown "
        "<span class=m>(the address can set the filter: <code>index.html#source=S&amp;reason=R</code>)</span></div>",
        "<div class=grid>", *(_card_html(c, size) for c in shown), "</div>",
        f"<script>{JS}</script></body></html>"]
    index = out / "index.html"
    index.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return {"index": index, "cards": len(shown), "kept": len(kept), "kept_shown": len(shown_kept),
            "rejected": sum(n for _s, _r, n, _k in summary), "rejected_shown": len(shown_rejected),
            "thumbnails": len(names)}
