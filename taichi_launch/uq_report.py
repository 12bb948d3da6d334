"""Host-only. Global sensitivity of a campaign's peak quantities (issue 15): tables and a figure.

The hook for the report (``taichi_launch.report``) and the CLI::

    from taichi_launch import uq_report
    table, fig = uq_report.campaign_sensitivity(campaign, summary)   # (None, None) for mc/lhs/sobol

``table`` is a long DataFrame (one row per peak quantity and input; for a Saltelli design also
the polynomial-chaos surrogate's indices S1_pce, ST_pce, its degree and leave-one-out error) and ``fig`` a matplotlib
Figure (one panel per quantity: S1 and ST bars with their bootstrap CIs, or Morris mu* with
its CI). Both come from :mod:`taichi_launch.uq` on the summary's ``<quantity>_max`` columns in
member order; members with a NaN peak drop their Saltelli block / Morris trajectory.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from taichi_launch import uq
from taichi_launch.system import QUANTITIES

__all__ = [
    "sobol_table",
    "morris_table",
    "pce_table",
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
    indices from the coefficients), pce_degree, pce_loo (leave-one-out error / variance)."""
    s = _ordered(summary)
    rows = []
    for q in quantities or QUANTITIES:
        col = f"{q}_max" if f"{q}_max" in s else q
        try:
            p = uq.fit_pce_adaptive(u, s[col].to_numpy(), max_degree, list(inputs))
        except uq.SpecError:
            continue
        idx = p.sobol().rename(columns={"S1": "S1_pce", "ST": "ST_pce"}).reset_index()
        rows.append(idx.assign(quantity=q, pce_degree=int(p.index.sum(axis=1).max()), pce_loo=p.loo_error))
    cols = ["quantity", "input", "S1_pce", "ST_pce", "pce_degree", "pce_loo"]
    return pd.concat(rows, ignore_index=True)[cols] if rows else pd.DataFrame(columns=cols)


def sensitivity_figure(table: pd.DataFrame):
    """A matplotlib Figure of a sobol_table (S1 and ST bars, CI whiskers) or morris_table
    (mu* bars, CI whiskers; sigma as dots), one panel per quantity."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    quantities = list(dict.fromkeys(table["quantity"]))
    ncol = min(len(quantities), 4)
    nrow = -(-len(quantities) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.8 * nrow), squeeze=False)
    sobol = "S1" in table
    for ax, q in zip(axes.flat, quantities):
        t = table[table["quantity"] == q]
        x = np.arange(len(t))
        if sobol:
            for off, k, label in ((-0.2, "S1", "first order S1"), (0.2, "ST", "total ST")):
                err = np.abs(np.stack([t[k] - t[f"{k}_lo"], t[f"{k}_hi"] - t[k]]))
                ax.bar(x + off, t[k], 0.4, yerr=err, capsize=2, label=label)
            ax.set_ylim(min(0.0, float(t["S1_lo"].min())) - 0.02, max(1.0, float(t["ST_hi"].max())) + 0.02)
        else:
            err = np.abs(np.stack([t["mu_star"] - t["mu_star_lo"], t["mu_star_hi"] - t["mu_star"]]))
            ax.bar(x, t["mu_star"], 0.6, yerr=err, capsize=2, label="mu*")
            ax.plot(x, t["sigma"], "k.", label="sigma")
        ax.set_xticks(x, t["input"], rotation=45, ha="right", fontsize=7)
        ax.set_title(q, fontsize=9)
    for ax in list(axes.flat)[len(quantities) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Sobol indices of the peaks (95 % bootstrap CIs)" if sobol else "Morris screening of the peaks")
    fig.tight_layout()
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
        table = sobol_table(summary, inputs, quantities)
        u = uq.saltelli_design(campaign.n_members // (len(inputs) + 2), len(inputs), cfg["campaign"]["seed"])
        table = table.merge(pce_table(summary, u, inputs, quantities), on=["quantity", "input"], how="left")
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

    from taichi_launch.campaign_config import load_campaign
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
