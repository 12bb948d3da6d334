"""Issue 30 items 4 and 5: no traps (hold-down only on the ground, Earth-relative velocity and
rates apart, a vehicle flown without aero needs no table, a thrust curve that leaves propellant
warns and the summary says how much) and the history columns users plot (NED velocity, Euler
angles, body rates, density, speed of sound).

References: scipy's ODE solver (free fall under central gravity), scipy.spatial.transform.Rotation
(Euler angles and body rates from the ECI quaternion, with the WGS-84 NED axes and the Earth
rotation angle written out here), the ussa1976 package (density and speed of sound), the IERS
Earth rotation rate and the trapezoid rule by hand (the thrust curve's impulse).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import ussa1976
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from taichi_launch import api
from taichi_launch.core import options as opts
from taichi_launch.core import system as S
from taichi_launch.inputs.vehicle_toml import load_vehicle

MU = 3.986004418e14  # m^3/s^2, the project's gravity (EGM/WGS-84 GM)
R_EQ = 6378137.0
OMEGA = 7.292115e-5  # rad/s, IERS / WGS-84 Earth rotation rate


# --------------------------------------------------------------------------- hold-down
def test_drop_from_9144_m_over_a_ground_at_0_m_falls_freely():
    """A body at rest 9,144 m above a ground at 0 m, aero and thrust off, non-rotating Earth,
    central gravity, spherical altitude: it is not held, and its altitude follows the radial
    free fall r'' = -mu / r^2 (scipy, rtol 1e-12) within 1 mm over 20 s (1.96 km of fall)."""
    res = api.simulate(
        h_m=9144.0, ground_m=0.0, aero=False, thrust=False, earth_rotation=False, omega_e=0.0, j2=0.0,
        altitude_model="spherical", duration=20.0, seed=[1], turbulence="off",
    )  # fmt: skip
    h = res.history
    assert res.summary.status.iloc[0] == "ok"
    assert np.isnan(res.summary.t_liftoff.iloc[0])  # never held
    r0 = R_EQ + 9144.0
    sol = solve_ivp(lambda t, y: [y[1], -MU / y[0] ** 2], (0.0, 20.0), [r0, 0.0], rtol=1e-12, atol=1e-9,
                    dense_output=True)  # fmt: skip
    want = sol.sol(h.t.to_numpy())[0] - R_EQ
    assert h.altitude.iloc[-1] < 9144.0 - 1900.0
    assert np.max(np.abs(h.altitude.to_numpy() - want)) < 1e-3
    # the NED velocity of the derived columns is the fall's: down, v = -r'
    assert np.max(np.abs(h.v_down.to_numpy() + sol.sol(h.t.to_numpy())[1])) < 1e-6


def test_a_vehicle_on_its_pad_is_still_held_and_the_setup_says_why_it_never_moves(caplog):
    """With thrust off, the vehicle at rest on its pad (the ground defaults to the site) is held:
    its altitude does not change, and make_setup warns that it never moves and how to drop it."""
    api._WARNED.clear()
    with caplog.at_level(logging.WARNING, logger="taichi_launch.setup"):
        res = api.simulate(thrust=False, aero=False, duration=3.0, seed=[1])
    h = res.history
    assert np.ptp(h.altitude.to_numpy()) < 1e-6 and res.summary.status.iloc[0] == "ok"
    assert any("ground_m" in r.getMessage() and "never moves" in r.getMessage() for r in caplog.records)
    # with thrust, the shipped launcher is held on the pad, then lifts off
    res = api.simulate(duration=6.0, seed=[1])
    assert 0.0 <= res.summary.t_liftoff.iloc[0] < 6.0


# --------------------------------------------------------------------------- earth_relative apart
@pytest.mark.parametrize(
    "kw, v_rel, w_rel",
    [
        (dict(v0_earth_relative=True, w0_earth_relative=False), True, False),  # flight-test convention
        (dict(v0_earth_relative=False, w0_earth_relative=True), False, True),
        (dict(earth_relative=False), False, False),  # the shorthand: both
        (dict(earth_relative=False, v0_earth_relative=True), True, False),  # a keyword of its own wins
        (dict(), True, True),  # the default
    ],
)
def test_velocity_and_rates_earth_relative_apart(kw, v_rel, w_rel):
    """At t = 0, v_I = v0 (+ omega x r where the velocity is Earth-relative) and
    w_I = w0 (+ omega z where the rates are): here v0 = 0 and w0 = (1, 2, 3) deg/s inertial axes."""
    w0 = np.radians([1.0, 2.0, 3.0])
    res = api.simulate(
        duration=0.1, seed=[1], hold_down=False, aero=False, thrust=False, ground_m=-100.0,
        w0_deg_s=(1.0, 2.0, 3.0), w0_frame="inertial", **kw,
    )  # fmt: skip
    row = res.history.iloc[0]
    r = row[["r_x", "r_y", "r_z"]].to_numpy(float)
    v = row[["v_x", "v_y", "v_z"]].to_numpy(float)
    w = row[["w_x", "w_y", "w_z"]].to_numpy(float)
    want_v = np.cross([0.0, 0.0, OMEGA], r) if v_rel else np.zeros(3)
    want_w = w0 + (np.array([0.0, 0.0, OMEGA]) if w_rel else 0.0)
    assert np.allclose(v, want_v, rtol=0, atol=1e-9)
    assert np.allclose(w, want_w, rtol=0, atol=1e-15)


def test_the_new_keywords_are_options_of_the_schema():
    """Campaign keys, make_setup keywords and simulate flags (one schema, docs/options.md)."""
    v = opts.by_key("initial.velocity_earth_relative")
    w = opts.by_key("initial.rates_earth_relative")
    assert (v.kw, v.flag, w.kw, w.flag) == (
        "v0_earth_relative",
        "--velocity-earth-relative",
        "w0_earth_relative",
        "--rates-earth-relative",
    )
    import argparse

    p = argparse.ArgumentParser()
    opts.add_cli_flags(p)
    a = p.parse_args(["--velocity-earth-relative", "true", "--rates-earth-relative", "false"])
    assert opts.cli_keywords(a) == {"v0_earth_relative": True, "w0_earth_relative": False}


# --------------------------------------------------------------------------- propellant left
VEHICLE = """\
[vehicle]
name = "leftover"
reference_length_m = 4.0
reference_radius_m = 0.15
moment_reference_point_m = [0.0, 0.0, 0.0]

[[body]]
name = "structure"
mass_kg = 100.0
com_m = [2.0, 0.0, 0.0]
inertia_kgm2 = [2.25, 133.0, 133.0]

[[tank]]
name = "tank"
propellant_mass_kg = 200.0
radius_m = 0.14
length_m = 2.0
center_m = [1.2, 0.0, 0.0]

[[thruster]]
name = "motor"
tank = "tank"
position_m = [0.2, 0.0, 0.0]
isp_s = 250.0
thrust_curve = [[0.0, 8000.0], [10.0, 9000.0], [20.0, 0.0]]

[guidance]
mode = "off"
"""


def test_a_thrust_curve_that_leaves_propellant_warns_and_the_summary_says_how_much(tmp_path, caplog):
    """Impulse by hand: (8000 + 9000) / 2 x 10 + 9000 / 2 x 10 = 130,000 N s; burned
    130000 / (9.80665 x 250) = 53.025 kg of 200 kg: 146.975 kg left, in the warning, in
    Vehicle.propellant_left_kg and in the summary's propellant_left after the burn. The vehicle
    has no aero table: flown with aero off it needs none."""
    p = tmp_path / "v.toml"
    p.write_text(VEHICLE)
    left = 200.0 - 130000.0 / (9.80665 * 250.0)
    with caplog.at_level(logging.WARNING, logger="taichi_launch.inputs"):
        v = load_vehicle(p)
    assert v.propellant_left_kg == pytest.approx({"tank": left}, rel=1e-12)
    msg = [r.getMessage() for r in caplog.records if "keeps" in r.getMessage()]
    assert msg and f"{left:.1f} kg" in msg[0] and "'tank'" in msg[0]
    res = api.simulate(v, None, aero=False, duration=25.0, seed=[1], stop_at_burnout=False, ground_m=-1e6)
    # the flight's burn of the curve at 60 Hz: within 0.1 % of the hand count (measured 0.02 %)
    assert res.summary.propellant_left.iloc[0] == pytest.approx(left, rel=1e-3)
    assert res.summary.mass_end.iloc[0] == pytest.approx(100.0 + res.summary.propellant_left.iloc[0], rel=1e-12)


def test_a_curve_that_empties_its_tank_does_not_warn(tmp_path, caplog):
    p = tmp_path / "v.toml"
    p.write_text(VEHICLE.replace("propellant_mass_kg = 200.0", "propellant_mass_kg = 50.0"))
    with caplog.at_level(logging.WARNING, logger="taichi_launch.inputs"):
        v = load_vehicle(p)
    assert v.propellant_left_kg == {"tank": 0.0}
    assert not [r for r in caplog.records if "keeps" in r.getMessage()]


# --------------------------------------------------------------------------- derived history columns
def _r_ned_to_ecef(lat, lon):
    """WGS-84 geodetic NED axes in ECEF (columns north, east, down), written out."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-sl * co, -so, -cl * co], [-sl * so, co, -cl * so], [cl, 0.0, -sl]])


@pytest.fixture(scope="module")
def flight():
    return api.simulate(duration=30.0, seed=[1, 2], altitude_model="wgs84").history


def test_derived_columns_are_declared_once_with_units():
    assert S.HISTORY_DERIVED_COLUMNS == (
        "v_north", "v_east", "v_down", "yaw", "pitch", "roll", "p", "q", "r", "rho", "sound_speed",
    )  # fmt: skip
    assert S.HISTORY_DERIVED_UNITS["rho"] == "kg/m^3" and S.HISTORY_DERIVED_UNITS["p"] == "rad/s"
    from taichi_launch.analysis.export import HISTORY_UNITS

    assert all(HISTORY_UNITS[c][0] == S.HISTORY_DERIVED_UNITS[c] for c in S.HISTORY_DERIVED_COLUMNS)


def test_euler_angles_rates_and_ned_velocity_against_scipy(flight):
    """From the ECI state: C_NB = R_NE^T R_z(theta)^T R(q) (scipy Rotation, scalar-first
    quaternion), yaw-pitch-roll = its intrinsic "ZYX" Euler angles; p, q, r = R(q)^-1 w_I;
    v_N = R_NE^T R_z(theta)^T (v_I - omega z x r_I). Past 10 s (away from pitch 90 deg, where
    yaw and roll are not defined)."""
    h = flight[flight.t >= 10.0]
    assert len(h) > 100
    for _, row in h.iloc[::7].iterrows():
        th = row.theta_era
        Rz = Rotation.from_euler("z", th).as_matrix()  # ECEF -> ECI
        R_NE = _r_ned_to_ecef(row.lat, row.lon)
        qs = Rotation.from_quat([row.q_w, row.q_x, row.q_y, row.q_z], scalar_first=True)
        C_NB = R_NE.T @ Rz.T @ qs.as_matrix()
        yaw, pitch, roll = Rotation.from_matrix(C_NB).as_euler("ZYX")
        assert abs(np.angle(np.exp(1j * (row.yaw - yaw)))) < 1e-8
        assert abs(row.pitch - pitch) < 1e-8
        assert abs(np.angle(np.exp(1j * (row.roll - roll)))) < 1e-8
        w_B = qs.inv().apply([row.w_x, row.w_y, row.w_z])
        assert np.allclose([row.p, row.q, row.r], w_B, rtol=0, atol=1e-12)
        r = np.array([row.r_x, row.r_y, row.r_z])
        v_rel = np.array([row.v_x, row.v_y, row.v_z]) - np.cross([0.0, 0.0, OMEGA], r)
        assert np.allclose([row.v_north, row.v_east, row.v_down], R_NE.T @ Rz.T @ v_rel, rtol=0, atol=1e-6)


def test_density_and_speed_of_sound_against_ussa1976(flight):
    """The recorded altitude's US76 density and speed of sound (ussa1976) within 1e-4; and the
    airflow's own rho = 2 q_dyn / V^2, a = V / Mach agree where the vehicle flies (V > 30 m/s)."""
    h = flight[flight.altitude >= 0.0].iloc[::5]  # ussa1976 starts at 0 m
    z, back = np.unique(h.altitude.to_numpy(), return_inverse=True)
    ds = ussa1976.compute(z=z, variables=["rho", "cs"])
    assert len(z) > 50 and z.max() > 3e3
    assert np.max(np.abs(h.rho.to_numpy() / ds.rho.values[back] - 1)) < 1e-4
    assert np.max(np.abs(h.sound_speed.to_numpy() / ds.cs.values[back] - 1)) < 1e-4
    fast = flight[flight.airspeed > 30.0]
    V = fast.airspeed.to_numpy()
    assert np.max(np.abs(2 * fast.q_dyn.to_numpy() / V**2 / fast.rho.to_numpy() - 1)) < 1e-3
    assert np.max(np.abs(V / fast.mach.to_numpy() / fast.sound_speed.to_numpy() - 1)) < 1e-3


def test_the_kernel_history_has_the_same_derived_columns():
    """Both backends go through finalize.finalize: the kernel's derived columns match numpy's
    within the parity tolerance."""
    kw = dict(duration=5.0, seed=[1, 2])
    a = api.simulate(**kw).history
    b = api.simulate(backend="taichi", **kw).history
    for c in S.HISTORY_DERIVED_COLUMNS:
        assert np.allclose(a[c], b[c], rtol=1e-9, atol=1e-9), c
