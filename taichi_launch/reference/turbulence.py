"""Dryden turbulence: altitude laws (eqs. 5.36-5.38) and one filter update per time step.

Thesis §5.2.6. The body-frame gust v_turb,B = [u_g, v_g, w_g] (eq. 5.34) is the output of
three shaping filters driven by the step's unit normals eta_u, eta_v, eta_w (eq. 5.35, drawn
by :func:`taichi_launch.reference.rng.turbulence_normals`). Three variants (design.md,
"Dryden turbulence: the two variants"; derivations in docs/models/turbulence.md):

* ``"thesis"``: eqs. 5.39-5.48 verbatim (bilinear-transform filters driven by the unit
  normals without rescaling; their output standard deviation is about sigma * sqrt(dt)).
* ``"milspec"``: the MIL-F-8785C Dryden spectra, discretised EXACTLY: the longitudinal
  axis is the AR(1) of the sampled first-order process, the lateral and vertical axes the
  ARMA(2,1) of the sampled second-order process (spectral factorisation of the sampled
  autocovariance). The discrete process has the continuous variance sigma^2 and the
  (aliased) continuous spectrum, with one normal per axis per step.
* ``"vonkarman"``: the MIL-F-8785C / MIL-HDBK-1797 von Karman spectra through a rational
  approximation with three real zeros and four real poles per axis (fitted by
  scripts/fit_vonkarman.py: exact DC value, unit variance, within +1.2 % (u) and
  -0.6/+2.1 % (v, w) of the exact spectra for omega L / V <= 100), discretised exactly in
  the same way: the sampled process is an ARMA(4,3), obtained by spectral factorisation of
  its sampled autocovariance (a sum of four exponentials) and run in parallel (modal) form.

Per-member state (``STATE_SIZE`` = 12 float64): axis block a in (u, v, w) = (0, 1, 2).
``"thesis"`` and ``"milspec"``: ``state[4a + 0] = y[k-1]``, ``state[4a + 1] = y[k-2]``,
``state[4a + 2] = eta[k-1]``, ``state[4a + 3] = eta[k-2]``; in ``"thesis"`` y is the gust
itself (m/s); in ``"milspec"`` y is the unit-variance process (dimensionless) and the gust is
k_sigma * sigma(h) * y. A filter ignores the slots it does not need (the first-order axes read
only y[k-1] and eta[k-1]). ``"vonkarman"``: ``state[4a + i]`` = mode i (i = 0..3, poles in the
order of VK_U_POLES / VK_VW_POLES) of the unit-variance process y (dimensionless), y[k] =
s * sum_i state[4a + i], gust k_sigma * sigma(h) * y. A new member starts from zeros.

Gusts are zero, and ALL filter states are reset to zero, where V < 10 m/s (§5.2.6,
"Activation logic"); V is the air-relative forward body speed without gusts, |v_rel,B,x|.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "STATE_SIZE",
    "V_MIN",
    "VARIANTS",
    "VK_U_ZEROS",
    "VK_U_POLES",
    "VK_VW_ZEROS",
    "VK_VW_POLES",
    "dryden_params",
    "dryden_step",
]

#: Length of the per-member Dryden state vector (layout in the module docstring).
STATE_SIZE = 12
#: Forward airspeed below which turbulence is suppressed, m/s (§5.2.6).
V_MIN = 10.0
VARIANTS = ("thesis", "milspec", "vonkarman")
#: Ratios L_v/L_u, L_w/L_u, sigma_v/sigma_u, sigma_w/sigma_u (eq. 5.38).
L_RATIO = (1.0, 0.7, 0.5)
SIGMA_RATIO = (1.0, 0.8, 0.6)
_SQRT3 = np.sqrt(3.0)

#: Zeros and poles (in units of V / L, i.e. of s L / V) of the rational approximations of the
#: von Karman spectra, H(s) = sqrt(Phi(0)) prod(1 + s tau / z_i) / prod(1 + s tau / p_i),
#: tau = L / V, Phi_u(0) = 2 sigma^2 tau / pi, Phi_v,w(0) = sigma^2 tau / pi (MIL-F-8785C
#: forms, one-sided in rad/s). Fitted by scripts/fit_vonkarman.py (6 significant digits; the
#: last pole restores the unit variance exactly). Exact spectra:
#: Phi_u = sigma^2 (2 L / (pi V)) / (1 + (1.339 L omega / V)^2)^(5/6),
#: Phi_v,w = sigma^2 (L / (pi V)) (1 + 8/3 (1.339 L omega / V)^2) / (1 + (1.339 L omega / V)^2)^(11/6).
VK_U_ZEROS = (2.17999, 10.3106, 55.0018)
VK_U_POLES = (0.813816, 2.77733, 13.5314, 75.34370952094727)
VK_VW_ZEROS = (0.383415, 5.71301, 40.6475)
VK_VW_POLES = (0.487498, 1.18821, 7.82518, 58.151719627265045)
#: Newton iterations for the largest root of the MA polynomial (4 reach machine precision for
#: 1e-7 <= a <= 2; tests/test_turbulence.py checks the roots against numpy.roots).
VK_NEWTON = 8


def _vk_residues(zeros, poles, dc):
    """Host-only. Weights r_i of the autocovariance R(t) / sigma^2 = sum_i r_i exp(-p_i t / tau).

    r_i = pi Res_{s=-p_i} H(s) H(-s) (time in units of tau, one-sided PSD, H(0)^2 = dc / 1):
    r_i = pi p_i dc prod_j (1 - p_i^2 / z_j^2) / (prod_{j != i} (1 - p_i / p_j) prod_j (1 + p_i / p_j)).
    Their sum is the variance of the approximation (1 for the fitted forms).
    """
    out = []
    for i, p in enumerate(poles):
        num = np.prod([(1.0 - p / z) * (1.0 + p / z) for z in zeros])
        den = np.prod([1.0 - p / q for j, q in enumerate(poles) if j != i]) * np.prod([1.0 + p / q for q in poles])
        out.append(float(np.pi * p * dc * num / den))
    return tuple(out)


#: Autocovariance weights of the u and v, w approximations (unit sigma); each tuple sums to 1.
VK_U_WEIGHTS = _vk_residues(VK_U_ZEROS, VK_U_POLES, 2.0 / np.pi)
VK_VW_WEIGHTS = _vk_residues(VK_VW_ZEROS, VK_VW_POLES, 1.0 / np.pi)


def _length_u(h):
    """L_u(h) of eq. 5.36 for h >= 0 (m -> m), NaN propagates (else branch)."""
    hk = h / 1000.0
    return np.where(
        h > 20000.0,
        3000.0,
        np.where(
            h >= 10000.0,
            1060.0 + 100.0 * (hk - 10.0),
            np.where(h >= 2000.0, 500.0 + 70.0 * (hk - 2.0), 200.0 + 150.0 * hk),
        ),
    )


def _sigma_u(h):
    """sigma_u(h) of eq. 5.37 for h >= 0 (m -> m/s), NaN propagates (else branch)."""
    hk = h / 1000.0
    return np.where(
        h > 30000.0,
        0.0,
        np.where(
            h > 20000.0,
            0.05,
            np.where(
                h >= 10000.0, 0.2 - 0.01 * (hk - 10.0), np.where(h >= 2000.0, 1.0 - 0.1 * (hk - 2.0), 4.0 - 1.5 * hk)
            ),
        ),
    )


def dryden_params(h):
    """Dryden length scales and intensities at altitude h (eqs. 5.36-5.38).

    h: (N,) altitude, m. Returns (L_u, L_v, L_w, sigma_u, sigma_v, sigma_w, flag): lengths
    in m, intensities in m/s, each (N,); flag (N,) bool is True where h < 0 and the laws
    were evaluated at h = 0 (the printed first branch would give L_u <= 0 below -1333 m).
    Boundaries exactly as printed: L_u: [0, 2000) | [2000, 10000) | [10000, 20000] |
    (20000, inf) (continuous at 2 and 10 km, jump 2060 -> 3000 m above 20 km);
    sigma_u: [0, 2000) | [2000, 10000) | [10000, 20000] | (20000, 30000] | (30000, inf)
    (continuous at 2 and 10 km, jumps 0.1 -> 0.05 above 20 km and 0.05 -> 0 above 30 km).
    L_v = 0.7 L_u, L_w = 0.5 L_u, sigma_v = 0.8 sigma_u, sigma_w = 0.6 sigma_u. NaN in, NaN out.
    """
    h = np.asarray(h, dtype=np.float64)
    flag = h < 0.0
    h_c = np.where(flag, 0.0, h)
    L_u = _length_u(h_c)
    s_u = _sigma_u(h_c)
    return (L_u, L_RATIO[1] * L_u, L_RATIO[2] * L_u, s_u, SIGMA_RATIO[1] * s_u, SIGMA_RATIO[2] * s_u, flag)


def _thesis_first_order(y1, e1, eta, sigma, L, V, dt):
    """u_g[k] of eqs. 5.39-5.43: tau = L/V, r = 2 tau/dt, A = 1 + r, B = 1 - r, b0 = b1."""
    r = 2.0 * (L / V) / dt
    A = 1.0 + r
    B = 1.0 - r
    b0 = sigma * np.sqrt(2.0 * L / V) / A
    return -(B / A) * y1 + b0 * eta + b0 * e1


def _thesis_second_order(y1, y2, e1, e2, eta, sigma, L, V, dt):
    """y[k] of eqs. 5.44-5.48, with A = 1 + r, B = 1 - r of eq. 5.42 (5.45 leaves A, B open)."""
    r = 2.0 * (L / V) / dt
    A = 1.0 + r
    B = 1.0 - r
    a1 = 2.0 * B / A
    a2 = (B / A) ** 2
    beta = r / _SQRT3
    C = 1.0 + beta
    D = 1.0 - beta
    scale = sigma * np.sqrt(2.0 * L / V) / A**2
    return -a1 * y1 - a2 * y2 + scale * C * eta + scale * (C + D) * e1 + scale * D * e2


def _arma21(a):
    """Pole p, MA coefficient b and innovation std s of the sampled Dryden v/w process.

    a = V dt / L > 0. The sampled unit-variance process with autocovariance
    R[m] = p^|m| (1 - |m| a / 2), p = exp(-a), is y_k = 2p y_{k-1} - p^2 y_{k-2}
    + s (eta_k + b eta_{k-1}). With w_k = y_k - 2p y_{k-1} + p^2 y_{k-2}:
    g0 = var(w) = 1 - p^4 + 2 a p^2, g1 = cov(w_k, w_{k-1}) = -p (1 - p^2 + a (1 + p^2) / 2),
    g0 + 2 g1 = (1 - p)^2 p (2 sinh a - a), and the invertible factor (|b| < 1) is
    b = 2 g1 / (g0 + sqrt((g0 + 2 g1)(g0 - 2 g1))), s^2 = (g0 + sqrt(...)) / 2.
    Written with expm1 so that no digits cancel for small a (a ~ 1e-5 at low speed).
    """
    p = np.exp(-a)
    one_m_p = -np.expm1(-a)
    one_m_p2 = -np.expm1(-2.0 * a)
    p2 = p * p
    g0 = -np.expm1(-4.0 * a) + 2.0 * a * p2
    g1 = -p * (one_m_p2 + 0.5 * a * (1.0 + p2))
    two_sinh_m_a = np.expm1(a) - np.expm1(-a) - a
    root = np.sqrt(one_m_p * one_m_p * p * two_sinh_m_a * (g0 - 2.0 * g1))
    return p, 2.0 * g1 / (g0 + root), np.sqrt(0.5 * (g0 + root))


def _milspec_first_order(y1, eta, L, V, dt):
    """Unit-variance AR(1) of the sampled MIL-F-8785C u process: p = exp(-V dt / L)."""
    a = V * dt / L
    return np.exp(-a) * y1 + np.sqrt(-np.expm1(-2.0 * a)) * eta


def _milspec_second_order(y1, y2, e1, eta, L, V, dt):
    """Unit-variance ARMA(2,1) of the sampled MIL-F-8785C v or w process (see _arma21)."""
    p, b, s = _arma21(V * dt / L)
    return 2.0 * p * y1 - p * p * y2 + s * (eta + b * e1)


def _vk_arma(a, poles, weights):
    """Modal ARMA(4,3) of the sampled unit-variance von Karman process of one axis.

    a: (N,) = V dt / L > 0; poles, weights: the four p_i (units of V / L) and r_i of
    R(t) = sum_i r_i exp(-p_i V t / L). Returns (P, rho, s): P (N, 4) = exp(-p_i a), rho (N, 4),
    s (N,), such that u_i[k] = P_i u_i[k-1] + rho_i eta[k], y[k] = s sum_i u_i[k] has
    autocovariance R(m dt) exactly (docs/models/turbulence.md, "Variant vonkarman"):

    * sampled spectrum S(z) = sum_i r_i (1 - P_i^2) / ((1 - P_i z)(1 - P_i / z)); with
      A(z) = prod_i (1 - P_i / z) and x = 1 - cos(theta) on the unit circle,
      |1 - P e^{-j theta}|^2 = (1 - P)^2 + 2 P x, so the MA part
      G(x) = A A* S = sum_i r_i (1 - P_i^2) prod_{j != i} ((1 - P_j)^2 + 2 P_j x)
      is a cubic g0 + g1 x + g2 x^2 + g3 x^3 in x;
    * its roots x = -y_j (y_j > 0, real for the fitted forms) give the invertible MA
      factors 1 - q_j / z, q_j = 1 / (1 + y_j + sqrt(y_j^2 + 2 y_j)), and s^2 = g3 / (8 q1 q2 q3);
      y3 (largest) by Newton from g2 / g3 (the root sum: monotone convergence), then
      y1 y2 = g0 / (g3 y3) and y1 + y2 = (g1 / g3 - y1 y2) / y3 (no cancellation);
    * partial fractions of prod_j (1 - q_j / z) / A(z): rho_i = prod_j (P_i - q_j) /
      prod_{j != i} (P_i - P_j), differences taken as (1 - q_j) - (1 - P_i) (expm1).
    """
    a = np.asarray(a, dtype=np.float64)
    # the modes on the first axis (4, ...): every per-mode slice below is contiguous
    c = np.asarray(poles, dtype=np.float64).reshape((4,) + (1,) * a.ndim)
    P = np.exp(-c * a)
    om = -np.expm1(-c * a)  # 1 - P_i
    A = om * om  # (1 - P_i)^2
    B = 2.0 * P
    w = np.asarray(weights, dtype=np.float64).reshape(c.shape) * -np.expm1(-2.0 * c * a)  # r_i (1 - P_i^2)
    g0 = g1 = g2 = g3 = 0.0
    for i in range(4):
        j, k, m = (n for n in range(4) if n != i)
        Aj, Ak, Am, Bj, Bk, Bm, wi = A[j], A[k], A[m], B[j], B[k], B[m], w[i]
        g0 = g0 + wi * Aj * Ak * Am
        g1 = g1 + wi * (Bj * Ak * Am + Aj * Bk * Am + Aj * Ak * Bm)
        g2 = g2 + wi * (Bj * Bk * Am + Bj * Ak * Bm + Aj * Bk * Bm)
        g3 = g3 + wi * Bj * Bk * Bm
    y3 = g2 / g3
    for _ in range(VK_NEWTON):
        Q = ((g3 * y3 - g2) * y3 + g1) * y3 - g0  # -G(-y)
        dQ = (3.0 * g3 * y3 - 2.0 * g2) * y3 + g1
        y3 = y3 - Q / dQ
    p12 = g0 / (g3 * y3)
    s12 = (g1 / g3 - p12) / y3
    y2 = 0.5 * (s12 + np.sqrt(s12 * s12 - 4.0 * p12))
    y = np.stack([p12 / y2, y2, y3])
    root = np.sqrt(y * y + 2.0 * y)
    q = 1.0 / (1.0 + y + root)
    om_q = 2.0 * y / (root + y)  # 1 - q_j
    s = np.sqrt(g3 / (8.0 * q[0] * q[1] * q[2]))
    rho = []
    for i in range(4):
        r = (om_q[0] - om[i]) * (om_q[1] - om[i]) * (om_q[2] - om[i])
        for j in range(4):
            if j != i:
                r = r / (om[j] - om[i])
        rho.append(r)
    return np.moveaxis(P, 0, -1), np.stack(rho, axis=-1), s


def _vonkarman_axis(modes, eta, L, V, dt, poles, weights):
    """One step of the modal ARMA(4,3) of one axis: modes (N, 4) -> (modes_new (N, 4), y (N,))."""
    P, rho, s = _vk_arma(V * dt / L, poles, weights)
    modes_new = P * modes + rho * eta[..., None]
    return modes_new, s * modes_new.sum(axis=-1)


def _check_args(state, eta, dt, k_sigma, variant):
    if variant not in VARIANTS:
        raise ValueError(f"dryden_step: variant must be one of {VARIANTS}, got {variant!r}")
    if state.shape[-1:] != (STATE_SIZE,) or eta.shape[-1:] != (3,):
        raise ValueError(
            f"dryden_step: expected state (N, {STATE_SIZE}) and eta (N, 3), got {state.shape} and {eta.shape}"
        )
    if not (dt > 0.0).all():
        raise ValueError(f"dryden_step: dt must be > 0 s, got {dt!r}")
    if (k_sigma < 0.0).any():
        raise ValueError(f"dryden_step: k_sigma must be >= 0 (intensity scale), got min {np.min(k_sigma)!r}")


def dryden_step(state, eta, h, V, k_sigma, dt, variant):
    """One Dryden filter update per member: new state and the gust held over the step.

    state: (N, STATE_SIZE) filter state (layout in the module docstring; zeros to start).
    eta: (N, 3) the step's unit normals eta_u, eta_v, eta_w (eq. 5.35).
    h: (N,) altitude, m (eqs. 5.36-5.38; h < 0 evaluated at 0 and flagged).
    V: (N,) air-relative forward body speed without gusts |v_rel,B,x|, m/s (eq. 5.39).
    k_sigma: (N,) or scalar intensity scale (>= 0) applied to sigma_u, sigma_v, sigma_w.
    dt: time step, s (> 0). variant: "thesis" (eqs. 5.39-5.48 verbatim), "milspec"
    (exact discretisation of the MIL-F-8785C Dryden forms) or "vonkarman" (exact
    discretisation of the rational approximation of the MIL-F-8785C von Karman forms).
    Returns (state_new (N, STATE_SIZE), gust_B (N, 3) [u_g, v_g, w_g] in m/s (eq. 5.34),
    flag (N,) bool from dryden_params). Where V < 10 m/s (or V is NaN) gust and state_new
    are zero. Raises ValueError for an unknown variant, bad shapes, dt <= 0, k_sigma < 0.
    """
    state = np.asarray(state, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)
    dt = np.asarray(dt, dtype=np.float64)
    k_sigma = np.asarray(k_sigma, dtype=np.float64)
    _check_args(state, eta, dt, k_sigma, variant)
    *params, flag = dryden_params(h)
    V = np.asarray(V, dtype=np.float64)
    active = V >= V_MIN
    V_a = np.where(active, V, V_MIN)
    state_new = np.zeros(np.broadcast_shapes(state.shape, V.shape + (STATE_SIZE,)))
    gust = np.zeros(state_new.shape[:-1] + (3,))
    for axis in range(3):
        y1, y2, e1, e2 = (state[..., 4 * axis + j] for j in range(4))
        L = params[axis]
        sigma = k_sigma * params[3 + axis]
        if variant == "vonkarman":
            poles, weights = (VK_U_POLES, VK_U_WEIGHTS) if axis == 0 else (VK_VW_POLES, VK_VW_WEIGHTS)
            modes, y = _vonkarman_axis(state[..., 4 * axis : 4 * axis + 4], eta[..., axis], L, V_a, dt, poles, weights)
            state_new[..., 4 * axis : 4 * axis + 4] = np.where(active[..., None], modes, 0.0)
            gust[..., axis] = np.where(active, sigma * y, 0.0)
            continue
        if variant == "thesis":
            if axis == 0:
                y = _thesis_first_order(y1, e1, eta[..., 0], sigma, L, V_a, dt)
            else:
                y = _thesis_second_order(y1, y2, e1, e2, eta[..., axis], sigma, L, V_a, dt)
            g = y
        else:
            if axis == 0:
                y = _milspec_first_order(y1, eta[..., 0], L, V_a, dt)
            else:
                y = _milspec_second_order(y1, y2, e1, eta[..., axis], L, V_a, dt)
            g = sigma * y
        for j, value in enumerate((y, y1, eta[..., axis], e1)):
            state_new[..., 4 * axis + j] = np.where(active, value, 0.0)
        gust[..., axis] = np.where(active, g, 0.0)
    return state_new, gust, flag
