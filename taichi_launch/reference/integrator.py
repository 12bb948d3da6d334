"""Classical fourth-order Runge-Kutta integration (thesis §4.3.2, eqs. 4.4-4.9).

``rk4_combine`` is the state update (4.9) that both backends share; the stage evaluations
(4.5-4.8) belong to the caller (the simulation wiring) because the derivative function is
the whole Fig. 4.1 model chain. ``rk4_step`` is a host-only generic driver for any
``f(x, t)``, used by tests and small tools.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rk4_combine", "rk4_step"]


def check_dt(dt, name="dt"):
    """Raise ValueError unless every time step is finite and > 0 s; returns dt as float64 array."""
    dt = np.asarray(dt, dtype=np.float64)
    if not (np.isfinite(dt) & (dt > 0.0)).all():
        raise ValueError(
            f"argument '{name}' must be a finite time step > 0 s, found "
            f"{dt if dt.ndim == 0 else dt[~(np.isfinite(dt) & (dt > 0.0))][:3]!r}"
        )
    return dt


def _per_member(dt, x):
    """dt (N,) -> (N, 1, ...) so it broadcasts over the trailing axes of x (N, ...)."""
    return dt.reshape(dt.shape + (1,) * (np.ndim(x) - dt.ndim)) if dt.ndim else dt


def rk4_combine(x, k1, k2, k3, k4, dt):
    """RK4 state update ``x + dt/6 (k1 + 2 k2 + 2 k3 + k4)`` (eq. 4.9).

    x, k1..k4: arrays of one shape (N, ...) (state and its four stage derivatives, any unit
    U and U/s); dt: scalar or (N,) time step, s, > 0 (ValueError otherwise).
    Returns the updated state, shape of x.
    """
    dt = _per_member(check_dt(dt), x)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(f, x, t, dt):
    """Host-only. One classical RK4 step of ``dx/dt = f(x, t)`` (eqs. 4.5-4.9).

    f: callable (x, t) -> dx/dt with the shape of x; x: state array; t: time, s;
    dt: time step, s, > 0 (scalar, or (N,) for a member axis). Returns x at t + dt.
    """
    dt = check_dt(dt)
    h = _per_member(dt, x)
    k1 = f(x, t)
    k2 = f(x + 0.5 * h * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * h * k2, t + 0.5 * dt)
    k4 = f(x + h * k3, t + dt)
    return rk4_combine(x, k1, k2, k3, k4, dt)
