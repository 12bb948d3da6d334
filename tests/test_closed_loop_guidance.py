"""Closed-loop upper-stage guidance to a target orbit (issue 27).

* parity: the guided flight on the Taichi kernel against the numpy reference (rel 1e-9), over
  a shortened case: the Vega-class vehicle with every stage separated on a timer within 6 s and
  every stage flown closed loop (the apogee law on the solids, the insertion law on the AVUM);
* the law against outside references: the thrust integrals against scipy quadrature of the
  ideal rocket, the linear-sine solution's end state against a numerical integration of the
  steered flight (scipy solve_ivp), the inclination command against the orbital elements;
* the cut-off: a state event located inside the step at the target energy (vis-viva), and its
  kernel twin;
* acceptance: the nominal whole_ascent (no dispersion, no turbulence) on the kernel inserts within
  1 km in perigee and apogee and 0.05 deg in inclination of its target;
* the inputs: one-line errors naming the key.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DATA, REPO, write_edited
from scipy.integrate import quad, solve_ivp

from taichi_launch import api
from taichi_launch.batch import config as campaign_config
from taichi_launch.core import system as S
from taichi_launch.reference import guidance as rg

MU = 3.986004418e14
R_EQ = 6378137.0

#: the shortened case: timed separations, AVUM lit at 5.5 s, all stages closed loop
SHORT_EDITS = [
    ('name = "P80"\nseparation = { at = "burnout" }', 'name = "P80"\nseparation = { at = "time", t_s = 2.0 }'),
    (
        'ignition_delay_s = 1.0\nseparation = { at = "burnout" }',
        'ignition_delay_s = 0.5\nseparation = { at = "time", t_s = 3.5 }',
    ),
    (
        'ignition_delay_s = 12.0\nseparation = { at = "burnout" }',
        'ignition_delay_s = 0.5\nseparation = { at = "time", t_s = 5.0 }',
    ),
    ("ignition_delay_s = 750.0", "ignition_delay_s = 0.5"),
    ("closed_loop_stage = 3", "closed_loop_stage = 1"),
    ('aero_table = "../aero/', f'aero_table = "{(DATA / "aero").as_posix()}/'),
]


#: the shortened case's and the located cut-off's options that are compiled into the kernel: both
#: fly one structure (turbulence off, the uniform 1/60 s grid), which a test session compiles once
SHORT_STRUCTURE = ['turbulence.model="off"', "simulation.dt_schedule=[]"]


def _short_setup(tmp_path, n=3, duration=8.0):
    text = (DATA / "vehicles" / "vega_class.toml").read_text()
    veh = write_edited(tmp_path / "vega_short.toml", text, SHORT_EDITS)
    c = campaign_config.load_campaign(
        REPO / "campaigns" / "whole_ascent.toml",
        overrides=[f"vehicle.file={veh.as_posix()}", f"campaign.members={n}", f"simulation.duration_s={duration}",
                   "outputs.history_members=3", *SHORT_STRUCTURE],
    )  # fmt: skip
    return c.setup()


#: the located cut-off's case: the shortened vehicle started in orbit at 300 km (7.7 km/s east,
#: inertial, body x horizontal), its target orbit's energy reached within 0.1 s of the AVUM's
#: ignition at 5.5 s; 1,100 s of duration make it an orbital flight (insertion columns)
CUTOFF_ENERGY = -29.8204e6  # J/kg


def _cutoff_setup(tmp_path, dt=1.0 / 60.0):
    text = (DATA / "vehicles" / "vega_class.toml").read_text()
    veh = write_edited(tmp_path / "vega_short.toml", text, SHORT_EDITS)
    alt = MU / (-2.0 * CUTOFF_ENERGY) - R_EQ  # a circular target of that energy
    c = campaign_config.load_campaign(
        REPO / "campaigns" / "whole_ascent.toml",
        overrides=[f"vehicle.file={veh.as_posix()}", "campaign.members=1", "simulation.duration_s=1100.0",
                   "outputs.history_members=1", "outputs.decimation=1", *SHORT_STRUCTURE,
                   f"simulation.dt_s={dt!r}", "site.h_m=300000.0",
                   "initial.velocity_mps=[0.0, 7700.0, 0.0]", 'initial.velocity_frame="ned"',
                   "initial.elevation_deg=0.0", "initial.earth_relative=false",
                   f"target.perigee_altitude_m={alt!r}", f"target.apogee_altitude_m={alt!r}"],
    )  # fmt: skip
    return c.setup()


def _energy(r, v):
    """Specific orbital energy [J/kg] by vis-viva, of (.., 3) positions and velocities."""
    return 0.5 * np.sum(np.square(v), axis=-1) - MU / np.linalg.norm(r, axis=-1)


@pytest.mark.slow  # about 8 s of numpy
def test_cutoff_is_located_inside_the_step_at_the_target_energy(tmp_path):
    """The guidance's cut-off is a state event located inside the step (issue 27): the run ends
    off the step grid (and off the 1/30 s controller samples) where the energy recomputed here
    by vis-viva from the insertion state equals the target's to the event tolerance (1e-12 s at
    ~4 kJ/kg/s), every earlier sample below it, the engine off from there."""
    dt = 1.0 / 60.0
    res = api.run(_cutoff_setup(tmp_path, dt), backend="numpy")
    s = res.summary.iloc[0]
    assert s["status"] == "burnout" and bool(s["insertion_cutoff"])
    assert 5.5 < s["t_end"] < 5.5 + 0.1
    steps = s["t_end"] / dt
    assert abs(steps - round(steps)) > 1e-3, "the cut-off fell on the step grid: not located"
    r = np.array([s[f"insertion_r_{a}"] for a in "xyz"])
    v = np.array([s[f"insertion_v_{a}"] for a in "xyz"])
    assert abs(_energy(r, v) - CUTOFF_ENERGY) < 1e-6
    h = res.history.dropna(subset=["r_x"])
    e_hist = _energy(h[["r_x", "r_y", "r_z"]].to_numpy(), h[["v_x", "v_y", "v_z"]].to_numpy())
    assert (e_hist < CUTOFF_ENERGY).all() and (h["t"] < s["t_end"]).all()


@pytest.mark.slow
def test_located_cutoff_kernel_matches_numpy(tmp_path, ti_cpu):
    setup = _cutoff_setup(tmp_path)
    ref = api.run(setup, backend="numpy").summary
    ker = api.run(setup, backend="taichi").summary
    assert ref["status"].iloc[0] == "burnout" and list(ker["status"]) == list(ref["status"])
    for col in ("t_end", *[f"insertion_{x}_{a}" for x in "rv" for a in "xyz"], "insertion_perigee_error"):
        assert _close(ker[col], ref[col]).all(), (col, ker[col].iloc[0], ref[col].iloc[0])


def _close(a, b, rel=1e-9):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    both_nan = np.isnan(a) & np.isnan(b)
    scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 0.0
    return both_nan | (np.abs(a - b) <= rel * np.maximum(np.abs(b), scale))


@pytest.mark.slow
def test_guided_flight_kernel_matches_numpy(tmp_path, ti_cpu):
    setup = _short_setup(tmp_path)
    ref = api.run(setup, backend="numpy")
    ker = api.run(setup, backend="taichi")
    assert (ref.summary["stage_end"] == 4).all()  # the insertion law flew
    assert list(ker.summary["status"]) == list(ref.summary["status"])
    for col in ref.summary.select_dtypes("number").columns:
        ok = _close(ker.summary[col], ref.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref.summary[col][~ok].head())
    for col in ref.history.select_dtypes("number").columns:
        ok = _close(ker.history[col], ref.history[col])
        assert ok.all(), (col, ker.history[col][~ok].head(), ref.history[col][~ok].head())
    # the guidance commanded something else than the open-loop program: the gimbal moved
    assert np.abs(ref.history["gimbal_pitch"]).max() > 1e-3


# --------------------------------------------------------------------------- the law against outside references
def test_thrust_integrals_against_quadrature():
    """(T2) against scipy quad of the ideal rocket's acceleration a(t) = v_e / (tau - t):
    b0 = int a, b1 = int a t, c0 = int (T - t) a, c1 = int (T - t) t a over [0, T]."""
    for ve, tau, T in ((3089.0, 900.0, 450.0), (2903.0, 160.0, 116.0), (3000.0, 50.0, 1.0)):

        def a(t, ve=ve, tau=tau):
            return ve / (tau - t)

        want = (
            quad(a, 0, T)[0],
            quad(lambda t, a=a: a(t) * t, 0, T)[0],
            quad(lambda t, a=a, T=T: (T - t) * a(t), 0, T)[0],
            quad(lambda t, a=a, T=T: (T - t) * t * a(t), 0, T)[0],
        )
        got = rg.thrust_integrals(np.array([T]), np.array([tau]), np.array([ve]))
        np.testing.assert_allclose(np.ravel(got), want, rtol=1e-9)


def test_linear_sine_coefficients_reach_the_radial_targets():
    """(T3): a radial acceleration a(t) (A + B t) (gravity less centrifugal cancelled by C)
    integrated with solve_ivp ends at the requested radial velocity and distance."""
    ve, tau, T = 3089.0, 900.0, 450.0
    rd0, dv_r, dr = 250.0, -250.0, 20e3  # from rdot = 250 m/s to 0, 20 km above r0 + rdot T
    b = rg.thrust_integrals(np.array([T]), np.array([tau]), np.array([ve]))
    A, B = rg.linear_tangent_coefficients(*b, np.array([dv_r]), np.array([dr - rd0 * T]))

    def f(t, y):
        return [y[1], ve / (tau - t) * (A[0] + B[0] * t)]

    sol = solve_ivp(f, (0, T), [0.0, rd0], rtol=1e-11, atol=1e-9)
    assert sol.y[1, -1] == pytest.approx(rd0 + dv_r, abs=1e-5)
    assert sol.y[0, -1] == pytest.approx(dr, abs=1e-3)


def test_inclination_velocity_against_the_orbital_elements():
    """(T5) with i and u = argp + nu of gravity.orbital_elements (another derivation)."""
    from taichi_launch.reference import gravity

    rng = np.random.default_rng(5)
    n = 50
    r_I = rng.normal(0, 1, (n, 3))
    r_I *= (R_EQ + 500e3) / np.linalg.norm(r_I, axis=1)[:, None]
    v_I = rng.normal(0, 1, (n, 3))
    v_I -= np.sum(v_I * r_I, axis=1)[:, None] * r_I / np.sum(r_I * r_I, axis=1)[:, None]
    v_I *= 7600.0 / np.linalg.norm(v_I, axis=1)[:, None]
    incl = np.radians(rng.uniform(0, 180, n))
    el = gravity.orbital_elements(r_I, v_I, MU)
    h = np.linalg.norm(np.cross(r_I, v_I), axis=1) / np.linalg.norm(r_I, axis=1)
    nrm, v_n = rg.inclination_velocity(r_I, v_I, incl)
    np.testing.assert_allclose(v_n, -(incl - el["i"]) * h * np.cos(el["argp"] + el["nu"]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.einsum("ni,ni->n", nrm, r_I), 0.0, atol=1e-6)


# --------------------------------------------------------------------------- inputs
def test_target_errors_name_the_key():
    with pytest.raises(ValueError, match=r"^target\.apogee_altitude_m"):
        api.make_setup(target_perigee_altitude_m=7e5, target_apogee_altitude_m=6e5, target_inclination_deg=98.0)
    with pytest.raises(ValueError, match=r"^target\.inclination_deg"):
        api.make_setup(target_perigee_altitude_m=7e5, target_apogee_altitude_m=7e5)
    vega = DATA / "vehicles" / "vega_class.toml"
    with pytest.raises(ValueError, match=r"^target: "):
        S.build_system(api.make_setup(vega))
    with pytest.raises(ValueError, match=r"^target\.perigee_altitude_m"):  # a target without closed loop
        S.build_system(
            api.make_setup(target_perigee_altitude_m=7e5, target_apogee_altitude_m=7e5, target_inclination_deg=98.0)
        )
    c = campaign_config.load_campaign(
        REPO / "campaigns" / "whole_ascent.toml", overrides=["target.inclination_deg=98.2"]
    )
    assert c.setup().target.inclination == pytest.approx(np.radians(98.2))
    from taichi_launch.errors import InputError

    with pytest.raises(InputError, match="target.inclination_deg"):
        campaign_config.load_campaign(
            REPO / "campaigns" / "whole_ascent.toml", overrides=["target.inclination_deg=181"]
        )


@pytest.mark.slow
def test_whole_ascent_nominal_insertion_within_tolerance(ti_cpu):
    """Acceptance (issue 27): whole_ascent's nominal member (no dispersion, no turbulence) on the
    Taichi kernel (~1,500 s of flight at 60 Hz) is cut off at the target energy and inserts
    within 1 km in perigee and apogee altitude and 0.05 deg in inclination of its target, the
    errors recomputed here from the insertion state with vis-viva and h = r x v."""
    from taichi_launch.core.setup import make_members

    c = campaign_config.load_campaign(REPO / "campaigns" / "whole_ascent.toml", overrides=["campaign.members=1"])
    # turbulence of zero intensity (k_sigma = 0: every gust 0.0, the history bit for bit that of
    # model "off" on the default vehicle) rather than model "off", so that this flight is the
    # campaign's compiled structure (tests/test_orbital_ascent.py flies it too)
    nominal = make_members(1, k_sigma=0.0)
    s = api.run(c.setup(members=nominal, history_members=np.arange(0)), backend="taichi").summary.iloc[0]
    assert s["status"] == "burnout" and bool(s["insertion_cutoff"])
    r = np.array([s[f"insertion_r_{a}"] for a in "xyz"])
    v = np.array([s[f"insertion_v_{a}"] for a in "xyz"])
    rr, vv = np.linalg.norm(r), np.linalg.norm(v)
    a = 1.0 / (2.0 / rr - vv**2 / MU)
    hv = np.cross(r, v)
    e = np.sqrt(1.0 - (hv @ hv) / (MU * a))
    assert abs(a * (1 - e) - R_EQ - 695e3) < 1e3
    assert abs(a * (1 + e) - R_EQ - 695e3) < 1e3
    assert abs(np.degrees(np.arccos(hv[2] / np.linalg.norm(hv))) - 98.2) < 0.05
    assert abs(s["insertion_perigee_error"]) < 1e3 and abs(s["insertion_apogee_error"]) < 1e3
    assert abs(np.degrees(s["insertion_inclination_error"])) < 0.05
