"""The parity tests' precondition: in this session numpy's float64 transcendentals are the C
library's, the libm the kernel calls (tests/conftest.py sets NPY_DISABLE_CPU_FEATURES before numpy
is imported; docs/architecture.md, "Parity and the C library"). On a host with AVX-512 numpy
otherwise computes them with routines of its own that differ by an ulp or so, which the
ill-conditioned steps of a flight amplify past the parity tolerances."""

import math
import os

import numpy as np
import pytest

N = 100_000

# (numpy ufunc, the C library's function through Python's math module, the sampled range)
UNARY = [
    (np.exp, math.exp, (-40.0, 40.0)),
    (np.log, math.log, (1e-6, 1e7)),
    (np.arctan, math.atan, (-50.0, 50.0)),
    (np.log1p, math.log1p, (-0.9, 10.0)),
    (np.expm1, math.expm1, (-10.0, 10.0)),
    (np.sin, math.sin, (-10.0, 10.0)),
    (np.cos, math.cos, (-10.0, 10.0)),
    (np.arcsin, math.asin, (-1.0, 1.0)),
    (np.arccos, math.acos, (-1.0, 1.0)),
]


def _hint() -> str:
    return (
        f"numpy differs from the C library here (NPY_DISABLE_CPU_FEATURES="
        f"{os.environ.get('NPY_DISABLE_CPU_FEATURES')!r}): set it to numpy's AVX-512 targets before numpy "
        "is imported (tests/conftest.py does unless numpy was imported first, e.g. by a plugin)"
    )


@pytest.mark.parametrize("uf, cf, span", UNARY, ids=[u[0].__name__ for u in UNARY])
def test_unary_transcendentals_are_the_c_librarys(uf, cf, span, rng):
    x = rng.uniform(*span, N)
    want = np.fromiter((cf(v) for v in x), float, N)
    assert np.array_equal(uf(x), want), _hint()


def test_arctan2_and_power_are_the_c_librarys(rng):
    y, x = rng.uniform(-5.0, 5.0, (2, N))
    assert np.array_equal(np.arctan2(y, x), np.fromiter(map(math.atan2, y, x), float, N)), _hint()
    b, e = rng.uniform(1e-3, 50.0, N), rng.uniform(-8.0, 8.0, N)
    assert np.array_equal(np.power(b, e), np.fromiter(map(math.pow, b, e), float, N)), _hint()
