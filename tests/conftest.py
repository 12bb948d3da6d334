"""Shared fixtures. Taichi is initialised once per test session, on the CPU, float64."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

# Reports built by the tests draw their figures in the test process: under `-n 2` both cores
# already run tests, and spawning figure workers for each of the suite's many small reports
# would cost more than it saves. The worker path (plots.parallel) is checked on its own
# (tests/test_report.py: same PNG bytes as in-process), and the installed command in .ci/run
# runs the default campaign with it.
os.environ.setdefault("TAICHI_LAUNCH_FIGURE_WORKERS", "0")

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
