"""Loader of sparse aerodynamic coefficient tables (thesis §5.3.4, Table 5.5).

File format (CSV, read with :func:`taichi_launch.inputs.csvtable.read_csv_table`)::

    mach, alpha_deg, beta_deg, alpha_tot_deg, cx, cy, cz, cl, cm, cn

All ten columns must be present (any order, ``#`` comment lines allowed). ``mach`` must
be a number >= 0 in every row. An empty cell or ``NaN`` in an angle or coefficient column
means "undefined"; ``inf`` or text is an error.

* The angle variable of a coefficient is the first non-empty angle column (in the order
  ``alpha_deg``, ``beta_deg``, ``alpha_tot_deg``) of the rows where that coefficient is
  defined. All rows that define the coefficient must agree, and each must have an angle.
* A coefficient's points are grouped by Mach level (exact equality of the ``mach`` value);
  levels are sorted, and the angle points within a level are sorted (rows may come in any
  order). A (mach, angle) point defined twice for one coefficient is an error.
* A coefficient undefined in every row is allowed: it evaluates to 0 (``angle_kind = -1``,
  ``AeroTable.defined`` False).
* Angle ranges: alpha in [-180, 180] deg, beta in [-90, 90] deg, alpha_tot in [0, 180] deg
  (the ranges of the angles of eq. 5.51–5.53).

Sign convention (design.md): ``F = -q A C`` (eq. 5.57), so ``C_x > 0`` is drag. The numbers
of Table 5.5 (negative ``C_x``) are a format example, not data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs.csvtable import CsvTable, read_csv_table

__all__ = [
    "COEFFICIENTS",
    "ANGLE_COLUMNS",
    "AeroTable",
    "load_aero_csv",
    "empty_aero_table",
    "VARIABLES",
    "AXIS_COLUMNS",
    "CONVENTIONS",
    "DAMPING",
    "NdTable",
    "load_aero_nd_csv",
]

COEFFICIENTS = ("cx", "cy", "cz", "cl", "cm", "cn")
ANGLE_COLUMNS = ("alpha_deg", "beta_deg", "alpha_tot_deg")
_ANGLE_RANGE_DEG = {"alpha_deg": (-180.0, 180.0), "beta_deg": (-90.0, 90.0), "alpha_tot_deg": (0.0, 180.0)}


@dataclass(frozen=True)
class AeroTable:
    """A loaded coefficient table as padded rectangular arrays (ready for Taichi fields).

    Axis 0 is the coefficient, in the order ``cx, cy, cz, cl, cm, cn``; M is the largest
    number of Mach levels of any coefficient, A the largest number of angle points of any
    level (both at least 1).

    angle_kind: (6,) int32, the angle variable: 0 alpha, 1 beta, 2 alpha_tot, -1 undefined.
    mach_tab: (6, M) float64, Mach levels, strictly increasing in ``[:n_mach[k]]``.
    n_mach: (6,) int32, number of Mach levels (0 for an undefined coefficient).
    angle_tab: (6, M, A) float64 [rad], angle points of each level, strictly increasing
        in ``[:n_angle[k, j]]``.
    value_tab: (6, M, A) float64, coefficient values at those points.
    n_angle: (6, M) int32, number of angle points of each level (0 in padding).
    mach_ref: (6,) int32 and angle_ref: (6, M) int32, which coefficients share a Mach grid
        and, level by level, an angle grid; angle_below: (6, M) int32, 1 where a level's angle
        grid is the level below's of the same coefficient (:func:`grid_references`; evaluators may reuse a
        bracket, with identical results).
    line_tab: (6, M, A) int64, the file line (1-based) each point came from (0 in padding).
    path: the file read.

    Padding (entries beyond ``n_mach`` / ``n_angle``) is NaN in the float arrays and 0 in
    the integer arrays; evaluators never read it.
    """

    angle_kind: np.ndarray
    mach_tab: np.ndarray
    n_mach: np.ndarray
    angle_tab: np.ndarray
    value_tab: np.ndarray
    n_angle: np.ndarray
    mach_ref: np.ndarray
    angle_ref: np.ndarray
    angle_below: np.ndarray
    line_tab: np.ndarray
    path: str

    @property
    def defined(self) -> np.ndarray:
        """(6,) bool: whether each coefficient has any data (undefined ones evaluate to 0)."""
        return self.angle_kind >= 0

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The nine table arguments of ``coefficients``, in its argument order."""
        return (
            self.angle_kind,
            self.mach_tab,
            self.n_mach,
            self.angle_tab,
            self.value_tab,
            self.n_angle,
            self.mach_ref,
            self.angle_ref,
            self.angle_below,
        )


def empty_aero_table() -> AeroTable:
    """Host-only. A table with every coefficient undefined (evaluates to 0): the legacy slot of a
    vehicle whose aerodynamics are all N-dimensional contributions (issue 13)."""
    nan1, z1 = np.full((6, 1), np.nan), np.zeros((6, 1), dtype=np.int32)
    return AeroTable(
        angle_kind=np.full(6, -1, dtype=np.int32),
        mach_tab=nan1,
        n_mach=np.zeros(6, dtype=np.int32),
        angle_tab=np.full((6, 1, 1), np.nan),
        value_tab=np.full((6, 1, 1), np.nan),
        n_angle=z1,
        mach_ref=np.arange(6, dtype=np.int32),
        angle_ref=np.tile(np.arange(6, dtype=np.int32)[:, None], (1, 1)),
        angle_below=z1,
        line_tab=np.zeros((6, 1, 1), dtype=np.int64),
        path="",
    )


def load_aero_csv(path: str | Path) -> AeroTable:
    """Host-only. Read and validate an aerodynamic coefficient table (§5.3.4, Table 5.5).

    Raises InputError naming the file, the line and the column for: a missing file or
    column, a non-number or infinite value, a missing or negative Mach number, an angle
    out of range, a row that defines a coefficient without any angle value, rows that
    give one coefficient different angle variables, and a (mach, angle) point defined
    twice for one coefficient.
    """
    t = read_csv_table(
        path, required=["mach", *ANGLE_COLUMNS, *COEFFICIENTS], allow_nan=[*ANGLE_COLUMNS, *COEFFICIENTS]
    )
    _check_ranges(t)
    angles = np.stack([t.columns[c] for c in ANGLE_COLUMNS], axis=1)  # (rows, 3) deg
    has_angle = ~np.isnan(angles)
    first = np.where(has_angle.any(axis=1), np.argmax(has_angle, axis=1), -1)
    per_coeff = [_coefficient_points(t, name, angles, first) for name in COEFFICIENTS]
    n_lev = max([1] + [len(levels) for _, levels in per_coeff])
    n_pts = max([1] + [len(p[0]) for _, levels in per_coeff for p in levels.values()])
    kind = np.full(6, -1, dtype=np.int32)
    mach_tab = np.full((6, n_lev), np.nan)
    n_mach = np.zeros(6, dtype=np.int32)
    angle_tab = np.full((6, n_lev, n_pts), np.nan)
    value_tab = np.full((6, n_lev, n_pts), np.nan)
    n_angle = np.zeros((6, n_lev), dtype=np.int32)
    line_tab = np.zeros((6, n_lev, n_pts), dtype=np.int64)
    for k, (angle_kind, levels) in enumerate(per_coeff):
        kind[k] = angle_kind
        n_mach[k] = len(levels)
        for j, m in enumerate(sorted(levels)):
            deg, val, lines = levels[m]
            mach_tab[k, j] = m
            n_angle[k, j] = len(deg)
            angle_tab[k, j, : len(deg)] = np.deg2rad(deg)
            value_tab[k, j, : len(deg)] = val
            line_tab[k, j, : len(deg)] = lines
    mach_ref, angle_ref, angle_below = grid_references(kind, mach_tab, n_mach, angle_tab, n_angle)
    return AeroTable(
        angle_kind=kind,
        mach_tab=mach_tab,
        n_mach=n_mach,
        angle_tab=angle_tab,
        value_tab=value_tab,
        n_angle=n_angle,
        mach_ref=mach_ref,
        angle_ref=angle_ref,
        angle_below=angle_below,
        line_tab=line_tab,
        path=t.path,
    )


def grid_references(angle_kind, mach_tab, n_mach, angle_tab, n_angle):
    """Host-only. Which coefficients share grids, so an evaluator can reuse a bracket.

    mach_ref (6,) int32: the first coefficient k' <= k with the same Mach grid (count and
    values). angle_ref (6, M) int32: on level j, the first k' <= k with the same Mach grid,
    the same angle variable and the same angle grid at that level (k itself if none; padding
    levels refer to themselves). Reusing k''s bracket for k is then exact. angle_below (6, M)
    int32: 1 where level j >= 1 of coefficient k has the angle grid (count and values) of its
    level j - 1, so the bracket of the lower of two bracketing levels serves the upper one too
    (the common table whose angle points are the same at every Mach number); 0 on level 0 and
    in padding.
    """
    n_coef, n_lev = np.shape(mach_tab)
    mach_ref = np.arange(n_coef, dtype=np.int32)
    angle_ref = np.tile(np.arange(n_coef, dtype=np.int32)[:, None], (1, n_lev))
    for k in range(n_coef):
        for r in range(k):
            if n_mach[r] == n_mach[k] and np.array_equal(mach_tab[r, : n_mach[k]], mach_tab[k, : n_mach[k]]):
                mach_ref[k] = r
                break
        for j in range(n_mach[k]):
            for r in range(k):
                n = n_angle[k, j]
                if (
                    mach_ref[r] == mach_ref[k]
                    and angle_kind[r] == angle_kind[k]
                    and n_angle[r, j] == n
                    and np.array_equal(angle_tab[r, j, :n], angle_tab[k, j, :n])
                ):
                    angle_ref[k, j] = r
                    break
    angle_below = np.zeros((n_coef, n_lev), dtype=np.int32)
    for k in range(n_coef):
        for j in range(1, n_mach[k]):
            n = n_angle[k, j]
            same = n_angle[k, j - 1] == n and np.array_equal(angle_tab[k, j, :n], angle_tab[k, j - 1, :n])
            angle_below[k, j] = int(same)
    return mach_ref, angle_ref, angle_below


def _check_ranges(t: CsvTable) -> None:
    """Mach >= 0 in every row; defined angles within the ranges of eq. 5.51–5.53."""
    limits = {"mach": (0.0, np.inf), **_ANGLE_RANGE_DEG}
    for col, (lo, hi) in limits.items():
        x = t.columns[col]
        bad = np.nonzero((x < lo) | (x > hi))[0]
        if bad.size:
            i = int(bad[0])
            unit = "" if col == "mach" else " degrees"
            raise InputError(
                f"'{col}' in [{lo}, {hi}]{unit}", file=t.path, row=int(t.lines[i]), column=col, found=float(x[i])
            )


def _coefficient_points(t: CsvTable, name: str, angles: np.ndarray, first: np.ndarray):
    """Angle kind (-1 if undefined) and {mach: (angles_deg, values, lines)} sorted by angle."""
    values = t.columns[name]
    rows = np.nonzero(~np.isnan(values))[0]
    if rows.size == 0:
        return -1, {}
    no_angle = rows[first[rows] < 0]
    if no_angle.size:
        raise InputError(
            f"an angle value ({', '.join(ANGLE_COLUMNS)}) in a row that defines '{name}'",
            file=t.path,
            row=int(t.lines[no_angle[0]]),
            column=name,
            found="no angle",
        )
    kind = int(first[rows[0]])
    other = rows[first[rows] != kind]
    if other.size:
        i = int(other[0])
        raise InputError(
            f"'{ANGLE_COLUMNS[kind]}' as the first non-empty angle column, as "
            f"in line {int(t.lines[rows[0]])} (all rows defining '{name}' must "
            f"use one angle variable)",
            file=t.path,
            row=int(t.lines[i]),
            column=ANGLE_COLUMNS[first[i]],
            found=float(angles[i, first[i]]),
        )
    mach = t.columns["mach"]
    levels = {}
    for m in np.unique(mach[rows]):
        sel = rows[mach[rows] == m]
        sel = sel[np.argsort(angles[sel, kind], kind="stable")]
        deg = angles[sel, kind]
        dup = np.nonzero(np.diff(deg) == 0)[0]
        if dup.size:
            a, b = int(sel[dup[0]]), int(sel[dup[0] + 1])
            raise InputError(
                f"one value of '{name}' per (mach, {ANGLE_COLUMNS[kind]}) point "
                f"(line {int(t.lines[a])} already defines mach={float(m)!r}, "
                f"{ANGLE_COLUMNS[kind]}={float(deg[dup[0]])!r})",
                file=t.path,
                row=int(t.lines[b]),
                column=ANGLE_COLUMNS[kind],
                found=float(deg[dup[0]]),
            )
        levels[float(m)] = (deg, values[sel], t.lines[sel])
    return kind, levels


# --------------------------------------------------------------------------- N-D tables (issue 13)
#: The flight variables an N-dimensional table may depend on, in the canonical axis order:
#: Mach [-], alpha, beta, alpha_tot, aerodynamic roll angle phi_a [rad] (eq. 5.51-5.53;
#: phi_a = atan2(v, w)), altitude [m] (geometric, of the environment).
VARIABLES = ("mach", "alpha", "beta", "alpha_tot", "phi_a", "altitude")
#: CSV column of each variable (angles in degrees in the file).
AXIS_COLUMNS = {
    "mach": "mach",
    "alpha_deg": "alpha",
    "beta_deg": "beta",
    "alpha_tot_deg": "alpha_tot",
    "phi_a_deg": "phi_a",
    "altitude_m": "altitude",
}
_AXIS_RANGE = {
    "mach": (0.0, np.inf),
    "alpha_deg": (-180.0, 180.0),
    "beta_deg": (-90.0, 90.0),
    "alpha_tot_deg": (0.0, 180.0),
    "phi_a_deg": (-180.0, 180.0),
    "altitude_m": (-np.inf, np.inf),
}
#: Coefficient columns of each coefficient convention, in slot order 0-5 (see docs/models/aero.md):
#: body axes (F = -q A [cx, cy, cz], M = q A l [cl, cm, cn]); wind axes (drag, side force and
#: lift along the wind axes, moments in body axes, as JSBSim's DRAG/SIDE/LIFT and ROLL/PITCH/YAW);
#: missile / aeroballistic axes (axial, side and normal force, roll, pitching and yawing moment in
#: the body axes rolled by phi_a about x, so the crossflow lies in their x-z plane).
CONVENTIONS = {
    "body": ("cx", "cy", "cz", "cl", "cm", "cn"),
    "wind": ("cd", "cy", "clift", "cl", "cm", "cn"),
    "missile": ("ca", "cy", "cn", "cl", "cm", "cyaw"),
}
#: Rate-damping columns (any convention), slots 6-8: C_lp, C_mq, C_nr, body axes, per
#: non-dimensional rate p l / (2 V), q l / (2 V), r l / (2 V).
DAMPING = ("clp", "cmq", "cnr")


@dataclass(frozen=True)
class NdTable:
    """A dense N-dimensional coefficient table (long-format CSV, one row per grid point).

    convention: a key of CONVENTIONS; variables: the table's axes, names of VARIABLES in the
    canonical order (D >= 1); grids: D float64 arrays, strictly increasing, SI (angles rad);
    coefficients: the coefficient columns given (names of the convention or DAMPING);
    slots: (S,) their slot numbers (0-5 the convention's, 6-8 DAMPING); values:
    (n_1, ..., n_D, S) float64; lines: (n_1, ..., n_D) int64, the file line of each grid point;
    path: the file read.
    """

    convention: str
    variables: tuple[str, ...]
    grids: tuple[np.ndarray, ...]
    coefficients: tuple[str, ...]
    slots: tuple[int, ...]
    values: np.ndarray
    lines: np.ndarray
    path: str

    def value(self, name: str) -> np.ndarray:
        """(n_1, ..., n_D) values of one coefficient column."""
        return self.values[..., self.coefficients.index(name)]


def load_aero_nd_csv(path: str | Path, convention: str = "body") -> NdTable:
    """Host-only. Read and validate an N-dimensional coefficient table (issue 13).

    Format: a header naming one or more axis columns (``mach``, ``alpha_deg``, ``beta_deg``,
    ``alpha_tot_deg``, ``phi_a_deg``, ``altitude_m``) and one or more coefficient columns of
    the ``convention`` (CONVENTIONS) or DAMPING; one row per grid point; the rows must be
    exactly the Cartesian product of each axis column's distinct values (any row order), every
    cell a finite number. Raises InputError naming the file, the line and the column for: an
    unknown or missing column, a non-number, an empty, NaN or infinite cell, an axis value out
    of range, a grid point given twice; and the file and the first absent point for a grid
    with a point missing.
    """
    if convention not in CONVENTIONS:
        raise InputError(f"a coefficient convention, one of {sorted(CONVENTIONS)}", file=path, found=convention)
    coef_cols = (*CONVENTIONS[convention], *DAMPING)
    t = read_csv_table(path, required=[], optional=[*AXIS_COLUMNS, *coef_cols])
    header = list(t.columns)
    axis_cols = [c for c in AXIS_COLUMNS if c in t.columns]
    coefs = [c for c in coef_cols if c in t.columns]
    if not axis_cols:
        raise InputError(
            f"at least one axis column of {list(AXIS_COLUMNS)}", file=t.path, column="(header)", found=header
        )
    if not coefs:
        raise InputError(
            f"at least one coefficient column of the {convention!r} convention, {list(coef_cols)}",
            file=t.path,
            column="(header)",
            found=header,
        )
    for col in axis_cols:
        lo, hi = _AXIS_RANGE[col]
        x = t.columns[col]
        bad = np.nonzero((x < lo) | (x > hi))[0]
        if bad.size:
            i = int(bad[0])
            unit = {"mach": "", "altitude_m": " m"}.get(col, " degrees")
            raise InputError(
                f"'{col}' in [{lo}, {hi}]{unit}", file=t.path, row=int(t.lines[i]), column=col, found=float(x[i])
            )
    grids_file, index = [], []
    for col in axis_cols:
        g, inv = np.unique(t.columns[col], return_inverse=True)
        grids_file.append(g)
        index.append(inv.reshape(-1))
    shape = tuple(g.size for g in grids_file)
    flat = np.ravel_multi_index(tuple(index), shape)
    lines = np.zeros(shape, dtype=np.int64).reshape(-1)
    for r, k in enumerate(flat):
        if lines[k]:
            point = ", ".join(f"{c}={float(t.columns[c][r])!r}" for c in axis_cols)
            raise InputError(
                f"each grid point once (line {int(lines[k])} already gives {point})",
                file=t.path,
                row=int(t.lines[r]),
                column=axis_cols[0],
                found=point,
            )
        lines[k] = t.lines[r]
    missing = np.nonzero(lines == 0)[0]
    if missing.size:
        idx = np.unravel_index(int(missing[0]), shape)
        point = ", ".join(f"{c}={float(g[j])!r}" for c, g, j in zip(axis_cols, grids_file, idx))
        raise InputError(
            f"a full grid: every combination of the axis values ({' x '.join(map(str, shape))} = "
            f"{int(np.prod(shape))} rows), found {len(t)} rows; absent: {point}",
            file=t.path,
            found=point,
        )
    values = np.empty((int(np.prod(shape)), len(coefs)))
    for j, c in enumerate(coefs):
        values[flat, j] = t.columns[c]
    values = values.reshape(shape + (len(coefs),))
    lines = lines.reshape(shape)
    order = sorted(range(len(axis_cols)), key=lambda d: list(AXIS_COLUMNS).index(axis_cols[d]))
    variables = tuple(AXIS_COLUMNS[axis_cols[d]] for d in order)
    grids = tuple(
        np.deg2rad(grids_file[d]) if axis_cols[d].endswith("_deg") else grids_file[d].astype(np.float64) for d in order
    )
    values = np.ascontiguousarray(np.transpose(values, (*order, len(order))))
    lines = np.ascontiguousarray(np.transpose(lines, order))
    for a in (values, lines, *grids):
        a.flags.writeable = False
    return NdTable(
        convention=convention,
        variables=variables,
        grids=grids,
        coefficients=tuple(coefs),
        slots=tuple(coef_cols.index(c) for c in coefs),
        values=values,
        lines=lines,
        path=t.path,
    )
