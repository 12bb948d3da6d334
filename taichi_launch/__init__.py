"""taichi-launch: launcher-ascent 6-DOF simulation for large Monte Carlo campaigns.

Layout (see docs/architecture.md; one folder per layer):

* ``taichi_launch.reference`` - the numpy reference, one module per physical model,
  vectorised over a leading member axis; the ground truth.
* ``taichi_launch.kernels`` - the Taichi twins of those modules (``@ti.func``, one member)
  and the ensemble kernel (source folder ``kernels/`` at the top of the repository).
* ``taichi_launch.inputs`` - loaders for the user's files (CSV, TOML), with errors that
  name the file, row and column.
* ``taichi_launch.core`` - the system layer: ``setup``, ``system``, ``options``.
* ``taichi_launch.batch`` - the campaign layer: ``config``, ``run``, ``storage``,
  ``limits``, ``uq``.
* ``taichi_launch.analysis`` - statistics, figures, reports, comparison and export.
* ``taichi_launch.tools`` - benchmarks, kernel profiling, roofline.
* flat: ``api``, ``results``, ``cli`` (the entry points) and ``constants``, ``errors``,
  ``resources`` (layer 0).

Old module paths. The modules of the four folders lived flat in ``taichi_launch`` before
issue 30; their old paths still import, and give THE SAME module object as the new path
(:data:`MOVED`): ``from taichi_launch import campaign`` is ``taichi_launch.batch.run``,
``import taichi_launch.system`` is ``taichi_launch.core.system``. A module, not a copy, so
that a monkeypatched or rebound module global (``system.extended``) is seen under both
names. The old paths are resolved by :class:`_MovedFinder` (on ``sys.meta_path``, only for
the names of :data:`MOVED`) and by the package's ``__getattr__`` (attribute access
``taichi_launch.campaign`` without an import); neither imports anything before it is asked.
The project's own code imports the new paths only (tests/test_layers.py).

Nothing here initialises Taichi at import time.
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
import types

__version__ = "0.1.0"

#: old module name (``taichi_launch.<old>``) -> its module's new name (issue 30)
MOVED = {
    "setup": "taichi_launch.core.setup",
    "system": "taichi_launch.core.system",
    "options": "taichi_launch.core.options",
    "campaign_config": "taichi_launch.batch.config",
    "campaign": "taichi_launch.batch.run",
    "storage": "taichi_launch.batch.storage",
    "limits": "taichi_launch.batch.limits",
    "uq": "taichi_launch.batch.uq",
    "statistics": "taichi_launch.analysis.statistics",
    "plots": "taichi_launch.analysis.plots",
    "report": "taichi_launch.analysis.report",
    "uq_report": "taichi_launch.analysis.uq_report",
    "compare": "taichi_launch.analysis.compare",
    "export": "taichi_launch.analysis.export",
    "stability": "taichi_launch.analysis.stability",
    "bench": "taichi_launch.tools.bench",
    "profiling": "taichi_launch.tools.profiling",
    "roofline": "taichi_launch.tools.roofline",
}


class _MovedLoader(importlib.abc.Loader):
    """Loads an old path as the module of its new path (imported by its own name first)."""

    def __init__(self, target: str) -> None:
        self.target = target
        self.spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        module = importlib.import_module(self.target)
        self.spec = module.__spec__
        return module

    def exec_module(self, module: types.ModuleType) -> None:
        # the import system has just set the alias's spec on the module: give it back its own
        module.__spec__ = self.spec


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds ``taichi_launch.<old>`` for the names of :data:`MOVED`, and nothing else."""

    def find_spec(self, fullname: str, path=None, target=None) -> importlib.machinery.ModuleSpec | None:
        package, _, name = fullname.rpartition(".")
        if package != __name__ or name not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader(MOVED[name]))


def __getattr__(name: str) -> types.ModuleType:
    """``taichi_launch.<old>`` as an attribute: the moved module (imported on first use)."""
    if name in MOVED:
        return importlib.import_module(MOVED[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedFinder())  # before the path finders: a stale old file never wins
