"""Taichi twin of ``taichi_launch.reference.aero`` (one member, ``@ti.func``).

Vectors are ``ti.math.vec3``, the six coefficients ``[cx, cy, cz, cl, cm, cn]`` a
``vec6 = ti.types.vector(6, ti.f64)``; scalars f64 and flags ti.i32 0/1 under the project's
``runtime.init``. The coefficient table is passed as six fields (``ti.template()``) with
the shapes and padding of ``taichi_launch.inputs.aero_csv.AeroTable``; :func:`table_fields`
builds them on the host (after ``runtime.init``).
"""

from typing import NamedTuple

import taichi as ti

from taichi_launch.kernels import table

__all__ = ["vec6", "aero_angles", "mach_qdyn", "coefficients", "aero_loads", "AeroFields", "table_fields"]

vec6 = ti.types.vector(6, ti.f64)


@ti.func
def aero_angles(v_rel_B):
    """V, alpha, beta, alpha_tot [m/s, rad] of eq. 5.50–5.53 (forms as in the numpy twin).

    v_rel_B: vec3 [m/s] relative airflow, body axes. V = 0 gives angles 0.
    """
    u, v, w = v_rel_B[0], v_rel_B[1], v_rel_B[2]
    V = ti.sqrt(u * u + v * v + w * w)
    alpha, beta, alpha_tot = 0.0, 0.0, 0.0
    if V != 0.0:
        alpha = ti.atan2(w, u)
        beta = ti.atan2(v, ti.sqrt(u * u + w * w))
        alpha_tot = ti.atan2(ti.sqrt(v * v + w * w), u)
    return V, alpha, beta, alpha_tot


@ti.func
def mach_qdyn(V, rho, a):
    """mach = V / a (5.15), q_dyn = rho V^2 / 2 [Pa] (5.54). V, rho, a: f64."""
    return V / a, 0.5 * rho * V * V


@ti.func
def coefficients(
    angle_kind: ti.template(),
    mach_tab: ti.template(),
    n_mach: ti.template(),
    angle_tab: ti.template(),
    value_tab: ti.template(),
    n_angle: ti.template(),
    mach_ref: ti.template(),
    angle_ref: ti.template(),
    mach,
    alpha,
    beta,
    alpha_tot,
):
    """Interpolated [cx, cy, cz, cl, cm, cn] (vec6) and clamp flag (i32) of §5.3.4.

    Tables: fields shaped as ``AeroTable`` (angle_kind (6,), mach_tab (6, M), n_mach (6,),
    angle_tab (6, M, A) [rad], value_tab (6, M, A), n_angle (6, M), mach_ref (6,),
    angle_ref (6, M)); mach, alpha, beta, alpha_tot: f64 [-, rad]. Same algorithm and flag
    rules as the numpy twin (table.bracket on each Mach grid and level angle grid, table.lerp).
    A coefficient whose Mach grid (mach_ref) or level angle grid
    (angle_ref) is an earlier coefficient's reuses that coefficient's bracket instead of
    searching again (identical results, fewer searches).
    """
    C = vec6(0.0)
    flag = 0
    jm = ti.Vector([0] * 6, dt=ti.i32)  # Mach bracket of each coefficient
    wm = vec6(0.0)
    cm = ti.Vector([0] * 6, dt=ti.i32)
    ia = ti.Vector([0] * 6, dt=ti.i32)  # angle brackets on the lower level ...
    ia1 = ti.Vector([0] * 6, dt=ti.i32)
    wa = vec6(0.0)
    ca = ti.Vector([0] * 6, dt=ti.i32)
    ib = ti.Vector([0] * 6, dt=ti.i32)  # ... and on the upper level
    ib1 = ti.Vector([0] * 6, dt=ti.i32)
    wb = vec6(0.0)
    cb = ti.Vector([0] * 6, dt=ti.i32)
    for k in range(6):
        kind = angle_kind[k]
        if kind >= 0:
            theta = alpha
            if kind == 1:
                theta = beta
            elif kind == 2:
                theta = alpha_tot
            nm = n_mach[k]
            r = mach_ref[k]
            if r < k:
                jm[k], wm[k], cm[k] = jm[r], wm[r], cm[r]
            else:
                jm[k], _, wm[k], cm[k] = table.bracket(mach_tab, nm, mach, k)
            j, w = jm[k], wm[k]
            flag |= cm[k]
            ra = angle_ref[k, j]
            if ra < k:
                ia[k], ia1[k], wa[k], ca[k] = ia[ra], ia1[ra], wa[ra], ca[ra]
            else:
                ia[k], ia1[k], wa[k], ca[k] = table.bracket(angle_tab, n_angle[k, j], theta, ti.Vector([k, j]))
            c = table.lerp(value_tab[k, j, ia[k]], value_tab[k, j, ia1[k]], wa[k])
            if w < 1.0:
                flag |= ca[k]
            if nm > 1:
                rb = angle_ref[k, j + 1]
                if rb < k:
                    ib[k], ib1[k], wb[k], cb[k] = ib[rb], ib1[rb], wb[rb], cb[rb]
                else:
                    ib[k], ib1[k], wb[k], cb[k] = table.bracket(
                        angle_tab, n_angle[k, j + 1], theta, ti.Vector([k, j + 1])
                    )
                c_hi = table.lerp(value_tab[k, j + 1, ib[k]], value_tab[k, j + 1, ib1[k]], wb[k])
                c = table.lerp(c, c_hi, w)
                if w > 0.0:
                    flag |= cb[k]
            C[k] = c
    return C, flag


@ti.func
def aero_loads(C, q_dyn, A_ref, l_ref, r_mrp_B, r_cm_B):
    """F_B = -q A C_xyz (5.57), M_B = q A l C_lmn (5.59) + (r_mrp_B - r_cm_B) x F_B.

    C: vec6; q_dyn [Pa], A_ref [m^2], l_ref [m]: f64; r_mrp_B, r_cm_B: vec3 [m].
    Returns F_B vec3 [N], M_B vec3 [N m] (body axes, about the centre of mass).
    """
    qa = q_dyn * A_ref
    F_B = -qa * ti.math.vec3(C[0], C[1], C[2])
    M_mrp = (qa * l_ref) * ti.math.vec3(C[3], C[4], C[5])
    return F_B, M_mrp + ti.math.cross(r_mrp_B - r_cm_B, F_B)


class AeroFields(NamedTuple):
    """The eight table fields, in the argument order of :func:`coefficients`."""

    angle_kind: object
    mach_tab: object
    n_mach: object
    angle_tab: object
    value_tab: object
    n_angle: object
    mach_ref: object
    angle_ref: object


def table_fields(table) -> AeroFields:
    """Host-only. Copy an ``AeroTable`` into new Taichi fields (call after runtime.init)."""
    fields = []
    for arr in table.arrays():
        dtype = ti.i32 if arr.dtype.kind == "i" else ti.f64
        f = ti.field(dtype, shape=arr.shape)
        f.from_numpy(arr.astype("int32" if dtype == ti.i32 else "float64"))
        fields.append(f)
    return AeroFields(*fields)
