"""The TVC actuator between the gimbal command and the gimbal (issue 28).

Each gimbal axis is a linear second-order servo of natural frequency w_n [rad/s] and damping
zeta [-] driven by the command u [rad]:

    delta'' + 2 zeta w_n delta' + w_n^2 delta = w_n^2 u                               (A1)

with u held over the step (the zero-order hold of the controller's command). In the error
coordinates e = delta - u the state x = [e, delta'] obeys x' = A x, A = [[0, 1], [-w_n^2,
-2 zeta w_n]], whose exact transition over h seconds is (A = sigma I + N, N^2 = s2 I,
sigma = -zeta w_n, s2 = w_n^2 (zeta^2 - 1)):

    Phi(h) = e^{sigma h} (C I + S N),   N = [[zeta w_n, 1], [-w_n^2, -zeta w_n]]           (A2)

    C = cos(w_d h), S = sin(w_d h) / w_d,    w_d = w_n sqrt(1 - zeta^2)   (zeta < 1)
    C = 1,          S = h                                                (zeta = 1)
    C = cosh(s h),  S = sinh(s h) / s,       s = w_n sqrt(zeta^2 - 1)     (zeta > 1)

(cosh and sinh written with expm1, so that S keeps its digits near zeta = 1)

(:func:`transition`; the three forms are one function of s2, continuous at zeta = 1). From
rest (e = -1, delta' = 0) (A2) gives the unit step response 1 - e^{-zeta w_n h} (cos w_d h +
zeta / sqrt(1 - zeta^2) sin w_d h) of the under-damped servo, and its critically and
over-damped forms.

The limits (:func:`second_order_step`) are applied to the exact linear solution at the step's
end: the position moves at most max_rate h from the step's start (the rate limit acting over the
step), the rate is limited to +-max_rate, the position to +-max_angle (a position stop sets the
rate to 0: the gimbal rests on its stop). A step in which any of them acts is a limit hit,
counted per member (``n_actuator_limited``, with the TVC saturation flag).

Shapes: N members, 2 gimbal axes [pitch, yaw]; angles rad, rates rad/s, times s.
"""

from __future__ import annotations

import numpy as np

__all__ = ["transition", "second_order_step"]


def transition(wn, zeta, h):
    """The exact transition matrix (A2) of the error state [e, delta'] over h [s], as its four
    entries (p11, p12, p21, p22), each (N,) (or scalars); wn [rad/s] > 0, zeta [-] >= 0 (N,).
    p11 = E (C + S zeta wn), p12 = E S, p21 = -E S wn^2, p22 = E (C - S zeta wn), E = e^{-zeta wn h}."""
    wn = np.asarray(wn, dtype=np.float64)
    zeta = np.asarray(zeta, dtype=np.float64)
    zw = zeta * wn
    s2 = wn * wn * (zeta * zeta - 1.0)
    a = np.sqrt(np.abs(s2))
    safe = np.where(a > 0.0, a, 1.0)
    p, m = np.expm1(a * h), np.expm1(-a * h)  # cosh, sinh without cancellation near zeta = 1
    C = np.where(s2 < 0.0, np.cos(a * h), np.where(s2 > 0.0, 1.0 + 0.5 * (p + m), 1.0))
    S = np.where(s2 < 0.0, np.sin(a * h) / safe, np.where(s2 > 0.0, 0.5 * (p - m) / safe, h))
    E = np.exp(-zw * h)
    return E * (C + S * zw), E * S, -E * S * wn * wn, E * (C - S * zw)


def _col(x):
    """A per-member (N,) value as (N, 1), to broadcast over the two gimbal axes (scalars as they are)."""
    return np.asarray(x)[..., None] if np.ndim(x) else x


def second_order_step(delta, rate, cmd, wn, zeta, max_angle, max_rate, h):
    """Advance the actuator (A1) over h [s] with the command held, then apply the limits.

    delta, rate, cmd (N,2) [rad, rad/s, rad] the gimbal angles, their rates at the step's start
    and the held command; wn [rad/s], zeta [-], max_angle [rad], max_rate [rad/s] (N,) or
    scalars; h [s] scalar or (N,). Returns (delta (N,2), rate (N,2) at the step's end, hit (N,)
    bool: a rate or position limit acted on either axis)."""
    p11, p12, p21, p22 = (_col(p) for p in transition(wn, zeta, h))
    e0 = delta - cmd
    d_lin = cmd + p11 * e0 + p12 * rate
    r_lin = p21 * e0 + p22 * rate
    mr, ma = _col(max_rate), _col(max_angle)
    step = mr * _col(h)
    d1 = np.minimum(np.maximum(d_lin, delta - step), delta + step)
    r1 = np.minimum(np.maximum(r_lin, -mr), mr)
    d2 = np.minimum(np.maximum(d1, -ma), ma)
    r2 = np.where(d2 != d1, 0.0, r1)
    hit = ((d2 != d_lin) | (r1 != r_lin)).any(axis=-1)
    return d2, r2, hit
