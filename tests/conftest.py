"""Shared fixtures. Taichi is initialised once per test session, on the CPU, float64."""

from __future__ import annotations

import os
import sys
from pathlib import Path


def _numpy_on_the_c_library() -> None:
    """Run numpy on the C library's float64 transcendentals (the kernel's libm).

    On a host with AVX-512 numpy computes float64 exp, log, arctan, arctan2, power, log1p, expm1,
    arcsin and arccos with routines of its own, which differ from the C library's by an ulp or so:
    ill-conditioned steps amplify that (the closed-loop guidance's secant iteration, the located
    cutoff: seen as 2e-5 relative and 8 ms on a Zen 5 host) beyond the parity tolerances. So,
    unless the caller set it, NPY_DISABLE_CPU_FEATURES names numpy's AVX-512 dispatch targets
    (as this numpy build lists them, read in a subprocess before numpy is imported here; its
    baseline features cannot be disabled and are left out). The variable reaches xdist workers
    and CLI subprocesses. docs/architecture.md, "Parity and the C library";
    tests/test_numpy_libm.py checks the result.
    """
    import platform
    import subprocess
    import warnings

    if "NPY_DISABLE_CPU_FEATURES" in os.environ or platform.machine().lower() not in ("x86_64", "amd64"):
        return
    code = (
        "try:\n from numpy._core import _multiarray_umath as m\n"
        "except ImportError:\n from numpy.core import _multiarray_umath as m\n"
        "print(' '.join(f for f in m.__cpu_dispatch__ if f.startswith(('AVX512', 'X86_V4'))"
        " and f not in m.__cpu_baseline__))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    if p.returncode == 0:  # else numpy's own routines stay on, and tests/test_numpy_libm.py fails here
        os.environ["NPY_DISABLE_CPU_FEATURES"] = p.stdout.strip()
    if "numpy" in sys.modules:  # too late for this process: tests/test_numpy_libm.py says so
        warnings.warn("numpy was imported before tests/conftest.py set NPY_DISABLE_CPU_FEATURES", stacklevel=1)


_numpy_on_the_c_library()

import numpy as np  # noqa: E402  (after NPY_DISABLE_CPU_FEATURES)
import pytest  # noqa: E402

# Reports built by the tests draw their figures in the test process: under `-n 2` both cores
# already run tests, and spawning figure workers for each of the suite's many small reports
# would cost more than it saves. The worker path (plots.parallel) is checked on its own
# (tests/test_report.py: same PNG bytes as in-process), and the installed command in .ci/run
# runs the default campaign with it.
os.environ.setdefault("TAICHI_LAUNCH_FIGURE_WORKERS", "0")

# Taichi writes the kernels a process compiled to its offline cache when the process ends, under
# a lock; when the two xdist workers end together one of them fails to take it ("Lock
# .../ticache.lock failed") and every kernel it compiled is lost, so the next run compiles them
# again (a whole ascent's kernel: ~96 s instead of ~28 s). Each worker keeps a cache folder of its
# own (its CLI subprocesses inherit it); TI_OFFLINE_CACHE_FILE_PATH set by the caller wins.
if os.environ.get("PYTEST_XDIST_WORKER") and "TI_OFFLINE_CACHE_FILE_PATH" not in os.environ:
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = str(
        Path.home() / ".cache" / "taichi" / f"ticache-{os.environ['PYTEST_XDIST_WORKER']}"
    )

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"


def write_edited(path: Path, text: str, edits) -> Path:
    """Write ``text`` with each (old, new) of ``edits`` replaced (every old must occur in it) to
    ``path``; returns path. The vehicle variants of the staging tests."""
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path.write_text(text)
    return path


#: The suite's 36 heaviest files (CPU seconds of a whole `./tl test --durations=150` run on the
#: project's 2-core host, 2026-12-24, heaviest first). Under ``--dist loadgroup`` each worker takes
#: the next file in collection order; collected alphabetically, the heaviest ones came last and
#: one worker ran them alone while the other idled. They are collected first, in this order
#: (longest-processing-time-first scheduling); every other file keeps its place after them.
HEAVY_FIRST = (
    "test_cli_campaign.py", "test_parity_simulation.py", "test_campaign.py", "test_simulation.py",
    "test_parity_actuator.py", "test_no_traps.py", "test_running_loads.py", "test_closed_loop_guidance.py",
    "test_parity_staging.py", "test_job_arrays.py", "test_uq_campaign.py", "test_bench.py", "test_loads.py",
    "test_aero_stages.py", "test_6dof.py", "test_scaleout.py", "test_parity_debris.py", "test_stage_aero.py",
    "test_orbital_ascent.py", "test_robustness.py", "test_first_hour.py", "test_uq_dispersions.py",
    "test_uq_parity.py", "test_hardening.py", "test_flight_products.py", "test_dt_schedule.py", "test_weather.py",
    "test_propellant.py", "test_report.py", "test_pad.py", "test_shipped_windows.py", "test_turbulence.py",
    "test_envelopes.py", "test_staging.py", "test_atmosphere_file.py", "test_single_run.py",
)  # fmt: skip


#: Files that fly the same compiled structures (system.structure_key), run by one xdist worker
#: (``--dist loadgroup``; every other file is a group of its own, as under ``--dist loadfile``): a
#: worker builds each structure's kernels once (kernels.backend's shared Ensembles), where two
#: workers would each pay its compile (a whole ascent's: 60-80 s even from the offline cache,
#: which keeps LLVM IR that every process optimises again).
SHARED_STRUCTURES = {
    "test_orbital_ascent.py": "whole_ascent", "test_closed_loop_guidance.py": "whole_ascent",
    "test_parity_actuator.py": "load_relief", "test_shipped_windows.py": "load_relief",
}  # fmt: skip


#: The xdist group of each heavy file (12 s or more of test time) -> the worker that runs it
#: when the suite runs on its default two workers (pytest_xdist_make_scheduler below). Each
#: worker keeps its own Taichi cache (ticache-gw0, -gw1: concurrent writers of one cache lose
#: its updates, Taichi's lock waits 0.25 s), so a group that xdist gave the other worker than
#: in the run before compiled all its kernels again: the whole ascent's two structures took
#: 41-42 s instead of 7-10 s, and warm runs on one host and one day ranged 9 min 21 s to 14 min 6 s.
#: A longest-first split of the groups' measured times (a profiled whole run on host C,
#: 24 December 2026: 1,213 of its 1,351 s of test time; 601 and 612 s); the lighter groups go to
#: whichever worker is free, as before, and a worker out of work takes the other's.
PINNED_WORKER = {
    **dict.fromkeys(
        ("load_relief", "test_aero_stages.py", "test_bench.py", "test_campaign.py", "test_declarations.py",
         "test_dt_schedule.py", "test_flight_products.py", "test_fuzz.py", "test_install.py", "test_job_arrays.py",
         "test_parity_debris.py", "test_propellant.py", "test_report.py", "test_scaleout.py", "test_simulation.py",
         "test_transfer.py", "test_uq_campaign.py", "test_uq_parity.py"),
        0,
    ),
    **dict.fromkeys(
        ("test_6dof.py", "test_api_sections.py", "test_campaign_config.py", "test_cli.py", "test_cli_campaign.py",
         "test_docs.py", "test_first_hour.py", "test_hardening.py", "test_loads.py", "test_no_traps.py",
         "test_parity_simulation.py", "test_parity_staging.py", "test_robustness.py", "test_running_loads.py",
         "test_single_run.py", "test_stage_aero.py", "test_turbulence.py", "test_uq_dispersions.py", "whole_ascent"),
        1,
    ),
}  # fmt: skip


def pinned_order(queue, worker: int, pinned=PINNED_WORKER) -> str | None:
    """The group a free worker (0, 1, ...) takes next from the queue of groups still to run (in
    xdist's order): the first pinned to it, else the first pinned to no worker, else the first
    (the other worker's: nothing else is left); None for an empty queue."""
    for want in (lambda g: pinned.get(g) == worker, lambda g: g not in pinned, lambda g: True):
        for group in queue:
            if want(group):
                return group
    return None


def worker_index(gateway_id: str) -> int:
    """The worker number of an xdist gateway id ("gw0" -> 0, "gw2" -> 2: a replacement of a
    crashed worker, pinned to nothing); -1 for an id of another form."""
    tail = gateway_id[2:] if gateway_id.startswith("gw") else ""
    return int(tail) if tail.isdigit() else -1


def pytest_xdist_make_scheduler(config, log):
    """With ``--dist loadgroup`` on two workers (pyproject's addopts): xdist's group scheduling,
    each free worker taking its pinned groups first (PINNED_WORKER, pinned_order); any other
    worker count (``--tx``: ``-n`` after ``--maxprocesses``) or mode: xdist's own (None). It
    reorders xdist's ``workqueue`` (an OrderedDict) before xdist's ``_assign_work_unit`` takes
    its head: both xdist internals (pytest-xdist 3.9; tests/test_tiers.py checks they exist)."""
    if config.getvalue("dist") != "loadgroup" or len(getattr(config.option, "tx", None) or ()) != 2:
        return None
    from xdist.scheduler import LoadGroupScheduling

    class PinnedGroupScheduling(LoadGroupScheduling):
        def _assign_work_unit(self, node):
            group = pinned_order(list(self.workqueue), worker_index(node.gateway.id))
            if group is not None:
                self.workqueue.move_to_end(group, last=False)  # xdist assigns the queue's head
            super()._assign_work_unit(node)

    return PinnedGroupScheduling(config, log)


def _measured_tiers() -> tuple[frozenset, frozenset]:
    """(slow test node ids, slow 'file::fixture' names) of tests/tiers.toml: the fast tier by
    measurement (scripts/tier_tests.py; empty with TL_NO_TIERS=1, as that script collects)."""
    path = REPO / "tests" / "tiers.toml"
    if os.environ.get("TL_NO_TIERS") == "1" or not path.is_file():
        return frozenset(), frozenset()
    import tomllib

    t = tomllib.loads(path.read_text())
    return frozenset(t.get("slow_tests", ())), frozenset(t.get("slow_fixtures", ()))


def pytest_collection_modifyitems(config, items):
    """Mark slow the tests that tests/tiers.toml names (measured at >= its threshold, with their
    fixtures: _measured_tiers), give each test its file's xdist group (SHARED_STRUCTURES' or the
    file's own name), then collect HEAVY_FIRST's files first (see there); a stable sort, the same
    in every worker."""
    tests, fixtures = _measured_tiers()
    for item in items:
        f = item.path.name
        if item.nodeid in tests or any(f"{f}::{x}" in fixtures for x in item.fixturenames):
            item.add_marker(pytest.mark.slow)
        item.add_marker(pytest.mark.xdist_group(SHARED_STRUCTURES.get(f, f)))
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def ti_cpu():
    """Initialise Taichi (CPU, f64) once for the whole session; returns the taichi module.
    ``TL_TEST_ARCH`` (e.g. vulkan) runs the kernel tests on another arch (a check by hand)."""
    from taichi_launch.kernels import runtime

    runtime.init(os.environ.get("TL_TEST_ARCH", "cpu"))
    import taichi as ti

    return ti


@pytest.fixture
def rng():
    """A seeded numpy Generator for random test inputs."""
    return np.random.default_rng(20261213)
