"""Parity: kernels.atmosphere.lookup (@ti.func) vs reference.atmosphere.lookup (numpy)."""

import numpy as np
import pytest
import taichi as ti

from taichi_launch.kernels import atmosphere as atm_ti
from taichi_launch.reference import atmosphere as atm


@ti.kernel
def _probe_lookup(
    rho_tab: ti.template(),
    a_tab: ti.template(),
    h: ti.types.ndarray(),
    dh: ti.f64,
    interpolate: ti.template(),
    rho: ti.types.ndarray(),
    a: ti.types.ndarray(),
    flag: ti.types.ndarray(),
):
    for j in range(h.shape[0]):
        r, s, f = atm_ti.lookup(rho_tab, a_tab, h[j], dh, interpolate)
        rho[j] = r
        a[j] = s
        flag[j] = f


@pytest.fixture(scope="module", params=[(100e3, 1.0), (1000.0, 0.5)], ids=["1m", "0.5m"])
def table_fields(request, ti_cpu):
    table = atm.build_table(*request.param)
    fields = []
    for values in (table.rho, table.a):
        f = ti.field(ti.f64, shape=values.size)
        f.from_numpy(values)
        fields.append(f)
    return table, fields[0], fields[1]


def _heights(table, rng):
    grid = table.dh * np.arange(table.rho.size)
    return np.r_[
        rng.uniform(-0.05, 1.05, 3000) * table.h_max,
        grid[rng.integers(0, grid.size, 200)],
        grid[:3],
        grid[-3:],
        -1e-9,
        -1.0,
        -1e6,
        table.h_max + 1e-9,
        table.h_max + 1.0,
        1e9,
        -np.inf,
        np.inf,
        np.nan,
    ]


@pytest.mark.parametrize("interpolate", [False, True])
def test_lookup_parity(table_fields, interpolate, rng):
    table, rho_f, a_f = table_fields
    h = _heights(table, rng)
    rho, a, flag = np.empty_like(h), np.empty_like(h), np.empty(h.size, np.int32)
    _probe_lookup(rho_f, a_f, h, table.dh, interpolate, rho, a, flag)
    rho_np, a_np, flag_np = atm.lookup(table.rho, table.a, h, table.dh, interpolate)
    np.testing.assert_array_equal(flag, flag_np.astype(np.int32))
    ok = ~np.isnan(h)  # NaN: flag only; the twin's values are unspecified there
    np.testing.assert_allclose(rho[ok], rho_np[ok], rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(a[ok], a_np[ok], rtol=1e-12, atol=0.0)
    if not interpolate:
        np.testing.assert_array_equal(rho[ok], rho_np[ok])
        np.testing.assert_array_equal(a[ok], a_np[ok])
