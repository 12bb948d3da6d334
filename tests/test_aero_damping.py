"""Rate damping in the coupled simulation (issue 13): the short-period mode of a body with only
C_m_alpha and C_mq in a uniform stream, against its closed form and against solve_ivp of the same
equations written here; and the rates seen by the model are relative to the (Earth-fixed) air.

The body flies level at 10 km, 100 m/s, with no thrust, gravity mu = 1 m^3/s^2 (3e-14 m/s^2),
no wind and no Earth rotation, nose up by alpha_0. With no force the velocity stays fixed, so
alpha = theta (the pitch above the velocity) and

    I theta'' = q_dyn A l [C_m_alpha theta + C_mq (l / 2V) theta'],

omega_n^2 = -q A l C_m_alpha / I, zeta = -q A l^2 C_mq / (4 V I omega_n).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import curve_fit

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.reference import simulation as rsim

CM_ALPHA = -2.0  # 1/rad
CM_Q = -15.0  # 1/rad, per q l / (2V)
I_YY = 2.0  # kg m^2
L_REF, R_REF = 1.0, 0.1
V0, H0, ALPHA0 = 100.0, 10_000.0, np.radians(2.0)

VEHICLE = f"""
[vehicle]
reference_length_m = {L_REF}
reference_radius_m = {R_REF}
moment_reference_point_m = [0.0, 0.0, 0.0]

[[aero]]
name = "pitch"
table = "pitch.csv"

[[body]]
mass_kg = 10.0
com_m = [0.0, 0.0, 0.0]
inertia_kgm2 = [0.5, {I_YY}, {I_YY}]
"""


def _files(tmp_path, cm_q=CM_Q):
    # cm linear in alpha (exact under linear interpolation), C_mq = C_nr constant
    a = np.array([-30.0, 30.0])
    rows = "\n".join(f"{x},{float(CM_ALPHA * np.radians(x))!r},{cm_q},{cm_q}" for x in a)
    (tmp_path / "pitch.csv").write_text("alpha_deg,cm,cmq,cnr\n" + rows + "\n")
    (tmp_path / "v.toml").write_text(VEHICLE)
    (tmp_path / "calm.csv").write_text("# frame: NED\naltitude_m,north_mps,east_mps,down_mps\n0,0,0,0\n")
    return tmp_path / "v.toml", tmp_path / "calm.csv"


def _run(tmp_path, duration=4.0):
    vehicle, wind = _files(tmp_path)
    setup = api.make_setup(
        vehicle, wind, n_members=1, duration=duration, decimation=1, turbulence="off", omega_e=0.0,
        mu=1.0, j2=0.0, h_m=H0, ground_m=0.0, elevation_deg=np.degrees(ALPHA0), azimuth_deg=0.0,
        v0=(V0, 0.0, 0.0), v0_frame="ned", history_members=[0],
    )  # fmt: skip
    return api.run(setup, backend="numpy").history


@pytest.fixture(scope="module")
def history(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("short_period"))


def _closed_form(q, V):
    A = np.pi * R_REF**2
    wn = np.sqrt(-q * A * L_REF * CM_ALPHA / I_YY)
    zeta = -q * A * L_REF**2 * CM_Q / (4.0 * V * I_YY * wn)
    return wn, zeta


def test_short_period_frequency_and_damping_match_the_closed_form(history):
    t, alpha = history["t"].to_numpy(), history["alpha"].to_numpy()
    q, V = history["q_dyn"].iloc[0], history["airspeed"].iloc[0]
    wn, zeta = _closed_form(q, V)
    assert 0.1 < zeta < 0.3 and 5.0 < wn < 10.0  # a lightly damped oscillation, ~5 periods in 4 s

    def model(t, a, s, wd, ph):
        return a * np.exp(-s * t) * np.cos(wd * t + ph)

    p, _ = curve_fit(model, t, alpha, p0=[ALPHA0, zeta * wn, wn, 0.0])
    wn_fit = np.hypot(p[1], p[2])
    zeta_fit = p[1] / wn_fit
    # measured: omega_n 2.5e-6, zeta 8.6e-6 relative (the RK4 error at 60 Hz); the acceptance is 1 %
    assert abs(wn_fit / wn - 1.0) < 1e-2 and abs(zeta_fit / zeta - 1.0) < 1e-2
    assert abs(wn_fit / wn - 1.0) < 1e-4 and abs(zeta_fit / zeta - 1.0) < 1e-4
    # speed stays fixed (no force) and the motion stays in the pitch plane
    assert np.ptp(history["airspeed"]) < 1e-6 * V0 and np.abs(history["beta"]).max() < 1e-12


def test_short_period_history_matches_solve_ivp(history):
    t, alpha = history["t"].to_numpy(), history["alpha"].to_numpy()
    q, V = history["q_dyn"].iloc[0], history["airspeed"].iloc[0]
    A = np.pi * R_REF**2

    def rhs(_, x):
        theta, rate = x
        a = np.arctan2(np.sin(theta), np.cos(theta))  # alpha of the fixed velocity
        moment = q * A * L_REF * (CM_ALPHA * a + CM_Q * rate * L_REF / (2.0 * V))
        return [rate, moment / I_YY]

    sol = solve_ivp(rhs, (0.0, t[-1]), [ALPHA0, 0.0], t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853")
    err = np.abs(sol.y[0] - alpha).max()
    assert err < 2e-5 * ALPHA0  # measured 6.8e-6 of alpha_0: the RK4 error at 60 Hz (omega_n dt = 0.13)


def test_damping_sees_rates_relative_to_the_air(tmp_path):
    """A body at rest on the rotating Earth in a 30 m/s head wind turns with the Earth (w_I = Omega_E z):
    relative to the air it does not turn, so its damping moment is zero; spun by 0.1 rad/s in
    pitch relative to the Earth, the moment is C_mq q l/(2V) q_dyn A l."""
    vehicle, _ = _files(tmp_path)
    wind = tmp_path / "wind.csv"
    wind.write_text("# frame: NED\naltitude_m,north_mps,east_mps,down_mps\n0,-30,0,0\n50000,-30,0,0\n")
    for w0, want in ((0.0, 0.0), (0.1, 1.0)):
        setup = api.make_setup(
            vehicle, wind, n_members=1, duration=1.0, turbulence="off", elevation_deg=0.0, azimuth_deg=0.0,
            w0_deg_s=(0.0, np.degrees(w0), 0.0), w0_frame="body", lat_deg=45.0,
        )  # fmt: skip
        sys = S.build_system(setup)
        st = S.initial_state(setup, sys)
        mp = rsim.mass_properties(sys, setup.members, st.m_tank)
        out = rsim.evaluate(sys, setup.members, 0.0, st.r_I, st.v_I, st.w_I, st.q, st.m_tank, st.gust_B, st.gimbal, mp)
        assert np.linalg.norm(st.w_I[0]) > 7e-5 or w0  # the body does turn with the Earth
        V, qd = out["V"][0], out["q_dyn"][0]
        A = np.pi * R_REF**2
        m_y = out["M_aero_B"][0, 1] - qd * A * L_REF * CM_ALPHA * out["alpha"][0]
        np.testing.assert_allclose(m_y, want * CM_Q * w0 * L_REF / (2 * V) * qd * A * L_REF, rtol=1e-9, atol=1e-12)
