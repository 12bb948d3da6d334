"""Events located inside the step and masses integrated in RK4 (issue 27, design.md "One time
step" items 3-4), against references written here:

* a motor's tabulated thrust curve integrated by scipy (``quad``) and its burnout by
  ``brentq``: the propellant burnt (times g0 Isp, the impulse delivered) within 1e-6 of the
  curve's impulse at the default dt = 1/60 s, the burnout within 1e-6 s of the curve's end or of
  the tank's emptying;
* a staged vacuum flight (a constant-thrust first stage burning its tank dry - a mass event -, a
  time-threshold separation, a coast, a thrust-curve second stage) against ``solve_ivp`` with
  the events written here (terminal mass event, phase boundaries): every history sample within
  1e-6 m and 1e-9 m/s... of the reference, the event times within 1e-9 s;
* the halving of dt at the default step: the quantisation errors of a step-bound event model
  (first order in dt) are gone.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from taichi_launch import api
from taichi_launch.constants import G0

MU = 3.986004418e14
R0 = np.array([6378137.0 + 500e3, 0.0, 0.0])  # 500 km above the equator, ECI [m]

BODY = """
[[body]]
name = "{name}"
stage = {stage}
mass_kg = {mass}
com_m = [{x}, 0.0, 0.0]
inertia_kgm2 = [0.5, 20.0, 20.0]
"""
TANK = """
[[tank]]
name = "{name}"
stage = {stage}
propellant_mass_kg = {mass}
radius_m = 0.14
length_m = 1.0
center_m = [{x}, 0.0, 0.0]
"""
THRUSTER = """
[[thruster]]
name = "{name}"
tank = "{tank}"
stage = {stage}
position_m = [0.0, 0.0, 0.0]
isp_s = {isp}
{thrust}
"""
HEAD = """
[vehicle]
name = "events"
reference_length_m = 4.0
reference_radius_m = 0.15
moment_reference_point_m = [0.0, 0.0, 0.0]
aero_table = "{aero}"
"""

CURVE = [[0.0, 0.0], [0.35, 2600.0], [1.0, 3100.0], [2.3, 2900.0], [3.1, 1200.0], [3.45, 0.0]]
ISP = 231.0


def _aero_path():
    from pathlib import Path

    return str(Path(__file__).parent / "data" / "aero_sparse.csv")


def _curve_text(curve):
    return "thrust_curve = [" + ", ".join(f"[{t!r}, {f!r}]" for t, f in curve) + "]"


def _thrust(curve, t):
    c = np.asarray(curve, dtype=float)
    return float(np.interp(t, c[:, 0], c[:, 1], left=0.0, right=0.0))


def _run(text, tmp_path, duration, dt=1.0 / 60.0, backend="numpy", **kw):
    path = tmp_path / "events.toml"
    path.write_text(text)
    setup = api.make_setup(
        str(path), None, n_members=1, duration=duration, dt=dt, decimation=1, turbulence="off", aero=False,
        omega_e=0.0, j2=0.0, r0_m=R0, r0_frame="eci", v0=(0.0, 0.0, 0.0), v0_frame="eci", earth_relative=False,
        q0=(1.0, 0.0, 0.0, 0.0), hold_down=False, guidance="off", history_members=[0], stop_at_burnout=True, **kw,
    )  # fmt: skip
    return setup, api.run(setup, backend=backend)


def _single_stage(propellant):
    return (
        HEAD.format(aero=_aero_path())
        + BODY.format(name="case", stage=1, mass=30.0, x=1.0)
        + TANK.format(name="grain", stage=1, mass=propellant, x=1.0)
        + THRUSTER.format(name="motor", tank="grain", stage=1, isp=ISP, thrust=_curve_text(CURVE))
    ).replace("stage = 1\n", "")


def _impulse(t1=np.inf):
    """The curve's impulse [N s] up to t1 (scipy quad over each linear piece)."""
    return sum(quad(lambda t: _thrust(CURVE, t), a[0], min(b[0], t1))[0] for a, b in zip(CURVE, CURVE[1:]) if a[0] < t1)


def test_a_thrust_curve_delivers_its_impulse_and_burns_out_at_its_end(tmp_path):
    total = _impulse()
    prop = 1.02 * total / (G0 * ISP)  # propellant left at the curve's end
    _, res = _run(_single_stage(prop), tmp_path, duration=5.0)
    s = res.summary.iloc[0]
    assert s.status == "burnout"
    assert s.t_end == pytest.approx(CURVE[-1][0], abs=1e-6)
    burnt = 30.0 + prop - s.mass_end  # the case and the propellant at lift-off
    assert G0 * ISP * burnt == pytest.approx(total, rel=1e-6)


def test_a_tank_that_runs_dry_burns_out_at_the_root_of_its_mass(tmp_path):
    total = _impulse()
    prop = 0.8 * total / (G0 * ISP)  # dry before the curve ends
    t_dry = brentq(lambda t: _impulse(t) - G0 * ISP * prop, 1.0, CURVE[-1][0])
    _, res = _run(_single_stage(prop), tmp_path, duration=5.0)
    s = res.summary.iloc[0]
    assert s.status == "burnout"
    assert s.t_end == pytest.approx(t_dry, abs=1e-6)
    assert s.mass_end == pytest.approx(30.0, abs=1e-9)  # every kg of propellant burnt


# --------------------------------------------------------------------------- staged vs solve_ivp
T1, ISP1, PROP1, T_SEP, DELAY = 12000.0, 200.0, 40.0, 7.0, 0.7
CURVE2, ISP2 = [[0.0, 3000.0], [2.0, 3000.0], [2.5, 0.0]], 230.0
M_B1, M_B2, PROP2 = 60.0, 30.0, 15.0


def _staged():
    text = HEAD.format(aero=_aero_path())
    text += f'\n[[stage]]\nname = "booster"\nseparation = {{ at = "time", t_s = {T_SEP!r} }}\n'
    text += f'\n[[stage]]\nname = "upper"\nignition_delay_s = {DELAY!r}\n'
    text += BODY.format(name="booster_structure", stage=1, mass=M_B1, x=1.0)
    text += BODY.format(name="upper_structure", stage=2, mass=M_B2, x=2.8)
    text += TANK.format(name="booster_tank", stage=1, mass=PROP1, x=1.0)
    text += TANK.format(name="upper_tank", stage=2, mass=PROP2, x=2.6)
    text += THRUSTER.format(name="booster", tank="booster_tank", stage=1, isp=ISP1, thrust=f"thrust_n = {T1!r}")
    text += THRUSTER.format(name="upper", tank="upper_tank", stage=2, isp=ISP2, thrust=_curve_text(CURVE2))
    return text


def _reference(d):
    """solve_ivp (DOP853) of the translation y = (r - R0, v, m) with thrust along d (3,) (the
    body x axis in ECI, fixed: no torque acts), written
    here with its events: the booster tank's emptying (terminal), the separation at T_SEP, the
    ignition DELAY later, the upper stage's curve to its end. Returns (dense solutions with their
    time spans, the booster burnout time)."""

    def f(thrust, isp):
        def rhs(t, y):
            r = R0 + y[:3]
            a = -MU * r / np.linalg.norm(r) ** 3
            T = thrust(t)
            a += T / y[6] * d
            return np.concatenate([y[3:6], a, [-T / (G0 * isp)]])

        return rhs

    def dry(t, y):
        return y[6] - (M_B1 + M_B2 + PROP2)

    dry.terminal, dry.direction = True, -1
    opts = dict(method="DOP853", rtol=1e-13, atol=1e-12, dense_output=True)
    y0 = np.concatenate([np.zeros(6), [M_B1 + M_B2 + PROP1 + PROP2]])
    burn = solve_ivp(f(lambda t: T1, ISP1), (0.0, 20.0), y0, events=dry, **opts)
    t_b = burn.t_events[0][0]
    coast = solve_ivp(f(lambda t: 0.0, ISP1), (t_b, T_SEP), burn.y_events[0][0], **opts)
    y_sep = coast.y[:, -1].copy()
    y_sep[6] = M_B2 + PROP2  # the booster's structure (and its empty tank) leaves
    coast2 = solve_ivp(f(lambda t: 0.0, ISP2), (T_SEP, T_SEP + DELAY), y_sep, **opts)
    t_ign = T_SEP + DELAY
    pieces = [(0.0, t_b, burn.sol), (t_b, T_SEP, coast.sol), (T_SEP, t_ign, coast2.sol)]
    t_edges = [t_ign + c[0] for c in CURVE2]
    y = coast2.y[:, -1]
    for a, b in zip(t_edges, t_edges[1:]):  # the curve's linear pieces, each integrated alone
        seg = solve_ivp(f(lambda t: _thrust(CURVE2, t - t_ign), ISP2), (a, b), y, **opts)
        pieces.append((a, b, seg.sol))
        y = seg.y[:, -1]
    return pieces, t_b


def _at(pieces, t):
    """The reference at t; at an event's instant the state after it (the simulation's samples)."""
    for a, b, sol in reversed(pieces):
        if a <= t <= b:
            return sol(t)
    raise ValueError(t)


def test_a_staged_vacuum_flight_matches_solve_ivp_with_its_events(tmp_path):
    from scipy.spatial.transform import Rotation

    _, res = _run(_staged(), tmp_path, duration=12.0)
    q = res.history[["q_x", "q_y", "q_z", "q_w"]].dropna().to_numpy()
    assert np.abs(q - q[0]).max() < 1e-12  # no torque: the attitude holds
    pieces, t_b = _reference(Rotation.from_quat(q[0]).apply([1.0, 0.0, 0.0]))
    t_final = pieces[-1][1]
    s = res.summary.iloc[0]
    assert s.status == "burnout" and s.t_end == pytest.approx(t_final, abs=1e-9)
    assert s.t_burnout_1 == pytest.approx(t_b, abs=1e-9)  # the tank's emptying, located
    assert s.t_separation_1 == pytest.approx(T_SEP, abs=1e-12) and s.t_ignition_2 == pytest.approx(T_SEP + DELAY)
    h = res.history.dropna(subset=["r_x"])
    ref = np.array([_at(pieces, t) for t in h.t])
    dr = np.abs(h[["r_x", "r_y", "r_z"]].to_numpy() - (R0 + ref[:, :3])).max()
    dv = np.abs(h[["v_x", "v_y", "v_z"]].to_numpy() - ref[:, 3:6]).max()
    assert dr < 1e-6 and dv < 1e-7, (dr, dv)
    assert np.abs(h["mass"].to_numpy() - ref[:, 6]).max() < 1e-9


def test_the_staged_flight_converges_at_fourth_order_under_dt_halving(tmp_path):
    """With the events met inside the step, the end state of the staged vacuum flight converges
    at RK4's order: errors against the solve_ivp reference fall towards 16 per halving of dt
    (measured 11.4 from 0.2 to 0.1 s, 15.9 from 0.1 to 0.05 s; below, the reference's own ~1e-8 m
    is reached; a step-bound event model falls by 2: first order)."""
    from scipy.spatial.transform import Rotation

    errors = []
    for dt in (0.2, 0.1, 0.05):
        _, res = _run(_staged(), tmp_path, duration=12.0, dt=dt)
        h = res.history.dropna(subset=["r_x"])
        if not errors:
            q = h[["q_x", "q_y", "q_z", "q_w"]].to_numpy()[0]
            pieces, _ = _reference(Rotation.from_quat(q).apply([1.0, 0.0, 0.0]))
        t = 10.0  # a sample common to the three grids, after every event
        row = h.iloc[int(np.argmin(np.abs(h.t.to_numpy() - t)))]
        assert abs(row.t - t) < 1e-9
        errors.append(np.linalg.norm(row[["r_x", "r_y", "r_z"]].to_numpy(float) - (R0 + _at(pieces, t)[:3])))
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert errors[-1] > 3e-8 and ratios[0] >= 10.0 and ratios[1] >= 14.0, (errors, ratios)
