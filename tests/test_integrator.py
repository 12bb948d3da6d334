"""Truth tests of the RK4 integrator against closed-form solutions."""

from __future__ import annotations

import numpy as np
import pytest

from taichi_launch.reference.integrator import rk4_combine, rk4_step


def forced_decay(y, t):
    """y' = -y + sin t."""
    return -y + np.sin(t)


def forced_decay_exact(t, y0):
    """Closed form of y' = -y + sin t, y(0) = y0."""
    return (y0 + 0.5) * np.exp(-t) + 0.5 * (np.sin(t) - np.cos(t))


def integrate(f, x, t_end, dt):
    n = int(round(t_end / dt))
    for k in range(n):
        x = rk4_step(f, x, k * dt, dt)
    return x


def test_rk4_is_fourth_order_on_forced_decay():
    y0 = np.array([1.0, -2.0, 0.3])
    errs = [
        np.max(np.abs(integrate(forced_decay, y0, 5.0, dt) - forced_decay_exact(5.0, y0))) for dt in (0.2, 0.1, 0.05)
    ]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.0)), ratios
    assert errs[-1] < 1e-7


def test_rk4_is_fourth_order_on_harmonic_oscillator_per_member_dt():
    """x'' = -omega^2 x as a first-order system, members with their own dt (N,)."""
    omega = 2.0
    dts = np.array([0.1, 0.05, 0.025])

    def f(x, t):
        return np.stack([x[:, 1], -(omega**2) * x[:, 0]], axis=-1)

    x = np.tile([1.0, 0.0], (3, 1))
    # each member reaches t = 2 s after 20, 40, 80 steps: advance member i only while due
    for k in range(80):
        active = k < np.round(2.0 / dts)
        x[active] = rk4_step(f, x[active], k * dts[active], dts[active])
    exact = np.array([np.cos(omega * 2.0), -omega * np.sin(omega * 2.0)])
    errs = np.linalg.norm(x - exact, axis=1)
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 14.0) & (ratios < 18.0)), ratios


def test_rk4_exact_for_cubic_in_time():
    """Simpson's rule is exact for cubics: x' = 4 t^3 gives x = t^4 to rounding."""
    x = integrate(lambda x, t: 4.0 * np.asarray(t) ** 3 * np.ones_like(x), np.zeros(2), 3.0, 0.5)
    np.testing.assert_allclose(x, 81.0, rtol=1e-14)


def test_rk4_combine_weights():
    x = np.array([[1.0, 2.0, 3.0]])
    k = [np.full((1, 3), v) for v in (1.0, 10.0, 100.0, 1000.0)]
    np.testing.assert_allclose(rk4_combine(x, *k, 0.6), x + 0.1 * (1.0 + 20.0 + 200.0 + 1000.0), rtol=1e-15)


@pytest.mark.parametrize("dt", [0.0, -0.1, np.nan, np.inf, np.array([0.1, 0.0])])
def test_bad_dt_raises(dt):
    x = np.zeros((2, 3))
    with pytest.raises(ValueError, match="'dt'"):
        rk4_combine(x, x, x, x, x, dt)
    with pytest.raises(ValueError, match="'dt'"):
        rk4_step(lambda x, t: x, x, 0.0, dt)
