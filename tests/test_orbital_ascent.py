"""Orbital ascents (issue 26): the flight kind, where each clamp flag first acts, the envelope
bins resized to the members' reach, and the whole_ascent campaign's insertion columns and report.

References: the stage masses of the Vega-class vehicle file read here with tomllib (Tsiolkovsky by
hand), the history's own altitude column and the atmosphere table's top (first flagged step), a
direct accumulation on the coarse grid (the merged envelopes), and two-body formulas written here
(vis-viva, angular momentum) for the insertion orbits of the campaign.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest
from conftest import REPO
from test_shipped_windows import check_loads_inside_the_window

from taichi_launch import api, results
from taichi_launch.analysis import export
from taichi_launch.analysis import statistics as st
from taichi_launch.batch import config as campaign_config
from taichi_launch.batch import run as campaign
from taichi_launch.constants import G0, MU_E, R_EQ
from taichi_launch.core import finalize as F
from taichi_launch.core import system as S

DATA = REPO / "data"


def _system(name, *overrides):
    c = campaign_config.load_campaign(REPO / "campaigns" / f"{name}.toml", overrides=list(overrides))
    return S.build_system(c.setup())


def test_flight_kind_from_the_vehicle_and_the_run():
    """whole_ascent (Vega-class, to the last burnout) is orbital; its first 120 s, the default
    campaign and the unguided sounding rocket are not; the kinds' envelope grids follow."""
    wa = _system("whole_ascent")
    assert S.flight_kind(wa) == "orbital"
    assert S.flight_kind(_system("whole_ascent", "simulation.duration_s=120")) == "ascent"
    assert S.flight_kind(_system("default")) == "ascent"
    assert S.flight_kind(_system("sounding_rocket")) == "unguided"
    # the default window closes in the sensible atmosphere (q_dyn < 10 kPa): the ascent grid
    assert wa.bins.n_h / wa.bins.h_inv == pytest.approx(100e3)
    # the whole flight's window: the orbital grid, 0-1000 km and Mach up to the bound of a bound
    # orbit over US76's smallest speed of sound
    wa = _system("whole_ascent", "window.start_q_dyn_pa=0", "window.end_q_dyn_pa=0")
    h_top = wa.bins.n_h / wa.bins.h_inv
    m_top = wa.bins.n_m / wa.bins.m_inv
    assert h_top == pytest.approx(1000e3)
    a_min = 274.0  # US76: 186.87 K at 84.85-86 km -> 274.1 m/s
    assert m_top == pytest.approx(math.ceil((math.sqrt(2 * MU_E / R_EQ) + 7.292115e-5 * (R_EQ + 1e6)) / a_min), abs=1)
    assert wa.bins.n_t / wa.bins.t_inv == pytest.approx(1800.0)  # the duration
    # an explicit [envelopes] key wins over the kind's default
    own = _system("whole_ascent", "envelopes.altitude_max_m=600000", "envelopes.altitude_bins=30")
    assert (own.bins.n_h, own.bins.n_h / own.bins.h_inv) == (30, pytest.approx(600e3))


def test_stage_delta_v_by_hand_from_the_vehicle_file():
    raw = tomllib.loads((DATA / "vehicles" / "vega_class.toml").read_text())
    bodies = [(b.get("stage", 1), b["mass_kg"]) for b in raw["body"]]
    tanks = [(t.get("stage", 1), t["propellant_mass_kg"]) for t in raw["tank"]]
    isp = {th.get("stage", 1): th["isp_s"] for th in raw["thruster"]}
    want = []
    for k in range(1, 5):
        m0 = sum(m for s, m in bodies + tanks if s >= k)
        mp = sum(m for s, m in tanks if s == k)
        want.append(G0 * isp[k] * math.log(m0 / (m0 - mp)))
    got = S.stage_delta_v(_system("whole_ascent"))
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert sum(want) > math.sqrt(MU_E / R_EQ)  # why whole_ascent is orbital


def test_first_flagged_step_is_where_the_altitude_leaves_the_tables():
    """A vertical climb through 1,000 km: the atmosphere table ends there (the wind profile far
    below), so its first flagged step is the first history sample above the table's top
    (decimation 1), and no step below it is flagged."""
    setup = api.make_setup(
        DATA / "vehicles" / "tiny_test_vehicle.toml",
        DATA / "wind" / "moderate_ned.csv",
        n_members=2,
        duration=1.0,
        h_m=999_950.0,
        elevation_deg=90.0,
        v0=(600.0, 0.0, 0.0),
        decimation=1,
        history_members=[0, 1],
    )
    res = api.run(setup, backend="numpy")
    top = setup.atm.h_max
    assert top == 1000e3
    wind_top = float(setup.wind.altitude_m[-1])
    for m, g in res.history.groupby("member"):
        row = res.summary.set_index("member").loc[m]
        above = g[g["altitude"] > top]
        assert len(above) > 0 and (g["altitude"] <= top).any()  # it does cross the top in the run
        assert row["atm_clamp_t_first"] == above["t"].iloc[0]
        assert row["atm_clamp_h_first"] == above["altitude"].iloc[0]
        assert row["atm_clamp_mach_first"] == above["mach"].iloc[0]
        assert row["n_atm_clamp"] == len(above)  # flagged from there on, every step
        w = g[g["altitude"] > wind_top]
        assert row["wind_clamp_t_first"] == w["t"].iloc[0]
        assert row["n_tvc_saturated"] == 0 and np.isnan(row["tvc_saturated_t_first"])
    for name in results.FLAG_COUNTERS:  # units for export
        stem = name.removeprefix("n_")
        assert [export.column_unit(f"{stem}_{s}") for s in ("t_first", "h_first", "mach_first")] == ["s", "m", "-"]


def test_merged_envelopes_equal_a_direct_accumulation_on_the_coarse_grid():
    """resize_envelopes on 40 time bins merged 4 at a time gives exactly what the run accumulates
    on 10 bins of the same range (a max of maxima, a min of minima), and trims to the reach."""
    common = dict(n_members=3, duration=2.0, v0=(50.0, 0.0, 0.0), turbulence="milspec", envelope_time_max_s=2.0)
    common["window_start_q_dyn_pa"] = 0.0  # the whole flight: 2 s stay below 20 kPa
    fine = api.run(api.make_setup(envelope_time_bins=40, **common), backend="numpy").envelopes
    coarse = api.run(api.make_setup(envelope_time_bins=10, **common), backend="numpy").envelopes
    merged, cover = st.resize_envelopes(fine, target=10)
    got = merged[merged["axis"] == "time"].sort_values(["member", "bin"]).reset_index(drop=True)
    want = coarse[coarse["axis"] == "time"].sort_values(["member", "bin"]).reset_index(drop=True)
    assert len(got) == len(want) == 3 * 10
    for c in want.columns:
        if c == "axis":
            continue
        np.testing.assert_allclose(got[c].to_numpy(dtype=float), want[c].to_numpy(dtype=float), rtol=1e-12, atol=1e-12)
    t = cover.set_index("axis").loc["time"]
    assert (t["merge"], t["bins_shown"], t["grid_bins_reached"]) == (4, 10, 40)
    # the other axes: trimmed to the bins reached, nothing reached left out, no empty end bin
    for axis in ("altitude", "mach"):
        a, m = fine[fine["axis"] == axis], merged[merged["axis"] == axis]
        assert m["lo"].min() == a["lo"].min() and m["hi"].max() == a["hi"].max()
        for q in results.QUANTITIES:
            assert m[f"{q}_max"].max() == a[f"{q}_max"].max() and m[f"{q}_min"].min() == a[f"{q}_min"].min()
        assert set(m["bin"]) == set(range(int(m["bin"].max()) + 1))


# --------------------------------------------------------------------------- end to end (taichi)


def _top_third_filled(out_dir, summary):
    """The report's shown bins per axis: every bin reached by a member, the top third included,
    and the top shown edge at the members' reach; no window step outside the grid."""
    for axis in ("time", "altitude", "mach"):
        bands = pd.read_csv(out_dir / "tables" / f"envelope_bands_{axis}.csv")
        b = bands[bands["quantity"] == "q_dyn"].sort_values("bin")
        assert (b["n"] > 0).all()
        assert list(b["bin"]) == list(range(len(b)))  # contiguous, nothing empty
        assert b["bin"].max() >= 3  # whole_ascent: its ~60 s window in 15 s bins of the 1,800 s run
        assert int(summary[f"n_outside_{axis}"].sum()) == 0


@pytest.mark.slow
def test_whole_ascent_campaign_has_insertion_columns_and_report(tmp_path, monkeypatch):
    """whole_ascent at 2 members on the Taichi backend (~1,510 s, ~91,000 steps each): the insertion
    columns for every member, consistent with two-body formulas written here, the target errors,
    the report's insertion block and orbit figure, envelopes covering the reach. The report's
    flight products come from the run's own Campaign: the folder's is not loaded again (that
    read the vehicle and checked the members a second time, and repeated the vehicle's warning)."""
    c = campaign_config.load_campaign(
        REPO / "campaigns" / "whole_ascent.toml", overrides=["campaign.members=2", "outputs.history_members=2"]
    )
    out = tmp_path / "wa"
    reloads = []
    real = campaign.load_folder_campaign
    monkeypatch.setattr(campaign, "load_folder_campaign", lambda d: reloads.append(d) or real(d))
    run = campaign.run_campaign(c, out, backend="taichi")
    assert reloads == []
    s = run.summary
    assert len(s) == 2 and (s["status"] == "burnout").all()
    for col in F.INSERTION_UNITS:
        assert col in s and s[col].notna().all()
        assert export.column_unit(col) == F.INSERTION_UNITS[col]
    assert s["insertion_cutoff"].all() and (s["stage_end"] == 4).all()
    check_loads_inside_the_window(s)  # issue 26: the shipped campaign's window
    r = s[["insertion_r_x", "insertion_r_y", "insertion_r_z"]].to_numpy()
    v = s[["insertion_v_x", "insertion_v_y", "insertion_v_z"]].to_numpy()
    rr, vv = np.linalg.norm(r, axis=1), np.linalg.norm(v, axis=1)
    a = 1.0 / (2.0 / rr - vv**2 / MU_E)  # vis-viva
    h = np.linalg.norm(np.cross(r, v), axis=1)
    e = np.sqrt(1.0 - h**2 / (MU_E * a))
    np.testing.assert_allclose(s["orbit_a"], a, rtol=1e-9)
    # near-circular (e ~ 5e-6): sqrt(1 - h^2 / (mu a)) cancels, so an absolute tolerance (1e-9: 7 mm)
    np.testing.assert_allclose(s["orbit_e"], e, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(s["orbit_perigee_altitude"], a * (1 - e) - R_EQ, rtol=1e-9)
    np.testing.assert_allclose(s["orbit_apogee_altitude"], a * (1 + e) - R_EQ, rtol=1e-9)
    np.testing.assert_allclose(s["insertion_altitude"], rr - R_EQ, rtol=1e-12)
    # issue 27: closed-loop guidance to Vega VV07's 695 km, 98.2 deg orbit (docs/campaigns.md)
    assert (s["insertion_speed"].between(7.45e3, 7.55e3)).all()
    assert (s["insertion_altitude"].between(690e3, 700e3)).all()
    assert (np.abs(s["insertion_fpa"]) < np.radians(0.05)).all()
    assert s["orbit_reached"].all()
    assert (s["orbit_reached"] == (s["orbit_perigee_altitude"] > S.ORBIT_PERIGEE_MIN_M)).all()
    np.testing.assert_allclose(s["insertion_perigee_error"], s["orbit_perigee_altitude"] - 695e3, rtol=1e-12)
    assert (np.abs(s["insertion_perigee_error"]) < 2e3).all()
    assert (np.abs(s["insertion_apogee_error"]) < 2e3).all()
    # clamp flags: the ascent stays below the atmosphere table's, the wind profile's and the aero
    # table's tops (1,000 km, 1,000 km, Mach 30), so none
    for flag in ("atm", "wind", "aero"):
        assert (s[f"n_{flag}_clamp"] == 0).all() and s[f"{flag}_clamp_h_first"].isna().all(), flag
    md = (out / "report.md").read_text()
    assert "## Insertion state and orbit" in md and "figures/orbit_scatter.png" in md
    assert (out / "figures" / "orbit_scatter.png").stat().st_size > 0
    assert f"Reached orbit (e < 1 and a perigee above 150 km): {int(s['orbit_reached'].sum())} of 2" in md
    assert "Target orbit (closed-loop upper-stage guidance" in md and "Insertion errors against the target" in md
    errs = pd.read_csv(out / "tables" / "insertion_errors.csv").set_index("quantity")
    p99 = np.percentile(np.abs(s["insertion_apogee_error"]) * 1e-3, 99)
    assert errs.loc["apogee altitude error", "P99 |error|"] == pytest.approx(p99, rel=1e-9)
    stats = pd.read_csv(out / "tables" / "insertion_statistics.csv").set_index("quantity")
    assert stats.loc["inertial speed", "P50"] == pytest.approx(np.median(vv) * 1e-3, rel=1e-9)
    flags = pd.read_csv(out / "tables" / "flags.csv").set_index("flag")
    assert flags.loc["n_atm_clamp", "members flagged"] == 0
    assert flags.loc["n_atm_clamp", "flagged steps (total)"] == 0
    assert "n_atm_clamp in" not in md
    _top_third_filled(out, s)
    alt = pd.read_csv(out / "tables" / "envelope_bands_altitude.csv")
    # km: the default window closes once q_dyn < 10 kPa, in the first stage's flight (~30 km)
    assert 20 < alt["hi"].max() < 60


@pytest.mark.slow
def test_default_campaign_envelopes_cover_their_reach(tmp_path):
    """The default campaign (16 members, taichi): no window step outside the ascent kind's grid, and
    the bins shown (resized to the reach) all reached, the top third included; not orbital."""
    c = campaign_config.load_campaign(REPO / "campaigns" / "default.toml", overrides=["campaign.members=16"])
    run = campaign.run_campaign(c, tmp_path / "default", backend="taichi", build_report=False)
    assert "orbit_e" not in run.summary  # not an orbital flight
    check_loads_inside_the_window(run.summary)  # issue 26: the shipped campaign's window
    envelopes = pd.read_parquet(tmp_path / "default" / "envelopes.parquet")
    merged, cover = st.resize_envelopes(envelopes, run.summary["member"])
    for axis in ("time", "altitude", "mach"):
        assert int(run.summary[f"n_outside_{axis}"].sum()) == 0
        b = st.binned_bands(merged, axis, "q_dyn").sort_values("bin")
        assert (b["n"] > 0).all() and list(b["bin"]) == list(range(len(b))) and len(b) >= 20
        reach = envelopes[envelopes["axis"] == axis]
        assert b["hi"].max() == reach["hi"].max() and b["lo"].min() == reach["lo"].min()
    alt = cover.set_index("axis").loc["altitude"]
    assert 20e3 < alt["reach_hi"] < 60e3  # where q_dyn falls below 10 kPa (the window's end), inside the grid
