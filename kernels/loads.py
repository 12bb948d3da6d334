"""Taichi twin of :mod:`taichi_launch.reference.loads` (one member, one piece; eq. L1-L6 there).

The assembly over the stations is the wiring's (kernels.simulation.Ensemble.running_loads_update),
the same pieces in the same order as the numpy ``running_loads``.
"""

import taichi as ti

from taichi_launch.reference.mass import TANK_MODELS

vec3 = ti.math.vec3

_LIQUID = TANK_MODELS.index("liquid")
_GRAIN = TANK_MODELS.index("grain")


@ti.func
def tank_piece(m, center_x, length, radius, density, model: ti.template(), lo, hi):
    """The tank's propellant in the segment [lo, hi) (eq. L6): (mass [kg], centroid x [m], own
    second moment along x j_long [kg m^2], k_rot, k_ax [m^2] the rotary and axial inertia per unit
    mass); model: the TANK_MODELS index (compile time)."""
    a0 = center_x - 0.5 * length
    lam = 0.0
    top = 0.0
    if ti.static(model == _LIQUID):
        lam = density * ti.math.pi * radius * radius
        top = a0 + m / lam
    else:
        lam = m / length
        top = center_x + 0.5 * length
    a = ti.max(lo, a0)
    b = ti.min(hi, top)
    ell = ti.max(b - a, 0.0)
    mass = lam * ell
    x = lo
    if ell > 0.0:
        x = 0.5 * (a + b)
    k_rot = 0.25 * radius * radius
    k_ax = 0.5 * radius * radius
    if ti.static(model == _GRAIN):
        r2 = radius * radius - m / (density * ti.math.pi * length)
        k_rot = 0.25 * (radius * radius + r2)
        k_ax = 0.5 * (radius * radius + r2)
    return mass, x, mass * ell * ell / 12.0, k_rot, k_ax


@ti.func
def piece_loads(m, x, J, r_cm_B, a_B, g_B, w_B, dw_B):
    """Gravity and d'Alembert inertia load of a mass element (eq. L3): (f vec3 [N], c vec3 [N m])
    with r = (x, 0, 0) - r_cm_B, f = m (g - a - dw x r - w x (w x r)), c = -(J dw + w x (J w))."""
    r = vec3(x - r_cm_B[0], -r_cm_B[1], -r_cm_B[2])
    acc = a_B + dw_B.cross(r) + w_B.cross(w_B.cross(r))
    f = m * (g_B - acc)
    Jw = J @ w_B
    c = -(J @ dw_B + w_B.cross(Jw))
    return f, c


@ti.func
def aero_split(F_aero_B, M_aero_B, r_cm_B, X1, X2):
    """The two aero parts' lateral forces (eq. L4): (F1, F2) vec3 [N], x components 0."""
    M_O = M_aero_B + r_cm_B.cross(F_aero_B)
    d = X2 - X1
    P_z, P_y = -M_O[1], M_O[2]
    z1, z2 = (X2 * F_aero_B[2] - P_z) / d, (P_z - X1 * F_aero_B[2]) / d
    y1, y2 = (X2 * F_aero_B[1] - P_y) / d, (P_y - X1 * F_aero_B[1]) / d
    return vec3(0.0, y1, z1), vec3(0.0, y2, z2)


@ti.func
def transfer(F, M, dx):
    """M + dx e_x x F [N m] (eq. L1-L2)."""
    return vec3(M[0], M[1] - dx * F[2], M[2] + dx * F[1])
