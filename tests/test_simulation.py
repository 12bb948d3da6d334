"""Acceptance tests of the coupled numpy simulation (issue 3): against physics nobody here wrote.

- the reference launcher's nominal ascent is a plausible, controlled first-stage flight;
- a launch in a symmetry plane with no wind, turbulence or Earth rotation has no lateral loads;
- the same inputs give bit-identical runs;
- with thrust and aero off the specific mechanical energy (with the J2 potential, written here
  from eq. 5.61) is conserved;
- a sphere falling with constant drag through US76 (the ussa1976 package's densities) matches a
  point-mass solution integrated by scipy's solve_ivp;
- the §6.2 peaks and RMS equal a recomputation from the recorded histories.
"""

import numpy as np
import pytest
from conftest import REPO
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from taichi_launch import api
from taichi_launch.results import QUANTITIES

MU, J2, RE = 3.986004418e14, 1.08262668e-3, 6378137.0


@pytest.fixture(scope="module")
def nominal(ti_cpu):
    """The reference launcher, moderate wind, no turbulence, 120 s from rest (on the kernel:
    7,200 steps take numpy ~90 s; the kernel equals numpy to 1e-9, test_parity_simulation)."""
    return api.simulate(turbulence="off", duration=120.0, seed=1, decimation=6, backend="taichi")


@pytest.mark.slow
def test_nominal_flight_climbs_pitches_over_and_stays_controlled(nominal):
    s = nominal.summary.iloc[0]
    h = nominal.history
    assert s.status in ("ok", "burnout")
    assert s.altitude_end > 30e3  # a first stage leaves the dense atmosphere
    # max q_dyn of a small launcher's first stage: tens of kPa, transonic / low supersonic
    assert 20e3 < s.q_dyn_max < 60e3
    assert 0.8 < s.q_dyn_mach_max < 2.0
    assert 5e3 < s.q_dyn_h_max < 16e3
    # the controller holds the aerodynamic angles to a few degrees once the flow is established
    # (q_dyn > 2 kPa; at 10-30 m/s the ground wind alone makes tens of degrees)
    flying = h["q_dyn"] > 2e3
    assert np.degrees(np.abs(h.loc[flying, "alpha"]).max()) < 5.0
    assert np.degrees(np.abs(h.loc[flying, "beta"]).max()) < 5.0
    assert np.degrees(np.abs(h["gimbal_pitch"]).max()) <= 6.0 + 1e-12  # within the TVC limit
    # it pitched over: body x ends well below the vertical (Earth-relative flight-path angle)
    r = h[["r_x", "r_y", "r_z"]].to_numpy()
    up = r[-1] / np.linalg.norm(r[-1])
    dr = r[-1] - r[-2]
    assert np.degrees(np.arcsin(np.dot(dr, up) / np.linalg.norm(dr))) < 75.0
    assert s.mass_end < 0.5 * h["mass"].iloc[0]  # most of the propellant burned
    # climbs monotonically after lift-off
    assert np.all(np.diff(h["altitude"].to_numpy()) > 0)


@pytest.mark.slow
def test_launch_in_symmetry_plane_has_no_lateral_loads():
    """No wind, no turbulence, no Earth rotation, northward launch (a meridian plane: J2 symmetric)."""
    res = api.simulate(wind=None, turbulence="off", earth_rotation=False, duration=25.0, seed=1, azimuth_deg=0.0)
    s = res.summary.iloc[0]
    assert s.q_dyn_max > 5e3  # real aerodynamic loading happened
    assert s.beta_max < 1e-12  # rounding level (rad)
    assert s.f_y_max < 1e-12 * s.f_z_max + 1e-9  # N
    assert np.abs(res.history["gimbal_yaw"]).max() < 1e-12


@pytest.mark.slow
def test_same_inputs_give_bit_identical_runs():
    kw = dict(duration=3.0, seed=[5, 6], n_members=2, decimation=1)
    for turb in ("off", "thesis"):
        a = api.simulate(turbulence=turb, **kw)
        b = api.simulate(turbulence=turb, **kw)
        assert a.summary.equals(b.summary)
        assert a.history.equals(b.history)


def _j2_energy(r, v):
    """Specific mechanical energy v^2/2 + U with U of eq. 5.61 (written here, not imported)."""
    rn = np.linalg.norm(r, axis=1)
    s2 = (r[:, 2] / rn) ** 2
    U = -MU / rn * (1.0 - J2 * (RE / rn) ** 2 * 0.5 * (3.0 * s2 - 1.0))
    return 0.5 * np.sum(v * v, axis=1) + U


@pytest.mark.slow
def test_energy_is_conserved_with_thrust_and_aero_off():
    res = api.simulate(
        wind=None,
        turbulence="off",
        thrust=False,
        aero=False,
        guidance="off",
        duration=120.0,
        dt=0.25,  # the conservation of the equations of motion, not of a step: 480 steps, not 7,200
        seed=1,
        h_m=300e3,
        lat_deg=35.0,
        elevation_deg=0.0,
        v0=(7000.0, 0.0, 300.0),
        ground_m=0.0,
        decimation=4,
    )
    h = res.history
    r = h[["r_x", "r_y", "r_z"]].to_numpy()
    v = h[["v_x", "v_y", "v_z"]].to_numpy()
    E = _j2_energy(r, v)
    assert h["t"].iloc[-1] >= 119.0
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-6
    assert res.summary.status.iloc[0] == "ok"


@pytest.mark.slow
def test_falling_sphere_matches_point_mass_solution():
    """500 kg, 1 m sphere, C_D = 0.47, from 10 km at rest, at the equator, no Earth rotation."""
    import ussa1976

    h0, m, cd, area = 10_000.0, 500.0, 0.47, np.pi * 0.25
    res = api.simulate(
        REPO / "tests" / "data" / "sphere.toml",
        None,
        turbulence="off",
        thrust=False,
        earth_rotation=False,
        duration=30.0,
        seed=1,
        lat_deg=0.0,
        lon_deg=0.0,
        h_m=h0,
        elevation_deg=-90.0,
        atmosphere_interpolate=True,
        ground_m=0.0,
        decimation=6,
    )
    z = np.arange(0.0, 12_001.0, 10.0)
    rho = CubicSpline(z, ussa1976.compute(z=z, variables=["rho"])["rho"].values)

    def f(_t, y):
        hh, vv = y  # altitude, vertical speed (up +)
        r = RE + hh
        g = MU / r**2 * (1.0 + 1.5 * J2 * (RE / r) ** 2)
        drag = 0.5 * rho(hh) * vv * abs(vv) * cd * area / m
        return [vv, -g - drag]

    hist = res.history
    sol = solve_ivp(f, (0.0, 30.0), [h0, 0.0], t_eval=hist["t"].to_numpy(), rtol=1e-11, atol=1e-9)
    alt = hist["altitude"].to_numpy()
    speed = hist["airspeed"].to_numpy()
    assert res.summary.status.iloc[0] == "ok"
    assert np.max(np.abs(alt - sol.y[0]) / sol.y[0]) < 1e-3
    late = hist["t"].to_numpy() > 2.0  # speed is relative; skip the first near-zero samples
    assert np.max(np.abs(speed[late] - np.abs(sol.y[1][late])) / np.abs(sol.y[1][late])) < 1e-3


@pytest.mark.slow
def test_peaks_and_rms_match_recomputation_from_histories():
    res = api.simulate(
        turbulence="thesis",
        duration=12.0,
        seed=[3, 4],
        n_members=2,
        decimation=1,
        v0=(50.0, 0.0, 0.0),
        window_start_q_dyn_pa=0.0,  # the whole flight: 12 s stay below 20 kPa
    )
    h = res.history
    cols = {
        "alpha": h["alpha"],
        "beta": h["beta"],
        "q_dyn": h["q_dyn"],
        "f_y": h["fa_y"],
        "f_z": h["fa_z"],
        "alpha_tot": h["alpha_tot"],
        "q_alpha_tot": h["q_dyn"] * h["alpha_tot"],
        "f_n": np.hypot(h["fa_y"], h["fa_z"]),
        "m_y": h["m_mrp_y"],
        "m_z": h["m_mrp_z"],
        "m_n": np.hypot(h["m_mrp_y"], h["m_mrp_z"]),
        "n_lat": np.hypot(h["n_y"], h["n_z"]),
    }
    for member, s in res.summary.set_index("member").iterrows():
        sel = (h["member"] == member) & (h["airspeed"] >= 10.0)
        assert sel.sum() == s.n_steps
        for q in QUANTITIES:
            x = np.abs(cols[q][sel].to_numpy())
            k = int(np.argmax(x))
            assert s[f"{q}_max"] == pytest.approx(x[k], rel=1e-12)
            assert s[f"{q}_t_max"] == pytest.approx(h["t"][sel].to_numpy()[k], abs=1e-9)
            assert s[f"{q}_h_max"] == pytest.approx(h["altitude"][sel].to_numpy()[k], rel=1e-12)
            assert s[f"{q}_mach_max"] == pytest.approx(h["mach"][sel].to_numpy()[k], rel=1e-12)
            assert s[f"{q}_rms"] == pytest.approx(np.sqrt(np.mean(x * x)), rel=1e-12)


def test_bad_options_are_rejected_before_running():
    with pytest.raises(ValueError, match="turbulence"):
        api.make_setup(turbulence="gusty")
    with pytest.raises(ValueError, match="dt"):
        api.make_setup(dt=0.0)
    with pytest.raises(ValueError, match="duration"):
        api.make_setup(duration=-1.0)
    with pytest.raises(ValueError, match="k_sigma"):
        api.make_setup(k_sigma=-0.5)
    with pytest.raises(ValueError, match="unknown keyword 'k_sigmaa': nearest 'k_sigma' \\(a member parameter\\)"):
        api.make_setup(k_sigmaa=1.0)
