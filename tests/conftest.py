import builtins
import io
import os
import socket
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


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    """The curation corpus built in code (test_curate.make_corpus): good shapes and every kind of bad file."""
    from test_curate import make_corpus
    return make_corpus(tmp_path_factory.mktemp("corpus"))


@pytest.fixture(scope="session")
def small_cfg():
    from artuv_bench.config import PIPELINES, load_config
    return load_config(PIPELINES / "artuv200k.toml", {"run": {"shard_size": 3}, "score": {"resolution": 96}})


@pytest.fixture(scope="session")
def reference(corpus, small_cfg, tmp_path_factory):
    """``(out, summary)`` of the corpus curated with one job: what every engine and job count must equal."""
    from artuv_bench.curate import runner
    out = tmp_path_factory.mktemp("ref")
    summary = runner.curate(corpus, out, small_cfg, jobs=1, progress=False)
    return out, summary


@pytest.fixture
def guarded(monkeypatch):
    """Record every file opened (by any means Python offers) and fail on any network use."""
    opened, network = [], []

    def recorder(real):
        def wrapper(file, *a, **k):
            if isinstance(file, (str, bytes, os.PathLike)):
                opened.append(os.path.realpath(os.fsdecode(file)))
            return real(file, *a, **k)
        return wrapper

    monkeypatch.setattr(builtins, "open", recorder(builtins.open))
    monkeypatch.setattr(io, "open", recorder(io.open))  # pathlib's
    monkeypatch.setattr(os, "open", recorder(os.open))

    def refuse(*a, **k):
        network.append(a)
        raise AssertionError("a hostile file made the loader use the network")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)
    return opened, network
