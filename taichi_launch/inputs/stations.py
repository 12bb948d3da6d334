"""The ``[stations]`` table of a vehicle file (issue 28): the station model of the running loads.

Format (docs/formats.md, "Stations"): ``x_m`` the S + 1 stations along body x [m], increasing
(base to nose, the file's body-x convention); ``[stations.body_mass_kg]`` for every ``[[body]]``
its S per-segment masses [kg], each spread uniformly over its segment; ``axial_fraction`` (S,)
where the aerodynamic axial force acts; ``[[stations.aero]]`` the normal-force parts, each a
``fraction`` (S,) of its load per segment, ``x_m`` (S,) where each share acts (default: the
segments' middles), optionally its centre of pressure ``cp_m`` (checked) and the ``stages``
it acts in (default all; exactly two parts per stage); optional allowables ``M_allow_Nm`` and
``V_allow_N`` (S + 1 values > 0). Each tank's propellant needs no entry: its model places it
(reference.loads.tank_piece).

The checks (a one-line InputError naming the file, the key, what was expected and the
mismatch): every body's masses integrate to its mass_kg and centre of mass to 1e-12 (relative to
the mass and to the stations' span), with a pitch/yaw inertia about its centre no larger than the
body's I_yy, I_zz (the rest is its cross-section's own inertia); bodies, tanks on the body x axis
inside the stations; the whole vehicle's stations integrate to its lift-off mass and centre of mass
to 1e-12; each part's fractions sum to 1 to 1e-12 and its centroid equals its cp_m to 1e-9 of the
span; the two parts of a stage have distinct centres, and split every normal-force and pitching
moment entry of the vehicle's aero table so that the segments integrate back to it to 1e-9.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_launch.errors import InputError

__all__ = ["AeroPart", "Stations", "load_stations", "MASS_TOL", "AERO_TOL"]

#: Mass and centre-of-mass consistency of the stations (relative).
MASS_TOL = 1e-12
#: Normal force, pitching moment and centre-of-pressure consistency (relative).
AERO_TOL = 1e-9


@dataclass(frozen=True)
class AeroPart:
    """One normal-force part: fraction (S,) of its load per segment (sum 1), centroid cp_m [m],
    stages (1-based; () = every stage)."""

    name: str
    fraction: np.ndarray
    cp_m: float
    stages: tuple = ()
    x_m: np.ndarray | None = None  # the centroid of each segment's share [m] (None: the middles)


@dataclass(frozen=True)
class Stations:
    """The station model: x_m (S + 1,) [m]; body_mass_kg (B, S) [kg] per [[body]] (file order);
    axial_fraction (S,); parts (AeroPart, ...); M_allow_Nm, V_allow_N (S + 1,) or None."""

    x_m: np.ndarray
    body_mass_kg: np.ndarray
    axial_fraction: np.ndarray
    parts: tuple
    M_allow_Nm: np.ndarray | None = None
    V_allow_N: np.ndarray | None = None

    @property
    def mid(self) -> np.ndarray:
        """The segments' middles (S,) [m]."""
        return 0.5 * (self.x_m[:-1] + self.x_m[1:])

    @property
    def length(self) -> np.ndarray:
        """The segments' lengths (S,) [m]."""
        return np.diff(self.x_m)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _numbers(t, name: str, n: int | None, expected: str, default=None, low=None):
    """A list of finite numbers (n of them when n is given; each >= low when given)."""
    value = t.raw(name, expected, default) if default is not None else t.raw(name, expected)
    ok = isinstance(value, list) and (n is None or len(value) == n)
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if ok and low is not None:
        ok = all(v >= low for v in value)
    if not ok:
        shown = value if not isinstance(value, list) else f"a list of {len(value)} entries"
        raise t.error(name, expected, found=shown)
    return np.array(value, dtype=np.float64)


def _mismatch(t, key: str, expected: str, found: str) -> InputError:
    return t.error(key, expected, found=found)


def _tank_extent(tank):
    c, half = float(tank.center_B[0]), 0.5 * tank.length_m
    return c - half, c + half


def load_stations(t, bodies, tanks, thrusters, stages, aero, l_ref: float, mrp) -> Stations:
    """Host-only. Read and check ``[stations]`` (t: the vehicle file's _Table of it) against the
    vehicle's bodies, tanks, stages and aero table (module docstring). Returns :class:`Stations`;
    raises InputError naming the file, the key path, what was expected and the mismatch."""
    x = _numbers(t, "x_m", None, "a list of at least 2 station positions [m] along body x, increasing")
    if x.size < 2 or not np.all(np.diff(x) > 0.0):
        raise t.error("x_m", "at least 2 station positions [m] along body x, strictly increasing", found=x.tolist())
    S = x.size - 1
    span = float(x[-1] - x[0])
    mid = 0.5 * (x[:-1] + x[1:])
    seg = np.diff(x)
    # ---- bodies: mass, centre of mass, inertia
    bt = t.table("body_mass_kg")
    if bt is None:
        raise t.error("body_mass_kg", "a table [stations.body_mass_kg]: each [[body]]'s S masses", found="missing")
    rows = []
    for b in bodies:
        key = b.name
        m = _numbers(bt, key, S, f"{S} per-segment masses >= 0 [kg] of body {b.name!r} (one per segment)", low=0.0)
        total = math.fsum(m)
        if abs(total - b.mass_kg) > MASS_TOL * max(b.mass_kg, 1e-300):
            raise _mismatch(
                bt, key, f"masses summing to the body's mass_kg = {b.mass_kg!r} kg (to {MASS_TOL:g})",
                f"sum {total!r} kg (mismatch {total - b.mass_kg:+.6g} kg)",
            )  # fmt: skip
        if abs(b.com_B[1]) > 0.0 or abs(b.com_B[2]) > 0.0:
            raise _mismatch(
                bt, key, "a body on the body x axis (com_m y = z = 0) for the station model", b.com_B.tolist()
            )
        if b.mass_kg > 0.0:
            com = math.fsum(m * mid) / total
            if abs(com - b.com_B[0]) > MASS_TOL * span:
                raise _mismatch(
                    bt, key,
                    f"masses centred on the body's com_m x = {float(b.com_B[0])!r} m (to {MASS_TOL:g} of the span)",
                    f"centre {com!r} m (mismatch {com - b.com_B[0]:+.6g} m)",
                )  # fmt: skip
            L2 = math.fsum(m * ((mid - b.com_B[0]) ** 2 + seg * seg / 12.0))
            for k, ax in ((1, "I_yy"), (2, "I_zz")):
                if L2 > b.inertia_B[k, k] * (1.0 + 1e-9):
                    raise _mismatch(
                        bt, key, f"a distribution whose inertia about the body's centre does not exceed its {ax} "
                        f"= {float(b.inertia_B[k, k])!r} kg m^2 (spread the mass less)",
                        f"{L2!r} kg m^2",
                    )  # fmt: skip
        rows.append(m)
    names = {b.name for b in bodies}
    for k in bt.data:
        if k not in names:
            raise bt.error(k, f"the name of a [[body]] (one of {sorted(names)})", found="unknown body")
    bt.close()
    body_mass = np.array(rows).reshape(len(bodies), S)
    # ---- tanks and thrusters on the axis, inside the stations
    for tank in tanks:
        a, b_ = _tank_extent(tank)
        if abs(tank.center_B[1]) > 0.0 or abs(tank.center_B[2]) > 0.0 or a < x[0] or b_ > x[-1]:
            raise t.error(
                "x_m", f"stations covering tank {tank.name!r} on the body x axis ([{a!r}, {b_!r}] m, y = z = 0)",
                found=f"stations [{float(x[0])!r}, {float(x[-1])!r}] m, tank centre {tank.center_B.tolist()}",
            )  # fmt: skip
    for th in thrusters:
        if not x[0] <= th.position_B[0] <= x[-1]:
            raise t.error("x_m", f"stations covering thruster {th.name!r} at x = {float(th.position_B[0])!r} m",
                          found=f"[{float(x[0])!r}, {float(x[-1])!r}] m")  # fmt: skip
    _check_totals(t, x, body_mass, bodies, tanks)
    # ---- aerodynamics
    axial = _fraction(t, "axial_fraction", S, "the aerodynamic axial force")
    parts = []
    n_stages = len(stages)
    for i, pt in enumerate(t.tables("aero")):
        name = pt.string("name", "a non-empty name", default=f"aero[{i}]")
        frac = _fraction(pt, "fraction", S, f"part {name!r}'s normal force")
        xs = mid
        if "x_m" in pt.data:
            xs = _numbers(pt, "x_m", S, f"{S} centroids [m] of the part's share of each segment, inside it")
            if not np.all((xs >= x[:-1]) & (xs <= x[1:])):
                raise pt.error("x_m", f"{S} centroids [m], each inside its segment [x_s, x_s+1]", found=xs.tolist())
        centroid = math.fsum(frac * xs)
        cp = pt.raw("cp_m", "a number [m]", None)
        if cp is not None:
            if not isinstance(cp, (int, float)) or isinstance(cp, bool) or not math.isfinite(cp):
                raise pt.error("cp_m", "a number [m], the part's centre of pressure", found=cp)
            if abs(centroid - cp) > AERO_TOL * span:
                raise pt.error(
                    "cp_m", f"the centroid of the part's fraction (to {AERO_TOL:g} of the span)",
                    f"cp_m {cp!r} m, centroid {centroid!r} m (mismatch {cp - centroid:+.6g} m)",
                )  # fmt: skip
        st = pt.raw("stages", "a list of stage numbers", [])
        if not isinstance(st, list) or not all(isinstance(k, int) and 1 <= k <= n_stages for k in st):
            raise pt.error("stages", f"a list of stage numbers in 1..{n_stages}", found=st)
        pt.close()
        parts.append(
            AeroPart(
                name=name, fraction=_frozen(frac), cp_m=centroid, stages=tuple(int(k) for k in st), x_m=_frozen(xs)
            )
        )
    for k in range(1, n_stages + 1):
        use = [p for p in parts if not p.stages or k in p.stages]
        if len(use) != 2:
            raise t.error("aero", f"exactly two [[stations.aero]] parts acting in stage {k}",
                          found=f"{len(use)} ({[p.name for p in use]})")  # fmt: skip
        if abs(use[0].cp_m - use[1].cp_m) <= 1e-6 * span:
            raise t.error("aero", f"two parts with distinct centres of pressure in stage {k}",
                          found=f"{use[0].cp_m!r} and {use[1].cp_m!r} m")  # fmt: skip
        _check_aero(t, x, use, aero, l_ref, mrp, k)
    allow: dict[str, np.ndarray | None] = {}
    for key, unit in (("M_allow_Nm", "N m"), ("V_allow_N", "N")):
        allow[key] = None
        if key in t.data:
            v = _numbers(t, key, S + 1, f"{S + 1} allowables > 0 [{unit}], one per station")
            if not np.all(v > 0.0):
                raise t.error(key, f"{S + 1} allowables > 0 [{unit}]", found=v.tolist())
            allow[key] = _frozen(v)
    t.close()
    return Stations(
        x_m=_frozen(x), body_mass_kg=_frozen(body_mass), axial_fraction=_frozen(axial), parts=tuple(parts), **allow
    )


def _fraction(t, key: str, S: int, what: str) -> np.ndarray:
    f = _numbers(t, key, S, f"{S} fractions >= 0 of {what} per segment, summing to 1", low=0.0)
    total = math.fsum(f)
    if abs(total - 1.0) > MASS_TOL:
        raise t.error(key, f"{S} fractions of {what} summing to 1 (to {MASS_TOL:g})", found=f"sum {total!r}")
    return f


def _check_totals(t, x, body_mass, bodies, tanks) -> None:
    """The whole vehicle at lift-off: the stations' mass and centre against the mass model's."""
    from taichi_launch.reference import loads, mass

    lo, hi = x[:-1], x[1:]
    mid = 0.5 * (lo + hi)
    ms, ws = [body_mass.sum(axis=1)], [body_mass @ mid]
    m_bodies = [b.mass_kg for b in bodies]
    p_bodies = [b.com_B[0] for b in bodies]
    for tank in tanks:
        model = mass.TANK_MODELS.index(tank.model)
        piece, xp, *_ = loads.tank_piece(
            tank.mass0_kg, tank.center_B[0], tank.length_m, tank.radius_m, tank.density, model, lo, hi
        )
        ms.append(np.array([piece.sum()]))
        ws.append(np.array([float(np.sum(piece * xp))]))
        m_bodies.append(tank.mass0_kg)
        dx = 0.0
        if tank.model == "liquid":
            dx = 0.5 * (tank.mass0_kg / (tank.density * math.pi * tank.radius_m**2) - tank.length_m)
        p_bodies.append(tank.center_B[0] + dx)
    m_st = math.fsum(np.concatenate(ms))
    m_model = math.fsum(m_bodies)
    c_st = math.fsum(np.concatenate(ws)) / m_st
    c_model = math.fsum(np.array(m_bodies) * np.array(p_bodies)) / m_model
    span = float(x[-1] - x[0])
    if abs(m_st - m_model) > MASS_TOL * m_model:
        raise t.error("body_mass_kg", f"stations integrating to the lift-off mass {m_model!r} kg (to {MASS_TOL:g})",
                      found=f"{m_st!r} kg (mismatch {m_st - m_model:+.6g} kg)")  # fmt: skip
    if abs(c_st - c_model) > MASS_TOL * span:
        raise t.error("body_mass_kg", f"stations integrating to the lift-off centre of mass {c_model!r} m",
                      found=f"{c_st!r} m (mismatch {c_st - c_model:+.6g} m)")  # fmt: skip


def _check_aero(t, x, parts, aero, l_ref: float, mrp, stage: int) -> None:
    """Every normal-force (cy, cz) and pitching/yawing moment (cn, cm) entry of the sparse table,
    split by the stage's two parts (reference.loads.aero_split, unit q A) and integrated back from
    the segments, to AERO_TOL of the table's scale. Without a table: nothing to check."""
    from taichi_launch.reference import loads

    arrays = aero.arrays()
    value = np.asarray(arrays[4], dtype=np.float64)  # (6, M, A): cx, cy, cz, cl, cm, cn
    kind = np.asarray(arrays[0])
    X1, X2 = parts[0].cp_m, parts[1].cp_m
    F, M = [], []
    for c in (1, 2, 4, 5):
        if kind[c] < 0:
            continue
        v = value[c][np.isfinite(value[c])]
        z = np.zeros_like(v)
        if c in (1, 2):  # a force coefficient: F = -C (q A = 1)
            F.append(np.stack([z, -v if c == 1 else z, -v if c == 2 else z], axis=-1))
            M.append(np.zeros((v.size, 3)))
        else:  # a moment coefficient about the MRP: M = l_ref C
            F.append(np.zeros((v.size, 3)))
            M.append(np.stack([z, l_ref * v if c == 4 else z, l_ref * v if c == 5 else z], axis=-1))
    if not F:
        return
    F_mrp, M_mrp = np.concatenate(F), np.concatenate(M)
    r = np.broadcast_to(np.asarray(mrp, dtype=np.float64), F_mrp.shape)  # moments about the MRP: r_cm = MRP
    f1, f2 = loads.aero_split(F_mrp, M_mrp, r, X1, X2)
    seg = f1[:, None, :] * parts[0].fraction[None, :, None] + f2[:, None, :] * parts[1].fraction[None, :, None]
    F_back = seg.sum(axis=1)
    M_back = np.zeros_like(F_back)
    for p, f in zip(parts, (f1, f2)):  # each part's shares at their own centroids, about the MRP
        for j, xs in enumerate(p.x_m):
            M_back[:, 1] -= (xs - float(mrp[0])) * p.fraction[j] * f[:, 2]
            M_back[:, 2] += (xs - float(mrp[0])) * p.fraction[j] * f[:, 1]
    scale = max(
        float(np.max(np.abs(F_mrp[:, 1:]), initial=0.0)), float(np.max(np.abs(M_mrp[:, 1:]), initial=0.0)) / l_ref
    )
    errF = float(np.max(np.abs(F_back[:, 1:] - F_mrp[:, 1:]), initial=0.0))
    errM = float(np.max(np.abs(M_back[:, 1:] - M_mrp[:, 1:]), initial=0.0)) / l_ref
    if max(errF, errM) > AERO_TOL * max(scale, 1e-300):
        raise t.error(
            "aero", f"stage {stage}'s parts integrating to the aero table's normal force and pitching moment "
            f"(to {AERO_TOL:g})", found=f"mismatch {max(errF, errM) / scale:.3g} relative",
        )  # fmt: skip
