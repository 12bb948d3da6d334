"""Tracked separated stages (issue 14): the booster of the two-stage test vehicle
(tests/data/two_stage.toml) declared with ``track_after_separation = true`` flies on after its
separation as an unpowered 3-DOF point mass (reference.debris) until ground impact, each member
with its own C_D A (the dispersible ``stage1.drag_area``):

* its impact time and point against scipy ``solve_ivp`` (DOP853, rtol 1e-12) on the same
  equations (gravity with J2 + drag with C_D A and the run's atmosphere table, co-rotating air)
  from the vehicle's state at the separation (a time separation at 7 s, after every member's
  burnout, so that it falls on a history sample: since issue 27 a burnout separation is met
  inside its step, between samples) to the
  ground crossing, within what one RK4 step and the linear impact interpolation allow;
* the twins (numpy and Taichi acceleration at random states) and the whole run on both backends
  (every impact column, 1e-9 relative, the vehicle's summary unchanged by the tracking);
* the loader's one-line errors for the new keys.
"""

from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from scipy.integrate import solve_ivp
from test_parity_simulation import _close

from taichi_launch import api
from taichi_launch.analysis import export
from taichi_launch.core import setup as setup_mod
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.kernels import debris as kd
from taichi_launch.kernels.backend import Session
from taichi_launch.reference import atmosphere, frames
from taichi_launch.reference import debris as rd

HERE = Path(__file__).parent
TWO_STAGE = HERE / "data" / "two_stage.toml"
AERO = HERE.parent / "data" / "aero" / "tiny.csv"
SEP = 'separation = { at = "burnout" }'
T_SEP = 'separation = { at = "time", t_s = 7.0 }'  # on a sample of the 60 Hz history
CDA = 0.05
#: each member's C_D A [m^2] (issue 14: dispersible as vehicle.stages.<name>.drag_area_m2)
CDAS = np.array([CDA, 2.0 * CDA, 4.0 * CDA])
DURATION = 90.0


def _vehicle(tmp: Path, extra: str, name: str = "tracked") -> Path:
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', f'"{AERO}"')
    text = text.replace(SEP, T_SEP + "\n" + extra)
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


def _setup(vehicle, n=3, constants=None):
    members = setup_mod.make_members(
        n, seed=np.arange(n, dtype=np.uint64) + 7, thrust_scale=np.linspace(0.95, 1.05, n), constants=constants
    )
    return api.make_setup(
        vehicle, members=members, duration=DURATION, turbulence="milspec", history_members=np.arange(n), decimation=1
    )


@pytest.fixture(scope="module")
def runs(ti_cpu, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("debris")
    vehicle = _vehicle(tmp, f"track_after_separation = true\ndrag_area_m2 = {CDA}")
    tracked = _setup(vehicle, constants={"stage1.drag_area": CDAS})
    plain = _setup(_vehicle(tmp, "", "plain"))
    return {
        "setup": tracked,
        "numpy": api.run(tracked, backend="numpy"),
        "taichi": api.run(tracked, backend="taichi", session=Session("cpu")),
        "plain": api.run(plain, backend="numpy"),
    }


def test_impact_point_against_solve_ivp(runs):
    setup, res = runs["setup"], runs["numpy"]
    sys = S.build_system(setup)
    e, dt = sys.earth, sys.num.dt
    s = res.summary
    pad_E = S.initial_state(setup, sys).pad_E  # the pad, ECEF
    assert s["t_impact_1"].notna().all() and (s["t_impact_1"] > s["t_separation_1"] + 20.0).all()
    for i in range(setup.n):
        row = s.iloc[i]
        h = res.history[res.history["member"] == row["member"]]
        assert row["t_separation_1"] == pytest.approx(7.0, abs=1e-12)
        at = h.iloc[int(np.argmin(np.abs(h["t"].to_numpy() - 7.0)))]  # the state the stage starts from
        assert abs(at["t"] - 7.0) < 1e-9
        y0 = np.r_[at[["r_x", "r_y", "r_z"]].to_numpy(float), at[["v_x", "v_y", "v_z"]].to_numpy(float)]
        m = row["mass_tracked_1"]
        assert m == pytest.approx(60.0, abs=1e-6)  # the booster structure, its tank burnt empty

        def f(_t, y, m=m, cda=CDAS[i]):
            r, v = y[None, :3], y[None, 3:]
            alt = frames.altitude_ned(r, e.altitude_model, e.radius)[0]
            rho = atmosphere.lookup(sys.atm.rho, sys.atm.a, alt, sys.atm.dh, sys.atm.interpolate, *sys.atm.segments())[
                0
            ]
            w_x_r = np.array([[-e.omega_e * r[0, 1], e.omega_e * r[0, 0], 0.0]])
            v_rel = v - w_x_r
            rr = np.linalg.norm(r)
            x, y_, z = r[0]
            s5 = 5 * z * z / rr**2  # point mass + J2 (eq. 5.63-5.65), written out independently
            g = -e.mu * r / rr**3
            g = g + 1.5 * e.j2 * e.mu * e.radius**2 / rr**5 * np.array([[x * (s5 - 1), y_ * (s5 - 1), z * (s5 - 3)]])
            a = g - 0.5 * rho[0] * np.linalg.norm(v_rel) * v_rel * cda / m
            return np.r_[y[3:], a[0]]

        def ground(_t, y):
            return frames.altitude_ned(y[None, :3], e.altitude_model, e.radius)[0][0] - e.h_pad

        ground.terminal, ground.direction = True, -1
        sol = solve_ivp(f, (row["t_separation_1"], DURATION), y0, method="DOP853", rtol=1e-12, atol=1e-9, events=ground)
        t_hit, y_hit = sol.t_events[0][0], sol.y_events[0][0]
        speed = np.linalg.norm(y_hit[3:])
        # one RK4 step of 1/60 s: the linear interpolation of the crossing errs by at most
        # g dt^2 / 8 in height, i.e. that over the vertical speed in time and g dt^2 / 8 * |v| / |v_z|
        # in position; 10x margin
        v_z = abs(ground(0.0, y_hit + np.r_[y_hit[3:], 0, 0, 0] * 1e-3) - ground(0.0, y_hit)) / 1e-3
        tol_t = 10 * 9.81 * dt**2 / 8 / v_z
        assert abs(row["t_impact_1"] - t_hit) < tol_t, (row["t_impact_1"], t_hit, tol_t)
        theta = e.theta0 + e.omega_e * t_hit
        r_E = frames.r_theta(np.array([theta])) @ y_hit[:3]
        lat, lon, _ = frames.geodetic_from_ecef(r_E)
        tol_ang = tol_t * speed / e.radius
        assert abs(row["lat_impact_1"] - lat[0]) < tol_ang and abs(row["lon_impact_1"] - lon[0]) < 2 * tol_ang
        ang = np.arctan2(np.linalg.norm(np.cross(pad_E[i], r_E[0])), pad_E[i] @ r_E[0])
        assert abs(row["downrange_impact_1"] - e.radius * ang) < tol_t * speed
        assert row["downrange_impact_1"] > 10.0


def test_twins_agree(ti_cpu, rng):
    n = 500
    r = rng.normal(size=(n, 3))
    r = r / np.linalg.norm(r, axis=1)[:, None] * rng.uniform(6.37e6, 6.5e6, n)[:, None]
    v = rng.normal(0.0, 500.0, (n, 3))
    rho, m = rng.uniform(0.0, 1.3, n), np.where(rng.random(n) < 0.1, 0.0, rng.uniform(10.0, 1e4, n))
    args = (0.3, 3.986004418e14, 1.08263e-3, 6.378137e6, 7.292115e-5)
    out = np.zeros((n, 3))
    frac = np.zeros(n)
    h0, h1 = rng.uniform(0.0, 50.0, n), -rng.uniform(0.01, 50.0, n)

    @ti.kernel
    def probe(
        r: ti.types.ndarray(dtype=ti.f64, ndim=2),
        v: ti.types.ndarray(dtype=ti.f64, ndim=2),
        rho: ti.types.ndarray(dtype=ti.f64, ndim=1),
        m: ti.types.ndarray(dtype=ti.f64, ndim=1),
        h0: ti.types.ndarray(dtype=ti.f64, ndim=1),
        h1: ti.types.ndarray(dtype=ti.f64, ndim=1),
        out: ti.types.ndarray(dtype=ti.f64, ndim=2),
        frac: ti.types.ndarray(dtype=ti.f64, ndim=1),
    ):
        for i in range(r.shape[0]):
            a = kd.acceleration(
                ti.math.vec3(r[i, 0], r[i, 1], r[i, 2]), ti.math.vec3(v[i, 0], v[i, 1], v[i, 2]), rho[i], m[i],
                args[0], args[1], args[2], args[3], args[4],
            )  # fmt: skip
            for c in ti.static(range(3)):
                out[i, c] = a[c]
            frac[i] = kd.impact_fraction(h0[i], h1[i])

    probe(r, v, rho, m, h0, h1, out, frac)
    want = rd.acceleration(r, v, rho, m, *args)
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(frac, rd.impact_fraction(h0, h1), rtol=1e-15)
    assert ((frac >= 0) & (frac <= 1)).all()
    drag = want - rd.acceleration(r, v, rho, np.zeros(n), *args)  # m = 0: gravity only
    assert (np.linalg.norm(drag, axis=1)[m > 0] > 0).all()


def test_backends_agree_and_the_vehicle_is_unchanged(runs):
    ref, ker, plain = runs["numpy"], runs["taichi"], runs["plain"]
    cols = [c for c in ref.summary.columns if c.endswith("_1") and ("impact" in c or "tracked" in c)]
    assert sorted(cols) == sorted(
        ["t_impact_1", "lat_impact_1", "lon_impact_1", "downrange_impact_1", "mass_tracked_1"]
    )
    for col in ref.summary.select_dtypes("number").columns:
        ok = _close(ker.summary[col], ref.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref.summary[col][~ok].head())
    for col in ref.history.select_dtypes("number").columns:
        assert _close(ker.history[col], ref.history[col]).all(), col
    # the tracking does not touch the vehicle: every other column as without it, bit for bit
    for col in plain.summary.columns:
        np.testing.assert_array_equal(ref.summary[col].to_numpy(), plain.summary[col].to_numpy(), err_msg=col)
    assert export.column_unit("downrange_impact_1") == "m" and export.column_unit("lat_impact_1") == "rad"
    assert export.column_unit("t_impact_1") == "s" and export.column_unit("mass_tracked_1") == "kg"


@pytest.mark.parametrize(
    "extra, key",
    [
        ("track_after_separation = 1", "stage[0].track_after_separation"),
        ("track_after_separation = true", "stage[0].drag_area_m2"),
        ("track_after_separation = true\ndrag_area_m2 = -1.0", "stage[0].drag_area_m2"),
        ("drag_area_m2 = 0.1", "stage[0].drag_area_m2"),
    ],
)
def test_bad_tracking_keys_are_one_line_errors(tmp_path, extra, key):
    p = _vehicle(tmp_path, extra, "bad")
    with pytest.raises(InputError) as err:
        load_vehicle(p)
    msg = str(err.value)
    assert "\n" not in msg and str(p) in msg and key in msg, msg


def test_tracking_on_the_last_stage_is_an_error(tmp_path):
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', f'"{AERO}"')
    text = text.replace("ignition_delay_s = 0.7", "ignition_delay_s = 0.7\ntrack_after_separation = true")
    p = tmp_path / "last.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=r"stage\[1\]\.track_after_separation"):
        load_vehicle(p)
