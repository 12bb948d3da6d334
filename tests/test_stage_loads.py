"""Loads per stage (issue 14) on the numpy reference, with the two-stage test vehicle
(tests/data/two_stage.toml), turbulence on, every step recorded:

* the per-stage peaks, their times, altitudes and Mach numbers and the RMS equal a recomputation
  from the full-rate history split at the separation time (stage 1: t < t_separation_1; stage
  2, its coast before the ignition included: t >= t_separation_1), over the accumulated steps
  (the analysis window, airspeed at least the gate);
* the whole-flight peak is the max over the stages (exact), its time that of the stage with the
  max, the whole-flight mean square the count-weighted mean of the stages';
* a vehicle of one stage has no per-stage columns; the columns' units.

Kernel parity of these columns: tests/test_parity_staging.py (every summary column).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.analysis import export
from taichi_launch.core import finalize as F
from taichi_launch.core import system as S

HERE = Path(__file__).parent
TWO_STAGE = HERE / "data" / "two_stage.toml"
N = 4

#: the history column of each QUANTITY
SOURCE = S.QUANTITY_HISTORY


@pytest.fixture(scope="module")
def flight():
    setup = api.make_setup(
        TWO_STAGE,
        n_members=N,
        seed=np.arange(N, dtype=np.uint64) + 3,
        duration=12.0,
        turbulence="milspec",
        k_sigma=np.linspace(0.8, 1.2, N),
        history_members=np.arange(N),
        decimation=1,
        stop_at_burnout=False,
        window_start_q_dyn_pa=0.0,  # the whole flight (the tiny vehicle stays far below 20 kPa)
        window_end_q_dyn_pa=0.0,
        window_stage_settle_s=0.0,  # every step after the separation (the settling: test_parity_staging)
    )
    return setup, api.run(setup, backend="numpy")


def test_every_quantity_has_a_history_column_of_its_unit():
    assert list(SOURCE) == list(S.QUANTITIES)
    assert all(S.HISTORY_UNITS[SOURCE[q]] == S.QUANTITY_UNITS[q] for q in S.QUANTITIES)


def test_per_stage_loads_equal_the_history_split_at_the_separation(flight):
    setup, res = flight
    s, hist = res.summary, res.history
    gate = S.build_system(setup).num.gate_airspeed
    assert (s["stage_end"] == 2).all() and s["t_separation_1"].notna().all()
    for i in range(N):
        row = s.iloc[i]
        h = hist[hist["member"] == row["member"]]
        acc = (h["t"] >= row["window_start_s"]) & (h["t"] <= row["window_end_s"]) & (h["airspeed"] >= gate)
        parts = {1: acc & (h["t"] < row["t_separation_1"]), 2: acc & (h["t"] >= row["t_separation_1"])}
        for k, part in parts.items():
            seg = h[part]
            assert len(seg) > 50, (i, k)  # both stages fly a real part of the window
            assert row[f"q_dyn_max_stage{k}"] > 0.0
            for q in S.QUANTITIES:
                x = np.abs(seg[SOURCE[q]].to_numpy())
                j = int(np.argmax(x))  # the first max, as the strict ">" of the accumulators
                assert row[f"{q}_max_stage{k}"] == x[j], (i, k, q)
                assert row[f"{q}_t_max_stage{k}"] == seg["t"].iloc[j], (i, k, q)
                assert row[f"{q}_h_max_stage{k}"] == seg["altitude"].iloc[j], (i, k, q)
                assert row[f"{q}_mach_max_stage{k}"] == seg["mach"].iloc[j], (i, k, q)
                rms = np.sqrt(np.sum(x * x) / x.size)
                assert abs(row[f"{q}_rms_stage{k}"] - rms) <= 1e-12 * rms, (i, k, q)
        assert res.raw.stage_loads["count"][i].tolist() == [int(parts[1].sum()), int(parts[2].sum())]


def test_whole_flight_peak_is_the_max_over_the_stages(flight):
    _, res = flight
    s = res.summary
    count = res.raw.stage_loads["count"]
    np.testing.assert_array_equal(count.sum(axis=1), s["n_steps"].to_numpy())
    for q in S.QUANTITIES:
        per = np.stack([s[f"{q}_max_stage{k}"].to_numpy() for k in (1, 2)], axis=1)
        np.testing.assert_array_equal(per.max(axis=1), s[f"{q}_max"].to_numpy(), err_msg=q)
        k = np.argmax(per, axis=1) + 1
        t_k = np.array([s[f"{q}_t_max_stage{kk}"].iloc[i] for i, kk in enumerate(k)])
        np.testing.assert_array_equal(t_k, s[f"{q}_t_max"].to_numpy(), err_msg=q)
        ms = sum(count[:, kk - 1] * s[f"{q}_rms_stage{kk}"].to_numpy() ** 2 for kk in (1, 2)) / count.sum(axis=1)
        np.testing.assert_allclose(np.sqrt(ms), s[f"{q}_rms"].to_numpy(), rtol=1e-12, err_msg=q)
    # the split is not trivial: the stages' peaks differ and each lies in its own stage's time
    assert (s["q_dyn_max_stage1"] != s["q_dyn_max_stage2"]).all()
    assert (s["q_dyn_t_max_stage1"] < s["t_separation_1"]).all()
    assert (s["q_dyn_t_max_stage2"] >= s["t_separation_1"]).all()


def test_one_stage_vehicle_has_no_per_stage_columns():
    setup = api.make_setup(HERE.parent / "data" / "vehicles" / "tiny_test_vehicle.toml", n_members=2, duration=0.5)
    res = api.run(setup, backend="numpy")
    assert not S.build_system(setup).vehicle.staged
    assert res.raw.stage_loads == {}
    assert not [c for c in res.summary.columns if "_stage" in c]


def test_units_of_the_per_stage_columns():
    assert export.column_unit("q_dyn_max_stage2") == "Pa"
    assert export.column_unit("alpha_rms_stage1") == "rad"
    assert export.column_unit("f_y_t_max_stage3") == "s"
    assert export.column_unit("beta_h_max_stage1") == "m"
    assert export.column_unit("q_alpha_tot_mach_max_stage2") == "-"
    assert F.stage_load_unit("q_dyn_max_stagex") is None and F.stage_load_unit("mass_max_stage1") is None


def test_report_stage_peak_table_equals_recomputation(flight):
    from taichi_launch.analysis import report
    from taichi_launch.analysis import statistics as st

    _, res = flight
    s = res.summary
    table = report.stage_peak_table(s, ("q_dyn", "alpha"))
    assert table["stage"].tolist() == [1, 1, 2, 2] and (table["n"] == N).all()
    factor = st.display_value("q_dyn")[1]
    row = table.iloc[2]  # stage 2, q_dyn
    assert row["median"] == pytest.approx(np.median(s["q_dyn_max_stage2"]) * factor, rel=1e-12)
    assert row["max"] == pytest.approx(s["q_dyn_max_stage2"].max() * factor, rel=1e-12)
    assert row["median t of peak [s]"] == pytest.approx(np.median(s["q_dyn_t_max_stage2"]), rel=1e-12)
    assert row["median RMS"] == pytest.approx(np.median(s["q_dyn_rms_stage2"]) * factor, rel=1e-12)
    one = s[[c for c in s.columns if "_stage" not in c]]
    assert report.stage_peak_table(one, ("q_dyn",)).empty
