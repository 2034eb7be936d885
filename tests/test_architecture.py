"""The import graph of the package flows one way: no cycles, counting the imports inside functions
(105 of 213 internal imports were there when three cycles ran through them), and the numeric core
never imports the orchestration."""
import ast
import itertools
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "artuv_bench"

#: the core: geometry, meshes, metrics, charts; none of them may import what runs or reports
CORE = ("artuv_bench.geometry", "artuv_bench.geometry.mesh", "artuv_bench.io.checks", "artuv_bench.errors",
        "artuv_bench.geometry.charts", "artuv_bench.geometry.islands", "artuv_bench.geometry.overlap", "artuv_bench.geometry.render",
        "artuv_bench.metrics")
ORCHESTRATION = ("artuv_bench.cli", "artuv_bench.evaluation.evaluate", "artuv_bench.evaluation.worker", "artuv_bench.publish.leaderboard",
                 "artuv_bench.publish.report", "artuv_bench.evaluation.catalog", "artuv_bench.curate.runner", "artuv_bench.publish.gallery")


def modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its file (top level or in a function)."""
    mods = modules()
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                base = package[:len(package) - node.level + 1] if node.level else []
                name = ".".join(base + ([node.module] if node.module else []))
                subs = [f"{name}.{a.name}" for a in node.names if f"{name}.{a.name}" in mods]
                targets = subs or [name]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                while t and t not in mods:            # a name inside a module: the module
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = itertools.count()

    def visit(v):
        index[v] = low[v] = next(counter)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_finds_a_cycle_through_a_function_level_import():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_in_the_package():
    graph = import_graph()
    assert len(graph) > 50 and "artuv_bench.evaluation.worker" in graph["artuv_bench.evaluation.catalog"]
    assert cycles(graph) == []


def test_the_numeric_core_does_not_import_the_orchestration():
    graph = import_graph()
    bad = {m: sorted(t for t in ts if t.startswith(ORCHESTRATION))
           for m, ts in graph.items() if m.startswith(CORE)}
    assert {m: t for m, t in bad.items() if t} == {}


#: the package's folders (and root modules), lowest first: a module may import only from its own
#: layer or a lower one (README, "Layout")
LAYERS = (
    ("errors", "registry"),
    ("geometry",),
    ("config",),
    ("metrics",),
    ("solvers",),
    ("sandbox", "execution"),
    ("io",),
    ("methods",),
    ("evaluation",),
    ("curate",),
    ("publish",),
    ("models",),
    ("cli",),
)


def _layer(module: str) -> int:
    part = module.split(".")[1] if module.count(".") else ""
    for i, names in enumerate(LAYERS):
        if part in names:
            return i
    raise AssertionError(f"{module} is in no layer of LAYERS: add its folder there (and to the README)")


def upward(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{a} -> {b}" for a, targets in graph.items() if a != "artuv_bench" for b in targets
                  if b != "artuv_bench" and _layer(b) > _layer(a))


def test_folders_import_only_downward():
    up = upward(import_graph())
    assert not up, "imports that go up the layers:\n" + "\n".join(up)


def test_the_layer_check_sees_an_upward_import():
    """The check itself, on a made-up graph: the geometry importing the evaluation is reported, the
    evaluation importing the geometry is not, and a folder outside LAYERS is an error."""
    graph = {"artuv_bench.geometry.islands": {"artuv_bench.evaluation.evaluate", "artuv_bench.errors"},
             "artuv_bench.evaluation.evaluate": {"artuv_bench.geometry.islands"}}
    assert upward(graph) == ["artuv_bench.geometry.islands -> artuv_bench.evaluation.evaluate"]
    try:
        _layer("artuv_bench.newfolder.x")
    except AssertionError as exc:
        assert "LAYERS" in str(exc)
    else:
        raise AssertionError("an unknown folder was given a layer")
