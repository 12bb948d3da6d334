"""Per-phase time steps (issue 27 item 4, docs/models/events.md "Per-phase time steps").

* Parity: the two-stage test vehicle (tests/data/two_stage.toml, flown to the end of the run
  after its burnout) with two phases of different steps (a coast at 4 base steps, the upper
  stage's burn at 2) on both backends: the same grid (every history time identical), statuses
  and event times identical, every summary value and history sample within 1e-9.
* Time-weighted RMS and envelopes: a known signal accumulated on a non-uniform grid gives the
  RMS of its time integral (written here) and the binned max/min of the signal.
* An event inside a long step: the staged vacuum flight of tests/test_events.py at a 0.5 s
  schedule over a 0.05 s base: the tank's emptying (bisection), the time separation and the
  last burnout against the solve_ivp reference with its events.
* The schedule's checks: a dt_s that is not a whole number of base steps, or neither a
  divisor nor a multiple of the controller period, is refused naming the entry.
"""

from pathlib import Path

import numpy as np
import pytest
from test_parity_simulation import assert_runs_agree  # 1e-9 relative, or of the column's scale

from taichi_launch import api
from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.kernels.backend import Session
from taichi_launch.reference import simulation as sim

TWO_STAGE = Path(__file__).parent / "data" / "two_stage.toml"
BASE = 1.0 / 60.0
SCHEDULE = [{"coast": True, "dt_s": 4 * BASE}, {"stage": 2, "coast": False, "dt_s": 2 * BASE}]


def _setup(schedule, n=6, **kw):
    g = np.random.default_rng(27)
    return api.make_setup(
        TWO_STAGE, n_members=n, seed=g.integers(0, 2**63, n, dtype=np.uint64), duration=12.0, dt=BASE,
        turbulence="milspec", k_sigma=g.uniform(0.7, 1.3, n), thrust_scale=g.uniform(0.9, 1.1, n),
        history_members=np.arange(n), decimation=1, window_start_q_dyn_pa=0.0, window_end_q_dyn_pa=0.0,
        stop_at_burnout=False, dt_schedule=schedule, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def pair(ti_cpu):
    setup = _setup(SCHEDULE)
    return api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=Session("cpu"))


def test_the_schedule_is_the_same_in_both_twins(pair):
    ref, ker = pair
    t_ref, t_ker = ref.history["t"].to_numpy(), ker.history["t"].to_numpy()
    np.testing.assert_array_equal(t_ker, t_ref)  # one grid, the same on both backends
    h = ref.history[ref.history.member == 0].dropna(subset=["r_x"])
    steps = np.round(np.diff(h.t.to_numpy()) / BASE, 9)
    assert set(np.unique(steps)) >= {1.0, 2.0, 4.0}  # the base, the burn's and the coast's steps
    s = ref.summary
    assert (s["status"] == "ok").all() and s["t_ignition_2"].notna().all() and s["t_burnout_2"].notna().all()
    uniform = int(round(12.0 / BASE))
    assert (s["member_steps_end"] < 0.8 * uniform).all(), s["member_steps_end"]  # fewer steps than 720
    np.testing.assert_array_equal(ker.summary["member_steps_end"], s["member_steps_end"])
    np.testing.assert_array_equal(ker.summary["status"], s["status"])
    for col in ("t_burnout_1", "t_separation_1", "t_ignition_2", "t_burnout_2", "t_jettison_fairing"):
        np.testing.assert_array_equal(ker.summary[col].to_numpy(), s[col].to_numpy(), err_msg=col)


def test_every_summary_value_and_history_sample_agrees(pair):
    ref, ker = pair
    assert_runs_agree(ref, ker)
    np.testing.assert_allclose(ker.raw.env_max, ref.raw.env_max, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ker.raw.env_min, ref.raw.env_min, rtol=1e-9, atol=1e-12)


def test_the_step_is_never_coarser_than_a_member_asks():
    """The campaign's step is the minimum over its live members: a member whose stage-2 burn
    asks for 2 base steps keeps the grid at 2 while another coasts (4)."""
    setup = _setup(SCHEDULE, n=2)
    sys = S.build_system(setup)
    state = S.initial_state(setup, sys)
    live = np.ones(2, dtype=bool)
    state.stage = np.array([2, 2])
    state.t_stage_start = np.array([0.0, 5.0])  # member 0 burning (stage 2 lit), member 1 not yet lit: coast
    assert list(S.phase_ticks(sys.num.schedule, *sim.member_phase(sys, state, 1.0)[:3])) == [2, 4]
    assert sim.schedule_tick(sys, None, state, 60, live) == 62
    assert sim.schedule_tick(sys, None, state, 61, live) == 62  # back onto the multiples of the step
    state.t_stage_start = np.array([3.01, 5.0])  # both coasting, the first ignition at 3.01 s (tick 180.6)
    assert sim.schedule_tick(sys, None, state, 176, live) == 180  # the coast's 4 steps
    assert sim.schedule_tick(sys, None, state, 180, live) == 181  # clipped at the tick after the ignition


def test_time_weighted_rms_and_envelopes_of_a_known_signal():
    """x(t) = A(t) sin(2 pi t) with A = 1 on [0, 1), 2 on [1, 3), sampled every 0.01 s on [0, 1)
    and every 0.05 s on [1, 3) (each sample held over its step): the RMS is that of the time
    integral, sqrt((1/2 * 1 + 4/2 * 2) / 3) = sqrt(1.5) (each uniform piece covers whole periods,
    where the sampled sin^2 sums exactly to half the samples), not the mean over samples
    (sqrt((100/2 + 40 * 2) / 140) = 0.964); the time bins' max and min are the amplitudes."""
    setup = _setup([], n=1, envelope_time_bins=6, envelope_time_max_s=3.0)
    sys = S.build_system(setup)
    state = S.initial_state(setup, sys)
    t = np.concatenate([np.arange(100) * 0.01, 1.0 + np.arange(40) * 0.05])
    dt = np.diff(np.append(t, 3.0))
    j = S.QUANTITIES.index("q_dyn")
    on = np.ones(1, dtype=bool)
    for tk, dk in zip(t, dt):
        x = (1.0 if tk < 1.0 else 2.0) * np.sin(2 * np.pi * tk)
        out = {q.source: np.zeros(1) if q.component is None else np.zeros((1, 3)) for q in S.QUANTITY_DECL}
        out.update(q_dyn=np.array([x]), mach=np.zeros(1), env={"h": np.zeros(1)})
        sim._accumulate(sys, state, out, tk, on, on, dk)
    raw = F.count_weighted(state.sumsq, state.w_acc, state.count)
    rms = np.sqrt(raw[0, j] / state.count[0])
    assert state.count[0] == 140 and state.w_acc[0] * sys.num.dt == pytest.approx(3.0, abs=1e-12)
    assert rms == pytest.approx(np.sqrt(1.5), rel=1e-12)
    assert abs(rms - np.sqrt((50 + 80) / 140)) > 0.2  # what an unweighted mean would give
    hi, lo = state.env_max[0, :6, j], state.env_min[0, :6, j]  # the time axis' 6 bins of 0.5 s
    np.testing.assert_allclose(hi[[0, 2, 4]], [1.0, 2.0, 2.0], atol=1e-12)  # the sampled quarter periods
    np.testing.assert_allclose(lo[[1, 3, 5]], [-1.0, -2.0, -2.0], atol=1e-12)


def test_an_event_lands_inside_a_long_step(tmp_path):
    """The staged vacuum flight (tests/test_events.py) on a 0.05 s base with every phase at
    0.5 s: the booster's emptying found by bisection inside a 0.5 s step at solve_ivp's root
    within 1e-9 s, the time separation within 1e-12 s, the upper stage's burnout at its curve's
    end within 1e-9 s, in about a tenth of the base steps."""
    from scipy.spatial.transform import Rotation
    from test_events import DELAY, T_SEP, _reference, _run, _staged

    _, res = _run(_staged(), tmp_path, duration=12.0, dt=0.05, dt_schedule=[{"dt_s": 0.5}])
    s = res.summary.iloc[0]
    h = res.history.dropna(subset=["r_x"])
    steps = np.diff(h.t.to_numpy())
    clipped = np.isclose(h.t.to_numpy()[:-1], 7.5) | np.isclose(h.t.to_numpy()[:-1], T_SEP + DELAY)
    assert np.allclose(steps[~clipped], 0.5) and clipped.sum() == 2  # 0.5 s but where the ignition clips
    q = h[["q_x", "q_y", "q_z", "q_w"]].to_numpy()[0]
    pieces, t_b = _reference(Rotation.from_quat(q).apply([1.0, 0.0, 0.0]))
    assert 1e-3 < t_b % 0.5 < 0.5 - 1e-3  # inside a long step
    assert s.status == "burnout" and s.t_end == pytest.approx(pieces[-1][1], abs=1e-9)
    assert s.t_burnout_1 == pytest.approx(t_b, abs=1e-9)
    assert s.t_separation_1 == pytest.approx(T_SEP, abs=1e-12) and s.t_ignition_2 == pytest.approx(T_SEP + DELAY)
    assert s.member_steps_end <= int(np.ceil(s.t_end / 0.5)) + 1


@pytest.mark.parametrize(
    "entry, message",
    [
        ({"dt_s": 0.025}, "whole number >= 1 of simulation.dt_s"),
        ({"dt_s": 3 * BASE}, "divisor or a multiple of the controller period"),
    ],
)
def test_a_bad_schedule_is_refused_naming_its_entry(entry, message, tmp_path):
    aero = repr(str(TWO_STAGE.parents[2] / "data" / "aero" / "tiny.csv"))
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', aero)
    text = text.replace("'", '"').replace("[control]\n", "[control]\nperiod_s = 0.06666666666666667\n")  # 4 steps
    path = tmp_path / "two_stage_period.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"simulation\.dt_schedule\[1\]\.dt_s: expected .*" + message):
        S.build_system(
            api.make_setup(path, n_members=1, duration=1.0, dt=BASE, dt_schedule=[{"dt_s": 2 * BASE}, entry])
        )
