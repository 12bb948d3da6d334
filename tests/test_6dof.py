"""The general 6-DOF core (issue 9) against independent references written here.

* torque-free asymmetric tumbling body vs ``scipy.integrate.solve_ivp`` (rtol 1e-12) of Euler's
  equations and quaternion kinematics: rates and attitude, conservation of H and E, fourth order
  of the default attitude scheme (and first order of the thesis's held-attitude schemes);
* a body under gravity alone vs ``solve_ivp`` of the point-mass + J2 equations;
* a vacuum projectile on a non-rotating spherical Earth vs the Kepler ellipse;
* the eastward deflection of a dropped body on a rotating Earth vs the textbook Coriolis formula
  ``x_E = (1/3) Omega g t^3 cos(lat)`` (e.g. Taylor, Classical Mechanics, §9.9);
* initial states and end-state columns.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from taichi_launch import api
from taichi_launch.constants import J2, MU_E, OMEGA_E, R_EQ

HERE = Path(__file__).parent
BRICK = HERE / "data" / "brick.toml"
I_BRICK = np.array([3.0, 9.9, 11.4])
W0_DEG = np.array([10.0, 20.0, -15.0])  # tens of deg/s about all three axes


def _quat_mul(p, q):
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _euler_ref(q0, w0_B, t_end):
    """solve_ivp of I dw/dt = -w x I w (body) and dq/dt = 1/2 q (x) [0, w_B] (body -> inertial)."""

    def f(_, y):
        w, q = y[:3], y[3:]
        dw = -np.cross(w, I_BRICK * w) / I_BRICK
        dq = 0.5 * _quat_mul(q, np.concatenate([[0.0], w]))
        return np.concatenate([dw, dq])

    sol = solve_ivp(
        f, (0.0, t_end), np.concatenate([w0_B, q0]), method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True
    )
    return sol


def _tumble(dt, duration=30.0, scheme="rk4"):
    setup = api.make_setup(
        BRICK,
        None,
        n_members=1,
        duration=duration,
        dt=dt,
        decimation=1,
        turbulence="off",
        aero=False,
        omega_e=0.0,
        j2=0.0,
        h_m=300e3,
        ground_m=0.0,
        w0_deg_s=W0_DEG,
        w0_frame="body",
        earth_relative=False,
        roll_deg=10.0,
        attitude_scheme=scheme,
        history_members=[0],
    )
    return api.run(setup, backend="numpy")


def _body_rates_and_q(hist):
    q = hist[["q_w", "q_x", "q_y", "q_z"]].to_numpy()
    w_I = hist[["w_x", "w_y", "w_z"]].to_numpy()
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # body -> inertial
    return np.einsum("nji,nj->ni", R, w_I), q


def _errors(res):
    h = res.history
    w_B, q = _body_rates_and_q(h)
    t = h["t"].to_numpy()
    ref = _euler_ref(q[0], np.radians(W0_DEG), t[-1]).sol(t)
    w_err = np.max(np.abs(w_B - ref[:3].T))
    q_ref = ref[3:].T / np.linalg.norm(ref[3:].T, axis=1, keepdims=True)
    dots = np.abs(np.sum(q * q_ref, axis=1))
    att_err = np.max(2.0 * np.arccos(np.minimum(dots, 1.0)))
    return w_B, q, w_err, att_err


@pytest.fixture(scope="module")
def tumble_60():
    return _tumble(1.0 / 60.0)


def test_tumbling_body_matches_solve_ivp(tumble_60):
    h = tumble_60.history
    assert h["t"].iloc[-1] == pytest.approx(30.0)  # the history includes t = duration
    _, _, w_err, att_err = _errors(tumble_60)
    assert w_err < 1e-6, w_err
    assert att_err < 1e-6, att_err


def test_tumbling_body_conserves_momentum_and_energy(tumble_60):
    w_B, q, _, _ = _errors(tumble_60)
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    H_I = np.einsum("nij,nj->ni", R, I_BRICK * w_B)
    E = 0.5 * np.sum(I_BRICK * w_B * w_B, axis=1)
    assert np.max(np.linalg.norm(H_I - H_I[0], axis=1)) / np.linalg.norm(H_I[0]) < 1e-9
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-9


@pytest.mark.slow
def test_attitude_scheme_orders():
    """rk4: error ratio 14-18 when dt is halved from 1/30 s to 1/60 s over 10 s (measured
    15.99; from 1/60 to 1/120 s it was 15.6, the same order at twice the steps); the thesis's
    held-attitude schemes: about 2 (measured 2.004 and 2.001)."""
    e1 = _errors(_tumble(1.0 / 30.0, duration=10.0))[2]
    e2 = _errors(_tumble(1.0 / 60.0, duration=10.0))[2]
    assert 14.0 <= e1 / e2 <= 18.0, e1 / e2
    for scheme in ("improved", "previous"):
        a = _errors(_tumble(1.0 / 30.0, duration=5.0, scheme=scheme))[2]
        b = _errors(_tumble(1.0 / 60.0, duration=5.0, scheme=scheme))[2]
        assert 1.6 <= a / b <= 2.4, (scheme, a / b)
        assert a > 1e3 * e1  # first order: orders of magnitude worse than rk4


def _free_flight(r0, v0, duration, dt, j2, omega_e=0.0, frame="eci"):
    setup = api.make_setup(
        BRICK,
        None,
        n_members=1,
        duration=duration,
        dt=dt,
        decimation=1,
        turbulence="off",
        aero=False,
        omega_e=omega_e,
        j2=j2,
        r0_m=r0,
        r0_frame=frame,
        v0=v0,
        v0_frame=frame,
        earth_relative=False,
        history_members=[0],
    )
    return api.run(setup, backend="numpy").history


@pytest.mark.slow
def test_gravity_alone_vs_two_body_j2_propagation():
    r0 = np.array([R_EQ + 400e3, 0.0, 0.0])
    inc = np.radians(51.6)
    v0 = 7668.0 * np.array([0.0, np.cos(inc), np.sin(inc)])
    h = _free_flight(r0, v0, duration=1200.0, dt=1.0, j2=J2)

    def f(_, y):
        r, v = y[:3], y[3:]
        rn = np.linalg.norm(r)
        z2 = (r[2] / rn) ** 2
        k = 1.5 * J2 * MU_E * R_EQ**2 / rn**5
        a = -MU_E * r / rn**3 + k * np.array([r[0] * (5 * z2 - 1), r[1] * (5 * z2 - 1), r[2] * (5 * z2 - 3)])
        return np.concatenate([v, a])

    t = h["t"].to_numpy()
    ref = solve_ivp(f, (0, t[-1]), np.concatenate([r0, v0]), method="DOP853", rtol=1e-12, atol=1e-9, t_eval=t).y.T
    err = np.linalg.norm(h[["r_x", "r_y", "r_z"]].to_numpy() - ref[:, :3], axis=1)
    assert t[-1] == pytest.approx(1200.0)
    assert err.max() < 1e-3, err.max()


def _kepler_position(r0, v0, t, mu):
    """Position on the Kepler ellipse after time t (elements from r0, v0; Kepler's equation)."""
    r0n, v0n = np.linalg.norm(r0), np.linalg.norm(v0)
    a = 1.0 / (2.0 / r0n - v0n**2 / mu)
    hvec = np.cross(r0, v0)
    evec = np.cross(v0, hvec) / mu - r0 / r0n
    e = np.linalg.norm(evec)
    p_hat = evec / e
    q_hat = np.cross(hvec / np.linalg.norm(hvec), p_hat)
    nu0 = np.arctan2(np.dot(r0, q_hat), np.dot(r0, p_hat))
    E0 = 2.0 * np.arctan(np.sqrt((1 - e) / (1 + e)) * np.tan(nu0 / 2))
    n = np.sqrt(mu / a**3)
    M = E0 - e * np.sin(E0) + n * t
    E = M.copy()
    for _ in range(50):  # Newton on Kepler's equation
        E = E - (E - e * np.sin(E) - M) / (1 - e * np.cos(E))
    x = a * (np.cos(E) - e)
    y = a * np.sqrt(1 - e * e) * np.sin(E)
    return x[:, None] * p_hat + y[:, None] * q_hat


@pytest.mark.slow
def test_vacuum_projectile_follows_the_kepler_ellipse():
    lat = np.radians(20.0)
    up = np.array([np.cos(lat), 0.0, np.sin(lat)])
    r0 = (R_EQ + 10.0) * up
    east = np.array([0.0, 1.0, 0.0])
    v0 = 3000.0 * (np.cos(np.radians(45.0)) * east + np.sin(np.radians(45.0)) * up)
    h = _free_flight(r0, v0, duration=300.0, dt=0.2, j2=0.0)  # error 1.8e-8 m (2.1e-8 at dt 0.1): rounding
    t = h["t"].to_numpy()
    ref = _kepler_position(r0, v0, t, MU_E)
    err = np.linalg.norm(h[["r_x", "r_y", "r_z"]].to_numpy() - ref, axis=1)
    assert h["altitude"].max() > 100e3  # a real ballistic arc
    assert err.max() < 1e-6, err.max()


def test_eastward_deflection_of_a_dropped_body():
    """Dropped at rest (Earth-relative) from 500 m at the equator: x_E = Omega g t^3 cos(lat) / 3."""
    setup = api.make_setup(
        BRICK,
        None,
        n_members=1,
        duration=8.0,
        dt=1.0 / 60.0,
        decimation=1,
        turbulence="off",
        aero=False,
        j2=0.0,
        lat_deg=0.0,
        lon_deg=0.0,
        h_m=500.0,
        ground_m=0.0,
        history_members=[0],
    )
    h = api.run(setup, backend="numpy").history
    th = h["theta_era"].to_numpy()
    r_I = h[["r_x", "r_y", "r_z"]].to_numpy()
    c, s = np.cos(th), np.sin(th)
    r_E = np.stack([c * r_I[:, 0] + s * r_I[:, 1], -s * r_I[:, 0] + c * r_I[:, 1], r_I[:, 2]], axis=1)
    east0 = np.cross([0.0, 0.0, 1.0], r_E[0])
    east0 /= np.linalg.norm(east0)
    x_e = (r_E - r_E[0]) @ east0
    t = h["t"].to_numpy()
    r0 = np.linalg.norm(r_E[0])
    g = MU_E / r0**2 - OMEGA_E**2 * r0  # effective gravity at the equator
    expected = OMEGA_E * g * t**3 / 3.0
    assert x_e[-1] > 0.1  # eastward, about 0.12 m after 8 s
    np.testing.assert_allclose(x_e[30:], expected[30:], rtol=1e-4)


def test_unpowered_body_and_full_end_state():
    """A vehicle without tank and thruster flies; the summary holds the end state with units."""
    from taichi_launch.results import FINAL_UNITS

    res = _tumble(1.0 / 60.0, duration=2.0)
    s = res.summary.iloc[0]
    assert s["status"] == "ok" and s["mass_end"] == pytest.approx(100.0)
    for col in (
        "lat_end",
        "lon_end",
        "h_geodetic_end",
        "v_north_end",
        "yaw_end",
        "pitch_end",
        "roll_end",
        "p_end",
        "q_end",
        "r_end",
    ):
        assert col in res.summary and col in FINAL_UNITS
    w_B, _ = _body_rates_and_q(res.history.iloc[[-1]])
    np.testing.assert_allclose([s["p_end"], s["q_end"], s["r_end"]], w_B[0], rtol=1e-12)


def test_initial_attitude_rates_and_velocity_frames():
    """Given yaw/pitch/roll and body rates come back from the state at t = 0 (scipy Rotation)."""
    setup = api.make_setup(
        n_members=2,
        duration=1.0 / 60.0,
        turbulence="off",
        yaw_deg=[30.0, -60.0],
        elevation_deg=80.0,
        roll_deg=[15.0, -40.0],
        w0_deg_s=[[1.0, 2.0, 3.0]] * 2,
        w0_frame="body",
        v0=[0.0, 10.0, 0.0],
        v0_frame="ned",
        history_members=[0, 1],
    )
    from taichi_launch.core import finalize, system

    sys = system.build_system(setup)
    st = system.initial_state(setup, sys)
    cols = finalize.end_state_columns(sys, st, setup.members)  # t_end = 0: the start
    idx = {c: i for i, c in enumerate(system.FINAL_COLUMNS)}
    np.testing.assert_allclose(np.degrees(cols[:, idx["yaw_end"]]), [30.0, -60.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(cols[:, idx["pitch_end"]]), [80.0, 80.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(cols[:, idx["roll_end"]]), [15.0, -40.0], atol=1e-9)
    # given rates are Earth-relative: inertial body rates = w0 + R^T (Omega_E z)
    R = Rotation.from_quat(st.q[:, [1, 2, 3, 0]]).as_matrix()
    earth_B = np.einsum("nji,j->ni", R, [0.0, 0.0, OMEGA_E])
    np.testing.assert_allclose(
        cols[:, idx["p_end"] : idx["r_end"] + 1] - earth_B, np.radians([[1.0, 2.0, 3.0]] * 2), atol=1e-15
    )
    np.testing.assert_allclose(cols[:, idx["v_east_end"]], 10.0, atol=1e-9)
    ref = Rotation.from_euler("ZYX", [30.0, 80.0, 15.0], degrees=True).as_matrix()
    from taichi_launch.reference.airflow import _body_to_ned

    np.testing.assert_allclose(_body_to_ned(*np.radians([30.0, 80.0, 15.0])), ref, atol=1e-15)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q0=[1.0, 0.1, 0.0, 0.0]), "unit quaternion"),
        (dict(earth_radius_m=-1.0), "earth.radius"),
        (dict(mu=0.0), "earth.mu"),
        (dict(r0_m=[7e6, 0.0, 0.0]), "r0_frame"),
        (dict(w0_frame="ned"), "w0_frame"),
        (dict(w0_deg_s=[1.0, 0.0, 0.0]), "rates without a frame"),
    ],
)
def test_bad_initial_state_or_earth_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        api.make_setup(n_members=1, duration=1.0, **kwargs)
