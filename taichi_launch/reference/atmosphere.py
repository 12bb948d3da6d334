"""US Standard Atmosphere 1976 and its altitude table (thesis §5.2.3, Table 5.3).

The thesis evaluates the COESA / US76 atmosphere once on a 1 m altitude grid from 0 to
100 km and reads air density rho and speed of sound a by direct indexing at the nearest lower
level. This module computes US76 from the standard's own defining constants and layer
formulas (NOAA-S/T 76-1562, 1976):

* 0-86 km geometric altitude Z: geopotential height H = r0 Z / (r0 + Z), r0 = 6356766 m;
  seven layers with linear molecular-scale temperature T_M(H) = T_b + L_b (H - H_b); base
  pressures from the hydrostatic formulas starting at p0 = 101325 Pa; rho = p M0 / (R* T_M),
  a = sqrt(gamma R* T_M / M0); kinetic temperature T = T_M (M / M0) with the standard's
  molecular-weight ratio (its Table 8, 80-86 km, linear interpolation in Z).
* 86-100 km: the standard's kinetic temperature (isothermal 186.8673 K from 86 to 91 km,
  the elliptical segment from 91 to 110 km); pressure from the hydrostatic equation with
  g(Z) = g0 (r0 / (r0 + Z))^2 and the mean molecular weight frozen at its 86 km value
  M86 = 0.999579 M0 (a documented approximation of the standard's diffusive species model:
  densities within 1.2 % of ussa1976 up to 100 km; see docs/models/atmosphere.md);
  rho = p M86 / (R* T), a = sqrt(gamma R* T / M86).

The table is keyed by GEOMETRIC altitude (design.md, "Atmosphere table"); the thesis's
Table 5.3 rows are US76 at geopotential heights.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from taichi_launch.constants import G0, US76_R0
from taichi_launch.reference import table

__all__ = ["AtmosphereTable", "geopotential_height", "geometric_height", "us76", "build_table", "lookup"]

#: US76 universal gas constant R* [J mol^-1 K^-1] (the standard's 8.31432e3 J kmol^-1 K^-1).
R_STAR = 8.31432
#: US76 sea-level mean molecular weight M0 [kg mol^-1].
M0 = 28.9644e-3
#: Ratio of specific heats of air [-].
GAMMA = 1.4
#: Sea-level pressure [Pa] and temperature [K].
P0 = 101325.0
T0 = 288.15
#: Highest altitude this module evaluates [m] (geometric).
H_TOP = 100e3

#: Layer bases: geopotential height H_b [m'] and lapse rate L_b [K/m'] (layers 0-6).
_H_B = np.array([0.0, 11e3, 20e3, 32e3, 47e3, 51e3, 71e3])
_L_B = np.array([-6.5, 0.0, 1.0, 2.8, 0.0, -2.8, -2.0]) * 1e-3
#: g0 M0 / R* [K/m'], the hydrostatic constant of the lower atmosphere.
_GMR = G0 * M0 / R_STAR

#: The standard's Table 8: M/M0 against geometric altitude, 80-86 km.
_Z_MRATIO = np.arange(80e3, 86e3 + 1.0, 500.0)
_MRATIO = np.array(
    [
        1.000000,
        0.999996,
        0.999989,
        0.999971,
        0.999941,
        0.999909,
        0.999870,
        0.999829,
        0.999786,
        0.999741,
        0.999694,
        0.999641,
        0.999579,
    ]
)

#: Upper atmosphere (geometric altitudes Z): 86 km boundary, isothermal segment to Z8 = 91 km,
#: then T = T_c + A sqrt(1 - ((Z - Z8) / a)^2) (the standard's elliptical segment to 110 km).
_Z7 = 86e3
_T7 = 186.8673
_Z8 = 91e3
_TC = 263.1905
_A_ELL = -76.3232
_a_ELL = -19942.9
_M86 = M0 * _MRATIO[-1]
#: Gauss-Legendre rule for the hydrostatic integral over the elliptical segment.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def geopotential_height(z):
    """Host-only. Geopotential height H = r0 Z / (r0 + Z) [m'] of geometric altitude z [m].

    Shape-preserving; r0 = 6356766 m (US76).
    """
    z = np.asarray(z, dtype=np.float64)
    return US76_R0 * z / (US76_R0 + z)


def geometric_height(H):
    """Host-only. Geometric altitude Z = r0 H / (r0 - H) [m] of geopotential height H [m'].

    Shape-preserving; the inverse of geopotential_height.
    """
    H = np.asarray(H, dtype=np.float64)
    return US76_R0 * H / (US76_R0 - H)


def _layer_pressure(H, H_b, T_b, p_b, L_b):
    """Molecular-scale temperature [K] and pressure [Pa] in a layer of lapse rate L_b."""
    T_M = T_b + L_b * (H - H_b)
    iso = L_b == 0.0
    L_safe = np.where(iso, 1.0, L_b)
    p = np.where(iso, p_b * np.exp(-_GMR * (H - H_b) / T_b), p_b * (T_b / T_M) ** (_GMR / L_safe))
    return T_M, p


def _layer_bases():
    """Base temperatures T_b [K] and pressures p_b [Pa] of layers 0-6 from the formulas."""
    T_b, p_b = [T0], [P0]
    for k in range(len(_H_B) - 1):
        T_M, p = _layer_pressure(_H_B[k + 1], _H_B[k], T_b[k], p_b[k], _L_B[k])
        T_b.append(float(T_M))
        p_b.append(float(p))
    return np.array(T_b), np.array(p_b)


_T_B, _P_B = _layer_bases()


def _lower(z):
    """0-86 km: kinetic T, p, rho, a from the layer formulas (z clipped to [0, 86 km])."""
    H = geopotential_height(np.clip(z, 0.0, _Z7))
    k = np.searchsorted(_H_B, H, side="right") - 1
    T_M, p = _layer_pressure(H, _H_B[k], _T_B[k], _P_B[k], _L_B[k])
    T = T_M * np.interp(z, _Z_MRATIO, _MRATIO, left=1.0, right=_MRATIO[-1])
    rho = p * M0 / (R_STAR * T_M)
    a = np.sqrt(GAMMA * R_STAR * T_M / M0)
    return T, p, rho, a


_P7 = float(_lower(np.array(_Z7))[1])


def _upper_temperature(z):
    """The standard's kinetic temperature [K] above 86 km (geometric z [m], z <= 110 km)."""
    x = np.clip((z - _Z8) / _a_ELL, -1.0, 0.0)
    return np.where(z <= _Z8, _T7, _TC + _A_ELL * np.sqrt(1.0 - x * x))


def _upper(z):
    """86-100 km: hydrostatic p with M = M86 (z clipped to [86 km, 100 km])."""
    z = np.clip(z, _Z7, H_TOP)
    k86 = _M86 * G0 / R_STAR
    dH = geopotential_height(np.minimum(z, _Z8)) - geopotential_height(_Z7)
    ln_p = np.log(_P7) - k86 * dH / _T7
    # Elliptical segment: integral of (r0/(r0+Z))^2 / T(Z) dZ from Z8 to z (Gauss-Legendre).
    z_hi = np.maximum(z, _Z8)[..., None]
    half = 0.5 * (z_hi - _Z8)
    zq = _Z8 + half * (1.0 + _GL_X)
    f = (US76_R0 / (US76_R0 + zq)) ** 2 / _upper_temperature(zq)
    ln_p = ln_p - k86 * np.sum(half * _GL_W * f, axis=-1)
    T = _upper_temperature(z)
    p = np.exp(ln_p)
    return T, p, p * _M86 / (R_STAR * T), np.sqrt(GAMMA * R_STAR * T / _M86)


def us76(h):
    """Host-only. US76 temperature, pressure, density and speed of sound at geometric h.

    h: geometric altitude [m], any shape, 0 <= h <= 100 km (ValueError otherwise).
    Returns (T [K] kinetic temperature, p [Pa], rho [kg m^-3], a [m s^-1]), each of h's shape.
    Below 86 km from the standard's layer formulas; 86-100 km from the standard's temperature
    and a hydrostatic pressure with the 86 km mean molecular weight (module docstring).
    Thesis §5.2.3 (COESA reference atmosphere).
    """
    h = np.asarray(h, dtype=np.float64)
    bad = ~((h >= 0.0) & (h <= H_TOP))
    if np.any(bad):
        raise ValueError(f"h: expected finite geometric altitudes in [0, {H_TOP:g}] m, found {h[bad].ravel()[0]!r}")
    low, above = _lower(h), h > _Z7
    if not np.any(above):
        return tuple(np.asarray(x, dtype=np.float64) for x in low)
    up = _upper(h[above])  # only where it is used: its quadrature is 24 points per altitude
    out = []
    for lo, u in zip(low, up):
        r = np.array(lo, dtype=np.float64)
        r[above] = u
        out.append(r)
    return tuple(out)


@dataclass(frozen=True)
class AtmosphereTable:
    """Host-only. The atmosphere table: rho [kg m^-3] and a [m s^-1] at h = k dh, k = 0..n-1.

    dh: step [m]; h_max: top altitude [m] = (n - 1) dh; rho, a: (n,) float64, read-only.
    """

    dh: float
    h_max: float
    rho: np.ndarray
    a: np.ndarray


@functools.lru_cache(maxsize=8)
def build_table(h_max=100e3, dh=1.0):
    """Host-only. US76 rho and a at geometric altitudes 0, dh, ..., h_max (thesis §5.2.3).

    h_max: top altitude [m], 0 < h_max <= 100 km; dh: step [m] > 0 dividing h_max.
    Returns a cached, frozen AtmosphereTable with read-only (n,) arrays, n = h_max / dh + 1.
    """
    h_max, dh = float(h_max), float(dh)
    if not (np.isfinite(dh) and dh > 0.0):
        raise ValueError(f"dh: expected a finite step > 0 m, found {dh!r}")
    if not (0.0 < h_max <= H_TOP):
        raise ValueError(f"h_max: expected 0 < h_max <= {H_TOP:g} m, found {h_max!r}")
    steps = round(h_max / dh)
    if abs(steps * dh - h_max) > 1e-9 * h_max:
        raise ValueError(f"dh: expected a step that divides h_max = {h_max!r} m, found {dh!r}")
    h = np.minimum(np.arange(steps + 1) * dh, h_max)
    _, _, rho, a = us76(h)
    rho.flags.writeable = False
    a.flags.writeable = False
    return AtmosphereTable(dh=dh, h_max=h_max, rho=rho, a=a)


def lookup(rho_tab, a_tab, h, dh, interpolate):
    """Air density and speed of sound from the table at geometric altitude h (thesis §5.2.3).

    rho_tab, a_tab: (n,) table values at h = k dh [kg m^-3], [m s^-1]; h: (N,) altitude [m];
    dh: table step [m]; interpolate: False -> the nearest LOWER level, index floor(h / dh), as
    the thesis does; True -> linear interpolation between levels.
    Outside [0, h_max = (n-1) dh] h is clamped to the edge and flag is True; a NaN h gives
    flag True and NaN values. The bracket and the mix are :func:`table.bracket_uniform` and
    :func:`table.lerp` (x0 = 0).
    Returns rho (N,), a (N,), flag (N,) bool.
    """
    h = np.asarray(h, dtype=np.float64)
    i, i1, w, clamped = table.bracket_uniform(0.0, dh, rho_tab.shape[0], h)
    if interpolate:
        rho = table.lerp(rho_tab[i], rho_tab[i1], w)
        a = table.lerp(a_tab[i], a_tab[i1], w)
    else:
        k = np.where(w >= 1.0, i1, i)  # floor(h / dh): i1 only at h = h_max
        rho, a = rho_tab[k], a_tab[k]
    nan = np.isnan(h)
    return np.where(nan, np.nan, rho), np.where(nan, np.nan, a), clamped
