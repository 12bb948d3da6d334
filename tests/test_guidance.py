"""Truth tests of guidance and TVC control against independent constructions (scipy Rotation)."""

import numpy as np
import pytest
from scipy.interpolate import interp1d
from scipy.spatial.transform import Rotation

from taichi_launch.reference import frames, guidance, quaternion


def _sp(q):
    """scipy Rotation (scalar last) from our scalar-first quaternions."""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def test_pitch_command_is_linear_and_held_at_the_ends():
    t_tab = np.array([0.0, 5.0, 10.0, 60.0])
    p_tab = np.radians([90.0, 90.0, 86.0, 70.0])
    t = np.array([-1.0, 0.0, 2.5, 7.5, 35.0, 60.0, 99.0])
    ref = interp1d(t_tab, p_tab, bounds_error=False, fill_value=(p_tab[0], p_tab[-1]))(t)
    assert np.allclose(guidance.pitch_command(t, t_tab, p_tab), ref, rtol=1e-15, atol=0)


def test_ned_attitude_is_yaw_then_pitch_from_ned(rng):
    n = 50
    pitch = rng.uniform(-np.pi / 2, np.pi / 2, n)
    az = rng.uniform(0, 2 * np.pi, n)
    lat, lon = rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)
    R_NE = frames.ned_to_ecef_wgs84(lat, lon)
    R_EI = np.swapaxes(frames.r_theta(rng.uniform(0, 2 * np.pi, n)), 1, 2)
    q = guidance.ned_attitude(pitch, az, R_NE, R_EI)
    # independent: intrinsic z-y' rotation (yaw then pitch) in NED, chained with the frames
    R_NB = Rotation.from_euler("ZY", np.stack([az, pitch], axis=1)).as_matrix()
    expected = Rotation.from_matrix(R_EI @ R_NE @ R_NB)
    err = (_sp(q).inv() * expected).magnitude()
    assert np.max(err) < 1e-12
    assert np.all(q[:, 0] >= 0)
    # body x at the commanded elevation above the local horizontal, towards the azimuth
    x_N = np.einsum("nji,nj->ni", R_EI @ R_NE, quaternion.rotate_b2i(q, np.tile([1.0, 0, 0], (n, 1))))
    assert np.allclose(-x_N[:, 2], np.sin(pitch), atol=1e-12)
    assert np.allclose(
        np.arctan2(x_N[:, 1], x_N[:, 0]) % (2 * np.pi), np.where(np.cos(pitch) > 1e-9, az, 0.0) % (2 * np.pi), atol=1e-9
    )


def test_velocity_pitch_is_the_flight_path_elevation(rng):
    n = 40
    lat, lon = rng.uniform(-1.4, 1.4, n), rng.uniform(-3, 3, n)
    R_NE = frames.ned_to_ecef_wgs84(lat, lon)
    az = rng.uniform(0, 2 * np.pi, n)
    gamma = rng.uniform(-1.2, 1.5, n)
    speed = rng.uniform(10, 3000, n)
    v_N = speed[:, None] * np.stack([np.cos(gamma) * np.cos(az), np.cos(gamma) * np.sin(az), -np.sin(gamma)], axis=1)
    v_E = np.einsum("nij,nj->ni", R_NE, v_N)
    assert np.allclose(guidance.velocity_pitch(v_E, R_NE, az), gamma, atol=1e-12)


def test_attitude_error_is_the_relative_rotation_vector(rng):
    n = 60
    a = Rotation.random(n, random_state=1)
    small = Rotation.from_rotvec(rng.normal(0, 0.3, (n, 3)))
    b = small * a  # b = exp(e_I) a (left composition, inertial axes)
    q = a.as_quat()[:, [3, 0, 1, 2]]
    q_cmd = b.as_quat()[:, [3, 0, 1, 2]]
    e_B = guidance.attitude_error_body(q, q_cmd)
    e_I_expected = small.as_rotvec()
    e_B_expected = a.inv().apply(e_I_expected)
    assert np.allclose(e_B, e_B_expected, atol=1e-12)
    assert np.allclose(guidance.attitude_error_body(q, q), 0.0, atol=1e-15)


def test_tvc_command_pd_law_with_rate_and_angle_limits():
    kp, kd, max_angle, max_rate, dt = 0.7, 0.6, np.radians(6.0), np.radians(20.0), 1 / 60
    e_B = np.array([[0, 1e-3, -2e-3], [0, 0.5, -0.5], [0, 0.5, 0.0], [0, 0.0, 0.0]])
    w_B = np.array([[0, 1e-4, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    prev = np.array([[6e-4, -1.4e-3], [0, 0], [0.1, 0.0], [0.2, -0.2]])
    g, sat = guidance.tvc_command(e_B, w_B, prev, kp, kd, max_angle, max_rate, dt, np.zeros((4, 2)))
    step = max_rate * dt
    # member 0: inside every limit -> the PD law itself
    assert np.allclose(g[0], [kp * 1e-3 - kd * 1e-4, kp * -2e-3], rtol=1e-15) and not sat[0]
    # member 1: rate limited from 0
    assert np.allclose(g[1], [step, -step]) and sat[1]
    # member 2: angle limited (prev beyond the limit, rate step cannot bring it inside)
    assert g[2, 0] == pytest.approx(max_angle) and sat[2]
    # member 3: from beyond the limit towards 0 at the rate limit, then clipped to the angle limit
    assert np.allclose(g[3], [max_angle, -max_angle]) and sat[3]
    # sign convention: a positive pitch error commands a positive pitch gimbal
    assert g[0, 0] > 0


def _with_period(tmp_path, period):
    """The reference launcher with [control] period_s and a slow gimbal (0.01 deg/s: rate-limited)."""
    import re
    from pathlib import Path

    src = Path(__file__).parents[1] / "data" / "vehicles" / "reference_launcher.toml"
    text = src.read_text().replace("[control]\n", f"[control]\nperiod_s = {period!r}\n", 1)
    text = text.replace('"../aero/', f'"{src.parents[1] / "aero"}/')
    text = re.sub(r"max_rate_deg_s = [0-9.eE+-]+", "max_rate_deg_s = 0.01", text)
    p = tmp_path / "launcher_period.toml"
    p.write_text(text)
    return p


def test_the_controller_samples_at_its_period_and_holds_between(tmp_path):
    """Issue 27: [control] period_s = 3 dt: the gimbal changes only at every third step (a
    zero-order hold) and its rate limit spans the period; a period off the step grid is refused."""
    from taichi_launch import api
    from taichi_launch.inputs.vehicle_toml import load_vehicle

    dt = 1.0 / 60.0
    p = _with_period(tmp_path, 3 * dt)
    setup = api.make_setup(str(p), n_members=1, duration=3.0, dt=dt, decimation=1, history_members=[0])
    h = api.run(setup, backend="numpy").history
    g = h[["gimbal_pitch", "gimbal_yaw"]].to_numpy()
    k = np.arange(len(g))
    changed = np.any(np.diff(g, axis=0) != 0.0, axis=1)  # sample k+1 differs from k
    assert changed.any() and ((k[1:][changed] % 3) == 0).all()
    # the rate limit over one period: |delta| <= max_rate * 3 dt per sample
    max_rate = load_vehicle(p).tvc.max_rate_rad_s
    step = np.abs(np.diff(g[::3], axis=0)).max()
    assert step == pytest.approx(max_rate * 3 * dt, rel=1e-12)  # rate-limited over the whole period
    with pytest.raises(ValueError, match="control.period_s"):
        api.run(api.make_setup(str(_with_period(tmp_path, 2.5 * dt)), n_members=1, duration=0.1), backend="numpy")
