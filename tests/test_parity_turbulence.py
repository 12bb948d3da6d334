"""Parity: the Taichi twins in taichi_launch.kernels.turbulence vs the numpy reference.

dryden_step (all three variants) over many steps with random altitudes (negative ones, the
printed boundaries) and airspeeds crossing 10 m/s; dryden_params; the private expm1.
Tolerance rel 1e-9 with abs 1e-9 near zero (reached: ~1e-12 after 400 steps).
"""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.kernels import turbulence as kt
from taichi_launch.reference import turbulence as rt

STATE_SIZE = rt.STATE_SIZE
BOUNDARIES = np.array([-1.0, 0.0, 1999.999, 2000.0, 9999.999, 10000.0, 20000.0, 20000.001, 30000.0, 30000.001, 1e5])


@ti.kernel
def _probe_step(
    state: ti.types.ndarray(),
    eta: ti.types.ndarray(),
    h: ti.types.ndarray(),
    V: ti.types.ndarray(),
    k_sigma: ti.types.ndarray(),
    dt: ti.f64,
    variant: ti.template(),
    state_out: ti.types.ndarray(),
    gust_out: ti.types.ndarray(),
    flag_out: ti.types.ndarray(),
):
    for i in range(h.shape[0]):
        s = kt.state12(0.0)
        for j in ti.static(range(STATE_SIZE)):
            s[j] = state[i, j]
        e = ti.math.vec3(eta[i, 0], eta[i, 1], eta[i, 2])
        s_new, gust, flag = kt.dryden_step(s, e, h[i], V[i], k_sigma[i], dt, variant)
        for j in ti.static(range(STATE_SIZE)):
            state_out[i, j] = s_new[j]
        for j in ti.static(range(3)):
            gust_out[i, j] = gust[j]
        flag_out[i] = flag


@ti.kernel
def _probe_params(h: ti.types.ndarray(), out: ti.types.ndarray(), flag: ti.types.ndarray()):
    for i in range(h.shape[0]):
        p = kt.dryden_params(h[i])
        for j in ti.static(range(6)):
            out[i, j] = p[j]
        flag[i] = p[6]


@ti.kernel
def _probe_expm1(x: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in range(x.shape[0]):
        out[i] = kt._expm1(x[i])


def test_dryden_params(ti_cpu):
    h = np.concatenate([BOUNDARIES, [np.nan], np.random.default_rng(1).uniform(-3000.0, 40000.0, 5000)])
    out = np.zeros((h.size, 6))
    flag = np.zeros(h.size, dtype=np.int32)
    _probe_params(h, out, flag)
    ref = rt.dryden_params(h)
    np.testing.assert_allclose(out, np.stack(ref[:6], axis=-1), rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(flag, ref[6].astype(np.int32))
    assert np.all(np.isnan(out[BOUNDARIES.size]))  # NaN propagates in both twins


def test_expm1(ti_cpu):
    x = np.concatenate(
        [
            np.array([0.0, 1e-300, -1e-300, 0.0999999, 0.1, -0.1, -0.1000001]),
            np.geomspace(1e-12, 20.0, 3000),
            -np.geomspace(1e-12, 50.0, 3000),
        ]
    )
    out = np.zeros_like(x)
    _probe_expm1(x, out)
    np.testing.assert_allclose(out, np.expm1(x), rtol=2e-15, atol=0.0)


@pytest.mark.parametrize("variant", ["thesis", "milspec", "vonkarman"])
def test_dryden_step_many_steps(ti_cpu, variant):
    rng = np.random.default_rng(2)
    n, steps, dt = 2000, 400, 1.0 / 60.0
    h0 = np.concatenate([BOUNDARIES, rng.uniform(-500.0, 35000.0, n - BOUNDARIES.size)])
    V0 = rng.uniform(0.0, 2500.0, n)
    V0[: n // 4] = rng.uniform(5.0, 15.0, n // 4)  # these cross 10 m/s back and forth
    k_sigma = rng.uniform(0.0, 2.0, n)
    s_ref = np.zeros((n, STATE_SIZE))
    s_ti = np.zeros((n, STATE_SIZE))
    for k in range(steps):
        eta = rng.standard_normal((n, 3))
        h = h0 + 50.0 * k * dt * rng.uniform(0.0, 1.0, n)
        V = V0 + 4.0 * np.sin(0.1 * k + np.arange(n))
        s_ref, g_ref, f_ref = rt.dryden_step(s_ref, eta, h, V, k_sigma, dt, variant)
        s_out = np.zeros_like(s_ti)
        g_out = np.zeros((n, 3))
        f_out = np.zeros(n, dtype=np.int32)
        _probe_step(s_ti, eta, h, V, k_sigma, dt, variant, s_out, g_out, f_out)
        s_ti = s_out
        np.testing.assert_array_equal(f_out, f_ref.astype(np.int32))
        np.testing.assert_array_equal(g_out == 0.0, g_ref == 0.0)  # same suppression
        np.testing.assert_allclose(g_out, g_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(s_out, s_ref, rtol=1e-9, atol=1e-9)
    assert np.any(f_ref) and np.any(g_ref == 0.0) and np.any(g_ref != 0.0)


def test_unknown_variant_fails_at_compile(ti_cpu):
    n = 1
    with pytest.raises(Exception, match="variant"):
        _probe_step(
            np.zeros((n, STATE_SIZE)),
            np.zeros((n, 3)),
            np.zeros(n),
            np.zeros(n),
            np.ones(n),
            0.01,
            "dryden",
            np.zeros((n, STATE_SIZE)),
            np.zeros((n, 3)),
            np.zeros(n, dtype=np.int32),
        )
