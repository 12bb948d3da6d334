"""Issue 26 item 3: the products of an unguided flight - apogee, ground impact, rail exit, static
margin - against references written here, kernel = numpy for the new accumulators and the rail,
and the report's flight section.

* **Apogee and impact vs a point mass** (solve_ivp, rtol 1e-11): the sounding rocket's thrust
  (40 kN, Isp 240 s, 320 kg of propellant) along the rail, then along the velocity; drag
  0.5 rho V^2 A C_A0(M) with C_A0 the sum of the three contributions' zero-angle axial / drag
  coefficients read from the CSV files; the project's US76 table; point-mass gravity on a
  non-rotating Earth, calm air. The 6-DOF run flies that attitude-free limit with a variant of the
  vehicle made here: every mass at x = 3.4 m (no centre-of-mass travel, static margin >= 2.3
  calibres) with pitch/yaw inertias of a few kg m^2 (the real ones ~1400 kg m^2), the fins'
  normal force x 5 and no rate damping (no cmq/cnr, fins at the centre-of-mass flow): the body
  then turns into the air-relative velocity within a fraction of a second wherever q_dyn > ~1 Pa,
  and the damping-driven lag alpha ~ (fin arm) gamma' / V, which tilts the thrust above the
  velocity just after the rail (~0.07 deg there: 1 % in apogee, 5 % in range for the real
  vehicle), is gone. dt = 1/240 s (the model holds the mass over a step and burns the last
  step's thrust whole: both first order in dt). Measured: apogee 1.4e-4, impact range 1.2e-3.
* **Kernel = numpy** (1e-9) on a small rail case: rails of 8-16 m per member, milspec
  turbulence, the moderate wind, three members that burn out on the rail or just after it and
  fall back to the ground within 20 s.
* **Static margin** at Mach 0.5 and 2.0 from the CSV rows (0 and 1 deg), by hand.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from conftest import DATA
from scipy.integrate import solve_ivp

from taichi_launch import api
from taichi_launch.analysis import report, stability
from taichi_launch.analysis import statistics as st
from taichi_launch.constants import G0, MU_E, R_EQ
from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.core.setup import make_members
from taichi_launch.reference import atmosphere

VEH = DATA / "vehicles" / "sounding_rocket.toml"
T, ISP, M_PROP, M_DRY, A_REF = 40000.0, 240.0, 320.0, 250.0, np.pi * 0.18**2
ELEV, RAIL = 80.0, 12.0


def _csv(name):
    return pd.read_csv(DATA / "aero" / f"sounding_rocket_{name}.csv", comment="#")


# --------------------------------------------------------------------------- static margin
def test_static_margin_equals_a_hand_computation_from_the_tables():
    sys = S.build_system(api.make_setup(VEH, None, n_members=1))
    body, fins, prot = _csv("body"), _csv("fins"), _csv("protuberances")
    al = np.radians(0.5)
    want = []
    for mach in (0.5, 2.0):
        b = body[(body.mach == mach) & (body.alpha_tot_deg == 1)].iloc[0]
        f = fins[(fins.mach == mach) & (fins.alpha_tot_deg == 1)].iloc[0]
        cd = prot[prot.mach == mach].cd.iloc[0]
        # at 0.5 deg, halfway between the 0 and 1 deg rows (C_N = C_m = 0 at 0 deg); the body's
        # moment is about the nose tip (x = 6 m): its normal force acts at 6 + l_ref C_m / C_N;
        # the fins' at their reference point 0.291667 m; the protuberances' drag along the
        # wind has a normal component C_D sin(alpha) at x = 3 m
        cn = (b.cn / 2, f.cn / 2, cd * np.sin(al))
        x = (6.0 + 0.36 * b.cm / b.cn, 0.291667, 3.0)
        want.append(sum(c * xx for c, xx in zip(cn, x)) / sum(cn))
    got = stability.centre_of_pressure(sys, [0.5, 2.0])
    np.testing.assert_allclose(got, want, rtol=1e-9)
    x_cm0 = (90 * 1.75 + 16 * 0.25 + 34 * 3.9 + 110 * 4.9 + 320 * 1.8) / 570.0  # lift-off
    x_cm1 = (90 * 1.75 + 16 * 0.25 + 34 * 3.9 + 110 * 4.9) / 250.0  # burnt out
    np.testing.assert_allclose(stability.centre_of_mass(sys, [570.0, 250.0]), [x_cm0, x_cm1], rtol=1e-12)
    hist = pd.DataFrame({"member": [0, 0], "t": [0.0, 19.0], "mach": [0.5, 2.0], "mass": [570.0, 250.0], "q_dyn": 1.0})
    sm = stability.static_margin_history(sys, hist)
    np.testing.assert_allclose(sm.static_margin, [(x_cm0 - want[0]) / 0.36, (x_cm1 - want[1]) / 0.36], rtol=1e-9)
    assert 2.0 < sm.static_margin[0] < 3.5  # data/README.md: 2.8 calibres at lift-off


def test_the_sounding_rocket_is_unguided_and_the_reference_launcher_is_not():
    assert S.flight_kind(S.build_system(api.make_setup(VEH, None, n_members=1))) == "unguided"
    assert S.flight_kind(S.build_system(api.make_setup(n_members=1))) == "ascent"


def test_simulate_flies_an_unguided_vehicle_past_burnout_and_a_guided_one_to_burnout(tmp_path, capsys):
    """simulate's defaults by the kind of flight: the sounding rocket (guidance off) past burnout
    for UNGUIDED_DURATION_S (to its ground impact, where it stops: the parity test below flies
    that), the reference launcher with the schema's (stopped at burnout, 120 s), --guidance off
    making it unguided; a flag given wins; the command says what it chose in one line."""
    from taichi_launch import cli
    from taichi_launch.cli.simulate import UNGUIDED_DURATION_S, unguided_defaults
    from taichi_launch.core import options

    kw, note = unguided_defaults(VEH, {})
    assert kw == {"stop_at_burnout": False, "duration": UNGUIDED_DURATION_S} and "ground impact" in note
    assert options.default("stop_at_burnout") is True and options.default("duration") < UNGUIDED_DURATION_S
    assert unguided_defaults(VEH, {"duration": 5.0})[0] == {"duration": 5.0, "stop_at_burnout": False}
    assert unguided_defaults(VEH, {"stop_at_burnout": True}) == ({"stop_at_burnout": True}, "")
    assert unguided_defaults(VEH, {"stop_at_burnout": False, "duration": 5.0})[1] == ""
    assert (
        "without a launch rail (--rail M" in note and "rail" not in unguided_defaults(VEH, {"rail_length_m": 12.0})[1]
    )
    assert unguided_defaults(api.DEFAULT_VEHICLE, {}) == ({}, "")
    assert unguided_defaults(api.DEFAULT_VEHICLE, {"guidance": "off"})[0]["stop_at_burnout"] is False
    assert cli.main(["simulate", str(VEH), "--duration", "0.5", "--out", str(tmp_path / "s")]) == 0
    got = capsys.readouterr()
    assert "an unguided vehicle (guidance off): flown past burnout (--stop-at-burnout true to change)" in got.err
    assert "member 0: no apogee: still climbing at the end (" in got.out  # its products: not reached
    assert cli.main(["simulate", str(VEH), "--wind", str(tmp_path / "none.csv"), "--out", str(tmp_path / "b")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1  # a bad input: its one error line, no note
    assert cli.main(["simulate", "--duration", "0.5", "--out", str(tmp_path / "g")]) == 0
    got = capsys.readouterr()  # the reference launcher: guided, no unguided products, nothing chosen
    assert "unguided" not in got.err and "apogee" not in got.out


def test_simulate_flight_lines_say_the_apogee_and_impact_of_each_member():
    from taichi_launch.cli.simulate import flight_lines

    s = pd.DataFrame(
        {
            "member": [0, 1, 2, 3],
            "t_rail_exit": [0.63, 0.64, np.nan, np.nan],
            "v_rail_exit": [38.2, 37.9, np.nan, np.nan],
            "altitude_apogee": [102_200.0, 5_000.0, 80_000.0, 90_000.0],
            "t_apogee": [155.8, 30.0, 140.0, 150.0],
            "v_down_end": [803.0, -20.0, 300.0, np.nan],  # 2: descending, not landed; 3: unknown
            "t_impact": [305.7, np.nan, np.nan, np.nan],
            "range_impact": [54_300.0, np.nan, np.nan, np.nan],
            "downrange_impact": [-18_600.0, np.nan, np.nan, np.nan],
            "crossrange_impact": [-50_900.0, np.nan, np.nan, np.nan],
        }
    )
    assert flight_lines(s) == [
        "member 0: rail exit at 0.63 s, 38.2 m/s; apogee 102.2 km at 155.8 s; impact at 305.7 s, 54.3 km from the "
        "pad (downrange -18.6 km, crossrange -50.9 km)",
        "member 1: rail exit at 0.64 s, 37.9 m/s; no apogee: still climbing at the end (5 km at 30.0 s)",
        "member 2: apogee 80 km at 140.0 s",
        "member 3: highest 90 km at 150.0 s (no apogee known: no vertical speed at the end)",
    ]


def test_dispersion_ellipse_from_the_sample_covariance(rng):
    C = np.array([[4.0, 1.5], [1.5, 1.0]])
    p = rng.multivariate_normal([3.0, -2.0], C, 20000)
    for k in (1.0, 2.0, 3.0):
        e = st.dispersion_ellipse(p[:, 0], p[:, 1], k)
        w, V = np.linalg.eigh(np.cov(p.T))
        assert e["a"] == pytest.approx(k * np.sqrt(w[1]), rel=1e-12)
        assert e["b"] == pytest.approx(k * np.sqrt(w[0]), rel=1e-12)
        assert e["inside"] == pytest.approx(1 - np.exp(-k * k / 2), abs=0.01)  # normal points
        az = np.degrees(np.arctan2(V[0, 1], V[1, 1])) % 180.0
        assert e["azimuth_deg"] == pytest.approx(az, abs=1e-9)
        d = np.stack([e["x"], e["y"]], 1) - e["centre"]  # the curve is the k-sigma contour
        np.testing.assert_allclose(np.einsum("ni,ij,nj->n", d, np.linalg.inv(e["cov"]), d), k * k, rtol=1e-9)


# --------------------------------------------------------------------------- kernel = numpy
pytestmark_slow = pytest.mark.slow


def _parity_setup(isp_scale=(1.0, 0.05, 0.05, 0.05), duration=21.0):
    n = 4
    g = np.random.default_rng(26)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        k_sigma=g.uniform(0.7, 1.3, n),
        isp_scale=np.array(isp_scale),  # 0.05: burns out in ~0.9 s and falls back
        constants={"earth.rail_length": np.array([12.0, 8.0, 16.0, 12.0])},
    )
    return api.make_setup(
        VEH, DATA / "wind" / "moderate_ned.csv", members=members, duration=duration, elevation_deg=84.0,
        turbulence="milspec", stop_at_burnout=False, history_members=[0, 1, 2, 3], decimation=3,
    )  # fmt: skip


@pytest.fixture(scope="module")
def parity(ti_cpu):
    setup = _parity_setup()
    return setup, api.run(setup, backend="numpy"), api.run(setup, backend="taichi")


NEW_COLUMNS = tuple(F.FLIGHT_UNITS)


@pytest.mark.slow
def test_the_kernel_stops_its_windows_once_every_member_has_landed(parity):
    """Every member falls back (isp_scale 0.05: impact at about 19.5 s) in a 60 s run: the kernel's
    host loop ends after the window in which the last one landed, as the numpy twin's loop
    does, with the same results (summary and history, NaN after the end in both)."""
    from test_parity_simulation import assert_runs_agree

    from taichi_launch.kernels.backend import Session

    setup = _parity_setup(isp_scale=(0.05,) * 4, duration=60.0)  # the parity fixture's kernel
    calls: list[tuple[int, int]] = []
    ker = api.run(
        setup, backend="taichi", session=Session("cpu", window_samples=20), progress=lambda d, n: calls.append((d, n))
    )
    ref = api.run(setup, backend="numpy")
    assert (ref.summary["status"] == "impact").all() and ref.summary["t_end"].max() < 25.0
    assert_runs_agree(ref, ker)
    done, total = calls[-1]
    landed = int(np.ceil(ref.summary["t_end"].max() / setup.dt))
    assert landed <= done <= landed + 20 * 3 and done < total / 2, (done, total, landed)  # 60-step windows


@pytest.mark.slow
def test_kernel_equals_numpy_for_the_rail_apogee_and_impact(parity):
    _, ref, ker = parity
    a, b = ref.summary, ker.summary
    assert list(a.status) == list(b.status) == ["ok", "impact", "impact", "impact"]
    assert a.t_rail_exit.notna().all()
    for col in (*NEW_COLUMNS, "altitude_end", "t_end", "speed_rel_end", "alpha_max", "q_dyn_max"):
        x, y = a[col].to_numpy(float), b[col].to_numpy(float)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=col)
        ok = ~np.isnan(x)
        scale = np.abs(x[ok]).max() if ok.any() else 1.0
        np.testing.assert_allclose(y[ok], x[ok], rtol=1e-9, atol=1e-9 * scale, err_msg=col)
    for col in ("r_x", "v_x", "q_w", "w_y", "altitude", "alpha"):
        x, y = ref.history[col].to_numpy(float), ker.history[col].to_numpy(float)
        np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9 * np.nanmax(np.abs(x)), err_msg=col)


@pytest.mark.slow
def test_the_report_shows_the_flight_products(parity, tmp_path):
    setup, _, ker = parity
    sys = S.build_system(setup)
    info = {
        "name": "rail", "kind": "montecarlo", "flight_kind": S.flight_kind(sys),
        "static_margin": stability.static_margin_history(sys, ker.history),
    }  # fmt: skip
    html, md = report.build_report(ker.summary, ker.history, info, tmp_path)
    text = md.read_text()
    assert "Flight: rail exit, apogee, impact" in text and "Impact dispersion" in text
    assert "Statistics use the members with status in ok, burnout, impact: 4" in text
    for name in ("impact_dispersion.png", "static_margin.png"):
        assert (tmp_path / "figures" / name).stat().st_size > 10_000
    flight = pd.read_csv(tmp_path / "tables" / "flight_statistics.csv").set_index("quantity")
    s = ker.summary
    assert flight.loc["apogee altitude [km]", "mean"] == pytest.approx(s.altitude_apogee.mean() / 1e3, rel=1e-12)
    assert flight.loc["impact range [km]", "n"] == 3
    ell = pd.read_csv(tmp_path / "tables" / "impact_ellipses.csv")
    hit = s[s.status == "impact"]
    e = st.dispersion_ellipse(hit.east_impact / 1e3, hit.north_impact / 1e3, 2.0)
    assert ell.loc[1, "semi-major [km]"] == pytest.approx(e["a"], rel=1e-12)
    assert "min static margin" in text


# --------------------------------------------------------------------------- apogee and impact
def _attitude_free_vehicle(dest):
    """The sounding rocket with its masses at x = 3.4 m, small pitch/yaw inertia, fins x 5 in
    normal force, no rate damping (see the module docstring)."""
    src = VEH.read_text().replace('table = "../aero/', f'table = "{(DATA / "aero").as_posix()}/')
    src = re.sub(r"com_m = \[[^\]]*\]", "com_m = [3.4, 0.0, 0.0]", src)
    src = re.sub(r"center_m = \[[^\]]*\]", "center_m = [3.4, 0.0, 0.0]", src)
    src = re.sub(r"inertia_kgm2 = \[([^,]*),[^\]]*\]", r"inertia_kgm2 = [\1, 5.0, 5.0]", src)
    src = src.replace("length_m = 3.2", "length_m = 0.3")
    assert "local_flow = true" in src and "band_scale = { ca" in src
    src = src.replace("local_flow = true", "coefficient_scale = { cn = 5.0 }")
    src = src.replace("band_scale = { ca", "coefficient_scale = { cmq = 0.0, cnr = 0.0 }\nband_scale = { ca", 1)
    dest.write_text(src)
    return dest


def _point_mass():
    """Apogee (altitude, time, range) and impact (time, range) of the point mass (module docstring)."""
    tabs = [(t[t.alpha_tot_deg == 0].mach, t[t.alpha_tot_deg == 0].ca) for t in (_csv("body"), _csv("fins"))]
    prot = _csv("protuberances")
    tabs.append((prot.mach, prot.cd))
    atm = atmosphere.build_table()
    el = np.radians(ELEV)
    r0 = np.array([R_EQ, 0.0, 0.0])  # the pad on the equator: up = x, north = z
    u = np.array([np.sin(el), 0.0, np.cos(el)])
    mdot = T / (G0 * ISP)
    t_bo = M_PROP / mdot

    def rhs(t, y, on_rail):
        r, v, m = y[:3], y[3:6], y[6]
        rho, a, _ = atmosphere.lookup(
            atm.rho, atm.a, np.array([np.linalg.norm(r) - R_EQ]), atm.dh, True, *atm.segments()
        )
        V = np.linalg.norm(v)
        d = u if on_rail or V == 0.0 else v / V
        thrust = T if t < t_bo else 0.0
        cd = sum(np.interp(V / a[0], mm, c) for mm, c in tabs)
        acc = (thrust - 0.5 * rho[0] * V * V * A_REF * cd) / m * d - MU_E * r / np.linalg.norm(r) ** 3
        if on_rail:
            acc = u * (u @ acc)
        return np.concatenate([v, acc, [-mdot if t < t_bo else 0.0]])

    def exit_(t, y, on_rail):
        return (y[:3] - r0) @ u - RAIL

    def apogee(t, y, on_rail):
        return y[:3] @ y[3:6]

    def ground(t, y, on_rail):
        return np.linalg.norm(y[:3]) - R_EQ

    exit_.terminal, apogee.direction, ground.terminal, ground.direction = True, -1, True, -1
    kw = dict(rtol=1e-11, atol=1e-9)
    s1 = solve_ivp(rhs, (0, 5), np.concatenate([r0, np.zeros(3), [M_PROP + M_DRY]]), args=(True,), events=exit_, **kw)
    s2 = solve_ivp(rhs, (s1.t[-1], t_bo), s1.y[:, -1], args=(False,), max_step=0.5, **kw)
    s3 = solve_ivp(rhs, (t_bo, 2000), s2.y[:, -1], args=(False,), events=[apogee, ground], max_step=1.0, **kw)
    ya, yg = s3.y_events[0][0], s3.y_events[1][0]

    def rng_(p):
        return R_EQ * np.arctan2(np.linalg.norm(np.cross(r0, p)), r0 @ p)

    return {
        "altitude_apogee": np.linalg.norm(ya[:3]) - R_EQ,
        "t_apogee": s3.t_events[0][0],
        "range_apogee": rng_(ya[:3]),
        "t_impact": s3.t_events[1][0],
        "range_impact": rng_(yg[:3]),
    }


@pytest.mark.slow
def test_apogee_and_impact_match_a_point_mass_in_the_attitude_free_limit(ti_cpu, tmp_path):
    members = make_members(1, k_n=0.0, k_e=0.0, k_d=0.0)  # the wind file's profile times 0: calm air
    setup = api.make_setup(
        _attitude_free_vehicle(tmp_path / "v.toml"), DATA / "wind" / "moderate_ned.csv", members=members,
        duration=600.0, dt=1.0 / 240.0, elevation_deg=ELEV, lat_deg=0.0, lon_deg=0.0, turbulence="off",
        earth_rotation=False, j2=0.0, hold_down=False, stop_at_burnout=False, rail_length_m=RAIL,
        history_members=[], decimation=240,
    )  # fmt: skip
    s = api.run(setup, backend="taichi").summary.iloc[0]
    want = _point_mass()
    assert s.status == "impact" and 90e3 < want["altitude_apogee"] < 100e3 and want["range_impact"] > 90e3
    assert s.altitude_apogee == pytest.approx(want["altitude_apogee"], rel=1e-3)
    assert s.t_apogee == pytest.approx(want["t_apogee"], rel=2e-3)
    assert s.t_impact == pytest.approx(want["t_impact"], rel=2e-3)
    assert s.range_impact == pytest.approx(want["range_impact"], rel=5e-3)
    assert s.downrange_impact == pytest.approx(want["range_impact"], rel=5e-3)  # north, along the azimuth
    assert abs(s.crossrange_impact) < 1.0
