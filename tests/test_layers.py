"""Import contracts: the layers of docs/architecture.md, read from the source with ``ast``.

The layer of a module is its folder (a flat module of ``taichi_launch/`` has its own); bottom to
top, a module may import only from its own layer or below:

0. ``constants``, ``errors``, ``resources`` (where shipped data lives), the package itself;
1. models: ``reference/*`` (numpy) and ``kernels/*`` (Taichi twins), ``inputs/*`` (loaders);
2. ``core/*``: ``setup``, ``system`` (backend-neutral data and declarations), ``options`` (the one
   option schema);
3. backends: ``reference.simulation`` (numpy) and ``kernels.simulation``, ``kernels.backend``,
   ``kernels.runtime``;
4. ``results``, ``api``;
5. ``batch/*`` (campaigns), ``analysis/*`` (statistics, report, export, compare), ``tools/*``
   (bench, profiling, roofline) and ``cli/*`` (the command, a module per subcommand).

A module in no layer (a new flat module or folder) is a violation until it is given one here.
And the contracts of issue 8: the numpy reference imports no Taichi; the kernels import no
pandas; neither backend imports the other; the result layout imports no backend. Issue 30: no
project module imports a module by its old flat path (``taichi_launch.MOVED``, kept for users);
the old paths give the same module objects as the new ones.
"""

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_launch import MOVED

REPO = Path(__file__).resolve().parents[1]


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[0] == "kernels":
        parts = ["taichi_launch", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


@functools.cache
def imports_of(source: str) -> frozenset[str]:
    """Absolute module names imported by a source text (``from x import y`` gives x and x.y).
    Cached by text: each fabricated violation re-reads every module, of which only one changed."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return frozenset(out)


def sources() -> dict[str, str]:
    files = [
        f
        for f in (REPO / "taichi_launch").rglob("*.py")
        if "kernels" not in f.relative_to(REPO / "taichi_launch").parts
    ]  # the symlink: skip
    files += list((REPO / "kernels").glob("*.py"))
    return {_module_name(f): f.read_text() for f in files}


BACKENDS = ("taichi_launch.reference.simulation", "taichi_launch.kernels.simulation", "taichi_launch.kernels.backend")


#: the layer of each folder of taichi_launch/ (kernels/: its Taichi twins) and of each flat module
FOLDER_LAYERS = {"reference": 1, "kernels": 1, "inputs": 1, "core": 2, "batch": 5, "analysis": 5, "tools": 5, "cli": 5}
FLAT_LAYERS = {"taichi_launch": 0, "constants": 0, "errors": 0, "resources": 0, "results": 4, "api": 4}


def layer(module: str) -> int | None:
    """The layer of a taichi_launch module (see the module docstring); None: in no layer."""
    if module in BACKENDS or module == "taichi_launch.kernels.runtime":
        return 3
    parts = module.split(".")
    if len(parts) > 2 or (len(parts) == 2 and parts[1] in FOLDER_LAYERS):
        return FOLDER_LAYERS.get(parts[1])
    return FLAT_LAYERS.get(parts[-1])


def old_path(name: str) -> str | None:
    """The old flat module path (``taichi_launch.MOVED``) an imported name goes through, if any."""
    parts = name.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 and parts[0] == "taichi_launch" and parts[1] in MOVED else None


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
        if layer(mod) is None:
            problems.append(f"{mod} is in no layer (tests/test_layers.py: FOLDER_LAYERS, FLAT_LAYERS)")
            continue
        for imp in sorted(_own(imps)):
            if old_path(imp):
                problems.append(f"{mod} imports the old path {old_path(imp)} (use {MOVED[imp.split('.')[1]]})")
                continue
            target = _resolve(imp, known)
            if target is None or target == mod:
                continue
            if mod in BACKENDS and target in BACKENDS and mod.split(".")[1] != target.split(".")[1]:
                problems.append(f"{mod} (a backend) imports the other backend {target}")
            if mod == "taichi_launch.results" and target in BACKENDS:
                problems.append(f"{mod} (result layout) imports the backend {target}")
            if (layer(target) or 0) > layer(mod):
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
        ("taichi_launch.core.system", "from taichi_launch.api import make_setup", "reaches up"),
        ("taichi_launch.core.options", "from taichi_launch.batch.config import load_campaign", "reaches up"),
        ("taichi_launch.inputs.vehicle_toml", "from taichi_launch.core import setup", "reaches up"),
        ("taichi_launch.analysis.report", "from taichi_launch import campaign", "old path"),
        ("taichi_launch.cli", "import taichi_launch.system as S", "old path"),
        ("taichi_launch.api", "from taichi_launch.options import OPTIONS", "old path"),
        ("taichi_launch.newthing", "import numpy", "in no layer"),
        ("taichi_launch.campaign.run", "import numpy", "in no layer"),
    ],
)
def test_fabricated_violations_are_caught(module, text, expected):
    srcs = sources()
    srcs[module] = text
    assert any(expected in p for p in violations(srcs)), violations(srcs)


def test_every_folder_has_a_package_docstring():
    for init in (REPO / "taichi_launch").glob("*/__init__.py"):
        if init.parent.name != "kernels":
            assert ast.get_docstring(ast.parse(init.read_text())), init


# a fresh interpreter: the old paths are imported before the new ones (the finder's path), in
# each of the ways a user's code can name them
_OLD_PATHS = r"""
import importlib, sys
import taichi_launch
from taichi_launch import MOVED
for old, new in MOVED.items():
    mod = importlib.import_module(f"taichi_launch.{old}")
    assert mod is sys.modules[new] is sys.modules[f"taichi_launch.{old}"], old
    assert mod.__name__ == mod.__spec__.name == new, (old, mod.__spec__)
    assert getattr(taichi_launch, old) is mod, old
    ns = {}
    exec(f"from taichi_launch import {old} as m", ns)
    assert ns["m"] is mod, old
from taichi_launch.system import STATE_VARS
import taichi_launch.core.system as S
assert STATE_VARS is S.STATE_VARS
import taichi_launch.campaign as c, taichi_launch.batch.run as r
r.some_global = 1                       # a rebound global is seen under both names
assert c.some_global == 1
try:
    import taichi_launch.no_such_module
except ModuleNotFoundError:
    pass
else:
    raise AssertionError("an unknown name imported")
assert not hasattr(taichi_launch, "no_such_module")
print("ok", len(MOVED))
"""


def test_old_module_paths_are_the_same_modules():
    """Every old flat path of MOVED imports (import, from-import, attribute, a name from it) and
    is the module of its new path, with that module's own name and spec; unknown names fail."""
    out = subprocess.run([sys.executable, "-c", _OLD_PATHS], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1].split() == ["ok", str(len(MOVED))]  # after Taichi's banner


def test_the_moved_targets_are_the_moved_files():
    """MOVED names every module of the four folders, and only those (each once)."""
    files = {
        ".".join(("taichi_launch", *f.relative_to(REPO / "taichi_launch").with_suffix("").parts))
        for d in ("core", "batch", "analysis", "tools")
        for f in (REPO / "taichi_launch" / d).glob("[!_]*.py")
    }
    assert set(MOVED.values()) <= files
    assert len(set(MOVED.values())) == len(MOVED)
    assert not (set(MOVED) & {p.stem for p in (REPO / "taichi_launch").glob("*.py")})  # no old file left


def test_tests_and_scripts_import_the_new_paths():
    """The old paths are for users' code: the repository's tests and scripts use the new ones."""
    bad = [
        f"{f.relative_to(REPO)}: {old_path(i)}"
        for f in [*(REPO / "tests").glob("*.py"), *(REPO / "scripts").glob("*.py")]
        for i in sorted(imports_of(f.read_text()))
        if old_path(i)
    ]
    assert bad == []


def test_every_folder_is_a_package_of_the_wheel():
    """pyproject's packages list every folder of taichi_launch/ (a folder missing there is left out
    of the wheel, and the installed package fails to import it)."""
    import tomllib

    packages = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {f"taichi_launch.{init.parent.name}" for init in (REPO / "taichi_launch").glob("*/__init__.py")}
    assert folders <= packages, folders - packages
