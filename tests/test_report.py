"""Tests of taichi_launch.analysis.report: every number shown is recomputed here with numpy/pandas/scipy
from the same DataFrames; the HTML parses, is offline and its images exist; the Markdown matches."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from taichi_launch import results
from taichi_launch.analysis import report
from taichi_launch.core.setup import make_members

QS = ("alpha", "beta", "q_dyn", "f_y")
UNIT = {
    "alpha": ("deg", np.degrees(1.0)),
    "beta": ("deg", np.degrees(1.0)),
    "q_dyn": ("kPa", 1e-3),
    "f_y": ("kN", 1e-3),
}
NAME = {"alpha": "alpha", "beta": "beta", "q_dyn": "q_dyn", "f_y": "F_y"}


def synthetic(members, n_hist=16, samples=151, seed=0):
    """Results in the results.assemble layout from made-up raw arrays (no simulation)."""
    rng = np.random.default_rng(seed)
    n, nq, nc = members.n, len(results.QUANTITIES), len(results.HISTORY_COLUMNS)
    scale = np.array([0.05, 0.02, 3e4, 4e5, 4e5, 0.06, 1e3, 5e5, 1e6, 1e6, 1.4e6, 0.05])
    peak = rng.lognormal(0.0, 0.25, (n, nq)) * scale
    status = rng.choice(4, n, p=[0.88, 0.06, 0.03, 0.03])
    status[:5] = [0, 1, 0, 2, 3][:n]  # every status present
    peak[status == 3] = np.nan
    n_hist = min(n_hist, n)
    hist = np.full((n_hist, samples, nc), np.nan)
    for i in range(n_hist):
        stop = samples - 40 * (i % 3 == 0)
        x = rng.normal(size=(stop, nc))
        x[:, 0] = np.arange(stop) * 0.1
        x[:, 1] = 0.0
        x[:, 2:5] = [6378137.0 + 10.0 * i, 0.0, 0.0]
        hist[i, :stop] = x
    flags = rng.integers(0, 3, (n, len(results.FLAG_COUNTERS)))
    first = {  # where each flag first acted: made up, NaN where never flagged
        f"{name.removeprefix('n_')}_{suffix}": np.where(flags[:, j] > 0, rng.uniform(0, 30, n), np.nan)
        for j, name in enumerate(results.FLAG_COUNTERS)
        for suffix in ("t_first", "h_first", "mach_first")
    }
    raw = results.RawResults(
        flag_first=first,
        peak=peak,
        t_peak=rng.uniform(0, 30, (n, nq)),
        h_peak=rng.uniform(0, 1e4, (n, nq)),
        mach_peak=rng.uniform(0, 2, (n, nq)),
        sumsq=peak**2 * rng.uniform(20, 80, (n, nq)),
        count=np.full(n, 100),
        status=status,
        flags=flags,
        final=rng.normal(size=(n, len(results.FINAL_COLUMNS))),
        history=hist,
        history_members=np.arange(n_hist),
    )
    return results.assemble(raw, members)


class _Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.links, self.tags = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "img":
            self.imgs.append(a["src"])
        for key in ("href", "src"):
            if key in a:
                self.links.append(a[key])


def md_table(md: str, caption: str) -> pd.DataFrame:
    """The Markdown table under the line **caption** as a DataFrame of strings."""
    lines = md.splitlines()
    i = lines.index(f"**{caption}**") + 2
    rows = []
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", lines[i].strip())[1:-1]])
        i += 1
    return pd.DataFrame(rows[2:], columns=rows[0])


def close(text: str, value: float) -> bool:
    """A 5-significant-digit cell agrees with value."""
    return np.isclose(float(text), value, rtol=6e-5, atol=0.0)


def ci_bounds(x, p, conf=0.95):
    """Order-statistic CI straight from scipy.stats.binom (NaN where the bound does not exist)."""
    n, a, k = x.size, (1 - conf) / 2, np.arange(1, x.size + 1)
    xs = np.sort(x)
    ls, us = k[sps.binom.cdf(k - 1, n, p) <= a], k[sps.binom.sf(k - 1, n, p) <= a]
    return (xs[ls.max() - 1] if ls.size else np.nan), (xs[us.min() - 1] if us.size else np.nan)


def check_offline_html(html_path: Path, md_path: Path):
    text = html_path.read_text(encoding="utf-8")
    parser = _Collector()
    parser.feed(text)
    parser.close()
    assert {"html", "head", "body", "table", "img"} <= set(parser.tags)
    assert not re.search(r"https?://|//cdn|@import|<script|<link", text, re.IGNORECASE)
    assert parser.imgs
    for src in parser.links:
        assert not src.startswith(("/", "http")) and (html_path.parent / src).is_file(), src
    md_imgs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md_path.read_text(encoding="utf-8"))
    assert md_imgs == parser.imgs
    return parser.imgs


@pytest.fixture(scope="module")
def mc(tmp_path_factory):
    rng = np.random.default_rng(5)
    n = 2500  # above the 2000 scatter points and the n >= 368 of a two-sided P99 interval
    members = make_members(n, seed=rng.integers(0, 2**40, n), k_sigma=np.clip(rng.normal(1, 0.15, n), 0.7, 1.3))
    res = synthetic(members, n_hist=30, samples=60)
    info = _mc_info(n)
    out = tmp_path_factory.mktemp("mc")
    res.envelopes = synthetic_envelopes(members, rng)
    html_path, md_path = report.build_report(res.summary, res.history, info, out, envelopes=res.envelopes)
    return res, html_path, md_path, md_path.read_text(encoding="utf-8")


def _mc_info(n: int = 2500) -> dict:
    """The info dict of the ``mc`` fixture's report (n members)."""
    return {
        "name": "MC seed + k_sigma",
        "kind": "montecarlo",
        "dispersed": ["seed", "k_sigma"],
        "backend": "taichi",
        "arch": "cpu",
        "n_members": n,
        "wall_s": 12.5,
        "duration_s": 30.0,
        "versions": {"numpy": "2.4", "taichi": "1.7.4"},
    }


def synthetic_envelopes(members, rng) -> pd.DataFrame:
    """An envelope table (results.envelope_frame layout) of made-up values; members reach a
    random number of bins, so bins have different member counts."""
    rows = []
    for axis, n_bins, width in (("time", 12, 10.0), ("altitude", 8, 5000.0), ("mach", 10, 0.5)):
        reach = rng.integers(3, n_bins + 1, members.n)
        for b in range(n_bins):
            m = members.index[reach > b]
            d = {"member": m, "axis": axis, "bin": b, "lo": b * width, "hi": (b + 1) * width}
            for q in results.QUANTITIES:
                hi = rng.normal(1.0 + b, 0.3, m.size)
                d[f"{q}_max"], d[f"{q}_min"] = hi, hi - rng.uniform(0.5, 2.0, m.size)
            rows.append(pd.DataFrame(d))
    return pd.concat(rows, ignore_index=True)


def test_mc_binned_envelope_bands_equal_recomputation(mc):
    res, html_path, _, md = mc
    used = res.summary[res.summary.status.isin(("ok", "burnout"))].member
    env = res.envelopes[res.envelopes.member.isin(used)]
    tab = html_path.parent / "tables"
    scale = {"time": 1.0, "altitude": 1e-3, "mach": 1.0}
    for axis in ("time", "altitude", "mach"):
        bands = pd.read_csv(tab / f"envelope_bands_{axis}.csv")
        assert (html_path.parent / "figures" / f"envelopes_{axis}.png").is_file()
        for q in ("alpha", "q_dyn", "f_y"):
            unit, f = UNIT[q]
            got = bands[bands.quantity == q].set_index("bin")
            for b, g in env[env.axis == axis].groupby("bin"):
                row = got.loc[b]
                assert row.n == len(g)
                assert np.isclose(row["lo"], g.lo.iloc[0] * scale[axis])
                assert np.isclose(row["max_P99.9"], np.percentile(g[f"{q}_max"], 99.9) * f, rtol=1e-12)
                assert np.isclose(row["max_P50"], np.median(g[f"{q}_max"]) * f, rtol=1e-12)
                assert np.isclose(row["min_P0.1"], np.percentile(g[f"{q}_min"], 0.1) * f, rtol=1e-12)
                assert np.isclose(row["max"], g[f"{q}_max"].max() * f, rtol=1e-12)
    peaks = md_table(md, next(line[2:-2] for line in md.splitlines() if line.startswith("**Where the envelopes peak")))
    t = pd.read_csv(tab / "envelope_bands_mach.csv")
    q = t[t.quantity == "alpha"]
    want = q["max_P99.9"].max()
    cell = peaks[(peaks.quantity == "alpha") & (peaks.axis == "mach")]["largest P99.9 of max"].iloc[0]
    assert close(cell, want)


def test_mc_html_offline_and_images_exist(mc):
    res, html_path, md_path, _ = mc
    imgs = check_offline_html(html_path, md_path)
    assert all(src.startswith("figures/") and src.endswith(".png") for src in imgs)
    assert (
        len(imgs) == 11
    )  # 3 boxplots, drivers, histograms, convergence, scatter, 3 binned envelopes, history envelopes
    assert all((html_path.parent / s).stat().st_size > 1000 for s in imgs)


def test_mc_subsamples_scatter_and_filters_envelopes(mc):
    res, _, _, md = mc
    used = res.summary["status"].isin(["ok", "burnout"]).sum()
    assert f"(2000 of {used} members, a seeded random subsample)" in md
    used_hist = res.summary.loc[:29, "status"].isin(["ok", "burnout"]).sum()
    assert f"Envelopes of the time histories ({used_hist} members with recorded histories)" in md


def test_mc_without_a_member_used_draws_no_peak_figures(tmp_path):
    """Every member diverged: no box plots, histograms or scatter plots of the peaks (they would
    be empty axes), the line that says why instead, and no figure of an earlier report left in
    figures/ (report.remove_stale_figures)."""
    members = make_members(6, seed=np.arange(6, dtype=np.uint64), k_sigma=np.linspace(0.8, 1.2, 6))
    res = synthetic(members, n_hist=2, samples=60)
    res.summary["status"] = "diverged"
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "box_angles.png").write_bytes(b"an earlier report's")
    _, md_path = report.build_report(res.summary, res.history, _mc_info(6), tmp_path)
    md = md_path.read_text(encoding="utf-8")
    assert report.NO_MEMBERS in md and report.NO_PEAKS not in md
    figures = {p.name for p in (tmp_path / "figures").glob("*.png")}
    assert not figures & {"box_angles.png", "box_loads.png", "box_moments.png", "histograms.png", "scatter.png"}
    assert all(f"figures/{name}" in md for name in figures)  # what is left is what the report shows


def test_mc_header_counts(mc):
    res, _, _, md = mc
    s = res.summary
    run = md_table(md, "Run").set_index("item")["value"]
    assert run["members (summary rows)"] == str(len(s)) and run["backend"] == "taichi"
    assert run["wall time [s]"] == "12.5" and run["duration_s"] == "30" and run["arch"] == "cpu"
    assert run["versions"] == "numpy=2.4, taichi=1.7.4"
    status = md_table(md, "Member status").set_index("status")["members"].astype(int)
    assert status.to_dict() == s["status"].value_counts().reindex(results.STATUS, fill_value=0).to_dict()
    flags = md_table(md, "Flag counters: steps where a clamp or limit was active, and where each first acted")
    flags = flags.set_index("flag")
    for f in results.FLAG_COUNTERS:
        assert int(flags.loc[f, "members flagged"]) == (s[f] > 0).sum()
        assert int(flags.loc[f, "flagged steps (total)"]) == s[f].sum()
        t = s.loc[s[f] > 0, f"{f.removeprefix('n_')}_t_first"]  # where it first acted: min-max
        if len(t):
            lo, hi = f"{t.min():.4g}", f"{t.max():.4g}"
            assert flags.loc[f, "first flagged at t [s]"] == (lo if lo == hi else f"{lo}–{hi}")
        else:
            assert flags.loc[f, "first flagged at t [s]"] == "n/a"
    kept = s["status"].isin(["ok", "burnout"]).sum()
    assert f": {kept} of {len(s)}; excluded: " in md


def test_mc_statistics_equal_independent_recomputation(mc):
    res, html_path, _, md = mc
    kept = res.summary[res.summary["status"].isin(["ok", "burnout"])]
    basic = md_table(md, "Statistics of the member peaks (Tables 6.4/6.5)")
    pct = md_table(md, "Percentiles of the member peaks with 95 % distribution-free confidence intervals")
    csv = pd.read_csv(html_path.parent / "tables" / "peak_statistics.csv").set_index("quantity")
    for i, q in enumerate(QS):
        unit, f = UNIT[q]
        x = kept[f"{q}_max"].dropna().to_numpy() * f
        d = pd.Series(x).describe()
        assert basic.loc[i, "quantity"] == f"peak {NAME[q]} [{unit}]" and csv.loc[q, "unit"] == unit
        assert int(basic.loc[i, "n"]) == d["count"] == csv.loc[q, "n"]
        for col, key in (("mean", "mean"), ("std (ddof=1)", "std"), ("min", "min"), ("max", "max")):
            assert close(basic.loc[i, col], d[key])
            assert csv.loc[q, key] == pytest.approx(d[key], rel=1e-12)
        for p in (0.5, 0.9, 0.99, 0.999):
            lab = f"P{100 * p:g}"
            ref = np.percentile(x, 100 * p)
            assert close(pct.loc[i, lab], ref) and csv.loc[q, lab] == pytest.approx(ref, rel=1e-12)
            lo, hi = ci_bounds(x, p)
            cell_lo, cell_hi = pct.loc[i, f"{lab} CI"].strip("[]").split(", ")
            assert close(cell_lo, lo) and csv.loc[q, f"{lab}_lo"] == pytest.approx(lo, rel=1e-12)
            if np.isnan(hi):
                assert cell_hi == "n/a" and np.isnan(csv.loc[q, f"{lab}_hi"])
            else:
                assert close(cell_hi, hi) and csv.loc[q, f"{lab}_hi"] == pytest.approx(hi, rel=1e-12)
    assert "P99.9: no upper bound (needs n >= 3688)" in md  # 0.999^n <= 0.025 from n = 3688


def test_mc_inputs_and_tail_tables(mc):
    res, _, _, md = mc
    kept = res.summary[res.summary["status"].isin(["ok", "burnout"])]
    inp = md_table(md, "Dispersed inputs over the members used (sample mean, std ddof = 1, min, max)")
    d = kept["k_sigma"].describe()
    assert inp.loc[0, "parameter"] == "k_sigma"
    for key in ("mean", "std", "min", "max"):
        assert close(inp.loc[0, key], d[key])
    tail = md_table(md, "The 5 members with the largest peak of each quantity")
    for q in QS:
        ref = kept.dropna(subset=[f"{q}_max"]).nlargest(5, f"{q}_max")
        rows = tail[tail["quantity"] == NAME[q]]
        assert rows["member"].astype(int).tolist() == ref["member"].tolist()
        assert rows["seed"].astype(np.uint64).tolist() == ref["seed"].tolist()
        assert all(close(c, v) for c, v in zip(rows["peak"], ref[f"{q}_max"] * UNIT[q][1]))
        assert all(close(c, v) for c, v in zip(rows["h [km]"], ref[f"{q}_h_max"] / 1000.0))


def test_sensitivity_report_tables_and_overlays(tmp_path):
    k_e = np.array([0.7, 1.0, 1.3, 1.0, 1.0])
    k_n = np.array([1.0, 1.0, 1.0, 0.7, 1.3])
    res = synthetic(make_members(5, seed=11, k_e=k_e, k_n=k_n), n_hist=4)
    info = {"name": "wind sensitivity", "kind": "sensitivity", "dispersed": ["k_e", "k_n"], "backend": "numpy"}
    html_path, md_path = report.build_report(res.summary, res.history, info, tmp_path)
    imgs = check_offline_html(html_path, md_path)
    assert imgs == ["figures/overlay_k_e.png", "figures/overlay_k_n.png"]
    md = md_path.read_text(encoding="utf-8")
    s = res.summary
    for p, other, members in (("k_e", "k_n", [0, 1, 2]), ("k_n", "k_e", [3, 1, 4])):
        tab = md_table(md, f"Sensitivity to {p}: max |x| and RMS over the run per case")
        ref = s[np.isclose(s[other], 1.0)].sort_values(p)
        assert ref["member"].tolist() == members
        assert tab["member"].astype(int).tolist() == members
        assert tab["status"].tolist() == ref["status"].tolist()
        for q in ("beta", "f_y", "q_dyn"):  # the quantities of Tables 6.2/6.3
            unit, f = UNIT[q]
            for stat, name in (("max", "max"), ("rms", "RMS")):
                col = f"{NAME[q]} {name} [{unit}]"
                for cell, v in zip(tab[col], ref[f"{q}_{stat}"] * f):
                    assert cell == "n/a" if np.isnan(v) else close(cell, v)
        csv = pd.read_csv(tmp_path / "tables" / f"sensitivity_{p}.csv")
        np.testing.assert_allclose(csv["beta max [deg]"], np.degrees(ref["beta_max"]), rtol=1e-12)
    assert "member 4" not in md.split("Sensitivity to k_n")[0]  # the k_n cases stay out of the k_e table


def test_k_sigma_sensitivity_uses_table_6_1_quantities(tmp_path):
    res = synthetic(make_members(3, seed=3, k_sigma=[0.7, 1.0, 1.3]), n_hist=0)
    _, md_path = report.build_report(res.summary, res.history, {"kind": "sensitivity"}, tmp_path)
    md = md_path.read_text(encoding="utf-8")
    tab = md_table(md, "Sensitivity to k_sigma: max |x| and RMS over the run per case")
    assert list(tab.columns) == [
        "k_sigma",
        "member",
        "status",
        "alpha max [deg]",
        "alpha RMS [deg]",
        "q_dyn max [kPa]",
        "q_dyn RMS [kPa]",
    ]
    rms = np.sqrt(res.raw.sumsq[:, 0] / res.raw.count)  # alpha RMS from the raw accumulators
    assert all(close(c, v) for c, v in zip(tab["alpha RMS [deg]"], np.degrees(rms)))
    assert "No time histories were recorded for the k_sigma cases." in md


def test_bad_info_is_rejected(tmp_path):
    res = synthetic(make_members(3, seed=1), n_hist=0)
    with pytest.raises(ValueError, match="kind"):
        report.build_report(res.summary, res.history, {"kind": "mc"}, tmp_path)
    with pytest.raises(ValueError, match="k_zz"):
        report.build_report(res.summary, res.history, {"kind": "montecarlo", "dispersed": ["k_zz"]}, tmp_path)


def test_mc_q_alpha_tot_upper_bounds_and_drivers_equal_recomputation(mc):
    res, html_path, _, md = mc
    kept = res.summary[res.summary["status"].isin(["ok", "burnout"])]
    basic = md_table(md, "Statistics of the member peaks (Tables 6.4/6.5)").set_index("quantity")
    x = kept["q_alpha_tot_max"].dropna().to_numpy() * 1e-3 * np.degrees(1.0)
    row = basic.loc["peak q alpha_tot [kPa deg]"]
    assert int(row["n"]) == x.size and close(row["mean"], x.mean()) and close(row["max"], x.max())
    ub = md_table(md, "One-sided upper 95 % confidence bounds of the peak percentiles")
    for _, r in ub.iterrows():
        q = next(
            (
                k
                for k in (*QS, "q_alpha_tot")
                if r["quantity"] == f"peak {NAME.get(k, 'q alpha_tot')} [{UNIT.get(k, ('kPa deg',))[0]}]"
            ),
            None,
        )
        if q is None:  # the other declared quantities (F_z, F_n, moments, load factors): test_loads
            continue
        f = UNIT[q][1] if q in UNIT else 1e-3 * np.degrees(1.0)
        v = np.sort(kept[f"{q}_max"].dropna().to_numpy()) * f
        p, k = float(r["level [%]"]) / 100.0, np.arange(1, v.size + 1)
        ok = k[sps.binom.cdf(k - 1, v.size, p) >= 0.95]
        if ok.size:
            assert close(r["upper bound (95 %)"], v[ok.min() - 1]) and int(r["order statistic u"]) == ok.min()
        else:
            assert r["upper bound (95 %)"] == "n/a"
    assert set(ub["level [%]"]) == {"50", "90", "99", "99.865", "99.9"}
    drv = md_table(md, "Rank correlations of the dispersed inputs with the peaks")
    assert set(drv["input"]) == {"k_sigma"}  # the seed is not an input
    for _, r in drv.iterrows():
        q = {v: k for k, v in report.LABELS.items()}[r["peak"]]
        sub = kept.dropna(subset=[f"{q}_max"])
        ref = sps.spearmanr(sub["k_sigma"], sub[f"{q}_max"]).statistic
        assert int(r["n"]) == len(sub) and close(r["Spearman r_s"], ref) and close(r["PRCC"], ref)
    assert (html_path.parent / "figures" / "drivers.png").is_file()


def test_provenance_and_statistics_levels_from_folder(tmp_path):
    import json

    rng = np.random.default_rng(9)
    n = 400
    members = make_members(n, seed=rng.integers(0, 2**40, n), k_sigma=rng.uniform(0.7, 1.3, n))
    res = synthetic(members, n_hist=4, samples=60)
    (tmp_path / "campaign.toml").write_text(
        '[campaign]\nname = "prov"\ndescription = "a test campaign"\nseed = 7\n'
        '[vehicle]\nfile = "/x/vehicle.toml"\n[environment]\nwind_file = "/x/wind.csv"\n'
        '[turbulence]\nmodel = "vonkarman"\nseed = "per_member"\n[simulation]\nduration_s = 30.0\n'
        "dt_s = 0.016666666666666666\n[statistics]\nlevels = [50.0, 99.865]\nconfidence = 0.9\n"
    )
    (tmp_path / "manifest.json").write_text(
        json.dumps(
            {
                "campaign": "prov",
                "identity": {"fingerprint": "abc123", "n_members": n},
                "versions": {"taichi_launch": "0.9"},
                "git_commit": "deadbeef",
                "command": ["taichi-launch", "campaign", "x"],
                "created": "2026-12-16T10:00:00+0000",
            }
        )
    )
    info = {"name": "prov", "kind": "montecarlo", "dispersed": ["seed", "k_sigma"]}
    _, md_path = report.build_report(res.summary, res.history, info, tmp_path)
    md = md_path.read_text()
    prov = md_table(md, "Provenance (manifest.json and campaign.toml of this folder)").set_index("item")["value"]
    assert prov["description"] == "a test campaign" and prov["turbulence model"] == "vonkarman"
    assert prov["fingerprint"] == "abc123" and prov["git commit"] == "deadbeef"
    assert prov["command"] == "taichi-launch campaign x" and prov["members"] == str(n)
    assert prov["wind file"] == "/x/wind.csv" and prov["duration"] == "30 s"
    assert prov["dt"] == "1/60 s (0.01667 s)"  # issue 26: not 0.016666666666666666
    pct = md_table(md, "Percentiles of the member peaks with 90 % distribution-free confidence intervals")
    assert [c for c in pct.columns if not c.endswith("CI")] == ["quantity", "P50", "P99.865"]
    kept = res.summary[res.summary["status"].isin(["ok", "burnout"])]
    x = kept["alpha_max"].dropna().to_numpy() * np.degrees(1.0)
    assert close(pct.loc[0, "P99.865"], np.percentile(x, 99.865))
    lo, hi = ci_bounds(x, 0.99865, conf=0.9)
    assert close(pct.loc[0, "P99.865 CI"].strip("[]").split(", ")[0], lo)


def test_sensitivity_peaks_per_case_table(tmp_path):
    k_sigma = np.array([0.7, 1.0, 1.3])
    members = make_members(3, seed=np.ones(3, dtype=np.uint64), k_sigma=k_sigma)
    res = synthetic(members, n_hist=3, samples=40, seed=3)
    info = {"name": "sens", "kind": "sensitivity", "dispersed": ["k_sigma"]}
    _, md_path = report.build_report(res.summary, res.history, info, tmp_path)
    tab = md_table(md_path.read_text(), "Peaks per case (one row per case: the varied parameters and every peak)")
    s = res.summary.sort_values("member")
    assert tab["k_sigma"].astype(float).tolist() == k_sigma.tolist()
    for q, col, f in (
        ("alpha", "alpha max [deg]", np.degrees(1.0)),
        ("q_dyn", "q_dyn max [kPa]", 1e-3),
        ("q_alpha_tot", "q alpha_tot max [kPa deg]", 1e-3 * np.degrees(1.0)),
    ):
        for cell, v in zip(tab[col], s[f"{q}_max"] * f):
            assert cell == "n/a" if np.isnan(v) else close(cell, v)
    for cell, (_, row) in zip(tab["peaks on a window edge"], s.iterrows()):  # marked in the table itself
        marked = [report.LABELS[q] for q in report.QUANTITIES if row[f"{q}_on_edge"]]
        assert cell == (", ".join(marked) or "none")
    assert "Monte Carlo" not in md_path.read_text()


def test_figures_drawn_in_workers_are_the_same_files(mc, tmp_path):
    """figure_workers=2 (plots.parallel, spawned processes) writes the same PNG bytes and the
    same report.md as drawing in this process."""
    res, _, md_path, md = mc
    html2, md2 = report.build_report(
        res.summary, res.history, _mc_info(), tmp_path, envelopes=res.envelopes, figure_workers=2
    )
    ours = sorted(p.name for p in (md_path.parent / "figures").glob("*.png"))
    theirs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert ours == theirs and len(ours) >= 8
    for name in ours:
        assert (md_path.parent / "figures" / name).read_bytes() == (tmp_path / "figures" / name).read_bytes(), name
    assert md2.read_text(encoding="utf-8") == md


def test_a_figure_error_in_a_worker_is_raised(tmp_path):
    """An error drawing a figure in a worker (here: its folder does not exist) leaves the block
    as that error, with the path in the message."""
    from taichi_launch.analysis import plots

    missing = tmp_path / "no_such_dir" / "box.png"
    with pytest.raises(FileNotFoundError, match="no_such_dir"):
        with plots.parallel(1):
            got = plots.boxplot_panels([("x", {"a": np.arange(5.0)})], missing)
            assert got == missing  # returned at once; drawn in the worker


def test_figure_workers_never_run_the_callers_script_again(tmp_path):
    """A user's script without a ``__main__`` guard that draws figures in workers runs once
    (the workers are fresh interpreters fed over a pipe, not multiprocessing's spawn, which
    imports the caller's main module again); the caller, whose figures all went to workers,
    never loads matplotlib (plots imports it with the first figure drawn in a process)."""
    import subprocess
    import sys

    log, png = tmp_path / "runs.txt", tmp_path / "box.png"
    script = tmp_path / "user_script.py"
    script.write_text(
        "import numpy as np\n"
        "from taichi_launch import plots\n"
        f"open({str(log)!r}, 'a').write('run\\n')\n"
        "with plots.parallel(2):\n"
        f"    plots.boxplot_panels([('x', {{'a': np.arange(5.0)}})], {str(png)!r})\n"
        f"    plots.histogram_panels([('x', np.arange(50.0), {{}})], {str(tmp_path / 'hist.png')!r})\n"
        "import sys\n"
        "from taichi_launch import campaign, report\n"
        "assert 'matplotlib' not in sys.modules, 'the caller loaded matplotlib'\n"
    )
    subprocess.run([sys.executable, str(script)], check=True, timeout=120, cwd=tmp_path)
    assert log.read_text() == "run\n"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "hist.png").stat().st_size > 1000


def test_a_nested_figure_block_waits_for_its_figures(tmp_path):
    """The campaign keeps figure workers for its whole run and the report opens its own block
    inside: the inner block's end waits for the figures sent in it (the report moves them next)."""
    from taichi_launch.analysis import plots

    png = tmp_path / "box.png"
    with plots.parallel(1):
        with plots.parallel(2):
            plots.boxplot_panels([("x", {"a": np.arange(5.0)})], png)
        assert png.read_bytes()[:4] == b"\x89PNG"
        with pytest.raises(FileNotFoundError):
            with plots.parallel(2):
                plots.boxplot_panels([("x", {"a": np.arange(5.0)})], tmp_path / "missing" / "b.png")
        plots.boxplot_panels([("x", {"a": np.arange(3.0)})], tmp_path / "after.png")  # the workers still serve
    assert (tmp_path / "after.png").is_file()


def test_figures_of_a_dead_worker_are_drawn_here(tmp_path, caplog):
    """A figure worker that dies (killed here) leaves its figures to this process, with a
    warning; the block still ends with every figure written."""
    from taichi_launch.analysis import plots

    pngs = [tmp_path / f"box{i}.png" for i in range(3)]
    with caplog.at_level("WARNING", logger="taichi_launch.analysis.plots"):
        with plots.parallel(1):
            worker = plots._active["procs"][0]
            worker.kill()
            worker.wait()
            for png in pngs:
                plots.boxplot_panels([("x", {"a": np.arange(5.0)})], png)
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in pngs)
    assert "drawing its 3 figure(s) in this process" in caplog.text


class _Unpicklable(dict):
    """A figure argument that draws in-process but cannot be sent to a worker."""

    def __reduce__(self):
        raise TypeError("not picklable")


def test_a_call_that_does_not_pickle_is_drawn_here(tmp_path, caplog):
    """A figure whose arguments do not pickle is drawn by the calling process (the worker's
    input is closed, the worker ends after its earlier figures), not left waiting forever."""
    from taichi_launch.analysis import plots

    first, odd, last = tmp_path / "first.png", tmp_path / "odd.png", tmp_path / "last.png"
    with caplog.at_level("WARNING", logger="taichi_launch.analysis.plots"):
        with plots.parallel(1):
            plots.boxplot_panels([("x", {"a": np.arange(5.0)})], first)
            plots.boxplot_panels([("x", _Unpicklable(a=np.arange(5.0)))], odd)
            plots.boxplot_panels([("x", {"a": np.arange(4.0)})], last)
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in (first, odd, last))
