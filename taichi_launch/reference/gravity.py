"""Gravity: central attraction plus the J2 zonal harmonic (thesis §5.4, eq. 5.61–5.65).

Positions are Earth-centred inertial (ECI, z = spin axis) in metres; accelerations in m s^-2.
Defaults: mu = ``MU_E``, J2 = ``J2`` and the reference radius R_E = ``R_EQ`` (the EQUATORIAL
radius, 6378137 m: J2 is defined with it; the thesis's "mean radius" would change the J2 term
by about 0.2 %). The geocentric latitude theta enters through sin(theta) = z / r.
The Taichi twin is :mod:`taichi_launch.kernels.gravity` (same names, one member).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.constants import J2, MU_E, R_EQ
from taichi_launch.reference.quaternion import stack_last

__all__ = ["gravity_accel", "potential"]


def gravity_accel(r_I: np.ndarray, mu=MU_E, j2=J2, radius=R_EQ) -> np.ndarray:
    """Gravitational acceleration g = g_N + g_J2 (eq. 5.63–5.65), g = -grad U of eq. 5.61.

    r_I: (N, 3) position in ECI [m] (r > 0); mu [m^3 s^-2], j2 [-] (0: point mass) and the J2
    reference radius [m] default to the constants. Returns g_I: (N, 3) [m s^-2], ECI components.
    g_N = -mu r / r^3; g_J2 = (3/2) J2 mu R_E^2 / r^5 [x (5z^2/r^2 - 1), y (5z^2/r^2 - 1),
    z (5z^2/r^2 - 3)]. Gravitation only: no centrifugal term (the frame is inertial).
    """
    r_I = np.asarray(r_I, dtype=np.float64)
    x, y, z = r_I[..., 0], r_I[..., 1], r_I[..., 2]
    r2 = x * x + y * y + z * z
    mu_r3 = mu / (r2 * np.sqrt(r2))
    c = 1.5 * j2 * radius * radius / r2
    s = 5.0 * z * z / r2
    pert = stack_last(x * (s - 1.0), y * (s - 1.0), z * (s - 3.0))
    return (mu_r3 * c)[..., None] * pert - mu_r3[..., None] * r_I


def potential(r_I: np.ndarray, mu=MU_E, j2=J2, radius=R_EQ) -> np.ndarray:
    """Gravitational potential U (eq. 5.61), sign convention of the thesis: g = -grad U.

    r_I: (N, 3) position in ECI [m]; mu, j2, radius as in :func:`gravity_accel`. Returns U: (N,)
    [m^2 s^-2] (negative: a potential energy
    per unit mass), U = -mu/r [1 - J2 (R_E/r)^2 (3 sin^2(theta) - 1) / 2], sin(theta) = z/r.
    """
    r_I = np.asarray(r_I, dtype=np.float64)
    r2 = np.sum(r_I * r_I, axis=-1)
    sin2 = r_I[..., 2] * r_I[..., 2] / r2
    p2 = 0.5 * (3.0 * sin2 - 1.0)
    return -mu / np.sqrt(r2) * (1.0 - j2 * radius * radius / r2 * p2)
