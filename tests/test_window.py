"""The analysis window of the §6.2 peaks (issue 10): start and end conditions, peaks on its
edges flagged per member and quantity, both backends alike (parity case C of
tests/test_parity_simulation.py uses a window too)."""

import numpy as np
import pytest

from taichi_launch import api


def _run(**kw):
    s = api.make_setup(n_members=3, seed=[1, 2, 3], duration=6.0, decimation=1, history_members=[0, 1, 2], **kw)
    return api.run(s)


def test_a_peak_on_the_window_edge_is_flagged():
    """q_dyn grows all the way through a 6 s lift-off: its peak is the window's last step."""
    res = _run(window_start_q_dyn_pa=0.0)  # the whole flight above the airspeed gate
    s, h = res.summary, res.history
    assert s["q_dyn_on_edge"].all()
    assert np.allclose(s["q_dyn_t_max"], s["window_end_s"]) and np.allclose(s["window_end_s"], 6.0)
    for m, hm in h.groupby("member"):
        acc = hm[hm["airspeed"] >= 10.0]
        row = s.set_index("member").loc[m]
        assert row["window_start_s"] == pytest.approx(acc["t"].min())  # the first accumulated step
        assert row["q_dyn_max"] == pytest.approx(acc["q_dyn"].max(), rel=1e-12)


def test_window_conditions_bound_the_accumulated_steps():
    res = _run(window_start_q_dyn_pa=500.0, window_end_time_s=5.0)
    s, h = res.summary.set_index("member"), res.history
    for m, hm in h.groupby("member"):
        inside = hm[(hm["q_dyn"] >= 500.0).cummax() & (hm["t"] <= 5.0) & (hm["airspeed"] >= 10.0)]
        row = s.loc[m]
        assert row["window_start_s"] == pytest.approx(inside["t"].min())
        assert row["window_end_s"] == pytest.approx(inside["t"].max())
        assert row["n_steps"] == len(inside)
        for q, col in (("q_dyn", "q_dyn"), ("alpha", "alpha"), ("beta", "beta")):
            x = inside[col].abs().to_numpy()
            assert row[f"{q}_max"] == pytest.approx(x.max(), rel=1e-12)
            k = int(np.argmax(x))
            assert row[f"{q}_on_edge"] == (k in (0, len(x) - 1))


def test_a_window_that_never_opens_leaves_no_peaks():
    s = _run(window_start_mach=3.0).summary
    assert s["q_dyn_max"].isna().all() and (s["n_steps"] == 0).all() and not s["q_dyn_on_edge"].any()
    assert s["window_start_s"].isna().all()
