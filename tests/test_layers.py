"""Import contracts: the layers of docs/architecture.md, read from the source with ``ast``.

Layers, bottom to top (a module may import only from its own layer or below):

0. ``constants``, ``errors``, ``resources`` (where shipped data lives);
1. models: ``reference/*`` (numpy) and ``kernels/*`` (Taichi twins), ``inputs/*`` (loaders);
2. ``setup``, ``system`` (backend-neutral data and declarations), ``options`` (the one option
   schema);
3. backends: ``reference.simulation`` (numpy) and ``kernels.simulation``, ``kernels.backend``;
4. ``results``, ``api``;
5. everything else (campaigns, statistics, report, export, compare, CLI, bench).

And the contracts of issue 8: the numpy reference imports no Taichi; the kernels import no
pandas; neither backend imports the other; the result layout imports no backend.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "kernels":
        parts = ["taichi_launch", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(source: str) -> set[str]:
    """Absolute module names imported by a source text (``from x import y`` gives x and x.y)."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def sources() -> dict[str, str]:
    files = [
        f
        for f in (REPO / "taichi_launch").rglob("*.py")
        if "kernels" not in f.relative_to(REPO / "taichi_launch").parts
    ]  # the symlink: skip
    files += list((REPO / "kernels").glob("*.py"))
    return {_module_name(f): f.read_text() for f in files}


BACKENDS = ("taichi_launch.reference.simulation", "taichi_launch.kernels.simulation", "taichi_launch.kernels.backend")


def layer(module: str) -> int:
    """The layer of a taichi_launch module (see the module docstring)."""
    name = module.removeprefix("taichi_launch.")
    if name in ("constants", "errors", "resources", "taichi_launch"):
        return 0
    if module in BACKENDS or name == "kernels.runtime":
        return 3
    if name.split(".")[0] in ("reference", "kernels", "inputs"):
        return 1
    if name in ("setup", "system", "options"):
        return 2
    if name in ("results", "api"):
        return 4
    return 5


def _own(imports: set[str]) -> set[str]:
    return {i for i in imports if i.startswith("taichi_launch")}


def _resolve(name: str, known: set[str]) -> str | None:
    """The known module an imported name refers to (``a.b.func`` -> ``a.b``)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def violations(srcs: dict[str, str]) -> list[str]:
    """Every broken contract of a {module: source} mapping, as readable lines."""
    known = set(srcs)
    problems = []
    for mod, text in sorted(srcs.items()):
        imps = imports_of(text)
        if mod.startswith("taichi_launch.reference") and any(i.split(".")[0] == "taichi" for i in imps):
            problems.append(f"{mod} (numpy reference) imports taichi")
        if mod.startswith("taichi_launch.kernels") and any(i.split(".")[0] == "pandas" for i in imps):
            problems.append(f"{mod} (kernels) imports pandas")
        for imp in _own(imps):
            target = _resolve(imp, known)
            if target is None or target == mod:
                continue
            if mod in BACKENDS and target in BACKENDS and mod.split(".")[1] != target.split(".")[1]:
                problems.append(f"{mod} (a backend) imports the other backend {target}")
            if mod == "taichi_launch.results" and target in BACKENDS:
                problems.append(f"{mod} (result layout) imports the backend {target}")
            if layer(target) > layer(mod):
                problems.append(f"{mod} (layer {layer(mod)}) reaches up into {target} (layer {layer(target)})")
    return problems


def test_the_source_tree_keeps_its_layers():
    assert violations(sources()) == []


@pytest.mark.parametrize(
    "module, text, expected",
    [
        ("taichi_launch.reference.gravity", "import taichi as ti", "imports taichi"),
        ("taichi_launch.kernels.gravity", "import pandas", "imports pandas"),
        (
            "taichi_launch.kernels.simulation",
            "from taichi_launch.reference import simulation",
            "imports the other backend",
        ),
        ("taichi_launch.results", "from taichi_launch.kernels.backend import Session", "result layout"),
        ("taichi_launch.system", "from taichi_launch.api import make_setup", "reaches up"),
    ],
)
def test_fabricated_violations_are_caught(module, text, expected):
    srcs = sources()
    srcs[module] = text
    assert any(expected in p for p in violations(srcs)), violations(srcs)
