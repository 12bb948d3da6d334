"""Every shipped campaign reads its loads inside a physically meaningful window (issue 26).

Each shipped campaign that does not name the thesis's whole-flight window flies at a few members
as shipped (its own vehicle, wind, duration, window and dispersions; the first chunk of 4 members
on the Taichi kernel): its window opens for every member, after tower clearance and rail exit,
at q_dyn >= 20 kPa; no alpha or beta peak comes from before it; and no load (q_dyn, q alpha_tot,
F_y, F_z, F_n, the moments, the load factors) peaks on a window edge. The angles of a flight in a
moderate wind can peak on the window's first step in a few percent of the members at any gate
(docs/campaigns.md, "The default window"): the report marks them, checked here by the edge
column's marks. The campaigns that name the thesis's window say so in their [window] section.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from taichi_launch.analysis import report
from taichi_launch.batch import run as camp
from taichi_launch.batch.config import load_campaign
from taichi_launch.resources import shipped_dir

pytestmark = pytest.mark.slow

CAMPAIGNS = sorted(shipped_dir("campaigns").glob("*.toml"))
LOADS = ("q_dyn", "q_alpha_tot", "f_y", "f_z", "f_n", "m_y", "m_z", "m_n", "n_lat")


def _window(path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh).get("window", {})


def _whole_flight(path) -> bool:
    w = _window(path)
    return w.get("start_q_dyn_pa", 20e3) == 0.0 and w.get("end_q_dyn_pa") == 0.0


def test_every_shipped_campaign_names_its_window():
    """The default window or the thesis's whole flight, nothing in between by accident."""
    thesis = [p.stem for p in CAMPAIGNS if _whole_flight(p)]
    assert set(thesis) == {p.stem for p in CAMPAIGNS if p.stem.startswith(("mc_", "sensitivity_"))}
    for p in CAMPAIGNS:
        if p.stem in thesis:
            assert "thesis" in p.read_text().split("[window]")[1].split("[")[0]  # said in a comment
        else:
            assert _window(p).get("start_q_dyn_pa", 20e3) >= 20e3, p.stem


@pytest.fixture(scope="module")
def session(ti_cpu):
    from taichi_launch.kernels.backend import Session

    return Session("cpu")


#: The default-window campaigns whose check runs inside another test's run of them (to fly each
#: once in the suite): tests/test_orbital_ascent.py (default at 16 members, whole_ascent at 2).
CHECKED_ELSEWHERE = ("default", "whole_ascent")


def test_every_default_window_campaign_is_checked():
    flown = {p.stem for p in CAMPAIGNS if not _whole_flight(p)}
    assert set(CHECKED_ELSEWHERE) <= flown and "sounding_rocket" in flown


@pytest.mark.parametrize(
    "path", [p for p in CAMPAIGNS if not _whole_flight(p) and p.stem not in CHECKED_ELSEWHERE], ids=lambda p: p.stem
)
def test_shipped_campaign_loads_are_inside_the_window(path, session):
    c = load_campaign(path, overrides=["campaign.members=4", "campaign.chunk_size=4"])
    check_loads_inside_the_window(camp.run_chunk(c, 0, "taichi", session=session).summary)


def check_loads_inside_the_window(s) -> None:
    """The window opened for every member of summary s, after tower and rail; no peak before it;
    no load on a window edge; the report's edge marks of the angles say how many are."""
    start = s["window_start_s"].to_numpy()
    assert np.isfinite(start).all(), "the window opened for every member"
    after = np.fmax(s["t_tower"].fillna(0.0), s.get("t_rail_exit", s["t_tower"]).fillna(0.0))
    assert (start > after).all()
    for q in ("alpha", "beta", "alpha_tot", *LOADS):
        assert (s[f"{q}_t_max"] >= start).all(), q
        assert (s[f"{q}_max"] > 0).all(), q
    on_edge = {q: int(s[f"{q}_on_edge"].sum()) for q in LOADS}
    assert not any(on_edge.values()), on_edge
    marks = report.edge_marks(s, ("alpha", "beta", "alpha_tot"))  # the report's column
    for q, m in zip(("alpha", "beta", "alpha_tot"), marks):
        assert m == (
            "0"
            if not s[f"{q}_on_edge"].any()
            else f"{int(s[f'{q}_on_edge'].sum())} ({100 * s[f'{q}_on_edge'].mean():.1f} %)"
        )
