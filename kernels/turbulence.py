"""Taichi twin of ``taichi_launch.reference.turbulence`` (one member per call).

Same names, arguments, state layout and formulas as the numpy reference (see its module
docstring and docs/models/turbulence.md). The state is ``state12`` (a 12-vector of f64),
the variant is a compile-time string ("thesis" | "milspec" | "vonkarman") passed as
``ti.template()``.
An unknown variant raises ValueError when the kernel compiles. ``dt > 0`` and
``k_sigma >= 0`` are the caller's to check (the numpy reference raises; a kernel cannot).
"""

import taichi as ti

from taichi_launch.kernels import polymath
from taichi_launch.reference.turbulence import (
    L_RATIO,
    SIGMA_RATIO,
    STATE_SIZE,
    V_MIN,
    VARIANTS,
    VK_NEWTON,
    VK_U_POLES,
    VK_U_WEIGHTS,
    VK_VW_POLES,
    VK_VW_WEIGHTS,
)

__all__ = ["STATE_SIZE", "state12", "dryden_params", "dryden_step"]

#: The per-member Dryden state: 12 f64 (layout in the numpy reference).
state12 = ti.types.vector(STATE_SIZE, ti.f64)

_SQRT3 = 3.0**0.5
#: |x| below which expm1 uses its Taylor series (12 terms: truncation < 1e-22 relative).
_EXPM1_SERIES = 0.1


@ti.func
def _expm1(x: ti.f64) -> ti.f64:
    """exp(x) - 1 without cancellation: Taylor series (Horner) for |x| < 0.1, else exp - 1.

    Relative error about 1e-15 (exp - 1 branch: ~1e-16 / |x| <= 1e-15; the series within
    1 ulp of np.expm1); Taichi has no expm1 and Kahan's log trick is undone by fast-math
    (log(exp(x)) -> x). The series multiplies by the compile-time reciprocals 1/n: a chain
    of 11 divisions made the milspec filter's ~11 calls a step 155 ns of a member-step
    (issue 17, docs/performance.md); the same accuracy, 14 -> 5.5 ns a call.
    """
    res = 0.0
    if ti.abs(x) < _EXPM1_SERIES:
        t = 1.0
        for n in ti.static(range(12, 1, -1)):
            t = 1.0 + t * x * ti.static(1.0 / n)
        res = x * t
    else:
        res = polymath.exp(x) - 1.0
    return res


@ti.func
def _length_u(h: ti.f64) -> ti.f64:
    """L_u(h), eq. 5.36, h >= 0, m; NaN falls to the last branch and propagates."""
    hk = h / 1000.0
    L = 200.0 + 150.0 * hk
    if h > 20000.0:
        L = 3000.0
    elif h >= 10000.0:
        L = 1060.0 + 100.0 * (hk - 10.0)
    elif h >= 2000.0:
        L = 500.0 + 70.0 * (hk - 2.0)
    return L


@ti.func
def _sigma_u(h: ti.f64) -> ti.f64:
    """sigma_u(h), eq. 5.37, h >= 0, m/s; NaN falls to the last branch and propagates."""
    hk = h / 1000.0
    s = 4.0 - 1.5 * hk
    if h > 30000.0:
        s = 0.0
    elif h > 20000.0:
        s = 0.05
    elif h >= 10000.0:
        s = 0.2 - 0.01 * (hk - 10.0)
    elif h >= 2000.0:
        s = 1.0 - 0.1 * (hk - 2.0)
    return s


@ti.func
def dryden_params(h: ti.f64):
    """(L_u, L_v, L_w, sigma_u, sigma_v, sigma_w, flag) at altitude h (eqs. 5.36-5.38).

    Lengths m, intensities m/s; flag (ti.i32) = 1 where h < 0 and h = 0 was used.
    """
    flag = 0
    h_c = h
    if h < 0.0:
        flag = 1
        h_c = 0.0
    L_u = _length_u(h_c)
    s_u = _sigma_u(h_c)
    return (L_u, L_RATIO[1] * L_u, L_RATIO[2] * L_u, s_u, SIGMA_RATIO[1] * s_u, SIGMA_RATIO[2] * s_u, flag)


@ti.func
def _thesis_first_order(y1, e1, eta, sigma, L, V, dt):
    """u_g[k] of eqs. 5.39-5.43."""
    r = 2.0 * (L / V) / dt
    A = 1.0 + r
    B = 1.0 - r
    b0 = sigma * ti.sqrt(2.0 * L / V) / A
    return -(B / A) * y1 + b0 * eta + b0 * e1


@ti.func
def _thesis_second_order(y1, y2, e1, e2, eta, sigma, L, V, dt):
    """y[k] of eqs. 5.44-5.48 (A = 1 + r, B = 1 - r as in 5.42)."""
    r = 2.0 * (L / V) / dt
    A = 1.0 + r
    B = 1.0 - r
    a1 = 2.0 * B / A
    a2 = (B / A) ** 2
    beta = r / _SQRT3
    C = 1.0 + beta
    D = 1.0 - beta
    scale = sigma * ti.sqrt(2.0 * L / V) / A**2
    return -a1 * y1 - a2 * y2 + scale * C * eta + scale * (C + D) * e1 + scale * D * e2


@ti.func
def _arma21(a):
    """p, b, s of the sampled Dryden v/w process (formulas in the numpy reference)."""
    p = polymath.exp(-a)
    one_m_p = -_expm1(-a)
    one_m_p2 = -_expm1(-2.0 * a)
    p2 = p * p
    g0 = -_expm1(-4.0 * a) + 2.0 * a * p2
    g1 = -p * (one_m_p2 + 0.5 * a * (1.0 + p2))
    two_sinh_m_a = _expm1(a) - _expm1(-a) - a
    root = ti.sqrt(one_m_p * one_m_p * p * two_sinh_m_a * (g0 - 2.0 * g1))
    return p, 2.0 * g1 / (g0 + root), ti.sqrt(0.5 * (g0 + root))


@ti.func
def _milspec_first_order(y1, eta, L, V, dt):
    """Unit-variance AR(1) of the sampled MIL-F-8785C u process."""
    a = V * dt / L
    return polymath.exp(-a) * y1 + ti.sqrt(-_expm1(-2.0 * a)) * eta


@ti.func
def _milspec_second_order(y1, y2, e1, eta, L, V, dt):
    """Unit-variance ARMA(2,1) of the sampled MIL-F-8785C v or w process."""
    p, b, s = _arma21(V * dt / L)
    return 2.0 * p * y1 - p * p * y2 + s * (eta + b * e1)


@ti.func
def _vk_arma(a, poles: ti.template(), weights: ti.template()):
    """(P vec4, rho vec4, s) of the modal ARMA(4,3) of the sampled von Karman process of one
    axis, a = V dt / L; poles and weights are compile-time tuples (formulas in the numpy
    reference's _vk_arma)."""
    P = ti.Vector([0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    om = ti.Vector([0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    w = ti.Vector([0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    for i in ti.static(range(4)):
        P[i] = polymath.exp(-poles[i] * a)
        om[i] = -_expm1(-poles[i] * a)
        w[i] = weights[i] * -_expm1(-2.0 * poles[i] * a)
    A = om * om
    B = 2.0 * P
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    g3 = 0.0
    for i in ti.static(range(4)):
        j, k, m = ti.static([n for n in range(4) if n != i])
        g0 += w[i] * A[j] * A[k] * A[m]
        g1 += w[i] * (B[j] * A[k] * A[m] + A[j] * B[k] * A[m] + A[j] * A[k] * B[m])
        g2 += w[i] * (B[j] * B[k] * A[m] + B[j] * A[k] * B[m] + A[j] * B[k] * B[m])
        g3 += w[i] * B[j] * B[k] * B[m]
    y3 = g2 / g3
    for _ in ti.static(range(VK_NEWTON)):
        Q = ((g3 * y3 - g2) * y3 + g1) * y3 - g0
        dQ = (3.0 * g3 * y3 - 2.0 * g2) * y3 + g1
        y3 = y3 - Q / dQ
    p12 = g0 / (g3 * y3)
    s12 = (g1 / g3 - p12) / y3
    y2 = 0.5 * (s12 + ti.sqrt(s12 * s12 - 4.0 * p12))
    y = ti.math.vec3(p12 / y2, y2, y3)
    root = ti.sqrt(y * y + 2.0 * y)
    q = 1.0 / (1.0 + y + root)
    om_q = 2.0 * y / (root + y)
    s = ti.sqrt(g3 / (8.0 * q[0] * q[1] * q[2]))
    rho = ti.Vector([0.0, 0.0, 0.0, 0.0], dt=ti.f64)
    for i in ti.static(range(4)):
        r = (om_q[0] - om[i]) * (om_q[1] - om[i]) * (om_q[2] - om[i])
        for j in ti.static(range(4)):
            if ti.static(j != i):
                r = r / (om[j] - om[i])
        rho[i] = r
    return P, rho, s


@ti.func
def dryden_step(
    state: state12, eta: ti.math.vec3, h: ti.f64, V: ti.f64, k_sigma: ti.f64, dt: ti.f64, variant: ti.template()
):
    """One Dryden update for one member -> (state_new state12, gust_B vec3 m/s, flag ti.i32).

    Arguments and units as in the numpy reference; V < 10 m/s (or NaN) gives zero gust and
    a zero state. variant: "thesis" | "milspec" | "vonkarman" (compile time).
    """
    if ti.static(variant not in VARIANTS):
        raise ValueError(f"dryden_step: variant must be one of {VARIANTS}, got {variant!r}")
    L_u, L_v, L_w, s_u, s_v, s_w, flag = dryden_params(h)
    Ls = ti.math.vec3(L_u, L_v, L_w)
    sig = k_sigma * ti.math.vec3(s_u, s_v, s_w)
    active = V >= V_MIN
    V_a = ti.select(active, V, V_MIN)
    state_new = state12(0.0)
    gust = ti.math.vec3(0.0)
    for axis in ti.static(range(3)):
        y1 = state[4 * axis]
        y2 = state[4 * axis + 1]
        e1 = state[4 * axis + 2]
        e2 = state[4 * axis + 3]
        y = 0.0
        g = 0.0
        if ti.static(variant == "vonkarman"):
            poles = ti.static(VK_U_POLES if axis == 0 else VK_VW_POLES)
            weights = ti.static(VK_U_WEIGHTS if axis == 0 else VK_VW_WEIGHTS)
            P, rho, s = _vk_arma(V_a * dt / Ls[axis], poles, weights)
            total = 0.0
            for i in ti.static(range(4)):
                mode = P[i] * state[4 * axis + i] + rho[i] * eta[axis]
                total += mode
                if active:
                    state_new[4 * axis + i] = mode
            if active:
                gust[axis] = sig[axis] * s * total
        elif ti.static(variant == "thesis"):
            if ti.static(axis == 0):
                y = _thesis_first_order(y1, e1, eta[0], sig[0], Ls[0], V_a, dt)
            else:
                y = _thesis_second_order(y1, y2, e1, e2, eta[axis], sig[axis], Ls[axis], V_a, dt)
            g = y
        else:
            if ti.static(axis == 0):
                y = _milspec_first_order(y1, eta[0], Ls[0], V_a, dt)
            else:
                y = _milspec_second_order(y1, y2, e1, eta[axis], Ls[axis], V_a, dt)
            g = sig[axis] * y
        if ti.static(variant != "vonkarman"):
            if active:
                state_new[4 * axis] = y
                state_new[4 * axis + 1] = y1
                state_new[4 * axis + 2] = eta[axis]
                state_new[4 * axis + 3] = e1
                gust[axis] = g
    return state_new, gust, flag
