"""Aerodynamics (thesis §5.3.3–5.3.4): angles, Mach, dynamic pressure, coefficients, loads.

numpy reference, vectorised over a leading member axis N; float64, SI units, radians.
Body axes (design.md): x along the longitudinal axis towards the nose, pitch plane x-z.
The coefficient tables come from :func:`taichi_launch.inputs.aero_csv.load_aero_csv`
(``AeroTable.arrays()`` gives the nine table arguments of :func:`coefficients`).

Sign convention: ``F_B = -q A C_xyz`` (eq. 5.57), so ``C_x > 0`` is drag;
``M = q A l C_lmn`` (eq. 5.59) about the moment reference point of the vehicle file.

Issue 13 adds the aerodynamic MODEL: additive contributions (body, fins, damping, user
increments, JSBSim-style), each a dense N-dimensional table (``inputs.aero_csv.NdTable``) over
any of Mach, alpha, beta, alpha_tot, phi_a and altitude, in body, wind or missile
(aeroballistic) axes, with rate damping C_lp, C_mq, C_nr on the body rates relative to the air,
its own reference area, length and point, and scale factors (per contribution, per coefficient,
per Mach band) that are runtime constants. :func:`build_model` (host) lays it out,
:func:`model_loads` evaluates it (docs/models/aero.md, "Aerodynamic model").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from taichi_launch.reference import table
from taichi_launch.reference.dynamics import cross
from taichi_launch.reference.quaternion import stack_last

__all__ = [
    "aero_angles",
    "mach_qdyn",
    "coefficients",
    "coefficients_hinted",
    "aero_loads",
    "roll_angle",
    "flow_variables",
    "local_airflow",
    "body_coefficients",
    "rate_damping",
    "model_loads",
    "ContributionSpec",
    "ModelSpec",
    "AeroModel",
    "build_model",
    "resolve",
    "N_VARIABLES",
]

#: Number of flow variables of :func:`flow_variables` (inputs.aero_csv.VARIABLES order).
N_VARIABLES = 6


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
    angle_kind,
    mach_tab,
    n_mach,
    angle_tab,
    value_tab,
    n_angle,
    mach_ref,
    angle_ref,
    angle_below,
    mach,
    alpha,
    beta,
    alpha_tot,
    base=0,
):
    """Interpolated aerodynamic coefficients [cx, cy, cz, cl, cm, cn] (§5.3.4).

    Table arguments (shared, no member axis; see ``AeroTable``): angle_kind (6,) int
    (0 alpha, 1 beta, 2 alpha_tot, -1 undefined -> coefficient 0); mach_tab (6, M);
    n_mach (6,); angle_tab (6, M, A) [rad]; value_tab (6, M, A); n_angle (6, M);
    mach_ref (6,), angle_ref (6, M), angle_below (6, M): which coefficients and which Mach
    levels share grids (``grid_references``); the Taichi twin reuses those brackets, this
    vectorised evaluation does not need them.
    mach, alpha, beta, alpha_tot: (N,) flight condition [-, rad, rad, rad]. base: the first
    of the six rows to read (issue 14: a stacked table of several configurations, rows
    ``base .. base + 5``, system.Aero; 0 for a table of one).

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
    C, flag, _ = _lookup(
        angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, mach, alpha, beta, alpha_tot, base,
        with_brackets=False,
    )  # fmt: skip
    return C, flag


def coefficients_hinted(
    angle_kind,
    mach_tab,
    n_mach,
    angle_tab,
    value_tab,
    n_angle,
    mach_ref,
    angle_ref,
    angle_below,
    mach,
    alpha,
    beta,
    alpha_tot,
    base,
    hint,
):
    """:func:`coefficients` (C (N, 6), flag (N,)) and the brackets it used, brackets (N, 18)
    int32: the Mach bracket j of each coefficient (6), its angle bracket on level j (6), then on
    level j + 1 (6); 0 for an undefined coefficient and for the upper level of a coefficient
    with one Mach level (unspecified for a NaN query).

    hint: brackets to try first, in the same layout (the Taichi twin skips each search whose
    hint is the answer, e.g. the previous RK stage's brackets); a bracket is unique, so the
    results do not depend on it and this evaluation ignores it (None is fine).
    The searches use the table's :class:`_Plan` (its rows prepared once, table.RowSearch).
    """
    return _lookup(angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, mach, alpha, beta, alpha_tot, base)


def _lookup(angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, mach, alpha, beta, alpha_tot, base,
            with_brackets=True):  # fmt: skip
    """:func:`coefficients_hinted`'s C, flag and brackets (None where with_brackets is False)."""
    plan = _plan(angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, base)
    mach = np.asarray(mach, dtype=np.float64)
    # Mach bracket of each (member, coefficient) on the coefficient's own Mach grid: (..., 6)
    if plan.mach_grid is not None:  # one Mach grid for every defined coefficient: one search
        j, j1, w, clamped_m = (a[..., None] for a in table.bracket(plan.mach_grid, plan.mach_grid.size, mach))
        j, j1 = np.broadcast_arrays(j, j1, plan.coef)[:2]
    else:
        j, j1, w, clamped_m = plan.mach.bracket(plan.coef, mach[..., None])
    # angle bracket on the two bracketing levels j, j1 of each coefficient: (..., 6, 2), the
    # row of (coefficient c, level) being c * M + level
    level = np.stack([j, j1], axis=-1)
    rows = plan.coef_rows + level
    theta = stack_last(alpha, beta, alpha_tot)[..., plan.kind0]  # (..., 6)
    i, i1, wa, clamped_a = plan.angle.bracket(rows, theta[..., None])
    c = table.lerp(table.at(plan.values, i, rows), table.at(plan.values, i1, rows), wa)
    C = table.lerp(c[..., 0], c[..., 1], w)
    clamped = clamped_m | (clamped_a[..., 0] & (w < 1.0)) | (clamped_a[..., 1] & (w > 0.0))
    defined = plan.defined
    brackets = None
    if with_brackets:
        brackets = np.concatenate(
            [np.where(defined, j, 0), np.where(defined, i[..., 0], 0), np.where(plan.upper, i[..., 1], 0)], axis=-1
        ).astype(np.int32)
    return np.where(defined, C, 0.0), (clamped & defined).any(axis=-1), brackets


class _Plan(NamedTuple):
    """One aero table's six rows prepared for :func:`coefficients_hinted` (numpy only).

    coef: (6,) int, the rows; kind0: (6,) the angle each reads (0 where undefined);
    defined: (6,) bool; upper: (6,) bool, defined with more than one Mach level (its upper
    level's bracket is reported); coef_rows: (6, 1) c * M, the first angle row of each
    coefficient; values: (6 M, A) the table values by angle row; mach_grid: (n,) the Mach grid
    every defined coefficient shares (n >= 2), else None; mach: the Mach grids'
    table.RowSearch (rows c); angle: the angle grids' (rows c * M + level)."""

    coef: np.ndarray
    kind0: np.ndarray
    defined: np.ndarray
    upper: np.ndarray
    coef_rows: np.ndarray
    values: np.ndarray
    mach_grid: np.ndarray | None
    mach: table.RowSearch
    angle: table.RowSearch


def _plan(angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle, base) -> _Plan:
    """The :class:`_Plan` of rows ``base .. base + 5`` of a (stacked) table, kept while the same
    table arrays are passed again (_LAST_PLAN: the grids and values by identity, so they must
    not be written into in place; the small index arrays by value, as ``AeroTable.arrays()``
    makes new int32 copies on every call), one plan per configuration's ``base``."""
    key = (mach_tab, angle_tab, value_tab)
    small = (np.asarray(angle_kind), np.asarray(n_mach), np.asarray(n_angle))
    last = _LAST_PLAN[0]  # one read of an immutable triple: safe with threads
    if not (
        last is not None
        and all(x is y for x, y in zip(last[0], key))
        and all(np.array_equal(x, y) for x, y in zip(last[1], small))
    ):
        last = (key, tuple(np.array(a, copy=True) for a in small), {})  # a caller may change its own in place
        _LAST_PLAN[0] = last
    plans, base = last[2], int(base)
    if base not in plans:  # a plan is complete before it is stored
        plans[base] = _build_plan(*small, mach_tab, angle_tab, value_tab, base)
    return plans[base]


def _build_plan(angle_kind, n_mach, n_angle, mach_tab, angle_tab, value_tab, base) -> _Plan:
    """:func:`_plan`'s plan of rows ``base .. base + 5``, built."""
    if base or np.shape(angle_kind)[0] != 6:  # one configuration's six rows of a stacked table
        rows = slice(base, base + 6)
        angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle = (
            np.asarray(a)[rows] for a in (angle_kind, mach_tab, n_mach, angle_tab, value_tab, n_angle)
        )
    kind = np.asarray(angle_kind)
    n_coef, n_lev, width = np.shape(angle_tab)
    defined = kind >= 0
    return _Plan(
        coef=np.arange(n_coef),
        kind0=np.maximum(kind, 0),
        defined=defined,
        upper=defined & (np.asarray(n_mach) > 1),
        coef_rows=(np.arange(n_coef) * n_lev)[:, None],
        mach_grid=_shared_grid(np.asarray(mach_tab), np.asarray(n_mach), defined),
        values=np.asarray(value_tab, dtype=np.float64).reshape(n_coef * n_lev, width),
        mach=table.RowSearch(mach_tab, n_mach),  # n = 0 (undefined) counts as 1
        angle=table.RowSearch(np.asarray(angle_tab).reshape(n_coef * n_lev, width), n_angle),
    )


def _shared_grid(mach_tab, n_mach, defined):
    """The one Mach grid (n,) of every defined row when they all have the same n >= 2 points
    (the rows of an undefined coefficient are never read), else None."""
    counts = set(n_mach[defined].tolist())
    if len(counts) != 1 or counts == {1}:
        return None
    k = counts.pop()
    grids = mach_tab[defined, :k]
    return grids[0].copy() if (grids == grids[0]).all() else None


#: _plan's last (table arrays, small arrays, {base: plan}): one slot holding one tuple, read and
#: replaced whole; a configuration's plan is added to its dict once built.
_LAST_PLAN: list = [None]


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


# --------------------------------------------------------------------------- issue 13: the model
def roll_angle(v_rel_B):
    """Aerodynamic roll angle phi_a = atan2(v, w) [rad], in (-pi, pi] (missile convention).

    v_rel_B: (N, 3) [m/s]. phi_a is the angle, about body x, from body +z to the crossflow
    (v, w): 0 for a pure positive alpha, +pi/2 for a pure positive beta. v = w = 0 gives 0.
    With alpha_tot (5.53) it fixes the flow direction: v_rel / V = (cos alpha_tot,
    sin alpha_tot sin phi_a, sin alpha_tot cos phi_a).
    """
    v_rel_B = np.asarray(v_rel_B, dtype=np.float64)
    v, w = v_rel_B[..., 1], v_rel_B[..., 2]
    return np.where((v == 0.0) & (w == 0.0), 0.0, np.arctan2(v, w))


def flow_variables(v_rel_B, a, h):
    """Airspeed and the table variables of a flow: V (N,) [m/s], x (N, 6) = [Mach, alpha,
    beta, alpha_tot, phi_a, altitude], units [-, rad, rad, rad, rad, m] (inputs.aero_csv.VARIABLES).

    v_rel_B: (N, 3) [m/s]; a: (N,) [m/s] speed of sound; h: (N,) [m] altitude.
    """
    V, alpha, beta, alpha_tot = aero_angles(v_rel_B)
    mach = V / a
    return V, stack_last(mach, alpha, beta, alpha_tot, roll_angle(v_rel_B), np.broadcast_to(h, V.shape))


def local_airflow(v_rel_B, w_air_B, r_B, r_cm_B):
    """Airflow at a point of the vehicle: v_rel_B + w_air_B x (r_B - r_cm_B) [m/s], body axes.

    v_rel_B: (N, 3) [m/s] at the centre of mass; w_air_B: (N, 3) [rad/s] body rates relative
    to the air; r_B: (3,) or (N, 3) [m] the point (a fin's reference point); r_cm_B: (N, 3) [m].
    """
    arm = np.asarray(r_B, dtype=np.float64) - np.asarray(r_cm_B, dtype=np.float64)
    return np.asarray(v_rel_B, dtype=np.float64) + cross(w_air_B, arm)


def body_coefficients(C, axes, alpha, beta, phi_a):
    """Body-axis coefficients [cx, cy, cz, cl, cm, cn] from those of a convention.

    C: (N, 6) slots of ``axes`` (inputs.aero_csv.CONVENTIONS); alpha, beta, phi_a: (N,) [rad]
    of the flow. Forces F = -q A C_xyz in every convention:
    * "body": C itself;
    * "wind": [cd, cy, clift] along the wind axes x_w = v_rel / V = (ca cb, sb, sa cb),
      y_w = (-ca sb, cb, -sa sb), z_w = (-sa, 0, ca) (sa = sin alpha, cb = cos beta, ...), so
      drag opposes the motion through the air and lift is normal to it in the body x-z plane;
      moments cl, cm, cn in body axes;
    * "missile": [ca, cy, cn, cl, cm, cyaw] along the aeroballistic axes, body axes rolled by
      phi_a about x: y' = (0, cos phi_a, -sin phi_a), z' = (0, sin phi_a, cos phi_a); so
      cy_B = cy cos + cn sin, cz_B = -cy sin + cn cos, and the same for (cm, cyaw) -> (cm_B, cn_B).
    Returns (N, 6).
    """
    C = np.asarray(C, dtype=np.float64)
    if axes == "body":
        return C
    out = C.copy()
    if axes == "wind":
        sa, ca, sb, cb = np.sin(alpha), np.cos(alpha), np.sin(beta), np.cos(beta)
        d, y, lift = C[..., 0], C[..., 1], C[..., 2]
        out[..., 0] = d * (ca * cb) - y * (ca * sb) - lift * sa
        out[..., 1] = d * sb + y * cb
        out[..., 2] = d * (sa * cb) - y * (sa * sb) + lift * ca
        return out
    if axes == "missile":
        sp, cp = np.sin(phi_a), np.cos(phi_a)
        for j, k in ((1, 2), (4, 5)):
            out[..., j] = C[..., j] * cp + C[..., k] * sp
            out[..., k] = -C[..., j] * sp + C[..., k] * cp
        return out
    raise ValueError(f"body_coefficients: unknown axes {axes!r}")


def rate_damping(D, w_air_B, V, l_ref):
    """Moment coefficients of rate damping [C_lp p^, C_mq q^, C_nr r^] (N, 3).

    D: (N, 3) [C_lp, C_mq, C_nr], in 1/rad; w_air_B: (N, 3) [rad/s] body rates (p, q, r)
    relative to the air; V: (N,) [m/s]; l_ref [m]. The rates are made non-dimensional as
    p^ = p l_ref / (2 V) (the DATCOM / JSBSim convention); V = 0 gives 0.
    """
    V = np.asarray(V, dtype=np.float64)
    k = np.where(V > 0.0, l_ref / (2.0 * np.where(V > 0.0, V, 1.0)), 0.0)
    return np.asarray(D, dtype=np.float64) * np.asarray(w_air_B, dtype=np.float64) * k[..., None]


class ContributionSpec(NamedTuple):
    """Host-only. Compile-time layout of one contribution (part of the structure key).

    name; axes (convention); flow: 0 = the centre-of-mass flow, k >= 1 = local flow k;
    axis_ids: the row of ``axes_tab`` of each table dimension; slots: the slot (0-5 the
    convention's coefficients, 6-8 C_lp, C_mq, C_nr) of each table component; the runtime
    constants (names in a built spec, positions after :func:`resolve`): k_a_ref, k_l_ref,
    k_mrp (3,), k_scale (the contribution's scale), k_coef (per component), k_edges (Mach band
    edges, n_bands - 1), k_band (per component: one factor per band); stages (issue 14): the
    1-based stages during which the contribution acts (force, moment and clamp flag), () for
    every stage.
    """

    name: str
    axes: str
    flow: int
    axis_ids: tuple
    slots: tuple
    k_a_ref: object
    k_l_ref: object
    k_mrp: tuple
    k_scale: object
    k_coef: tuple
    k_edges: tuple
    k_band: tuple
    stages: tuple = ()


class ModelSpec(NamedTuple):
    """Host-only. Compile-time layout of the aero model: axes (flow, variable index, points) per row of
    ``axes_tab``; flow_points: for local flow k >= 1 the contribution whose reference point it
    is at (index ``flow_points[k - 1]``); contributions (ContributionSpec); axis_stages: per row
    of ``axes_tab`` the stages during which some contribution that looks it up acts (the union
    of their ``stages``; () for every stage, also when some user acts in every stage, and for a
    spec built without it), so a grid edge reached by an inactive contribution only is no
    clamp (issue 14)."""

    axes: tuple
    flow_points: tuple
    contributions: tuple
    axis_stages: tuple = ()


class AeroModel(NamedTuple):
    """Host-only. A built model: spec (names), axes_tab (n_axes, G) padded grids [SI, NaN
    padding], values (one (n_1, ..., n_D, S) array per contribution), constants {name: value}
    (the runtime constants, in order)."""

    spec: ModelSpec
    axes_tab: np.ndarray
    values: tuple
    constants: dict


def build_model(contributions) -> AeroModel:
    """Host-only. Lay out the contributions (vehicle_toml.AeroContribution) for both backends.

    Axes with the same flow, variable and grid are shared (one bracket per evaluation). The
    runtime constants are named ``aero.<name>.a_ref`` [m^2], ``.l_ref`` [m], ``.mrp_x|y|z``
    [m], ``.scale``, ``.scale_<coef>``, ``.mach_edge<j>`` and ``.band<b>_<coef>`` [-].
    """
    from taichi_launch.inputs.aero_csv import VARIABLES

    axes: list[tuple] = []
    grids: list[np.ndarray] = []
    flow_points: list[int] = []
    specs, values, consts = [], [], {}
    for ci, c in enumerate(contributions):
        flow = 0
        if c.local_flow:
            flow_points.append(ci)
            flow = len(flow_points)
        ids = []
        for var, g in zip(c.table.variables, c.table.grids):
            key = (flow, VARIABLES.index(var), int(g.size))
            for a, (k, gg) in enumerate(zip(axes, grids)):
                if k == key and np.array_equal(gg, g):
                    ids.append(a)
                    break
            else:
                axes.append(key)
                grids.append(np.asarray(g, dtype=np.float64))
                ids.append(len(axes) - 1)
        p = f"aero.{c.name}."
        consts[p + "a_ref"] = float(c.a_ref_m2)
        consts[p + "l_ref"] = float(c.l_ref_m)
        for j, x in enumerate("xyz"):
            consts[p + f"mrp_{x}"] = float(c.mrp_B[j])
        consts[p + "scale"] = float(c.scale)
        names = c.table.coefficients
        for n in names:
            consts[p + f"scale_{n}"] = float(c.coefficient_scale.get(n, 1.0))
        n_bands = len(c.mach_bands) + 1
        for j, e in enumerate(c.mach_bands):
            consts[p + f"mach_edge{j}"] = float(e)
        band = {}
        for n in names:
            f = c.band_scale.get(n, (1.0,) * n_bands) if n_bands > 1 else ()
            for b, x in enumerate(f):
                consts[p + f"band{b}_{n}"] = float(x)
            band[n] = tuple(p + f"band{b}_{n}" for b in range(len(f)))
        specs.append(
            ContributionSpec(
                name=c.name,
                axes=c.table.convention,
                flow=flow,
                axis_ids=tuple(ids),
                slots=tuple(c.table.slots),
                k_a_ref=p + "a_ref",
                k_l_ref=p + "l_ref",
                k_mrp=tuple(p + f"mrp_{x}" for x in "xyz"),
                k_scale=p + "scale",
                k_coef=tuple(p + f"scale_{n}" for n in names),
                k_edges=tuple(p + f"mach_edge{j}" for j in range(n_bands - 1)),
                k_band=tuple(band[n] for n in names),
                stages=tuple(int(k) for k in getattr(c, "stages", ())),
            )
        )
        values.append(np.ascontiguousarray(c.table.values, dtype=np.float64))
    width = max([1] + [g.size for g in grids])
    axes_tab = np.full((max(len(grids), 1), width), np.nan)
    for a, g in enumerate(grids):
        axes_tab[a, : g.size] = g
    axis_stages = []
    for a in range(len(axes)):
        users = [c.stages for c in specs if a in c.axis_ids]
        every = not users or any(not st for st in users)
        axis_stages.append(() if every else tuple(sorted(set().union(*users))))
    spec = ModelSpec(
        axes=tuple(axes), flow_points=tuple(flow_points), contributions=tuple(specs), axis_stages=tuple(axis_stages)
    )
    return AeroModel(spec=spec, axes_tab=axes_tab, values=tuple(values), constants=consts)


def resolve(spec: ModelSpec, names) -> ModelSpec:
    """Host-only. The spec with every runtime-constant name replaced by its position in
    ``names`` (the order of system.runtime_constants: the index into the constants array)."""
    pos = {n: i for i, n in enumerate(names)}

    def r(x):
        return tuple(r(y) for y in x) if isinstance(x, tuple) else pos[x]

    out = []
    for c in spec.contributions:
        out.append(
            c._replace(
                k_a_ref=r(c.k_a_ref),
                k_l_ref=r(c.k_l_ref),
                k_mrp=r(c.k_mrp),
                k_scale=r(c.k_scale),
                k_coef=r(c.k_coef),
                k_edges=r(c.k_edges),
                k_band=r(c.k_band),
            )
        )
    return spec._replace(contributions=tuple(out))


def model_loads(spec, axes_tab, values, consts, v_rel_B, w_air_B, a, rho, h, r_cm_B, cx_scale, cn_scale, stage):
    """Force and moment of the aero model's contributions, body axes, about the centre of mass.

    spec: a :func:`resolve`-d ModelSpec; axes_tab (n_axes, G), values (tuple of
    (n_1, ..., n_D, S)) from :func:`build_model`; consts: (K,) or (N, K) the runtime constants
    (system.runtime_constants order); v_rel_B: (N, 3) [m/s] airflow at the centre of mass
    (gusts included); w_air_B: (N, 3) [rad/s] body rates relative to the air; a, rho, h: (N,)
    [m/s, kg/m^3, m]; r_cm_B: (N, 3) [m]; cx_scale, cn_scale: (N,) the per-member scales of
    the axial and of the other five body-axis coefficients; stage: (N,) int, each member's
    current stage (1-based; all ones for a vehicle without [[stage]]).

    Per contribution c: the table's components interpolated at the flow variables of its
    flow (its own point's airflow when it has a local flow), times scale_c scale_c,k
    band_c,k(M) (M the centre-of-mass Mach number, band b where mach_edge_{b-1} <= M <
    mach_edge_b), put in their slots, turned to body axes (:func:`body_coefficients`), plus
    :func:`rate_damping` in cl, cm, cn, times (cx_scale, cn_scale, ...), then
    :func:`aero_loads` with the contribution's q_dyn, A_ref, l_ref and reference point. A
    contribution with ``stages`` adds its loads only where ``stage`` is one of them (issue 14).
    Returns F_B (N, 3) [N], M_B (N, 3) [N m], clamped (N,) int: bit v set where variable v
    (inputs.aero_csv.VARIABLES) left the grid of some axis (n >= 2) it was looked up on, for an
    axis some contribution acting in the member's stage looks up (ModelSpec.axis_stages).
    """
    v_rel_B = np.asarray(v_rel_B, dtype=np.float64)
    consts = np.asarray(consts, dtype=np.float64)
    n = v_rel_B.shape[0]
    stage = np.broadcast_to(np.asarray(stage), (n,))
    cols = np.broadcast_to(consts.T if consts.ndim == 2 else consts[:, None], (consts.shape[-1], n))

    def par(k):  # constant k of each member (N,): a view, as np.broadcast_to(consts[..., k], (n,))
        return cols[k]

    def point(ci):
        c = spec.contributions[ci]
        return np.stack([par(k) for k in c.k_mrp], axis=-1)

    flows = [flow_variables(v_rel_B, a, h)]
    for ci in spec.flow_points:
        flows.append(flow_variables(local_airflow(v_rel_B, w_air_B, point(ci), r_cm_B), a, h))
    mask = np.zeros(n, dtype=np.int64)
    brackets = []
    for row, (flow, var, n_pts) in enumerate(spec.axes):
        i, i1, w, clamped = table.bracket(axes_tab, n_pts, flows[flow][1][:, var], row)
        if spec.axis_stages and spec.axis_stages[row]:  # looked up only by stage-selected contributions
            clamped = clamped & np.isin(stage, spec.axis_stages[row])
        mask |= clamped.astype(np.int64) << var
        brackets.append((i, i1, w))
    mach = flows[0][1][:, 0]
    F = np.zeros((n, 3))
    M = np.zeros((n, 3))
    member = np.stack([cx_scale] + [cn_scale] * 5, axis=-1)
    for ci, c in enumerate(spec.contributions):
        V, x = flows[c.flow]
        lo = np.stack([brackets[k][0] for k in c.axis_ids], axis=-1)
        hi = np.stack([brackets[k][1] for k in c.axis_ids], axis=-1)
        w = np.stack([brackets[k][2] for k in c.axis_ids], axis=-1)
        s = table.interp_nd(values[ci], lo, hi, w, comp=1)
        C = np.zeros((n, 9))
        for j, slot in enumerate(c.slots):
            f = par(c.k_scale) * par(c.k_coef[j])
            if c.k_edges:
                band = par(c.k_band[j][0])
                for b, e in enumerate(c.k_edges):
                    band = np.where(mach >= par(e), par(c.k_band[j][b + 1]), band)
                f = f * band
            C[:, slot] = s[:, j] * f
        Cb = body_coefficients(C[:, 0:6], c.axes, x[:, 1], x[:, 2], x[:, 4])
        l_ref = par(c.k_l_ref)
        Cb[:, 3:6] = Cb[:, 3:6] + rate_damping(C[:, 6:9], w_air_B, V, l_ref)
        Cb = Cb * member
        Fc, Mc = aero_loads(Cb, 0.5 * rho * V * V, par(c.k_a_ref), l_ref[:, None], point(ci), r_cm_B)
        if c.stages:  # issue 14: only while the member's stage is one of the contribution's
            on = np.isin(stage, c.stages)[:, None]
            Fc, Mc = np.where(on, Fc, 0.0), np.where(on, Mc, 0.0)
        F, M = F + Fc, M + Mc
    return F, M, mask
