"""Truth tests of the US76 atmosphere (thesis §5.2.3, Table 5.3).

References: the ussa1976 package (an independent implementation of the standard, including
its diffusive species model above 86 km), the standard's published values (NOAA-S/T 76-1562:
base pressures of its Table 4, M/M0 of its Table 8, the 86 km geopotential height), the
thesis's Table 5.3, scipy's ODE solver and interpolators.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import ussa1976
from scipy.integrate import solve_ivp
from scipy.interpolate import interp1d

from taichi_launch.reference import atmosphere as atm

R_STAR, M0, G0, GAMMA, R0 = 8.31432, 28.9644e-3, 9.80665, 1.4, 6356766.0

# The standard's Table 8: molecular-weight ratio M/M0 at geometric altitude 80-86 km.
TABLE8_Z = np.arange(80e3, 86e3 + 1.0, 500.0)
TABLE8_M_M0 = np.array(
    [
        1.000000,
        0.999996,
        0.999989,
        0.999971,
        0.999941,
        0.999909,
        0.999870,
        0.999829,
        0.999786,
        0.999741,
        0.999694,
        0.999641,
        0.999579,
    ]
)

# Thesis Table 5.3 (lines 745-751): altitude [m], rho [kg m^-3] (5 digits), a [m/s] (3 decimals).
TABLE53 = np.array(
    [
        [58643, 3.4245e-4, 316.492],
        [58644, 3.4241e-4, 316.490],
        [58645, 3.4237e-4, 316.488],
        [58646, 3.4233e-4, 316.486],
        [58647, 3.4228e-4, 316.485],
    ]
)


def rel(x, y):
    return np.abs(np.asarray(x) / np.asarray(y) - 1.0)


@pytest.fixture(scope="module")
def low():
    """ussa1976 at every km 0-86 km and at 1,000 random 1 m table points (computed once)."""
    rng = np.random.default_rng(7613)
    z = np.unique(np.r_[np.arange(0.0, 86e3 + 1.0, 1e3), rng.integers(0, 86001, 1000) * 1.0])
    ds = ussa1976.compute(z=z, variables=["t", "p", "rho", "cs"])
    return z, ds.t.values, ds.p.values, ds.rho.values, ds.cs.values


@pytest.fixture(scope="module")
def high():
    """ussa1976 every 250 m from 86 km (+1 mm: its upper model) to 100 km (computed once)."""
    z = np.arange(86e3, 100e3 + 1.0, 250.0)
    z[0] += 1e-3
    ds = ussa1976.compute(z=z, variables=["t", "p", "rho"])
    return z, ds.t.values, ds.p.values, ds.rho.values


def test_base_levels_match_the_standards_table4():
    H_b = np.array([0.0, 11e3, 20e3, 32e3, 47e3, 51e3, 71e3])
    T_b = np.array([288.15, 216.65, 216.65, 228.65, 270.65, 270.65, 214.65])
    p_b = np.array([101325.0, 22632.06, 5474.889, 868.0187, 110.9063, 66.93887, 3.956420])
    T, p, _, _ = atm.us76(atm.geometric_height(H_b))
    np.testing.assert_allclose(T, T_b, rtol=1e-12)
    np.testing.assert_allclose(p, p_b, rtol=1e-6)  # published to 7 digits


def test_geopotential_conversion():
    # The standard: 86 km geometric is 84.8520 km geopotential.
    assert abs(atm.geopotential_height(86e3) - 84852.0) < 0.05
    # design.md: 58643 m geopotential is 59189 m geometric.
    assert abs(atm.geometric_height(58643.0) - 59189.0) < 0.5
    z = np.linspace(0.0, 100e3, 101)
    np.testing.assert_allclose(atm.geometric_height(atm.geopotential_height(z)), z, rtol=1e-14, atol=1e-9)
    np.testing.assert_allclose(atm.geopotential_height(z), R0 * z / (R0 + z), rtol=1e-15)


def test_sea_level():
    T, p, rho, a = atm.us76(0.0)
    assert (T, p) == (288.15, 101325.0)
    assert abs(rho - 1.2250) < 5e-5 and abs(a - 340.294) < 5e-4  # the standard's table


def test_vs_ussa1976_below_86km(low):
    z, t_u, p_u, rho_u, cs_u = low
    T, p, rho, a = atm.us76(z)
    assert rel(a, cs_u).max() < 1e-5
    # ussa1976 uses M0 = 28.964425e-3 (summed from its composition), the standard 28.9644e-3:
    # the 0.9 ppm difference in the hydrostatic exponent grows to 1.1e-5 in p at 86 km.
    assert rel(p, p_u).max() < 1.2e-5
    assert rel(rho, rho_u).max() < 1.2e-5
    # ussa1976's "t" is the molecular-scale temperature T_M; equal to T below 80 km.
    assert rel(T, t_u)[z <= 80e3].max() < 1e-12


def test_residual_vs_ussa1976_is_its_m0(low):
    """With ussa1976's own M0 our hydrostatic pressure becomes p0 (p / p0)^(M0_u / M0)."""
    z, t_u, p_u, rho_u, _ = low
    m0_u = ussa1976.constants.M0
    _, p, _, _ = atm.us76(z)
    p_pred = 101325.0 * (p / 101325.0) ** (m0_u / M0)
    np.testing.assert_allclose(p_u, p_pred, rtol=1e-9)
    np.testing.assert_allclose(rho_u, p_pred * m0_u / (R_STAR * t_u), rtol=1e-12)


def test_table_points_vs_ussa1976(low):
    z, _, _, rho_u, cs_u = low
    table = atm.build_table()
    k = z.astype(int)
    assert rel(table.rho[k], rho_u).max() < 1.2e-5
    assert rel(table.a[k], cs_u).max() < 1e-5


def test_kinetic_temperature_80_86km():
    T, _, _, _ = atm.us76(TABLE8_Z)
    T_M = ussa1976.compute(z=TABLE8_Z, variables=["t"]).t.values
    np.testing.assert_allclose(T / T_M, TABLE8_M_M0, rtol=1e-9)
    # At 86 km the kinetic temperature meets the standard's T7 = 186.8673 K (ussa1976's upper model).
    T_up = ussa1976.compute(z=np.array([86e3 + 1e-3]), variables=["t"]).t.values
    assert rel(atm.us76(86e3)[0], T_up).max() < 1e-6


def test_86_to_100km_vs_ussa1976(high):
    z, t_u, p_u, rho_u = high
    T, p, rho, _ = atm.us76(z)
    assert rel(T, t_u).max() < 1e-9
    assert rel(p, p_u).max() < 0.01
    assert rel(rho, rho_u).max() < 0.02  # the bound (1.17 % reached at 100 km)


def test_86_to_100km_pressure_is_hydrostatic(high):
    """p(Z) solves dp/dZ = -p M86 g(Z) / (R* T(Z)) with the standard's T (checked above)."""
    z, t_u, _, _ = high
    m86 = 0.999579 * M0

    def temperature(zz):
        x = (zz - 91e3) / -19942.9
        return 186.8673 if zz <= 91e3 else 263.1905 - 76.3232 * np.sqrt(1.0 - x * x)

    def rhs(zz, y):
        return [-m86 * G0 * (R0 / (R0 + zz)) ** 2 / (R_STAR * temperature(zz))]

    p86 = atm.us76(86e3)[1]
    sol = solve_ivp(rhs, (86e3, 100e3), [np.log(p86)], t_eval=z, rtol=1e-12, atol=1e-12, max_step=500.0)
    _, p, rho, _ = atm.us76(z)
    np.testing.assert_allclose(p, np.exp(sol.y[0]), rtol=1e-9)
    np.testing.assert_allclose(rho, p * m86 / (R_STAR * np.vectorize(temperature)(z)), rtol=1e-12)


def test_speed_of_sound_rule_above_86km(high):
    z = high[0]
    T, _, _, a = atm.us76(z)
    np.testing.assert_allclose(a, np.sqrt(GAMMA * R_STAR * T / (0.999579 * M0)), rtol=1e-12)


def test_continuity_at_86km():
    below = np.array(atm.us76(86e3 - 1e-6))
    above = np.array(atm.us76(86e3 + 1e-6))
    assert rel(above, below).max() < 1e-6


def test_thesis_table53_is_geopotential():
    H, rho_t, a_t = TABLE53.T
    _, _, rho, a = atm.us76(atm.geometric_height(H))
    assert np.all(np.abs(rho - rho_t) <= 0.5e-8 + 1e-12)  # all printed digits
    assert np.all(np.abs(a - a_t) <= 0.5e-3 + 1e-9)
    # Read as geometric altitudes they miss: density ~7 % high, a ~0.95 m/s high.
    _, _, rho_g, a_g = atm.us76(H)
    assert np.all((rho_g / rho_t - 1.0 > 0.065) & (rho_g / rho_t - 1.0 < 0.075))
    assert np.all(a_g - a_t > 0.9)


def test_build_table_layout_and_cache():
    table = atm.build_table()
    assert table is atm.build_table()
    assert (table.dh, table.h_max) == (1.0, 100e3)
    assert table.rho.shape == table.a.shape == (100001,)
    _, _, rho, a = atm.us76(np.array([0.0, 12345.0, 100e3]))
    np.testing.assert_array_equal(table.rho[[0, 12345, 100000]], rho)
    np.testing.assert_array_equal(table.a[[0, 12345, 100000]], a)
    with pytest.raises(dataclasses.FrozenInstanceError):
        table.dh = 2.0
    with pytest.raises(ValueError):
        table.rho[0] = 0.0
    small = atm.build_table(h_max=1000.0, dh=0.5)
    assert small.rho.shape == (2001,)
    np.testing.assert_array_equal(small.rho[::2], table.rho[:1001])


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(dh=0.0),
        dict(dh=-1.0),
        dict(dh=float("nan")),
        dict(h_max=0.0),
        dict(h_max=100e3 + 1.0),
        dict(h_max=1000.0, dh=0.3),
    ],
)
def test_build_table_rejects_bad_arguments(kwargs):
    with pytest.raises(ValueError, match="dh|h_max"):
        atm.build_table(**kwargs)


@pytest.mark.parametrize("h", [-1.0, 100e3 + 1e-6, float("nan"), float("inf")])
def test_us76_rejects_out_of_range(h):
    with pytest.raises(ValueError, match="h: expected"):
        atm.us76(np.array([1000.0, h]))


def test_lookup_nearest_lower_and_interpolation():
    table = atm.build_table()
    grid = np.arange(table.rho.size) * table.dh
    rng = np.random.default_rng(5)
    h = np.r_[rng.uniform(0.0, 100e3, 2000), rng.integers(0, 100001, 100) * 1.0, 0.0, 100e3]
    rho, a, flag = atm.lookup(table.rho, table.a, h, table.dh, False)
    previous = interp1d(grid, np.stack([table.rho, table.a]), kind="previous")(h)
    np.testing.assert_array_equal(rho, previous[0])
    np.testing.assert_array_equal(a, previous[1])
    assert not flag.any()
    rho, a, flag = atm.lookup(table.rho, table.a, h, table.dh, True)
    np.testing.assert_allclose(rho, np.interp(h, grid, table.rho), rtol=1e-13)
    np.testing.assert_allclose(a, np.interp(h, grid, table.a), rtol=1e-13)
    assert not flag.any()


@pytest.mark.parametrize("interpolate", [False, True])
def test_lookup_clamps_and_flags(interpolate):
    table = atm.build_table()
    h = np.array([-1e-9, -500.0, -np.inf, 100e3 + 1e-9, 2e5, np.inf, np.nan])
    rho, a, flag = atm.lookup(table.rho, table.a, h, table.dh, interpolate)
    assert flag.all()
    np.testing.assert_array_equal(rho[:6], table.rho[[0, 0, 0, -1, -1, -1]])
    np.testing.assert_array_equal(a[:6], table.a[[0, 0, 0, -1, -1, -1]])
    assert np.isnan(rho[6]) and np.isnan(a[6])
