"""Parity: each aero @ti.func against its numpy twin on random inputs and edge cases
(V = 0, |u/V| rounding to 1, table grid points, table edges and outside)."""

from pathlib import Path

import numpy as np
import pytest
import taichi as ti

from taichi_launch.inputs.aero_csv import load_aero_csv
from taichi_launch.kernels import aero as ka
from taichi_launch.reference import aero as ra

DATA = Path(__file__).parent / "data"
VEHICLE_DATA = Path(__file__).parents[1] / "data" / "aero"
F1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
V6 = ti.types.ndarray(dtype=ka.vec6, ndim=1)
RTOL, ATOL = 1e-13, 1e-15


@ti.kernel
def probe_angles(v_rel_B: V3, V: F1, alpha: F1, beta: F1, alpha_tot: F1):
    for i in range(v_rel_B.shape[0]):
        s, a, b, t = ka.aero_angles(v_rel_B[i])
        V[i], alpha[i], beta[i], alpha_tot[i] = s, a, b, t


@ti.kernel
def probe_mach_qdyn(V: F1, rho: F1, a: F1, mach: F1, q_dyn: F1):
    for i in range(V.shape[0]):
        m, q = ka.mach_qdyn(V[i], rho[i], a[i])
        mach[i], q_dyn[i] = m, q


@ti.kernel
def probe_coefficients(tabs: ti.template(), mach: F1, alpha: F1, beta: F1, alpha_tot: F1, C: V6, flag: I1):
    """tabs: the nine table fields (AeroFields), in the argument order of coefficients."""
    for i in range(mach.shape[0]):
        c, f = ka.coefficients(*tabs, mach[i], alpha[i], beta[i], alpha_tot[i])
        C[i], flag[i] = c, f


@ti.kernel
def probe_coefficients_hinted(
    tabs: ti.template(), mach: F1, alpha: F1, beta: F1, alpha_tot: F1, hint: ti.types.ndarray(), C: V6, flag: I1,
    brackets: ti.types.ndarray(),
):  # fmt: skip
    for i in range(mach.shape[0]):
        h = ti.Vector([hint[i, k] for k in ti.static(range(18))], dt=ti.i32)
        c, f, b = ka.coefficients_hinted(*tabs, mach[i], alpha[i], beta[i], alpha_tot[i], 0, h)
        C[i], flag[i] = c, f
        for k in ti.static(range(18)):
            brackets[i, k] = b[k]


@ti.kernel
def probe_loads(C: V6, q_dyn: F1, A_ref: ti.f64, l_ref: ti.f64, r_mrp_B: ti.math.vec3, r_cm_B: V3, F_B: V3, M_B: V3):
    for i in range(C.shape[0]):
        f, m = ka.aero_loads(C[i], q_dyn[i], A_ref, l_ref, r_mrp_B, r_cm_B[i])
        F_B[i], M_B[i] = f, m


def test_aero_angles_parity(ti_cpu, rng):
    n = 600
    v = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 4, (n, 1))
    v[:8] = [[0, 0, 0], [-0.0, -0.0, -0.0], [-0.0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, -1], [0, -0.0, 0]]
    v[8:40, 1:] *= 1e-9  # |u/V| rounds to 1
    v[40:70, [0, 2]] *= 1e-9  # |v/V| rounds to 1
    out = [np.zeros(n) for _ in range(4)]
    probe_angles(v, *out)
    want = ra.aero_angles(v)
    assert abs(v[8, 0]) / want[0][8] == 1.0 and abs(v[40, 1]) / want[0][40] == 1.0
    for name, got, w in zip(("V", "alpha", "beta", "alpha_tot"), out, want):
        np.testing.assert_allclose(got, w, rtol=RTOL, atol=ATOL, err_msg=name)
    np.testing.assert_array_equal([o[:3] for o in out], 0.0)


def test_mach_qdyn_parity(ti_cpu, rng):
    n = 300
    V = np.r_[0.0, rng.uniform(0, 3000, n - 1)]
    rho = rng.uniform(0, 1.3, n)
    a = rng.uniform(280, 345, n)
    got = [np.zeros(n), np.zeros(n)]
    probe_mach_qdyn(V, rho, a, *got)
    for g, w in zip(got, ra.mach_qdyn(V, rho, a)):
        np.testing.assert_allclose(g, w, rtol=RTOL, atol=0)


def dense_table(path, rng):
    """A random table: every coefficient with its own angle variable, Mach grid (from 0.2 to
    5.9) and angle grid on each level (the full +-30 or 0-60 deg, or a single point)."""
    lines = ["mach,alpha_deg,beta_deg,alpha_tot_deg,cx,cy,cz,cl,cm,cn"]
    for k in range(6):
        kind = k % 3
        inner = rng.choice(np.arange(3, 59) / 10, 3, replace=False)
        for m in np.r_[0.2, 5.9, inner]:
            lo, hi = (-30, 30) if kind < 2 else (0, 60)
            pts = rng.choice(np.arange(lo + 1, hi), int(rng.integers(0, 6)), replace=False)
            if rng.uniform() < 0.2:
                pts = rng.choice(np.arange(lo, hi + 1), 1)
            else:
                pts = np.r_[lo, hi, pts]
            for ang in rng.permutation(pts):
                cells = [""] * 10
                cells[0], cells[1 + kind], cells[4 + k] = str(m), str(ang), repr(rng.normal())
                lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


def levels_table(path, rng):
    """A random table whose coefficients keep one angle grid over runs of Mach levels and
    change it between runs (the upper level's bracket is reused from the lower one only where
    the two grids are the same: ``angle_below``)."""
    lines = ["mach,alpha_deg,beta_deg,alpha_tot_deg,cx,cy,cz,cl,cm,cn"]
    machs = np.r_[0.0, 0.5, 0.8, 0.9, 1.0, 1.1, 1.3, 1.6, 2.0, 3.0]
    for k in range(6):
        kind = k % 3
        lo, hi = (-30, 30) if kind < 2 else (0, 60)
        pts = None
        for m in machs:
            if pts is None or rng.uniform() < 0.35:  # a new grid from this level on
                pts = np.r_[lo, hi, rng.choice(np.arange(lo + 1, hi), int(rng.integers(1, 8)), replace=False)]
            for ang in pts:
                cells = [""] * 10
                cells[0], cells[1 + kind], cells[4 + k] = str(m), str(ang), repr(rng.normal())
                lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("aero")
    empty = tmp / "empty.csv"
    empty.write_text("mach,alpha_deg,beta_deg,alpha_tot_deg,cx,cy,cz,cl,cm,cn\n1,0,,,,,,,,\n")
    paths = [
        DATA / "aero_table55.csv",
        DATA / "aero_sparse.csv",
        dense_table(tmp / "dense.csv", np.random.default_rng(7)),
        empty,
        VEHICLE_DATA / "reference_launcher.csv",  # the same angle grid on every Mach level
        levels_table(tmp / "levels.csv", np.random.default_rng(11)),
    ]
    return [load_aero_csv(p) for p in paths]


def conditions(table, rng, n):
    """Random conditions, with exact grid points, grid edges and points outside."""
    machs = table.mach_tab[np.isfinite(table.mach_tab)]
    angles = table.angle_tab[np.isfinite(table.angle_tab)]
    if machs.size == 0:
        machs = angles = np.zeros(1)
    mach = rng.uniform(-0.5, machs.max() + 1.0, n)
    pick = rng.uniform(size=n) < 0.4
    mach[pick] = rng.choice(machs, pick.sum())
    mach[:2] = machs.min(), machs.max()
    mach[2:4] = np.nextafter(machs.min(), -1), np.nextafter(machs.max(), 9)
    th = []
    for lo, hi in ((-np.pi, np.pi), (-np.pi / 2, np.pi / 2), (0.0, np.pi)):
        x = rng.uniform(lo, hi, n)
        pick = rng.uniform(size=n) < 0.4
        x[pick] = rng.choice(angles, pick.sum())
        th.append(x)
    return mach, *th


TABLES = ["table55", "sparse", "dense", "undefined", "reference_launcher", "levels"]


@pytest.mark.parametrize("which", TABLES)
def test_coefficients_parity(ti_cpu, rng, tables, which):
    table = tables[TABLES.index(which)]
    if which == "levels":  # both kinds of level pairs are exercised
        pairs = table.angle_below[:, 1:][np.arange(table.mach_tab.shape[1] - 1) < table.n_mach[:, None] - 1]
        assert 0 < pairs.sum() < pairs.size
    fields = ka.table_fields(table)
    n = 2000
    cond = conditions(table, rng, n)
    C = np.zeros((n, 6))
    flag = np.zeros(n, dtype=np.int32)
    probe_coefficients(tuple(fields), *cond, C, flag)
    want_C, want_flag = ra.coefficients(*table.arrays(), *cond)
    np.testing.assert_allclose(C, want_C, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(flag, want_flag.astype(np.int32))
    if which != "undefined":
        assert 0 < want_flag.sum() < n  # both branches of the flag exercised


@pytest.mark.parametrize("which", ["sparse", "dense", "reference_launcher", "levels"])
def test_coefficients_hinted_brackets_and_hints(ti_cpu, rng, tables, which):
    """coefficients_hinted gives numpy's brackets, and the same coefficients and flags bit for
    bit as coefficients whatever the hint: the true brackets (what the next RK stage sees),
    brackets one off, the previous query's brackets, random indices and none (-1)."""
    table = tables[TABLES.index(which)]
    fields = ka.table_fields(table)
    n = 3000
    cond = conditions(table, rng, n)
    C0, flag0 = np.zeros((n, 6)), np.zeros(n, dtype=np.int32)
    probe_coefficients(tuple(fields), *cond, C0, flag0)
    want_C, want_flag, want_b = ra.coefficients_hinted(*table.arrays(), *cond, 0, None)
    hints = [want_b, want_b - 1, want_b + 1, np.roll(want_b, 1, axis=0), rng.integers(-2, 50, want_b.shape),
             np.full(want_b.shape, -1)]  # fmt: skip
    for hint in hints:
        C, flag = np.zeros((n, 6)), np.zeros(n, dtype=np.int32)
        b = np.zeros((n, 18), dtype=np.int32)
        probe_coefficients_hinted(tuple(fields), *cond, hint.astype(np.int32), C, flag, b)
        np.testing.assert_array_equal(C, C0)
        np.testing.assert_array_equal(flag, flag0)
        np.testing.assert_array_equal(b, want_b)
    np.testing.assert_allclose(C0, want_C, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(flag0, want_flag.astype(np.int32))


def test_aero_loads_parity(ti_cpu, rng):
    n = 400
    C = rng.normal(size=(n, 6)) * 0.2
    q = rng.uniform(0, 6e4, n)
    r_mrp = rng.normal(size=3) * 5
    r_cm = rng.normal(size=(n, 3)) * 10
    F, M = np.zeros((n, 3)), np.zeros((n, 3))
    probe_loads(C, q, 10.5, 60.0, r_mrp, r_cm, F, M)
    want_F, want_M = ra.aero_loads(C, q, 10.5, 60.0, r_mrp, r_cm)
    np.testing.assert_allclose(F, want_F, rtol=RTOL, atol=ATOL * np.abs(want_F).max())
    np.testing.assert_allclose(M, want_M, rtol=RTOL, atol=ATOL * np.abs(want_M).max())
