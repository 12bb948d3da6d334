"""Truth tests of the N-dimensional aero model (issue 13): tables, conventions, damping, scales.

References nobody here wrote: scipy's RegularGridInterpolator, the relative-wind direction of a
drag-only sphere, the rotation matrices built by scipy's Rotation, hand values.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA
from scipy.interpolate import RegularGridInterpolator
from scipy.spatial.transform import Rotation

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.aero_csv import VARIABLES, load_aero_csv, load_aero_nd_csv
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.reference import aero, table

VEHICLE = """
[vehicle]
reference_length_m = 2.0
reference_radius_m = 0.1
moment_reference_point_m = [0.0, 0.0, 0.0]
{extra}
[[body]]
mass_kg = 4.0
com_m = [0.0, 0.0, 0.0]
inertia_kgm2 = [0.02, 1.0, 1.0]
"""


def _write_long(path: Path, columns: dict[str, np.ndarray], values: dict[str, np.ndarray], rng=None):
    """A long-format CSV: one row per grid point (rows shuffled when rng is given)."""
    names = list(columns)
    grid = list(itertools.product(*[range(len(g)) for g in columns.values()]))
    rows = [[columns[n][i] for n, i in zip(names, idx)] + [values[c][idx] for c in values] for idx in grid]
    if rng is not None:
        rows = [rows[k] for k in rng.permutation(len(rows))]
    lines = ["# a test table", ",".join(names + list(values))] + [",".join(repr(float(x)) for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _lookup(tab, x):
    """Interpolate every component of an NdTable at x (N, D) with the evaluator's primitives."""
    lo, hi, w, clamped = [], [], [], []
    for d, g in enumerate(tab.grids):
        i, i1, wd, c = table.bracket(g, g.size, x[:, d])
        lo.append(i), hi.append(i1), w.append(wd), clamped.append(c)
    out = table.interp_nd(tab.values, np.stack(lo, -1), np.stack(hi, -1), np.stack(w, -1), comp=1)
    return out, np.stack(clamped, -1)


# --------------------------------------------------------------------------- N-D tables
def test_nd_table_vs_regular_grid_interpolator(tmp_path, rng):
    cols = {
        "mach": np.array([0.0, 0.5, 0.9, 1.2, 2.0, 4.0]),
        "alpha_deg": np.array([-20.0, -5.0, 0.0, 3.0, 10.0]),
        "beta_deg": np.array([-8.0, 0.0, 8.0]),
        "altitude_m": np.array([0.0, 5000.0, 20000.0, 50000.0]),
    }
    shape = tuple(len(g) for g in cols.values())
    vals = {"cz": rng.normal(size=shape), "cm": rng.normal(size=shape)}
    tab = load_aero_nd_csv(_write_long(tmp_path / "t.csv", cols, vals, rng), "body")
    assert tab.variables == ("mach", "alpha", "beta", "altitude")
    grids = [np.deg2rad(g) if n.endswith("_deg") else g for n, g in cols.items()]
    for g, h in zip(tab.grids, grids):
        np.testing.assert_array_equal(g, h)
    lo = np.array([g[0] for g in grids])
    hi = np.array([g[-1] for g in grids])
    inside = lo + (hi - lo) * rng.uniform(size=(2000, 4))
    edges = np.array(list(itertools.product(*[[g[0], g[-1], g[1]] for g in grids])))
    span = hi - lo
    outside = lo + span * rng.uniform(-0.5, 1.5, size=(2000, 4))
    x = np.concatenate([inside, edges, outside])
    got, clamped = _lookup(tab, x)
    for j, c in enumerate(("cz", "cm")):
        want = RegularGridInterpolator(grids, vals[c])(np.clip(x, lo, hi))
        np.testing.assert_allclose(got[:, j], want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(clamped, (x < lo) | (x > hi))  # per axis, exactly where outside
    assert clamped[: len(inside) + len(edges)].sum() == 0 and clamped.any(axis=0).all()


def test_nd_table_grid_points_exact_and_row_order_free(tmp_path, rng):
    cols = {"mach": np.array([0.3, 1.0, 3.0]), "alpha_tot_deg": np.array([0.0, 5.0, 90.0, 180.0])}
    vals = {"ca": rng.normal(size=(3, 4)), "cn": rng.normal(size=(3, 4))}
    a = load_aero_nd_csv(_write_long(tmp_path / "a.csv", cols, vals), "missile")
    b = load_aero_nd_csv(_write_long(tmp_path / "b.csv", cols, vals, rng), "missile")
    np.testing.assert_array_equal(a.values, b.values)
    pts = np.array(list(itertools.product(a.grids[0], a.grids[1])))
    got, clamped = _lookup(a, pts)
    np.testing.assert_array_equal(got.reshape(3, 4, 2), a.values)
    assert not clamped.any()
    assert a.slots == (0, 2) and a.coefficients == ("ca", "cn")


def _bad(tmp_path, text, convention="body"):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        load_aero_nd_csv(p, convention)
    return e.value


@pytest.mark.parametrize(
    "text, row, column, found",
    [
        ("mach,alpha_deg,cz\n0,0,1\n0,5,1\n1,0,1\n", None, None, "mach=1.0, alpha_deg=5.0"),  # missing point
        ("mach,alpha_deg,cz\n0,0,1\n0,5,1\n0,0,2\n", 4, "mach", None),  # duplicate point
        ("mach,alpha_deg,cz,cw\n0,0,1,1\n", 1, "cw", None),  # unknown column
        ("mach,alpha_deg,cz\n0,0,\n", 2, "cz", None),  # empty cell
        ("mach,alpha_deg,cz\n0,0,x\n", 2, "cz", "x"),  # text
        ("mach,alpha_deg,cz\n0,0,inf\n", 2, "cz", "inf"),
        ("mach,alpha_deg,cz\n0,190,1\n", 2, "alpha_deg", 190.0),  # out of range
        ("mach,beta_deg,cy\n-1,0,1\n", 2, "mach", -1.0),
        ("cz,cm\n1,1\n", None, "(header)", None),  # no axis column
        ("mach,alpha_deg\n0,0\n", None, "(header)", None),  # no coefficient
    ],
)
def test_nd_table_errors_name_file_row_column(tmp_path, text, row, column, found):
    err = _bad(tmp_path, text)
    assert err.file is not None and err.file.endswith("bad.csv")
    assert err.row == row and err.column == column
    if found is not None:
        assert err.found == found


def test_nd_table_columns_follow_the_convention(tmp_path):
    err = _bad(tmp_path, "mach,cd\n0,1\n", "body")  # cd is a wind-axis name
    assert err.column == "cd"
    p = tmp_path / "w.csv"
    p.write_text("mach,cd,clift\n0,1,2\n")
    assert load_aero_nd_csv(p, "wind").slots == (0, 2)


# --------------------------------------------------------------------------- conventions
def _flows(rng, n=2000):
    d = rng.normal(size=(n, 3))
    axes = np.array([p for p in itertools.product([-1.0, 0.0, 1.0], repeat=3) if any(p)])  # the 26 axis/diagonal flows
    d = np.concatenate([d, axes, [[1.0, 1e-9, 0.0], [-1.0, 0.0, 1e-12]]])
    return d * (10.0 ** rng.uniform(-1, 3, (len(d), 1)))


def _model_loads(contribs, v_rel, w_air=None, r_cm=None, a=340.0, rho=1.2, h=0.0, cx=1.0, cn=1.0):
    m = aero.build_model(contribs)
    spec = aero.resolve(m.spec, tuple(m.constants))
    n = len(v_rel)
    consts = np.fromiter(m.constants.values(), float)
    return aero.model_loads(
        spec, m.axes_tab, m.values, consts, v_rel, np.zeros((n, 3)) if w_air is None else w_air,
        np.full(n, a), np.full(n, rho), np.full(n, h), np.zeros((n, 3)) if r_cm is None else r_cm,
        np.full(n, cx), np.full(n, cn), np.ones(n, dtype=np.int64),
    )  # fmt: skip


def _vehicle(tmp_path, extra, tables):
    for name, text in tables.items():
        (tmp_path / name).write_text(text)
    p = tmp_path / "v.toml"
    p.write_text(VEHICLE.format(extra=extra))
    return load_vehicle(p)


CD = 0.47


def _sphere_drag_check(F, v_rel, a_ref, rho=1.2):
    V = np.linalg.norm(v_rel, axis=1)
    want = -(0.5 * rho * V * V * a_ref * CD)[:, None] * v_rel / np.where(V > 0, V, 1.0)[:, None]
    scale = np.maximum(np.abs(want).max(axis=1), 1e-300)[:, None]
    assert np.all(np.abs(F - want) <= 1e-12 * scale)


def test_sphere_wind_axes_every_direction(tmp_path, rng):
    v = _vehicle(
        tmp_path, '[[aero]]\nname = "sphere"\naxes = "wind"\ntable = "s.csv"\n', {"s.csv": f"mach,cd\n0,{CD}\n6,{CD}\n"}
    )
    v_rel = _flows(rng)
    F, M, mask = _model_loads(v.aero_contributions, v_rel)
    _sphere_drag_check(F, v_rel, v.a_ref_m2)
    assert np.all(M == 0.0) or np.abs(M).max() < 1e-12 * np.abs(F).max()
    np.testing.assert_array_equal(mask, np.where(np.linalg.norm(v_rel, axis=1) / 340.0 > 6.0, 1, 0))  # Mach only


def test_sphere_missile_axes_every_roll_angle(tmp_path, rng):
    """C_A = C_D cos(alpha_tot), C_N = C_D sin(alpha_tot) on an alpha_tot grid; any phi_a."""
    t = np.arange(0.0, 181.0, 5.0)
    rows = "\n".join(
        f"{m},{d},{float(CD * np.cos(np.radians(d)))!r},{float(CD * np.sin(np.radians(d)))!r}"
        for m in (0, 6)
        for d in t
    )
    v = _vehicle(
        tmp_path,
        '[[aero]]\nname = "sphere"\naxes = "missile"\ntable = "s.csv"\n',
        {"s.csv": "mach,alpha_tot_deg,ca,cn\n" + rows + "\n"},
    )
    at = np.radians(rng.choice(t, 3000))
    phi = rng.uniform(-np.pi, np.pi, 3000)
    V = 10.0 ** rng.uniform(0, 3, 3000)
    v_rel = V[:, None] * np.stack([np.cos(at), np.sin(at) * np.sin(phi), np.sin(at) * np.cos(phi)], axis=1)
    F, _, _ = _model_loads(v.aero_contributions, v_rel)
    _sphere_drag_check(F, v_rel, v.a_ref_m2)


def test_sphere_body_axes_nd_table_on_its_grid(tmp_path):
    """Body-axis cx, cy, cz over (alpha, beta): exact at every grid direction."""
    al, be = np.arange(-180.0, 181.0, 10.0), np.arange(-90.0, 91.0, 10.0)
    lines = []
    for a_, b_ in itertools.product(al, be):
        a, b = np.radians(a_), np.radians(b_)
        d = (np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b))
        lines.append(f"0,{a_},{b_}," + ",".join(repr(float(CD * x)) for x in d))
    v = _vehicle(
        tmp_path,
        '[[aero]]\nname = "sphere"\ntable = "s.csv"\n',
        {"s.csv": "mach,alpha_deg,beta_deg,cx,cy,cz\n" + "\n".join(lines) + "\n"},
    )
    A, B = np.meshgrid(np.radians(al), np.radians(be[1:-1]))  # beta = +-90: alpha is undefined there
    A, B = A.ravel(), B.ravel()
    v_rel = 50.0 * np.stack([np.cos(A) * np.cos(B), np.sin(B), np.sin(A) * np.cos(B)], axis=1)
    F, _, _ = _model_loads(v.aero_contributions, v_rel)
    _sphere_drag_check(F, v_rel, v.a_ref_m2)


def test_one_angle_sparse_table_cannot_describe_a_sphere():
    """The issue's finding, kept as a regression fact: Table 5.5 form, cy(beta), cz(alpha)."""
    tab = load_aero_csv(Path(__file__).parent / "data" / "aero_sparse.csv")
    V, al, be, at = aero.aero_angles(np.array([[0.0, 10.0, 10.0]]))
    assert np.isclose(al[0], np.pi / 2) and np.isclose(be[0], np.pi / 4)  # cz sees 90 deg, cy 45 deg
    assert tab.defined.any()


def test_wind_and_missile_transforms_are_rotations(rng):
    n = 500
    v_rel = rng.normal(size=(n, 3))
    V, al, be, at = aero.aero_angles(v_rel)
    phi = aero.roll_angle(v_rel)
    for axes in ("wind", "missile"):
        cols = []
        for k in range(3):
            C = np.zeros((n, 6))
            C[:, k] = 1.0
            C[:, 3 + k] = 1.0
            cols.append(aero.body_coefficients(C, axes, al, be, phi))
        R = np.stack([c[:, 0:3] for c in cols], axis=-1)  # (n, 3, 3): columns are the axes
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
        if axes == "wind":
            np.testing.assert_allclose(R[:, :, 0], v_rel / V[:, None], atol=1e-14)  # x_w along the flow
            # body = R_y(-alpha) R_z(beta) applied to the wind axes (scipy's rotations)
            want = (
                Rotation.from_euler("y", -al[:, None]).as_matrix() @ Rotation.from_euler("z", be[:, None]).as_matrix()
            )
            np.testing.assert_allclose(R, want, atol=1e-13)
            M = np.stack([c[:, 3:6] for c in cols], axis=-1)
            np.testing.assert_array_equal(M, np.broadcast_to(np.eye(3), M.shape))  # moments: body axes
        else:
            np.testing.assert_allclose(R[:, 0, 0], 1.0)
            cross = v_rel[:, 1:] / np.linalg.norm(v_rel[:, 1:], axis=1)[:, None]
            np.testing.assert_allclose(R[:, 1:, 2], cross, atol=1e-14)  # z' along the crossflow


def test_roll_angle_hand_values():
    v = np.array([[1, 0, 1], [1, 1, 0], [1, 0, -1], [1, -1, 0], [1, 0, 0], [0, 0, 0], [3, 1, 1]], dtype=float)
    np.testing.assert_allclose(aero.roll_angle(v), [0, np.pi / 2, np.pi, -np.pi / 2, 0, 0, np.pi / 4], atol=1e-15)


# --------------------------------------------------------------------------- damping, scales
def test_rate_damping_hand_values():
    D = np.array([[-0.5, -20.0, -21.0], [1.0, 1.0, 1.0]])
    w = np.array([[0.2, 0.1, -0.3], [1.0, 1.0, 1.0]])
    got = aero.rate_damping(D, w, np.array([100.0, 0.0]), 2.0)
    np.testing.assert_allclose(got[0], [-0.5 * 0.2 * 0.01, -20 * 0.1 * 0.01, -21 * -0.3 * 0.01], rtol=1e-15)
    np.testing.assert_array_equal(got[1], 0.0)  # V = 0: no damping, no NaN


def test_damping_moment_and_scale_constants(tmp_path):
    extra = """
[[aero]]
name = "damp"
table = "d.csv"
reference_length_m = 3.0
reference_area_m2 = 0.5
scale = 2.0
coefficient_scale = { cmq = 0.5 }
mach_bands = [0.8, 1.2]
band_scale = { cmq = [1.0, 3.0, 1.5], clp = [1.0, 1.0, 4.0] }
"""
    v = _vehicle(tmp_path, extra, {"d.csv": "mach,clp,cmq,cnr\n0,-1,-10,-12\n5,-1,-10,-12\n"})
    w = np.array([[0.1, 0.2, 0.3]] * 3)
    v_rel = np.array([[100.0, 0.0, 0.0], [300.0, 0.0, 0.0], [600.0, 0.0, 0.0]])  # Mach 0.29, 0.88, 1.76
    _, M, _ = _model_loads(v.aero_contributions, v_rel, w)
    q = 0.5 * 1.2 * v_rel[:, 0] ** 2
    k = 3.0 / (2 * v_rel[:, 0])
    band_q = np.array([1.0, 3.0, 1.5])
    band_p = np.array([1.0, 1.0, 4.0])
    want = (
        np.stack([2.0 * band_p * -1 * 0.1 * k, 2.0 * 0.5 * band_q * -10 * 0.2 * k, 2.0 * -12 * 0.3 * k], axis=1)
        * (q * 0.5 * 3.0)[:, None]
    )
    np.testing.assert_allclose(M, want, rtol=1e-14)
    # every factor is a named runtime constant of the System
    setup = api.make_setup(tmp_path / "v.toml", n_members=1, duration=0.1)
    consts = S.runtime_constants(S.build_system(setup))
    for name, value in {
        "aero.damp.scale": 2.0,
        "aero.damp.scale_cmq": 0.5,
        "aero.damp.scale_clp": 1.0,
        "aero.damp.mach_edge0": 0.8,
        "aero.damp.mach_edge1": 1.2,
        "aero.damp.band1_cmq": 3.0,
        "aero.damp.band2_clp": 4.0,
        "aero.damp.band0_cnr": 1.0,
        "aero.damp.a_ref": 0.5,
        "aero.damp.l_ref": 3.0,
    }.items():
        assert consts[name] == value, name


def test_fin_contribution_moment_transfer_and_local_flow_damping(tmp_path):
    """A fin (normal force slope k at its own point, local flow) aft of the centre of mass: the
    restoring moment is q A k alpha (x_f - x_cm) (< 0) and its pitch damping -q A k (x_f - x_cm)^2 q / V
    (small angles), about any centre of mass."""
    k = 4.0
    t = np.arange(0.0, 31.0, 1.0)
    rows = "\n".join(f"{m},{d},{float(k * np.radians(d))!r}" for m in (0, 3) for d in t)
    extra = (
        '[[aero]]\nname = "fins"\naxes = "missile"\ntable = "f.csv"\n'
        "moment_reference_point_m = [-1.5, 0.0, 0.0]\nlocal_flow = true\n"
    )
    v = _vehicle(tmp_path, extra, {"f.csv": "mach,alpha_tot_deg,cn\n" + rows + "\n"})
    a_ref, V = v.a_ref_m2, 200.0
    for x_cm in (0.0, 0.4):
        r_cm = np.array([[x_cm, 0.0, 0.0]] * 2)
        alpha = 1e-4
        v_rel = V * np.array([[np.cos(alpha), 0.0, np.sin(alpha)], [1.0, 0.0, 0.0]])
        w = np.array([[0.0, 0.0, 0.0], [0.0, 1e-3, 0.0]])
        _, M, _ = _model_loads(v.aero_contributions, v_rel, w, r_cm=r_cm)
        q = 0.5 * 1.2 * V * V
        arm = -1.5 - x_cm
        np.testing.assert_allclose(M[0, 1], q * a_ref * k * alpha * arm, rtol=1e-9)  # arm < 0: restoring
        np.testing.assert_allclose(M[1, 1], -q * a_ref * k * arm * arm * 1e-3 / V, rtol=1e-9)  # damping


def test_member_scales_apply_to_contributions(tmp_path, rng):
    v = _vehicle(
        tmp_path,
        '[[aero]]\nname = "s"\naxes = "wind"\ntable = "s.csv"\n',
        {"s.csv": "mach,cd,cy,clift\n0,0.5,0.1,0.3\n"},
    )
    v_rel = rng.normal(size=(20, 3)) * 50
    F1, M1, _ = _model_loads(v.aero_contributions, v_rel)
    F2, M2, _ = _model_loads(v.aero_contributions, v_rel, cx=1.3, cn=0.7)
    B1 = -F1 / (0.5 * 1.2 * np.sum(v_rel**2, 1) * v.a_ref_m2)[:, None]  # body-axis coefficients
    B2 = -F2 / (0.5 * 1.2 * np.sum(v_rel**2, 1) * v.a_ref_m2)[:, None]
    np.testing.assert_allclose(B2, B1 * [1.3, 0.7, 0.7], rtol=1e-13, atol=1e-15)


def test_clamp_mask_names_the_variable(tmp_path):
    v = _vehicle(
        tmp_path,
        '[[aero]]\nname = "s"\ntable = "s.csv"\n',
        {"s.csv": "mach,alpha_deg,cz\n0,-10,-1\n0,10,1\n2,-10,-1\n2,10,1\n"},
    )
    v_rel = np.array([[100.0, 0.0, 1.0], [100.0, 0.0, 50.0], [1000.0, 0.0, 1.0], [1000.0, 0.0, 500.0]])
    _, _, mask = _model_loads(v.aero_contributions, v_rel)
    bit = {n: 1 << VARIABLES.index(n) for n in VARIABLES}
    np.testing.assert_array_equal(mask, [0, bit["alpha"], bit["mach"], bit["mach"] | bit["alpha"]])


# --------------------------------------------------------------------------- vehicle file
@pytest.mark.parametrize(
    "extra, key",
    [
        ('[[aero]]\nname = "Bad name"\ntable = "s.csv"\n', "aero[0].name"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\naxes = "stability"\n', "aero[0].axes"),
        ('[[aero]]\nname = "a"\ntable = "none.csv"\n', "aero[0].table"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\nscale = -1\n', "aero[0].scale"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\ncoefficient_scale = { cm = 1.0 }\n', "aero[0].coefficient_scale.cm"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\nmach_bands = [1.2, 0.8]\n', "aero[0].mach_bands"),
        (
            '[[aero]]\nname = "a"\ntable = "s.csv"\nmach_bands = [1.0]\nband_scale = { cz = [1.0] }\n',
            "aero[0].band_scale.cz",
        ),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\nband_scale = { cz = [] }\n', "aero[0].band_scale.cz"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\nlocal_flow = 1\n', "aero[0].local_flow"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\nsurprise = 1\n', "aero[0].surprise"),
        ('[[aero]]\nname = "a"\ntable = "s.csv"\n[[aero]]\nname = "a"\ntable = "s.csv"\n', "aero[1].name"),
    ],
)
def test_vehicle_aero_section_errors(tmp_path, extra, key):
    with pytest.raises(InputError) as e:
        _vehicle(tmp_path, extra, {"s.csv": "mach,alpha_deg,cz\n0,0,0\n0,10,0.4\n"})
    assert e.value.column == key and e.value.file.endswith("v.toml")


def test_vehicle_without_any_aero_table_flies_only_with_aero_off(tmp_path):
    """Issue 30: a vehicle without aerodynamic data loads (flown with aero off it needs none);
    a flight with aero on is refused naming the file and the key."""
    from taichi_launch import api

    v = _vehicle(tmp_path, "", {})
    assert not v.has_aero and v.aero_path is None
    with pytest.raises(InputError) as e:
        api.make_setup(v, None, aero=True, duration=1.0, seed=[1])
    assert e.value.column == "vehicle.aero_table" and e.value.file.endswith("v.toml")
    api.make_setup(v, None, aero=False, duration=1.0, seed=[1])


# --------------------------------------------------------------------------- shipped data
def test_converted_reference_launcher_equals_the_sparse_table_in_planar_flows(rng):
    """The missile-convention table reproduces the sparse table wherever the sparse table is
    exact (pure alpha or pure beta flows), 1e-12 of the coefficient scale."""
    old = load_vehicle(DATA / "vehicles" / "reference_launcher.toml")
    new = load_vehicle(DATA / "vehicles" / "reference_launcher_nd.toml")
    body = [c for c in new.aero_contributions if c.name == "body"]
    n = 4000
    mach = rng.uniform(0.0, 10.0, n)
    ang = np.radians(rng.uniform(-89.0, 89.0, n))
    V = 340.0 * mach
    in_alpha = rng.uniform(size=n) < 0.5
    v_rel = V[:, None] * np.where(
        in_alpha[:, None],
        np.stack([np.cos(ang), 0 * ang, np.sin(ang)], 1),
        np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1),
    )
    r_cm = np.zeros((n, 3))
    F_new, M_new, _ = _model_loads(body, v_rel, r_cm=r_cm)
    _, al, be, at = aero.aero_angles(v_rel)
    C, _ = aero.coefficients(*old.aero.arrays(), V / 340.0, al, be, at)
    F_old, M_old = aero.aero_loads(C, 0.5 * 1.2 * V * V, old.a_ref_m2, old.l_ref_m, old.mrp_B, r_cm)
    sF = np.abs(F_old).max(axis=1, keepdims=True) + 1e-300
    sM = np.abs(M_old).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(F_new - F_old) <= 1e-12 * sF + 1e-9)
    assert np.all(np.abs(M_new - M_old) <= 1e-12 * sM + 1e-9)


def test_generated_tables_equal_their_generator():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, str(DATA.parent / "scripts" / "make_aero_nd.py"), "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout


def test_aero_factors_disperse_per_member(tmp_path):
    """The contributions' factors are dispersible runtime constants (issue 15's mechanism): a
    member with aero.<name>.scale = 2 gets twice the aero force of one with 1, same state."""
    from taichi_launch.core.setup import make_members
    from taichi_launch.reference import simulation as rsim

    _vehicle(
        tmp_path, '[[aero]]\nname = "s"\naxes = "wind"\ntable = "s.csv"\n', {"s.csv": f"mach,cd\n0,{CD}\n6,{CD}\n"}
    )
    assert "aero.s.scale" in S.dispersible_constants(S.build_system(api.make_setup(tmp_path / "v.toml", n_members=1)))
    members = make_members(2, constants={"aero.s.scale": np.array([1.0, 2.0])})
    setup = api.make_setup(tmp_path / "v.toml", members=members, duration=0.1, v0=(50.0, 3.0, 4.0), ground_m=0.0)
    sys = S.build_system(setup)
    st = S.initial_state(setup, sys)
    mp = rsim.mass_properties(sys, setup.members, st.m_tank)
    out = rsim.evaluate(sys, setup.members, 0.0, st.r_I, st.v_I, st.w_I, st.q, st.m_tank, st.gust_B, st.gimbal, mp)
    F = out["F_aero_B"]
    assert np.linalg.norm(F[0]) > 0
    np.testing.assert_allclose(F[1], 2.0 * F[0], rtol=1e-15)


def _centre_of_pressure(contribs, mach, x_cm, alpha_deg=0.5, a=300.0):
    """Body x [m] where the model's normal force acts at a small angle (moment / force)."""
    al = np.radians(alpha_deg)
    v_rel = mach * a * np.array([[np.cos(al), 0.0, np.sin(al)]])
    F, M, _ = _model_loads(contribs, v_rel, r_cm=np.array([[x_cm, 0.0, 0.0]]), a=a, rho=1.0)
    return x_cm - M[0, 1] / F[0, 2]


def test_sounding_rocket_is_statically_stable_and_flies_stable(tmp_path):
    """Static margin (x_cm - x_cp) / d > 2 calibres at lift-off and burnout centres of mass over
    the Mach numbers each sees (data/README.md); from a 30 m/s rail exit in the moderate wind the
    weathercock transient dies out: alpha_tot below 1.5 deg after 1 s, below 1 deg after 2 s, and
    the rocket turns into the wind (west, against a wind towards north-east)."""
    v = load_vehicle(DATA / "vehicles" / "sounding_rocket.toml")
    d = 2 * v.radius_ref_m
    for x_cm, machs in ((2.472, (0.1, 0.5, 0.9, 1.2, 2.0)), (3.329, (0.3, 1.0, 2.0, 3.0, 4.0, 5.0))):
        for mach in machs:
            margin = (x_cm - _centre_of_pressure(v.aero_contributions, mach, x_cm)) / d
            assert margin > 2.0, (x_cm, mach, margin)
    setup = api.make_setup(
        DATA / "vehicles" / "sounding_rocket.toml", DATA / "wind" / "moderate_ned.csv", n_members=1,
        duration=4.0, elevation_deg=84.0, v0=(30.0, 0.0, 0.0), turbulence="off", history_members=[0], decimation=3,
    )  # fmt: skip
    res = api.run(setup, backend="numpy")
    h = res.history
    at = np.degrees(h["alpha_tot"].to_numpy())
    assert at[0] > 8.0  # the rail-exit crosswind angle
    assert at[h["t"] >= 1.0].max() < 1.5 and at[h["t"] >= 2.0].max() < 1.0
    assert res.summary["v_east_end"].iloc[0] < -10.0  # weathercocked into the (westerly) wind
    assert res.summary["status"].iloc[0] == "ok" and res.summary["n_aero_clamp"].iloc[0] == 0


def test_campaign_fingerprint_covers_the_contribution_tables(tmp_path):
    """A campaign resumed after an N-D table changed must not mix results: the fingerprint hashes
    every contribution's table (campaign_config.data_files)."""
    from taichi_launch.batch.config import load_campaign

    _vehicle(
        tmp_path, '[[aero]]\nname = "s"\naxes = "wind"\ntable = "s.csv"\n', {"s.csv": f"mach,cd\n0,{CD}\n6,{CD}\n"}
    )
    camp = tmp_path / "c.toml"
    camp.write_text(
        '[campaign]\nname = "c"\nmembers = 2\n[vehicle]\nfile = "v.toml"\n[environment]\nwind_file = "none"\n'
    )
    before = load_campaign(camp).fingerprint()
    assert load_campaign(camp).fingerprint() == before
    (tmp_path / "s.csv").write_text("mach,cd\n0,0.5\n6,0.5\n")
    assert load_campaign(camp).fingerprint() != before


def test_model_loads_interpolates_like_regular_grid_interpolator(tmp_path, rng):
    """Through the evaluator itself: a body-axis table over (Mach, alpha, beta, altitude) gives
    F = -q A C with C from RegularGridInterpolator at the flow's own variables (1e-12)."""
    cols = {
        "mach": np.array([0.0, 0.7, 1.1, 3.0]),
        "alpha_deg": np.array([-30.0, -4.0, 0.0, 6.0, 30.0]),
        "beta_deg": np.array([-20.0, 0.0, 5.0, 20.0]),
        "altitude_m": np.array([0.0, 8000.0, 30000.0]),
    }
    shape = tuple(len(g) for g in cols.values())
    vals = {c: rng.normal(size=shape) for c in ("cx", "cy", "cz")}
    _write_long(tmp_path / "t.csv", cols, vals, rng)
    v = _vehicle(tmp_path, '[[aero]]\nname = "t"\ntable = "t.csv"\n', {})
    n = 3000
    mach, al, be = rng.uniform(0, 3, n), np.radians(rng.uniform(-30, 30, n)), np.radians(rng.uniform(-20, 20, n))
    h = rng.uniform(0, 3e4, n)
    a = 320.0
    V = mach * a
    v_rel = V[:, None] * np.stack([np.cos(al) * np.cos(be), np.sin(be), np.sin(al) * np.cos(be)], 1)
    F, _, mask = _model_loads(v.aero_contributions, v_rel, a=a, h=h)
    _, al2, be2, _ = aero.aero_angles(v_rel)
    pts = np.stack([V / a, al2, be2, h], 1)
    grids = [np.deg2rad(g) if k.endswith("_deg") else g for k, g in cols.items()]
    C = np.stack([RegularGridInterpolator(grids, vals[c])(pts) for c in ("cx", "cy", "cz")], 1)
    want = -(0.5 * 1.2 * V * V * v.a_ref_m2)[:, None] * C
    np.testing.assert_allclose(F, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert not mask.any()
