"""The launch rail (issue 26, reference.rail) against references written here.

* the constrained acceleration, turned into the rotating Earth frame (r_E'' = R^T a - 2 w x v -
  w x (w x r)), is along the rail with s'' = u . (R^T a_free - w x (w x r_E)): the motion of a
  bead on an Earth-fixed wire, derived independently of the function's inertial form;
* the exit fraction is the root of the step's cubic Hermite polynomial (scipy brentq);
* the whole simulation (numpy reference) of the sounding rocket on rails of 6 and 18 m (one
  rail length per member, the dispersible constant) without aerodynamics, on a non-rotating
  Earth with point-mass gravity, against the analytic rail exit of a rocket of constant thrust
  and mass flow on an inclined rail (Tsiolkovsky with gravity along the rail; brentq for the
  exit time); with aerodynamics and the atmosphere, against solve_ivp of the 1-D rail ODE with
  the drag coefficient of the aero tables at zero angle;
* a rocket too weak to climb the rail rests on its foot (no sinking, no impact) with the rail's
  attitude; a rail with a moving start is refused.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from conftest import DATA
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from taichi_launch import api
from taichi_launch.constants import G0, MU_E, OMEGA_E, R_EQ
from taichi_launch.core.setup import make_members
from taichi_launch.reference import atmosphere, frames, rail

VEH = DATA / "vehicles" / "sounding_rocket.toml"
T, ISP, M0, A_REF = 40000.0, 240.0, 570.0, np.pi * 0.18**2
ELEV = 84.0


def _cross_w(x, w=OMEGA_E):
    return np.cross(np.array([0.0, 0.0, w]), x)


def test_constrained_acceleration_is_a_bead_on_an_earth_fixed_wire(rng):
    n = 200
    theta = rng.uniform(0, 2 * np.pi, n)
    R_IE = frames.r_theta(theta)
    u_E = rng.normal(size=(n, 3))
    u_E /= np.linalg.norm(u_E, axis=1, keepdims=True)
    r_E = rng.normal(size=(n, 3)) * 6.4e6
    sd = rng.uniform(0, 50, n)
    r_I = np.einsum("nji,nj->ni", R_IE, r_E)
    u_I = np.einsum("nji,nj->ni", R_IE, u_E)
    v_I = sd[:, None] * u_I + _cross_w(r_I)
    a_free = rng.normal(size=(n, 3)) * 30
    a = rail.rail_acceleration(a_free, r_I, v_I, u_I, OMEGA_E)
    # in the rotating frame: r_E'' = R_IE a - 2 w x v_rel_E - w x (w x r_E)
    v_rel_E = sd[:, None] * u_E
    acc_E = np.einsum("nij,nj->ni", R_IE, a) - 2 * _cross_w(v_rel_E) - _cross_w(_cross_w(r_E))
    s_dd = np.einsum("ni,ni->n", u_E, np.einsum("nij,nj->ni", R_IE, a_free) - _cross_w(_cross_w(r_E)))
    np.testing.assert_allclose(acc_E, s_dd[:, None] * u_E, rtol=0, atol=1e-9)


def _run(lengths, duration=1.0, **kw):
    m = make_members(len(lengths), constants={"earth.rail_length": np.asarray(lengths, dtype=float)})
    setup = api.make_setup(
        VEH, None, members=m, duration=duration, elevation_deg=ELEV, turbulence="off", earth_rotation=False,
        j2=0.0, lat_deg=0.0, lon_deg=0.0, history_members=list(range(len(lengths))), decimation=1, **kw,
    )  # fmt: skip
    return api.run(setup, backend="numpy")


@pytest.fixture(scope="module")
def vacuum():
    """Rails of 6 and 18 m (one per member), no aerodynamics."""
    return _run([6.0, 18.0], aero=False)


def test_rail_exit_matches_the_analytic_rocket_on_an_inclined_rail(vacuum):
    mdot = T / (G0 * ISP)
    k = mdot / M0
    ve = G0 * ISP
    g_along = MU_E / R_EQ**2 * np.sin(np.radians(ELEV))  # gravity changes by 2 h / R ~ 6e-6 over the rail

    def v(t):
        return -ve * np.log(1 - k * t) - g_along * t

    def s(t):
        return ve / k * ((1 - k * t) * np.log(1 - k * t) + k * t) - g_along * t * t / 2

    s_ = vacuum.summary
    for j, L in enumerate((6.0, 18.0)):
        t_exit = brentq(lambda t, L=L: s(t) - L, 1e-6, 5.0, xtol=1e-14)
        # the masses integrated in RK4 and the exit located inside the step (issue 27): measured
        # 2.5e-8 to 2.2e-7 relative (1.4e-4 before, with the mass held over each step)
        assert s_.t_rail_exit[j] == pytest.approx(t_exit, rel=1e-6)
        assert s_.v_rail_exit[j] == pytest.approx(v(t_exit), rel=1e-6)
    assert s_.v_rail_exit[1] > s_.v_rail_exit[0] * np.sqrt(3) * 0.99  # v ~ sqrt(2 a L)


def test_on_the_rail_the_rocket_moves_along_it_without_rotating(vacuum):
    h = vacuum.history
    s_ = vacuum.summary
    for j in (0, 1):
        g = h[h.member == j]
        on = g.t.to_numpy() <= s_.t_rail_exit[j]
        r = g[["r_x", "r_y", "r_z"]].to_numpy()[on]
        d = r - r[0]
        u = d[-1] / np.linalg.norm(d[-1])
        np.testing.assert_allclose(np.linalg.norm(np.cross(d, u), axis=1), 0.0, atol=1e-6)  # on a line
        up = r[0] / np.linalg.norm(r[0])
        assert np.degrees(np.arcsin(u @ up)) == pytest.approx(ELEV, abs=1e-9)  # at the rail's elevation
        q = g[["q_w", "q_x", "q_y", "q_z"]].to_numpy()[on]
        np.testing.assert_allclose(q, q[:1].repeat(len(q), 0), atol=1e-12)  # non-rotating Earth: fixed attitude
        np.testing.assert_allclose(g[["w_x", "w_y", "w_z"]].to_numpy()[on], 0.0, atol=0)


def test_rail_exit_with_drag_matches_the_1d_rail_ode():
    res = _run([12.0], duration=0.8).summary
    body = pd.read_csv(DATA / "aero" / "sounding_rocket_body.csv", comment="#")
    fins = pd.read_csv(DATA / "aero" / "sounding_rocket_fins.csv", comment="#")
    prot = pd.read_csv(DATA / "aero" / "sounding_rocket_protuberances.csv", comment="#")
    tabs = [(t[t.alpha_tot_deg == 0].mach, t[t.alpha_tot_deg == 0].ca) for t in (body, fins)]
    tabs.append((prot.mach, prot.cd))
    atm = atmosphere.build_table()
    el = np.radians(ELEV)
    mdot = T / (G0 * ISP)

    def rhs(t, y):
        s, sd = y
        h = s * np.sin(el)  # the rail's height above the pad (spherical Earth, 18 m: curvature 3e-11)
        rho, a, _ = atmosphere.lookup(atm.rho, atm.a, np.array([h]), atm.dh, True, *atm.segments())
        cd = sum(np.interp(sd / a[0], m, c) for m, c in tabs)
        drag = 0.5 * rho[0] * sd * sd * A_REF * cd
        g = MU_E / (R_EQ + h) ** 2
        return [sd, (T - drag) / (M0 - mdot * t) - g * np.sin(el)]

    ev = lambda t, y: y[0] - 12.0  # noqa: E731
    ev.terminal = True
    sol = solve_ivp(rhs, (0, 5), [0.0, 0.0], events=ev, rtol=1e-12, atol=1e-12)
    t_exit, v_exit = sol.t_events[0][0], sol.y_events[0][0][1]
    assert res.t_rail_exit[0] == pytest.approx(t_exit, rel=1e-6)  # issue 27: events inside the step
    assert res.v_rail_exit[0] == pytest.approx(v_exit, rel=1e-6)


def test_a_rocket_too_weak_for_the_rail_rests_on_its_foot():
    m = make_members(1, thrust_scale=0.1, constants={"earth.rail_length": np.array([12.0])})
    setup = api.make_setup(
        VEH, None, members=m, duration=0.5, elevation_deg=ELEV, turbulence="off", hold_down=False,
        history_members=[0], decimation=1,
    )  # fmt: skip
    res = api.run(setup, backend="numpy")
    s = res.summary.iloc[0]
    assert s.status == "ok" and np.isnan(s.t_rail_exit)
    assert np.abs(res.history.altitude).max() < 1e-6  # at the foot: 4 kN < 5.6 kN x sin(84 deg)


def test_a_rail_needs_a_start_at_rest_on_the_pad():
    with pytest.raises(ValueError, match="starts at rest at the pad"):
        api.run(api.make_setup(VEH, None, n_members=1, duration=0.1, v0=(30.0, 0.0, 0.0), rail_length_m=10.0))
