"""The package's layers, read from its imports: no module imports a higher layer, and no import
cycle exists. Every ``import`` and ``from ... import`` of the package counts, those inside
functions too (a deferred import is still a dependency)."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "pi2jax"

# Lowest first. A module may import its own layer and the layers before it.
LAYERS = ("base", "maths", "physics", "engines", "methods", "learner", "tasks", "files", "figures",
          "commands")
COMMANDS = ("cli", "distributed", "host_exchange", "launch", "replay", "robustness", "train")  # pi2jax/<name>.py


def layer_of(module: str) -> str:
    """The layer of ``pi2jax.<...>``: its subpackage, "commands" for the command modules, and
    "base" for the package itself (its ``__init__`` gives the CPU settings and the version)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "base"
    if len(parts) == 2 and parts[1] in COMMANDS:
        return "commands"
    if parts[1] not in LAYERS:
        raise AssertionError(f"{module} is in no layer: put it in one of {', '.join(LAYERS)}")
    return parts[1]


def modules() -> dict:
    """{dotted name: path} of every module of the package."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = ("pi2jax", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(name: str, path: pathlib.Path, known: dict) -> set:
    """The package's modules that module ``name`` imports."""
    found = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base)
    return {m for m in found if m in known and m != name}


def graph() -> dict:
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def test_every_module_is_in_a_layer():
    for name in modules():
        assert layer_of(name) in LAYERS


def test_no_module_imports_a_higher_layer():
    wrong = []
    for name, deps in graph().items():
        for dep in deps:
            if LAYERS.index(layer_of(dep)) > LAYERS.index(layer_of(name)):
                wrong.append(f"{name} ({layer_of(name)}) imports {dep} ({layer_of(dep)})")
    assert not wrong, "\n".join(sorted(wrong))


def cycles(edges: dict) -> list:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in edges:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    assert cycles(graph()) == []


@pytest.mark.parametrize("edges, expect", [
    ({"a": {"b"}, "b": {"a"}, "c": set()}, [["a", "b"]]),
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),
])
def test_the_cycle_finder_finds_cycles(edges, expect):
    assert cycles(edges) == expect


def test_the_reader_sees_deferred_and_relative_imports(tmp_path):
    known = {"pi2jax.maths.dmp": None, "pi2jax.learner.task": None, "pi2jax.learner": None}
    path = tmp_path / "x.py"
    path.write_text("def f():\n    from pi2jax.learner import task\n\nfrom . import dmp\n")
    assert imports("pi2jax.maths.x", path, known) == {"pi2jax.learner.task", "pi2jax.maths.dmp"}
