"""Taichi twin of :mod:`taichi_launch.reference.rail` (one member): the launch rail."""

import taichi as ti

__all__ = ["rail_acceleration", "rail_project", "exit_fraction", "hermite_speed"]

#: Newton iterations of exit_fraction (reference.rail.EXIT_ITERATIONS).
EXIT_ITERATIONS = 4


@ti.func
def _earth_rate_cross(omega_e: ti.f64, x):
    return ti.math.vec3(-omega_e * x[1], omega_e * x[0], 0.0)


@ti.func
def rail_acceleration(a_I, r_I, v_I, u_I, omega_e: ti.f64):
    """The inertial acceleration [m/s^2] on an Earth-fixed rail of direction u_I (ECI): the
    component of a_I - c along the rail, plus 2 omega x v_rel + c (c the centripetal term)."""
    c = _earth_rate_cross(omega_e, _earth_rate_cross(omega_e, r_I))
    v_rel = v_I - _earth_rate_cross(omega_e, r_I)
    s_dd = u_I.dot(a_I - c)
    return s_dd * u_I + 2.0 * _earth_rate_cross(omega_e, v_rel) + c


@ti.func
def rail_project(r_I, v_I, pad_E, u_E, R_IE, omega_e: ti.f64):
    """(r_I, v_I) put on the rail (travel s and speed s' along u_E, 0 below the foot); returns
    r_I, v_I, s [m], s' [m/s]."""
    r_E = R_IE @ r_I
    v_rel_E = R_IE @ (v_I - _earth_rate_cross(omega_e, r_I))
    s = (r_E - pad_E).dot(u_E)
    sd = v_rel_E.dot(u_E)
    if s < 0.0:
        s = 0.0
        sd = 0.0
    R_EI = R_IE.transpose()
    r_new = R_EI @ (pad_E + s * u_E)
    v_new = R_EI @ (sd * u_E) + _earth_rate_cross(omega_e, r_new)
    return r_new, v_new, s, sd


@ti.func
def _hermite(f, s0, s1, sd0, sd1, dt):
    f2 = f * f
    f3 = f2 * f
    p = (2 * f3 - 3 * f2 + 1) * s0 + (f3 - 2 * f2 + f) * dt * sd0 + (-2 * f3 + 3 * f2) * s1 + (f3 - f2) * dt * sd1
    dp = (6 * f2 - 6 * f) * s0 + (3 * f2 - 4 * f + 1) * dt * sd0 + (-6 * f2 + 6 * f) * s1 + (3 * f2 - 2 * f) * dt * sd1
    return p, dp


@ti.func
def exit_fraction(s0: ti.f64, s1: ti.f64, sd0: ti.f64, sd1: ti.f64, length: ti.f64, dt: ti.f64) -> ti.f64:
    """The step fraction where the Hermite cubic of s reaches length (Newton from the linear guess)."""
    f = ti.min(ti.max((length - s0) / (s1 - s0), 0.0), 1.0)
    for _ in ti.static(range(EXIT_ITERATIONS)):
        p, dp = _hermite(f, s0, s1, sd0, sd1, dt)
        if dp > 0.0:
            f = ti.min(ti.max(f - (p - length) / dp, 0.0), 1.0)
    return f


@ti.func
def hermite_speed(f: ti.f64, s0: ti.f64, s1: ti.f64, sd0: ti.f64, sd1: ti.f64, dt: ti.f64) -> ti.f64:
    """ds/dt [m/s] at fraction f of the step on the Hermite cubic."""
    _p, dp = _hermite(f, s0, s1, sd0, sd1, dt)
    return dp / dt
