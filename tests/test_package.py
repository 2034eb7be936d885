"""The package as a user installs it: a built wheel, installed outside the repository, runs."""
import os
import subprocess
import sys
import zipfile

import pytest


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("wheel")
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(root / "dist"), repo], capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        pytest.skip(f"cannot build a wheel here: {r.stderr[-300:]}")
    wheel = next((root / "dist").glob("artuv_bench-*.whl"))
    target = root / "site"
    with zipfile.ZipFile(wheel) as z:              # what pip install puts in site-packages
        z.extractall(target)
    return wheel, target


def run_outside(target, cwd, code):
    env = {**os.environ, "PYTHONPATH": str(target)}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_the_wheel_carries_its_data(installed):
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("artuv_bench/pipelines/artuv200k.toml", "artuv_bench/data/manifest.csv",
              "artuv_bench/data/realistic_manifest.csv", "artuv_bench/data/models/artuv-small.pt",
              "artuv_bench/data/models/seamgpt-small.pt", "artuv_bench/data/reported.json"):
        assert f in names, f


def test_curate_runs_from_an_installed_wheel_outside_the_repository(installed, tmp_path):
    _, target = installed
    code = ("import sys; import artuv_bench, artuv_bench.cli as c; "
            "assert artuv_bench.__file__.startswith(%r), artuv_bench.__file__; "
            "sys.exit(c.main(['curate', '--out', 'run', '--quiet', '--set', 'unwrap.iterations=10', "
            "'--set', 'unwrap.tolerance=0']))") % str(target)
    r = run_outside(target, tmp_path, code)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "run" / "dataset_card.md").is_file()
