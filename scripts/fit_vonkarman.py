"""Fit the rational approximations of the von Karman spectra used by the "vonkarman" turbulence.

Host-only design script (run once; its output is pasted into
taichi_launch/reference/turbulence.py as VK_U_ZEROS, VK_U_POLES, VK_VW_ZEROS, VK_VW_POLES).

The exact MIL-F-8785C von Karman spectra (MIL-F-8785C §3.7.3, MIL-HDBK-1797 Appendix A,
one-sided in rad/s, time-normalised by tau = L / V, unit sigma, x = omega tau):

    Phi_u(x) = (2 / pi) / (1 + (1.339 x)^2)^(5/6)
    Phi_v(x) = (1 / pi) (1 + (8/3) (1.339 x)^2) / (1 + (1.339 x)^2)^(11/6)     (v and w)

are approximated by |H(j x)|^2 with H(s) = sqrt(Phi(0)) prod(1 + s / z_i) / prod(1 + s / p_i),
three real zeros and four real poles (all negative: stable, minimum phase), so that
* the DC value is exact (H(0)^2 = Phi(0));
* the variance of the approximation, sum of the residues r_i of H(s)H(-s) (closed form,
  ``residues`` below), is exactly 1 (a constraint), and
* the largest |log(|H|^2 / Phi)| over 1e-3 <= x <= X_MAX is minimal (a smooth L_16 surrogate
  of the max norm, then Nelder-Mead on the max norm itself).

The standard second/third-order forms (MathWorks "Von Karman Wind Turbulence Model",
after MIL-HDBK-1797: (1 + 0.25 s)/(1 + 1.357 s + 0.1987 s^2) and
(1 + 2.7478 s + 0.3398 s^2)/(1 + 2.9958 s + 1.9754 s^2 + 0.1539 s^3)) hold only 96.9 % (u)
and 96.2 % (v, w) of sigma^2 and fall 23 % (u) / 17 % (v) below the exact spectra at x = 45
(a quarter of the 60 Hz Nyquist frequency for tau = 1 s): they do not meet this project's
acceptance (variance within 2 %, PSD within 10 % below a quarter of Nyquist); see
docs/models/turbulence.md.

    python scripts/fit_vonkarman.py
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

X_MAX = 100.0
GRID = np.geomspace(1e-3, X_MAX, 1200)
START = {"u": ([2.96, 14.1, 96.0], [0.83, 3.92, 18.5, 145.0]), "vw": ([0.388, 5.76, 42.3], [0.486, 1.216, 7.83, 61.2])}


def exact(x, axis):
    """Exact von Karman spectrum, unit sigma, tau = 1 (one-sided, rad/s)."""
    k2 = (1.339 * x) ** 2
    if axis == "u":
        return (2.0 / np.pi) / (1.0 + k2) ** (5.0 / 6.0)
    return (1.0 / np.pi) * (1.0 + 8.0 / 3.0 * k2) / (1.0 + k2) ** (11.0 / 6.0)


def rational(x, zeros, poles, axis):
    out = np.full_like(np.asarray(x, dtype=float), exact(0.0, axis))
    for z in zeros:
        out = out * (1.0 + (x / z) ** 2)
    for p in poles:
        out = out / (1.0 + (x / p) ** 2)
    return out


def residues(zeros, poles, axis):
    """R(t) = sum_i r_i exp(-p_i t) of the approximation (r_i = pi Res_{s=-p_i} H(s)H(-s))."""
    g = exact(0.0, axis)
    r = []
    for i, p in enumerate(poles):
        num = np.prod([(1.0 - p / z) * (1.0 + p / z) for z in zeros])
        den = np.prod([1.0 - p / q for j, q in enumerate(poles) if j != i]) * np.prod([1.0 + p / q for q in poles])
        r.append(np.pi * p * g * num / den)
    return np.array(r)


def fit(axis):
    def unpack(v):
        e = np.exp(v)
        return e[:3], e[3:]

    def err(v):
        z, p = unpack(v)
        return np.log(rational(GRID, z, p, axis) / exact(GRID, axis))

    def smooth(v):
        z, p = unpack(v)
        return np.mean(err(v) ** 16) ** (1.0 / 16.0) + 50.0 * (residues(z, p, axis).sum() - 1.0) ** 2

    def maxnorm(v):
        z, p = unpack(v)
        return np.abs(err(v)).max() + 100.0 * abs(residues(z, p, axis).sum() - 1.0)

    v = np.log(np.concatenate(START[axis]))
    v = scipy.optimize.minimize(smooth, v, method="BFGS").x
    for _ in range(3):
        v = scipy.optimize.minimize(
            maxnorm, v, method="Nelder-Mead", options=dict(maxiter=20000, xatol=1e-12, fatol=1e-14)
        ).x
    z, p = unpack(v)
    # round to 6 significant digits, then restore the unit variance exactly by the last pole
    z = np.array([float(f"{x:.6g}") for x in z])
    p = np.array([float(f"{x:.6g}") for x in p])
    p[-1] = scipy.optimize.brentq(
        lambda q: residues(z, [*p[:-1], q], axis).sum() - 1.0, 0.5 * p[-1], 2.0 * p[-1], xtol=1e-14
    )
    return np.sort(z), np.sort(p)


if __name__ == "__main__":
    for axis in ("u", "vw"):
        z, p = fit(axis)
        ratio = rational(GRID, z, p, axis) / exact(GRID, axis)
        print(
            f"{axis}: zeros {list(z)}\n    poles {[float(x) for x in p]}\n"
            f"    |H|^2/Phi in [{ratio.min():.4f}, {ratio.max():.4f}] for 1e-3 <= x <= {X_MAX:g}; "
            f"variance {residues(z, p, axis).sum():.15f}"
        )
