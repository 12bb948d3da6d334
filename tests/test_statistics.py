"""Truth tests of taichi_launch.analysis.statistics against independent numpy/pandas/scipy computations."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from taichi_launch.analysis import statistics as st

QS = ("alpha", "beta", "q_dyn", "f_y")
PROBS = (0.5, 0.9, 0.99, 0.999)


def _summary(n: int, rng) -> pd.DataFrame:
    """A summary frame with the columns statistics reads (results.summary_frame names)."""
    status = rng.choice(["ok", "burnout", "impact", "diverged"], n, p=[0.85, 0.08, 0.04, 0.03])
    df = pd.DataFrame(
        {
            "member": np.arange(n),
            "seed": rng.integers(0, 2**31, n),
            "k_sigma": rng.uniform(0.7, 1.3, n),
            "status": status,
        }
    )
    for q, scale in zip(QS, (0.05, 0.02, 3e4, 4e5)):
        df[f"{q}_max"] = rng.lognormal(0.0, 0.3, n) * scale
        df[f"{q}_rms"] = df[f"{q}_max"] * rng.uniform(0.3, 0.6, n)
        df[f"{q}_t_max"] = rng.uniform(0, 30, n)
        df[f"{q}_h_max"] = rng.uniform(0, 1e4, n)
        df[f"{q}_mach_max"] = rng.uniform(0, 2, n)
    df.loc[df["status"] == "diverged", "alpha_max"] = np.nan
    df.loc[np.flatnonzero(df["status"] == "ok")[:3], "beta_max"] = np.nan  # non-finite in kept members
    return df


def _direct_ci_indices(n, p, conf):
    """l = max{l: P(B <= l-1) <= a}, u = min{u: P(B >= u) <= a} straight from scipy.stats.binom."""
    a = (1 - conf) / 2
    k = np.arange(1, n + 1)
    ls = k[sps.binom.cdf(k - 1, n, p) <= a]
    us = k[sps.binom.sf(k - 1, n, p) <= a]
    return (int(ls.max()) if ls.size else None), (int(us.min()) if us.size else None)


def _exact_ci_indices(n, p, conf):
    """The same indices from exact rational binomial sums (math.comb, fractions; p as written)."""
    a = (1 - Fraction(str(conf))) / 2
    pf = Fraction(str(p))
    pmf = [math.comb(n, k) * pf**k * (1 - pf) ** (n - k) for k in range(n + 1)]
    below = [sum(pmf[:l]) for l in range(n + 2)]  # below[l] = P(B <= l - 1)
    ls = [l for l in range(1, n + 1) if below[l] <= a]
    us = [u for u in range(1, n + 1) if 1 - below[u] <= a]
    return (max(ls) if ls else None), (min(us) if us else None)


def test_peak_statistics_match_pandas_and_numpy(rng):
    df = _summary(400, rng)
    out = st.peak_statistics(df, QS, PROBS, conf=0.95)
    kept = df[df["status"].isin(["ok", "burnout"])]
    dropped = df.loc[~df["status"].isin(["ok", "burnout"]), "status"]
    assert out.attrs["excluded"] == dropped.value_counts().to_dict()
    for q in QS:
        x = kept[f"{q}_max"].dropna()
        d = x.describe()  # count, mean, std (ddof=1), min, max
        row = out.loc[q]
        assert row["n"] == d["count"] == len(x)
        assert row["n_status_excluded"] == len(df) - len(kept)
        assert row["n_nonfinite"] == kept[f"{q}_max"].isna().sum()
        for key in ("mean", "std", "min", "max"):
            assert row[key] == pytest.approx(d[key], rel=1e-12)
        assert row["std"] == pytest.approx(np.std(x.to_numpy(), ddof=1), rel=1e-12)
        for p in PROBS:
            lab = st.percentile_label(p)
            assert row[lab] == pytest.approx(np.percentile(x.to_numpy(), 100 * p), rel=1e-12)
            assert row[lab] == pytest.approx(x.quantile(p), rel=1e-12)  # pandas linear = type 7
            l, u = _direct_ci_indices(len(x), p, 0.95)
            xs = np.sort(x.to_numpy())
            assert row[f"{lab}_lo"] == (xs[l - 1] if l else pytest.approx(np.nan, nan_ok=True))
            if u is None:
                assert np.isnan(row[f"{lab}_hi"]) and f"{lab}: no upper bound" in row["note"]
            else:
                assert row[f"{lab}_hi"] == xs[u - 1]
    assert out.loc["beta", "n_nonfinite"] == 3 and out.loc["alpha", "n_nonfinite"] == 0


def test_notes_name_the_member_count_that_gives_the_missing_bound():
    stats = st.peak_statistics(
        pd.DataFrame({"status": ["ok"] * 50, "alpha_max": np.arange(50.0)}), ("alpha",), (0.999,)
    )
    ns = np.arange(1, 10000)
    need = ns[sps.binom.sf(ns - 1, ns, 0.999) <= 0.025][0]  # first n where P(B >= n) allows u = n
    assert _direct_ci_indices(int(need), 0.999, 0.95)[1] == need
    assert _direct_ci_indices(int(need) - 1, 0.999, 0.95)[1] is None
    assert f"needs n >= {need}" in stats.loc["alpha", "note"]
    assert np.isnan(stats.loc["alpha", "P99.9_hi"])


@pytest.mark.parametrize(
    "n,p", [(1, 0.5), (5, 0.5), (6, 0.5), (20, 0.9), (50, 0.5), (50, 0.99), (60, 0.05), (100, 0.999), (37, 0.25)]
)
def test_ci_indices_match_exact_binomial(n, p):
    got = st.order_statistic_ci(n, p, 0.95)
    assert got == _direct_ci_indices(n, p, 0.95) == _exact_ci_indices(n, p, 0.95)


@pytest.mark.parametrize("n,p", [(400, 0.99), (1000, 0.999), (5000, 0.999), (3000, 0.5)])
def test_ci_indices_match_scipy_large_n(n, p):
    assert st.order_statistic_ci(n, p, 0.95) == _direct_ci_indices(n, p, 0.95)


def test_binomial_tails_match_scipy():
    cdf, sf = st.binomial_cdf_sf(300, 0.97)
    k = np.arange(301)
    np.testing.assert_allclose(cdf, sps.binom.cdf(k, 300, 0.97), rtol=1e-10, atol=1e-300)
    np.testing.assert_allclose(sf, sps.binom.sf(k - 1, 300, 0.97), rtol=1e-10, atol=1e-300)


@pytest.mark.parametrize("n,p", [(200, 0.5), (200, 0.9), (400, 0.99)])
def test_ci_covers_the_true_normal_quantile(n, p):
    reps = 400
    rng = np.random.default_rng(1234 + n + int(1000 * p))
    true = sps.norm.ppf(p)
    hits = 0
    for sample in rng.standard_normal((reps, n)):
        _, lo, hi, _ = st.percentile_ci(sample, p, 0.95)
        hits += (lo <= true) and (np.isnan(hi) or true <= hi)
    l, u = st.order_statistic_ci(n, p, 0.95)
    exact = sps.binom.cdf(u - 1, n, p) - sps.binom.cdf(l - 1, n, p)  # P(l <= B <= u-1)
    assert exact >= 0.95
    assert hits / reps >= 0.93


def test_convergence_matches_running_numpy(rng):
    x = rng.lognormal(size=500)
    x[[10, 200]] = np.nan
    c = st.convergence(x, probs=(0.99, 0.5), n_points=25)
    finite = x[np.isfinite(x)]
    assert c.attrs["n_nonfinite"] == 2
    assert c["n"].iloc[0] == 1 and c["n"].iloc[-1] == finite.size
    assert np.all(np.diff(c["n"]) > 0)
    for _, row in c.iterrows():
        m = int(row["n"])
        assert row["mean"] == pytest.approx(np.mean(finite[:m]), rel=1e-12)
        assert row["P99"] == pytest.approx(np.percentile(finite[:m], 99), rel=1e-12)
        assert row["P50"] == pytest.approx(np.median(finite[:m]), rel=1e-12)
        l, _ = _direct_ci_indices(m, 0.99, 0.95)
        assert row["P99_lo"] == np.sort(finite[:m])[l - 1]


def test_sensitivity_table_lists_cases_in_order(rng):
    df = _summary(6, rng)
    df["k_e"] = [1.3, 0.7, 1.0, 1.0, 1.0, 1.0]
    df["k_n"] = [1.0, 1.0, 1.0, 0.7, 1.3, 1.0]
    tab = st.sensitivity_table(df, "k_e", ("beta", "f_y", "q_dyn"), fixed={"k_n": 1.0})
    assert tab["k_e"].tolist() == [0.7, 1.0, 1.0, 1.3]
    assert tab["member"].tolist() == [1, 2, 5, 0]
    for _, row in tab.iterrows():
        src = df[df["member"] == row["member"]].iloc[0]
        for q in ("beta", "f_y", "q_dyn"):
            assert row[f"{q}_max"] == src[f"{q}_max"] or (np.isnan(row[f"{q}_max"]) and np.isnan(src[f"{q}_max"]))
            assert row[f"{q}_rms"] == src[f"{q}_rms"]
    with pytest.raises(ValueError, match="k_x"):
        st.sensitivity_table(df, "k_x")


def test_to_display_converts_units(rng):
    df = _summary(100, rng)
    si = st.peak_statistics(df)
    disp = st.to_display(si)
    assert disp.loc["alpha", "unit"] == "deg" and disp.loc["q_dyn", "unit"] == "kPa"
    assert disp.loc["f_y", "unit"] == "kN"
    assert disp.loc["alpha", "P90_lo"] == pytest.approx(np.degrees(si.loc["alpha", "P90_lo"]), rel=1e-14)
    assert disp.loc["f_y", "mean"] == pytest.approx(si.loc["f_y", "mean"] / 1000.0, rel=1e-14)
    assert disp.loc["q_dyn", "n"] == si.loc["q_dyn", "n"]


def test_worst_members_match_nlargest(rng):
    df = _summary(300, rng)
    w = st.worst_members(df, "q_dyn", 5, extra=("k_sigma",))
    ref = df[df["status"].isin(["ok", "burnout"])].nlargest(5, "q_dyn_max")
    assert w["member"].tolist() == ref["member"].tolist()
    assert w["k_sigma"].tolist() == ref["k_sigma"].tolist()


def test_history_envelope_matches_per_time_percentiles(rng):
    t = np.round(np.arange(50) * 0.1, 10)
    rows = []
    for m in range(12):
        stop = 50 if m % 4 else 30  # some members stop early
        rows.append(pd.DataFrame({"member": m, "t": t[:stop], "alpha": rng.normal(size=stop)}))
    h = pd.concat(rows, ignore_index=True)
    env = st.history_envelope(h, "alpha", members=range(1, 12))
    assert len(env) == 50
    for _, row in env.iterrows():
        v = h.loc[(np.isclose(h["t"], row["t"])) & (h["member"] >= 1), "alpha"].to_numpy()
        assert row["n"] == v.size
        assert row["min"] == v.min() and row["max"] == v.max()
        for p in (5, 25, 50, 75, 95):
            assert row[f"P{p}"] == pytest.approx(np.percentile(v, p), rel=1e-12, abs=1e-15)


def test_filtering_and_bad_input():
    df = pd.DataFrame({"status": ["ok", "impact", "burnout", "diverged", "impact"], "alpha_max": np.arange(5.0)})
    mask, excluded = st.member_filter(df)
    assert mask.tolist() == [True, False, True, False, False]
    assert excluded == {"impact": 2, "diverged": 1}
    assert st.member_filter(df, None)[0].all()
    out = st.peak_statistics(df, ("alpha",), statuses=("ok", "burnout", "impact"))
    assert out.loc["alpha", "n"] == 4 and out.loc["alpha", "max"] == 4.0
    with pytest.raises(ValueError, match="beta_max"):
        st.peak_statistics(df, ("beta",))
    with pytest.raises(ValueError, match=r"\(0, 1\)"):
        st.peak_statistics(df, ("alpha",), probs=(1.0,))
    with pytest.raises(ValueError, match="status"):
        st.peak_statistics(df.drop(columns="status"))


# ------------------------------------------------------------------ drivers (Spearman, PRCC)


def _prcc_independent(X, y):
    """PRCC written independently: ranks by argsort-of-argsort (no ties in continuous data),
    the partial correlation from the inverse of the rank correlation matrix,
    -P_jy / sqrt(P_jj P_yy) (the precision-matrix form, e.g. pingouin.partial_corr)."""
    ranks = lambda v: np.argsort(np.argsort(v, axis=0), axis=0).astype(float)  # noqa: E731
    M = np.column_stack([ranks(X), ranks(y)])
    P = np.linalg.inv(np.corrcoef(M, rowvar=False))
    k = X.shape[1]
    return np.array([-P[j, k] / np.sqrt(P[j, j] * P[k, k]) for j in range(k)])


def _driver_summary(n, rng):
    df = _summary(n, rng)
    a = rng.uniform(0.7, 1.3, n)  # strong monotone (non-linear) driver
    b = rng.normal(1.0, 0.1, n)  # weak driver
    c = rng.uniform(0.0, 1.0, n)  # no effect
    df["k_sigma"], df["k_n"], df["k_e"] = a, b, c
    noise = rng.normal(0.0, 1.0, n)
    df["alpha_max"] = np.exp(3.0 * a) + 2.0 * b + 0.5 * noise
    df["q_dyn_max"] = 1e4 * (1.0 + 0.3 * noise)  # driven by nothing
    return df


def test_drivers_match_scipy_spearman_and_independent_prcc(rng):
    df = _driver_summary(3000, rng)
    out = st.drivers(df, ["seed", "k_sigma", "k_n", "k_e"], quantities=("alpha", "q_dyn"))
    assert set(out["input"]) == {"k_sigma", "k_n", "k_e"}  # the seed is skipped
    kept = df[df["status"].isin(["ok", "burnout"])].dropna(subset=["alpha_max"])
    X = kept[["k_sigma", "k_n", "k_e"]].to_numpy()
    ref_prcc = _prcc_independent(X, kept["alpha_max"].to_numpy())
    rows = out[out["quantity"] == "alpha"].set_index("input")
    for j, c in enumerate(["k_sigma", "k_n", "k_e"]):
        ref = sps.spearmanr(kept[c], kept["alpha_max"])
        assert rows.loc[c, "n"] == len(kept)
        assert rows.loc[c, "spearman"] == pytest.approx(ref.statistic, abs=1e-12)
        assert rows.loc[c, "spearman_p"] == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-300)
        assert rows.loc[c, "prcc"] == pytest.approx(ref_prcc[j], abs=1e-10)
        # Fisher z by hand: atanh, normal quantile from scipy, n - 3 - k
        for key, r, k in (("spearman", ref.statistic, 0), ("prcc", ref_prcc[j], 2)):
            h = sps.norm.ppf(0.975) / np.sqrt(len(kept) - 3 - k)
            assert rows.loc[c, f"{key}_lo"] == pytest.approx(np.tanh(np.arctanh(r) - h), abs=1e-10)
            assert rows.loc[c, f"{key}_hi"] == pytest.approx(np.tanh(np.arctanh(r) + h), abs=1e-10)
    # known structure: k_sigma dominant, k_n weaker but clearly positive, k_e none
    assert rows.loc["k_sigma", "prcc_lo"] > 0.9
    assert rows.loc["k_n", "prcc_lo"] > 0.1 and rows.loc["k_n", "prcc"] > rows.loc["k_n", "spearman"]
    assert rows.loc["k_e", "prcc_lo"] < 0.0 < rows.loc["k_e", "prcc_hi"]
    none = out[out["quantity"] == "q_dyn"]
    assert np.all((none["prcc_lo"] < 0.0) & (none["prcc_hi"] > 0.0))


def test_prcc_of_one_input_is_spearman(rng):
    x, y = rng.normal(size=200), rng.normal(size=200)
    y = y + 0.5 * x
    assert st.prcc(x, y)[0] == pytest.approx(sps.spearmanr(x, y).statistic, abs=1e-12)


def test_fisher_ci_coverage_of_known_correlation():
    """Coverage of the Fisher-z interval for bivariate normal data with rho = 0.6 (Pearson) is
    about 95 %: 2000 repetitions, binomial standard error 0.5 %."""
    rng = np.random.default_rng(11)
    rho, n, hits = 0.6, 50, 0
    cov = [[1.0, rho], [rho, 1.0]]
    for _ in range(2000):
        x = rng.multivariate_normal([0.0, 0.0], cov, n)
        lo, hi = st.fisher_ci(np.corrcoef(x.T)[0, 1], n)
        hits += lo <= rho <= hi
    assert 0.93 < hits / 2000 < 0.97


def test_drivers_skip_constant_inputs(rng):
    df = _driver_summary(200, rng)
    df["k_d"] = 1.0
    out = st.drivers(df, ["k_sigma", "k_d"], quantities=("alpha",))
    assert out["input"].tolist() == ["k_sigma"] and out.attrs["skipped"] == ["k_d"]
    # one input left: PRCC is Spearman
    assert out.loc[0, "prcc"] == pytest.approx(out.loc[0, "spearman"], abs=1e-12)


# ------------------------------------------------------------------ one-sided upper bounds


@pytest.mark.parametrize(
    "n, p, conf", [(50, 0.9, 0.95), (1000, 0.99, 0.95), (10000, 0.99865, 0.95), (5000, 0.999, 0.9), (100, 0.99, 0.95)]
)
def test_upper_bound_index_against_scipy_binom(n, p, conf):
    k = np.arange(1, n + 1)
    ok = k[sps.binom.cdf(k - 1, n, p) >= conf]
    ref = int(ok.min()) if ok.size else None
    assert st.upper_bound_index(n, p, conf) == ref
    if ref is None:  # no bound: p^n > 1 - conf
        assert p**n > 1 - conf


def test_upper_bound_index_exact_fractions():
    """Against exact rational binomial sums for a small case."""
    n, p, conf = 60, Fraction(9, 10), Fraction(95, 100)
    pmf = [math.comb(n, k) * p**k * (1 - p) ** (n - k) for k in range(n + 1)]
    u = next(u for u in range(1, n + 1) if sum(pmf[:u]) >= conf)
    assert st.upper_bound_index(n, 0.9, 0.95) == u


def test_upper_bounds_table_and_coverage(rng):
    df = _summary(3000, rng)
    out = st.upper_bounds(df, ("alpha", "q_dyn"), probs=(0.99, 0.99865, 0.9999), conf=0.95)
    kept = df[df["status"].isin(["ok", "burnout"])]
    for _, row in out.iterrows():
        x = np.sort(kept[f"{row['quantity']}_max"].dropna().to_numpy())
        p = row["level"] / 100.0
        assert row["n"] == x.size and row["estimate"] == pytest.approx(np.percentile(x, 100 * p))
        k = np.arange(1, x.size + 1)
        ok = k[sps.binom.cdf(k - 1, x.size, p) >= 0.95]
        if ok.size:
            assert row["upper"] == x[ok.min() - 1] and row["coverage"] >= 0.95
            assert row["coverage"] == pytest.approx(sps.binom.cdf(ok.min() - 1, x.size, p), rel=1e-9)
        else:
            assert np.isnan(row["upper"]) and row["note"].startswith("needs n >= ")
    # P99.99 at 95 % needs n >= 29956 members: absent here
    assert np.isnan(out.loc[out["level"] == 99.99, "upper"]).all()


def test_upper_bound_covers_true_quantile():
    """Monte Carlo check of the claimed confidence on exponential data (true x_p = -ln(1 - p))."""
    rng = np.random.default_rng(3)
    n, p, hits = 400, 0.99, 0
    u = st.upper_bound_index(n, p, 0.95)
    for _ in range(3000):
        hits += np.sort(rng.exponential(size=n))[u - 1] >= -math.log(1 - p)
    assert hits / 3000 >= 0.94


# ------------------------------------------------------------------ [statistics] in campaign files


def _campaign_with(tmp_path, text):
    from pathlib import Path

    from taichi_launch.batch import config as campaign_config

    src = Path(__file__).resolve().parents[1] / "campaigns" / "mc_seed.toml"
    body = src.read_text().replace('"../data/', f'"{src.parent.parent}/data/')
    path = tmp_path / "c.toml"
    path.write_text(body + "\n" + text)
    return campaign_config.load_campaign(path)


def test_statistics_section_defaults_and_fingerprint(tmp_path):
    a = _campaign_with(tmp_path, "")
    assert a.config["statistics"] == {"levels": [50.0, 90.0, 99.0, 99.865, 99.9], "confidence": 0.95}
    b = _campaign_with(tmp_path, "[statistics]\nlevels = [99.9, 50]\nconfidence = 0.9\n")
    assert b.config["statistics"] == {"levels": [50.0, 99.9], "confidence": 0.9}
    assert a.fingerprint() == b.fingerprint()  # report settings do not change the run identity


@pytest.mark.parametrize(
    "text",
    [
        "levels = [0, 50]",
        "levels = [100]",
        "levels = []",
        "levels = [50, 50]",
        "levels = 99",
        "confidence = 1.0",
        "confidence = 0",
        "confidence = 'x'",
    ],
)
def test_statistics_section_rejects_bad_values(tmp_path, text):
    from taichi_launch.errors import InputError

    with pytest.raises(InputError):
        _campaign_with(tmp_path, f"[statistics]\n{text}\n")


def test_binned_bands_match_numpy_percentiles(rng):
    """binned_bands_many (and binned_bands, one quantity) against np.percentile per bin of the
    members kept: members reach different numbers of bins, two axes, a member filter."""
    rows = []
    for m in range(60):
        for axis, n_bins in (("time", int(rng.integers(3, 9))), ("mach", 4)):
            for b in range(n_bins):
                hi = rng.normal(size=2)
                rows.append(dict(member=m, axis=axis, bin=b, lo=2.0 * b, hi=2.0 * b + 2.0, alpha_max=hi[0] + 1.0,
                                 alpha_min=hi[0] - 1.0, beta_max=hi[1] + 3.0, beta_min=hi[1] - 3.0))  # fmt: skip
    env = pd.DataFrame(rows)
    keep = np.arange(0, 60, 2)
    got = st.binned_bands_many(env, "time", ["alpha", "beta"], p=0.9, members=keep)
    assert set(got) == {"alpha", "beta"}
    for q, bands in got.items():
        pd.testing.assert_frame_equal(bands, st.binned_bands(env, "time", q, p=0.9, members=keep))
        e = env[(env.axis == "time") & env.member.isin(keep)]
        assert bands["bin"].tolist() == sorted(e["bin"].unique())
        for _, row in bands.iterrows():
            g = e[e["bin"] == row["bin"]]
            assert row["n"] == len(g) and row["lo"] == 2.0 * row["bin"]
            assert row["max"] == g[f"{q}_max"].max() and row["min"] == g[f"{q}_min"].min()
            assert np.isclose(row["max_P90"], np.percentile(g[f"{q}_max"], 90.0), rtol=1e-14, atol=0)
            assert np.isclose(row["max_P50"], np.percentile(g[f"{q}_max"], 50.0), rtol=1e-14, atol=0)
            assert np.isclose(row["min_P50"], np.percentile(g[f"{q}_min"], 50.0), rtol=1e-14, atol=0)
            assert np.isclose(row["min_P10"], np.percentile(g[f"{q}_min"], 10.0), rtol=1e-14, atol=0)
    with pytest.raises(ValueError, match="gamma_max"):
        st.binned_bands_many(env, "mach", ["alpha", "gamma"])
