"""Truth tests of taichi_launch.reference.turbulence (thesis §5.2.6, eqs. 5.36-5.48).

References nobody here wrote: the printed altitude laws (values worked out by hand from
eqs. 5.36-5.38), scipy.signal.lfilter with the printed filter coefficients, the exact
variance of the printed filters from scipy.linalg.solve_discrete_lyapunov, the MIL-F-8785C
Dryden spectra (analytic |H(j omega)|^2), their autocovariance by scipy.integrate.quad, and
scipy.signal.welch; for the von Karman variant the exact MIL-F-8785C / MIL-HDBK-1797 von
Karman spectra (with their 5/6 and 11/6 powers, not the rational approximation).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal

from taichi_launch.reference import turbulence as rt
from taichi_launch.reference.rng import turbulence_normals
from taichi_launch.reference.turbulence import STATE_SIZE, _arma21, dryden_params, dryden_step

DT = 1.0 / 60.0


# ---------------------------------------------------------------- altitude laws 5.36-5.38

# (h m, L_u m, sigma_u m/s) worked out by hand from the printed piecewise laws.
PRINTED = [
    (0.0, 200.0, 4.0),
    (1000.0, 350.0, 2.5),
    (1999.0, 499.85, 1.0015),
    (2000.0, 500.0, 1.0),  # second branch starts at 2000 (continuous)
    (5000.0, 710.0, 0.7),
    (10000.0, 1060.0, 0.2),  # third branch starts at 10000 (continuous)
    (15000.0, 1560.0, 0.15),
    (20000.0, 2060.0, 0.1),  # third branch includes 20000
    (20000.5, 3000.0, 0.05),  # L_u jumps to 3000, sigma_u to 0.05 above 20 km
    (30000.0, 3000.0, 0.05),  # 0.05 up to and including 30 km
    (30000.5, 3000.0, 0.0),  # no turbulence above 30 km
    (80000.0, 3000.0, 0.0),
]


def test_dryden_params_printed_values():
    h, L_u, s_u = (np.array(c) for c in zip(*PRINTED))
    got = dryden_params(h)
    np.testing.assert_allclose(got[0], L_u, rtol=1e-14)
    np.testing.assert_allclose(got[3], s_u, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(got[1], 0.7 * L_u, rtol=1e-14)  # eq. 5.38
    np.testing.assert_allclose(got[2], 0.5 * L_u, rtol=1e-14)
    np.testing.assert_allclose(got[4], 0.8 * s_u, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(got[5], 0.6 * s_u, rtol=1e-14, atol=1e-15)
    assert not got[6].any()


def test_dryden_params_continuity_where_printed_continuous():
    for hb in (2000.0, 10000.0):
        lo, hi = dryden_params(np.array([hb - 1e-6, hb]))[0::3][:2]
        assert abs(lo[0] - lo[1]) < 1e-6 and abs(hi[0] - hi[1]) < 1e-6


def test_dryden_params_negative_altitude_held_at_zero_and_flagged():
    got = dryden_params(np.array([-1.0, -5000.0, 0.0, np.nan]))
    for q in got[:6]:
        assert q[0] == q[2] and q[1] == q[2]
        assert np.isnan(q[3])
    np.testing.assert_array_equal(got[6], [True, True, False, False])


# ------------------------------------------------------------- thesis variant 5.39-5.48


def printed_coefficients(L, sigma, V, dt, order):
    """(b, a) of eq. 5.41-5.43 (order 1) or 5.44-5.48 (order 2), for scipy.signal.lfilter."""
    tau = L / V  # 5.39
    r = 2.0 * tau / dt  # 5.40
    A, B = 1.0 + r, 1.0 - r  # 5.42 (also read into 5.45 and 5.48)
    if order == 1:
        b0 = sigma * math.sqrt(2.0 * L / V) / A  # 5.43
        return [b0, b0], [1.0, B / A]  # 5.41
    beta = r / math.sqrt(3.0)  # 5.46
    C, D = 1.0 + beta, 1.0 - beta
    scale = sigma * math.sqrt(2.0 * L / V) / A**2  # 5.48
    return [scale * C, scale * (C + D), scale * D], [1.0, 2.0 * B / A, (B / A) ** 2]  # 5.44-5.47


def run(variant, eta, h, V, k_sigma=1.0, dt=DT, state=None):
    """Drive dryden_step over eta (steps, N, 3) with constant h, V (N,); gusts (steps, N, 3)."""
    n = eta.shape[1]
    state = np.zeros((n, STATE_SIZE)) if state is None else state
    out = np.empty_like(eta)
    for k in range(eta.shape[0]):
        state, out[k], _ = dryden_step(state, eta[k], h, V, k_sigma, dt, variant)
    return out, state


def test_thesis_variant_is_lfilter_of_printed_coefficients():
    """Equal to 1e-12 of the signal's peak; the double pole at 1 - 2/r amplifies rounding
    as r^2 (both recursions are that far from an extended-precision one), so the slowest
    case (V = 12 m/s, r = 1715 on v) gets 1e-12 (r / 1000)^2."""
    h = np.array([300.0, 4000.0, 15000.0, 25000.0])
    V = np.array([12.0, 240.0, 700.0, 1500.0])
    eta = np.random.default_rng(7).standard_normal((3000, h.size, 3))
    gust, _ = run("thesis", eta, h, V)
    params = dryden_params(h)
    for i in range(h.size):
        for axis in range(3):
            b, a = printed_coefficients(params[axis][i], params[3 + axis][i], V[i], DT, 1 if axis == 0 else 2)
            ref = scipy.signal.lfilter(b, a, eta[:, i, axis])
            r = 2.0 * params[axis][i] / V[i] / DT
            tol = 1e-12 * max(1.0, (r / 1000.0) ** 2) * np.abs(ref).max()
            assert np.abs(gust[:, i, axis] - ref).max() < tol, (i, axis)


def exact_variance(b, a):
    """Stationary output variance of b/a driven by unit white noise (discrete Lyapunov)."""
    A, B, C, D = scipy.signal.tf2ss(b, a)
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    return float((C @ P @ C.T + D @ D.T)[0, 0])


# ----------------------------------------------- long runs, both variants (shared noise)

# (h m, V m/s): low, mid and high altitude; tau_u = L_u / V between 0.6 s and 1 s so that
# 600 members x 3072 steps give ~12 000 independent samples per axis (std to ~0.3%) and
# 3000 periodograms per Welch bin (~1.8% per bin).
CASES = [(500.0, 300.0), (5000.0, 900.0), (12000.0, 2000.0)]
MEMBERS = 600
BURN = 400
STEPS = 3072
NPERSEG = 1024


@pytest.fixture(scope="module")
def long_run():
    """Both variants on the same normals: all cases side by side as members of one batch."""
    h = np.repeat([c[0] for c in CASES], MEMBERS)
    V = np.repeat([c[1] for c in CASES], MEMBERS)
    rng = np.random.default_rng(20261213)
    state = {v: np.zeros((h.size, STATE_SIZE)) for v in ("thesis", "milspec")}
    milspec = np.empty((3, h.size, STEPS), dtype=np.float32)
    th_sum2 = np.zeros((h.size, 3))
    for k in range(BURN + STEPS):
        eta = rng.standard_normal((h.size, 3))
        state["thesis"], g_t, _ = dryden_step(state["thesis"], eta, h, V, 1.0, DT, "thesis")
        state["milspec"], g_m, _ = dryden_step(state["milspec"], eta, h, V, 1.0, DT, "milspec")
        if k >= BURN:
            milspec[:, :, k - BURN] = g_m.T
            th_sum2 += g_t * g_t
    return milspec, th_sum2 / STEPS


def _case_members(i):
    return slice(i * MEMBERS, (i + 1) * MEMBERS)


def _params(h):
    p = dryden_params(np.array([h]))
    return [float(q[0]) for q in p[:6]]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_milspec_long_run_std_is_sigma(long_run, case):
    milspec, _ = long_run
    sigma = np.array(_params(CASES[case][0])[3:6])
    std = milspec[:, _case_members(case), :].std(axis=(1, 2), dtype=np.float64)
    np.testing.assert_allclose(std / sigma, 1.0, atol=0.02)


def mil_spectrum_hz(f, L, sigma, V, axis):
    """One-sided PSD in (m/s)^2/Hz of the MIL-F-8785C Dryden forms: 2 pi |H(j 2 pi f)|^2."""
    s = 2j * np.pi * f
    if axis == 0:
        H = sigma * np.sqrt(2.0 * L / (np.pi * V)) / (1.0 + L * s / V)
    else:
        H = sigma * np.sqrt(L / (np.pi * V)) * (1.0 + np.sqrt(3.0) * L * s / V) / (1.0 + L * s / V) ** 2
    return 2.0 * np.pi * np.abs(H) ** 2


@pytest.mark.parametrize("case", range(len(CASES)))
def test_milspec_welch_psd_matches_mil_spectra(long_run, case):
    """Welch PSD (mean over members, in 4-bin bands of 0.23 Hz) within 10% of the analytic
    spectra below a quarter of the Nyquist frequency (7.5 Hz), and within 5% below 1/16 of
    it (1.9 Hz). The sampled process's spectrum is the continuous one aliased: the folded
    1/f^2 tail adds ~5% at 7.5 Hz and under 1% below 1.9 Hz."""
    milspec, _ = long_run
    h, V = CASES[case]
    p = _params(h)
    f, P = scipy.signal.welch(milspec[:, _case_members(case), :], fs=1.0 / DT, nperseg=NPERSEG, detrend=False, axis=-1)
    P = P.mean(axis=1, dtype=np.float64)
    keep = (f > 0.0) & (f <= 0.25 * 0.5 / DT)
    for axis in range(3):
        ref = mil_spectrum_hz(f, p[axis], p[3 + axis], V, axis)
        ratio = P[axis, keep] / ref[keep]
        bands = ratio[: ratio.size // 4 * 4].reshape(-1, 4).mean(axis=1)
        assert np.all(np.abs(bands - 1.0) < 0.10), (axis, bands)
        assert np.all(np.abs(bands[:8] - 1.0) < 0.05), (axis, bands[:8])


@pytest.mark.parametrize("case", range(len(CASES)))
def test_thesis_long_run_std(long_run, case):
    """Exact variance of the printed filters (discrete Lyapunov) within 2%; and about
    sigma sqrt(dt) (u) and sigma sqrt(2 dt / 3) (v, w), as design.md says."""
    _, th_var = long_run
    h, V = CASES[case]
    p = _params(h)
    std = np.sqrt(th_var[_case_members(case)].mean(axis=0))
    for axis in range(3):
        b, a = printed_coefficients(p[axis], p[3 + axis], V, DT, 1 if axis == 0 else 2)
        assert abs(std[axis] / math.sqrt(exact_variance(b, a)) - 1.0) < 0.02
    ratio = std / (np.array(p[3:6]) * math.sqrt(DT))
    assert 0.95 < ratio[0] < 1.0  # u: sqrt(2 tau / (2 tau + dt)) ~ 0.995
    assert np.all((0.78 < ratio[1:]) & (ratio[1:] < 0.85))  # v, w: ~ sqrt(2/3) = 0.816


# --------------------------------------------------------- milspec discretisation exactness


def mil_autocovariance(tau, axis):
    """R(tau) / sigma^2 of the MIL spectrum with L = V = 1, by quad of the cosine transform."""

    def phi(w):  # one-sided in rad/s, sigma = 1, L / V = 1
        if axis == 0:
            return (2.0 / np.pi) / (1.0 + w * w)
        return (1.0 / np.pi) * (1.0 + 3.0 * w * w) / (1.0 + w * w) ** 2

    if tau == 0.0:
        return scipy.integrate.quad(phi, 0.0, np.inf)[0]
    return scipy.integrate.quad(phi, 0.0, np.inf, weight="cos", wvar=tau)[0]


@pytest.mark.parametrize("a", [1e-4, 1e-3, 0.02, 0.3, 2.0])
def test_milspec_arma_has_sampled_mil_autocovariance(a):
    """The v/w ARMA(2,1) (pole, MA coefficient, innovation of _arma21) reproduces the
    sampled autocovariance of the MIL-F-8785C lateral spectrum at lags 0..4, a = V dt / L."""
    p, b, s = _arma21(np.float64(a))
    n = int(50.0 / a) + 50
    impulse = np.zeros(n)
    impulse[0] = 1.0
    hk = s * scipy.signal.lfilter([1.0, b], [1.0, -2.0 * p, p * p], impulse)
    for m in range(5):
        acov = np.dot(hk[: n - m], hk[m:])
        assert abs(acov - mil_autocovariance(m * a, 1)) < 2e-8, (a, m)
    assert abs(b) < 1.0  # invertible factor


def test_milspec_u_is_exact_ar1_of_mil_u_process():
    """One step of dryden_step on the u axis: y_k = p y_{k-1} + sqrt(1 - p^2) eta with
    p = R_u(dt) / R_u(0) of the MIL longitudinal spectrum (quad)."""
    h, V = np.array([1000.0]), np.array([50.0])
    L_u, sigma_u = dryden_params(h)[0][0], dryden_params(h)[3][0]
    p = mil_autocovariance(V[0] * DT / L_u, 0) / mil_autocovariance(0.0, 0)
    state = np.zeros((1, STATE_SIZE))
    state[0, 0] = 0.7  # unit-variance y[k-1] of the u axis
    _, g, _ = dryden_step(state, np.array([[0.0, 0.0, 0.0]]), h, V, 1.0, DT, "milspec")
    assert abs(g[0, 0] - sigma_u * 0.7 * p) < 1e-9
    _, g, _ = dryden_step(np.zeros((1, STATE_SIZE)), np.array([[1.0, 0.0, 0.0]]), h, V, 1.0, DT, "milspec")
    assert abs(g[0, 0] - sigma_u * math.sqrt(1.0 - p * p)) < 1e-9


# ------------------------------------------------------------------- behaviour and inputs


@pytest.mark.parametrize("variant", ["thesis", "milspec", "vonkarman"])
def test_suppression_below_10_m_s(variant):
    state = np.random.default_rng(1).standard_normal((5, STATE_SIZE))
    eta = np.ones((5, 3))
    V = np.array([0.0, 9.999, np.nan, 10.0, 200.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by zero at V = 0
        s_new, g, _ = dryden_step(state, eta, np.full(5, 1000.0), V, 1.0, DT, variant)
    assert np.all(s_new[:3] == 0.0) and np.all(g[:3] == 0.0)
    assert np.all(g[3:] != 0.0) and np.all(s_new[3:, 0::4] != 0.0)


@pytest.mark.parametrize("variant", ["thesis", "milspec", "vonkarman"])
def test_k_sigma_scales_gusts(variant):
    eta = np.random.default_rng(2).standard_normal((200, 4, 3))
    h = np.array([100.0, 3000.0, 12000.0, 22000.0])
    V = np.array([30.0, 250.0, 600.0, 900.0])
    g1, _ = run(variant, eta, h, V, k_sigma=1.0)
    g25, _ = run(variant, eta, h, V, k_sigma=np.array([2.5, 2.5, 2.5, 2.5]))
    g0, _ = run(variant, eta, h, V, k_sigma=0.0)
    np.testing.assert_allclose(g25, 2.5 * g1, rtol=0.0, atol=1e-12 * np.abs(g25).max())
    assert np.all(g0 == 0.0) and np.abs(g1).max() > 0.0


@pytest.mark.parametrize("variant", ["thesis", "milspec", "vonkarman"])
def test_no_turbulence_above_30_km(variant):
    eta = np.random.default_rng(3).standard_normal((50, 2, 3))
    g, _ = run(variant, eta, np.array([30001.0, 60000.0]), np.array([1500.0, 2500.0]))
    assert np.all(g == 0.0)


@pytest.mark.parametrize("variant", ["thesis", "milspec", "vonkarman"])
def test_gusts_pure_function_of_seed_and_step(variant):
    """A member replayed alone (its seed, its h and V) gets exactly its gusts in a batch."""
    rng = np.random.default_rng(4)
    n, steps, j = 32, 150, 13
    seeds = rng.integers(0, 2**64, size=n, dtype=np.uint64)
    h = rng.uniform(0.0, 25000.0, n)
    V = rng.uniform(5.0, 900.0, n)
    state_b, state_1 = np.zeros((n, STATE_SIZE)), np.zeros((1, STATE_SIZE))
    for k in range(steps):
        Vk = V + 20.0 * np.sin(0.05 * k)  # crosses 10 m/s for the slow members
        state_b, g_b, _ = dryden_step(state_b, turbulence_normals(seeds, k), h, Vk, 1.3, DT, variant)
        state_1, g_1, _ = dryden_step(
            state_1, turbulence_normals(seeds[j : j + 1], k), h[j : j + 1], Vk[j : j + 1], 1.3, DT, variant
        )
        np.testing.assert_array_equal(g_1[0], g_b[j])
    np.testing.assert_array_equal(state_1[0], state_b[j])


def test_negative_altitude_flag_passes_through():
    _, _, flag = dryden_step(
        np.zeros((2, STATE_SIZE)), np.ones((2, 3)), np.array([-3.0, 3.0]), np.array([100.0, 100.0]), 1.0, DT, "milspec"
    )
    np.testing.assert_array_equal(flag, [True, False])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"variant": "dryden"}, "variant"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.01}, "dt"),
        ({"k_sigma": -1.0}, "k_sigma"),
        ({"state": np.zeros((2, STATE_SIZE - 1))}, "state"),
        ({"eta": np.zeros((2, 2))}, "eta"),
    ],
)
def test_bad_input_raises(kwargs, match):
    args = dict(
        state=np.zeros((2, STATE_SIZE)),
        eta=np.zeros((2, 3)),
        h=np.zeros(2),
        V=np.full(2, 50.0),
        k_sigma=1.0,
        dt=DT,
        variant="milspec",
    )
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        dryden_step(**args)


# ------------------------------------------------------------------ von Karman variant


def vk_exact_hz(f, L, sigma, V, axis):
    """One-sided PSD in (m/s)^2/Hz of the exact MIL-F-8785C von Karman forms (MIL-HDBK-1797):
    Phi_u(omega) = sigma^2 (2 L / (pi V)) / (1 + (1.339 L omega / V)^2)^(5/6),
    Phi_v,w(omega) = sigma^2 (L / (pi V)) (1 + 8/3 (1.339 L omega / V)^2)
    / (1 + (1.339 L omega / V)^2)^(11/6), per Hz 2 pi Phi(2 pi f)."""
    k2 = (1.339 * 2.0 * np.pi * np.asarray(f) * L / V) ** 2
    if axis == 0:
        phi = sigma**2 * 2.0 * L / (np.pi * V) / (1.0 + k2) ** (5.0 / 6.0)
    else:
        phi = sigma**2 * L / (np.pi * V) * (1.0 + 8.0 / 3.0 * k2) / (1.0 + k2) ** (11.0 / 6.0)
    return 2.0 * np.pi * phi


def vk_exact_aliased_hz(f, L, sigma, V, axis, dt, n_alias=4000):
    """The exact von Karman PSD of the process sampled every dt: sum_n S(|f + n / dt|)
    (the tail beyond n_alias adds < 0.1 % below a quarter of Nyquist)."""
    n = np.arange(1, n_alias + 1)[:, None]
    fs = 1.0 / dt
    return (
        vk_exact_hz(f, L, sigma, V, axis)
        + vk_exact_hz(n * fs + f, L, sigma, V, axis).sum(axis=0)
        + vk_exact_hz(n * fs - f, L, sigma, V, axis).sum(axis=0)
    )


def _vk_rational(x, zeros, poles, dc):
    """|H(j x)|^2 of the approximation written from its zeros and poles (x = omega L / V)."""
    out = np.full_like(np.asarray(x, dtype=float), dc)
    for z in zeros:
        out = out * (1.0 + (x / z) ** 2)
    for p in poles:
        out = out / (1.0 + (x / p) ** 2)
    return out


VK_FORMS = [(0, rt.VK_U_ZEROS, rt.VK_U_POLES, 2.0 / np.pi), (1, rt.VK_VW_ZEROS, rt.VK_VW_POLES, 1.0 / np.pi)]


@pytest.mark.parametrize("axis, zeros, poles, dc", VK_FORMS)
def test_vonkarman_rational_approximation(axis, zeros, poles, dc):
    """The fitted forms: stable and minimum phase (real negative poles and zeros), exact DC,
    unit variance (scipy quad of the spectrum), within -0.7 % / +2.2 % of the exact
    von Karman spectrum for omega L / V in [1e-3, 100]."""
    assert all(z > 0 for z in zeros) and all(p > 0 for p in poles) and len(set(poles)) == 4
    var = scipy.integrate.quad(
        lambda x: _vk_rational(x, zeros, poles, dc), 0.0, np.inf, limit=2000, epsabs=1e-13, epsrel=1e-12
    )[0]
    assert abs(var - 1.0) < 1e-8
    x = np.geomspace(1e-3, 100.0, 4000)
    ratio = _vk_rational(x, zeros, poles, dc) / (vk_exact_hz(x / (2.0 * np.pi), 1.0, 1.0, 1.0, axis) / (2.0 * np.pi))
    assert ratio.min() > 0.993 and ratio.max() < 1.022, (ratio.min(), ratio.max())


def vk_autocovariance(t, zeros, poles, dc):
    """R(t) / sigma^2 of the rational approximation (L = V = 1) by quad of its cosine transform."""
    f = lambda x: _vk_rational(x, zeros, poles, dc)  # noqa: E731
    if t == 0.0:
        return scipy.integrate.quad(f, 0.0, np.inf, limit=2000, epsabs=1e-13)[0]
    return scipy.integrate.quad(f, 0.0, np.inf, weight="cos", wvar=t, limlst=200)[0]


@pytest.mark.parametrize("a", [1e-4, 1e-3, 0.02, 0.3, 1.5])
@pytest.mark.parametrize("axis, zeros, poles, dc", VK_FORMS)
def test_vonkarman_arma_has_sampled_autocovariance(a, axis, zeros, poles, dc):
    """The modal ARMA(4,3) (P, rho, s of _vk_arma) has the autocovariance of the sampled
    continuous process at lags 0..5 (quad of the spectrum, independent of the partial
    fractions used inside), a = V dt / L; invertible MA roots imply rho, s finite."""
    weights = rt.VK_U_WEIGHTS if axis == 0 else rt.VK_VW_WEIGHTS
    P, rho, s = (np.asarray(v)[0] for v in rt._vk_arma(np.array([a]), poles, weights))
    n = int(60.0 / (min(poles) * a)) + 60
    m = np.arange(n)
    h = s * (rho[:, None] * P[:, None] ** m).sum(axis=0)  # impulse response of y
    for lag in range(6):
        acov = np.dot(h[: n - lag], h[lag:])
        assert abs(acov - vk_autocovariance(lag * a, zeros, poles, dc)) < 1e-7, (a, lag)
    assert np.all(np.isfinite(rho)) and np.isfinite(s) and s > 0.0


@pytest.mark.parametrize("axis, poles", [(0, rt.VK_U_POLES), (1, rt.VK_VW_POLES)])
def test_vonkarman_ma_roots_real_and_invertible_over_range(axis, poles):
    """For a = V dt / L in [1e-7, 2] (V >= 10 m/s, L <= 3000 m at dt = 1/60 s gives a >= 5.6e-5;
    a = 2 is V dt = 2 L) the stationary variance of the modal ARMA is 1 to 1e-9
    (s^2 sum_ij rho_i rho_j / (1 - P_i P_j)) and the lag-one autocovariance is
    sum_i r_i P_i, with the weights r_i and the poles (not through the MA factorisation)."""
    weights = rt.VK_U_WEIGHTS if axis == 0 else rt.VK_VW_WEIGHTS
    assert abs(sum(weights) - 1.0) < 1e-12
    a = np.geomspace(1e-7, 2.0, 400)
    P, rho, s = rt._vk_arma(a, poles, weights)
    assert np.all(np.isfinite(rho)) and np.all(s > 0.0)
    cross = rho[:, :, None] * rho[:, None, :] / (1.0 - P[:, :, None] * P[:, None, :])
    var = s**2 * cross.sum(axis=(1, 2))
    lag1 = s**2 * (cross * P[:, :, None]).sum(axis=(1, 2))
    np.testing.assert_allclose(var, 1.0, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(lag1, (np.asarray(weights) * P).sum(axis=1), rtol=0.0, atol=1e-9)


# (h m, V m/s): low, mid and high altitude at launcher speeds; tau_u = L_u / V = 0.92, 1.18,
# 1.05 s (tau_w half of it). 1000 members x 4096 steps: the variance of u (correlation time
# ~tau_u) to ~0.7 % (one standard error), the Welch bins to ~1.4 %.
VK_CASES = [(500.0, 300.0), (5000.0, 600.0), (12000.0, 1200.0)]
VK_MEMBERS = 1000
VK_STEPS = 4096


@pytest.fixture(scope="module")
def vk_long_run():
    h = np.repeat([c[0] for c in VK_CASES], VK_MEMBERS)
    V = np.repeat([c[1] for c in VK_CASES], VK_MEMBERS)
    rng = np.random.default_rng(20261216)
    state = np.zeros((h.size, STATE_SIZE))
    out = np.empty((3, h.size, VK_STEPS), dtype=np.float32)
    for k in range(BURN + VK_STEPS):
        state, g, _ = dryden_step(state, rng.standard_normal((h.size, 3)), h, V, 1.0, DT, "vonkarman")
        if k >= BURN:
            out[:, :, k - BURN] = g.T
    return out


@pytest.mark.slow
@pytest.mark.parametrize("case", range(len(VK_CASES)))
def test_vonkarman_long_run_variance_is_sigma2(vk_long_run, case):
    sigma = np.array(_params(VK_CASES[case][0])[3:6])
    x = vk_long_run[:, case * VK_MEMBERS : (case + 1) * VK_MEMBERS, :].astype(np.float64)
    var = (x * x).mean(axis=(1, 2))
    np.testing.assert_allclose(var / sigma**2, 1.0, atol=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("case", range(len(VK_CASES)))
def test_vonkarman_welch_psd_matches_exact_von_karman(vk_long_run, case):
    """Welch PSD (mean over members, 4-bin bands of 0.23 Hz) against the EXACT von Karman
    spectra: within 10 % of the sampled (aliased) exact spectrum, sum_n S(f + n/dt), up to a
    quarter of Nyquist (7.5 Hz); within 10 % of the exact spectrum itself up to 1/8 of Nyquist
    (3.75 Hz). Between 3.75 and 7.5 Hz the folded f^(-5/3) tail lifts any exactly sampled
    process above S(f) (the exactly sampled exact von Karman by 13.5 % at 7.5 Hz; this one,
    whose approximation falls as f^-2 above omega L / V ~ 100, by 8-11 %: docs)."""
    h, V = VK_CASES[case]
    p = _params(h)
    x = vk_long_run[:, case * VK_MEMBERS : (case + 1) * VK_MEMBERS, :]
    f, P = scipy.signal.welch(x, fs=1.0 / DT, nperseg=NPERSEG, detrend=False, axis=-1)
    P = P.mean(axis=1, dtype=np.float64)
    keep = (f > 0.0) & (f <= 0.25 * 0.5 / DT)
    for axis in range(3):
        fk = f[keep]
        aliased = P[axis, keep] / vk_exact_aliased_hz(fk, p[axis], p[3 + axis], V, axis, DT)
        plain = P[axis, keep] / vk_exact_hz(fk, p[axis], p[3 + axis], V, axis)
        bands = aliased[: aliased.size // 4 * 4].reshape(-1, 4).mean(axis=1)
        assert np.all(np.abs(bands - 1.0) < 0.10), (axis, bands)
        low = plain[: plain.size // 8 * 4].reshape(-1, 4).mean(axis=1)  # f <= 3.75 Hz
        assert np.all(np.abs(low - 1.0) < 0.10), (axis, low)
