"""The dataset gallery over a tiny curation of the embedded corpus: content, caps, determinism, browser."""
import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from artuv_bench.cli import main

CARD = re.compile(r"<div class='(card[^']*)' data-source='([^']*)' data-reason='([^']*)' data-stage='([^']*)'>"
                  r"<div class=pics>(.*?)</div><div class=id>(.*?)</div>")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gallery") / "run"
    assert main(["curate", "--out", str(out), "--quiet", "--gallery"]) == 0
    return out


def cards(index: Path) -> list[dict]:
    return [{"cls": m[0], "source": html.unescape(m[1]), "reason": html.unescape(m[2]), "stage": m[3],
             "imgs": re.findall(r"<img src='([^']*)'", m[4]), "id": html.unescape(m[5])}
            for m in CARD.findall(index.read_text(encoding="utf-8"))]


def rejected_reasons(run: Path) -> set[tuple[str, str]]:
    found = set()
    for stage in ("ingest", "split", "filter", "unwrap", "score", "select"):
        df = pd.read_parquet(run / stage, columns=["status", "reason"])
        found |= {(stage, r) for r in df[df.status != "ok"].reason}
    return found


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_every_kept_island_and_each_rejection_reason_is_shown_with_relative_thumbnails(run):
    index = run / "gallery" / "index.html"
    got = cards(index)
    kept = set(pd.read_parquet(run / "dataset", columns=["island_id"]).island_id)
    assert kept and {c["id"] for c in got if c["reason"] == "kept"} == kept
    assert all(c["cls"] == "card kept" and len(c["imgs"]) == 2 for c in got if c["reason"] == "kept")
    reasons = rejected_reasons(run)
    assert {("filter", "fragment"), ("select", "ssim_above_max")} <= reasons
    for stage, reason in reasons:
        assert any(c["stage"] == stage and c["reason"] == reason for c in got), (stage, reason)
    fragment = [c for c in got if c["reason"] == "fragment"]
    assert fragment and all(len(c["imgs"]) == 1 for c in fragment)  # artist only: never unwrapped
    assert {c["source"] for c in got} == {"folder"}
    text = index.read_text(encoding="utf-8")
    assert "id=f-source" in text and "id=f-reason" in text and "<option value='fragment'>" in text
    assert "<script>" in text and "visible-count" in text and "SSIM" in text
    imgs = [src for c in got for src in c["imgs"]]
    assert imgs and all(src.startswith("thumbs/") and src.endswith(".png") for src in imgs)
    assert all((index.parent / src).stat().st_size > 100 for src in imgs)
    assert sorted(p.name for p in (index.parent / "thumbs").iterdir()) == sorted(s[len("thumbs/"):] for s in imgs)
    assert "file:" not in text and str(run) not in text  # nothing absolute


def test_two_runs_write_identical_files(run, tmp_path):
    other = tmp_path / "g"
    assert main(["gallery", str(run), "--out", str(other)]) == 0
    assert main(["gallery", str(run), "--out", str(other)]) == 0  # again over its own output
    assert files(other) == files(run / "gallery")


def test_caps_sample_deterministically_say_so_and_drop_stale_thumbnails(run, tmp_path, capsys):
    out = tmp_path / "g"
    assert main(["gallery", str(run), "--out", str(out)]) == 0
    full = cards(out / "index.html")
    n_kept = len(pd.read_parquet(run / "dataset"))
    assert n_kept > 2 and sum(c["reason"] == "kept" for c in full) == n_kept
    assert main(["gallery", str(run), "--out", str(out), "--max-kept", "2", "--rejected-per-reason", "1"]) == 0
    assert f"gallery: 2 of {n_kept} kept" in capsys.readouterr().out
    got = cards(out / "index.html")
    assert sum(c["reason"] == "kept" for c in got) == 2
    assert f"Showing 2 of {n_kept} kept islands: a deterministic sample" in (out / "index.html").read_text()
    by_reason = {}
    for c in got:
        by_reason.setdefault((c["stage"], c["reason"]), []).append(c["id"])
    assert set(by_reason) == {(c["stage"], c["reason"]) for c in full}
    assert all(len(v) == (2 if k[1] == "kept" else 1) for k, v in by_reason.items())
    assert len(list((out / "thumbs").iterdir())) == sum(len(c["imgs"]) for c in got)
    again = tmp_path / "again"
    assert main(["gallery", str(run), "--out", str(again), "--max-kept", "2", "--rejected-per-reason", "1"]) == 0
    assert files(again) == files(out)


def test_unwrap_and_ingest_failures_new_score_columns_and_another_alignment(run, tmp_path):
    """Rows rewritten by hand: unwrap failures, an object failing ingest, score columns added and removed,
    and the run's score alignment set to ``box`` (the unit-square frame)."""
    work = tmp_path / "run"
    shutil.copytree(run, work, ignore=shutil.ignore_patterns("gallery", "embedded-source"))
    unwrap_part = next((work / "unwrap").glob("part-*.parquet"))
    u = pd.read_parquet(unwrap_part)
    failed, slow = sorted(u.island_id)[:2]
    at = u.island_id == failed
    u.loc[at, ["status", "reason", "error"]] = ["error", "blender_failed", "Blender crashed"]
    u.loc[u.island_id == slow, ["status", "reason"]] = ["dropped", "unwrap_not_converged"]  # layout kept
    u["uv_unwrap"] = [[] if a else v for a, v in zip(at, u["uv_unwrap"])]
    u.to_parquet(unwrap_part)
    score_part = next((work / "score").glob("part-*.parquet"))
    s = pd.read_parquet(score_part).drop(columns=["rotation_deg"])
    s["align_iterations"] = 7
    s["history"] = [[0.1, 0.2]] * len(s)
    s.to_parquet(score_part)
    ingest_part = next((work / "ingest").glob("part-*.parquet"))
    i = pd.read_parquet(ingest_part)
    bad = {"object_id": "bad/truncated.glb", "source": "folder", "status": "error", "reason": "load_error",
           "error": "truncated file"}
    pd.concat([i, pd.DataFrame([bad])], ignore_index=True).to_parquet(ingest_part)
    meta = json.loads((work / "run.json").read_text())
    meta["config"]["score"]["alignment"] = "box"
    (work / "run.json").write_text(json.dumps(meta))
    assert main(["gallery", str(work)]) == 0
    index = work / "gallery" / "index.html"
    got = {c["id"]: c for c in cards(index)}
    assert got[failed]["stage"] == "unwrap" and got[failed]["reason"] == "blender_failed"
    assert len(got[failed]["imgs"]) == 1
    assert got[slow]["reason"] == "unwrap_not_converged" and len(got[slow]["imgs"]) == 2
    assert got["bad/truncated.glb"]["stage"] == "ingest" and got["bad/truncated.glb"]["imgs"] == []
    text = index.read_text()
    assert "unwrap: blender_failed" in text and "ingest: load_error" in text and "align_iterations 7" in text
    assert "history" not in text and "rotation_deg" not in text and "alignment <code>box</code>" in text


def test_a_folder_that_is_not_a_run_is_a_clear_error(tmp_path, capsys):
    assert main(["gallery", str(tmp_path)]) == 2
    assert "not a curation run folder" in capsys.readouterr().err


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def dump_dom(url: str, profile: Path) -> str:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--virtual-time-budget=3000", "--dump-dom", url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)")
def test_the_filter_works_in_headless_chromium(run, tmp_path):
    index = run / "gallery" / "index.html"
    got = cards(index)
    n_kept = sum(c["reason"] == "kept" for c in got)
    n_fragment = sum(c["reason"] == "fragment" for c in got)
    for query, expected in [("", len(got)), ("source=folder&reason=kept", n_kept), ("reason=fragment", n_fragment),
                            ("reason=rejected", len(got) - n_kept), ("source=nowhere", 0)]:
        dom = dump_dom(index.as_uri() + "#" + query, tmp_path / "profile")
        assert f'<span id="visible-count">{expected}</span>' in dom, query
        assert f'data-visible="{expected}"' in dom
        shown = re.findall(r'<div class="card[^"]*"([^>]*)>', dom)
        assert len(shown) == len(got) and sum("hidden" not in attrs for attrs in shown) == expected, query
