"""taichi_launch.batch.uq (issue 15): distributions, designs, copula, Sobol / Morris, stopping rule.

No simulation: the Ishigami function is written here, the analytic indices from Ishigami &
Homma (1990) / Sobol' & Levitan (1999); SALib (the test extra) is an independent check of the
estimators on the same design.
"""

import math

import numpy as np
import pytest
from scipy import stats

from taichi_launch.batch import uq

A, B = 7.0, 0.1


def ishigami(x):
    return np.sin(x[:, 0]) + A * np.sin(x[:, 1]) ** 2 + B * x[:, 2] ** 4 * np.sin(x[:, 0])


def ishigami_analytic():
    v = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
    v1 = 0.5 * (1 + B * math.pi**4 / 5) ** 2
    v2 = A**2 / 8
    vt3 = 8 * B**2 * math.pi**8 / 225
    return np.array([v1, v2, 0.0]) / v, np.array([v1 + vt3, v2, vt3]) / v


UNIFORM = uq.make_distribution({"dist": "uniform", "min": -math.pi, "max": math.pi})


def _ishigami_indices(n_base=4096, seed=7):
    u = uq.saltelli_design(n_base, 3, seed)
    x = np.stack([UNIFORM.ppf(u[:, k]) for k in range(3)], axis=1)
    return uq.sobol_indices(ishigami(x), 3, ["x1", "x2", "x3"], n_boot=500, seed=1), x, ishigami(x)


def test_ishigami_sobol_indices_within_their_cis():
    s1, st = ishigami_analytic()
    df, _, _ = _ishigami_indices()
    for k, name in enumerate(["x1", "x2", "x3"]):
        r = df.loc[name]
        assert r.S1_lo <= s1[k] <= r.S1_hi, (name, r.S1_lo, s1[k], r.S1_hi)
        assert r.ST_lo <= st[k] <= r.ST_hi, (name, r.ST_lo, st[k], r.ST_hi)
        assert abs(r.S1 - s1[k]) < 0.03 and abs(r.ST - st[k]) < 0.03
    assert (df.ST >= df.S1 - 0.02).all()


def test_sobol_estimators_agree_with_salib():
    salib = pytest.importorskip("SALib.analyze.sobol")
    df, _, y = _ishigami_indices(n_base=1024)
    # SALib's layout (calc_second_order=False) is ours: A, AB_1..AB_d, B per base sample
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}
    ref = salib.analyze(problem, y, calc_second_order=False, num_resamples=10, seed=1)
    np.testing.assert_allclose(df.S1.to_numpy(), ref["S1"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(df.ST.to_numpy(), ref["ST"], rtol=0, atol=1e-12)


def test_saltelli_design_is_a_prefix_and_blocks_are_one_at_a_time():
    big = uq.saltelli_design(64, 3, 5)
    small = uq.saltelli_design(16, 3, 5)
    np.testing.assert_array_equal(big[: small.shape[0]], small)
    blk = big.reshape(64, 5, 3)
    for k in range(3):  # AB_k differs from A in column k only, and takes B's column k
        np.testing.assert_array_equal(np.delete(blk[:, 1 + k], k, axis=1), np.delete(blk[:, 0], k, axis=1))
        np.testing.assert_array_equal(blk[:, 1 + k, k], blk[:, 4, k])


def test_morris_screening_ranks_ishigami_and_matches_salib():
    u, grid = uq.morris_design(200, 3, seed=3, levels=4)
    assert u.shape == (uq.morris_members(200, 3), 3)
    x = np.stack([UNIFORM.ppf(u[:, k]) for k in range(3)], axis=1)
    df = uq.morris_indices(ishigami(x), grid, ["x1", "x2", "x3"])
    assert df.mu_star.idxmax() in ("x1", "x2") and df.mu_star["x3"] > 0
    assert (df.mu_star_lo <= df.mu_star).all() and (df.mu_star <= df.mu_star_hi).all()
    morris = pytest.importorskip("SALib.analyze.morris")
    problem = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[0.0, 1.0]] * 3}
    ref = morris.analyze(problem, grid, ishigami(x), num_levels=4, num_resamples=10, seed=1)
    np.testing.assert_allclose(df.mu_star.to_numpy(), ref["mu_star"], rtol=1e-12)
    np.testing.assert_allclose(df.mu.to_numpy(), ref["mu"], rtol=1e-12, atol=1e-12)


DISTS = {
    "normal": {"dist": "normal", "mean": 1.0, "std": 0.15},
    "truncated_normal": {"dist": "truncated_normal", "mean": 1.0, "std": 0.15, "min": 0.8, "max": 1.3},
    "uniform": {"dist": "uniform", "min": -2.0, "max": 3.0},
    "lognormal": {"dist": "lognormal", "mu": 0.1, "sigma": 0.3},
    "triangular": {"dist": "triangular", "min": 0.0, "mode": 0.2, "max": 1.0},
}


@pytest.mark.parametrize("design", ["lhs", "sobol", "mc"])
def test_marginals_pass_ks(design):
    dists = {k: uq.make_distribution(v) for k, v in DISTS.items()}
    x = uq.sample(dists, 4096, seed=11, design=design)
    for name, d in dists.items():
        p = stats.kstest(x[name], d.cdf).pvalue
        assert p > 1e-3, (design, name, p)
        if design == "lhs":  # one point per stratum of every marginal
            counts = np.bincount(np.floor(d.cdf(x[name]) * 4096).astype(int).clip(0, 4095), minlength=4096)
            assert counts.max() == 1


def test_discrete_and_clipped_vs_truncated_normal():
    d = uq.make_distribution({"dist": "discrete", "values": [1.0, 2.0, 5.0], "weights": [1, 2, 1]})
    x = uq.sample({"d": d}, 40000, seed=3)["d"]
    frac = np.array([(x == v).mean() for v in (1.0, 2.0, 5.0)])
    np.testing.assert_allclose(frac, [0.25, 0.5, 0.25], atol=5 * math.sqrt(0.25 / 40000))
    spec = {"mean": 1.0, "std": 0.15, "min": 0.7, "max": 1.3}
    clip = uq.make_distribution({"dist": "normal_clipped", **spec})
    trunc = uq.make_distribution({"dist": "truncated_normal", **spec})
    xs = uq.sample({"c": clip, "t": trunc}, 100000, seed=4, design="sobol")
    # clipping: the bounds carry the tails' mass Phi(-2) = 2.28 % each; truncation: no atom
    for v, tail in ((0.7, stats.norm.cdf(-2)), (1.3, stats.norm.sf(2))):
        assert abs((xs["c"] == v).mean() - tail) < 5 * math.sqrt(tail / 1e5)
        assert (xs["t"] == v).mean() == 0.0
    # same mean (symmetric), smaller spread for truncation than clipping
    assert abs(xs["c"].mean() - 1.0) < 1e-3 and abs(xs["t"].mean() - 1.0) < 1e-3
    assert xs["t"].std() < xs["c"].std() < 0.15
    assert abs(xs["t"].std() - trunc._frozen().std()) < 1e-3
    assert abs(clip.mean() - 1.0) < 1e-12


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol"])
def test_correlation_reproduced_within_sampling_error(design):
    names = ["a", "b", "c"]
    r = uq.check_correlation([[1.0, 0.6, -0.3], [0.6, 1.0, 0.0], [-0.3, 0.0, 1.0]], names)
    dists = {"a": uq.make_distribution(DISTS["normal"]), "b": uq.make_distribution(DISTS["normal"]),
             "c": uq.make_distribution(DISTS["uniform"])}  # fmt: skip
    n = 8192
    x = uq.sample(dists, n, seed=2, design=design, correlation=(names, r))
    se = (1 - 0.6**2) / math.sqrt(n)
    assert abs(np.corrcoef(x["a"], x["b"])[0, 1] - 0.6) < 5 * se  # normal marginals: Pearson = r
    rho_s = stats.spearmanr(x["a"], x["c"]).statistic  # rank correlation of the copula
    assert abs(rho_s - 6 / math.pi * math.asin(-0.3 / 2)) < 5 / math.sqrt(n)
    assert abs(stats.spearmanr(x["b"], x["c"]).statistic) < 5 / math.sqrt(n)
    for nm in names:  # marginals untouched
        assert stats.kstest(x[nm], dists[nm].cdf).pvalue > 1e-3


def test_member_inputs_are_a_function_of_seed_and_index():
    # mc and sobol: member i is the same for any member count; lhs: drawn whole for n, indexed
    names = ["z", "a", "m"]
    for design in ("mc", "sobol"):
        big = uq.unit_design(design, 1000, names, 9)
        np.testing.assert_array_equal(big[:300], uq.unit_design(design, 300, names, 9))
    lhs = uq.unit_design("lhs", 1000, names, 9)
    np.testing.assert_array_equal(lhs, uq.unit_design("lhs", 1000, names, 9))
    # key order of the file does not matter for the joint designs
    for design in ("lhs", "sobol"):
        a = uq.unit_design(design, 64, names, 9)
        b = uq.unit_design(design, 64, ["m", "z", "a"], 9)
        np.testing.assert_array_equal(a[:, [2, 0, 1]], b)
    assert not np.array_equal(uq.unit_design("sobol", 64, names, 9), uq.unit_design("sobol", 64, names, 10))


@pytest.mark.parametrize(
    "spec, param",
    [
        ({"dist": "normal", "mean": 1.0, "std": -0.1}, "std"),
        ({"dist": "uniform", "min": 2.0, "max": 1.0}, "min"),
        ({"dist": "truncated_normal", "mean": 1.0, "std": 0.1, "min": 1.2, "max": 0.9}, "min"),
        ({"dist": "triangular", "min": 0.0, "mode": 2.0, "max": 1.0}, "mode"),
        ({"dist": "lognormal", "mu": 0.0}, "sigma"),
        ({"dist": "discrete", "values": [1.0, 2.0], "weights": [1.0]}, "weights"),
        ({"dist": "cauchy"}, "dist"),
        ({"dist": "normal", "mean": 1.0, "std": 0.1, "max": 2.0}, "max"),
    ],
)
def test_bad_specs_name_the_parameter(spec, param):
    with pytest.raises(uq.SpecError) as e:
        uq.make_distribution(spec)
    assert e.value.param == param


def test_non_positive_definite_correlation_refused():
    with pytest.raises(uq.SpecError, match="positive-definite"):
        uq.check_correlation([[1, 0.9, 0.9], [0.9, 1, -0.9], [0.9, -0.9, 1]], "abc")
    with pytest.raises(uq.SpecError, match="symmetric"):
        uq.check_correlation([[1, 0.2], [0.3, 1]], "ab")
    with pytest.raises(uq.SpecError, match="2 x 2"):
        uq.check_correlation([[1, 0.2, 0], [0.2, 1, 0]], "ab")


def test_quantile_ci_coverage():
    # order-statistic CI of P90 of U(0, 1) covers 0.9 in about 95 % of 2000 samples of 200
    rng = np.random.default_rng(0)
    hits = [lo <= 0.9 <= hi for _, lo, hi in (uq.quantile_ci(rng.random(200), 0.9) for _ in range(2000))]
    assert 0.94 <= np.mean(hits) <= 0.975


def test_stopping_rule_stops_at_the_predicted_n():
    # synthetic case with known quantiles: Q ~ N(0, 1), P99 = 2.326, density there phi(2.326);
    # chunks of 250 until the 95 % CI of P99 is narrower than 0.25
    p, width, chunk = 0.99, 0.25, 250
    xp = stats.norm.ppf(p)
    n_pred = uq.predicted_members(p, width, stats.norm.pdf(xp))
    rule = uq.StoppingRule("q", p, width=width)
    stops = []
    for rep in range(40):
        rng = np.random.default_rng(100 + rep)
        x = np.empty(0)
        while True:
            x = np.concatenate([x, rng.standard_normal(chunk)])
            done, why = uq.stopping_check(x, rule)
            if done:
                stops.append(x.size)
                break
    assert "CI" in why and "asked < 0.25" in why
    med = np.median(stops)
    assert abs(med - n_pred) <= 0.1 * n_pred + chunk, (med, n_pred)


def test_pce_surrogate_on_ishigami():
    u = uq.unit_design("sobol", 1024, ["a", "b", "c"], 3)
    x = -math.pi + 2 * math.pi * u
    p = uq.fit_pce(u, ishigami(x), 10, ["x1", "x2", "x3"])
    assert p.loo_error < 1e-4
    s1, st = ishigami_analytic()
    idx = p.sobol()
    np.testing.assert_allclose(idx.S1.to_numpy(), s1, atol=2e-3)
    np.testing.assert_allclose(idx.ST.to_numpy(), st, atol=2e-3)
    ut = uq.unit_design("mc", 2000, ["a", "b", "c"], 9)  # held-out points: as good as LOO says
    yt = ishigami(-math.pi + 2 * math.pi * ut)
    assert np.mean((p.predict(ut) - yt) ** 2) / np.var(yt) < 10 * p.loo_error
    y200 = ishigami(x[:200])
    assert uq.fit_pce_adaptive(u[:200], y200, 8).loo_error < uq.fit_pce(u[:200], y200, 2).loo_error
    with pytest.raises(uq.SpecError):
        uq.fit_pce(u[:50], ishigami(x[:50]), 6)


@pytest.mark.parametrize(
    "n, degree",
    [(100, 2), (100, 3), (200, 4), (400, 5), (400, 6), (1024, 8)],
)
def test_pce_loo_band_holds_the_analytic_ishigami_indices(n, degree):
    # the worst-case band of a surrogate's index from its leave-one-out error (uq.pce_index_band)
    # holds the analytic index for fits from useless (E_LOO ~ 1) to good (E_LOO ~ 1e-3)
    u = uq.unit_design("sobol", n, ["a", "b", "c"], 3)
    p = uq.fit_pce(u, ishigami(-math.pi + 2 * math.pi * u), degree, ["x1", "x2", "x3"])
    idx = p.sobol()
    for k, exact in zip(("S1", "ST"), ishigami_analytic()):
        lo, hi = uq.pce_index_band(idx[k].to_numpy(), p.loo_error)
        assert np.all((lo <= exact) & (exact <= hi)), (k, p.loo_error, lo, exact, hi)
        assert np.all((0.0 <= lo) & (lo <= idx[k].to_numpy() + 1e-15) & (hi <= 1.0))
        if p.loo_error > uq.PCE_LOO_MAX:  # above the threshold every band is wider than 0.1
            assert np.all(hi - lo > uq.PCE_LOO_MAX)
        if p.loo_error < 1e-3:
            assert np.all(hi - lo < 0.15)


def test_pce_loo_band_formula():
    # eps = sqrt(E_LOO): sqrt(S) in [sqrt(S_hat)(1 - eps) - eps, sqrt(S_hat)(1 + eps) + eps]
    lo, hi = uq.pce_index_band([0.5, 0.0, 1.0], 0.01)
    np.testing.assert_allclose(lo, [(math.sqrt(0.5) * 0.9 - 0.1) ** 2, 0.0, 0.64], rtol=1e-12)
    np.testing.assert_allclose(hi, [(math.sqrt(0.5) * 1.1 + 0.1) ** 2, 0.01, 1.0], rtol=1e-12)
    lo, hi = uq.pce_index_band([0.5], uq.PCE_LOO_MAX)  # the threshold: S_hat = 0.5 says S in [0.03, 1]
    assert lo[0] == pytest.approx(0.028, abs=1e-3) and hi[0] == 1.0
