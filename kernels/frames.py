"""Taichi twin of :mod:`taichi_launch.reference.frames` (thesis §5.2.4, eqs. 5.16–5.27).

One member per call (``@ti.func``); same names, arguments and conventions as the numpy
reference, whose docstrings are the specification: ``r_theta`` is ECI -> ECEF (the transpose
of eq. 5.18 as printed), ``R_NE`` has columns [n, e, d], longitude 0 on the spin axis.
``julian_date`` is host-only (no twin). The altitude model is a compile-time string
(``ti.template()``), ``"spherical"`` or ``"wgs84"``.
"""

import taichi as ti

from taichi_launch.constants import JD_J2000, OMEGA_E, R_EQ, WGS84_F
from taichi_launch.kernels import polymath
from taichi_launch.reference.frames import (
    ALTITUDE_MODELS,
    B_POLAR,
    BOWRING_ITERATIONS,
    DAY_S,
    E2,
    EP2,
    ERA_AT_J2000,
    ERA_RATE_EXCESS,
    TWO_PI,
)

__all__ = [
    "earth_rotation_angle",
    "r_theta",
    "r_theta_cs",
    "rotation_advance",
    "corotation_velocity",
    "ned_to_ecef_spherical",
    "geodetic_from_ecef",
    "ecef_from_geodetic",
    "ned_to_ecef_wgs84",
    "altitude_ned",
]


@ti.func
def earth_rotation_angle(jd_int: ti.f64, jd_frac: ti.f64, t: ti.f64) -> ti.f64:
    """Earth rotation angle [rad] in [0, 2 pi), integer and fractional days apart (5.16–5.17)."""
    f = jd_frac + t / DAY_S
    d = (jd_int - JD_J2000) + f
    turns = f + ERA_AT_J2000 + ERA_RATE_EXCESS * d
    theta = TWO_PI * (turns - ti.floor(turns))
    return ti.select(theta >= TWO_PI, theta - TWO_PI, theta)


@ti.func
def r_theta(theta: ti.f64) -> ti.math.mat3:
    """ECI -> ECEF matrix (eqs. 5.18–5.19, transposed as printed): r_E = R_theta r_I."""
    c = polymath.cos(theta)
    s = polymath.sin(theta)
    return ti.math.mat3([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@ti.func
def r_theta_cs(c: ti.f64, s: ti.f64) -> ti.math.mat3:
    """r_theta from c = cos(theta) and s = sin(theta) (no trigonometric call)."""
    return ti.math.mat3([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@ti.func
def rotation_advance(c: ti.f64, s: ti.f64, c_h: ti.f64, s_h: ti.f64) -> ti.math.vec2:
    """[cos(theta + h), sin(theta + h)] from c, s of theta and c_h, s_h of h (angle addition)."""
    return ti.math.vec2(c * c_h - s * s_h, s * c_h + c * s_h)


@ti.func
def corotation_velocity(r_I: ti.math.vec3, omega_e: ti.f64 = OMEGA_E) -> ti.math.vec3:
    """omega_e z_hat x r_I [m/s] (eq. 5.20); omega_e [rad/s], default constants.OMEGA_E."""
    return ti.math.vec3(-omega_e * r_I[1], omega_e * r_I[0], 0.0)


@ti.func
def _longitude(x: ti.f64, y: ti.f64) -> ti.f64:
    """atan2(y, x) [rad], 0 on the spin axis."""
    return ti.select((x == 0.0) & (y == 0.0), 0.0, polymath.atan2(y, x))


@ti.func
def ned_to_ecef_wgs84(lat: ti.f64, lon: ti.f64) -> ti.math.mat3:
    """NED -> ECEF matrix [n, e, d] at latitude/longitude [rad] (geodetic normal for geodetic lat)."""
    sp = polymath.sin(lat)
    cp = polymath.cos(lat)
    sl = polymath.sin(lon)
    cl = polymath.cos(lon)
    return ti.math.mat3([[-sp * cl, -sl, -cp * cl], [-sp * sl, cl, -cp * sl], [cp, 0.0, -sp]])


@ti.func
def ned_to_ecef_spherical(r_E: ti.math.vec3) -> ti.math.mat3:
    """NED -> ECEF matrix with the radial up of eqs. 5.21–5.26 (longitude 0 on the axis):
    the matrix of ned_to_ecef_wgs84 at the geocentric latitude and the longitude, with their
    sines and cosines taken from r_E by algebra (z/|r|, p/|r|, y/p, x/p with p = |r_xy|)
    instead of atan2 then sin/cos (the numpy twin's rules)."""
    x = r_E[0]
    y = r_E[1]
    z = r_E[2]
    p = ti.sqrt(x * x + y * y)
    r = ti.sqrt(p * p + z * z)
    sp, cp, sl, cl = 0.0, 1.0, 0.0, 1.0
    if r > 0.0:
        sp, cp = z / r, p / r
    if p > 0.0:
        sl, cl = y / p, x / p
    return ti.math.mat3([[-sp * cl, -sl, -cp * cl], [-sp * sl, cl, -cp * sl], [cp, 0.0, -sp]])


@ti.func
def geodetic_from_ecef(r_E: ti.math.vec3):
    """WGS-84 (lat, lon, h) [rad, rad, m]: Bowring, BOWRING_ITERATIONS fixed passes."""
    x = r_E[0]
    y = r_E[1]
    z = r_E[2]
    p = ti.sqrt(x * x + y * y)
    beta = polymath.atan2(z, (1.0 - WGS84_F) * p)
    lat = beta
    for _ in ti.static(range(BOWRING_ITERATIONS)):
        sb = polymath.sin(beta)
        cb = polymath.cos(beta)
        lat = polymath.atan2(z + EP2 * B_POLAR * sb * sb * sb, p - E2 * R_EQ * cb * cb * cb)
        beta = polymath.atan2((1.0 - WGS84_F) * polymath.sin(lat), polymath.cos(lat))
    sp = polymath.sin(lat)
    h = p * polymath.cos(lat) + z * sp - R_EQ * ti.sqrt(1.0 - E2 * sp * sp)
    return lat, _longitude(x, y), h


@ti.func
def ecef_from_geodetic(lat: ti.f64, lon: ti.f64, h: ti.f64) -> ti.math.vec3:
    """ECEF position [m] of WGS-84 geodetic lat, lon [rad] and height h [m]."""
    sp = polymath.sin(lat)
    cp = polymath.cos(lat)
    n_r = R_EQ / ti.sqrt(1.0 - E2 * sp * sp)
    xy = (n_r + h) * cp
    return ti.math.vec3(xy * polymath.cos(lon), xy * polymath.sin(lon), (n_r * (1.0 - E2) + h) * sp)


@ti.func
def altitude_ned(r_E: ti.math.vec3, model: ti.template(), radius: ti.f64):
    """(h [m], R_NE) for model "spherical" (|r_E| - radius, radial NED) or "wgs84" (geodetic)."""
    ti.static_assert(model in ALTITUDE_MODELS, "altitude model must be 'spherical' or 'wgs84'")
    h = 0.0
    R_NE = ti.math.mat3(0.0)
    if ti.static(model == "spherical"):
        h = ti.sqrt(r_E[0] * r_E[0] + r_E[1] * r_E[1] + r_E[2] * r_E[2]) - radius
        R_NE = ned_to_ecef_spherical(r_E)
    else:
        lat, lon, h_g = geodetic_from_ecef(r_E)
        h = h_g
        R_NE = ned_to_ecef_wgs84(lat, lon)
    return h, R_NE
