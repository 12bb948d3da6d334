"""Parity (issue 14): the Taichi staging twins against the numpy reference at random inputs, and
the whole simulation of the two-stage test vehicle (tests/data/two_stage.toml) on both backends:
statuses, stages, phases and event times identical, every summary value and history sample to
1e-9 relative. Two compile-time variants: A separation at burnout and a fairing jettisoned above
an altitude (stop at the last stage's burnout); B separation when q_dyn falls below 90 kPa after
the burnout and a fairing jettisoned at a time, flown to the end of the run."""

from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from test_parity_simulation import (
    _close,
    assert_runs_agree,
)  # statuses; 1e-9 relative, or of the column's scale near zero

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.kernels import staging as ks
from taichi_launch.kernels.backend import Session
from taichi_launch.reference import staging as ref

TWO_STAGE = Path(__file__).parent / "data" / "two_stage.toml"


@ti.kernel
def _probe(
    t: ti.types.ndarray(dtype=ti.f64, ndim=1),
    t_start: ti.types.ndarray(dtype=ti.f64, ndim=1),
    h: ti.types.ndarray(dtype=ti.f64, ndim=1),
    q: ti.types.ndarray(dtype=ti.f64, ndim=1),
    q_max: ti.types.ndarray(dtype=ti.f64, ndim=1),
    armed: ti.types.ndarray(dtype=ti.i32, ndim=1),
    burning: ti.types.ndarray(dtype=ti.i32, ndim=1),
    thrust: ti.types.ndarray(dtype=ti.f64, ndim=1),
    tau: ti.types.ndarray(dtype=ti.f64, ndim=1),
    lit: ti.types.ndarray(dtype=ti.i32, ndim=1),
    due: ti.types.ndarray(dtype=ti.i32, ndim=2),
    out: ti.types.ndarray(dtype=ti.i32, ndim=1),
):
    for i in range(t.shape[0]):
        tau[i], lit[i] = ks.burn_clock(t[i], t_start[i])
        due[i, 0] = ks.event_due(0, 5.0, t[i], h[i], q[i], q_max[i], armed[i])
        due[i, 1] = ks.event_due(1, 5.0, t[i], h[i], q[i], q_max[i], armed[i])
        due[i, 2] = ks.event_due(2, 500.0, t[i], h[i], q[i], q_max[i], armed[i])
        due[i, 3] = ks.event_due(3, 2000.0, t[i], h[i], q[i], q_max[i], armed[i])
        out[i] = ks.burnt_out(burning[i], thrust[i])


def test_staging_twins_agree(ti_cpu, rng):
    n = 2000
    t = rng.uniform(0.0, 10.0, n)
    t_start = np.where(rng.random(n) < 0.2, np.nan, rng.uniform(0.0, 10.0, n))
    h = rng.uniform(0.0, 1000.0, n)
    q = rng.uniform(0.0, 4000.0, n)
    q_max = np.maximum(q, rng.uniform(0.0, 4000.0, n))
    armed = rng.integers(0, 2, n).astype(np.int32)
    burning = rng.integers(0, 2, n).astype(np.int32)
    thrust = np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.0, 1e4, n))
    tau, lit, due, out = np.zeros(n), np.zeros(n, np.int32), np.zeros((n, 4), np.int32), np.zeros(n, np.int32)
    _probe(t, t_start, h, q, q_max, armed, burning, thrust, tau, lit, due, out)
    want_tau, want_lit = ref.burn_clock(t, t_start)
    np.testing.assert_array_equal(tau, want_tau)
    np.testing.assert_array_equal(lit.astype(bool), want_lit)
    assert want_lit.sum() > 100 and (~want_lit).sum() > 100
    for kind, value in enumerate((5.0, 5.0, 500.0, 2000.0)):
        want = ref.event_due(kind, value, t, h, q, q_max, armed.astype(bool))
        np.testing.assert_array_equal(due[:, kind].astype(bool), want)
        assert 0 < want.sum() < n  # both outcomes occur
    np.testing.assert_array_equal(out.astype(bool), ref.burnt_out(burning, thrust))


def _variant_b(tmp):
    text = TWO_STAGE.read_text()
    text = text.replace('separation = { at = "burnout" }', 'separation = { at = "q_dyn_below", pa = 90000.0 }')
    text = text.replace('jettison = { at = "altitude_above", m = 300.0 }', 'jettison = { at = "time", t_s = 4.0 }')
    text = text.replace('"../../data/aero/tiny.csv"', repr(str(TWO_STAGE.parents[2] / "data" / "aero" / "tiny.csv")))
    text = text.replace("'", '"')
    p = tmp / "two_stage_b.toml"
    p.write_text(text)
    return p


def _setup(vehicle, **kw):
    n = 16
    g = np.random.default_rng(14)
    return api.make_setup(
        vehicle,
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=12.0,
        turbulence="milspec",
        k_sigma=g.uniform(0.7, 1.3, n),
        thrust_scale=g.uniform(0.9, 1.1, n),
        isp_scale=g.uniform(0.95, 1.05, n),
        history_members=np.arange(0, n, 3),
        decimation=1,
        window_start_q_dyn_pa=0.0,  # the whole flight: the tiny vehicle never reaches 20 kPa
        window_end_q_dyn_pa=0.0,
        **kw,
    )


@pytest.fixture(scope="module")
def pairs(ti_cpu, tmp_path_factory):
    session = Session("cpu")
    out = {}
    for name, setup in (
        ("A", _setup(TWO_STAGE)),
        ("B", _setup(_variant_b(tmp_path_factory.mktemp("b")), stop_at_burnout=False)),
    ):
        out[name] = (api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=session))
    return out


EVENTS = ("stage_end", "phase_end", "t_ignition_1", "t_ignition_2", "t_burnout_1", "t_burnout_2", "t_separation_1")


@pytest.mark.parametrize("name", ["A", "B"])
def test_statuses_stages_and_event_times_identical(pairs, name):
    ref_res, ker = pairs[name]
    assert list(ker.summary["status"]) == list(ref_res.summary["status"])
    for col in EVENTS + ("t_jettison_fairing",):
        np.testing.assert_array_equal(ker.summary[col].to_numpy(), ref_res.summary[col].to_numpy(), err_msg=col)
    s = ref_res.summary
    assert (s["stage_end"] == 2).all() and s["t_separation_1"].notna().all()  # every member staged
    assert s["t_ignition_2"].notna().all() and s["t_jettison_fairing"].notna().all()
    assert s["t_separation_1"].nunique() > 1  # the dispersions move the events
    if name == "A":
        assert (s["status"] == "burnout").all() and s["t_burnout_2"].notna().all()
    else:
        assert (s["status"] == "ok").all() and (s["t_separation_1"] > s["t_burnout_1"]).all()


@pytest.mark.parametrize("name", ["A", "B"])
def test_every_summary_value_and_history_sample_agrees(pairs, name):
    ref_res, ker = pairs[name]
    assert_runs_agree(ref_res, ker)


@pytest.mark.parametrize("name", ["A", "B"])
def test_per_stage_loads_agree(pairs, name):
    """The loads per stage (issue 14): every <q>*_stage<k> column of both stages on both backends
    (1e-9 relative), the per-stage step counts identical."""
    ref_res, ker = pairs[name]
    cols = [c for c in ref_res.summary.columns if c.endswith(("_stage1", "_stage2"))]
    assert len(cols) == 2 * 5 * len(S.QUANTITIES)
    assert cols == [c for c in ker.summary.columns if c.endswith(("_stage1", "_stage2"))]
    np.testing.assert_array_equal(ker.raw.stage_loads["count"], ref_res.raw.stage_loads["count"])
    assert (ref_res.raw.stage_loads["count"] > 0).all()
    for col in cols:
        assert ref_res.summary[col].notna().all(), col
        ok = _close(ker.summary[col], ref_res.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref_res.summary[col][~ok].head())


@pytest.mark.parametrize("name", ["A", "B"])
def test_the_window_skips_the_settling_after_separation_and_ignition(pairs, name):
    """window.stage_settle_s (2 s by default): no step within 2 s after the separation or the
    upper stage's ignition is accumulated, found again in the full-rate histories."""
    ref_res, _ = pairs[name]
    s, h = ref_res.summary.set_index("member"), ref_res.history
    for q in ("alpha", "q_dyn", "f_n"):
        t = s[f"{q}_t_max_stage2"]
        ok = t.notna()
        assert ok.any()
        assert (t[ok] >= s["t_separation_1"][ok] + 2.0 - 1e-9).all(), q
    for member, hm in h.groupby("member"):
        row = s.loc[member]
        flying = hm[(hm.t >= row.window_start_s) & (hm.t <= row.window_end_s) & (hm.airspeed >= 10.0)]
        t_sep, t_ign = row.t_separation_1, row.t_ignition_2
        settling = ((flying.t >= t_sep) & (flying.t - t_sep < 2.0)) | ((flying.t >= t_ign) & (flying.t - t_ign < 2.0))
        # a step exactly 2 s after an event is on the boundary: t_k - t_event rounds either way
        edge = (np.abs(flying.t - t_sep - 2.0) < 1e-9) | (np.abs(flying.t - t_ign - 2.0) < 1e-9)
        assert settling.sum() > 60
        assert len(flying) - settling.sum() - edge.sum() <= row.n_steps <= len(flying) - settling.sum()
