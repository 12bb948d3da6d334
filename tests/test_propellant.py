"""Propellant mass properties of a tank (issue 14): the thesis's solid cylinder (eq. 4.15), the
draining liquid column and the port-burning solid grain (reference.mass, wired per step by
both backends' ``mass_properties``).

References (none of them the closed forms under test):

* truth: the mass, centre of mass and inertia tensor of each propellant solid by numerical
  integration of the density over its volume, in cylindrical coordinates (Gauss-Legendre in r
  and x, a uniform midpoint rule in theta), and one moment by scipy's ``tplquad``; the whole
  vehicle (three tanks of the three models and a structure body) from the same quadrature
  point clouds, summed directly about the vehicle's centre of mass;
* invariants on a numpy run of ``tests/data/propellant_tanks.toml`` (one tank of each model)
  through every tank's emptying: mass non-increasing, the liquid's centre moving aft, the mass
  properties continuous (the largest one-step change halves when the step halves: a jump
  would not), and the empty vehicle equal to its structure;
* parity: the Taichi kernel against the numpy reference on a short run of the same vehicle
  with per-member densities and body rates, every summary value and history sample 1e-9;
* bad vehicle files: one-line errors naming the file and the key.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import tplquad

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.core.setup import make_members
from taichi_launch.errors import InputError
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.reference import mass
from taichi_launch.reference import simulation as sim

HERE = Path(__file__).parent
VEHICLE = HERE / "data" / "propellant_tanks.toml"
TEXT = VEHICLE.read_text()


# --------------------------------------------------------------------------- quadrature
def _cloud(r_in, r_out, x0, x1, density, n_r=10, n_t=24, n_x=10):
    """Quadrature points (P, 3) [m] and weights (P,) [kg] of a uniform hollow cylinder
    r_in <= r <= r_out, x0 <= x <= x1 (axis body x): weight = rho r dr dtheta dx."""
    gr, wr = np.polynomial.legendre.leggauss(n_r)
    gx, wx = np.polynomial.legendre.leggauss(n_x)
    r = r_in + (gr + 1) * (r_out - r_in) / 2
    wr = wr * (r_out - r_in) / 2
    x = x0 + (gx + 1) * (x1 - x0) / 2
    wx = wx * (x1 - x0) / 2
    th = (np.arange(n_t) + 0.5) * 2 * np.pi / n_t
    R, T, X = np.meshgrid(r, th, x, indexing="ij")
    W = (wr[:, None, None] * r[:, None, None]) * np.full(n_t, 2 * np.pi / n_t)[None, :, None] * wx[None, None, :]
    pts = np.stack([X.ravel(), (R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()], axis=1)
    return pts, density * W.ravel()


def _moments(pts, w):
    """Mass [kg], centre of mass (3,) [m], inertia about it (3, 3) [kg m^2] of a point cloud."""
    m = w.sum()
    com = (w[:, None] * pts).sum(axis=0) / m
    d = pts - com
    inertia = np.einsum(
        "p,pij->ij", w, np.einsum("pk,pk->p", d, d)[:, None, None] * np.eye(3) - d[:, :, None] * d[:, None, :]
    )
    return m, com, inertia


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(float(np.max(np.abs(b))), 1e-300))


R, L, RHO = 1.4, 10.0, 1800.0  # a launcher-sized tank / grain case [m, m, kg m^-3]


@pytest.mark.parametrize("fill", [1.0, 0.7, 0.3, 0.02])
def test_liquid_column_matches_quadrature_over_the_liquid(fill):
    """A tank centred at x = 0 holds a column 0 <= x + L/2 <= h: quadrature of that solid vs
    liquid_column (roll = 1: the rigid column's I_xx; roll = 0 drops exactly that element)."""
    h = fill * L
    m_q, com_q, I_q = _moments(*_cloud(0.0, R, -L / 2, -L / 2 + h, RHO))
    dx, inertia = mass.liquid_column(np.array([m_q]), R, L, RHO, 1.0)
    assert abs(m_q - RHO * math.pi * R * R * h) <= 1e-12 * m_q  # the quadrature's own check
    assert abs(dx[0] - com_q[0]) <= 1e-12 * L and np.allclose(com_q[1:], 0.0, atol=1e-12)
    assert _rel(inertia[0], I_q) < 1e-12
    dx0, I0 = mass.liquid_column(np.array([m_q]), R, L, RHO, 0.0)
    assert dx0[0] == dx[0] and I0[0, 0, 0] == 0.0
    np.testing.assert_array_equal(I0[0, 1:], inertia[0, 1:])


@pytest.mark.parametrize("port", [0.0, 0.3, 0.7, 0.98])
def test_grain_matches_quadrature_over_the_grain(port):
    """A hollow cylinder port*R <= r <= R, |x| <= L/2: quadrature vs grain_inertia at its mass."""
    m_q, com_q, I_q = _moments(*_cloud(port * R, R, -L / 2, L / 2, RHO))
    assert abs(m_q - RHO * math.pi * (R * R - (port * R) ** 2) * L) <= 1e-12 * RHO * math.pi * R * R * L
    assert np.allclose(com_q, 0.0, atol=1e-12)  # the grain's centre stays at the tank's centre
    inertia = mass.grain_inertia(np.array([m_q]), R, L, RHO)
    assert _rel(inertia[0], I_q) < 1e-12


def test_grain_pitch_inertia_by_scipy_tplquad():
    """I_yy of a grain with port radius 0.5 R, integrated by scipy (x, theta, r) directly."""
    r_in = 0.5 * R
    f = lambda x, th, r: RHO * r * (x * x + (r * math.sin(th)) ** 2)  # noqa: E731  (x^2 + z^2) dm
    i_yy, _ = tplquad(f, r_in, R, 0.0, 2 * math.pi, -L / 2, L / 2, epsabs=0, epsrel=1e-11)
    m = RHO * math.pi * (R * R - r_in * r_in) * L
    assert mass.grain_inertia(np.array([m]), R, L, RHO)[0, 1, 1] == pytest.approx(i_yy, rel=1e-10)


def test_full_liquid_and_full_solid_grain_are_the_thesis_cylinder():
    """A full tank: the column fills it (eq. 4.15 at the centre), and a grain without a port
    is the solid cylinder; an empty grain is a zero-mass shell, an empty column sits aft."""
    m = RHO * math.pi * R * R * L
    dx, I_liquid = mass.liquid_column(np.array([m]), R, L, RHO, 1.0)
    I_cyl = mass.cylinder_inertia(np.array([m]), R, L)
    assert abs(dx[0]) < 1e-15 * L and _rel(I_liquid, I_cyl) < 1e-15
    assert _rel(mass.grain_inertia(np.array([m]), R, L, RHO), I_cyl) < 1e-15
    dx, I_empty = mass.liquid_column(np.zeros(1), R, L, RHO, 1.0)
    assert dx[0] == -L / 2 and not I_empty.any() and not mass.grain_inertia(np.zeros(1), R, L, RHO).any()


@pytest.mark.parametrize(
    "call, arg",
    [
        (lambda: mass.liquid_column(np.array([1.0]), R, L, RHO, 1.5), "roll"),
        (lambda: mass.liquid_column(np.array([1.0]), R, L, 0.0, 1.0), "density"),
        (lambda: mass.liquid_column(np.array([RHO * math.pi * R * R * L * 1.01]), R, L, RHO, 1.0), "m"),
        (lambda: mass.grain_inertia(np.array([RHO * math.pi * R * R * L * 1.01]), R, L, RHO), "m"),
        (lambda: mass.grain_inertia(np.array([-1.0]), R, L, RHO), "m"),
        (lambda: mass.grain_inertia(np.array([1.0]), R, 0.0, RHO), "length"),
    ],
)
def test_bad_arguments_raise_naming_the_argument(call, arg):
    with pytest.raises(ValueError, match=f"argument '{arg}'"):
        call()


# --------------------------------------------------------------------------- the wiring
@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(VEHICLE)


def _system(n=1, duration=1.0, constants=None, **kw):
    members = make_members(n, seed=np.arange(n, dtype=np.uint64), constants=constants or {})
    setup = api.make_setup(VEHICLE, members=members, duration=duration, **kw)
    return setup, S.build_system(setup)


def test_loaded_models_and_densities(vehicle):
    """The file's models; the grain's density from its port radius, 250/(pi (0.28^2-0.08^2) 1)."""
    assert [t.model for t in vehicle.tanks] == ["thesis", "liquid", "grain"]
    assert vehicle.tanks[1].density == 1141.0 and vehicle.tanks[1].roll_inertia is False
    assert vehicle.tanks[2].density == pytest.approx(250.0 / (math.pi * (0.28**2 - 0.08**2)), rel=1e-14)
    assert vehicle.tanks[2].port_radius0_m == pytest.approx(0.08, rel=1e-12)
    shipped = load_vehicle(HERE.parent / "data" / "vehicles" / "reference_launcher.toml")
    assert [t.model for t in shipped.tanks] == ["thesis"]  # existing vehicles keep the thesis model


def test_vehicle_mass_properties_match_quadrature_of_every_solid(vehicle):
    """reference.simulation.mass_properties at partly burnt tanks vs one point cloud of the three
    propellant solids (each where its model puts it) plus the structure body."""
    _, sys = _system()
    members = make_members(1)
    m_tank = np.array([[25.0, 50.0, 120.0]])
    clouds = []
    cyl, lox, grain = vehicle.tanks
    # thesis: the whole cylinder at its mean density, m / (pi R^2 L)
    rho = m_tank[0, 0] / (math.pi * cyl.radius_m**2 * cyl.length_m)
    x0 = cyl.center_B[0] - cyl.length_m / 2
    clouds.append(_cloud(0.0, cyl.radius_m, x0, x0 + cyl.length_m, rho))
    # liquid: a column of height m / (rho pi R^2) on the tank's aft end
    h = m_tank[0, 1] / (lox.density * math.pi * lox.radius_m**2)
    x0 = lox.center_B[0] - lox.length_m / 2
    clouds.append(_cloud(0.0, lox.radius_m, x0, x0 + h, lox.density))
    # grain: port radius from the remaining mass
    r_in = math.sqrt(grain.radius_m**2 - m_tank[0, 2] / (grain.density * math.pi * grain.length_m))
    x0 = grain.center_B[0] - grain.length_m / 2
    clouds.append(_cloud(r_in, grain.radius_m, x0, x0 + grain.length_m, grain.density))
    pts = np.concatenate([c[0] for c in clouds])
    w = np.concatenate([c[1] for c in clouds])
    body = vehicle.bodies[0]
    m_q = w.sum() + body.mass_kg
    com_q = ((w[:, None] * pts).sum(axis=0) + body.mass_kg * body.com_B) / m_q
    d = pts - com_q
    I_q = np.einsum(
        "p,pij->ij", w, np.einsum("pk,pk->p", d, d)[:, None, None] * np.eye(3) - d[:, :, None] * d[:, None, :]
    )
    db = body.com_B - com_q
    I_q = I_q + body.inertia_B + body.mass_kg * (db @ db * np.eye(3) - np.outer(db, db))
    # the liquid's roll inertia is not counted (roll_inertia = false): the column's m R^2 / 2
    I_q[0, 0] -= 0.5 * m_tank[0, 1] * lox.radius_m**2
    m, r_cm, I_B = sim.mass_properties(sys, members, m_tank)
    assert m[0] == pytest.approx(m_q, rel=1e-13)
    assert np.max(np.abs(r_cm[0] - com_q)) < 1e-12
    assert _rel(I_B[0], I_q) < 1e-12


def _burn(dt, constants=None):
    """A numpy run through the emptying of every tank (13 s): per step the tank masses (K, N, 3)
    and the mass properties (m (K, N), r_cm (K, N, 3), I (K, N, 3, 3)) the step used."""
    n = 1 if constants is None else 2
    setup, sys = _system(n, duration=13.0, constants=constants, dt=dt, stop_at_burnout=False)
    members = setup.members
    state = S.initial_state(setup, sys)
    tanks, props = [], []
    for k in range(sys.num.n_steps):
        tanks.append(state.m_tank.copy())
        props.append(sim.mass_properties(sys, members, state.m_tank))
        sim.step(sys, members, state, k)
    return np.array(tanks), [np.array([p[i] for p in props]) for i in range(3)]


@pytest.fixture(scope="module")
def burns():
    """The continuity check needs two steps a factor 2 apart; 1/30 and 1/60 s (the default) fly
    the 13 s in 390 and 780 numpy steps (1/60 and 1/120 s took twice as long)."""
    return _burn(1 / 30), _burn(1 / 60)


def test_mass_non_increasing_and_every_tank_empties(burns):
    (tanks, (m, _, _)), _ = burns
    assert np.all(np.diff(m, axis=0) <= 0.0) and np.all(np.diff(tanks, axis=0) <= 0.0)
    assert np.all(tanks[-1] == 0.0) and np.all(tanks[0] > 0.0)
    assert m[-1, 0] == 300.0  # the structure alone


def test_liquid_centre_moves_aft_and_the_empty_vehicle_is_its_structure(burns, vehicle):
    (tanks, (m, r_cm, I_B)), _ = burns
    lox = vehicle.tanks[1]
    dx, _ = mass.liquid_column(tanks[:, 0, 1], lox.radius_m, lox.length_m, lox.density, 0.0)
    burning = tanks[1:, 0, 1] < tanks[:-1, 0, 1]
    assert burning.sum() > 250 and np.all(np.diff(dx)[burning] < 0.0)
    assert dx[-1] == -lox.length_m / 2
    body = vehicle.bodies[0]
    np.testing.assert_allclose(r_cm[-1, 0], body.com_B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(I_B[-1, 0], body.inertia_B, rtol=1e-14, atol=0)


def _largest_step(series):
    """max over k of |Q_{k+1} - Q_k| relative to max |Q|, for each quantity (last axes)."""
    q = series.reshape(series.shape[0], -1)
    return np.max(np.abs(np.diff(q, axis=0)), axis=0) / np.maximum(np.max(np.abs(q), axis=0), 1e-300)


def _jump_free(coarse, fine):
    """Continuity: for a Lipschitz Q the largest one-step change halves with the step (ratio ~2);
    for a jump it stays (ratio ~1). Returns the ratios of the components that move."""
    a, b = _largest_step(coarse), _largest_step(fine)
    moving = a > 1e-9
    return a[moving] / b[moving]


def test_centre_of_mass_and_inertia_continuous_while_burning(burns):
    (_, (m30, r30, I30)), (_, (m60, r60, I60)) = burns
    for coarse, fine in ((m30, m60), (r30, r60), (I30, I60)):
        ratio = _jump_free(coarse, fine)
        assert ratio.size and np.all((ratio > 1.9) & (ratio < 2.1)), ratio


def test_the_continuity_check_catches_a_jump(burns):
    """The same check on a series with a fabricated 1 mm step in the centre of mass fails."""
    (_, (_, r30, _)), (_, (_, r60, _)) = burns
    jump30, jump60 = r30.copy(), r60.copy()
    jump30[len(r30) // 2 :, :, 0] += 1e-3
    jump60[len(r60) // 2 :, :, 0] += 1e-3
    ratio = _jump_free(jump30, jump60)
    assert not np.all((ratio > 1.9) & (ratio < 2.1))


def test_dispersed_density_moves_the_liquid_and_grows_the_port():
    """Per-member densities (issue 15's mechanism): a denser liquid is a shorter column (centre
    further aft), a denser grain a wider port (the same mass further out: larger I_xx)."""
    constants = {"tank1.density": np.array([1141.0, 1400.0]), "tank2.density": np.array([1105.0, 1500.0])}
    setup, sys = _system(2, constants=constants)
    m_tank = np.broadcast_to(sys.vehicle.tank_m0, (2, 3))
    _, r_cm, I_B = sim.mass_properties(sys, setup.members, m_tank)
    assert r_cm[1, 0] < r_cm[0, 0] and I_B[1, 0, 0] > I_B[0, 0, 0]


def test_a_dispersed_tank_too_small_for_its_propellant_is_refused():
    with pytest.raises(ValueError, match=r"tank 2 \(grain\): member 1.*propellant mass 250"):
        _system(2, constants={"tank2.radius": np.array([0.28, 0.15])})


def test_density_is_a_campaign_path_of_liquid_and_grain_tanks_only(vehicle):
    from taichi_launch.batch.config import vehicle_paths

    paths = vehicle_paths(vehicle)
    assert paths["vehicle.tanks.lox.density_kg_m3"][0] == "tank1.density"
    assert paths["vehicle.tanks.grain.density_kg_m3"][0] == "tank2.density"
    assert "vehicle.tanks.cylinder.density_kg_m3" not in paths
    assert S.constant_unit("tank1.density") == "kg/m^3"


# --------------------------------------------------------------------------- parity
def _parity_runs():
    """(numpy, Taichi) results of a 3 s run of the three-tank vehicle, 16 members with their own
    liquid and grain densities, body rates and turbulence (Taichi initialised by the caller)."""
    from taichi_launch.kernels.backend import Session

    n = 16
    g = np.random.default_rng(14)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        k_sigma=g.uniform(0.7, 1.3, n),
        constants={"tank1.density": g.uniform(1000.0, 1300.0, n), "tank2.density": g.uniform(1105.0, 1300.0, n)},
    )
    setup = api.make_setup(
        VEHICLE,
        HERE.parent / "data" / "wind" / "jetstream_ned.csv",
        members=members,
        duration=3.0,
        turbulence="milspec",
        w0_deg_s=g.normal(0, 20, (n, 3)),
        w0_frame="body",
        history_members=np.arange(0, n, 2),
        decimation=3,
    )
    return api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=Session("cpu"))


@pytest.fixture(scope="module")
def pair(ti_cpu):
    return _parity_runs()


def _worst(a, b):
    """Largest |a - b| relative to max(|b|, the column's largest |b|) (test_parity_simulation)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if np.isnan(a).all() and np.isnan(b).all():
        return 0.0  # e.g. t_tower of a run without a tower
    scale = np.maximum(np.abs(b), np.nanmax(np.abs(b)))
    both_nan = np.isnan(a) & np.isnan(b)
    err = np.where(both_nan, 0.0, np.abs(a - b) / np.where(scale > 0, scale, 1.0))
    return float(np.max(err))


@pytest.mark.slow
def test_kernel_parity_with_every_tank_model(pair):
    ref, ker = pair
    assert list(ker.summary["status"]) == list(ref.summary["status"])
    worst = {c: _worst(ker.summary[c], ref.summary[c]) for c in ref.summary.select_dtypes("number").columns}
    worst.update({c: _worst(ker.history[c], ref.history[c]) for c in ref.history.select_dtypes("number").columns})
    assert max(worst.values()) <= 1e-9, sorted(worst.items(), key=lambda kv: -kv[1])[:5]
    # the run drains every tank and turns the vehicle (the mass properties enter the dynamics)
    h = ref.history
    assert h["mass"].iloc[-1] < 690.0 - 100.0 and np.abs(h[["w_x", "w_y", "w_z"]].to_numpy()).max() > 0.1


# --------------------------------------------------------------------------- bad files
BAD_CASES = {
    "unknown model": ('model = "liquid"', 'model = "slush"', "tank[1].model", "one of ['thesis', 'liquid', 'grain'"),
    "liquid without density": ("density_kg_m3 = 1141.0", "", "tank[1].density_kg_m3", "required key"),
    "liquid too big for its tank": (
        "density_kg_m3 = 1141.0",
        "density_kg_m3 = 300.0",
        "tank[1].density_kg_m3",
        "must fit in the tank",
    ),
    "roll_inertia not a bool": (
        "density_kg_m3 = 1141.0",
        "density_kg_m3 = 1141.0\nroll_inertia = 1",
        "tank[1].roll_inertia",
        "true or false",
    ),
    "grain port radius >= outer radius": (
        "port_radius_m = 0.08",
        "port_radius_m = 0.28",
        "tank[2].port_radius_m",
        "< radius_m = 0.28",
    ),
    "grain without density or port": ("port_radius_m = 0.08", "", "tank[2].density_kg_m3", "exactly one of"),
    "grain with both": (
        "port_radius_m = 0.08",
        "port_radius_m = 0.08\ndensity_kg_m3 = 1800.0",
        "tank[2].density_kg_m3",
        "exactly one of",
    ),
    "grain too light to fit": (
        "port_radius_m = 0.08",
        "density_kg_m3 = 900.0",
        "tank[2].density_kg_m3",
        "fit in its case",
    ),
    "density on a thesis tank": (
        "center_m = [3.2, 0.0, 0.0]",
        "center_m = [3.2, 0.0, 0.0]\ndensity_kg_m3 = 800.0",
        "tank[0].density_kg_m3",
        "no 'density_kg_m3' with model = 'thesis'",
    ),
    "port radius on a liquid": (
        "density_kg_m3 = 1141.0",
        "density_kg_m3 = 1141.0\nport_radius_m = 0.1",
        "tank[1].port_radius_m",
        "used only by model 'grain'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_tank_is_a_one_line_error_naming_file_and_key(tmp_path, case):
    old, new, key, words = BAD_CASES[case]
    assert TEXT.count(old) == 1
    path = tmp_path / "vehicle.toml"
    path.write_text(TEXT.replace(old, new).replace("../../data/", str(HERE.parent / "data") + "/"))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and f"'{key}'" in msg and err.value.column == key
    assert words in msg, msg


def test_solid_cylinder_is_the_thesis_model(tmp_path):
    path = tmp_path / "vehicle.toml"
    text = TEXT.replace('name = "cylinder"', 'name = "cylinder"\nmodel = "solid_cylinder"')
    path.write_text(text.replace("../../data/", str(HERE.parent / "data") + "/"))
    assert load_vehicle(path).tanks[0].model == "thesis"
