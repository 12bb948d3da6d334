"""Taichi twin of :mod:`taichi_launch.reference.debris` (one member): the acceleration of a
tracked separated stage (gravity plus drag with a constant C_D A) and the impact fraction."""

import taichi as ti

from taichi_launch.kernels import gravity

__all__ = ["acceleration", "impact_fraction"]


@ti.func
def acceleration(
    r_I: ti.math.vec3,
    v_I: ti.math.vec3,
    rho: ti.f64,
    m: ti.f64,
    cda: ti.f64,
    mu: ti.f64,
    j2: ti.f64,
    radius: ti.f64,
    omega_e: ti.f64,
) -> ti.math.vec3:
    """Acceleration [m/s^2]: gravity plus drag -0.5 rho |v_rel| v_rel cda / m (none for m <= 0)."""
    w_x_r = ti.math.vec3(-omega_e * r_I[1], omega_e * r_I[0], 0.0)
    v_rel = v_I - w_x_r
    speed = ti.sqrt(v_rel.dot(v_rel))
    k = 0.0
    if m > 0.0:
        k = 0.5 * cda / m
    k = k * rho * speed
    return gravity.gravity_accel(r_I, mu, j2, radius) - k * v_rel


@ti.func
def impact_fraction(h0: ti.f64, h1: ti.f64) -> ti.f64:
    """h0 / (h0 - h1): the fraction of a step at which the height crosses 0."""
    return h0 / (h0 - h1)
