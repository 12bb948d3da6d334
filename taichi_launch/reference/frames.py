"""Time, Earth rotation and reference frames (thesis §5.2.4, eqs. 5.16–5.27; §5.2.7).

Frames (shared/design.md): I = ECI (Earth-centred inertial, z = spin axis), E = ECEF,
N = local North-East-Down. Matrices are named for the direction they map:
``r_E = R_theta r_I`` (ECI -> ECEF) and ``x_E = R_NE x_N`` (NED -> ECEF, columns [n, e, d]).

Conventions decided here (see docs/models/frames.md):

* Eq. 5.18 as printed, ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]``, is the ECEF -> ECI matrix;
  :func:`r_theta` returns its transpose, the physically correct ECI -> ECEF matrix (an
  Earth-fixed point at longitude ``lon`` has right ascension ``lon + theta``).
* UTC is taken as UT1 (|UT1 - UTC| < 0.9 s, i.e. < 6.6e-5 rad of Earth rotation).
* On the spin axis (x = y = 0) the longitude is defined as 0, so the NED frame there is the
  limit along the Greenwich meridian (north = -x at the north pole, +x at the south pole).

Shapes: scalars ``(N,)``, vectors ``(N, 3)``, matrices ``(N, 3, 3)``; any leading shape
broadcasts. Float64, SI units (m, s, rad).
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

import numpy as np

from taichi_launch.constants import JD_J2000, OMEGA_E, R_EQ, WGS84_F
from taichi_launch.reference.quaternion import stack_last

__all__ = [
    "julian_date",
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

#: The altitude models of :func:`altitude_ned`.
ALTITUDE_MODELS = ("spherical", "wgs84")

TWO_PI = 2.0 * np.pi
#: Seconds per day (UT1 days, eq. 5.16).
DAY_S = 86400.0
#: ERA at J2000.0 [turns] and its rate in excess of one turn per UT1 day [turns/day] (eq. 5.17).
ERA_AT_J2000 = 0.7790572732640
ERA_RATE_EXCESS = 0.00273781191135448
#: WGS-84 first eccentricity squared, semi-minor axis [m], second eccentricity squared.
E2 = WGS84_F * (2.0 - WGS84_F)
B_POLAR = R_EQ * (1.0 - WGS84_F)
EP2 = E2 / (1.0 - E2)
#: Fixed number of Bowring iterations in :func:`geodetic_from_ecef` (see its docstring).
BOWRING_ITERATIONS = 2

_ISO_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}")
_US_PER_DAY = 86_400_000_000


def _gregorian_day_number(year: int, month: int, day: int) -> int:
    """Julian day number (the JD at noon) of a proleptic Gregorian date, integers only.

    Fliegel & Van Flandern (1968), Comm. ACM 11(10) 657, written with floor division.
    """
    a = (14 - month) // 12
    y = year + 4800 - a
    m = month + 12 * a - 3
    return day + (153 * m + 2) // 5 + 365 * y + y // 4 - y // 100 + y // 400 - 32045


def julian_date(epoch_iso):
    """Host-only. Julian date of an ISO-8601 UTC instant, split as ``(jd_int, jd_frac)``.

    epoch_iso: str such as ``"2026-03-01T14:30:00Z"`` or ``"2026-03-01T16:30:00.25+02:00"``;
    a UTC offset (or ``Z``) is required, a naive time is rejected. Leap seconds (``:60``)
    are not representable; digits below a microsecond are truncated. Returns ``jd_int``
    (an integer-valued float, the JD of the noon that starts the Julian day) and ``jd_frac``
    in [0, 1) with ``JD = jd_int + jd_frac`` [days]. Computed with integer calendar arithmetic
    in microseconds (no float JD), so ``jd_frac`` is exact to the float64 rounding of ``us / 86400e6``.
    The instant is UTC; downstream it is used as UT1 (< 1 s error, design.md).

    Raises ValueError for anything that is not an ISO-8601 date-time with an offset.
    """
    if not isinstance(epoch_iso, str) or not _ISO_DATE.match(epoch_iso.strip()):
        raise ValueError(
            f"epoch: expected an ISO-8601 UTC date-time such as '2026-03-01T14:30:00Z', found {epoch_iso!r}"
        )
    try:
        when = datetime.fromisoformat(epoch_iso.strip())
    except ValueError as exc:
        raise ValueError(
            f"epoch: expected an ISO-8601 UTC date-time such as '2026-03-01T14:30:00Z', found {epoch_iso!r} ({exc})"
        ) from None
    if when.tzinfo is None or when.utcoffset() is None:
        raise ValueError(f"epoch: expected a UTC offset ('Z' or '+hh:mm') in {epoch_iso!r}; a naive time is ambiguous")
    when = when.astimezone(UTC)
    jdn = _gregorian_day_number(when.year, when.month, when.day)
    us = ((when.hour * 60 + when.minute) * 60 + when.second) * 1_000_000 + when.microsecond
    # JD of 0h UTC is jdn - 0.5: count microseconds from the previous noon.
    since_noon = us + _US_PER_DAY // 2
    jd_int = jdn - 1 + since_noon // _US_PER_DAY
    return float(jd_int), (since_noon % _US_PER_DAY) / _US_PER_DAY


def earth_rotation_angle(jd_int, jd_frac, t):
    """Earth rotation angle theta [rad] in [0, 2 pi) at ``t`` seconds after the epoch (5.16–5.17).

    jd_int, jd_frac: the epoch's Julian date (UT1) as returned by :func:`julian_date`
    [days], scalars or (N,); t: seconds since the epoch, scalar or (N,). Returns (N,).
    The integer and fractional days are kept apart, as in ERFA's ``era00``:
    ``f = jd_frac + t/86400``, ``d = (jd_int - 2451545) + f`` and
    ``theta = 2 pi frac(f + 0.7790572732640 + 0.00273781191135448 d)``, which equals
    eq. 5.17 because ``frac(jd_int - 2451545 + f) = frac(f)`` for integer ``jd_int``.
    """
    f = np.asarray(jd_frac, dtype=np.float64) + np.asarray(t, dtype=np.float64) / DAY_S
    d = (np.asarray(jd_int, dtype=np.float64) - JD_J2000) + f
    turns = f + ERA_AT_J2000 + ERA_RATE_EXCESS * d
    theta = TWO_PI * (turns - np.floor(turns))
    return np.where(theta >= TWO_PI, theta - TWO_PI, theta)


def r_theta(theta):
    """ECI -> ECEF rotation ``R_theta`` (eqs. 5.18–5.19): ``r_E = R_theta r_I``.

    theta: (N,) Earth rotation angle [rad]. Returns (N, 3, 3)
    ``[[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]]``: the TRANSPOSE of the matrix printed as
    eq. 5.18, which maps ECEF to ECI (docs/models/frames.md).
    """
    theta = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    return stack_last(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0).reshape(theta.shape + (3, 3))


def r_theta_cs(c, s):
    """:func:`r_theta` from c = cos(theta) and s = sin(theta), (N,) each: (N, 3, 3), no
    trigonometric call (a step takes the stages' rotations by :func:`rotation_advance`)."""
    c = np.asarray(c, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    return stack_last(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0).reshape(c.shape + (3, 3))


def rotation_advance(c, s, c_h, s_h):
    """cos(theta + h), sin(theta + h) from c, s of theta (N,) and c_h, s_h of h (scalars) by
    angle addition: (c c_h - s s_h, s c_h + c s_h). Exact in real arithmetic; within a few ulp
    of cos, sin of theta + h in floating point."""
    c = np.asarray(c, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    return c * c_h - s * s_h, s * c_h + c * s_h


def corotation_velocity(r_I, omega_e=OMEGA_E):
    """Inertial velocity of air co-rotating with the Earth, ``Omega_E z_hat x r_I`` (eq. 5.20).

    r_I: (N, 3) position [m] (ECI; any frame with z on the spin axis); omega_e: Earth rotation
    rate [rad/s], scalar or (N,), default ``constants.OMEGA_E`` (0 turns Earth rotation off).
    Returns (N, 3) [m/s].
    """
    r_I = np.asarray(r_I, dtype=np.float64)
    omega_e = np.asarray(omega_e, dtype=np.float64)
    return stack_last(-omega_e * r_I[..., 1], omega_e * r_I[..., 0], 0.0)


def _longitude(x, y):
    """Longitude atan2(y, x) [rad], defined as 0 on the spin axis (x = y = 0)."""
    on_axis = (x == 0.0) & (y == 0.0)
    return np.where(on_axis, 0.0, np.arctan2(y, x))


def ned_to_ecef_wgs84(lat, lon):
    """NED -> ECEF matrix ``R_NE = [n, e, d]`` at latitude ``lat`` and longitude ``lon`` [rad].

    With the geodetic latitude, ``d`` is the WGS-84 ellipsoid's inward normal (the geodetic
    NED frame). lat, lon: (N,). Returns (N, 3, 3) with columns
    ``n = [-sin(lat) cos(lon), -sin(lat) sin(lon), cos(lat)]``, ``e = [-sin(lon), cos(lon), 0]``,
    ``d = -[cos(lat) cos(lon), cos(lat) sin(lon), sin(lat)]``.
    """
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    sp, cp = np.sin(lat), np.cos(lat)
    sl, cl = np.sin(lon), np.cos(lon)
    R = stack_last(-sp * cl, -sl, -cp * cl, -sp * sl, cl, -cp * sl, cp, 0.0, -sp)
    return R.reshape(R.shape[:-1] + (3, 3))


def ned_to_ecef_spherical(r_E):
    """NED -> ECEF matrix with the radial "up" of eqs. 5.21–5.26: ``R_NE = [n, e, d]``.

    r_E: (N, 3) ECEF position [m]. Returns (N, 3, 3): the matrix of :func:`ned_to_ecef_wgs84`
    at the geocentric latitude ``atan2(z, sqrt(x^2 + y^2))`` and longitude ``atan2(y, x)``,
    which is algebraically eqs. 5.21–5.24 (``u = r/|r|``, ``e = k x u / |k x u|``,
    ``n = u x e``, ``d = -u``), with the sines and cosines taken by algebra: sin(lat) = z/|r|,
    cos(lat) = p/|r|, sin(lon) = y/p, cos(lon) = x/p with p = sqrt(x^2 + y^2) (no atan2, sin
    or cos: the Taichi twin does the same). It stays finite on the spin axis, where eq. 5.22
    divides by zero: there the longitude is 0 (north = -x at the north pole, +x at the south
    pole, east = +y); at the centre (r = 0) the latitude is 0 too.
    """
    r_E = np.asarray(r_E, dtype=np.float64)
    x, y, z = r_E[..., 0], r_E[..., 1], r_E[..., 2]
    p = np.sqrt(x * x + y * y)
    r = np.sqrt(p * p + z * z)
    with np.errstate(invalid="ignore", divide="ignore"):
        sp = np.where(r > 0.0, z / r, 0.0)
        cp = np.where(r > 0.0, p / r, 1.0)
        sl = np.where(p > 0.0, y / p, 0.0)
        cl = np.where(p > 0.0, x / p, 1.0)
    R = stack_last(-sp * cl, -sl, -cp * cl, -sp * sl, cl, -cp * sl, cp, np.zeros_like(sp), -sp)
    return R.reshape(R.shape[:-1] + (3, 3))


def geodetic_from_ecef(r_E):
    """WGS-84 geodetic latitude, longitude [rad] and ellipsoidal height [m] of an ECEF point.

    r_E: (N, 3) [m]. Returns lat, lon, h, each (N,). Bowring's (1976) iteration on the
    reduced latitude ``beta``, ``BOWRING_ITERATIONS`` = 2 fixed passes (no convergence test):
    ``lat = atan2(z + e'^2 b sin^3 beta, p - e^2 a cos^3 beta)``,
    ``beta = atan2((1 - f) sin lat, cos lat)``, starting at ``beta = atan2(z, (1 - f) p)``;
    then ``h = p cos lat + z sin lat - a sqrt(1 - e^2 sin^2 lat)`` (valid at every latitude).
    Error < 1e-9 m for heights -1e4 .. 1e6 m (docs/models/frames.md); valid for points
    outside the evolute (|r| >> e^2 a ~ 43 km). On the spin axis lon = 0.
    """
    r_E = np.asarray(r_E, dtype=np.float64)
    x, y, z = r_E[..., 0], r_E[..., 1], r_E[..., 2]
    p = np.sqrt(x * x + y * y)
    beta = np.arctan2(z, (1.0 - WGS84_F) * p)
    lat = beta
    for _ in range(BOWRING_ITERATIONS):
        sb, cb = np.sin(beta), np.cos(beta)
        lat = np.arctan2(z + EP2 * B_POLAR * sb * sb * sb, p - E2 * R_EQ * cb * cb * cb)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sp = np.sin(lat)
    h = p * np.cos(lat) + z * sp - R_EQ * np.sqrt(1.0 - E2 * sp * sp)
    return lat, _longitude(x, y), h


def ecef_from_geodetic(lat, lon, h):
    """ECEF position [m] of WGS-84 geodetic latitude, longitude [rad] and height [m].

    lat, lon, h: (N,). Returns (N, 3):
    ``[(N_r + h) cos lat cos lon, (N_r + h) cos lat sin lon, (N_r (1 - e^2) + h) sin lat]``
    with the prime-vertical radius ``N_r = a / sqrt(1 - e^2 sin^2 lat)``.
    """
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    h = np.asarray(h, dtype=np.float64)
    sp, cp = np.sin(lat), np.cos(lat)
    n_r = R_EQ / np.sqrt(1.0 - E2 * sp * sp)
    xy = (n_r + h) * cp
    return stack_last(xy * np.cos(lon), xy * np.sin(lon), (n_r * (1.0 - E2) + h) * sp)


def _check_model(model):
    if model not in ALTITUDE_MODELS:
        raise ValueError(f"altitude model: expected one of {ALTITUDE_MODELS}, found {model!r}")


def altitude_ned(r_E, model, radius=R_EQ):
    """Altitude [m] and local NED -> ECEF matrix of an ECEF position, for an altitude model.

    radius [m]: the sphere of the spherical model (default the equatorial radius R_EQ; the
    wgs84 model ignores it).
    r_E: (N, 3) [m]; model: ``"spherical"`` (thesis §5.2.7: ``h = |r_E| - radius`` and the
    radial NED of :func:`ned_to_ecef_spherical`) or ``"wgs84"`` (geodetic height and the
    geodetic NED of :func:`ned_to_ecef_wgs84`). Returns h (N,), R_NE (N, 3, 3).
    Raises ValueError for another model.
    """
    _check_model(model)
    r_E = np.asarray(r_E, dtype=np.float64)
    if model == "spherical":
        x, y, z = r_E[..., 0], r_E[..., 1], r_E[..., 2]
        return np.sqrt(x * x + y * y + z * z) - radius, ned_to_ecef_spherical(r_E)
    lat, lon, h = geodetic_from_ecef(r_E)
    return h, ned_to_ecef_wgs84(lat, lon)
