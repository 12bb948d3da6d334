"""Quasi-static running loads along the vehicle (issue 28): axial force N(x), shear V(x) and
bending moment M(x) at the stations of the vehicle file's ``[stations]`` table.

numpy reference; its Taichi twin is :mod:`taichi_launch.kernels.loads` (same names, one member).
docs/models/loads.md gives the model, the equations (L1-L6 below) and the sign conventions.

Frame and stations. Body axes (design.md): x along the longitudinal axis towards the nose,
origin at the vehicle file's base plane. The stations x_0 < x_1 < ... < x_S (S + 1 values [m])
bound S segments; segment s is [x_s, x_{s+1}). Every load is a *piece*: a force f (3,) [N]
acting at a point (x_p, 0, 0) on the axis and a couple c (3,) [N m], with x_s <= x_p < x_{s+1}
for a piece of segment s (the last segment also holds x_S).

Section loads (the cut at station j, the d'Alembert balance of the part forward of it, nose
side, x > x_j): the net load of everything forward of the cut, body axes,

    F_j = sum_{p forward} f_p,      M_j = sum_{p forward} [ (x_p - x_j) e_x x f_p + c_p ]    (L1)

so N_j = F_j,x (> 0 tension, < 0 compression), V_j = (F_j,y, F_j,z) [N] and
M_j = (M_j,y, M_j,z) [N m] (the pitch-plane pair is V_z, M_y: a lateral load +z forward of the
cut gives M_y < 0). The section carries -F_j, -M_j onto the forward part. Both free ends carry
nothing: at the nose F_S = M_S = 0 (no piece forward of x_S), and at the base F_0 = M_0 = 0
because the pieces are the rigid body's external loads and its d'Alembert inertia loads, whose
sums vanish (the loads balance). Evaluated station to station from the nose (L2):

    F_j = F_{j+1} + F_seg,j,    M_j = M_{j+1} + (x_{j+1} - x_j) e_x x F_{j+1} + C_seg,j

with F_seg,j the sum of segment j's pieces and C_seg,j their moment about x_j.

Pieces: each mass element (a body's share of a segment, a tank's propellant in a segment) of
mass m at x with its own inertia J (3, 3) about its centroid carries gravity and its inertia
load (L3, :func:`piece_loads`):

    f = m (g_B - a_B - dw_B x r - w_B x (w_B x r)),   c = -(J dw_B + w_B x (J w_B)),   r = (x, 0, 0) - r_cm_B

(a_B the centre of mass's inertial acceleration, gravity included, dw_B and w_B the body's angular
acceleration and rate, body axes); the aerodynamic load is split into two parts of fixed
shape (L4, :func:`aero_split`); thrust acts at the gimbal point with the couple that makes its
moment the thrust model's (L5); a tank's propellant lies over its segments as its propellant
model places it (L6, :func:`tank_piece`).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference.dynamics import cross
from taichi_launch.reference.mass import TANK_MODELS
from taichi_launch.reference.quaternion import stack_last

__all__ = ["tank_piece", "piece_loads", "aero_split", "transfer", "running_loads", "SECTION_COMPONENTS"]

#: The signed section loads kept per station, in this order (the envelopes' components).
SECTION_COMPONENTS = ("N", "V_y", "V_z", "M_y", "M_z")

_LIQUID = TANK_MODELS.index("liquid")
_GRAIN = TANK_MODELS.index("grain")


def tank_piece(m, center_x, length, radius, density, model, lo, hi):
    """The propellant of one tank that lies in the segment [lo, hi) (eq. L6).

    m: (...) propellant mass [kg]; center_x, length, radius, density: (...) the tank's centre x
    [m], length L [m], radius R [m], density rho [kg m^-3]; model: the TANK_MODELS index (an int);
    lo, hi: (...) the segment's stations [m]. Shapes broadcast.

    The propellant occupies, along x, the tank's whole length [c - L/2, c + L/2] with the line
    density m / L for the ``thesis`` cylinder and the ``grain`` (both keep their centre at c,
    reference.mass), and the settled column [c - L/2, c - L/2 + h], h = m / (rho pi R^2), with
    the line density rho pi R^2 for the ``liquid`` (its centre at c + (h - L)/2, as
    mass.liquid_column). The piece is the overlap [a, b] of that extent with the segment:
    mass = lambda (b - a) (0 without overlap), its centroid x = (a + b)/2 and its own second
    moment along x about x, j_long = mass (b - a)^2 / 12 [kg m^2]. The rest of the propellant's
    inertia per unit mass: k_rot [m^2] about a transverse axis (R^2/4 for thesis and liquid,
    (R^2 + r^2)/4 for the grain with port radius r^2 = R^2 - m / (rho pi L)) and k_ax [m^2]
    about x (R^2/2, liquid R^2/2 too: the roll fraction is the mass model's, applied by the
    caller; grain (R^2 + r^2)/2). Summed over segments covering the tank, the pieces give the
    mass model's mass, centre and transverse inertia exactly.
    Returns mass, x, j_long, k_rot, k_ax (broadcast shape).
    """
    m, c, L, R, rho, lo, hi = (np.asarray(a, dtype=np.float64) for a in (m, center_x, length, radius, density, lo, hi))
    a0 = c - 0.5 * L
    if model == _LIQUID:
        lam = rho * np.pi * R * R
        top = a0 + m / lam
    else:
        lam = m / L
        top = c + 0.5 * L
    a = np.maximum(lo, a0)
    b = np.minimum(hi, top)
    ell = np.maximum(b - a, 0.0)
    mass = lam * ell
    x = np.where(ell > 0.0, 0.5 * (a + b), lo)
    k_rot = 0.25 * R * R + np.zeros_like(mass)
    k_ax = 0.5 * R * R + np.zeros_like(mass)
    if model == _GRAIN:
        r2 = R * R - m / (rho * np.pi * L)
        k_rot = 0.25 * (R * R + r2) + np.zeros_like(mass)
        k_ax = 0.5 * (R * R + r2) + np.zeros_like(mass)
    return mass, x, mass * ell * ell / 12.0, k_rot, k_ax


def piece_loads(m, x, J, r_cm_B, a_B, g_B, w_B, dw_B):
    """Gravity and d'Alembert inertia load of a mass element of the rigid body (eq. L3).

    m: (...) mass [kg] at (x, 0, 0), x: (...) [m]; J: (..., 3, 3) its own inertia about its
    centroid [kg m^2]; r_cm_B: (..., 3) the vehicle's centre of mass [m]; a_B: (..., 3) the centre
    of mass's inertial acceleration, gravity included [m s^-2]; g_B: (..., 3) gravity [m s^-2];
    w_B, dw_B: (..., 3) angular rate [rad/s] and acceleration [rad/s^2]; all body axes.
    Returns f = m (g_B - a_B - dw_B x r - w_B x (w_B x r)) (..., 3) [N], r = (x, 0, 0) - r_cm_B,
    and c = -(J dw_B + w_B x (J w_B)) (..., 3) [N m].
    """
    m = np.asarray(m, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    r_cm_B, a_B, g_B, w_B, dw_B = (np.asarray(v, dtype=np.float64) for v in (r_cm_B, a_B, g_B, w_B, dw_B))
    r = stack_last(x - r_cm_B[..., 0], -r_cm_B[..., 1] + 0.0 * x, -r_cm_B[..., 2] + 0.0 * x)
    acc = a_B + cross(dw_B, r) + cross(w_B, cross(w_B, r))
    f = m[..., None] * (g_B - acc)
    J = np.asarray(J, dtype=np.float64)
    Jw = np.einsum("...ij,...j->...i", J, w_B)
    c = -(np.einsum("...ij,...j->...i", J, dw_B) + cross(w_B, Jw))
    return f, c


def aero_split(F_aero_B, M_aero_B, r_cm_B, X1, X2):
    """The aerodynamic lateral load as two parts of fixed centres of pressure X1 != X2 (eq. L4).

    F_aero_B, M_aero_B: (..., 3) the aerodynamic force [N] and its moment about the centre of
    mass r_cm_B (..., 3) [m] (the rigid body's, reference.aero); X1, X2: (...) the parts'
    centres of pressure on the axis [m]. With M_O = M_aero_B + r_cm_B x F_aero_B the moment
    about the origin, the parts' lateral forces solve, per plane,
    N1 + N2 = F (the force) and X1 N1 + X2 N2 = P (its first moment; P = -M_O,y for F_z,
    P = M_O,z for F_y), i.e. N1 = (X2 F - P) / (X2 - X1), N2 = (P - X1 F) / (X2 - X1): the parts
    reproduce the table's normal force and pitching and yawing moments exactly, at every step.
    Returns F1, F2 (..., 3) [N] (x components 0: the axial force is distributed apart).
    """
    F, M, r = (np.asarray(v, dtype=np.float64) for v in (F_aero_B, M_aero_B, r_cm_B))
    M_O = M + cross(r, F)
    X1 = np.asarray(X1, dtype=np.float64)
    X2 = np.asarray(X2, dtype=np.float64)
    d = X2 - X1
    P_z, P_y = -M_O[..., 1], M_O[..., 2]
    z1, z2 = (X2 * F[..., 2] - P_z) / d, (P_z - X1 * F[..., 2]) / d
    y1, y2 = (X2 * F[..., 1] - P_y) / d, (P_y - X1 * F[..., 1]) / d
    zero = np.zeros_like(z1)
    return stack_last(zero, y1, z1), stack_last(zero, y2, z2)


def transfer(F, M, dx):
    """Moment about a station of a load (F, M) given at a point dx [m] forward of it (eq. L1-L2):
    M + dx e_x x F = (M_x, M_y - dx F_z, M_z + dx F_y). F, M: (..., 3) [N, N m]; dx: (...)."""
    F, M = np.asarray(F, dtype=np.float64), np.asarray(M, dtype=np.float64)
    dx = np.asarray(dx, dtype=np.float64)
    return stack_last(M[..., 0] + 0.0 * dx, M[..., 1] - dx * F[..., 2], M[..., 2] + dx * F[..., 1])


def running_loads(ld, m_b, I_b, tanks, F_aero_B, M_aero_B, F_T_B, M_T_B, x_T, stage, r_cm_B, a_B, g_B, w_B, dw_B):
    """Host-only (the numpy reference's assembly; the kernel's is Ensemble.running_loads_update,
    one member, the same pieces in the same order). The section loads at every station.

    ld: system.Loads (stations x_b (S+1,), the bodies' fractions, the aero parts); m_b (N, B)
    [kg], I_b (N, B, 3, 3) [kg m^2]: each body's mass and inertia about its own centre (0 for a
    body that left the vehicle); tanks: per tank (m (N,), center_x, length, radius, density, roll
    (N,), model int); F_aero_B, M_aero_B (N, 3): the aerodynamic force and moment about r_cm_B;
    F_T_B, M_T_B (N, 3): the thrust force and its moment about r_cm_B; x_T (N,) [m]: the thrust
    point (the gimbal of the current stage's thruster); stage (N,) int (1-based): selects the
    aero parts; r_cm_B (N, 3), a_B, g_B, w_B, dw_B (N, 3): see :func:`piece_loads`.
    Returns F_sec, M_sec (N, S+1, 3) (eq. L1, by the recursion L2).
    """
    x_b = ld.x_b
    lo, hi = x_b[:-1], x_b[1:]
    S = lo.size
    n = r_cm_B.shape[0]
    F_seg = np.zeros((n, S, 3))
    C_seg = np.zeros((n, S, 3))
    P = np.diag([0.0, 1.0, 1.0])

    def add(s_lo, f, c, x):  # pieces (N, S, 3) at x (N, S): their force and moment about x_s
        nonlocal F_seg, C_seg
        F_seg = F_seg + f
        C_seg = C_seg + transfer(f, c, x - s_lo)

    g, a, w, dw, r = (v[:, None, :] for v in (g_B, a_B, w_B, dw_B, r_cm_B))
    # bodies: each body's share of each segment at the segment's middle (uniform in the segment)
    for b in range(ld.body_frac.shape[0]):
        frac, mb = ld.body_frac[b], m_b[:, b, None]
        Jb = I_b[:, b] - (mb[:, 0] * ld.body_L2[b])[:, None, None] * P  # the cross-section's own part
        J = frac[None, :, None, None] * Jb[:, None] + (mb * ld.body_long[b])[:, :, None, None] * P
        f, c = piece_loads(mb * frac, np.broadcast_to(ld.mid, (n, S)), J, r, a, g, w, dw)
        add(lo, f, c, np.broadcast_to(ld.mid, (n, S)))
    # tanks: the propellant in each segment by the tank's model
    for m, cx, length, radius, density, roll, model in tanks:
        col = (m[:, None], cx[:, None], length[:, None], radius[:, None], density[:, None])
        mass, x, j_long, k_rot, k_ax = tank_piece(*col, model, lo, hi)
        if model == _LIQUID:
            k_ax = k_ax * roll[:, None]
        J = np.zeros((n, S, 3, 3))
        J[..., 0, 0] = mass * k_ax
        J[..., 1, 1] = mass * k_rot + j_long
        J[..., 2, 2] = J[..., 1, 1]
        f, c = piece_loads(mass, x, J, r, a, g, w, dw)
        add(lo, f, c, x)
    # aerodynamics: the two parts of the member's stage (L4) and the axial force (axial_frac)
    zero = np.zeros((n, S, 3))
    for k, (p1, p2) in enumerate(ld.stage_parts):
        on = (stage == k + 1)[:, None, None]
        f1, f2 = aero_split(F_aero_B, M_aero_B, r_cm_B, ld.aero_X[p1], ld.aero_X[p2])
        for p, f in ((p1, f1), (p2, f2)):
            add(lo, np.where(on, ld.aero_frac[p][None, :, None] * f[:, None, :], 0.0), zero,
                np.broadcast_to(ld.aero_x[p], (n, S)))  # fmt: skip
    mid = np.broadcast_to(ld.mid, (n, S))
    add(lo, stack_last(F_aero_B[:, 0, None] * ld.axial_frac, 0.0 * mid, 0.0 * mid), zero, mid)
    # thrust at the gimbal point, with the couple that gives the thrust model's moment (L5)
    p = stack_last(x_T, 0.0 * x_T, 0.0 * x_T)
    c_T = M_T_B - cross(p - r_cm_B, F_T_B)
    seg = np.clip(np.searchsorted(x_b, x_T, side="right") - 1, 0, S - 1)
    hit = (np.arange(S)[None, :] == seg[:, None])[..., None]
    add(lo, np.where(hit, F_T_B[:, None, :], 0.0), np.where(hit, c_T[:, None, :], 0.0), x_T[:, None])
    # the recursion from the nose (L2)
    F_sec = np.zeros((n, S + 1, 3))
    M_sec = np.zeros((n, S + 1, 3))
    for j in range(S - 1, -1, -1):
        F_sec[:, j] = F_sec[:, j + 1] + F_seg[:, j]
        M_sec[:, j] = transfer(F_sec[:, j + 1], M_sec[:, j + 1], x_b[j + 1] - x_b[j]) + C_seg[:, j]
    return F_sec, M_sec
