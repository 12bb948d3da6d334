"""The loads of a loads review (issue 26) and the default analysis window.

F_z, the resultant normal force F_n (with its clock angle), the aerodynamic moments about the
moment reference point and the load factors are declared once (system.QUANTITY_DECL) and
accumulated by both backends: their peaks equal a recomputation from the full-rate histories of
the same members (every step recorded), agree with the binned envelopes, and the kernel equals
numpy to 1e-9. The default window opens at q_dyn = 20 kPa (tower cleared) and closes for good once
q_dyn falls below 10 kPa; both edges are found again in the histories.
"""

from __future__ import annotations

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.core import system as S

pytestmark = pytest.mark.slow

#: history column (signed) of each quantity
Q_COLUMN = S.QUANTITY_HISTORY


@pytest.fixture(scope="module")
def runs(ti_cpu):
    """Three members of the reference launcher, 32 s, every step recorded, the DEFAULT window
    (20 kPa at about 22.6 s) and the tower at 60 m."""
    setup = api.make_setup(
        n_members=3,
        seed=11,
        duration=32.0,
        decimation=1,
        turbulence="milspec",
        k_sigma=np.array([1.0, 0.7, 1.3]),
        k_e=np.array([1.0, 2.0, 3.0]),
        history_members=[0, 1, 2],
        tower_height_m=60.0,
    )
    return setup, api.run(setup, backend="taichi"), api.run(setup, backend="numpy")


def _window_steps(setup, h, row):
    return h[(h.t >= row.window_start_s) & (h.t <= row.window_end_s) & (h.airspeed >= setup.gate_airspeed)]


def test_the_default_window_opens_at_20_kpa_after_the_tower(runs):
    setup, tk, _ = runs
    for member, h in tk.history.groupby("member"):
        row = tk.summary.set_index("member").loc[member]
        first = h[(h.q_dyn >= 20e3) & (h.airspeed >= setup.gate_airspeed)].t.min()
        assert row.window_start_s == first and 18.0 < first < 30.0
        assert row.window_start_s > row.t_tower  # no peak from before tower clearance
        assert row.window_end_s == h.t.max()  # q_dyn stays above 10 kPa to the end of this run
        for q in Q_COLUMN:
            assert row[f"{q}_t_max"] >= row.window_start_s


def test_peaks_equal_a_recomputation_from_full_rate_histories(runs):
    setup, tk, _ = runs
    for member, h in tk.history.groupby("member"):
        row = tk.summary.set_index("member").loc[member]
        w = _window_steps(setup, h, row)
        assert len(w) == row.n_steps > 400
        for q, col in Q_COLUMN.items():
            x = np.abs(w[col].to_numpy())
            assert row[f"{q}_max"] == x.max(), q  # exactly: the same numbers, max taken here
            assert row[f"{q}_t_max"] == w.t.to_numpy()[np.argmax(x)], q
        # the resultant and the moments from their components, computed here
        np.testing.assert_allclose(w.f_n, np.hypot(w.fa_y, w.fa_z), rtol=1e-15)
        np.testing.assert_allclose(row.m_n_max, np.hypot(w.m_mrp_y, w.m_mrp_z).max(), rtol=1e-15)
        np.testing.assert_allclose(row.n_lat_max, np.hypot(w.n_y, w.n_z).max(), rtol=1e-15)
        at = w.iloc[int(np.argmax(w.f_n.to_numpy()))]
        assert row.f_n_clock == pytest.approx(np.arctan2(at.fa_y, at.fa_z), abs=1e-15)
        assert row.f_n_max >= max(row.f_y_max, row.f_z_max)
        # the axial load factor over the whole flight (every running step, not the window)
        running = h[h.t < row.t_end + 1e-9]
        assert row.max_n_x == running.n_x.max() and row.t_max_n_x == running.t.to_numpy()[np.argmax(running.n_x)]


def test_peaks_agree_with_the_binned_envelopes(runs):
    _, tk, _ = runs
    env = tk.envelopes
    for member, e in env[env.axis == "time"].groupby("member"):
        row = tk.summary.set_index("member").loc[member]
        for q in ("f_z", "f_n", "m_n", "n_lat", "q_alpha_tot"):
            top = np.nanmax(np.maximum(np.abs(e[f"{q}_max"]), np.abs(e[f"{q}_min"])))
            assert top == row[f"{q}_max"], q


def test_kernel_equals_numpy(runs):
    _, tk, npy = runs
    a, b = tk.summary, npy.summary
    for q in S.QUANTITIES:
        for col in (f"{q}_max", f"{q}_rms"):
            np.testing.assert_allclose(a[col], b[col], rtol=1e-9, atol=0, err_msg=col)
        np.testing.assert_allclose(a[f"{q}_t_max"], b[f"{q}_t_max"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.f_n_clock, b.f_n_clock, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.max_n_x, b.max_n_x, rtol=1e-9)
    np.testing.assert_array_equal(a.t_max_n_x, b.t_max_n_x)
    np.testing.assert_array_equal(a.window_start_s, b.window_start_s)


def test_the_window_closes_when_q_falls_below_its_end_gate(ti_cpu):
    """A window from 2 kPa (end gate 1 kPa by default): the sounding of a coasting body that
    slows down closes it for good, found again in the history."""
    setup = api.make_setup(
        n_members=1,
        seed=3,
        duration=40.0,
        dt=0.05,  # the window's logic, not the step's accuracy: 800 numpy steps, not 2,400
        decimation=1,
        turbulence="off",
        thrust=False,
        aero=True,
        v0=(250.0, 0.0, 0.0),
        elevation_deg=80.0,
        history_members=[0],
        window_start_q_dyn_pa=2000.0,
    )
    res = api.run(setup, backend="numpy")
    row, h = res.summary.iloc[0], res.history
    below = h[(h.t > row.window_start_s) & (h.q_dyn < 1000.0)]
    assert len(below) and row.window_end_s == h[h.t < below.t.min()].t.max()


def test_an_end_gate_above_the_start_gate_is_refused():
    with pytest.raises(ValueError, match="end_q_dyn .* must be below start_q_dyn"):
        api.make_setup(n_members=1, duration=1.0, window_start_q_dyn_pa=5000.0, window_end_q_dyn_pa=8000.0)


def test_clock_summary_against_hand_cases():
    from taichi_launch.analysis.report import clock_summary

    c = clock_summary(np.radians([170.0, -170.0, 180.0, np.nan]))  # around +-180 deg: the mean is 180
    assert c["n"] == 3 and abs(abs(c["mean_deg"]) - 180.0) < 1e-9 and c["within_45"] == 1.0
    assert c["R"] == pytest.approx((1.0 + 2.0 * np.cos(np.radians(10.0))) / 3.0, rel=1e-12)
    opposite = clock_summary(np.radians([0.0, 180.0]))
    assert opposite["R"] == pytest.approx(0.0, abs=1e-12)
    assert clock_summary([np.nan]) is None
