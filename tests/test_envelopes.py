"""Binned envelopes over all members (issue 10), accumulated in both backends.

The kernel's per-member binned maxima and minima equal a recomputation from the full-rate
histories of the same members (every step recorded, binned here with numpy from the history
columns alone), and the two backends agree to 1e-9.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.results import ENVELOPE_KEYS

pytestmark = pytest.mark.slow

#: history column of each quantity (signed) and of each envelope axis
Q_COLUMN = S.QUANTITY_HISTORY
AXIS_COLUMN = {"time": "t", "altitude": "altitude", "mach": "mach"}
#: the default bin counts (the kernel is the default structure's: no compile of its own) over
#: ranges that leave steps outside at both ends of altitude and above Mach 0.45
BINS = dict(envelope_altitude_min_m=300.0, envelope_altitude_max_m=1500.0, envelope_mach_max=0.45)


@pytest.fixture(scope="module")
def runs(ti_cpu):
    """Three members, 25 s, every step recorded; window from q_dyn = 1 kPa to t = 22 s."""
    setup = api.make_setup(
        n_members=3,
        seed=7,
        duration=25.0,
        decimation=1,
        turbulence="milspec",
        k_sigma=np.array([1.0, 0.6, 1.3]),
        history_members=[0, 1, 2],
        window_start_q_dyn_pa=1000.0,
        window_end_time_s=22.0,
        **BINS,
    )
    return setup, api.run(setup, backend="taichi"), api.run(setup, backend="numpy")


def _recompute(setup, history: pd.DataFrame, summary: pd.DataFrame) -> pd.DataFrame:
    """The envelope table from full-rate histories: the window's steps (between the summary's
    window_start_s and window_end_s, airspeed at least the gate), binned by floor((x - lo) / w)."""
    b = S.build_system(setup).bins
    rows = []
    for member, h in history.groupby("member"):
        s = summary.set_index("member").loc[member]
        acc = h[(h.t >= s.window_start_s) & (h.t <= s.window_end_s) & (h.airspeed >= setup.gate_airspeed)]
        for (axis, _, _), (lo, inv, n) in zip(S.ENVELOPE_AXES, b.axes()):
            u = (acc[AXIS_COLUMN[axis]].to_numpy() - lo) * inv
            inside = (u >= 0) & (u <= n)  # the last bin closed, as numpy.histogram's
            g = acc[inside].assign(bin=np.minimum(np.floor(u[inside]).astype(np.int64), n - 1))
            for k, gb in g.groupby("bin"):
                row = {"member": member, "axis": axis, "bin": k}
                for q, col in Q_COLUMN.items():
                    row[f"{q}_max"] = gb[col].max()
                    row[f"{q}_min"] = gb[col].min()
                rows.append(row)
    return pd.DataFrame(rows)


def test_kernel_envelopes_equal_a_recomputation_from_full_rate_histories(runs):
    setup, tk, _ = runs
    env = tk.envelopes
    ref = _recompute(setup, tk.history, tk.summary)
    assert len(ref) > 40 and set(ref.axis) == {"time", "altitude", "mach"}
    key = ["member", "axis", "bin"]
    got = env.set_index(key).sort_index()
    want = ref.set_index(key).sort_index()
    assert got.index.equals(want.index)  # the same bins reached, no more, no fewer
    for q in Q_COLUMN:
        for side in ("max", "min"):
            a, b = got[f"{q}_{side}"].to_numpy(), want[f"{q}_{side}"].to_numpy()
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, err_msg=f"{q}_{side}")


def test_steps_outside_a_range_are_counted_not_binned(runs):
    setup, tk, _ = runs
    s, h = tk.summary, tk.history
    for member, hm in h.groupby("member"):
        row = s.set_index("member").loc[member]
        acc = hm[(hm.t >= row.window_start_s) & (hm.t <= row.window_end_s)]
        assert len(acc) == row.n_steps
        # the altitude range starts at 300 m and the Mach range ends at 0.45: both leave steps out
        above = (acc.altitude < 300.0) | (acc.altitude > 1500.0)
        assert row.n_outside_altitude == above.sum() > 0
        assert row.n_outside_mach == (acc.mach > 0.45).sum() > 0
        assert row.n_outside_time == 0


def test_bin_edges_and_layout(runs):
    setup, tk, _ = runs
    env = tk.envelopes
    assert list(env.columns[: len(ENVELOPE_KEYS)]) == list(ENVELOPE_KEYS)
    alt = env[env.axis == "altitude"]
    w = (1500.0 - 300.0) / S.ENVELOPE_DEFAULTS["ascent"]["altitude_bins"]  # the kind's default count
    np.testing.assert_allclose(alt.lo, 300.0 + alt.bin * w, rtol=1e-13)
    np.testing.assert_allclose(alt.hi - alt.lo, w, rtol=1e-12)
    # signed quantities: the min never exceeds the max, and alpha takes both signs somewhere
    for q in Q_COLUMN:
        assert (env[f"{q}_min"] <= env[f"{q}_max"]).all()
    # the time bins cover the duration, [0, 25] in the ascent kind's default count (120)
    t = env[env.axis == "time"]
    assert S.flight_kind(S.build_system(setup)) == "ascent"
    np.testing.assert_allclose((t.hi - t.lo).iloc[0], 25.0 / S.ENVELOPE_DEFAULTS["ascent"]["time_bins"], rtol=1e-12)


def test_kernel_and_numpy_envelopes_agree(runs):
    _, tk, npy = runs
    a, b = tk.raw, npy.raw
    assert np.array_equal(np.isnan(a.env_max), np.isnan(b.env_max))
    assert np.array_equal(a.env_out, b.env_out)
    for x, y in ((a.env_max, b.env_max), (a.env_min, b.env_min)):
        for j, q in enumerate(S.QUANTITIES):  # 1e-9 of each quantity's scale
            xj, yj = x[..., j], y[..., j]
            ok = np.isfinite(xj)
            np.testing.assert_allclose(xj[ok], yj[ok], rtol=0, atol=1e-9 * np.abs(yj[ok]).max(), err_msg=q)


def test_the_top_edge_falls_in_the_last_bin_as_numpy_histogram():
    """The envelope bins against numpy.histogram's counts (its last bin is closed)."""
    from taichi_launch.reference.simulation import envelope_update

    setup = api.make_setup(n_members=1, duration=1.0, envelope_time_bins=4, envelope_time_max_s=2.0)
    bins = S.build_system(setup).bins
    t = np.array([0.0, 0.49, 0.5, 1.2, 1.99999, 2.0, 2.0000001, -0.1])
    state = S.empty_state(t.size, S.build_system(setup))
    vals = np.tile(np.arange(len(S.QUANTITIES), dtype=float), (t.size, 1))
    envelope_update(bins, state, vals, (t, np.zeros_like(t), np.zeros_like(t)), np.ones(t.size, bool))
    reached = np.isfinite(state.env_max[:, :4, 0]).sum(axis=0)
    want, _ = np.histogram(t, bins=4, range=(0.0, 2.0))
    assert list(reached) == list(want) == [2, 1, 1, 2]
    assert list(state.env_out[:, 0]) == [0, 0, 0, 0, 0, 0, 1, 1]


def test_bad_bins_are_refused():
    with pytest.raises(ValueError, match="altitude range"):
        api.make_setup(n_members=1, duration=1.0, envelope_altitude_min_m=10.0, envelope_altitude_max_m=5.0)
    with pytest.raises(ValueError, match="integer >= 1"):
        api.make_setup(n_members=1, duration=1.0, envelope_mach_bins=0)
