"""Truth tests of the aerodynamics reference (§5.3.3–5.3.4) against outside references:
scipy (Rotation, interp1d, RegularGridInterpolator), pandas' CSV parser, the printed
formulas of eq. 5.51–5.53, exact decimal arithmetic, Table 5.5 and hand computations."""

from decimal import Decimal, getcontext
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import RegularGridInterpolator, interp1d
from scipy.spatial.transform import Rotation

from taichi_launch.errors import InputError
from taichi_launch.inputs.aero_csv import ANGLE_COLUMNS, COEFFICIENTS, load_aero_csv
from taichi_launch.reference.aero import aero_angles, aero_loads, coefficients, mach_qdyn

HERE = Path(__file__).parent / "data"
TABLE55 = HERE / "aero_table55.csv"
SPARSE = HERE / "aero_sparse.csv"
HEADER = "mach,alpha_deg,beta_deg,alpha_tot_deg,cx,cy,cz,cl,cm,cn\n"

# Table 5.5 of the thesis, typed from the thesis text (not from the fixture file):
# (mach, angle column, angle in deg, {coefficient: value}).
THESIS_ROWS = [
    (1.05, "alpha_deg", -0.5, dict(cx=-0.0263, cz=-0.0956)),
    (1.10, "alpha_deg", -0.5, dict(cx=-0.0262, cz=-0.0964)),
    (1.25, "alpha_deg", -0.5, dict(cx=-0.0136, cz=-0.0620)),
    (1.50, "alpha_deg", -0.5, dict(cx=-0.0153, cz=-0.0697)),
    (1.80, "alpha_deg", -0.5, dict(cx=-0.0164, cz=-0.0750)),
    (1.05, "beta_deg", 2.0, dict(cy=0.0120, cn=-0.0040)),
    (1.50, "beta_deg", 2.0, dict(cy=0.0105, cn=-0.0035)),
    (1.80, "beta_deg", 2.0, dict(cy=0.0090, cn=-0.0030)),
    (1.05, "alpha_tot_deg", 1.0, dict(cl=0.0020, cm=-0.0100)),
    (1.50, "alpha_tot_deg", 1.0, dict(cl=0.0016, cm=-0.0085)),
    (1.80, "alpha_tot_deg", 1.0, dict(cl=0.0013, cm=-0.0075)),
]


def evaluate(table, mach, angles_rad):
    """coefficients() with every angle argument taken from a dict keyed by angle column."""
    a = {c: np.broadcast_to(np.asarray(angles_rad.get(c, 0.0), float), np.shape(mach)) for c in ANGLE_COLUMNS}
    return coefficients(*table.arrays(), mach, a["alpha_deg"], a["beta_deg"], a["alpha_tot_deg"])


# ---------------------------------------------------------------- angles (5.49–5.53)


def unit_flow(alpha, beta):
    """Body-axis unit airflow with angles alpha, beta, built by scipy rotations of +x."""
    rot = Rotation.from_euler("zy", np.column_stack([beta, -alpha]))
    return rot.apply([1.0, 0.0, 0.0])


def test_angles_recover_the_rotation_that_built_the_flow(rng):
    n = 500
    alpha = rng.uniform(-np.pi, np.pi, n)
    beta = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n)
    speed = rng.uniform(0.1, 3000.0, n)
    v = unit_flow(alpha, beta) * speed[:, None]
    V, a, b, at = aero_angles(v)
    np.testing.assert_allclose(V, speed, rtol=1e-14)
    np.testing.assert_allclose(a, alpha, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b, beta, rtol=0, atol=1e-13)
    # alpha_tot: the rotation angle between +x and the flow (scipy), and acos(cos a cos b)
    between = np.array([Rotation.align_vectors([vi], [[1.0, 0.0, 0.0]])[0].magnitude() for vi in v])
    np.testing.assert_allclose(at, between, rtol=0, atol=1e-13)
    ok = np.sin(at) > 1e-3  # acos well conditioned
    np.testing.assert_allclose(at[ok], np.arccos(np.cos(alpha) * np.cos(beta))[ok], rtol=0, atol=1e-12)


def test_angles_match_printed_formulas(rng):
    v = rng.normal(size=(2000, 3)) * rng.uniform(1, 500, (2000, 1))
    V, a, b, at = aero_angles(v)
    u, vv, w = v.T
    Vp = np.linalg.norm(v, axis=1)
    np.testing.assert_allclose(V, Vp, rtol=1e-15)
    np.testing.assert_allclose(a, np.arctan2(w, u), rtol=0, atol=0)
    ok = (np.abs(np.cos(b)) > 1e-3) & (np.abs(np.sin(at)) > 1e-3)  # asin/acos well conditioned
    np.testing.assert_allclose(b[ok], np.arcsin(vv / Vp)[ok], rtol=0, atol=1e-12)
    np.testing.assert_allclose(at[ok], np.arccos(u / Vp)[ok], rtol=0, atol=1e-12)


def test_alpha_tot_accurate_near_zero_where_acos_is_not():
    getcontext().prec = 50
    u, v, w = 1.0, 1e-9, 2e-9
    x = (Decimal(v) ** 2 + Decimal(w) ** 2).sqrt() / Decimal(u)
    exact = float(x - x**3 / 3 + x**5 / 5)  # atan series, |x| ~ 2e-9
    _, _, _, at = aero_angles(np.array([[u, v, w]]))
    assert at[0] == pytest.approx(exact, rel=1e-15)
    assert np.arccos(u / np.sqrt(u * u + v * v + w * w)) == 0.0  # the printed form loses it


def test_angle_guards_and_axis_flows():
    v = np.array(
        [
            [0.0, 0.0, 0.0],
            [-0.0, -0.0, -0.0],
            [-0.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [-5.0, 0.0, 0.0],
            [0.0, 3.0, 0.0],
            [0.0, -3.0, 0.0],
            [0.0, 0.0, -2.0],
            [1.0, 1e-9, 0.0],
            [-1.0, 0.0, 1e-9],
            [1e-9, 1.0, 0.0],
        ]
    )
    V, a, b, at = aero_angles(v)
    pi, h = np.pi, np.pi / 2
    np.testing.assert_array_equal(V[:3], 0.0)
    np.testing.assert_array_equal(np.c_[a, b, at][:3], 0.0)  # V = 0 -> angles 0
    np.testing.assert_allclose(
        np.c_[a, b, at][3:8], [[0, 0, 0], [pi, 0, pi], [0, h, h], [0, -h, h], [-h, 0, h]], atol=1e-15
    )
    # |u/V| and |v/V| round to exactly 1 here; the angles stay finite and in range
    assert v[8, 0] / V[8] == 1.0 and v[10, 1] / V[10] == 1.0
    np.testing.assert_allclose(b[8], 1e-9, rtol=1e-15)
    np.testing.assert_allclose(at[8:], [1e-9, pi - 1e-9, h - 1e-9], rtol=1e-15)
    assert np.all(np.isfinite(np.c_[a, b, at]))


def test_mach_and_dynamic_pressure_hand_values():
    mach, q = mach_qdyn(np.array([686.0, 100.0, 0.0]), np.array([1.0, 1.225, 0.5]), np.array([343.0, 340.0, 300.0]))
    np.testing.assert_allclose(mach, [2.0, 100.0 / 340.0, 0.0], rtol=1e-15)
    np.testing.assert_allclose(q, [235298.0, 6125.0, 0.0], rtol=1e-15)


# ---------------------------------------------------------------- Table 5.5


def test_table55_angle_detection_and_layout():
    t = load_aero_csv(TABLE55)
    kinds = dict(zip(COEFFICIENTS, t.angle_kind.tolist()))
    assert kinds == dict(cx=0, cz=0, cy=1, cn=1, cl=2, cm=2)
    assert t.defined.all()
    assert t.n_mach.tolist() == [5, 3, 5, 3, 3, 3]
    np.testing.assert_array_equal(t.mach_tab[1, :3], [1.05, 1.5, 1.8])
    assert np.isnan(t.mach_tab[1, 3:]).all() and np.isnan(t.value_tab[1, 3:]).all()
    assert t.line_tab[0, :, 0].tolist() == [4, 5, 6, 7, 8]  # header is line 3
    assert t.path == str(TABLE55)


@pytest.mark.parametrize("mach, column, deg, values", THESIS_ROWS)
def test_table55_grid_points_reproduce_thesis_rows(mach, column, deg, values):
    t = load_aero_csv(TABLE55)
    C, flag = evaluate(t, np.array([mach]), {column: np.deg2rad([deg])})
    for name, value in values.items():
        assert C[0, COEFFICIENTS.index(name)] == value
    assert not flag[0]


def test_table55_between_levels_single_angle_point_and_clamps():
    t = load_aero_csv(TABLE55)
    far = {c: np.deg2rad([7.0, 7.0, 7.0]) for c in ANGLE_COLUMNS}  # one angle point a level
    C, flag = evaluate(t, np.array([1.175, 0.3, 2.5]), far)
    # hand: cx midway between M 1.10 and 1.25; cm at 1.175 between 1.05 and 1.50
    np.testing.assert_allclose(C[0, 0], (-0.0262 - 0.0136) / 2, rtol=1e-14)
    np.testing.assert_allclose(C[0, 4], -0.0100 + (1.175 - 1.05) / 0.45 * 0.0015, rtol=1e-14)
    np.testing.assert_allclose(C[1], [-0.0263, 0.0120, -0.0956, 0.0020, -0.0100, -0.0040])
    np.testing.assert_allclose(C[2], [-0.0164, 0.0090, -0.0750, 0.0013, -0.0075, -0.0030])
    assert flag.tolist() == [False, True, True]  # single angle points are not clamps


# ---------------------------------------------------------------- interpolation vs scipy


def scipy_coefficient(df, name, mach, theta):
    """Independent evaluation from the raw CSV (pandas): interp1d per Mach level in the
    angle, then interp1d in Mach, both holding the end values outside (clamping)."""
    d = df[df[name].notna()]
    col = next(c for c in ANGLE_COLUMNS if pd.notna(d.iloc[0][c]))
    levels = np.sort(d["mach"].unique())
    per_level = []
    for m in levels:
        g = d[d["mach"] == m].sort_values(col)
        x, y = np.deg2rad(g[col].to_numpy()), g[name].to_numpy()
        th = theta[col]
        per_level.append(
            np.full(th.shape, y[0]) if len(x) == 1 else interp1d(x, y, bounds_error=False, fill_value=(y[0], y[-1]))(th)
        )
    per_level = np.array(per_level)
    if len(levels) == 1:
        return per_level[0]
    return np.array(
        [interp1d(levels, p, bounds_error=False, fill_value=(p[0], p[-1]))(m) for m, p in zip(mach, per_level.T)]
    )


def random_conditions(rng, n, inside):
    """Flight conditions strictly inside the sparse table's ranges (M 0.5–3, alpha and
    beta +-20 deg, alpha_tot 0–40 deg on every level with several points) or outside."""
    if inside:
        mach = rng.uniform(0.5, 3.0, n)
        th = {
            "alpha_deg": rng.uniform(-20, 20, n),
            "beta_deg": rng.uniform(-20, 20, n),
            "alpha_tot_deg": rng.uniform(0, 40, n),
        }
    else:
        mach = rng.uniform(0.0, 5.0, n)
        th = {c: rng.uniform(-60, 60, n) for c in ANGLE_COLUMNS}
        th["alpha_tot_deg"] = rng.uniform(0, 90, n)
    return mach, {c: np.deg2rad(v) for c, v in th.items()}


@pytest.mark.parametrize("inside", [True, False])
def test_sparse_table_matches_scipy_interp1d(rng, inside):
    t = load_aero_csv(SPARSE)
    df = pd.read_csv(SPARSE, comment="#")
    mach, theta = random_conditions(rng, 400, inside)
    C, flag = evaluate(t, mach, theta)
    for k, name in enumerate(COEFFICIENTS):
        if df[name].isna().all():
            np.testing.assert_array_equal(C[:, k], 0.0)  # cl is undefined
            continue
        np.testing.assert_allclose(
            C[:, k], scipy_coefficient(df, name, mach, theta), rtol=1e-12, atol=1e-15, err_msg=name
        )
    if inside:
        assert not flag.any()
    else:
        out = (
            (mach < 0.5)
            | (mach > 3.0)
            | (np.abs(theta["alpha_deg"]) > np.deg2rad(20))
            | (np.abs(theta["beta_deg"]) > np.deg2rad(20))
            | (theta["alpha_tot_deg"] > np.deg2rad(40))
        )
        np.testing.assert_array_equal(flag, out)


def test_sparse_table_grid_points_are_exact():
    t = load_aero_csv(SPARSE)
    df = pd.read_csv(SPARSE, comment="#")
    assert t.angle_kind.tolist() == [0, 1, 0, -1, 2, 1]
    assert t.defined.tolist() == [True, True, True, False, True, True]
    for k, name in enumerate(COEFFICIENTS):
        d = df[df[name].notna()]
        for _, row in d.iterrows():
            col = next(c for c in ANGLE_COLUMNS if pd.notna(row[c]))
            C, flag = evaluate(t, np.array([row["mach"]]), {col: np.deg2rad([row[col]])})
            assert C[0, k] == row[name], (name, row.to_dict())


def test_levels_and_angles_are_sorted_whatever_the_row_order(tmp_path):
    t = load_aero_csv(SPARSE)
    for k in range(6):
        m = t.mach_tab[k, : t.n_mach[k]]
        assert np.all(np.diff(m) > 0)
        for j in range(t.n_mach[k]):
            assert np.all(np.diff(t.angle_tab[k, j, : t.n_angle[k, j]]) > 0)
    lines = SPARSE.read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")][1:]
    p = tmp_path / "reversed.csv"
    p.write_text(HEADER + "\n".join(body[::-1]) + "\n")
    r = load_aero_csv(p)
    for a, b in zip(t.arrays(), r.arrays()):
        np.testing.assert_array_equal(a, b)


def test_regular_table_matches_regular_grid_interpolator(tmp_path, rng):
    mach = np.array([0.3, 0.8, 1.1, 1.6, 2.5, 4.0])
    alpha_deg = np.arange(-10.0, 10.01, 2.5)
    values = rng.normal(size=(mach.size, alpha_deg.size))
    rows = [f"{m},{a},,,{float(values[i, j])!r},,,,," for i, m in enumerate(mach) for j, a in enumerate(alpha_deg)]
    p = tmp_path / "regular.csv"
    p.write_text(HEADER + "\n".join(rng.permutation(rows)) + "\n")
    t = load_aero_csv(p)
    rgi = RegularGridInterpolator((mach, np.deg2rad(alpha_deg)), values)
    m = rng.uniform(0.0, 5.0, 1000)
    a = np.deg2rad(rng.uniform(-15, 15, 1000))
    C, flag = evaluate(t, m, {"alpha_deg": a})
    lo = np.deg2rad(alpha_deg[[0, -1]])
    want = rgi(np.c_[np.clip(m, 0.3, 4.0), np.clip(a, *lo)])
    np.testing.assert_allclose(C[:, 0], want, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(C[:, 1:], 0.0)
    np.testing.assert_array_equal(flag, (m < 0.3) | (m > 4.0) | (a < lo[0]) | (a > lo[1]))


def test_angle_clamp_counts_only_on_levels_with_weight(tmp_path):
    """Level 1 has a narrow angle grid; at exactly Mach 2 it has no weight."""
    p = tmp_path / "weights.csv"
    p.write_text(HEADER + "1.0,-1,,,0.1,,,,,\n1.0,1,,,0.2,,,,,\n2.0,-10,,,0.3,,,,,\n2.0,10,,,0.4,,,,,\n")
    t = load_aero_csv(p)
    C, flag = evaluate(t, np.array([2.0, 1.9, 1.0, 1.0]), {"alpha_deg": np.deg2rad([5.0, 5.0, 5.0, 0.5])})
    np.testing.assert_allclose(C[:, 0], [0.375, 0.1 * 0.2 + 0.9 * 0.375, 0.2, 0.175], rtol=1e-14)
    assert flag.tolist() == [False, True, True, False]


# ---------------------------------------------------------------- rejected tables


def write(tmp_path, text, header=HEADER):
    p = tmp_path / "table.csv"
    p.write_text(header + text)
    return p


@pytest.mark.parametrize(
    "body, line, column, words",
    [
        ("1.0,0,,,0.3,,,,,\n1.0,,,,0.3,,,,,\n", 3, "cx", "angle value"),  # no angle
        ("1.0,0,,,0.3,,,,,\n2.0,,5,,0.3,,,,,\n", 3, "beta_deg", "alpha_deg"),  # mixed angles
        ("1.0,0,,,0.3,,abc,,,\n", 2, "cz", "a number"),  # text
        ("1.0,0,,,inf,,,,,\n", 2, "cx", "finite"),  # inf
        ("1.0,0,,,0.3,,,,,\n1.0,0.0,,,0.4,,,,,\n", 3, "alpha_deg", "one value"),  # duplicate
        (",0,,,0.3,,,,,\n", 2, "mach", "a number"),  # no Mach
        ("-0.1,0,,,0.3,,,,,\n", 2, "mach", "in [0.0"),  # negative Mach
        ("1.0,,95,,,0.1,,,,\n", 2, "beta_deg", "in [-90.0, 90.0]"),  # out of range
        ("1.0,0,,,0.3,,,,\n", 2, None, "cells"),  # ragged row
    ],
)
def test_rejected_tables_name_file_line_column(tmp_path, body, line, column, words):
    p = write(tmp_path, body)
    with pytest.raises(InputError) as e:
        load_aero_csv(p)
    assert e.value.file == str(p) and e.value.row == line and e.value.column == column
    assert words in str(e.value)


def test_missing_column_is_rejected(tmp_path):
    p = write(tmp_path, "1.0,0,,,0.3,,,,\n", header=HEADER.replace(",cn", ""))
    with pytest.raises(InputError) as e:
        load_aero_csv(p)
    assert (e.value.file, e.value.row, e.value.column) == (str(p), 1, "cn")


def test_all_undefined_table_evaluates_to_zero(tmp_path):
    t = load_aero_csv(write(tmp_path, "1.0,0,,,,,,,,\n"))
    assert not t.defined.any() and t.n_mach.tolist() == [0] * 6
    C, flag = evaluate(t, np.array([0.0, 9.0]), {})
    np.testing.assert_array_equal(C, 0.0)
    assert not flag.any()


def test_nan_coefficient_cells_are_ignored(tmp_path):
    t = load_aero_csv(write(tmp_path, "1.0,0,,,0.3,NaN,,,,\n2.0,0,,,0.5,,nan,,,\n"))
    assert t.defined.tolist() == [True] + [False] * 5
    C, _ = evaluate(t, np.array([1.5]), {})
    np.testing.assert_allclose(C[0], [0.4, 0, 0, 0, 0, 0], rtol=1e-15)


# ---------------------------------------------------------------- loads (5.57, 5.59)


def test_loads_hand_computed():
    C = np.array([[0.3, 0.1, -0.2, 0.01, 0.02, -0.03]])
    F, M = aero_loads(C, np.array([1000.0]), 2.0, 10.0, np.zeros(3), np.zeros((1, 3)))
    np.testing.assert_allclose(F, [[-600.0, -200.0, 400.0]], rtol=1e-15)  # cx > 0: drag
    np.testing.assert_allclose(M, [[200.0, 400.0, -600.0]], rtol=1e-15)
    # a +z force 2 m ahead of the centre of mass turns the nose towards +z: M_y < 0
    C = np.array([[0.0, 0.0, -0.5, 0.0, 0.0, 0.0]])
    F, M = aero_loads(C, np.array([1000.0]), 1.0, 1.0, np.array([2.0, 0.0, 0.0]), np.zeros((1, 3)))
    np.testing.assert_allclose(F, [[0.0, 0.0, 500.0]])
    np.testing.assert_allclose(M, [[0.0, -1000.0, 0.0]])


def test_moment_transfer_is_consistent_about_any_point(rng):
    n = 200
    C = rng.normal(size=(n, 6)) * 0.1
    q = rng.uniform(0, 5e4, n)
    A, ell = 10.5, 60.0
    mrp = rng.normal(size=3) * 5
    p1, p2 = rng.normal(size=(n, 3)) * 10, rng.normal(size=(n, 3)) * 10
    F1, M1 = aero_loads(C, q, A, ell, mrp, p1)
    F2, M2 = aero_loads(C, q, A, ell, mrp, p2)
    np.testing.assert_array_equal(F1, F2)
    scale = np.abs(M1).max()
    np.testing.assert_allclose(M1 - M2, np.cross(p2 - p1, F1), rtol=0, atol=1e-12 * scale)
    # the same loads described with coefficients about another reference point
    mrp2 = rng.normal(size=3) * 5
    C2 = C.copy()
    C2[:, 3:] += np.cross(mrp - mrp2, F1) / (q * A * ell)[:, None]
    F3, M3 = aero_loads(C2, q, A, ell, mrp2, p1)
    np.testing.assert_allclose(F3, F1, rtol=0, atol=0)
    np.testing.assert_allclose(M3, M1, rtol=0, atol=1e-12 * scale)


def test_grid_references_mark_exactly_the_shared_grids():
    """Reference launcher: one Mach grid; cm shares cz's alpha grid, cn cy's beta grid, cl cx's."""
    from taichi_launch.inputs.aero_csv import grid_references

    t = load_aero_csv(Path(__file__).parents[1] / "data" / "aero" / "reference_launcher.csv")
    assert list(t.mach_ref) == [0, 0, 0, 0, 0, 0]
    assert list(t.angle_ref[:, 0]) == [0, 1, 2, 0, 2, 1]
    # perturb one angle point of cm on level 3: that level no longer shares, the others do
    angle = t.angle_tab.copy()
    angle[4, 3, 5] += 1e-9
    _, ref, below = grid_references(t.angle_kind, t.mach_tab, t.n_mach, angle, t.n_angle)
    assert ref[4, 3] == 4 and ref[4, 2] == 2 and ref[4, 4] == 2
    # ... and neither level 3 nor level 4 of cm has the grid of the level below any more
    assert below[4, 3] == 0 and below[4, 4] == 0 and below[4, 2] == 1 and below[4, 5] == 1
    # a different Mach grid shares nothing
    mach = t.mach_tab.copy()
    mach[5, 1] += 1e-6
    mref, aref, _ = grid_references(t.angle_kind, mach, t.n_mach, t.angle_tab, t.n_angle)
    assert mref[5] == 5 and np.all(aref[5, : t.n_mach[5]] == 5)


def test_angle_below_marks_the_levels_with_the_grid_of_the_level_below():
    """Reference launcher: every coefficient has the same angle points at all 16 Mach levels
    (angle_below 1 on levels 1..15, 0 on level 0); a level with one point more, or one point
    moved, is 0, and so is the level above it (the grid changed back)."""
    from taichi_launch.inputs.aero_csv import grid_references

    t = load_aero_csv(Path(__file__).parents[1] / "data" / "aero" / "reference_launcher.csv")
    assert t.angle_below.shape == t.n_angle.shape and t.angle_below.dtype == np.int32
    np.testing.assert_array_equal(t.angle_below[:, 0], 0)
    np.testing.assert_array_equal(t.angle_below[:, 1:16], 1)
    angle, n_angle = t.angle_tab.copy(), t.n_angle.copy()
    angle[1, 6, 3] -= 1e-12  # cy, level 6: one point moved
    n_angle[0, 9] -= 1  # cx, level 9: the last point dropped
    _, _, below = grid_references(t.angle_kind, t.mach_tab, t.n_mach, angle, n_angle)
    assert below[1, 6] == 0 and below[1, 7] == 0 and below[1, 5] == 1 and below[1, 8] == 1
    assert below[0, 9] == 0 and below[0, 10] == 0 and below[0, 8] == 1 and below[0, 11] == 1
    assert below.sum() == t.angle_below.sum() - 4
