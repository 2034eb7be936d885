"""The command line is a thin layer: each command runs end to end on tiny inputs."""
import json

import pandas as pd

from artuv_bench.cli import main
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save


def test_curate_embedded_default_then_resume(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["curate", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "embedded default corpus" in text and "final dataset:" in text and "select" in text
    card = json.loads((out / "dataset_card.json").read_text())
    assert card["stages"]["ingest"]["rows"] >= 12 and card["final"]["islands"] > 0
    assert len(pd.read_parquet(out / "dataset")) == card["final"]["islands"]
    assert main(["curate", "--out", str(out), "--quiet"]) == 0  # resumes: nothing to redo
    assert json.loads((out / "select" / "_stats.json").read_text())["shards_run"] == 0


def test_evaluate_methods_benchmarks_and_leaderboard(tmp_path, capsys):
    folder = tmp_path / "m"
    save(cylinder_three_islands(), folder / "cyl.obj")
    save(bent_strip(), folder / "strip.glb")
    res = tmp_path / "res"
    assert main(["evaluate", "--method", "igl-slim", "--benchmark", "custom", "--folder", str(folder),
                 "--protocol", "given_seams", "--out", str(res), "--quiet"]) == 0
    assert "2 ok, 0 failed" in capsys.readouterr().out
    assert main(["methods"]) == 0 and "blender-minstretch" in capsys.readouterr().out
    assert main(["benchmarks"]) == 0 and "artuv" in capsys.readouterr().out
    assert main(["leaderboard", "--results", str(res), "--out", str(tmp_path / "lb"), "--no-report"]) == 0
    assert (tmp_path / "lb" / "custom.md").is_file()


def test_bad_arguments_give_a_clear_error(tmp_path, capsys):
    assert main(["evaluate", "--method", "nope", "--benchmark", "custom", "--folder", str(tmp_path),
                 "--out", str(tmp_path / "r")]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert main(["curate", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
