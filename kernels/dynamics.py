"""Taichi twin of ``taichi_launch.reference.dynamics`` (one member, ``@ti.func``)."""

import taichi as ti

from taichi_launch.constants import G0
from taichi_launch.kernels.quaternion import quat_to_dcm


@ti.func
def rigid_body_derivatives(F_I, M_I, m, I_B, q, w_I):
    """Linear and angular accelerations, inertial components (eqs. 4.2-4.3).

    F_I: vec3, N (no gravity); M_I: vec3, N m; m: f64, kg (> 0, not checked here: the numpy
    twin raises); I_B: mat3, kg m^2, body axes; q: unit vec4; w_I: vec3, rad/s.
    Returns (a_I = F_I / m, dw_I = I_I^-1 (M_I - w_I x (I_I w_I))) with I_I = R I_B R^T,
    I_I^-1 applied as R I_B^-1 R^T; both vec3.
    """
    R = quat_to_dcm(q)
    Rt = R.transpose()
    I_I = R @ I_B @ Rt
    rhs_B = Rt @ (M_I - w_I.cross(I_I @ w_I))
    return F_I / m, R @ (I_B.inverse() @ rhs_B)


@ti.func
def load_indicators(F_aero_B, M_aero_B, F_T_B, m, r_cm_B, r_mrp_B):
    """Twin of reference.dynamics.load_indicators for one member (vec3 forces [N], moments
    [N m] about the centre of mass, m f64 [kg], r_cm_B and r_mrp_B vec3 [m]). Returns F_n [N],
    M_mrp_B vec3 [N m], M_n [N m], n_B vec3 [g], n_lat [g]."""
    F_n = ti.sqrt(F_aero_B[1] ** 2 + F_aero_B[2] ** 2)
    M_mrp_B = M_aero_B + (r_cm_B - r_mrp_B).cross(F_aero_B)
    M_n = ti.sqrt(M_mrp_B[1] ** 2 + M_mrp_B[2] ** 2)
    n_B = (F_aero_B + F_T_B) / (m * G0)
    n_lat = ti.sqrt(n_B[1] ** 2 + n_B[2] ** 2)
    return F_n, M_mrp_B, M_n, n_B, n_lat
