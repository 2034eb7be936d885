import os
from pathlib import Path

import pytest

# bpy must be imported before pymeshlab in any process (both ship Embree)
import bpy  # noqa: F401


def data_root() -> Path | None:
    root = os.environ.get("ARTUV_BENCH_DATA", "")
    return Path(root) if root and Path(root, "MANIFEST.csv").is_file() else None


@pytest.fixture(scope="session")
def data():
    root = data_root()
    if root is None:
        pytest.skip("ARTUV_BENCH_DATA is not set to a data root with MANIFEST.csv (make test sets it to ../shared/data)")
    return root


@pytest.fixture(scope="session")
def cfg():
    from artuv_bench.config import PIPELINES, load_config
    return load_config(PIPELINES / "artuv200k.toml")
