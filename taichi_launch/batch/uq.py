"""Host-only uncertainty quantification beyond plain Monte Carlo (issue 15). No simulation here.

Pure functions on numpy arrays (scipy.stats / scipy.stats.qmc underneath); the campaign layer
(:mod:`taichi_launch.batch.config`) maps campaign files onto them. docs/uq.md is the user page.

* **Distributions** (:func:`make_distribution`): ``normal``, ``normal_clipped`` (a draw beyond a
  bound IS the bound: the bounds carry the tail mass), ``truncated_normal`` (the normal
  conditioned on [min, max]: no mass at the bounds, density renormalised), ``uniform``,
  ``lognormal`` (``mu``, ``sigma`` of ln X), ``triangular`` (``min``, ``mode``, ``max``),
  ``discrete`` (``values`` with optional ``weights``) and ``fixed``; each maps a unit-cube
  coordinate u in (0, 1) to a value through its inverse CDF (:meth:`Distribution.ppf`).
* **Designs** (:func:`unit_design`): ``mc`` (independent uniforms, column j from its own
  stream: member i's value is element i of that stream, the same for any member count),
  ``lhs`` (scipy Latin hypercube) and ``sobol`` (scrambled Sobol', a prefix-stable sequence).
  The LHS is drawn WHOLE for the campaign's member count from the campaign seed and indexed by
  member: member i's inputs are a pure function of (seed, n, i); the Sobol' design of n points
  is the first n points of one scrambled sequence, a pure function of (seed, i).
* **Correlation** (:func:`gaussian_copula`): the uniforms go to normal scores, are correlated
  with the Cholesky factor of the correlation matrix (checked symmetric, unit diagonal,
  positive definite) and come back to uniforms; the marginals are untouched.
* **Global sensitivity**: :func:`saltelli_design` / :func:`sobol_indices` (first-order, Saltelli
  2010; total, Jansen 1999; percentile bootstrap CIs over the base samples) and
  :func:`morris_design` / :func:`morris_indices` (Morris 1991 trajectories; mu, mu*, sigma).
* **Stopping on confidence**: :func:`quantile_ci` (distribution-free order-statistic CI of a
  quantile), :func:`stopping_check` and the asymptotic :func:`predicted_members`.
* **Surrogate**: :func:`fit_pce`, a least-squares polynomial-chaos expansion over the unit
  coordinates (Legendre germ) with its leave-one-out error and Sobol indices (numpy only).
"""

from __future__ import annotations

import math
import warnings
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DISTRIBUTIONS",
    "DESIGNS",
    "SpecError",
    "Distribution",
    "make_distribution",
    "design_stream",
    "unit_design",
    "check_correlation",
    "gaussian_copula",
    "sample",
    "saltelli_design",
    "saltelli_members",
    "sobol_indices",
    "morris_design",
    "morris_members",
    "morris_indices",
    "quantile_ci",
    "stopping_check",
    "stopping_state",
    "ci_members_needed",
    "StoppingState",
    "predicted_members",
    "StoppingRule",
    "PolynomialChaos",
    "fit_pce",
    "fit_pce_adaptive",
    "PCE_LOO_MAX",
    "pce_index_band",
]

#: dist name -> (required parameters, optional parameters).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fixed": (("value",), ()),
    "normal": (("mean", "std"), ()),
    "normal_clipped": (("mean", "std", "min", "max"), ()),
    "truncated_normal": (("mean", "std", "min", "max"), ()),
    "uniform": (("min", "max"), ()),
    "lognormal": (("mu", "sigma"), ()),
    "triangular": (("min", "mode", "max"), ()),
    "discrete": (("values",), ("weights",)),
}
#: campaign.design values: member-wise designs, then the sensitivity designs.
DESIGNS = ("mc", "lhs", "sobol", "saltelli", "morris")

#: Unit coordinates are kept inside [U_EPS, 1 - U_EPS] before an inverse CDF (an unbounded
#: distribution would map 0 or 1 to infinity).
U_EPS = 1e-12


class SpecError(ValueError):
    """A bad distribution or design parameter: ``param`` names it (``""``: the spec itself),
    ``expected`` says what was expected, ``found`` what was given."""

    def __init__(self, param: str, expected: str, found: object = None):
        super().__init__(f"{param or 'spec'}: expected {expected}" + ("" if found is None else f", found {found!r}"))
        self.param = param
        self.expected = expected
        self.found = found


def _stats():
    """scipy.stats (with its qmc), imported on its first use: its import takes about 0.8 s,
    which every command paid at start-up (this module is imported with the campaign layer), also
    the many that draw nothing (a single run, a bad input's one-line error)."""
    from scipy import stats

    return stats


def _num(spec: dict, p: str, lo: float | None = None, lo_open: bool = False) -> float:
    v = spec[p]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise SpecError(p, "a finite number", v)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise SpecError(p, f"a number {'>' if lo_open else '>='} {lo}", v)
    return float(v)


@dataclass(frozen=True)
class Distribution:
    """A validated marginal distribution: ``dist`` name and its parameters (floats / lists)."""

    dist: str
    params: dict = field(default_factory=dict)

    def _frozen(self):
        p = self.params
        if self.dist == "normal":
            return _stats().norm(p["mean"], p["std"])
        if self.dist == "truncated_normal":
            a, b = (p["min"] - p["mean"]) / p["std"], (p["max"] - p["mean"]) / p["std"]
            return _stats().truncnorm(a, b, loc=p["mean"], scale=p["std"])
        if self.dist == "uniform":
            return _stats().uniform(p["min"], p["max"] - p["min"])
        if self.dist == "lognormal":
            return _stats().lognorm(p["sigma"], scale=math.exp(p["mu"]))
        if self.dist == "triangular":
            w = p["max"] - p["min"]
            return _stats().triang((p["mode"] - p["min"]) / w, loc=p["min"], scale=w)
        return None

    def ppf(self, u) -> np.ndarray:
        """Inverse CDF: (n,) unit coordinates in [0, 1] -> (n,) float64 values."""
        u = np.clip(np.asarray(u, dtype=np.float64), U_EPS, 1.0 - U_EPS)
        p, d = self.params, self.dist
        if d == "fixed":
            return np.full(u.shape, p["value"])
        if d in ("normal", "normal_clipped", "truncated_normal") and p["std"] == 0.0:
            return np.full(u.shape, p["mean"])
        if d == "normal_clipped":
            return np.clip(_stats().norm.ppf(u, p["mean"], p["std"]), p["min"], p["max"])
        if d == "uniform" and p["min"] == p["max"]:
            return np.full(u.shape, p["min"])
        if d == "triangular" and p["min"] == p["max"]:
            return np.full(u.shape, p["min"])
        if d == "discrete":
            values = np.asarray(p["values"], dtype=np.float64)
            cw = np.cumsum(p["weights"])
            cw = cw / cw[-1]
            return values[np.minimum(np.searchsorted(cw, u, side="right"), values.size - 1)]
        return np.asarray(self._frozen().ppf(u), dtype=np.float64)

    def cdf(self, x) -> np.ndarray:
        """CDF (right-continuous; the clipped normal jumps at its bounds)."""
        x = np.asarray(x, dtype=np.float64)
        p, d = self.params, self.dist
        if d == "fixed" or (d in ("normal", "normal_clipped", "truncated_normal") and p["std"] == 0.0):
            c = p.get("value", p.get("mean"))
            return (x >= c).astype(np.float64)
        if d == "normal_clipped":
            inner = _stats().norm.cdf(x, p["mean"], p["std"])
            return np.where(x < p["min"], 0.0, np.where(x >= p["max"], 1.0, inner))
        if d == "discrete":
            values = np.asarray(p["values"], dtype=np.float64)
            w = np.asarray(p["weights"], dtype=np.float64) / np.sum(p["weights"])
            return np.sum(w[None, :] * (values[None, :] <= x.reshape(-1, 1)), axis=1).reshape(x.shape)
        fr = self._frozen()
        if fr is None or (d in ("uniform", "triangular") and p["min"] == p["max"]):
            return (x >= p["min"]).astype(np.float64)
        return np.asarray(fr.cdf(x), dtype=np.float64)

    def mean(self) -> float:
        """The distribution's mean (of the clipped / truncated variable where it applies)."""
        p, d = self.params, self.dist
        if d == "fixed":
            return float(p["value"])
        if d == "discrete":
            w = np.asarray(p["weights"], dtype=np.float64)
            return float(np.dot(w / w.sum(), p["values"]))
        if d in ("normal", "normal_clipped", "truncated_normal") and p["std"] == 0.0:
            return float(p["mean"])
        if d == "normal_clipped":
            m, s, lo, hi = p["mean"], p["std"], p["min"], p["max"]
            a, b = (lo - m) / s, (hi - m) / s
            norm = _stats().norm
            inner = m * (norm.cdf(b) - norm.cdf(a)) + s * (norm.pdf(a) - norm.pdf(b))
            return float(inner + lo * norm.cdf(a) + hi * norm.sf(b))
        fr = self._frozen()
        return float(p["min"]) if fr is None else float(fr.mean())


def make_distribution(spec: dict) -> Distribution:
    """A validated :class:`Distribution` from a spec ``{"dist": ..., <parameters>}``.

    Raises :class:`SpecError` naming the parameter: unknown or missing dist, unknown or missing
    parameter, a non-finite number, std < 0, sigma < 0, min > max, mode outside [min, max],
    truncated_normal with std = 0 or min = max, an empty / non-numeric values list, weights of
    another length, negative or all zero. (``list`` sweeps are not distributions: the campaign
    layer handles them.)
    """
    if not isinstance(spec, dict):
        raise SpecError("", 'a table such as { dist = "normal", mean = 1.0, std = 0.1 }', spec)
    d = spec.get("dist")
    if not isinstance(d, str) or d not in DISTRIBUTIONS:
        raise SpecError("dist", f"one of {list(DISTRIBUTIONS)}", d)
    req, opt = DISTRIBUTIONS[d]
    extra = sorted(set(spec) - {"dist", *req, *opt})
    if extra:
        raise SpecError(extra[0], f"a parameter of dist {d!r}: {list(req + opt)}", extra[0])
    for p in req:
        if p not in spec:
            raise SpecError(p, f"the parameter '{p}' (required by dist {d!r})")
    out: dict = {}
    if d == "discrete":
        v = spec["values"]
        ok = isinstance(v, list) and v and all(not isinstance(x, bool) and isinstance(x, (int, float)) for x in v)
        if not ok or not all(math.isfinite(x) for x in v):
            raise SpecError("values", "a non-empty array of finite numbers", v)
        w = spec.get("weights", [1.0] * len(v))
        okw = isinstance(w, list) and len(w) == len(v)
        if not okw or not all(
            not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in w
        ):
            raise SpecError("weights", f"an array of {len(v)} finite numbers >= 0 (one per value)", w)
        if not 0 < math.fsum(float(x) for x in w) < math.inf:
            raise SpecError("weights", "weights with a positive sum", w)
        return Distribution(d, {"values": [float(x) for x in v], "weights": [float(x) for x in w]})
    for p in req:
        out[p] = _num(spec, p, 0.0 if p in ("std", "sigma") else None)
    if "min" in out and out["min"] > out["max"]:
        raise SpecError("min", f"min <= max (max = {out['max']})", out["min"])
    if d == "triangular" and not (out["min"] <= out["mode"] <= out["max"]):
        raise SpecError("mode", f"min <= mode <= max ([{out['min']}, {out['max']}])", out["mode"])
    if d == "truncated_normal":
        if out["std"] == 0.0:
            raise SpecError("std", "std > 0 (a truncated normal needs a spread)", 0.0)
        if out["min"] == out["max"]:
            raise SpecError("min", f"min < max (max = {out['max']})", out["min"])
    if "min" in out and not math.isfinite(out["max"] - out["min"]):
        raise SpecError("min", "a range max - min that is a finite float64 number", out["min"])
    dist = Distribution(d, out)
    _check_finite_draws(dist, req)
    return dist


def _check_finite_draws(dist: Distribution, params) -> None:
    """Refuse a distribution whose draws overflow float64 (a lognormal with mu = 1000, a normal of
    std 1e308): its quantiles at U_EPS, 1/2 and 1 - U_EPS must be finite, computed without a
    floating-point warning (an overflow is the error it announces)."""
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"), warnings.catch_warnings():
            warnings.simplefilter("error")
            ends = dist.ppf(np.array([0.0, 0.5, 1.0]))
            ok = bool(np.all(np.isfinite(ends)))
    except (ArithmeticError, RuntimeWarning, ValueError):
        ok = False
    if not ok:
        first = params[0] if params else ""
        shown = {k: v for k, v in dist.params.items()}
        raise SpecError(
            first, f"parameters whose draws are finite float64 numbers (dist {dist.dist!r} overflows)", shown
        )


# --------------------------------------------------------------------------- designs
def design_stream(seed: int, name: str) -> np.random.Generator:
    """The Generator keyed by (campaign seed, name): the campaign's per-parameter streams
    (``campaign_config.stream``) and the design streams ``"design.lhs"``, ``"design.sobol"``..."""
    key = zlib.crc32(name.encode("ascii"))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


def _qmc(cls, d: int, rng: np.random.Generator, **kw):
    try:
        return cls(d, rng=rng, **kw)
    except TypeError:  # scipy < 1.15 names it seed
        return cls(d, seed=rng, **kw)


def _sobol_points(d: int, n: int, rng: np.random.Generator) -> np.ndarray:
    eng = _qmc(_stats().qmc.Sobol, d, rng, scramble=True)
    with warnings.catch_warnings():  # balance properties hold at powers of two; any n is valid
        warnings.simplefilter("ignore", UserWarning)
        return eng.random(n)


def unit_design(design: str, n: int, names: Sequence[str], seed: int) -> np.ndarray:
    """(n, d) unit-cube coordinates in (0, 1) of ``names`` (d columns, in the given order).

    mc: column j is ``design_stream(seed, names[j]).random(n)``: member i gets element i of its
    parameter's own stream (independent of n and of the other parameters).
    lhs: ``qmc.LatinHypercube(d, rng=design_stream(seed, "design.lhs")).random(n)`` over the
    names SORTED (the design does not depend on the order of the file), drawn whole for n.
    sobol: the first n points of ``qmc.Sobol(d, scramble=True, rng=design_stream(seed,
    "design.sobol"))`` over the names sorted (a prefix of one sequence: member i's point does not
    depend on n; best balanced at powers of two).
    """
    d = len(names)
    if d == 0:
        return np.zeros((n, 0))
    if design == "mc":
        return np.stack([design_stream(seed, nm).random(n) for nm in names], axis=1)
    order = np.argsort(np.asarray(names, dtype=object).astype(str), kind="stable")
    if design == "lhs":
        pts = _qmc(_stats().qmc.LatinHypercube, d, design_stream(seed, "design.lhs")).random(n)
    elif design == "sobol":
        pts = _sobol_points(d, n, design_stream(seed, "design.sobol"))
    else:
        raise SpecError("design", f"one of {['mc', 'lhs', 'sobol']} for member-wise draws", design)
    out = np.empty_like(pts)
    out[:, order] = pts  # sorted name k gets column k of the design
    return out


def check_correlation(matrix, names: Sequence[str]) -> np.ndarray:
    """The (d, d) correlation matrix as float64, checked; raises SpecError naming the problem.

    Square d x d (d = len(names)), finite, symmetric (1e-12), unit diagonal, off-diagonal in
    [-1, 1], positive definite (Cholesky succeeds and the smallest eigenvalue > 1e-10)."""
    d = len(names)
    rows = matrix if isinstance(matrix, list) else None
    numbers = rows is not None and all(
        isinstance(row, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in row)
        for row in rows
    )
    if not numbers:  # strings, booleans, nested tables: not numbers, whatever numpy makes of them
        raise SpecError("matrix", f"a {d} x {d} array of numbers", matrix)
    try:
        r = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise SpecError("matrix", f"a {d} x {d} array of numbers", matrix) from None
    if r.shape != (d, d):
        raise SpecError("matrix", f"a {d} x {d} matrix (one row and column per name)", f"shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise SpecError("matrix", "finite numbers", matrix)
    if not np.allclose(r, r.T, rtol=0, atol=1e-12):
        raise SpecError("matrix", "a symmetric matrix", matrix)
    if not np.allclose(np.diag(r), 1.0, rtol=0, atol=1e-12):
        raise SpecError("matrix", "ones on the diagonal", np.diag(r).tolist())
    if np.any(np.abs(r) > 1.0):
        raise SpecError("matrix", "correlations in [-1, 1]", matrix)
    eig = np.linalg.eigvalsh(r)
    if eig.min() <= 1e-10:
        raise SpecError("matrix", "a positive-definite matrix", f"smallest eigenvalue {eig.min():.3g}")
    return r


def gaussian_copula(u: np.ndarray, corr: np.ndarray) -> np.ndarray:
    """(n, d) independent unit coordinates -> (n, d) unit coordinates whose normal scores have
    correlation ``corr`` (Gaussian copula: z = Phi^-1(u), z L^T with L L^T = corr, Phi(z L^T)).
    Each marginal stays uniform; rank correlations follow (Spearman rho_s = 6/pi asin(r/2))."""
    z = _stats().norm.ppf(np.clip(u, U_EPS, 1.0 - U_EPS))
    L = np.linalg.cholesky(corr)
    return np.asarray(_stats().norm.cdf(z @ L.T), dtype=np.float64)


def sample(
    dists: dict[str, Distribution],
    n: int,
    seed: int,
    design: str = "mc",
    correlation: tuple[Sequence[str], np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """{name: (n,) values}: the unit design of :func:`unit_design`, the Gaussian copula over the
    correlated names (``correlation = (names, matrix)``), then each marginal's inverse CDF."""
    names = list(dists)
    u = unit_design(design, n, names, seed)
    if correlation is not None:
        cnames, corr = correlation
        idx = [names.index(c) for c in cnames]
        u[:, idx] = gaussian_copula(u[:, idx], corr)
    return {nm: dists[nm].ppf(u[:, j]) for j, nm in enumerate(names)}


# --------------------------------------------------------------------------- Sobol indices
def saltelli_members(n_base: int, d: int) -> int:
    """Members of a Saltelli design: n_base (d + 2)."""
    return n_base * (d + 2)


def saltelli_design(n_base: int, d: int, seed: int) -> np.ndarray:
    """(n_base (d + 2), d) unit coordinates of a Saltelli (2010) design, member order by base
    sample j: A_j, AB_j^(1) ... AB_j^(d) (A_j with column k from B_j), B_j.

    A and B are the two halves of the first n_base points of one 2d-dimensional scrambled
    Sobol' sequence (``design_stream(seed, "design.saltelli")``): a prefix-stable design, so a
    chunk of whole blocks holds complete groups and member i depends on (seed, d, i) only.
    """
    pts = _sobol_points(2 * d, n_base, design_stream(seed, "design.saltelli"))
    A, B = pts[:, :d], pts[:, d:]
    out = np.empty((n_base, d + 2, d))
    out[:, 0] = A
    for k in range(d):
        out[:, 1 + k] = A
        out[:, 1 + k, k] = B[:, k]
    out[:, d + 1] = B
    return out.reshape(n_base * (d + 2), d)


def _sobol_estimates(fA, fB, fAB):
    """S1 (Saltelli 2010, eq. (b) of Table 2) and ST (Jansen 1999) from (m,), (m,), (m, d)
    outputs already centred (the S1 estimator is not shift-invariant)."""
    var = np.var(np.concatenate([fA, fB]))
    s1 = np.mean(fB[:, None] * (fAB - fA[:, None]), axis=0) / var
    st = 0.5 * np.mean((fA[:, None] - fAB) ** 2, axis=0) / var
    return s1, st


def sobol_indices(
    y, d: int, names: Sequence[str] | None = None, n_boot: int = 1000, confidence: float = 0.95, seed: int = 0
):
    """First-order and total Sobol indices of the outputs ``y`` (n_base (d + 2),) of a
    :func:`saltelli_design`, in member order; non-finite outputs drop their whole block.

    Returns a pandas DataFrame indexed by input name with S1, S1_lo, S1_hi, ST, ST_lo, ST_hi
    (percentile bootstrap over the base samples, ``n_boot`` resamples, ``confidence`` level) and
    n_base (the blocks used).
    """
    import pandas as pd

    y = np.asarray(y, dtype=np.float64).reshape(-1, d + 2)
    y = y[np.all(np.isfinite(y), axis=1)]
    y = y - y.mean()  # centred, as SALib does (its estimates equal ours on the same outputs)
    m = y.shape[0]
    names = list(names) if names is not None else [f"x{k + 1}" for k in range(d)]
    fA, fAB, fB = y[:, 0], y[:, 1 : d + 1], y[:, d + 1]
    s1, st = _sobol_estimates(fA, fB, fAB)
    rng = np.random.default_rng(seed)
    b1 = np.empty((n_boot, d))
    bt = np.empty((n_boot, d))
    for b in range(n_boot):
        r = rng.integers(0, m, m)
        b1[b], bt[b] = _sobol_estimates(fA[r], fB[r], fAB[r])
    a = (1.0 - confidence) / 2
    return pd.DataFrame(
        {
            "S1": s1,
            "S1_lo": np.quantile(b1, a, axis=0),
            "S1_hi": np.quantile(b1, 1 - a, axis=0),
            "ST": st,
            "ST_lo": np.quantile(bt, a, axis=0),
            "ST_hi": np.quantile(bt, 1 - a, axis=0),
            "n_base": m,
        },
        index=pd.Index(names, name="input"),
    )


# --------------------------------------------------------------------------- Morris
def morris_members(trajectories: int, d: int) -> int:
    """Members of a Morris design: trajectories (d + 1)."""
    return trajectories * (d + 1)


def morris_design(trajectories: int, d: int, seed: int, levels: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Morris (1991) one-at-a-time trajectories: ((r (d + 1), d) unit coordinates, (r (d + 1), d)
    grid points).

    Grid in {0, 1/(p-1), ..., 1}, step Delta = p / (2 (p - 1)) (p = ``levels``, even); each
    trajectory starts at a random grid point and moves every input once by +-Delta in a random
    order (``design_stream(seed, "design.morris")``). Grid level g maps to the unit coordinate
    (g (p - 1) + 1/2) / p, the centre of one of p equal-probability bins, so every marginal's
    inverse CDF is finite. Member order: trajectory by trajectory, d + 1 points each.
    """
    if levels < 2 or levels % 2:
        raise SpecError("levels", "an even number of levels >= 2", levels)
    rng = design_stream(seed, "design.morris")
    p = levels
    delta = p / (2.0 * (p - 1))
    grid = np.empty((trajectories, d + 1, d))
    B = np.tril(np.ones((d + 1, d)), -1)
    for t in range(trajectories):
        x0 = rng.integers(0, p // 2, d) / (p - 1)  # base levels with x + Delta still on the grid
        D = np.diag(rng.choice([-1.0, 1.0], d))
        perm = np.eye(d)[rng.permutation(d)]
        Bs = (np.ones((d + 1, 1)) * x0 + (delta / 2) * ((2 * B - 1) @ D + 1)) @ perm
        grid[t] = Bs
    points = grid.reshape(-1, d)
    u = (np.rint(points * (p - 1)) + 0.5) / p
    return u, points


def morris_indices(y, grid: np.ndarray, names: Sequence[str] | None = None, n_boot: int = 1000, seed: int = 0):
    """Elementary effects of a :func:`morris_design`: a DataFrame by input with mu, mu_star,
    sigma, mu_star_lo, mu_star_hi (bootstrap over trajectories, 95 %) and r (trajectories
    used; one with a non-finite output is dropped). Effects are per unit of the grid
    coordinate (the quantile scale of each input)."""
    import pandas as pd

    d = grid.shape[1]
    y = np.asarray(y, dtype=np.float64).reshape(-1, d + 1)
    g = np.asarray(grid).reshape(-1, d + 1, d)
    ok = np.all(np.isfinite(y), axis=1)
    y, g = y[ok], g[ok]
    r = y.shape[0]
    ee = np.empty((r, d))
    for t in range(r):
        dx = np.diff(g[t], axis=0)  # (d, d): one non-zero per row
        k = np.argmax(np.abs(dx), axis=1)
        ee[t, k] = np.diff(y[t]) / dx[np.arange(d), k]
    rng = np.random.default_rng(seed)
    boot = np.array([np.mean(np.abs(ee[rng.integers(0, r, r)]), axis=0) for _ in range(n_boot)])
    names = list(names) if names is not None else [f"x{k + 1}" for k in range(d)]
    return pd.DataFrame(
        {
            "mu": ee.mean(axis=0),
            "mu_star": np.abs(ee).mean(axis=0),
            "sigma": ee.std(axis=0, ddof=1) if r > 1 else np.full(d, np.nan),
            "mu_star_lo": np.quantile(boot, 0.025, axis=0),
            "mu_star_hi": np.quantile(boot, 0.975, axis=0),
            "r": r,
        },
        index=pd.Index(names, name="input"),
    )


# --------------------------------------------------------------------------- stopping rule
def _ci_ranks(n: int, p: float, confidence: float) -> tuple[int, int]:
    """1-based ranks (l, u) with P(X_(l) <= x_p <= X_(u)) >= confidence (equal-tailed binomial);
    0 or n + 1 when the sample is too small to bound that side."""
    a = (1.0 - confidence) / 2
    lo = int(_stats().binom.ppf(a, n, p))  # P(B <= lo - 1) <= a  ->  X_(lo) is a lower bound
    hi = int(_stats().binom.isf(a, n, p)) + 1
    return lo, hi


def quantile_ci(x, p: float, confidence: float = 0.95) -> tuple[float, float, float]:
    """(estimate, lower, upper) of quantile p of the sample x: the order-statistic CI
    [X_(l), X_(u)] with l, u from Binomial(n, p) (distribution-free, exact coverage >=
    confidence up to the discreteness); a bound the sample cannot give is -inf / +inf. The
    estimate is numpy's default (linear) quantile. Non-finite values are dropped."""
    x = np.sort(np.asarray(x, dtype=np.float64)[np.isfinite(x)])
    n = x.size
    if n == 0:
        return math.nan, -math.inf, math.inf
    lo, hi = _ci_ranks(n, p, confidence)
    lower = x[lo - 1] if lo >= 1 else -math.inf
    upper = x[hi - 1] if hi <= n else math.inf
    return float(np.quantile(x, p)), float(lower), float(upper)


@dataclass(frozen=True)
class StoppingRule:
    """Run until the ``confidence`` CI of quantile ``quantile`` of summary column ``quantity``
    is narrower than ``width`` (in the column's SI unit), or ``relative_width`` times the
    estimate; checked after every chunk, never beyond campaign.members."""

    quantity: str
    quantile: float
    width: float | None = None
    relative_width: float | None = None
    confidence: float = 0.95
    min_members: int = 100


def ci_members_needed(p: float, confidence: float, upper: bool) -> int:
    """Host-only. The fewest members for which the order-statistic CI of quantile p has its upper (or
    lower) bound: about ln(a) / ln(p) (ln(a) / ln(1 - p)), a = (1 - confidence) / 2."""
    a = (1.0 - confidence) / 2
    n = max(1, int(math.log(a) / math.log(p if upper else 1.0 - p)) - 1)
    while True:
        lo, hi = _ci_ranks(n, p, confidence)
        if (hi <= n) if upper else (lo >= 1):
            return n
        n += 1


@dataclass(frozen=True)
class StoppingState:
    """Host-only. Where a :class:`StoppingRule` stands on the members so far: ``n`` finite values
    of the rule's quantity, the quantile ``estimate`` and its CI [``lower``, ``upper``] (-inf /
    +inf: a bound the n members cannot give yet) and the ``target`` width, all in the column's
    SI unit. :meth:`reason` says it in words and display units, :meth:`record` gives the numbers
    for the manifest."""

    rule: StoppingRule
    n: int
    estimate: float
    lower: float
    upper: float
    target: float

    @property
    def width(self) -> float:
        """CI width [SI unit of the quantity]; inf while a bound is missing."""
        return self.upper - self.lower

    @property
    def met(self) -> bool:
        """At least min_members and a finite CI narrower than the target."""
        return self.n >= self.rule.min_members and math.isfinite(self.width) and self.width < self.target

    def reason(self) -> str:
        """One line: the quantity with its description, estimate, CI, width and the width asked,
        in the report unit of the quantity (deg, kPa, kN, kPa deg: statistics.column_display);
        a bound the members cannot give yet is said in words with the member count it needs."""
        from taichi_launch.analysis.statistics import column_display

        r = self.rule
        desc, unit, f = column_display(r.quantity)
        u = f" {unit}" if unit else ""
        tag = f"P{100 * r.quantile:g} of {r.quantity}" + ("" if desc == r.quantity else f" ({desc})")
        rel = f"{100 * r.relative_width:g} % of the estimate" if r.relative_width is not None else ""
        if math.isfinite(self.target):
            asked = f"asked < {f * self.target:.3g}{u}" + (f" = {rel}" if rel else "")
        else:
            asked = f"asked < {rel}"
        conf = f"{100 * r.confidence:g} % CI"
        if self.n == 0:
            text = f"{tag}: no member with a finite value yet ({asked})"
        elif math.isfinite(self.width):
            text = (
                f"{tag} = {f * self.estimate:.6g}{u}, {conf} [{f * self.lower:.6g}, {f * self.upper:.6g}]{u} "
                f"(width {f * self.width:.3g}{u}, {asked}) after {self.n} members"
            )
        else:
            parts = []
            for side, v in (("lower", self.lower), ("upper", self.upper)):
                if math.isfinite(v):
                    parts.append(f"{side} bound {f * v:.6g}{u}")
                else:
                    need = ci_members_needed(r.quantile, r.confidence, side == "upper")
                    parts.append(
                        f"{side} bound not yet available ({self.n} members are too few for an "
                        f"order-statistic bound at this level: it needs at least {need})"
                    )
            text = (
                f"{tag} = {f * self.estimate:.6g}{u} after {self.n} members; {conf}: "
                + "; ".join(parts)
                + f"; its width is not defined yet ({asked})"
            )
        if self.n < r.min_members:
            text += f" (fewer than min_members = {r.min_members})"
        return text

    def record(self) -> dict:
        """The numbers for the manifest, SI: quantity, unit (SI), quantile, confidence, n,
        estimate, lower, upper, width, target (None where not finite) and met."""
        from taichi_launch.analysis.export import column_unit

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "quantity": self.rule.quantity,
            "unit": column_unit(self.rule.quantity, warn=False).replace("?", ""),
            "quantile": self.rule.quantile,
            "confidence": self.rule.confidence,
            "n": self.n,
            "estimate": num(self.estimate),
            "lower": num(self.lower),
            "upper": num(self.upper),
            "width": num(self.width),
            "target": num(self.target),
            "met": self.met,
        }


def stopping_state(x, rule: StoppingRule) -> StoppingState:
    """Host-only. The :class:`StoppingState` of ``rule`` on the members so far (``x``: (n,) the
    quantity per member in SI; non-finite values are left out)."""
    x = np.asarray(x, dtype=np.float64)
    n = int(np.isfinite(x).sum())
    est, lo, hi = quantile_ci(x, rule.quantile, rule.confidence)
    target = rule.width if rule.width is not None else abs(est) * float(rule.relative_width or 0.0)
    return StoppingState(rule, n, est, lo, hi, float(target))


def stopping_check(x, rule: StoppingRule) -> tuple[bool, str]:
    """Whether the members so far (``x``: the quantity per member) meet ``rule``, and why, as a
    one-line reason to record (:meth:`StoppingState.reason`: the CI found and the width asked
    for, in display units)."""
    state = stopping_state(x, rule)
    return state.met, state.reason()


def predicted_members(p: float, width: float, density_at_quantile: float, confidence: float = 0.95) -> int:
    """Asymptotic member count at which the order-statistic CI of quantile p is ``width`` wide:
    n = p (1 - p) (2 z / (width f(x_p)))^2, z the normal quantile of (1 + confidence) / 2 and f
    the density at the quantile (the CI half-width is z sqrt(p (1 - p) / n) / f(x_p))."""
    z = _stats().norm.ppf(0.5 + confidence / 2)
    return int(math.ceil(p * (1 - p) * (2 * z / (width * density_at_quantile)) ** 2))


# --------------------------------------------------------------------------- surrogate
def _legendre_01(u: np.ndarray, degree: int) -> np.ndarray:
    """(n, degree + 1) orthonormal shifted Legendre polynomials on [0, 1] at u (n,):
    E[P_j(U) P_k(U)] = delta_jk for U ~ U(0, 1)."""
    x = 2.0 * np.asarray(u, dtype=np.float64) - 1.0
    out = np.empty((x.size, degree + 1))
    out[:, 0] = 1.0
    if degree >= 1:
        out[:, 1] = x
    for k in range(1, degree):  # Bonnet: (k + 1) P_{k+1} = (2k + 1) x P_k - k P_{k-1}
        out[:, k + 1] = ((2 * k + 1) * x * out[:, k] - k * out[:, k - 1]) / (k + 1)
    return out * np.sqrt(2 * np.arange(degree + 1) + 1.0)


def _total_degree(d: int, degree: int) -> np.ndarray:
    """(P, d) multi-indices with |alpha| <= degree, graded (the constant first)."""
    out: list[list[int]] = [[]]
    for _ in range(d):
        out = [a + [k] for a in out for k in range(degree + 1) if sum(a) + k <= degree]
    idx = np.asarray(out, dtype=np.int64).reshape(-1, d)
    return idx[np.lexsort((*idx.T[::-1], idx.sum(axis=1)))]


@dataclass(frozen=True)
class PolynomialChaos:
    """A polynomial-chaos expansion y(u) = sum_a c_a Psi_a(u) over independent unit-cube inputs
    u in (0, 1)^d (orthonormal shifted Legendre products: the germ is the design's own unit
    coordinates, so every marginal is covered through its inverse CDF), fitted by least squares.

    index (P, d) multi-indices, coef (P,), names; loo_error: the leave-one-out error
    E_LOO = mean((y_i - y_(-i))^2) / var(y) (closed form through the hat matrix); mean and
    variance of y under the inputs: coef[0] and sum(coef[1:]^2)."""

    index: np.ndarray
    coef: np.ndarray
    names: tuple
    loo_error: float

    def basis(self, u) -> np.ndarray:
        u = np.atleast_2d(np.asarray(u, dtype=np.float64))
        deg = int(self.index.max(initial=0))
        polys = [_legendre_01(u[:, k], deg) for k in range(u.shape[1])]
        psi = np.ones((u.shape[0], self.index.shape[0]))
        for k in range(u.shape[1]):
            psi *= polys[k][:, self.index[:, k]]
        return psi

    def predict(self, u) -> np.ndarray:
        """(n,) surrogate values at unit coordinates (n, d)."""
        return self.basis(u) @ self.coef

    @property
    def variance(self) -> float:
        return float(np.sum(self.coef[1:] ** 2))

    def sobol(self):
        """First-order and total Sobol indices from the coefficients (Sudret 2008): a DataFrame
        by input with S1, ST."""
        import pandas as pd

        var = self.variance
        c2 = self.coef**2
        active = self.index > 0
        only = active & (active.sum(axis=1, keepdims=True) == 1)
        s1 = np.array([c2[only[:, k]].sum() for k in range(active.shape[1])]) / var
        st = np.array([c2[active[:, k]].sum() for k in range(active.shape[1])]) / var
        return pd.DataFrame({"S1": s1, "ST": st}, index=pd.Index(list(self.names), name="input"))


#: The largest leave-one-out error (E_LOO, relative to the output's variance; Q2 = 1 - E_LOO)
#: at which a surrogate's Sobol indices are shown as estimates (docs/uq.md "When the surrogate
#: is usable"): above it the surrogate misses more than a tenth of the variance on points it was
#: not fitted to, and the worst-case band of :func:`pce_index_band` spans nearly [0, 1].
PCE_LOO_MAX = 0.1


def pce_index_band(index, loo_error: float) -> tuple[np.ndarray, np.ndarray]:
    """Host-only. Worst-case band (lower, upper) of the true Sobol index S (first order or total)
    of a function f given the index S_hat of a surrogate g whose relative mean-square error is
    eps^2 = ``loo_error`` (E_LOO, an estimate of E[(f - g)^2] / Var f):
    sqrt(S) in [sqrt(S_hat) (1 - eps) - eps, sqrt(S_hat) (1 + eps) + eps], within [0, 1].

    The partial variance of a set of ANOVA terms is the squared norm of an orthogonal projection
    P, so |sqrt(D(f)) - sqrt(D(g))| <= ||P (f - g)|| <= eps sd(f) and |sd(f) - sd(g)| <= eps sd(f)
    (triangle inequality). ``index``: (k,) surrogate indices; returns two (k,) arrays."""
    s = np.sqrt(np.clip(np.asarray(index, dtype=np.float64), 0.0, 1.0))
    eps = math.sqrt(max(float(loo_error), 0.0))
    lo = np.maximum(s * (1.0 - eps) - eps, 0.0) ** 2
    hi = np.minimum(s * (1.0 + eps) + eps, 1.0) ** 2
    return lo, hi


def fit_pce(u, y, degree: int = 4, names: Sequence[str] | None = None) -> PolynomialChaos:
    """Least-squares PCE of total degree ``degree`` of outputs y (n,) at unit coordinates
    u (n, d) of independent inputs (non-finite outputs dropped). Needs more points than
    terms (P = C(d + degree, degree)); raises SpecError("degree") otherwise."""
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(y)
    u, y = u[ok], y[ok]
    d = u.shape[1]
    index = _total_degree(d, degree)
    if index.shape[0] >= y.size:
        raise SpecError("degree", f"fewer terms than points ({index.shape[0]} terms, {y.size} points)", degree)
    names = tuple(names) if names is not None else tuple(f"x{k + 1}" for k in range(d))
    pce = PolynomialChaos(index, np.zeros(index.shape[0]), names, math.nan)
    psi = pce.basis(u)
    coef, *_ = np.linalg.lstsq(psi, y, rcond=None)
    q, _ = np.linalg.qr(psi)
    h = np.sum(q * q, axis=1)  # leverages, diagonal of the hat matrix
    resid = (y - psi @ coef) / np.maximum(1.0 - h, 1e-12)
    loo = float(np.mean(resid**2) / np.var(y)) if np.var(y) > 0 else 0.0
    return PolynomialChaos(index, coef, names, loo)


def fit_pce_adaptive(u, y, max_degree: int = 6, names: Sequence[str] | None = None) -> PolynomialChaos:
    """The :func:`fit_pce` of total degree 1 .. max_degree with the smallest leave-one-out error
    among those with at most half as many terms as points."""
    n = int(np.isfinite(np.asarray(y, dtype=np.float64)).sum())
    d = np.asarray(u).shape[1]
    best = None
    for deg in range(1, max_degree + 1):
        if math.comb(d + deg, deg) > n // 2:
            break
        p = fit_pce(u, y, deg, names)
        if best is None or p.loo_error < best.loo_error:
            best = p
    if best is None:
        raise SpecError("max_degree", f"enough points for a degree-1 expansion ({d + 1} terms, {n} points)", n)
    return best
