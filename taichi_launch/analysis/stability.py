"""Host-only static stability of a vehicle (issue 26 item 3): centre of pressure from the aero
data, centre of mass from the mass model, static margin along recorded flights.

* **Centre of pressure** x_cp(M) [m, body x]: the point on the body axis where the normal force
  of the whole aero model acts at a small angle of attack alpha (default 0.5 deg, beta 0, no
  body rates, at the Mach number M): the model is evaluated as in the simulation (the sparse
  table's configuration of stage 1 and every N-dimensional contribution, nominal scales) with
  its moments taken about a point x_ref on the axis, and x_cp = x_ref - M_y / F_z. For additive
  contributions k with normal-force slopes C_N_alpha,k and moments about their own reference
  points this is the C_N_alpha-weighted mean sum_k C_N_alpha,k x_cp,k / sum_k C_N_alpha,k, with
  x_cp,k = x_mrp,k - l_ref C_m_alpha,k / C_N_alpha,k (missile convention, C_m positive nose up:
  a table whose moment about its MRP is 0, like the fins' at their own centre of pressure, acts
  at its MRP) - at small alpha, where C_N and C_m are linear in alpha (the tables are linear
  between their rows: 0.5 deg between the 0 and 1 deg rows gives the slopes of those rows).
  A wind-axis drag contribution adds its small body-z component D sin(alpha) at its reference
  point.
* **Centre of mass** x_cm [m]: the mass model of the simulation (reference.simulation.
  mass_properties: the bodies and the tanks' propellant by their models) at the propellant mass
  of each recorded sample: the history's total mass minus the nominal bodies' mass, shared
  among the tanks in proportion to their loads at lift-off (exact for one tank; undispersed
  body masses assumed).
* **Static margin** (x_cm - x_cp) / l_ref [-]: in reference lengths (calibres where l_ref is
  the body diameter, as for the sounding rocket); positive: statically stable.

Not for a staged vehicle (bodies leave, tanks empty at separations): :func:`static_margin_history`
raises ValueError.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from taichi_launch.core import system as S

__all__ = ["centre_of_pressure", "centre_of_mass", "static_margin_history", "SMALL_ALPHA"]

#: The angle of attack [rad] of the centre-of-pressure evaluation.
SMALL_ALPHA = np.radians(0.5)


def centre_of_pressure(sys: S.System, mach, alpha: float = SMALL_ALPHA, h=0.0) -> np.ndarray:
    """Host-only. The centre of pressure x_cp (M,) [m, body x] of the System's aero model at the
    Mach numbers ``mach`` (M,), angle of attack ``alpha`` [rad] (beta 0, no rates), altitude h
    [m] (for tables with an altitude axis): x_ref - M_y / F_z with the loads about x_ref = 0."""
    from taichi_launch.core.setup import make_members
    from taichi_launch.reference import aero
    from taichi_launch.reference import simulation as rsim

    mach = np.atleast_1d(np.asarray(mach, dtype=np.float64))
    n = mach.size
    a, rho = 300.0, 1.0  # the coefficients depend on Mach only: any speed of sound and density
    v = mach * a
    v_rel = np.stack([v * np.cos(alpha), np.zeros(n), v * np.sin(alpha)], axis=1)
    r_ref = np.zeros((n, 3))
    members = make_members(n)
    F, M = np.zeros((n, 3)), np.zeros((n, 3))
    ae = sys.aero
    stage = np.ones(n, dtype=np.int64)
    if ae.on and ae.legacy:
        V, al, be, at = aero.aero_angles(v_rel)
        q = 0.5 * rho * V * V
        C, _, a_ref, l_ref, mrp = rsim.stage_coefficients(sys, members, stage, V / a, al, be, at)
        F1, M1 = aero.aero_loads(C, q, a_ref, l_ref[:, None], mrp, r_ref)
        F, M = F + F1, M + M1
    if ae.nd:
        spec, consts = S.aero_model(sys)
        F2, M2, _ = aero.model_loads(
            spec, ae.axes_tab, ae.model.values, consts, v_rel, np.zeros((n, 3)), np.full(n, a), np.full(n, rho),
            np.broadcast_to(np.asarray(h, dtype=np.float64), (n,)), r_ref, np.ones(n), np.ones(n), stage,
        )  # fmt: skip
        F, M = F + F2, M + M2
    return -M[:, 1] / F[:, 2]


def centre_of_mass(sys: S.System, mass) -> np.ndarray:
    """Host-only. The centre of mass x (K,) [m, body x] of the System's vehicle at total masses
    ``mass`` (K,) [kg] (history samples): propellant = mass - the nominal bodies' mass, shared
    among the tanks in proportion to their lift-off loads (reference.simulation.mass_properties)."""
    from taichi_launch.core.setup import make_members
    from taichi_launch.reference import simulation as rsim

    veh = sys.vehicle
    mass = np.atleast_1d(np.asarray(mass, dtype=np.float64))
    m0 = veh.tank_m0
    prop = np.maximum(mass - veh.body_m.sum(), 0.0)  # rounding of a sum of the same terms: never below 0 by more
    share = m0 / m0.sum() if m0.sum() > 0 else np.zeros_like(m0)
    m_tank = prop[:, None] * share[None, :]
    return rsim.mass_properties(sys, make_members(mass.size), m_tank)[1][:, 0]


def static_margin_history(sys: S.System, history: pd.DataFrame) -> pd.DataFrame:
    """Host-only. The static margin along recorded flights: for every history row (columns
    member, t [s], mach [-], mass [kg], q_dyn [Pa]) a row of member, t, mach, q_dyn, x_cm, x_cp
    [m] and static_margin [-] ((x_cm - x_cp) / l_ref, the aero model's reference length). Rows
    with a missing Mach number or mass (after a member stopped) are left out. Raises ValueError
    for a staged vehicle."""
    if sys.vehicle.staged:
        raise ValueError("the static margin is computed for a vehicle of one stage without jettison")
    h = history[["member", "t", "mach", "mass", "q_dyn"]].dropna()
    x_cm = centre_of_mass(sys, h["mass"].to_numpy())
    x_cp = centre_of_pressure(sys, h["mach"].to_numpy())
    out = h.reset_index(drop=True).copy()
    out["x_cm"], out["x_cp"] = x_cm, x_cp
    out["static_margin"] = (x_cm - x_cp) / sys.aero.l_ref
    return out
