"""Stages and separation events (issue 14) on the numpy reference, with the two-stage test
vehicle (tests/data/two_stage.toml):

* momentum and mass bookkeeping through a separation with no impulse: the vehicle after plus
  the dropped stage moving with the pre-separation velocity carry the momentum of the same
  vehicle flown without the separation (1e-12 relative); mass non-increasing; centre of mass
  and inertia continuous except at the events (recomputed from the recorded tank masses and
  attached flags with the mass model);
* event times against independent calculations: the stage-1 burnout from the propellant mass,
  thrust and Isp; the stage-2 ignition from the separation and the coast delay and its burnout
  from its thrust curve's end; the fairing jettison from brentq on a spline of the recorded
  altitude; a time separation at the first step end at or after its time;
* the loader: a vehicle without stages is one stage; bad stage declarations are one-line errors
  naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import write_edited
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from taichi_launch import api
from taichi_launch.constants import G0
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.reference import simulation

HERE = Path(__file__).parent
TWO_STAGE = HERE / "data" / "two_stage.toml"
AERO = HERE.parent / "data" / "aero" / "tiny.csv"
DT = 1.0 / 60.0


def _variant(tmp: Path, name: str, *edits) -> Path:
    """A copy of the two-stage vehicle with text edits (old, new) and an absolute aero path."""
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', f'"{AERO}"')
    return write_edited(tmp / f"{name}.toml", text, edits)


#: extra history columns: each tank's propellant and each body's attached flag
EXTRA = tuple(S.Column(f"m_tank_{j}", "state", "m_tank", j, "kg") for j in range(2)) + tuple(
    S.Column(f"attached_{b}", "state", "attached", b, "-") for b in range(4)
)


def _run(vehicle, duration=11.0, **kw):
    setup = api.make_setup(
        vehicle, n_members=1, seed=1, duration=duration, turbulence="off", history_members=[0], decimation=1, **kw
    )
    with S.extended(history=EXTRA):
        res = api.run(setup, backend="numpy")
    return setup, res


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("staging")
    never = _variant(tmp, "never", ('separation = { at = "burnout" }', 'separation = { at = "time", t_s = 100.0 }'))
    return {"staged": _run(TWO_STAGE, stop_at_burnout=False), "unseparated": _run(never, duration=7.0)}


def test_momentum_and_mass_through_the_separation(flights):
    """The separation (at the booster's burnout, located inside its step: issue 27) applies no
    impulse: up to the last sample before it the run equals the unseparated one bit for bit, and
    at the first sample after it the momentum of the vehicle plus the dropped stage (at the same
    velocity) equals the whole's within what the different aerodynamic accelerations of the two
    over that part of the step can give."""
    setup, res = flights["staged"]
    _, ref = flights["unseparated"]
    t_sep = float(res.summary["t_separation_1"].iloc[0])
    h, h0 = res.history, ref.history
    k = int(np.floor(t_sep / DT))  # the last sample before the separation (off the grid)
    assert h.t.iloc[k] < t_sep < h.t.iloc[k + 1] and h0.t.iloc[k] == h.t.iloc[k]
    v = h[["v_x", "v_y", "v_z"]].to_numpy()
    v0 = h0[["v_x", "v_y", "v_z"]].to_numpy()
    np.testing.assert_array_equal(v[: k + 1], v0[: k + 1])
    veh = setup.vehicle
    dropped = sum(b.mass_kg for b in veh.bodies if b.stage == 1) + h0.m_tank_0.iloc[k + 1]  # the stage, as it left
    m_after, m_whole = h.mass.iloc[k + 1], h0.mass.iloc[k + 1]
    assert m_after + dropped == pytest.approx(m_whole, rel=1e-12)  # the mass is conserved
    # with no impulse the two velocities differ only by their aerodynamic accelerations (the
    # parts fly their own configurations) over the time since the separation
    fa = np.linalg.norm(h[["fa_x", "fa_y", "fa_z"]].to_numpy()[k + 1])
    fa0 = np.linalg.norm(h0[["fa_x", "fa_y", "fa_z"]].to_numpy()[k + 1])
    bound = 1.5 * (h.t.iloc[k + 1] - t_sep) * (fa / m_after + fa0 / m_whole)
    assert np.linalg.norm(v[k + 1] - v0[k + 1]) <= bound, (np.linalg.norm(v[k + 1] - v0[k + 1]), bound)
    assert h.mass.iloc[k] - h.mass.iloc[k + 1] > 60.0  # the booster structure (60 kg) left
    dm = np.diff(h.mass.to_numpy())
    assert (dm <= 0.0).all()  # mass non-increasing


def _mass_props(setup, h):
    sys = S.build_system(setup)
    members = setup.members.take(np.zeros(len(h), dtype=np.int64))
    m_tank = h[["m_tank_0", "m_tank_1"]].to_numpy()
    attached = h[[f"attached_{b}" for b in range(4)]].to_numpy().astype(np.int64)
    return simulation.mass_properties(sys, members, m_tank, attached)


def test_centre_of_mass_and_inertia_continuous_except_at_events(flights):
    setup, res = flights["staged"]
    h = res.history
    m, r_cm, inertia = _mass_props(setup, h)
    np.testing.assert_allclose(m, h.mass.to_numpy(), rtol=1e-14)  # the recorded mass is the model's
    d_cm = np.linalg.norm(np.diff(r_cm, axis=0), axis=1)
    d_I = np.abs(np.diff(inertia[:, 1, 1]))
    s = res.summary.iloc[0]
    # the jump into the first sample after each event (events inside the step: issue 27)
    events = {int(np.ceil(s[c] / DT)) - 1 for c in ("t_separation_1", "t_jettison_fairing")}
    calm = np.setdiff1d(np.arange(d_cm.size), list(events))
    for k in events:
        assert d_cm[k] > 20 * d_cm[calm].max()
        assert d_I[k] > 20 * d_I[calm].max()
    assert d_cm[calm].max() < 2e-3  # [m per step]: the tanks draining


def test_event_times_against_independent_calculations(flights):
    setup, res = flights["staged"]
    s = res.summary.iloc[0]
    veh = setup.vehicle
    booster, upper = veh.thrusters
    t_empty = veh.tanks[0].mass0_kg * G0 * booster.isp_s / booster.curve_thrust_n[0]  # 6.537 s
    assert s.t_burnout_1 == pytest.approx(t_empty, abs=1e-9)  # located inside its step (issue 27)
    assert s.t_separation_1 == s.t_burnout_1  # at burnout
    assert s.t_ignition_1 == 0.0
    assert s.t_ignition_2 == pytest.approx(s.t_separation_1 + 0.7, abs=1e-12)
    t_end2 = s.t_ignition_2 + upper.curve_t_s[-1]  # the curve's end, timed from the ignition
    assert s.t_burnout_2 == pytest.approx(t_end2, abs=1e-9)
    h = res.history
    thrust = h.thrust.to_numpy()
    t = h.t.to_numpy()
    assert (thrust[(t >= s.t_separation_1) & (t < s.t_ignition_2 - 1e-9)] == 0.0).all()  # the coast
    assert (thrust[(t >= s.t_ignition_2 + DT) & (t < t_end2 - DT)] > 0.0).all()
    spline = CubicSpline(t, h.altitude.to_numpy())
    t_300 = brentq(lambda x: spline(x) - 300.0, 0.0, 5.0)
    assert s.t_jettison_fairing == pytest.approx(t_300, abs=1e-6)  # the spline's own error: ~1e-8 s
    assert s.stage_end == 2 and s.status == "ok" and s.phase_end == 0  # coasting after the burnout


def test_time_separation_cuts_the_burn(tmp_path):
    p = _variant(tmp_path, "cut", ('separation = { at = "burnout" }', 'separation = { at = "time", t_s = 4.01 }'))
    _, res = _run(p, duration=5.0)
    s = res.summary.iloc[0]
    assert s.t_separation_1 == pytest.approx(4.01, abs=1e-12)  # a known time: the step is split there
    assert np.isnan(s.t_burnout_1)  # cut off while burning
    h = res.history
    k = int(np.ceil(s.t_separation_1 / DT))  # the first sample after the separation
    # between samples k-1 and k the booster burns to 4.01 s, then leaves with its propellant; the
    # upper stage coasts to its ignition at 4.71 s: the mass drops by the structure and all the
    # booster's propellant at sample k-1
    assert h.mass.iloc[k - 1] - h.mass.iloc[k] == pytest.approx(60.0 + h.m_tank_0.iloc[k - 1], rel=1e-12)
    assert h.m_tank_0.iloc[k] == 0.0 and h.m_tank_0.iloc[k - 1] > 5.0


def test_single_stage_vehicles_are_one_stage():
    v = load_vehicle(HERE.parent / "data" / "vehicles" / "reference_launcher.toml")
    assert v.n_stages == 1 and all(b.stage == 1 and b.jettison is None for b in v.bodies)
    sys = S.build_system(api.make_setup(n_members=1, duration=1.0))
    assert not sys.vehicle.staged
    assert not any(k.startswith(("stage", "jettison")) for k in S.runtime_constants(sys))


BAD = {
    "stage without mass": (
        ('name = "upper"\n', 'name = "upper"\n[[stage]]\nname = "third"\n'),
        "stage[2]",
        "a stage with mass",
    ),
    "missing stage": (('name = "payload"\nstage = 2', 'name = "payload"\nstage = 3'), "body[2].stage", "1..2"),
    "unknown at": (('at = "burnout"', 'at = "apogee"'), "stage[0].separation.at", "one of"),
    "separation on the last stage": (
        ("ignition_delay_s = 0.7\n", 'ignition_delay_s = 0.7\nseparation = { at = "burnout" }\n'),
        "stage[1].separation",
        "no separation on the last stage",
    ),
    "delay on stage 1": (
        ('name = "booster"\n', 'name = "booster"\nignition_delay_s = 1.0\n'),
        "stage[0].ignition_delay_s",
        "no ignition delay on stage 1",
    ),
    "thruster of another stage": (
        ('tank = "upper_tank"\nstage = 2', 'tank = "upper_tank"\nstage = 1'),
        "thruster[1].stage",
        "the stage of its tank",
    ),
    "jettison at burnout": (('at = "altitude_above", m = 300.0', 'at = "burnout"'), "body[3].jettison.at", "one of"),
    "event without its value": (
        ('at = "altitude_above", m = 300.0', 'at = "altitude_above"'),
        "body[3].jettison.m",
        "required",
    ),
}


@pytest.mark.parametrize("case", [c for c in BAD if BAD[c][1] is not None])
def test_bad_stage_declarations_are_one_line_errors(tmp_path, case):
    edit, key, words = BAD[case]
    path = _variant(tmp_path, "bad", edit)
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and err.value.column == key, msg
    assert words in msg, msg


def test_overlapping_stage_times_are_an_error(tmp_path):
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', f'"{AERO}"')
    text = text.replace('separation = { at = "burnout" }', 'separation = { at = "time", t_s = 5.0 }')
    text = text.replace(
        'name = "upper"\nignition_delay_s = 0.7\n',
        'name = "upper"\nignition_delay_s = 0.7\nseparation = { at = "time", t_s = 5.5 }\n',
    )
    text = text.replace('name = "payload"\nstage = 2', 'name = "payload"\nstage = 3')
    text += '\n[[stage]]\nname = "third"\n'
    path = tmp_path / "overlap.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:  # stage 2 separates at 5.5 s but ignites at 5.7 s
        load_vehicle(path)
    assert err.value.column == "stage[1].separation.t_s" and "a time > 5.7" in str(err.value), str(err.value)
    path.write_text(text.replace("t_s = 5.5", "t_s = 6.0"))
    assert load_vehicle(path).n_stages == 3
