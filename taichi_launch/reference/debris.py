"""Tracked separated stages (issue 14): a stage declared with ``track_after_separation = true``
flies on after its separation as an unpowered 3-DOF point mass, within the same member, until
ground impact.

The simplification (docs/formats.md, "[[stage]]"): no attitude and no aero table of its own; its
acceleration is gravity (the vehicle's model, J2 included) plus a drag along the air-relative
velocity with the constant C_D A [m^2] declared in the file, ``-0.5 rho |v_rel| v_rel C_D A / m``,
with the vehicle's atmosphere table at its altitude, the air co-rotating with the Earth and no
mean wind or turbulence; its mass m [kg] is the stage's mass at the separation (its bodies still
attached and its tanks' remaining propellant). It starts with the vehicle's position and
velocity at the separation (no impulse). Shapes (N,) / (N, 3) over members; SI units. Taichi
twin: :mod:`taichi_launch.kernels.debris` (one member).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference import gravity

__all__ = ["acceleration", "impact_fraction"]


def acceleration(r_I, v_I, rho, m, cda, mu, j2, radius, omega_e):
    """Acceleration [m/s^2] (N, 3) of an unpowered point mass at ECI position r_I (N, 3) [m] with
    inertial velocity v_I (N, 3) [m/s] in air of density rho (N,) [kg/m^3] co-rotating at
    omega_e [rad/s] about the ECI z axis: gravity (gravity.gravity_accel with mu [m^3/s^2],
    j2 [-], radius [m]) plus drag with C_D A = cda [m^2] on the mass m (N,) [kg] (no drag where
    m <= 0)."""
    r_I = np.asarray(r_I, dtype=np.float64)
    v_I = np.asarray(v_I, dtype=np.float64)
    w_x_r = np.stack([-omega_e * r_I[:, 1], omega_e * r_I[:, 0], np.zeros(r_I.shape[0])], axis=1)
    v_rel = v_I - w_x_r
    speed = np.sqrt(np.sum(v_rel * v_rel, axis=1))
    m = np.asarray(m, dtype=np.float64)
    k = np.where(m > 0.0, 0.5 * cda / np.where(m > 0.0, m, 1.0), 0.0) * np.asarray(rho) * speed
    return gravity.gravity_accel(r_I, mu, j2, radius) - k[:, None] * v_rel


def impact_fraction(h0, h1):
    """Fraction (N,) of a step at which the height above the ground crosses 0, linear between
    h0 (N,) >= 0 at the step's start and h1 (N,) < 0 at its end [m]: h0 / (h0 - h1), in [0, 1]."""
    h0 = np.asarray(h0, dtype=np.float64)
    return h0 / (h0 - np.asarray(h1, dtype=np.float64))
