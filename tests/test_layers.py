"""Imports run one way only: down the layers (rbrc_cosim/__init__.py lists them). A module
may import from its own layer's folder and from any layer below, never from one above,
whether at the top of the file or inside a function."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# lowest first; a name is a module or folder of rbrc_cosim, or a top-level package
LAYERS = [
    ["rbrc_cosim.scratch"],
    ["rbrc_cosim.errors", "rbrc_cosim.version", "rbrc_cosim.progress", "rbrc_cosim.parallel",
     "rbrc_cosim.workers",
     "rbrc_cosim.data", "rbrc_cosim.examples"],
    ["rbrc_cosim.executor", "rbrc_cosim.cost"],
    ["rbrc_cosim.io"],
    ["rbrc_cosim.fmu", "rbrc_cosim.fmu_sources", "fmus"],
    ["rbrc_cosim.model"],
    ["rbrc_cosim.reliability"],
    ["rbrc_cosim.designer"],
    ["rbrc_cosim.cosim"],
    ["identification"],
    ["rbrc_cosim.analysis"],
    ["rbrc_cosim.demo"],
    ["rbrc_cosim.cli"],
]


def layer_of(module: str) -> tuple[int, str] | None:
    for rank, names in enumerate(LAYERS):
        for name in names:
            if module == name or module.startswith(name + "."):
                return rank, name
    return None


def imports(path: Path, module: str):
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            yield node.lineno, target
            for a in node.names:          # `from rbrc_cosim import model` names a module
                yield node.lineno, f"{target}.{a.name}"


def modules():
    for top in ("rbrc_cosim", "identification", "fmus"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield path, ".".join(parts)


def test_every_module_has_a_layer():
    unplaced = [m for _, m in modules() if m != "rbrc_cosim" and layer_of(m) is None]
    assert not unplaced, f"modules outside every layer: {unplaced}"


def test_imports_go_down_the_layers():
    upward = []
    for path, module in modules():
        if module == "rbrc_cosim":       # the package's front door re-exports from below
            continue
        own_rank, own = layer_of(module)
        for line, target in imports(path, module):
            placed = layer_of(target)
            if target == "rbrc_cosim":
                upward.append(f"{module}:{line} imports the package root")
            elif placed is not None and (placed[0] > own_rank or (
                    placed[0] == own_rank and placed[1] != own)):
                upward.append(f"{module}:{line} imports {target} ({placed[1]}, a layer above "
                              f"or beside {own})")
    assert not upward, "\n".join(upward)


def test_the_check_sees_an_upward_import(tmp_path):
    """The walker finds an import inside a function, relative or absolute."""
    p = tmp_path / "x.py"
    p.write_text("def f():\n    from ..cosim.run import simulate\n    import rbrc_cosim.cli\n")
    found = [t for _, t in imports(p, "rbrc_cosim.model.x")]
    assert "rbrc_cosim.cosim.run" in found and "rbrc_cosim.cli" in found
    assert layer_of("rbrc_cosim.cosim.run")[0] > layer_of("rbrc_cosim.model.x")[0]


# what identification may take from reliability/: the discrete model's computations (the
# ZOH of eq. 10, the Lyapunov pair), never the P(F|θ) model; the plant at θ comes from
# model/ (model.family.PlantFamily)
IDENTIFICATION_FROM_RELIABILITY = {"rbrc_cosim.reliability.discrete.zoh",
                                   "rbrc_cosim.reliability.response.LyapunovPair"}


def test_identification_reaches_the_plant_through_model_only():
    found = []
    for path, module in modules():
        if not module.startswith("identification"):
            continue
        for line, target in imports(path, module):
            if target.startswith("rbrc_cosim.reliability.") and target.count(".") >= 3 \
                    and target not in IDENTIFICATION_FROM_RELIABILITY:
                found.append(f"{module}:{line} imports {target}")
        text = path.read_text()
        if "ConditionalModel" in text or "Layout((), ())" in text:
            found.append(f"{module} builds a P(F|θ) model for its plant")
    assert not found, "\n".join(found)


def module_graph() -> dict[str, set[str]]:
    """Each module's imports of our own modules, type-only and in-function ones included
    (a name imported from a module counts as the module)."""
    names = {m for _, m in modules()}
    graph = {}
    for path, module in modules():
        edges = set()
        for _, target in imports(path, module):
            while target and target not in names:
                target = target.rpartition(".")[0]
            if target and target != module and not module.startswith(target + "."):
                edges.add(target)
        graph[module] = edges
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph`` (a depth-first search's back edges), a package
    importing its own __init__ aside."""
    found, state = [], {}

    def visit(m, path):
        state[m] = "open"
        for t in sorted(graph.get(m, ())):
            if state.get(t) == "open":
                found.append(path[path.index(t):] + [t])
            elif t not in state:
                visit(t, path + [t])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return found


def test_the_house_has_no_import_circle():
    """Drawn from every import (at the top, inside a function, or for type checking only),
    the modules form no circle; the package root, a re-exporting front door, aside."""
    graph = {m: {t for t in e if t != "rbrc_cosim"} for m, e in module_graph().items()
             if m != "rbrc_cosim"}
    found = circles(graph)
    assert not found, "\n".join(" -> ".join(c) for c in found)


def test_the_circle_check_sees_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert circles({"a": {"b"}, "b": set()}) == []
