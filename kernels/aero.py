"""Taichi twin of ``taichi_launch.reference.aero`` (one member, ``@ti.func``).

Vectors are ``ti.math.vec3``, the six coefficients ``[cx, cy, cz, cl, cm, cn]`` a
``vec6 = ti.types.vector(6, ti.f64)``; scalars f64 and flags ti.i32 0/1 under the project's
``runtime.init``. The coefficient table is passed as six fields (``ti.template()``) with
the shapes and padding of ``taichi_launch.inputs.aero_csv.AeroTable``; :func:`table_fields`
builds them on the host (after ``runtime.init``).
"""

from typing import NamedTuple

import taichi as ti

from taichi_launch.kernels import polymath, table

__all__ = [
    "vec6",
    "aero_angles",
    "mach_qdyn",
    "coefficients",
    "coefficients_hinted",
    "aero_loads",
    "AeroFields",
    "table_fields",
    "roll_angle",
    "flow_variables",
    "local_airflow",
    "body_coefficients",
    "rate_damping",
    "model_loads",
    "model_fields",
    "Constants",
]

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
        alpha = polymath.atan2(w, u)
        beta = polymath.atan2(v, ti.sqrt(u * u + w * w))
        alpha_tot = polymath.atan2(ti.sqrt(v * v + w * w), u)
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
    angle_below: ti.template(),
    mach,
    alpha,
    beta,
    alpha_tot,
    base=0,
):
    """Interpolated [cx, cy, cz, cl, cm, cn] (vec6) and clamp flag (i32) of §5.3.4.

    Tables: fields shaped as ``AeroTable`` (angle_kind (6,), mach_tab (6, M), n_mach (6,),
    angle_tab (6, M, A) [rad], value_tab (6, M, A), n_angle (6, M), mach_ref (6,),
    angle_ref (6, M), angle_below (6, M)); mach, alpha, beta, alpha_tot: f64 [-, rad]. Same
    algorithm and flag rules as the numpy twin (table.bracket on each Mach grid and level angle
    grid, table.lerp): :func:`coefficients_hinted` without a hint. base (i32): the first of the
    six rows read (issue 14: a stacked table of configurations, system.Aero; its grid
    references are offset by base, so ``ref - base`` is the coefficient within the same
    configuration).
    """
    C, flag, _ = coefficients_hinted(
        angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, mach_ref, angle_ref, angle_below,
        mach, alpha, beta, alpha_tot, base, ti.Vector([-1] * 18, dt=ti.i32),
    )  # fmt: skip
    return C, flag


@ti.func
def coefficients_hinted(
    angle_kind: ti.template(),
    mach_tab: ti.template(),
    n_mach: ti.template(),
    angle_tab: ti.template(),
    value_tab: ti.template(),
    n_angle: ti.template(),
    mach_ref: ti.template(),
    angle_ref: ti.template(),
    angle_below: ti.template(),
    mach,
    alpha,
    beta,
    alpha_tot,
    base,
    hint,
):
    """:func:`coefficients` (vec6, i32 flag) and the brackets it used (i32 vector of 18, the
    numpy twin's layout: Mach bracket j of each coefficient, then its angle bracket on level j,
    then on level j + 1; 0 where undefined or with one Mach level).

    hint: brackets to try first (the same layout, e.g. the previous RK stage's; -1 none):
    each search whose hint is the answer is skipped (table.bracket), so the results never
    depend on it. A coefficient whose Mach grid (mach_ref) or level angle grid (angle_ref) is
    an earlier coefficient's reuses that coefficient's bracket instead of searching again, and
    the upper of the two bracketing levels reuses the lower level's angle bracket where its
    grid is the same (angle_below): identical results, fewer searches (the reference
    launcher's table: 7 searches an evaluation to 4, and to none where the hints hold).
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
        row = base + k
        kind = angle_kind[row]
        if kind >= 0:
            theta = alpha
            if kind == 1:
                theta = beta
            elif kind == 2:
                theta = alpha_tot
            nm = n_mach[row]
            r = mach_ref[row] - base
            if r < k:
                jm[k], wm[k], cm[k] = jm[r], wm[r], cm[r]
            else:
                jm[k], _, wm[k], cm[k] = table.bracket(mach_tab, nm, mach, row, hint[k])
            j, w = jm[k], wm[k]
            flag |= cm[k]
            ra = angle_ref[row, j] - base
            if ra < k:
                ia[k], ia1[k], wa[k], ca[k] = ia[ra], ia1[ra], wa[ra], ca[ra]
            else:
                ia[k], ia1[k], wa[k], ca[k] = table.bracket(
                    angle_tab, n_angle[row, j], theta, ti.Vector([row, j]), hint[6 + k]
                )
            c = table.lerp(value_tab[row, j, ia[k]], value_tab[row, j, ia1[k]], wa[k])
            if w < 1.0:
                flag |= ca[k]
            if nm > 1:
                rb = angle_ref[row, j + 1] - base
                if rb < k:
                    ib[k], ib1[k], wb[k], cb[k] = ib[rb], ib1[rb], wb[rb], cb[rb]
                elif angle_below[row, j + 1] != 0:
                    ib[k], ib1[k], wb[k], cb[k] = ia[k], ia1[k], wa[k], ca[k]
                else:
                    ib[k], ib1[k], wb[k], cb[k] = table.bracket(
                        angle_tab, n_angle[row, j + 1], theta, ti.Vector([row, j + 1]), hint[12 + k]
                    )
                c_hi = table.lerp(value_tab[row, j + 1, ib[k]], value_tab[row, j + 1, ib1[k]], wb[k])
                c = table.lerp(c, c_hi, w)
                if w > 0.0:
                    flag |= cb[k]
            C[k] = c
    brackets = ti.Vector([0] * 18, dt=ti.i32)
    for k in ti.static(range(6)):
        brackets[k], brackets[6 + k], brackets[12 + k] = jm[k], ia[k], ib[k]
    return C, flag, brackets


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


@ti.func
def roll_angle(v_rel_B):
    """phi_a = atan2(v, w) [rad] in (-pi, pi]; 0 where v = w = 0 (numpy twin's docstring)."""
    phi = 0.0
    if v_rel_B[1] != 0.0 or v_rel_B[2] != 0.0:
        phi = polymath.atan2(v_rel_B[1], v_rel_B[2])
    return phi


@ti.func
def flow_variables(v_rel_B, a, h):
    """V [m/s] and vec6 [Mach, alpha, beta, alpha_tot, phi_a, altitude] of a flow.

    v_rel_B: vec3 [m/s]; a [m/s] speed of sound; h [m] altitude."""
    V, alpha, beta, alpha_tot = aero_angles(v_rel_B)
    return V, vec6(V / a, alpha, beta, alpha_tot, roll_angle(v_rel_B), h)


@ti.func
def local_airflow(v_rel_B, w_air_B, r_B, r_cm_B):
    """v_rel_B + w_air_B x (r_B - r_cm_B) [m/s]: the airflow at body point r_B (vec3s)."""
    return v_rel_B + ti.math.cross(w_air_B, r_B - r_cm_B)


@ti.func
def body_coefficients(C, axes: ti.template(), alpha, beta, phi_a):
    """Body-axis vec6 [cx, cy, cz, cl, cm, cn] from the slots C (vec6) of convention ``axes``
    ("body", "wind", "missile"; compile-time), alpha, beta, phi_a [rad] (numpy twin)."""
    out = C
    if ti.static(axes == "wind"):
        sa, ca, sb, cb = polymath.sin(alpha), polymath.cos(alpha), polymath.sin(beta), polymath.cos(beta)
        d, y, lift = C[0], C[1], C[2]
        out[0] = d * (ca * cb) - y * (ca * sb) - lift * sa
        out[1] = d * sb + y * cb
        out[2] = d * (sa * cb) - y * (sa * sb) + lift * ca
    elif ti.static(axes == "missile"):
        sp, cp = polymath.sin(phi_a), polymath.cos(phi_a)
        for j, k in ti.static(((1, 2), (4, 5))):
            out[j] = C[j] * cp + C[k] * sp
            out[k] = -C[j] * sp + C[k] * cp
    return out


@ti.func
def rate_damping(D, w_air_B, V, l_ref):
    """vec3 [C_lp p^, C_mq q^, C_nr r^] with p^ = p l_ref / (2 V); 0 at V = 0.

    D: vec3 [C_lp, C_mq, C_nr]; w_air_B: vec3 [rad/s] rates relative to the air; V [m/s]."""
    k = 0.0
    if V > 0.0:
        k = l_ref / (2.0 * V)
    return D * w_air_B * k


@ti.func
def model_loads(
    spec: ti.template(),
    axes_tab: ti.template(),
    values: ti.template(),
    consts: ti.template(),
    v_rel_B,
    w_air_B,
    a,
    rho,
    h,
    r_cm_B,
    cx_scale,
    cn_scale,
    stage,
    member,
):
    """F_B, M_B (vec3 [N, N m], about the centre of mass) and the clamp mask (i32, bit per
    variable) of the aero model (numpy twin's docstring is the specification).

    spec: a resolved ModelSpec (compile-time); axes_tab: 2-D f64 field of the axis grids;
    values: tuple of vector fields, one per contribution (:func:`model_fields`); consts: the
    runtime constants, any object with a ``@ti.func`` ``mck(member, k)`` giving constant k
    (compile-time position) for member ``member`` (the Ensemble: its per-member value where
    dispersed, issue 15; :class:`Constants` for a shared array); stage: i32, the member's current
    stage (1-based; issue 14: a contribution with ``stages`` acts only in those, compared at run
    time against its compile-time tuple); the rest f64 / vec3 of one member.
    """
    nf = ti.static(1 + len(spec.flow_points))
    na = ti.static(len(spec.axes))
    Vf = ti.Vector([0.0 for _ in range(nf)], dt=ti.f64)
    X = ti.Matrix([[0.0 for _ in range(6)] for _ in range(nf)], dt=ti.f64)
    V0, x0 = flow_variables(v_rel_B, a, h)
    Vf[0] = V0
    for j in ti.static(range(6)):
        X[0, j] = x0[j]
    for f in ti.static(range(1, nf)):
        cf = ti.static(spec.contributions[spec.flow_points[f - 1]])
        r_f = ti.math.vec3(
            consts.mck(member, cf.k_mrp[0]), consts.mck(member, cf.k_mrp[1]), consts.mck(member, cf.k_mrp[2])
        )
        Vk, xk = flow_variables(local_airflow(v_rel_B, w_air_B, r_f, r_cm_B), a, h)
        Vf[f] = Vk
        for j in ti.static(range(6)):
            X[f, j] = xk[j]
    lo_all = ti.Vector([0 for _ in range(na)], dt=ti.i32)
    hi_all = ti.Vector([0 for _ in range(na)], dt=ti.i32)
    w_all = ti.Vector([0.0 for _ in range(na)], dt=ti.f64)
    mask = 0
    for k in ti.static(range(na)):
        flow, var, n_pts = ti.static(spec.axes[k])
        i, i1, w, clamped = table.bracket(axes_tab, ti.cast(n_pts, ti.i32), X[flow, var], k)
        lo_all[k], hi_all[k], w_all[k] = i, i1, w
        if ti.static(len(spec.axis_stages) > 0 and len(spec.axis_stages[k]) > 0):
            if not _in_stages(stage, spec.axis_stages[k]):
                clamped = 0
        mask |= clamped << var
    mach = X[0, 0]
    F = ti.math.vec3(0.0)
    M = ti.math.vec3(0.0)
    for ci in ti.static(range(len(spec.contributions))):
        c = ti.static(spec.contributions[ci])
        lo = ti.Vector([lo_all[k] for k in ti.static(c.axis_ids)], dt=ti.i32)
        hi = ti.Vector([hi_all[k] for k in ti.static(c.axis_ids)], dt=ti.i32)
        w = ti.Vector([w_all[k] for k in ti.static(c.axis_ids)], dt=ti.f64)
        s = table.interp_nd(values[ci], lo, hi, w, 1)
        C = ti.Vector([0.0 for _ in range(9)], dt=ti.f64)
        for j in ti.static(range(len(c.slots))):
            f = consts.mck(member, c.k_scale) * consts.mck(member, c.k_coef[j])
            if ti.static(len(c.k_edges) > 0):
                band = consts.mck(member, c.k_band[j][0])
                for b in ti.static(range(len(c.k_edges))):
                    if mach >= consts.mck(member, c.k_edges[b]):
                        band = consts.mck(member, c.k_band[j][b + 1])
                f = f * band
            C[ti.static(c.slots[j])] = s[j] * f
        Vc = Vf[c.flow]
        Cb = body_coefficients(
            vec6(C[0], C[1], C[2], C[3], C[4], C[5]), c.axes, X[c.flow, 1], X[c.flow, 2], X[c.flow, 4]
        )
        l_ref = consts.mck(member, c.k_l_ref)
        Dm = rate_damping(ti.math.vec3(C[6], C[7], C[8]), w_air_B, Vc, l_ref)
        for j in ti.static(range(3)):
            Cb[3 + j] = Cb[3 + j] + Dm[j]
        Cb[0] = Cb[0] * cx_scale
        for j in ti.static(range(1, 6)):
            Cb[j] = Cb[j] * cn_scale
        r_c = ti.math.vec3(
            consts.mck(member, c.k_mrp[0]), consts.mck(member, c.k_mrp[1]), consts.mck(member, c.k_mrp[2])
        )
        Fc, Mc = aero_loads(Cb, 0.5 * rho * Vc * Vc, consts.mck(member, c.k_a_ref), l_ref, r_c, r_cm_B)
        if ti.static(len(c.stages) > 0):  # issue 14: only while the stage is one of the contribution's
            if _in_stages(stage, c.stages):
                F, M = F + Fc, M + Mc
        else:
            F, M = F + Fc, M + Mc
    return F, M, mask


@ti.func
def _in_stages(stage, stages: ti.template()):
    """1 where the runtime ``stage`` (i32) is one of the compile-time tuple ``stages``, else 0
    (the numpy twin's ``np.isin``)."""
    on = 0
    for s in ti.static(stages):
        if stage == s:
            on = 1
    return on


@ti.data_oriented
class Constants:
    """Host-only. Shared runtime constants for :func:`model_loads` outside the Ensemble (probe
    kernels): ``mck(member, k)`` reads position k of a 1-D f64 array, the same for every member."""

    def __init__(self, values):
        self.c = ti.field(ti.f64, shape=max(len(values), 1))
        if len(values):
            self.c.from_numpy(values.astype("float64"))

    @ti.func
    def mck(self, member, k: ti.template()):
        return self.c[k]


def model_fields(model):
    """Host-only. (axes_tab field, tuple of value fields) of a built ``AeroModel`` (after
    runtime.init): a 2-D f64 field and one vector field of S components per contribution."""
    axes = ti.field(ti.f64, shape=model.axes_tab.shape)
    axes.from_numpy(model.axes_tab)
    vals = []
    for v in model.values:
        f = ti.Vector.field(v.shape[-1], ti.f64, shape=v.shape[:-1])
        f.from_numpy(v)
        vals.append(f)
    return axes, tuple(vals)


class AeroFields(NamedTuple):
    """The nine table fields, in the argument order of :func:`coefficients`."""

    angle_kind: object
    mach_tab: object
    n_mach: object
    angle_tab: object
    value_tab: object
    n_angle: object
    mach_ref: object
    angle_ref: object
    angle_below: object


def table_fields(table) -> AeroFields:
    """Host-only. Copy an ``AeroTable`` into new Taichi fields (call after runtime.init)."""
    fields = []
    for arr in table.arrays():
        dtype = ti.i32 if arr.dtype.kind == "i" else ti.f64
        f = ti.field(dtype, shape=arr.shape)
        f.from_numpy(arr.astype("int32" if dtype == ti.i32 else "float64"))
        fields.append(f)
    return AeroFields(*fields)
