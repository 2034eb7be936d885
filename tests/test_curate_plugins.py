"""Plugin curation stages ([stages] extra): what is refused before any work, what a raising plugin
leaves, and what a version bump redoes."""
import json

import pandas as pd
import pyarrow as pa
import pytest

from artuv_bench.config import load_config
from artuv_bench.curate import runner
from artuv_bench.curate.base import STATUS_FIELDS, Stage, StageResult
from artuv_bench.curate.plugins import StageError, pipeline
from artuv_bench.geometry.shapes import bent_strip, cylinder_three_islands
from artuv_bench.io.writers import save

ROWS = pa.schema([("island_id", pa.string()), ("object_id", pa.string()), *STATUS_FIELDS])


class Plugin(Stage):
    name, version, inputs, schema = "extra1", "1", ("split",), ROWS

    def process(self, inputs, cfg):
        return StageResult([])


def make(**attrs):
    return type("P", (Plugin,), attrs)


def resolve(monkeypatch, *stages, **options):
    """``pipeline`` over the config naming ``stages`` (classes published as module attributes)."""
    import sys
    import types
    mod = types.ModuleType("plugin_fixtures")
    for i, cls in enumerate(stages):
        setattr(mod, f"S{i}", cls)
    monkeypatch.setitem(sys.modules, "plugin_fixtures", mod)
    from artuv_bench.curate import plugins
    plugins._load.cache_clear()
    cfg = load_config(overrides={"stages": {"extra": [f"plugin_fixtures:S{i}" for i in range(len(stages))],
                                            **options}})
    return pipeline(cfg, runner.STAGES)


def test_plugin_stages_come_after_the_built_ins_in_input_order(monkeypatch):
    a = make(name="a", inputs=("b",))
    b = make(name="b", inputs=("split", "select"))
    assert [s.name for s in resolve(monkeypatch, a, b)] == [*runner.BY_NAME, "b", "a"]


@pytest.mark.parametrize("attrs, options, message", [
    ({"inputs": ("nope",)}, {}, "has input 'nope', which is no stage"),
    ({"name": "filter"}, {}, "a built-in stage's or table's name"),
    ({"name": "dataset"}, {}, "a built-in stage's or table's name"),
    ({"schema": None}, {}, "declares no schema"),
    ({"schema": pa.schema([("island_id", pa.string()), ("object_id", pa.string())])}, {}, "lacks status, reason"),
    ({"name": "Bad Name"}, {}, "needs a name of lower-case letters"),
    ({"config": ("nosuch",)}, {}, "reads config section 'nosuch'"),
    ({"config": "score"}, {}, "config must be a tuple"),
    ({"inputs": "split"}, {}, "inputs must be a tuple"),
    ({"version": 2}, {}, "needs a version string"),
    ({}, {"other": {"x": 1}}, "[stages.other] names no stage"),
])
def test_a_wrong_plugin_is_refused_clearly(monkeypatch, attrs, options, message):
    with pytest.raises(StageError) as err:
        resolve(monkeypatch, make(**attrs), **options)
    assert message in str(err.value)


def test_a_cycle_and_a_repeated_name_are_refused(monkeypatch):
    with pytest.raises(StageError, match="form a cycle"):
        resolve(monkeypatch, make(name="a", inputs=("b",)), make(name="b", inputs=("a",)))
    with pytest.raises(StageError, match="are both named 'extra1'"):
        resolve(monkeypatch, make(), make())


def test_a_plugin_option_it_does_not_declare_is_refused(monkeypatch):
    from artuv_bench.curate.plugins import own_config
    with pytest.raises(StageError, match="unknown config key 'stages.extra1.limt'"):
        resolve(monkeypatch, make(defaults={"limit": 2.0}), extra1={"limt": 3.0})
    with pytest.raises(StageError, match="'stages.extra1.limit' must be float"):
        resolve(monkeypatch, make(defaults={"limit": 2.0}), extra1={"limit": True})
    stage = resolve(monkeypatch, make(defaults={"limit": 2.0}), extra1={"limit": 3})[-1]
    assert own_config(stage, {"stages": {"extra1": {"limit": 3}}}) == {"limit": 3.0}
    with pytest.raises(ValueError, match="stages.extra"):
        load_config(overrides={"stages": {"extra": "plugin_fixtures:S0"}})


def test_no_plugin_configured_leaves_the_config_the_recipes():
    assert "stages" not in load_config()


PLUGIN = '''
import os
import pyarrow as pa
from artuv_bench.curate.base import STATUS_FIELDS, Stage, StageResult, status


class Count(Stage):
    """The number of islands of each object in the split table."""
    name = "count"
    version = "{version}"
    inputs = ("split",)
    key = "object_id"
    schema = pa.schema([("object_id", pa.string()), ("islands", pa.int64()), *STATUS_FIELDS])

    def process(self, inputs, cfg):
        split = inputs["split"]
        if os.environ.get("COUNT_RAISES") and (split["object_id"] == "strip.glb").any():
            raise ZeroDivisionError("on purpose")
        counts = split.groupby("object_id").size()
        return StageResult([{{"object_id": o, "islands": int(n), **status()}} for o, n in counts.items()])
'''


def test_a_raising_plugin_stops_the_run_and_a_rerun_redoes_only_its_missing_shard(tmp_path, monkeypatch):
    corpus = tmp_path / "corpus"
    save(cylinder_three_islands(16), corpus / "cyl.obj")
    save(bent_strip(), corpus / "strip.glb")
    (tmp_path / "countstage.py").write_text(PLUGIN.format(version="1"))
    monkeypatch.chdir(tmp_path)          # plugin stages are imported from the folder the run starts in
    from artuv_bench.curate import plugins
    plugins._load.cache_clear()
    cfg = load_config(overrides={"run": {"shard_size": 1}, "unwrap": {"iterations": 10, "tolerance": 0.0},
                                 "stages": {"extra": ["countstage:Count"]}})
    out = tmp_path / "out"
    monkeypatch.setenv("COUNT_RAISES", "1")
    with pytest.raises(StageError, match=r"plugin stage 'count' raised on shard \d+ \(ZeroDivisionError: on purp"):
        runner.curate(corpus, out, cfg, progress=False)
    assert (out / "validate" / "_stats.json").is_file()     # every built-in stage completed first
    n_done = len(list((out / "count" / "_markers").glob("*.json")))
    monkeypatch.delenv("COUNT_RAISES")
    summary = runner.curate(corpus, out, cfg, progress=False)
    assert summary["count"]["shards_run"] == summary["count"]["shards"] - n_done == 1
    assert {s["shards_run"] for name, s in summary.items() if name != "count"} == {0}
    counts = pd.read_parquet(out / "count").set_index("object_id")["islands"]
    assert counts.to_dict() == {"cyl.obj": 3, "strip.glb": 1}

    # a new version of the plugin redoes all its parts, and nothing else
    (tmp_path / "countstage.py").write_text(PLUGIN.format(version="2"))
    import sys
    sys.modules.pop("countstage", None)
    plugins._load.cache_clear()
    summary = runner.curate(corpus, out, cfg, progress=False)
    assert summary["count"]["shards_run"] == summary["count"]["shards"]
    assert {s["shards_run"] for name, s in summary.items() if name != "count"} == {0}
    marker = json.loads((out / "count" / "_markers" / "part-00000.json").read_text())
    assert marker["stats"]["status"] == {"ok": marker["stats"]["rows"]}
