"""Honest UQ in the report (issue 26): a surrogate's indices only beside its leave-one-out error
and marked not usable above uq.PCE_LOO_MAX, whiskers never cut by the index figure's axis, and
stopping-rule messages in display units with missing bounds said in words.

No simulation: the Saltelli summaries are fabricated from functions written here, the expected
numbers computed here (numpy quantiles, the unit factors 1e-3 and 180/pi written out)."""

from __future__ import annotations

import json
import math
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from taichi_launch.analysis import report, uq_report  # noqa: E402
from taichi_launch.batch import uq  # noqa: E402

INPUTS = ["k_sigma", "seed", "thrust_scale"]
N_BASE = 64


def _fabricated_summary():
    """A Saltelli design over INPUTS and two peaks: alpha_max driven by a non-smooth function of
    the seed's coordinate (a turbulence realisation: no polynomial follows it) plus a little
    thrust, q_dyn_max a smooth function of thrust_scale and k_sigma."""
    u = uq.saltelli_design(N_BASE, len(INPUTS), 26)
    k, s, t = u.T
    alpha = np.radians(4.0 + 0.6 * np.sin(2.0e4 * s) + 0.2 * (t - 0.5))  # rad
    q_dyn = 31.0e3 * (1.0 + 0.06 * (t - 0.5) + 0.01 * (t - 0.5) ** 2 + 0.002 * (k - 0.5))  # Pa
    summary = pd.DataFrame({"member": np.arange(len(u)), "alpha_max": alpha, "q_dyn_max": q_dyn})
    return summary, u


@pytest.fixture(scope="module")
def table():
    summary, u = _fabricated_summary()
    return uq_report.saltelli_table(summary, INPUTS, u, quantities=["alpha", "q_dyn"])


def test_fabricated_surrogates_are_judged_by_their_loo_error(table):
    by_q = table.groupby("quantity").first()
    assert by_q.loc["alpha", "pce_loo"] > 0.5 and not by_q.loc["alpha", "pce_usable"]
    assert "leave-one-out error" in by_q.loc["alpha", "pce_note"] and "seed" in by_q.loc["alpha", "pce_note"]
    assert by_q.loc["q_dyn", "pce_loo"] < 1e-3 and by_q.loc["q_dyn", "pce_usable"]
    assert by_q.loc["q_dyn", "pce_note"] == ""
    # the sampled indices say what drives alpha: the seed (the surrogate cannot see it)
    a = table[table.quantity == "alpha"].set_index("input")
    assert a.S1.idxmax() == "seed" and a.S1_lo["seed"] > 0.5
    assert a.S1_pce["seed"] < 0.2  # exactly the contradiction of the issue: the surrogate misses it
    # q_dyn, smooth in thrust: analytic S1 of thrust_scale = var(0.06 t + 0.01 t^2 + ...) share,
    # computed here by quadrature on the uniform germ
    g = (np.arange(200000) + 0.5) / 200000 - 0.5
    v_t = np.var(0.06 * g + 0.01 * g**2)
    v_k = np.var(0.002 * g)
    q = table[table.quantity == "q_dyn"].set_index("input")
    s_t = v_t / (v_t + v_k)
    assert q.S1_pce_lo["thrust_scale"] <= s_t <= q.S1_pce_hi["thrust_scale"]
    assert abs(q.S1_pce["thrust_scale"] - s_t) < 1e-6


def test_unusable_surrogate_is_marked_in_the_report_section(table, tmp_path):
    fig = uq_report.sensitivity_figure(table)
    blocks = report.global_sensitivity_blocks(table, fig, tmp_path)
    kinds = [type(b).__name__ for b in blocks]
    assert kinds.index("Alert") < kinds.index("Table")  # the warning line comes above the table
    alert = next(b for b in blocks if isinstance(b, report.Alert))
    assert "NOT USABLE for alpha (E_LOO" in alert.text and "q_dyn" not in alert.text
    assert "turbulence seed" in alert.text and "not estimates" in alert.text
    tab = next(b for b in blocks if isinstance(b, report.Table))
    f = tab.frame
    surrogate_cols = ["surrogate S1 [LOO band]", "surrogate ST [LOO band]"]
    bad = (f["quantity"] == "alpha").to_numpy()
    assert (f.loc[bad, surrogate_cols] == "not usable").all().all()
    assert f.loc[bad, "surrogate fit"].str.contains(r"E_LOO 0\.\d+ > 0\.1").all()
    assert not (f.loc[~bad, surrogate_cols] == "not usable").any().any()
    assert tab.muted == list(bad)
    # the alpha surrogate's values appear nowhere in the shown table (they are not estimates)
    for v in table.loc[table.quantity == "alpha", ["S1_pce", "ST_pce"]].to_numpy().ravel():
        assert f"{v:.3g} [" not in " ".join(f.to_numpy().ravel().astype(str))
    html, md = tab.html(), "\n".join(b.markdown() for b in blocks)
    assert html.count('class="muted"') == 3 * int(bad.sum())  # the three surrogate cells of each row
    assert "> **Warning:** the surrogate's indices are NOT USABLE for alpha" in md
    # the CSV keeps the numbers with the verdict
    assert tab.data is table and {"pce_usable", "pce_note", *uq_report.PCE_BANDS} <= set(table.columns)
    assert (tmp_path / "sensitivity_indices.png").stat().st_size > 1000


def _errorbar_ys(ax) -> list[float]:
    """The y of every drawn whisker end in an axis (from the artists themselves: each errorbar,
    a bar's yerr included, is one ErrorbarContainer)."""
    ys: list[float] = []
    for c in ax.containers:
        if isinstance(c, matplotlib.container.ErrorbarContainer):
            for lc in c.lines[2]:
                for seg in lc.get_segments():
                    ys += list(np.asarray(seg)[:, 1])
    return ys


def test_surrogate_marks_only_where_usable(table):
    fig = uq_report.sensitivity_figure(table)
    axes = {ax.get_title().split("\n")[0]: ax for ax in fig.axes if ax.get_visible()}
    labels = {q: [c.get_label() for c in ax.containers] for q, ax in axes.items()}
    assert not any("surrogate" in str(lab) for lab in labels["alpha"])
    assert "surrogate not usable (E_LOO" in axes["alpha"].get_title()
    assert sum("surrogate" in str(lab) for lab in labels["q_dyn"]) == 2  # S1 and ST marks
    plt.close(fig)


def test_index_axis_covers_every_whisker_end_including_st_above_one():
    # a fabricated table: ST's interval up to 1.15, S1's up to 1.21 (above ST's: the old axis,
    # max(1, ST_hi) + 0.02, cut it) and down to -0.32, a usable surrogate band
    rows = [
        ("alpha", "seed", 0.82, 0.48, 1.21, 0.81, 0.53, 1.15),
        ("alpha", "k_sigma", 0.12, -0.32, 0.22, 0.10, 0.06, 0.15),
        ("alpha", "thrust_scale", 0.09, -0.04, 0.21, 0.17, 0.11, 0.25),
        ("q_dyn", "seed", 0.004, -0.009, 0.02, 0.001, 0.0009, 0.002),
        ("q_dyn", "thrust_scale", 0.91, 0.62, 1.24, 0.91, 0.69, 1.14),
    ]
    t = pd.DataFrame(rows, columns=["quantity", "input", "S1", "S1_lo", "S1_hi", "ST", "ST_lo", "ST_hi"])
    t["n_base"] = 64
    fig = uq_report.sensitivity_figure(t)
    for q, ax in zip(["alpha", "q_dyn"], fig.axes):
        lo, hi = ax.get_ylim()
        sub = t[t.quantity == q]
        ends = sub[["S1_lo", "S1_hi", "ST_lo", "ST_hi"]].to_numpy().ravel()
        assert lo < ends.min() and hi > ends.max(), (q, (lo, hi), ends)
        drawn = _errorbar_ys(ax)
        assert len(drawn) == 2 * 2 * len(sub)  # two ends of two whiskers per input
        assert lo < min(drawn) and hi > max(drawn)
        assert max(drawn) == pytest.approx(ends.max()) and min(drawn) == pytest.approx(ends.min())
        assert lo <= 0.0 and hi >= 1.0
    plt.close(fig)


DEG = 180.0 / math.pi


def _ranks(n: int, p: float):
    """1-based ranks (l, u) of the equal-tailed 95 % order-statistic CI of quantile p, from the
    binomial pmf written out (None: no such bound at this n)."""
    pmf = np.array([math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(n + 1)])
    low = np.flatnonzero(np.cumsum(pmf) <= 0.025)  # l - 1 with P(B <= l - 1) <= a
    up = np.flatnonzero(np.cumsum(pmf[::-1])[::-1][1:] <= 0.025) + 1  # u with P(B >= u) <= a
    return (int(low[-1]) + 1 if low.size else None), (int(up[0]) if up.size else None)


@pytest.mark.parametrize(
    "column, si, factor, unit",
    [
        ("q_alpha_tot_max", 2939.0, 1e-3 * DEG, "kPa deg"),  # Pa rad, as in the issue
        ("alpha_max", 0.07, DEG, "deg"),
        ("q_dyn_max", 31.0e3, 1e-3, "kPa"),
        ("f_y_max", 40.0e3, 1e-3, "kN"),
    ],
)
def test_stopping_messages_in_display_units(column, si, factor, unit):
    rng = np.random.default_rng(4)
    x = si * (1.0 + 0.01 * rng.standard_normal(500))
    rule = uq.StoppingRule(column, 0.99, relative_width=0.05)
    met, why = uq.stopping_check(x, rule)
    est = np.quantile(x, 0.99) * factor
    xs = np.sort(x)
    lo_rank, hi_rank = _ranks(500, 0.99)
    lo, hi = xs[lo_rank - 1] * factor, xs[hi_rank - 1] * factor
    assert met
    assert f"= {est:.6g} {unit}, 95 % CI [{lo:.6g}, {hi:.6g}] {unit}" in why, why
    assert f"asked < {0.05 * est:.3g} {unit} = 5 % of the estimate" in why
    assert f"P99 of {column} (max |" in why  # the quantity's name and what it is
    assert f"{np.quantile(x, 0.99):.6g}" not in why  # no SI number
    assert not re.search(r"\b(inf|nan)\b", why, re.I)


def test_stopping_message_says_a_missing_bound_in_words():
    # P99.9 at 95 %: an upper bound needs 0.999^n <= 0.025, n >= 3688 (3687.1 = ln 0.025 / ln 0.999)
    n_need = math.ceil(math.log(0.025) / math.log(0.999))
    assert 0.999**n_need <= 0.025 < 0.999 ** (n_need - 1)
    assert uq.ci_members_needed(0.999, 0.95, upper=True) == n_need
    rng = np.random.default_rng(5)
    x = 2939.0 * (1.0 + 0.01 * rng.standard_normal(400))  # q_alpha_tot [Pa rad]
    rule = uq.StoppingRule("q_alpha_tot_max", 0.999, width=50.0)
    state = uq.stopping_state(x, rule)
    assert math.isinf(state.upper) and not state.met
    why = state.reason()
    assert not re.search(r"\b(inf|nan)\b", why, re.I), why
    assert "upper bound not yet available (400 members are too few" in why
    assert f"it needs at least {n_need}" in why and "width is not defined yet" in why
    lo_rank, hi_rank = _ranks(400, 0.999)
    assert hi_rank is None
    assert f"lower bound {np.sort(x)[lo_rank - 1] * 1e-3 * DEG:.6g} kPa deg" in why
    assert f"asked < {50.0 * 1e-3 * DEG:.3g} kPa deg" in why  # the width asked, in display units
    rec = state.record()
    json.dumps(rec, allow_nan=False)  # SI numbers, a missing bound as null
    assert rec["upper"] is None and rec["width"] is None and rec["unit"] == "Pa rad"
    assert rec["target"] == 50.0 and rec["n"] == 400 and rec["lower"] == pytest.approx(state.lower)
    # too few members for either bound: both said in words
    why = uq.stopping_state(x[:3], uq.StoppingRule("q_alpha_tot_max", 0.5, width=50.0)).reason()
    assert "lower bound not yet available" in why and "upper bound not yet available" in why
    assert not re.search(r"\b(inf|nan)\b", why, re.I), why
    assert "no member with a finite value yet" in uq.stopping_state(np.full(3, np.nan), rule).reason()


def test_stopping_section_of_the_report():
    # a manifest's stopped entry as the runner writes it (campaign._stopped_record)
    x = 0.07 * (1.0 + 0.01 * np.random.default_rng(6).standard_normal(384))
    rule = uq.StoppingRule("alpha_max", 0.99, relative_width=0.3)
    state = uq.stopping_state(x, rule)
    from taichi_launch.batch.run import _stopped_record

    chunks = [(c, 128 * c, 128 * (c + 1)) for c in range(4)]
    stopped = _stopped_record(state, 3, 384, chunks)
    summary = pd.DataFrame({"member": np.arange(384), "status": ["ok"] * 380 + ["impact"] * 4, "alpha_max": x})
    md = "\n".join(b.markdown() for b in report.stopping_blocks(stopped, summary))
    assert "ended this campaign after chunk 3: 384 members ran, not the 512 of campaign.members" in md
    assert "| members run | 384 (3 chunks of 128) |" in md and "| chunks run | 3 of 4 |" in md
    assert "| members in the statistics | 380 (status ok, burnout) |" in md and "impact: 4" in md
    assert f"| estimate | {state.estimate * DEG:.6g} deg |" in md
    assert "Warning" not in md
    capped = _stopped_record(uq.stopping_state(x, uq.StoppingRule("alpha_max", 0.999, width=1e-6)), 4, 512, chunks)
    md = "\n".join(b.markdown() for b in report.stopping_blocks(capped, summary))
    assert "> **Warning:** the stopping rule's criterion was not met" in md
    assert "upper bound not available yet (needs at least 3688 members)" in md
    assert not re.search(r"\b(inf|nan)\b", md, re.I)


def test_usable_surrogate_contradicting_the_sampled_interval_is_warned_about(table, tmp_path):
    t = table.copy()
    sel = (t.quantity == "q_dyn") & (t.input == "thrust_scale")
    band = float(t.loc[sel, "S1_pce_lo"].iloc[0])
    t.loc[sel, ["S1", "S1_lo", "S1_hi"]] = [band / 3, band / 4, band / 2]  # below the surrogate's band
    checks = uq_report.pce_checks(t).set_index("quantity")
    assert checks.loc["q_dyn", "disagree"] == ["thrust_scale"]
    assert checks.loc["alpha", "disagree"] == []  # an unusable surrogate is not compared
    blocks = report.global_sensitivity_blocks(t, uq_report.sensitivity_figure(t), tmp_path)
    alerts = [b.text for b in blocks if isinstance(b, report.Alert)]
    assert any("do not overlap for q_dyn: thrust_scale" in a for a in alerts), alerts
    assert not any("do not overlap" in b.text for b in report.global_sensitivity_blocks(
        table, uq_report.sensitivity_figure(table), tmp_path) if isinstance(b, report.Alert))  # fmt: skip
