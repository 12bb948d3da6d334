"""Twin completeness: every numpy model has a Taichi twin with the same names and arguments.

The contract (docs/architecture.md, "Rules for a model module"):

* every module ``taichi_launch/reference/<m>.py`` except ``simulation`` has a module
  ``kernels/<m>.py`` (``taichi_launch.kernels.<m>``), and every kernels module except the
  infrastructure (``runtime``, ``backend``, ``polymath``: the kernels' transcendentals, where
  the numpy twin calls numpy's libm) and ``simulation`` has a reference module;
* every function or class in a reference module's ``__all__`` whose docstring does not start
  with "Host-only" exists in the kernels module as a ``@ti.func`` with the SAME argument names
  in the same order; the only trailing extras allowed are those listed in ``ALLOWED_EXTRAS``;
* every public ``@ti.func`` defined in a kernels module (no leading underscore; in its
  ``__all__`` when it has one) has a numpy twin in the reference module's ``__all__``;
* the numpy wiring functions of ``reference.simulation`` have ``@ti.func`` methods of the same
  names on ``kernels.simulation.Ensemble`` (a ``ti.data_oriented`` class);
* every twin module has a parity test file ``tests/test_parity_<m>.py``.

The checkers return lists of problems (empty = fine), so the negative tests at the end can
show that each rule catches a fabricated violation. Importing the kernels modules needs no
``ti.init``.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import types
from pathlib import Path

import pytest
from taichi.lang.kernel_impl import Func

import taichi_launch.kernels
import taichi_launch.reference

REPO = Path(__file__).resolve().parents[1]
REFERENCE_DIR = REPO / "taichi_launch" / "reference"
KERNELS_DIR = REPO / "kernels"
TESTS_DIR = REPO / "tests"

#: Kernels modules that are infrastructure, not models (no numpy twin).
KERNEL_INFRASTRUCTURE = ("runtime", "backend", "polymath")
#: The wiring module: its twin is the Ensemble class, checked by name (check_wiring).
WIRING = "simulation"
#: (module, function) -> the extra trailing arguments its Taichi twin may take. Anything else
#: after the numpy arguments is an error, so a new extra must be added here on purpose.
ALLOWED_EXTRAS = {
    ("mass", "composite"): ("member",),
    ("thrust", "thrust_magnitude"): ("n_rows", "thruster"),
    ("aero", "model_loads"): ("member",),  # issue 13: the member whose runtime constants are read
    ("table", "bracket"): ("hint",),  # issue 17: an index tried before the search (never changes the result)
}
#: The numpy wiring functions that must have an Ensemble method of the same name.
WIRING_FUNCTIONS = (
    "window_update",
    "stage_settling",
    "environment",
    "evaluate",
    "thrust_directions",
    "thrust_state",
    "guidance_command",
    "mass_properties",
    "era",
    "end_altitude",
    "step",
    # issue 26: apogee / max Mach, the launch rail, the ground impact point
    "flight_accumulate",
    "rail_derivatives",
    # issue 27: the step in segments, events located inside it
    "segment_rotations",
    "segment_length",
    "events_due",
    "next_breakpoint",
    "segment_end",
    "q_dyn_at",
    "debris_advance",
    # issue 28: the running loads
    "running_loads_update",
    "loads_accumulate",
    # issue 27 item 4: the per-phase steps
    "member_phase",
)


# --------------------------------------------------------------------------- checkers


def folder_modules(folder: Path) -> set[str]:
    """Module names of the ``*.py`` files of a folder (``__init__`` left out)."""
    return {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}


def package_modules(package) -> set[str]:
    """Module names pkgutil finds in an imported package (no subpackages)."""
    return {m.name for m in pkgutil.iter_modules(package.__path__) if not m.ispkg}


def check_module_lists(reference: set[str], kernels: set[str]) -> list[str]:
    """Problems with the module pairing (rule 1)."""
    problems = [f"reference.{m} has no kernels module kernels/{m}.py" for m in sorted(reference - kernels - {WIRING})]
    problems += [
        f"kernels.{m} has no numpy twin taichi_launch/reference/{m}.py"
        for m in sorted(kernels - reference - set(KERNEL_INFRASTRUCTURE) - {WIRING})
    ]
    problems += [
        f"{m}: the wiring module is missing on the {side} side"
        for side, names in (("reference", reference), ("kernels", kernels))
        for m in (WIRING,)
        if m not in names
    ]
    return problems


def ti_func_source(obj):
    """The original Python function of a ``@ti.func`` object, or None for anything else."""
    wrapper = getattr(obj, "func", None)
    if getattr(obj, "_is_taichi_function", False) and isinstance(wrapper, Func):
        return wrapper.func
    return None


def is_host_only(obj) -> bool:
    return (inspect.getdoc(obj) or "").startswith("Host-only")


def argument_names(fn) -> tuple[str, ...]:
    return tuple(inspect.signature(fn).parameters)


def required_twins(ref_mod) -> dict[str, object]:
    """{name: object} of the functions/classes in ``__all__`` that need a Taichi twin."""
    names = getattr(ref_mod, "__all__", None)
    if names is None:
        raise AssertionError(f"{ref_mod.__name__} has no __all__")
    out = {}
    for name in names:
        obj = getattr(ref_mod, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and not is_host_only(obj):
            out[name] = obj
    return out


def public_kernel_funcs(ker_mod) -> dict[str, object]:
    """{name: original function} of the public @ti.func defined in a kernels module."""
    names = getattr(ker_mod, "__all__", None)
    if names is None:
        names = [n for n in vars(ker_mod) if not n.startswith("_")]
    out = {}
    for name in names:
        fn = ti_func_source(getattr(ker_mod, name, None))
        if fn is not None and not name.startswith("_") and fn.__module__ == ker_mod.__name__:
            out[name] = fn
    return out


def check_twin_pair(ref_mod, ker_mod, module: str, extras=ALLOWED_EXTRAS) -> list[str]:
    """Problems between a reference module and its kernels module (rules 2 and 3)."""
    problems = []
    for name, obj in required_twins(ref_mod).items():
        where = f"{module}.{name}"
        if not inspect.isfunction(obj):
            problems.append(
                f"{where}: a class in __all__ without 'Host-only.' (no Taichi twin possible; mark it Host-only)"
            )
            continue
        fn = ti_func_source(getattr(ker_mod, name, None))
        if fn is None:
            problems.append(f"{where}: no @ti.func of that name in the kernels module")
            continue
        ref_args, ker_args = argument_names(obj), argument_names(fn)
        if ker_args[: len(ref_args)] != ref_args:
            problems.append(f"{where}: argument names differ: numpy {ref_args}, Taichi {ker_args}")
            continue
        extra = ker_args[len(ref_args) :]
        allowed = tuple(extras.get((module, name), ()))
        if extra != allowed:
            problems.append(
                f"{where}: Taichi twin has trailing extra arguments {extra}, "
                f"allowed {allowed} (ALLOWED_EXTRAS in tests/test_twins.py)"
            )
    numpy_names = set(getattr(ref_mod, "__all__", ()))
    for name in public_kernel_funcs(ker_mod):
        obj = getattr(ref_mod, name, None)
        if name not in numpy_names or not inspect.isfunction(obj):
            problems.append(f"{module}.{name}: public @ti.func without a numpy twin in reference.{module}.__all__")
    return problems


def check_wiring(ref_sim, ensemble_cls, names=WIRING_FUNCTIONS) -> list[str]:
    """Problems between reference.simulation and the Ensemble class (rule 4)."""
    problems = []
    if not getattr(ensemble_cls, "_data_oriented", False):
        problems.append(f"{ensemble_cls.__name__} is not a ti.data_oriented class")
    exported = set(getattr(ref_sim, "__all__", ()))
    for name in names:
        if name not in exported or not inspect.isfunction(getattr(ref_sim, name, None)):
            problems.append(f"simulation.{name}: not a function in reference.simulation.__all__")
        if ti_func_source(vars(ensemble_cls).get(name)) is None:
            problems.append(f"simulation.{name}: no @ti.func method {ensemble_cls.__name__}.{name}")
    return problems


def check_parity_files(modules, tests_dir: Path) -> list[str]:
    """Problems: twin modules without tests/test_parity_<module>.py (rule 5)."""
    return [
        f"{m}: no parity test file tests/test_parity_{m}.py"
        for m in sorted(modules)
        if not (tests_dir / f"test_parity_{m}.py").is_file()
    ]


# --------------------------------------------------------------------------- the repository

REFERENCE_MODULES = folder_modules(REFERENCE_DIR)
KERNEL_MODULES = folder_modules(KERNELS_DIR)
TWIN_MODULES = sorted((REFERENCE_MODULES & KERNEL_MODULES) - {WIRING})


def test_folders_match_installed_packages():
    """The folders we list are the packages Python imports (pyproject's package-dir)."""
    assert package_modules(taichi_launch.reference) == REFERENCE_MODULES
    assert package_modules(taichi_launch.kernels) == KERNEL_MODULES


def test_every_model_module_has_a_twin():
    assert check_module_lists(REFERENCE_MODULES, KERNEL_MODULES) == []
    assert len(TWIN_MODULES) >= 15  # the models of docs/architecture.md


@pytest.mark.parametrize("module", TWIN_MODULES)
def test_twin_functions_and_argument_names(module):
    ref_mod = importlib.import_module(f"taichi_launch.reference.{module}")
    ker_mod = importlib.import_module(f"taichi_launch.kernels.{module}")
    assert check_twin_pair(ref_mod, ker_mod, module) == []
    # the pair is not vacuous: each module exports at least one twinned function
    assert required_twins(ref_mod), f"reference.{module} exports nothing that needs a twin"


def test_allowed_extras_are_in_use():
    """Every entry of ALLOWED_EXTRAS names a real twin that takes exactly those extras."""
    for (module, name), extra in ALLOWED_EXTRAS.items():
        ref = getattr(importlib.import_module(f"taichi_launch.reference.{module}"), name)
        ker = ti_func_source(getattr(importlib.import_module(f"taichi_launch.kernels.{module}"), name))
        assert argument_names(ker) == argument_names(ref) + extra


def test_simulation_wiring_has_ensemble_methods():
    from taichi_launch.kernels.simulation import Ensemble
    from taichi_launch.reference import simulation

    assert check_wiring(simulation, Ensemble) == []


def test_every_twin_module_has_a_parity_test_file():
    assert check_parity_files([*TWIN_MODULES, WIRING], TESTS_DIR) == []


# --------------------------------------------------------------------------- negative checks


def _module(name: str, source: str) -> types.ModuleType:
    """A module built from source (functions get ``__module__ == name``)."""
    mod = types.ModuleType(name)
    exec(compile(source, f"<{name}>", "exec"), mod.__dict__)
    return mod


_FAKE_REFERENCE = '''
__all__ = ["same", "renamed", "missing", "extra_args", "table_builder", "LIMIT"]
LIMIT = 3.0
def same(x, y): """numpy."""
def renamed(h, dh): """numpy."""
def missing(q): """numpy."""
def extra_args(t, tab): """numpy."""
def table_builder(n): """Host-only. Builds a table."""
def helper_not_exported(a): """not in __all__."""
'''

_FAKE_KERNELS = """
import taichi as ti
from taichi_launch.kernels.quaternion import quat_mul   # imported: not this module's twin
@ti.func
def same(x, y): return x
@ti.func
def renamed(h, step): return h
def extra_args_plain(t, tab): return t                  # not a ti.func: ignored
@ti.func
def extra_args(t, tab, row): return t
@ti.func
def orphan(z): return z
@ti.func
def _private(z): return z
"""


def test_negative_twin_pair_detects_each_violation():
    ref = _module("fake_reference", _FAKE_REFERENCE)
    ker = _module("fake_kernels", _FAKE_KERNELS)
    problems = check_twin_pair(ref, ker, "fake")
    text = "\n".join(problems)
    assert "fake.renamed: argument names differ" in text and "'step'" in text
    assert "fake.missing: no @ti.func" in text
    assert "fake.extra_args: Taichi twin has trailing extra arguments ('row',)" in text
    assert "fake.orphan: public @ti.func without a numpy twin" in text
    assert len(problems) == 4  # same, table_builder, quat_mul, _private pass
    # an allowed extra silences exactly that one
    allowed = {("fake", "extra_args"): ("row",)}
    assert len(check_twin_pair(ref, ker, "fake", extras=allowed)) == 3
    # and an allowed extra that the twin does not take is an error too
    assert any(
        "extra_args" in p for p in check_twin_pair(ref, ker, "fake", extras={("fake", "extra_args"): ("row", "j")})
    )


def test_negative_real_module_with_a_renamed_argument(monkeypatch):
    """Break one real numpy argument name (monkeypatched wrapper) and watch the check fail."""
    from taichi_launch.kernels import wind as k_wind
    from taichi_launch.reference import wind as r_wind

    def wind_ned(alt_tab, wind_tab, altitude, k_wind):  # 'h' renamed
        """numpy."""

    monkeypatch.setattr(r_wind, "wind_ned", wind_ned)
    problems = check_twin_pair(r_wind, k_wind, "wind")
    assert problems == [
        f"wind.wind_ned: argument names differ: numpy "
        f"{('alt_tab', 'wind_tab', 'altitude', 'k_wind')}, Taichi "
        f"{('alt_tab', 'wind_tab', 'h', 'k_wind')}"
    ]


def test_negative_host_only_and_classes():
    ref = _module(
        "fake_reference2",
        '''
__all__ = ["Table", "HostTable"]
class Table:
    """A table."""
class HostTable:
    """Host-only. A table."""
''',
    )
    problems = check_twin_pair(ref, types.ModuleType("fake_kernels2"), "fake2")
    assert problems == [
        "fake2.Table: a class in __all__ without 'Host-only.' (no Taichi twin possible; mark it Host-only)"
    ]


def test_negative_module_lists():
    problems = check_module_lists(
        {"atmosphere", "wind", "simulation"}, {"atmosphere", "gust", "runtime", "backend", "simulation"}
    )
    assert problems == [
        "reference.wind has no kernels module kernels/wind.py",
        "kernels.gust has no numpy twin taichi_launch/reference/gust.py",
    ]
    assert check_module_lists({"wind"}, {"wind", "simulation"}) == [
        "simulation: the wiring module is missing on the reference side"
    ]


def test_negative_wiring():
    import taichi as ti

    sim = _module(
        "fake_simulation",
        '''
__all__ = ["era", "step"]
def era(sys, t): """numpy."""
def step(sys, members, state, k): """numpy."""
''',
    )

    @ti.data_oriented
    class Half:
        @ti.func
        def era(self, t):
            return t

        def step(self, i):  # a plain method, not a ti.func
            return i

    class NotDataOriented:
        pass

    assert check_wiring(sim, Half, names=("era", "step", "evaluate")) == [
        "simulation.step: no @ti.func method Half.step",
        "simulation.evaluate: not a function in reference.simulation.__all__",
        "simulation.evaluate: no @ti.func method Half.evaluate",
    ]
    assert "NotDataOriented is not a ti.data_oriented class" in check_wiring(sim, NotDataOriented, names=())


def test_negative_parity_files(tmp_path):
    (tmp_path / "test_parity_wind.py").write_text("")
    assert check_parity_files(["wind", "gust"], tmp_path) == ["gust: no parity test file tests/test_parity_gust.py"]
