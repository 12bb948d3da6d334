"""Aerodynamics (thesis §5.3.3–5.3.4): angles, Mach, dynamic pressure, coefficients, loads.

numpy reference, vectorised over a leading member axis N; float64, SI units, radians.
Body axes (design.md): x along the longitudinal axis towards the nose, pitch plane x-z.
The coefficient tables come from :func:`taichi_launch.inputs.aero_csv.load_aero_csv`
(``AeroTable.arrays()`` gives the six table arguments of :func:`coefficients`).

Sign convention: ``F_B = -q A C_xyz`` (eq. 5.57), so ``C_x > 0`` is drag;
``M = q A l C_lmn`` (eq. 5.59) about the moment reference point of the vehicle file.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference import table
from taichi_launch.reference.dynamics import cross
from taichi_launch.reference.quaternion import stack_last

__all__ = ["aero_angles", "mach_qdyn", "coefficients", "aero_loads"]


def aero_angles(v_rel_B):
    """Airspeed and aerodynamic angles from the body-frame relative airflow (eq. 5.49–5.53).

    v_rel_B: (N, 3) [m/s], air velocity relative to the vehicle, body axes (u, v, w).
    Returns V (N,) [m/s] = |v_rel| (5.50); alpha (N,) [rad] = atan2(w, u) (5.51) in
    (-pi, pi]; beta (N,) [rad] = asin(v / V) (5.52) in [-pi/2, pi/2]; alpha_tot (N,) [rad]
    = acos(u / V) (5.53) in [0, pi].
    beta and alpha_tot are evaluated in the equivalent forms atan2(v, sqrt(u^2 + w^2)) and
    atan2(sqrt(v^2 + w^2), u): identical in exact arithmetic, but never out of the domain
    of asin/acos through rounding (|u/V| > 1) and accurate near 0 where acos loses up to
    1e-8 rad. V = 0 gives all three angles 0.
    """
    v_rel_B = np.asarray(v_rel_B, dtype=np.float64)
    u, v, w = v_rel_B[..., 0], v_rel_B[..., 1], v_rel_B[..., 2]
    V = np.sqrt(u * u + v * v + w * w)
    still = V == 0.0
    alpha = np.where(still, 0.0, np.arctan2(w, u))
    beta = np.where(still, 0.0, np.arctan2(v, np.sqrt(u * u + w * w)))
    alpha_tot = np.where(still, 0.0, np.arctan2(np.sqrt(v * v + w * w), u))
    return V, alpha, beta, alpha_tot


def mach_qdyn(V, rho, a):
    """Mach number M = V / a (§5.3.3, computed as in 5.15) and q_dyn = rho V^2 / 2 (5.54).

    V: (N,) [m/s] airspeed; rho: (N,) [kg/m^3]; a: (N,) [m/s] speed of sound, > 0.
    Returns mach (N,) [-], q_dyn (N,) [Pa].
    """
    V = np.asarray(V, dtype=np.float64)
    return V / a, 0.5 * rho * V * V


def coefficients(
    angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, mach_ref, angle_ref, mach, alpha, beta, alpha_tot
):
    """Interpolated aerodynamic coefficients [cx, cy, cz, cl, cm, cn] (§5.3.4).

    Table arguments (shared, no member axis; see ``AeroTable``): angle_kind (6,) int
    (0 alpha, 1 beta, 2 alpha_tot, -1 undefined -> coefficient 0); mach_tab (6, M);
    n_mach (6,); angle_tab (6, M, A) [rad]; value_tab (6, M, A); n_angle (6, M);
    mach_ref (6,), angle_ref (6, M): which coefficients share grids (``grid_references``); the
    Taichi twin reuses those brackets, this vectorised evaluation does not need them.
    mach, alpha, beta, alpha_tot: (N,) flight condition [-, rad, rad, rad].

    For each coefficient: bracket the Mach number between levels M1 <= M <= M2, interpolate
    linearly in the coefficient's angle on each level's own angle grid, then linearly in
    Mach: C = (1 - w) C(M1, theta) + w C(M2, theta) (each step a :func:`table.bracket` and a
    :func:`table.lerp`). Mach and angle are clamped to the table edges; a dimension with a
    single point (one Mach level, or one angle point on a
    level) is constant in that variable and never counts as clamped.
    Returns C (N, 6) and flag (N,) bool: some clamp of Mach, or of the angle on a level
    with non-zero weight, happened for some defined coefficient (a NaN Mach or angle counts
    as clamped).
    Vectorised over members and coefficients at once: the Mach bracket of every
    (member, coefficient), then the angle bracket on its two bracketing levels only.
    """
    mach = np.asarray(mach, dtype=np.float64)
    kind = np.asarray(angle_kind)
    defined = kind >= 0
    coef = np.arange(np.shape(angle_tab)[0])
    # Mach bracket of each (member, coefficient) on the coefficient's own Mach grid: (..., 6)
    n_m = np.maximum(np.asarray(n_mach, dtype=np.int64), 1)  # >= 1: undefined too
    j, j1, w, clamped_m = table.bracket(mach_tab, n_m, mach[..., None], coef)
    # angle bracket on the two bracketing levels j, j1 of each coefficient: (..., 6, 2)
    level, row = np.stack([j, j1], axis=-1), coef[:, None]
    n_a = np.maximum(np.asarray(n_angle, dtype=np.int64), 1)[row, level]
    theta = stack_last(alpha, beta, alpha_tot)[..., np.maximum(kind, 0)]  # (..., 6)
    i, i1, wa, clamped_a = table.bracket(angle_tab, n_a, theta[..., None], (row, level))
    values = np.asarray(value_tab, dtype=np.float64)
    c = table.lerp(table.at(values, i, (row, level)), table.at(values, i1, (row, level)), wa)
    C = table.lerp(c[..., 0], c[..., 1], w)
    clamped = clamped_m | (clamped_a[..., 0] & (w < 1.0)) | (clamped_a[..., 1] & (w > 0.0))
    return np.where(defined, C, 0.0), (clamped & defined).any(axis=-1)


def aero_loads(C, q_dyn, A_ref, l_ref, r_mrp_B, r_cm_B):
    """Aerodynamic force and moment about the centre of mass, body axes (eq. 5.56–5.59).

    C: (N, 6) [cx, cy, cz, cl, cm, cn]; q_dyn: (N,) [Pa]; A_ref [m^2] (5.55); l_ref [m];
    r_mrp_B: (3,) or (N, 3) [m], moment reference point of the coefficients (vehicle file);
    r_cm_B: (N, 3) [m], current centre of mass; both from the same body-frame origin.
    F_B = -q A [cx, cy, cz] (5.57); M_mrp = q A l [cl, cm, cn] (5.59);
    M_B = M_mrp + (r_mrp_B - r_cm_B) x F_B.
    Returns F_B (N, 3) [N], M_B (N, 3) [N m].
    """
    C = np.asarray(C, dtype=np.float64)
    qa = (np.asarray(q_dyn, dtype=np.float64) * A_ref)[..., None]
    F_B = -qa * C[..., 0:3]
    M_mrp = (qa * l_ref) * C[..., 3:6]
    arm = np.asarray(r_mrp_B, dtype=np.float64) - np.asarray(r_cm_B, dtype=np.float64)
    return F_B, M_mrp + cross(arm, F_B)
