"""Taichi twin of :mod:`taichi_launch.reference.actuator` (one member per call).

Same names, arguments and conventions as the numpy reference (its docstrings are the
specification: equations A1-A2, the limits and their hit flag).
"""

import taichi as ti

from taichi_launch.kernels.turbulence import _expm1

__all__ = ["transition", "second_order_step"]


@ti.func
def transition(wn, zeta, h):
    """(p11, p12, p21, p22) of the exact transition (A2) of [e, delta'] over h [s]."""
    zw = zeta * wn
    s2 = wn * wn * (zeta * zeta - 1.0)
    a = ti.sqrt(ti.abs(s2))
    C = 1.0
    S = h
    if s2 < 0.0:
        C = ti.cos(a * h)
        S = ti.sin(a * h) / a
    elif s2 > 0.0:
        p, m = _expm1(a * h), _expm1(-a * h)
        C = 1.0 + 0.5 * (p + m)
        S = 0.5 * (p - m) / a
    E = ti.exp(-zw * h)
    return E * (C + S * zw), E * S, -E * S * wn * wn, E * (C - S * zw)


@ti.func
def second_order_step(delta, rate, cmd, wn, zeta, max_angle, max_rate, h):
    """Advance the actuator (A1) over h [s] with the command cmd (vec2) held, then the limits:
    returns (delta, rate (vec2) at the step's end, hit (i32): a limit acted on either axis)."""
    p11, p12, p21, p22 = transition(wn, zeta, h)
    out_d = ti.math.vec2(0.0)
    out_r = ti.math.vec2(0.0)
    hit = 0
    step = max_rate * h
    for j in ti.static(range(2)):
        e0 = delta[j] - cmd[j]
        d_lin = cmd[j] + p11 * e0 + p12 * rate[j]
        r_lin = p21 * e0 + p22 * rate[j]
        d1 = ti.min(ti.max(d_lin, delta[j] - step), delta[j] + step)
        r1 = ti.min(ti.max(r_lin, -max_rate), max_rate)
        d2 = ti.min(ti.max(d1, -max_angle), max_angle)
        r2 = r1
        if d2 != d1:
            r2 = 0.0
        if d2 != d_lin or r1 != r_lin:
            hit = 1
        out_d[j] = d2
        out_r[j] = r2
    return out_d, out_r, hit
