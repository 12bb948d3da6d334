"""Taichi twin of :mod:`taichi_launch.reference.pad` (one member): hold-down and tower."""

import taichi as ti

from taichi_launch.kernels import polymath, quaternion

__all__ = ["earth_fixed_step", "released", "flight_time", "horizontal_drift"]


@ti.func
def earth_fixed_step(r_I, v_I, w_I, q, omega_e: ti.f64, dt: ti.f64):
    """The Earth-fixed state one step dt [s] later (vectors rotated by omega_e dt about ECI z,
    the attitude composed with that rotation). Returns (r, v, w, q)."""
    a = omega_e * dt
    c, s = polymath.cos(a), polymath.sin(a)
    R = ti.math.mat3([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    qz = ti.math.vec4(polymath.cos(a / 2), 0.0, 0.0, polymath.sin(a / 2))
    return R @ r_I, R @ v_I, R @ w_I, quaternion.quat_mul(qz, q)


@ti.func
def released(thrust: ti.f64, mass: ti.f64, g_I) -> ti.i32:
    """1 when thrust [N] exceeds the weight mass [kg] x |g_I| [m/s^2]."""
    out = 0
    if thrust > mass * g_I.norm():
        out = 1
    return out


@ti.func
def flight_time(t: ti.f64, held: ti.i32, t_liftoff: ti.f64) -> ti.f64:
    """The guidance clock [s]: time since release (0 while held; t when never held)."""
    out = t
    if held == 1:
        out = 0.0
    elif t_liftoff == t_liftoff:  # not NaN: released from the pad at t_liftoff
        out = t - t_liftoff
    return out


@ti.func
def horizontal_drift(r_E, pad_E, up_E) -> ti.f64:
    """The distance [m] of r_E from pad_E perpendicular to the pad's local up (ECEF)."""
    d = r_E - pad_E
    return (d - d.dot(up_E) * up_E).norm()
