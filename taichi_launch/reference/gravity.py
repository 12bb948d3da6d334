"""Gravity: central attraction plus the J2 zonal harmonic (thesis §5.4, eq. 5.61–5.65).

Positions are Earth-centred inertial (ECI, z = spin axis) in metres; accelerations in m s^-2.
Defaults: mu = ``MU_E``, J2 = ``J2`` and the reference radius R_E = ``R_EQ`` (the EQUATORIAL
radius, 6378137 m: J2 is defined with it; the thesis's "mean radius" would change the J2 term
by about 0.2 %). The geocentric latitude theta enters through sin(theta) = z / r.
The Taichi twin is :mod:`taichi_launch.kernels.gravity` (same names, one member).
:func:`orbital_elements` (host-only, no twin) turns an ECI state into osculating two-body
elements (the insertion orbit of an orbital ascent, finalize.insertion_columns).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.constants import J2, MU_E, R_EQ
from taichi_launch.reference.quaternion import stack_last

__all__ = ["gravity_accel", "potential", "orbital_elements", "ELEMENT_NAMES"]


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


#: The osculating elements of :func:`orbital_elements`, in its return order, with units.
ELEMENT_NAMES = (
    ("a", "m"),
    ("e", "-"),
    ("i", "rad"),
    ("raan", "rad"),
    ("argp", "rad"),
    ("nu", "rad"),
    ("r_perigee", "m"),
    ("r_apogee", "m"),
)
#: Below this eccentricity the orbit is treated as circular, below this sin(inclination) as
#: equatorial (the argument of perigee, resp. the ascending node, is then undefined).
E_CIRCULAR = 1e-11
SIN_I_EQUATORIAL = 1e-11


def orbital_elements(r_I: np.ndarray, v_I: np.ndarray, mu=MU_E) -> dict[str, np.ndarray]:
    """Host-only. Osculating two-body (Keplerian) elements of ECI states, vectorised over members.

    r_I, v_I: (N, 3) position [m] and inertial velocity [m/s] in ECI (z = spin axis; the
    reference plane is the equator of date of the simulation's ECI frame); mu [m^3 s^-2].
    Returns {name: (N,)} in the order of ELEMENT_NAMES: semi-major axis ``a`` [m] (negative for a
    hyperbola, inf for a parabola), eccentricity ``e`` [-], inclination ``i`` in [0, pi],
    right ascension of the ascending node ``raan`` in [0, 2 pi), argument of perigee ``argp`` in
    [0, 2 pi), true anomaly ``nu`` in [0, 2 pi) [rad], perigee and apogee radii ``r_perigee``,
    ``r_apogee`` [m] (``r_apogee`` inf for e >= 1).

    From the angular momentum h = r x v, the node vector n = z x h and the eccentricity
    (Laplace-Runge-Lenz) vector e = ((v^2 - mu/r) r - (r . v) v) / mu: a = -mu / (2 E) with
    E = v^2/2 - mu/r; p = h^2/mu, r_perigee = p / (1 + e), r_apogee = p / (1 - e); every angle
    by atan2 (no acos near 0 or pi). Conventions where an angle is undefined: an equatorial orbit
    (sin i < SIN_I_EQUATORIAL) has raan = 0 and its node line along ECI x (argp is then the
    longitude of perigee); a circular one (e < E_CIRCULAR) has argp = 0 and nu measured from the
    node line (the argument of latitude; for a circular equatorial orbit, the true longitude).
    """
    r_I = np.asarray(r_I, dtype=np.float64)
    v_I = np.asarray(v_I, dtype=np.float64)
    r = np.linalg.norm(r_I, axis=-1)
    v2 = np.sum(v_I * v_I, axis=-1)
    rv = np.sum(r_I * v_I, axis=-1)
    h_I = np.cross(r_I, v_I)
    h = np.linalg.norm(h_I, axis=-1)
    h_xy = np.hypot(h_I[..., 0], h_I[..., 1])
    e_I = ((v2 - mu / r)[..., None] * r_I - rv[..., None] * v_I) / mu
    e = np.linalg.norm(e_I, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        energy = 0.5 * v2 - mu / r
        a = -mu / (2.0 * energy)
        p = h * h / mu
        r_perigee = p / (1.0 + e)
        r_apogee = np.where(e < 1.0, p / (1.0 - e), np.inf)
        inc = np.arctan2(h_xy, h_I[..., 2])
        equatorial = h_xy < SIN_I_EQUATORIAL * h
        # the node line: n = z x h = (-h_y, h_x, 0), unit; ECI x for an equatorial orbit
        n_x = np.where(equatorial, 1.0, -h_I[..., 1] / h_xy)
        n_y = np.where(equatorial, 0.0, h_I[..., 0] / h_xy)
        n_I = np.stack([n_x, n_y, np.zeros_like(n_x)], axis=-1)
        raan = np.where(equatorial, 0.0, np.arctan2(n_y, n_x))
        h_hat = h_I / h[..., None]
        m_I = np.cross(h_hat, n_I)  # in the orbital plane, 90 deg ahead of the node line
        circular = e < E_CIRCULAR
        argp = np.where(circular, 0.0, np.arctan2(np.sum(e_I * m_I, axis=-1), np.sum(e_I * n_I, axis=-1)))
        # the true anomaly from the perigee direction (circular: from the node line)
        u = np.arctan2(np.sum(r_I * m_I, axis=-1), np.sum(r_I * n_I, axis=-1))  # argument of latitude
        nu = u - argp
    return {
        "a": a,
        "e": e,
        "i": inc,
        "raan": _wrap(raan),
        "argp": _wrap(argp),
        "nu": _wrap(nu),
        "r_perigee": r_perigee,
        "r_apogee": r_apogee,
    }


def _wrap(x: np.ndarray) -> np.ndarray:
    """An angle [rad] in [0, 2 pi) (np.mod of a tiny negative angle rounds to 2 pi itself)."""
    y = np.mod(x, 2.0 * np.pi)
    return np.where(y >= 2.0 * np.pi, 0.0, y)
