"""Parity: the Taichi twin ``taichi_launch.kernels.wind`` against the numpy reference."""

from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from scipy.spatial.transform import Rotation

from taichi_launch.inputs.wind_csv import load_wind_csv
from taichi_launch.kernels import table as ktable
from taichi_launch.kernels import wind as kwind
from taichi_launch.reference import wind as rwind

DATA = Path(__file__).parent / "data"
RTOL = 1e-12


@ti.kernel
def _probe_wind_ned(
    alt_tab: ti.template(),
    wind_tab: ti.template(),
    h: ti.types.ndarray(),
    k_wind: ti.types.ndarray(),
    wind_N: ti.types.ndarray(),
    flag: ti.types.ndarray(),
):
    for i in range(h.shape[0]):
        w, f = kwind.wind_ned(alt_tab, wind_tab, h[i], _row3(k_wind, i))
        _store(i, w, f, wind_N, flag)


@ti.func
def _row3(a: ti.template(), i):
    return ti.math.vec3(a[i, 0], a[i, 1], a[i, 2])


@ti.func
def _store(i, w, f, wind_N: ti.template(), flag: ti.template()):
    for j in ti.static(range(3)):
        wind_N[i, j] = w[j]
    flag[i] = f


@ti.kernel
def _probe_wind_to_body(
    wind_N: ti.types.ndarray(),
    R_NE: ti.types.ndarray(),
    R_EI: ti.types.ndarray(),
    q: ti.types.ndarray(),
    wind_B: ti.types.ndarray(),
):
    for i in range(wind_N.shape[0]):
        w = ti.math.vec3(wind_N[i, 0], wind_N[i, 1], wind_N[i, 2])
        r_ne = ti.math.mat3(0.0)
        r_ei = ti.math.mat3(0.0)
        for a, b in ti.static(ti.ndrange(3, 3)):
            r_ne[a, b] = R_NE[i, a, b]
            r_ei[a, b] = R_EI[i, a, b]
        qi = ti.math.vec4(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        out = kwind.wind_to_body(w, r_ne, r_ei, qi)
        for j in ti.static(range(3)):
            wind_B[i, j] = out[j]


def _tables(rng):
    """(name, alt_tab, wind_tab): Table 5.4, random tables of 1, 2, 3 and 37 rows."""
    prof = load_wind_csv(DATA / "wind_table54_ned.csv")
    out = [("table54", prof.altitude_m, prof.wind_N)]
    for k in (1, 2, 3, 37):
        alt = np.cumsum(rng.uniform(5.0, 3000.0, k)) - 1000.0
        out.append((f"random{k}", alt, rng.normal(0.0, 15.0, (k, 3))))
    return out


def _altitudes(rng, alt):
    """Random inside, the rows, midpoints, just inside/outside the ends, far outside."""
    lo, hi = alt[0], alt[-1]
    span = max(hi - lo, 1000.0)
    ends = np.array([lo, hi])
    return np.concatenate(
        [
            rng.uniform(lo, hi, 400),
            alt,
            0.5 * (alt[1:] + alt[:-1]),
            np.nextafter(ends, [-np.inf, np.inf]),
            np.nextafter(ends, [np.inf, -np.inf]),
            rng.uniform(lo - span, lo, 50),
            rng.uniform(hi, hi + span, 50),
            [-1e6, 1e7],
        ]
    )


def test_wind_ned_parity(ti_cpu, rng):
    worst = 0.0
    for name, alt, wind in _tables(rng):
        alt_f = ti_cpu.field(ti_cpu.f64, shape=alt.size)
        wind_f = ti_cpu.Vector.field(3, ti_cpu.f64, shape=alt.size)
        alt_f.from_numpy(alt)
        wind_f.from_numpy(wind)
        h = _altitudes(rng, alt)
        k = rng.uniform(0.0, 2.0, (h.size, 3))
        got = np.zeros((h.size, 3))
        flag = np.zeros(h.size, dtype=np.int32)
        _probe_wind_ned(alt_f, wind_f, h, k, got, flag)
        ref, ref_flag = rwind.wind_ned(alt, wind, h, k)
        np.testing.assert_array_equal(flag, ref_flag.astype(np.int32), err_msg=name)
        scale = np.abs(wind).max() * 2.0
        np.testing.assert_allclose(got, ref, rtol=RTOL, atol=RTOL * scale, err_msg=name)
        worst = max(worst, float(np.max(np.abs(got - ref)) / scale))
        if alt.size > 1:
            assert flag.sum() > 100 and (flag == 0).sum() > 400, name  # both sides exercised
        else:
            assert not flag.any()
    assert worst <= RTOL


@ti.kernel
def _probe_wind_ned_profiles(
    alt_tabs: ti.template(),
    wind_tabs: ti.template(),
    n_rows: ti.template(),
    profile: ti.types.ndarray(),
    h: ti.types.ndarray(),
    k_wind: ti.types.ndarray(),
    wind_N: ti.types.ndarray(),
    flag: ti.types.ndarray(),
):
    for i in range(h.shape[0]):
        w, f = kwind.wind_ned_profiles(alt_tabs, wind_tabs, n_rows, profile[i], h[i], _row3(k_wind, i))
        _store(i, w, f, wind_N, flag)


def test_wind_ned_profiles_parity_and_same_bits_as_one_profile(ti_cpu, rng):
    """Several profiles of 1 .. 161 rows stacked in a padded (P, L) table (issue 15): each
    member's lookup in its own row gives the SAME BITS as wind_ned on that profile alone, in
    both twins (so a member of profile p flies exactly as with p as the only profile), and
    the twins agree."""
    tabs = _tables(rng)
    P, L = len(tabs), max(t[1].size for t in tabs)
    alt_p, wind_p = np.zeros((P, L)), np.zeros((P, L, 3))
    n_rows = np.array([t[1].size for t in tabs], dtype=np.int32)
    for j, (_, alt, wind) in enumerate(tabs):
        alt_p[j, : alt.size], wind_p[j, : alt.size] = alt, wind
        alt_p[j, alt.size :], wind_p[j, alt.size :] = alt[-1] + 1e9, 1e9  # padding: never read
    hs = [_altitudes(rng, alt) for _, alt, _ in tabs]
    profile = np.concatenate([np.full(h.size, j, dtype=np.int32) for j, h in enumerate(hs)])
    h = np.concatenate(hs)
    k = rng.uniform(0.0, 2.0, (h.size, 3))
    ref, ref_flag = rwind.wind_ned_profiles(alt_p, wind_p, n_rows, profile, h, k)
    alt_f = ti_cpu.field(ti_cpu.f64, shape=(P, L))
    wind_f = ti_cpu.Vector.field(3, ti_cpu.f64, shape=(P, L))
    n_f = ti_cpu.field(ti_cpu.i32, shape=P)
    alt_f.from_numpy(alt_p)
    wind_f.from_numpy(wind_p)
    n_f.from_numpy(n_rows)
    got = np.zeros((h.size, 3))
    flag = np.zeros(h.size, dtype=np.int32)
    _probe_wind_ned_profiles(alt_f, wind_f, n_f, profile, h, k, got, flag)
    np.testing.assert_array_equal(flag, ref_flag.astype(np.int32))
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=RTOL * np.abs(wind_p[wind_p < 1e9]).max() * 2.0)
    for j, (name, alt, wind) in enumerate(tabs):  # the same bits as the profile alone
        rows = profile == j
        one, one_flag = rwind.wind_ned(alt, wind, h[rows], k[rows])
        np.testing.assert_array_equal(ref[rows], one, err_msg=name)
        np.testing.assert_array_equal(ref_flag[rows], one_flag, err_msg=name)
        a1 = ti_cpu.field(ti_cpu.f64, shape=alt.size)
        w1 = ti_cpu.Vector.field(3, ti_cpu.f64, shape=alt.size)
        a1.from_numpy(alt)
        w1.from_numpy(wind)
        got1 = np.zeros((int(rows.sum()), 3))
        flag1 = np.zeros(int(rows.sum()), dtype=np.int32)
        _probe_wind_ned(a1, w1, np.ascontiguousarray(h[rows]), np.ascontiguousarray(k[rows]), got1, flag1)
        np.testing.assert_array_equal(got[rows], got1, err_msg=name)
        np.testing.assert_array_equal(flag[rows], flag1, err_msg=name)


def test_wind_to_body_parity(ti_cpu, rng):
    n = 2000
    q = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    R_NE = Rotation.random(n, random_state=rng).as_matrix()
    R_EI = Rotation.from_rotvec(np.outer(rng.uniform(0, 2 * np.pi, n), [0, 0, 1])).as_matrix()
    wind_N = rng.normal(0.0, 20.0, (n, 3))
    got = np.zeros((n, 3))
    _probe_wind_to_body(wind_N, R_NE, R_EI, q, got)
    ref = rwind.wind_to_body(wind_N, R_NE, R_EI, q)
    np.testing.assert_allclose(got, ref, rtol=RTOL, atol=RTOL * np.abs(wind_N).max())


@pytest.mark.parametrize("k", [2, 3, 4, 5, 9, 16, 17, 33, 1000])
def test_halvings_cover_the_table(k):
    # The wind search is kernels.table.bracket. Each halving keeps at most ceil(L/2) of L
    # segments; the count must reach one segment.
    segments = k - 1
    for _ in range(ktable._halvings(k)):
        segments = -(-segments // 2)
    assert segments == 1
    assert ktable._halvings(k) == int(np.ceil(np.log2(k - 1)))
