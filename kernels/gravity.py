"""Taichi twin of :mod:`taichi_launch.reference.gravity` (one member, eq. 5.61–5.65)."""

import taichi as ti


@ti.func
def gravity_accel(r_I: ti.math.vec3, mu: ti.f64, j2: ti.f64, radius: ti.f64) -> ti.math.vec3:
    """Gravitational acceleration [m s^-2] at ECI position r_I [m] (eq. 5.63–5.65);
    mu [m^3 s^-2], j2 [-] (0: point mass), J2 reference radius [m]."""
    r2 = r_I.dot(r_I)
    mu_r3 = mu / (r2 * ti.sqrt(r2))
    c = 1.5 * j2 * radius * radius / r2
    s = 5.0 * r_I[2] * r_I[2] / r2
    pert = ti.math.vec3(r_I[0] * (s - 1.0), r_I[1] * (s - 1.0), r_I[2] * (s - 3.0))
    return (mu_r3 * c) * pert - mu_r3 * r_I


@ti.func
def potential(r_I: ti.math.vec3, mu: ti.f64, j2: ti.f64, radius: ti.f64) -> ti.f64:
    """Gravitational potential U [m^2 s^-2] (eq. 5.61), g = -grad U."""
    r2 = r_I.dot(r_I)
    sin2 = r_I[2] * r_I[2] / r2
    p2 = 0.5 * (3.0 * sin2 - 1.0)
    return -mu / ti.sqrt(r2) * (1.0 - j2 * radius * radius / r2 * p2)
