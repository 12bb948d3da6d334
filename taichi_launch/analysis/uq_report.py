"""Host-only. Global sensitivity of a campaign's peak quantities (issue 15): tables and a figure.

The hook for the report (``taichi_launch.analysis.report``) and the CLI::

    from taichi_launch.analysis import uq_report
    table, fig = uq_report.campaign_sensitivity(campaign, summary)   # (None, None) for mc/lhs/sobol

``table`` is a long DataFrame (one row per peak quantity and input; for a Saltelli design also
the polynomial-chaos surrogate's indices S1_pce, ST_pce with their leave-one-out bands, its
degree and leave-one-out error, and whether it is usable: pce_loo <= uq.PCE_LOO_MAX) and ``fig`` a matplotlib
Figure (one panel per quantity: S1 and ST bars with their bootstrap CIs, or Morris mu* with
its CI). Both come from :mod:`taichi_launch.batch.uq` on the summary's ``<quantity>_max`` columns in
member order; members with a NaN peak drop their Saltelli block / Morris trajectory.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from taichi_launch.batch import uq
from taichi_launch.core.system import QUANTITIES

__all__ = [
    "sobol_table",
    "morris_table",
    "pce_table",
    "saltelli_table",
    "pce_checks",
    "display_table",
    "PCE_BANDS",
    "sensitivity_figure",
    "campaign_sensitivity",
    "folder_sensitivity",
]


def _ordered(summary: pd.DataFrame) -> pd.DataFrame:
    return summary.sort_values("member") if "member" in summary else summary


def sobol_table(summary: pd.DataFrame, inputs, quantities=None, n_boot: int = 500, seed: int = 0) -> pd.DataFrame:
    """Sobol indices of each peak quantity (``<q>_max``) of a Saltelli campaign's summary over
    its design ``inputs`` (column order of the design): columns quantity, input, S1, S1_lo,
    S1_hi, ST, ST_lo, ST_hi, n_base."""
    s = _ordered(summary)
    rows = []
    for q in quantities or QUANTITIES:
        col = f"{q}_max" if f"{q}_max" in s else q
        df = uq.sobol_indices(s[col].to_numpy(), len(inputs), list(inputs), n_boot=n_boot, seed=seed)
        rows.append(df.reset_index().assign(quantity=q))
    out = pd.concat(rows, ignore_index=True)
    return out[["quantity", "input", "S1", "S1_lo", "S1_hi", "ST", "ST_lo", "ST_hi", "n_base"]]


def morris_table(summary: pd.DataFrame, inputs, grid: np.ndarray, quantities=None, seed: int = 0) -> pd.DataFrame:
    """Morris screening of each peak quantity: quantity, input, mu, mu_star, sigma, mu_star_lo,
    mu_star_hi, r (``grid``: the design's grid points, uq.morris_design)."""
    s = _ordered(summary)
    rows = []
    for q in quantities or QUANTITIES:
        col = f"{q}_max" if f"{q}_max" in s else q
        df = uq.morris_indices(s[col].to_numpy(), grid, list(inputs), seed=seed)
        rows.append(df.reset_index().assign(quantity=q))
    out = pd.concat(rows, ignore_index=True)
    return out[["quantity", "input", "mu", "mu_star", "sigma", "mu_star_lo", "mu_star_hi", "r"]]


def pce_table(summary: pd.DataFrame, u: np.ndarray, inputs, quantities=None, max_degree: int = 5) -> pd.DataFrame:
    """Polynomial-chaos surrogate of each peak quantity over the design's unit coordinates ``u``
    (members in order, independent inputs): columns quantity, input, S1_pce, ST_pce (Sobol
    indices from the coefficients), their worst-case bands from the leave-one-out error
    (S1_pce_lo, S1_pce_hi, ST_pce_lo, ST_pce_hi: uq.pce_index_band), pce_degree, pce_loo
    (leave-one-out error / variance), pce_usable (pce_loo <= uq.PCE_LOO_MAX) and pce_note (why
    not, in words; "" when usable)."""
    s = _ordered(summary)
    rows = []
    for q in quantities or QUANTITIES:
        col = f"{q}_max" if f"{q}_max" in s else q
        try:
            p = uq.fit_pce_adaptive(u, s[col].to_numpy(), max_degree, list(inputs))
        except uq.SpecError:
            continue
        idx = p.sobol().rename(columns={"S1": "S1_pce", "ST": "ST_pce"}).reset_index()
        for k in ("S1", "ST"):
            idx[f"{k}_pce_lo"], idx[f"{k}_pce_hi"] = uq.pce_index_band(idx[f"{k}_pce"], p.loo_error)
        usable = bool(p.loo_error <= uq.PCE_LOO_MAX)
        rows.append(
            idx.assign(
                quantity=q,
                pce_degree=int(p.index.sum(axis=1).max()),
                pce_loo=p.loo_error,
                pce_usable=usable,
                pce_note="" if usable else _unusable_note(p.loo_error, inputs),
            )
        )
    cols = ["quantity", "input", "S1_pce", "ST_pce", *PCE_BANDS, "pce_degree", "pce_loo", "pce_usable", "pce_note"]
    return pd.concat(rows, ignore_index=True)[cols] if rows else pd.DataFrame(columns=cols)


#: The band columns of pce_table.
PCE_BANDS = ("S1_pce_lo", "S1_pce_hi", "ST_pce_lo", "ST_pce_hi")


def _unusable_note(loo: float, inputs) -> str:
    note = (
        f"leave-one-out error {loo:.2g} > {uq.PCE_LOO_MAX:g}: the surrogate misses {100 * min(loo, 1.0):.0f} % "
        "of the peak's variance on members it was not fitted to"
    )
    if "seed" in list(inputs):
        note += (
            " (the turbulence seed is an input: a peak that depends on the turbulence realisation "
            "is not a smooth function of the seed's coordinate, which no polynomial follows)"
        )
    return note


def saltelli_table(summary: pd.DataFrame, inputs, u: np.ndarray, quantities=None) -> pd.DataFrame:
    """The sampled Sobol indices (:func:`sobol_table`) of a Saltelli design's summary and, beside
    them, the surrogate's (:func:`pce_table` on the design's unit coordinates ``u`` (n, d))."""
    table = sobol_table(summary, inputs, quantities)
    return table.merge(pce_table(summary, u, inputs, quantities), on=["quantity", "input"], how="left")


def pce_checks(table: pd.DataFrame) -> pd.DataFrame:
    """Per quantity of a :func:`saltelli_table`: quantity, pce_degree, pce_loo, pce_usable,
    pce_note, disagree (the inputs whose surrogate band and sampled 95 % interval do not overlap
    for S1 or ST, though the surrogate is usable: a contradiction to look into). Empty without
    surrogate columns."""
    cols = ["quantity", "pce_degree", "pce_loo", "pce_usable", "pce_note", "disagree"]
    if "pce_loo" not in table:
        return pd.DataFrame(columns=cols)
    rows = []
    for q, t in table.groupby("quantity", sort=False):
        if t["pce_loo"].isna().all():
            continue
        usable = bool(t["pce_usable"].iloc[0])
        off = np.zeros(len(t), dtype=bool)
        for k in ("S1", "ST"):
            off |= (t[f"{k}_pce_hi"] < t[f"{k}_lo"]).to_numpy() | (t[f"{k}_pce_lo"] > t[f"{k}_hi"]).to_numpy()
        bad = list(t["input"][off]) if usable else []
        rows.append((q, int(t["pce_degree"].iloc[0]), float(t["pce_loo"].iloc[0]), usable, t["pce_note"].iloc[0], bad))
    return pd.DataFrame(rows, columns=cols)


def _ci(v: float, lo: float, hi: float) -> str:
    return f"{v:.3g} [{lo:.3g}, {hi:.3g}]"


def display_table(table: pd.DataFrame) -> tuple[pd.DataFrame, list[bool], tuple[str, ...]]:
    """The report's view of a :func:`saltelli_table` (or a sobol_table): (cells as strings, a
    flag per row: the surrogate is not usable there, the surrogate's columns to grey in those
    rows). Each index with its interval ("0.565 [0.309, 0.855]"); a surrogate index beside its
    degree and leave-one-out error, and "not usable" in place of the values where it is not."""
    rows, muted = [], []
    has_pce = "pce_loo" in table and table["pce_loo"].notna().any()
    for r in table.itertuples(index=False):
        row = {
            "quantity": r.quantity,
            "input": r.input,
            "S1 [95 % CI]": _ci(r.S1, r.S1_lo, r.S1_hi),
            "ST [95 % CI]": _ci(r.ST, r.ST_lo, r.ST_hi),
            "n_base": str(int(r.n_base)),
        }
        flag = False
        if has_pce:
            if isinstance(r.pce_loo, float) and math.isfinite(r.pce_loo):
                err = f"degree {int(r.pce_degree)}, E_LOO {r.pce_loo:.2g}"
                if r.pce_usable:
                    row["surrogate S1 [LOO band]"] = _ci(r.S1_pce, r.S1_pce_lo, r.S1_pce_hi)
                    row["surrogate ST [LOO band]"] = _ci(r.ST_pce, r.ST_pce_lo, r.ST_pce_hi)
                    row["surrogate fit"] = err
                else:
                    flag = True
                    row["surrogate S1 [LOO band]"] = "not usable"
                    row["surrogate ST [LOO band]"] = "not usable"
                    row["surrogate fit"] = f"{err} > {uq.PCE_LOO_MAX:g}"
            else:
                row |= {c: "n/a" for c in ("surrogate S1 [LOO band]", "surrogate ST [LOO band]", "surrogate fit")}
        rows.append(row)
        muted.append(flag)
    grey = ("surrogate S1 [LOO band]", "surrogate ST [LOO band]", "surrogate fit") if has_pce else ()
    return pd.DataFrame(rows), muted, grey


def sensitivity_figure(table: pd.DataFrame):
    """A matplotlib Figure of a sobol_table / saltelli_table (S1 and ST bars, CI whiskers; a
    usable surrogate's indices as black diamonds with their leave-one-out bands, an unusable one
    not drawn but named in the panel) or morris_table (mu* bars, CI whiskers; sigma as dots), one
    panel per quantity. The value axis covers every whisker and band end, and [0, 1] for Sobol."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    quantities = list(dict.fromkeys(table["quantity"]))
    ncol = min(len(quantities), 4)
    nrow = -(-len(quantities) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.8 * nrow), squeeze=False)
    sobol = "S1" in table
    pce = sobol and "pce_loo" in table and table["pce_loo"].notna().any()
    for ax, q in zip(axes.flat, quantities):
        t = table[table["quantity"] == q]
        x = np.arange(len(t))
        title = q
        if sobol:
            ends = [0.0, 1.0]
            for off, k, label in ((-0.2, "S1", "first order S1"), (0.2, "ST", "total ST")):
                err = np.abs(np.stack([t[k] - t[f"{k}_lo"], t[f"{k}_hi"] - t[k]]))
                ax.bar(x + off, t[k], 0.4, yerr=err, capsize=2, label=label)
                ends += [*t[f"{k}_lo"], *t[f"{k}_hi"], *t[k]]
            if pce and t["pce_loo"].notna().all():
                if bool(t["pce_usable"].iloc[0]):
                    for off, k in ((-0.08, "S1"), (0.32, "ST")):
                        v, lo, hi = t[f"{k}_pce"], t[f"{k}_pce_lo"], t[f"{k}_pce_hi"]
                        err = np.abs(np.stack([v - lo, hi - v]))
                        ax.errorbar(x + off, v, yerr=err, fmt="D", color="dimgray", mec="k", ms=3.5,
                                    elinewidth=1.0, capsize=0, label="surrogate, LOO band")  # fmt: skip
                        ends += [*lo, *hi]
                else:
                    loo = float(t["pce_loo"].iloc[0])
                    title += f"\nsurrogate not usable (E_LOO {loo:.2g} > {uq.PCE_LOO_MAX:g})"
            finite = [float(e) for e in ends if np.isfinite(e)]
            lo, hi = min(finite), max(finite)
            pad = 0.04 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
        else:
            err = np.abs(np.stack([t["mu_star"] - t["mu_star_lo"], t["mu_star_hi"] - t["mu_star"]]))
            ax.bar(x, t["mu_star"], 0.6, yerr=err, capsize=2, label="mu*")
            ax.plot(x, t["sigma"], "k.", label="sigma")
        ax.set_xticks(x, t["input"], rotation=45, ha="right", fontsize=7)
        ax.set_title(title, fontsize=8 if "\n" in title else 9)
    for ax in list(axes.flat)[len(quantities) :]:
        ax.set_visible(False)
    handles: dict = {}
    for ax in axes.flat:  # one legend with every kind of mark drawn anywhere
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(handles.values(), handles.keys(), fontsize=7, ncol=len(handles), loc="upper center",
               bbox_to_anchor=(0.5, 1.0 - 0.35 / fig.get_figheight()), frameon=False)  # fmt: skip
    fig.suptitle("Sobol indices of the peaks (95 % bootstrap CIs)" if sobol else "Morris screening of the peaks")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.55 / fig.get_figheight()))
    return fig


def campaign_sensitivity(campaign, summary: pd.DataFrame, quantities=None):
    """(table, figure) of a saltelli or morris campaign's summary (all members, any chunking);
    (None, None) for the other designs."""
    cfg = campaign.config
    design = cfg["campaign"]["design"]
    if design not in ("saltelli", "morris"):
        return None, None
    inputs = campaign.design_inputs()
    if design == "saltelli":
        u = uq.saltelli_design(campaign.n_members // (len(inputs) + 2), len(inputs), cfg["campaign"]["seed"])
        table = saltelli_table(summary, inputs, u, quantities)
    else:
        d = len(inputs)
        _, grid = uq.morris_design(campaign.n_members // (d + 1), d, cfg["campaign"]["seed"])
        table = morris_table(summary, inputs, grid, quantities)
    return table, sensitivity_figure(table)


def folder_sensitivity(out_dir, summary: pd.DataFrame, quantities=None):
    """(table, figure) of a campaign folder (its resolved ``campaign.toml``, as the report reads
    it); (None, None) when the design is not saltelli / morris, when the file is missing or does
    not load (its data files moved), or when the summary does not hold every member of the
    design (an unfinished campaign)."""
    import tomllib
    from pathlib import Path

    from taichi_launch.batch.config import load_campaign
    from taichi_launch.errors import InputError

    path = Path(out_dir) / "campaign.toml"
    try:
        with path.open("rb") as fh:
            design = tomllib.load(fh).get("campaign", {}).get("design", "mc")
        if design not in ("saltelli", "morris"):
            return None, None
        campaign = load_campaign(path)
    except (OSError, tomllib.TOMLDecodeError, InputError):
        return None, None
    if len(summary) != campaign.n_members:
        return None, None
    return campaign_sensitivity(campaign, summary, quantities)
