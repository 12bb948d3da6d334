"""Issue 28 item 4: the second-order TVC actuator and the load-relief term (numpy reference).

Truth: the analytic step responses of a second-order system (under-, critically and
over-damped, written here), scipy's matrix exponential for the transition, scipy's
Rotation.align_vectors for the load-relief rotation; the limits' ramp and stop by hand.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from taichi_launch.reference import actuator, guidance

H = 1.0 / 60.0
WN = 25.0


def analytic_step(wn, zeta, t):
    """Unit step response y(t) and its rate y'(t) of y'' + 2 zeta wn y' + wn^2 y = wn^2 from rest."""
    if zeta < 1.0:
        wd = wn * np.sqrt(1.0 - zeta * zeta)
        e = np.exp(-zeta * wn * t)
        y = 1.0 - e * (np.cos(wd * t) + zeta / np.sqrt(1.0 - zeta * zeta) * np.sin(wd * t))
        return y, wn / np.sqrt(1.0 - zeta * zeta) * e * np.sin(wd * t)
    if zeta == 1.0:
        e = np.exp(-wn * t)
        return 1.0 - e * (1.0 + wn * t), wn * wn * t * e
    r = np.sqrt(zeta * zeta - 1.0)
    s1, s2 = -wn * (zeta - r), -wn * (zeta + r)
    y = 1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
    return y, s1 * s2 * (np.exp(s1 * t) - np.exp(s2 * t)) / (s1 - s2)


def _run(n_steps, wn, zeta, cmd, max_angle=10.0, max_rate=1e6, h=H):
    """Chain second_order_step from rest over n_steps with the command held: (delta, rate, hits)."""
    d, r = np.zeros((1, 2)), np.zeros((1, 2))
    c = np.array([[cmd, -cmd]])
    out_d, out_r, hits = [], [], 0
    for _ in range(n_steps):
        d, r, hit = actuator.second_order_step(d, r, c, wn, zeta, max_angle, max_rate, h)
        out_d.append(d[0].copy())
        out_r.append(r[0].copy())
        hits += int(hit[0])
    return np.array(out_d), np.array(out_r), hits


@pytest.mark.parametrize("zeta", [0.0, 0.2, 0.7, 1.0, 2.5])
def test_step_response_matches_the_analytic_second_order_response(zeta):
    n = 150  # 2.5 s: wn t up to 62 rad, the response settled (or oscillating, zeta = 0)
    d, r, hits = _run(n, WN, zeta, 0.03)
    t = H * np.arange(1, n + 1)
    y, yd = analytic_step(WN, zeta, t)
    assert np.max(np.abs(d[:, 0] - 0.03 * y)) < 1e-9 * 0.03
    assert np.max(np.abs(d[:, 1] + 0.03 * y)) < 1e-9 * 0.03  # the yaw axis, negative command
    assert np.max(np.abs(r[:, 0] - 0.03 * yd)) < 1e-9 * 0.03 * WN
    assert hits == 0


def test_near_critical_damping_is_continuous():
    """zeta = 1 -+ 1e-7: the under- and over-damped forms agree with the critical one (the
    expm1 forms keep their digits where s = wn sqrt(|zeta^2 - 1|) is small)."""
    t = H * np.arange(1, 61)
    y, _ = analytic_step(WN, 1.0, t)
    for zeta in (1.0 - 1e-7, 1.0 + 1e-7):
        d, _, _ = _run(60, WN, zeta, 1.0)
        assert np.max(np.abs(d[:, 0] - y)) < 1e-6


def test_transition_is_the_matrix_exponential():
    rng = np.random.default_rng(7)
    for _ in range(50):
        wn, zeta, h = rng.uniform(1, 100), rng.choice([rng.uniform(0, 3), 1.0]), rng.uniform(1e-4, 0.05)
        A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
        P = expm(A * h)
        p = actuator.transition(wn, zeta, h)
        assert np.allclose([[p[0], p[1]], [p[2], p[3]]], P, rtol=1e-12, atol=1e-13 * np.abs(P).max())


def test_rate_limit_ramps_and_is_counted():
    """A rate limit of 0.5 rad/s: the gimbal ramps by exactly max_rate h a step towards the
    command (each such step a hit), then settles on it without hits."""
    R = 0.5
    d, r, hits = _run(120, 60.0, 0.7, 0.05, max_rate=R)
    ramp = np.flatnonzero(np.abs(d[:, 0] - R * H * np.arange(1, 121)) < 1e-15)
    assert ramp.size >= 5 and (ramp == np.arange(ramp.size)).all()  # the first steps: exactly the ramp
    assert np.all(np.abs(r) <= R)
    assert hits >= ramp.size
    assert abs(d[-1, 0] - 0.05) < 1e-9  # settled on the command


def test_position_limit_stops_the_gimbal_and_is_counted():
    """A command beyond the 0.1 rad stop: the gimbal rests on the stop (rate 0), every step
    there counted."""
    d, r, hits = _run(120, WN, 0.5, 0.2, max_angle=0.1)
    at_stop = d[:, 0] == 0.1
    assert at_stop[-60:].all() and (r[at_stop, 0] == 0.0).all()
    assert (d[:, 1][at_stop] == -0.1).all()
    assert hits == at_stop.sum() > 60


def test_load_relief_is_the_wind_rotation_scaled_by_the_scheduled_gain():
    """relief = k [e_y, e_z] with e the rotation (scipy) taking the Earth-relative velocity onto
    the air-relative one, k = k_alpha clip((q_dyn - q_on) / (q_full - q_on), 0, 1); in the pitch plane e_y = -alpha."""
    rng = np.random.default_rng(3)
    n = 200
    v_gnd = rng.normal(0, 1, (n, 3)) * [50, 20, 20] + [400, 0, 0]
    v_rel = v_gnd + rng.normal(0, 30, (n, 3))
    rho = rng.uniform(0.1, 1.2, n)
    k_alpha, q_on, q_full = rng.uniform(0, 1, n), 8000.0, 20000.0
    out = guidance.load_relief(v_rel, v_gnd, rho, k_alpha, q_on, q_full)
    e = np.array([Rotation.align_vectors(v_rel[i : i + 1], v_gnd[i : i + 1])[0].as_rotvec() for i in range(n)])
    q = 0.5 * rho * np.sum(v_rel**2, axis=1)
    k = k_alpha * np.clip((q - q_on) / (q_full - q_on), 0.0, 1.0)
    assert (q > q_full).any() and ((q < q_full) & (q > q_on)).any() and (q < q_on).any()
    assert np.allclose(out, k[:, None] * e[:, 1:], rtol=1e-9, atol=1e-12)
    # pitch plane, ground velocity along body x: -k alpha; yaw plane: k beta
    u, w = 300.0, 20.0
    one = guidance.load_relief(np.array([[u, 0, w], [u, w, 0]]), np.array([[u, 0, 0], [u, 0, 0]]), 1.0, 0.4, 0.0, 1.0)
    assert one[0, 0] == pytest.approx(-0.4 * np.arctan2(w, u), rel=1e-14) and one[0, 1] == 0.0
    assert one[1, 1] == pytest.approx(0.4 * np.arctan2(w, u), rel=1e-14) and one[1, 0] == 0.0
    assert np.array_equal(guidance.load_relief(v_gnd, v_gnd, rho, 1.0, 0.0, 1.0), np.zeros((n, 2)))


def _vehicle(tmp_path, name="v.toml", control="", tvc=""):
    """The reference launcher with extra [control] and [tvc] lines."""
    src = Path(__file__).parents[1] / "data" / "vehicles" / "reference_launcher.toml"
    text = src.read_text().replace('"../aero/', f'"{src.parents[1] / "aero"}/')
    text = text.replace("[control]\n", f"[control]\n{control}", 1).replace("[tvc]\n", f"[tvc]\n{tvc}", 1)
    p = tmp_path / name
    p.write_text(text)
    return p


ACTUATOR = 'actuator = "second_order"\nactuator_wn_rad_s = 40.0\nactuator_zeta = 0.7\n'


def test_vehicle_keys_are_read_and_bad_ones_refused(tmp_path):
    from taichi_launch.inputs.vehicle_toml import load_vehicle

    v = load_vehicle(_vehicle(tmp_path, control="load_relief_k_alpha = 0.3\n", tvc=ACTUATOR))
    assert v.control.load_relief_k_alpha == 0.3 and v.control.load_relief_q_pa == 20000.0
    assert v.tvc.actuator == "second_order" and v.tvc.actuator_wn_rad_s == 40.0
    assert v.tvc.actuator_max_angle_rad == pytest.approx(np.radians(6.0))  # the command's limits by default
    with pytest.raises(Exception, match="tvc.actuator"):
        load_vehicle(_vehicle(tmp_path, tvc='actuator = "third_order"\n'))
    with pytest.raises(Exception, match="actuator_wn_rad_s"):  # an ideal gimbal has no dynamics
        load_vehicle(_vehicle(tmp_path, tvc="actuator_wn_rad_s = 40.0\n"))
    with pytest.raises(Exception, match="actuator_zeta"):
        load_vehicle(_vehicle(tmp_path, tvc='actuator = "second_order"\nactuator_wn_rad_s = 40.0\n'))
    with pytest.raises(Exception, match="load_relief_k_alpha"):
        load_vehicle(_vehicle(tmp_path, control="load_relief_k_alpha = -1.0\n"))


def test_both_features_off_leave_the_flight_unchanged(tmp_path):
    """A load-relief gain of 0 compiled in, and an actuator so fast and wide that it follows the
    command within one step, give the flight of the plain vehicle: the gain exactly (0 * e),
    the actuator to its lag (wn = 1e4 rad/s: the error decays by e^{-wn h} = 1e-72 a step)."""
    from taichi_launch import api

    kw = dict(n_members=2, duration=3.0, turbulence="milspec", seed=np.array([1, 2], dtype=np.uint64))
    plain = api.run(api.make_setup(**kw), backend="numpy").summary
    zero = api.run(api.make_setup(_vehicle(tmp_path, control="load_relief_k_alpha = 0.0\n"), **kw), backend="numpy")
    num = plain.select_dtypes("number").columns
    pd_equal = np.array_equal(zero.summary[num].to_numpy(), plain[num].to_numpy(), equal_nan=True)
    assert pd_equal
    fast = (
        'actuator = "second_order"\nactuator_wn_rad_s = 10000.0\nactuator_zeta = 1.0\nactuator_max_rate_deg_s = 1e9\n'
    )
    act = api.run(api.make_setup(_vehicle(tmp_path, "f.toml", tvc=fast), **kw), backend="numpy").summary
    # one step of lag: the thrust sees the command of the step before (documented)
    assert np.allclose(act["altitude_end"], plain["altitude_end"], rtol=1e-6)
    assert (act["n_actuator_limited"] == 0).all() and (plain["n_actuator_limited"] == 0).all()
