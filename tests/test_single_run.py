"""Single runs that show their work (issue 26, part 6): progress of `simulate` and `replay` on
stderr (none with -q), the window and the member's peaks printed, and trajectory figures that
shade the analysis window, mark each peak and take their angle axes from the window's data."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pandas as pd
import pytest
from conftest import REPO

from taichi_launch import cli
from taichi_launch.analysis import plots, statistics
from taichi_launch.batch import run as camp
from taichi_launch.batch.config import load_campaign
from taichi_launch.core import system

DEG = math.degrees(1.0)


def fabricated(t_end=30.0, dt=0.1):
    """One member's history: alpha -90 deg at lift-off decaying (-90 exp(-t / 2) deg) plus a
    4.6 deg bump at 24.5 s; beta the same decay; q_dyn rising; the other panels smooth."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    alpha = np.radians(-90.0 * np.exp(-t / 2.0) + 4.6 * np.exp(-(((t - 24.5) / 0.8) ** 2)))
    beta = np.radians(-60.0 * np.exp(-t / 2.0) - 1.0 * np.sin(t / 3.0))
    h = pd.DataFrame(
        {
            "member": 0,
            "t": t,
            "altitude": 50.0 * t**2,
            "mach": 0.03 * t,
            "q_dyn": 40.0 * t**2,
            "alpha": alpha,
            "beta": beta,
            "fa_y": 1e3 * np.sin(t),
            "gimbal_pitch": np.radians(0.1 * np.sin(t)),
            "gimbal_yaw": np.radians(0.05 * np.cos(t)),
        }
    )
    win = (t >= 10.0) & (t <= t_end)
    k = int(np.argmax(np.abs(alpha) * win))
    summary = pd.DataFrame(
        {
            "member": [0],
            "window_start_s": [10.0],
            "window_end_s": [t_end],
            "alpha_max": [abs(alpha[k])],
            "alpha_t_max": [t[k]],
            "q_dyn_max": [h["q_dyn"].iloc[-1]],
            "q_dyn_t_max": [t_end],
        }
    )
    return h, summary


def _xspan(patch) -> tuple[float, float]:
    x = patch.get_patch_transform().transform(patch.get_path().vertices)[:, 0]
    return float(x.min()), float(x.max())


def test_figure_shades_the_window_marks_peaks_and_sets_angle_limits_from_the_window(tmp_path):
    h, s = fabricated()
    fig, marks = plots.trajectory_figure(h, s, "fabricated")
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    assert marks["windows"] == [(0, 10.0, 30.0)]
    for ax in fig.axes:  # every panel shades the window, 10 to 30 s
        spans = [_xspan(p) for p in ax.patches]
        assert spans and all(a == pytest.approx(10.0) and b == pytest.approx(30.0) for a, b in spans), ax.get_ylabel()
    # the alpha peak: a marker at its time, at +4.6 deg (the sign of the sample there)
    a_ax = axes["alpha [deg]"]
    markers = [ln for ln in a_ax.lines if ln.get_marker() == "o"]
    assert len(markers) == 1
    assert markers[0].get_xdata()[0] == pytest.approx(s["alpha_t_max"][0])
    assert markers[0].get_ydata()[0] == pytest.approx(s["alpha_max"][0] * DEG)
    assert s["alpha_max"][0] * DEG == pytest.approx(4.6, abs=0.05) and s["alpha_t_max"][0] == pytest.approx(24.5)
    # its axis from the window's samples with a margin, not from -90 deg at t = 0
    lo, hi = a_ax.get_ylim()
    inside = h.loc[h["t"] >= 10.0, "alpha"].to_numpy() * DEG
    assert lo <= inside.min() and hi >= inside.max() and hi >= 4.6
    span = inside.max() - inside.min()
    assert hi - lo <= span * (1 + 2 * plots.ANGLE_MARGIN) + 1e-9 or hi - lo <= span + 2 * plots.ANGLE_MARGIN_DEG + 1e-9
    assert lo > -5.0  # -90 deg is off scale ...
    assert marks["clipped"]["alpha"][0] == pytest.approx(-90.0)  # ... and said so
    notes = [t.get_text() for t in a_ax.texts if "off scale" in t.get_text()]
    assert notes and "-90" in notes[0] and "deg" in notes[0]
    # beta has no peak in the summary: no marker, but its axis too comes from the window
    assert not [ln for ln in axes["beta [deg]"].lines if ln.get_marker() == "o"]
    assert axes["beta [deg]"].get_ylim()[0] > -10.0
    # a non-angle panel keeps its full range; the q_dyn peak is marked at the end
    q_ax = axes["q_dyn [kPa]"]
    assert q_ax.get_ylim()[0] <= 0.0 and "q_dyn" not in marks["limits"]
    qm = [ln for ln in q_ax.lines if ln.get_marker() == "o"]
    assert qm and qm[0].get_xdata()[0] == pytest.approx(30.0) and qm[0].get_ydata()[0] == pytest.approx(36.0)
    plots._pyplot().close(fig)
    # without a summary nothing is marked and the page is drawn as before
    fig, marks = plots.trajectory_figure(h, None)
    assert marks == {"windows": [], "peaks": [], "limits": {}, "clipped": {}}
    assert min(fig.axes[3].get_ylim()) < -80.0
    plots._pyplot().close(fig)
    assert plots.trajectory_page(h, tmp_path / "t.png", "fabricated", summary=s).stat().st_size > 10_000


def test_simulate_prints_progress_on_stderr_and_the_window_with_its_table(tmp_path, capsys):
    out = tmp_path / "sim"
    window = ["--window-start-time", "1", "--window-start-q", "0", "--window-start-mach", "0"]
    window += ["--window-start-height", "0", "--gate-airspeed", "10"]  # not the defaults, which may change
    assert cli.main(["simulate", "--duration", "3", *window, "--out", str(out)]) == 0
    got = capsys.readouterr()
    assert "simulate: 1 member(s) x 3 s of flight on the numpy reference" in got.err
    assert re.search(r"simulate: 3 of 3 s of flight \(100 %\), [0-9.]+ s so far", got.err), got.err
    assert "simulate: done in" in got.err
    s = pd.read_parquet(out / "summary.parquet")
    a, b = s["window_start_s"][0], s["window_end_s"][0]
    assert 1.0 <= a < b <= 3.0
    line = [ln for ln in got.out.splitlines() if ln.startswith("window:")]
    assert len(line) == 1 and line[0].startswith(
        f"window: t = {a:.1f}-{b:.1f} s (opens at the first step with t >= 1 s and airspeed >= 10 m/s"
    )
    assert (out / "trajectory.png").stat().st_size > 10_000
    # -q: no progress, no messages
    assert cli.main(["simulate", "--duration", "1", "-q", "--out", str(tmp_path / "quiet")]) == 0
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A finished numpy campaign of 2 members x 2.5 s whose window opens at t = 1 s."""
    d = tmp_path_factory.mktemp("single")
    path = d / "two.toml"
    path.write_text(
        textwrap.dedent(f"""
        [campaign]
        members = 2
        seed = 3
        [vehicle]
        file = "{REPO}/data/vehicles/reference_launcher.toml"
        [environment]
        wind_file = "{REPO}/data/wind/jetstream_ned.csv"
        [turbulence]
        model = "milspec"
        [simulation]
        duration_s = 2.5
        gate_airspeed_mps = 10.0
        [window]
        start_time_s = 1.0
        start_q_dyn_pa = 0.0
        start_mach = 0.0
        start_height_m = 0.0
        [outputs]
        decimation = 1
        """)
    )
    camp.run_campaign(load_campaign(path), d / "out", backend="numpy", show_progress=False)
    return d / "out"


def test_replay_prints_progress_the_window_and_every_peak(folder, tmp_path, capsys):
    dest = tmp_path / "replay"
    assert cli.main(["replay", str(folder), "--member", "1", "--out", str(dest)]) == 0
    got = capsys.readouterr()
    assert f"replay: member 1 of {folder} alone, 2.5 s of flight on the numpy reference" in got.err
    assert re.search(r"replay member 1: 2\.5 of 2\.5 s of flight \(100 %\)", got.err), got.err
    row = pd.read_parquet(folder / "summary.parquet").set_index("member").loc[1]
    a, b = row["window_start_s"], row["window_end_s"]
    assert 1.0 <= a < b <= 2.5
    assert f"window: t = {a:.1f}-{b:.1f} s (opens at the first step with t >= 1 s and airspeed >= 10 m/s" in got.out
    lines = {ln.split()[0]: ln.split() for ln in got.out.splitlines() if ln.startswith("  ") and "quantity" not in ln}
    assert set(lines) == set(system.QUANTITIES)  # every declared quantity, none hard-coded
    for q in system.QUANTITIES:
        unit, factor = statistics.display_value(q)
        cells = lines[q]
        assert float(cells[1]) == pytest.approx(row[f"{q}_max"] * factor, rel=1e-4), q
        n_unit = len(unit.split())
        assert " ".join(cells[2 : 2 + n_unit]) == unit
        t = float(cells[2 + n_unit])
        assert t == pytest.approx(row[f"{q}_t_max"], abs=0.006) and a <= t <= b
        assert cells[-1] == ("yes" if row[f"{q}_on_edge"] else "no")
    assert (dest / "trajectory.png").stat().st_size > 10_000
    assert cli.main(["replay", str(folder), "--member", "0", "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_the_time_left_excludes_the_compile_before_the_first_report(caplog):
    """RunProgress's estimate: a fake clock where the first window (with the kernel's compile)
    takes 20 s and every later 10 % of the flight 1 s; the line after the first says the time
    left at the later rate (8 windows of 1 s: 8 s), not the first window's (20 s x 8 = 160 s)."""
    import logging

    from taichi_launch.batch.progress import RunProgress

    now = [0.0]
    p = RunProgress("simulate", 100.0, show=False, every_s=0.0, clock=lambda: now[0])
    with caplog.at_level(logging.INFO, logger="taichi_launch"):
        p.start()
        now[0] = 20.0
        p(10, 100)  # the first window: compile and 10 % of the flight
        now[0] = 21.0
        p(20, 100)
        now[0] = 29.0
        p(100, 100)
        p(100, 100)  # the run's final recording step reports the same count: not logged again
    lines = [r.getMessage() for r in caplog.records if "of flight" in r.getMessage()]
    assert len(lines) == 3, lines
    assert "measuring the rate" in lines[0]
    assert lines[1].endswith(", about 8 s left"), lines[1]
    assert "left" not in lines[2] and "rate" not in lines[2]
    bound = RunProgress("simulate", 100.0, show=False, every_s=0.0, clock=lambda: now[0], bound=True)
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="taichi_launch"):
        bound.start()  # a duration that is an upper bound (a flight to its ground impact)
        now[0] = 40.0
        bound(10, 100)
        now[0] = 41.0
        bound(20, 100)
    assert caplog.records[-1].getMessage().endswith(", at most about 8 s left"), caplog.records[-1].getMessage()
