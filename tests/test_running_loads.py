"""Running loads (issue 28): N(x), V(x), M(x) at the stations of the vehicle file.

* closed form, written here: a uniform free-free beam with a lateral point force at one end and
  its inertial relief (the rigid body's translation and rotation accelerations computed here
  from F, m, I), with a pitch rate (the centripetal axial load), and the same beam under a
  triangular distributed load: V(x), M(x), N(x) equal the analytic integrals to 1e-12 at every
  station, V = M = 0 at both free ends;
* the propellant pieces of a tank integrate to the mass model's mass, centre and inertia;
* a real flight (the default campaign's vehicle, wind and azimuth; 12 s, every step recorded,
  the window open from lift-off) on numpy and on the kernel: at every recorded step the base
  section's shear equals the gimbal side force plus the aerodynamic and the inertial terms
  (- m g0 n, the rigid body's non-gravitational acceleration) to 1e-9, its bending moment is 0
  to 1e-9; the kernel's per-station peaks, their times, altitudes and Mach numbers, and the
  signed envelopes equal numpy's to 1e-9;
* the loader refuses a station table whose masses or centres of pressure do not match.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_launch import api, resources
from taichi_launch.constants import G0
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.reference import loads, mass

ROOT = Path(__file__).resolve().parents[1]
VEHICLE = ROOT / "data" / "vehicles" / "reference_launcher.toml"

L, M_BEAM, NSEG = 10.0, 100.0, 10


def _beam():
    """A uniform slender beam [0, L] of mass M_BEAM in NSEG segments; aero parts: 0 uniform,
    1 uniform over the forward half [L/2, L] only; the thrust point at x = 0."""
    x = np.linspace(0.0, L, NSEG + 1)
    lo, hi = x[:-1], x[1:]
    mid, seg = 0.5 * (lo + hi), hi - lo
    frac = np.full((1, NSEG), 1.0 / NSEG)
    long_ = frac * seg * seg / 12.0
    L2 = np.array([np.sum(frac * (mid - L / 2) ** 2 + long_)])
    half = np.where(lo >= L / 2, 2.0 / NSEG, 0.0)
    aero_frac = np.stack([frac[0], half])
    aero_x = np.stack([mid, mid])
    ld = S.Loads(
        x_b=x, mid=mid, body_frac=frac, body_long=long_, body_L2=L2, aero_frac=aero_frac, aero_x=aero_x,
        aero_X=np.sum(aero_frac * aero_x, axis=1), axial_frac=np.full(NSEG, 1.0 / NSEG), on=True,
        stage_parts=((0, 1),), stage_thruster=(0,),
    )  # fmt: skip
    I = M_BEAM * L * L / 12.0  # noqa: E741 (the beam's pitch inertia about its centre)
    return ld, I


def _run_beam(ld, I, F_aero, M_aero, F_T, w):
    """The rigid body's accelerations, written here: a = (F_aero + F_T) / m, I dw = M_cm (w along
    y: no gyroscopic term); then reference.loads.running_loads."""
    c = np.array([[L / 2, 0.0, 0.0]])
    M_T = np.cross(np.array([[0.0, 0.0, 0.0]]) - c, F_T)
    a = (F_aero + F_T) / M_BEAM
    dw = (M_aero + M_T) / I
    dw[:, 0] = 0.0
    I_b = np.diag([1.0, I, I])[None, None]
    z = np.zeros((1, 3))
    return loads.running_loads(
        ld, np.array([[M_BEAM]]), I_b, [], F_aero, M_aero, F_T, M_T, np.zeros(1), np.ones(1, dtype=int), c, a,
        z, w, dw,
    )  # fmt: skip


def test_free_free_beam_point_force_and_rotation():
    """F at the aft end x = 0 along +z, pitch rate q: mu = m/L, c = L/2, a_z = F/m,
    alpha_y = (c - 0) F / I, a_z(x) = a_z - alpha_y (x - c); forward of x_j:
    V_z = -mu int a_z(x) dx, M_y = mu int (x - x_j) a_z(x) dx, N = mu q^2 int (x - c) dx."""
    ld, I = _beam()
    F, q = 2.0e4, 0.3
    F_T = np.array([[0.0, 0.0, F]])
    F_sec, M_sec = _run_beam(ld, I, np.zeros((1, 3)), np.zeros((1, 3)), F_T, np.array([[0.0, q, 0.0]]))
    mu, c, az, al = M_BEAM / L, L / 2, F / M_BEAM, (L / 2) * F / I
    xj = ld.x_b
    d = L - xj
    V = -mu * (az * d - al * ((L - c) ** 2 - (xj - c) ** 2) / 2)
    V[0] += F  # the force at x = 0 lies forward of the base station
    My = mu * (az * d * d / 2 - al * (d**3 / 3 + (xj - c) * d * d / 2))
    N = mu * q * q * ((L - c) ** 2 - (xj - c) ** 2) / 2
    assert np.max(np.abs(F_sec[0, :, 2] - V)) <= 1e-12 * F
    assert np.max(np.abs(M_sec[0, :, 1] - My)) <= 1e-12 * F * L
    assert np.max(np.abs(F_sec[0, :, 0] - N)) <= 1e-12 * F
    assert np.max(np.abs(F_sec[0, :, 1])) <= 1e-12 * F and np.max(np.abs(M_sec[0, :, 2])) <= 1e-12 * F * L
    for j in (0, NSEG):  # both free ends
        assert np.all(np.abs(F_sec[0, j]) <= 1e-12 * F) and np.all(np.abs(M_sec[0, j, 1:]) <= 1e-12 * F * L)
    assert np.max(np.abs(M_sec[0, :, 1])) > 0.05 * F * L  # not trivially zero


def test_free_free_beam_distributed_load():
    """A lateral load q = 2 W / L uniform over the forward half [L/2, L] (+y and +z, resultant W
    at 3L/4; a load linear in x would be relieved exactly, V = M = 0) and its inertial relief:
    V = int q - mu int a, M_y = -int (x - x_j) q_z + mu int (x - x_j) a_z."""
    ld, I = _beam()
    W = 5.0e3
    c, X = L / 2, 3.0 * L / 4.0
    F_aero = np.array([[0.0, W, W]])
    M_aero = np.array([[0.0, -(X - c) * W, (X - c) * W]])
    F_sec, M_sec = _run_beam(ld, I, F_aero, M_aero, np.zeros((1, 3)), np.zeros((1, 3)))
    mu, a0, al = M_BEAM / L, W / M_BEAM, (X - c) * W / I  # alpha_y = -al (pitch), alpha_z = +al (yaw)
    xj = ld.x_b
    d = L - xj
    a = np.maximum(xj, L / 2)
    q_int = 2 * W / L * (L - a)
    q_mom = 2 * W / L * ((L - xj) ** 2 - (a - xj) ** 2) / 2
    a_int = a0 * d + al * ((L - c) ** 2 - (xj - c) ** 2) / 2  # int a(x) dx, a = a0 + al (x - c)
    a_mom = a0 * d * d / 2 + al * (d**3 / 3 + (xj - c) * d * d / 2)  # int (x - x_j) a(x) dx
    V = q_int - mu * a_int
    My = -q_mom + mu * a_mom
    for comp in (1, 2):
        assert np.max(np.abs(F_sec[0, :, comp] - V)) <= 1e-12 * W
    assert np.max(np.abs(M_sec[0, :, 1] - My)) <= 1e-12 * W * L
    assert np.max(np.abs(M_sec[0, :, 2] + My)) <= 1e-12 * W * L  # the yaw plane mirrors the pitch plane
    for j in (0, NSEG):
        assert np.all(np.abs(F_sec[0, j]) <= 1e-12 * W) and np.all(np.abs(M_sec[0, j, 1:]) <= 1e-12 * W * L)
    assert np.max(np.abs(V)) > 0.05 * W


@pytest.mark.parametrize("model", ["thesis", "liquid", "grain"])
def test_tank_pieces_integrate_to_the_mass_model(model):
    """The pieces over segments covering the tank: the mass, the centre (mass.liquid_column's for
    the liquid), the transverse and axial inertia (mass.cylinder_inertia / liquid_column /
    grain_inertia, parallel axis from each piece's centroid) to 1e-12."""
    R, length, c, rho = 1.2, 8.0, 10.0, 1500.0
    m = 0.4 * rho * np.pi * R * R * length
    x = np.concatenate([[4.0], np.linspace(5.5, 14.5, 13), [16.0]])
    k = mass.TANK_MODELS.index(model)
    piece, xp, j_long, k_rot, k_ax = loads.tank_piece(m, c, length, R, rho, k, x[:-1], x[1:])
    total = piece.sum()
    com = np.sum(piece * xp) / total
    I_t = np.sum(piece * (k_rot + (xp - com) ** 2) + j_long)
    I_x = np.sum(piece * k_ax)
    mm, RR, LL, dd = (np.array([v]) for v in (m, R, length, rho))
    if model == "liquid":
        dx, want = mass.liquid_column(mm, RR, LL, dd, np.ones(1))
        want_c = c + dx[0]
    elif model == "grain":
        want, want_c = mass.grain_inertia(mm, RR, LL, dd), c
    else:
        want, want_c = mass.cylinder_inertia(mm, RR, LL), c
    assert abs(total - m) <= 1e-12 * m
    assert abs(com - want_c) <= 1e-12 * length
    assert abs(I_t - want[0, 1, 1]) <= 1e-12 * want[0, 1, 1]
    assert abs(I_x - want[0, 0, 0]) <= 1e-12 * want[0, 0, 0]


# --------------------------------------------------------------------------- a real flight
@pytest.fixture(scope="module")
def flight(ti_cpu):
    """The default campaign's vehicle, jet-stream wind and azimuth; 2 members, 12 s, every
    step recorded, the window open from lift-off (after the gate airspeed)."""
    setup = api.make_setup(
        VEHICLE,
        ROOT / "data" / "wind" / "jetstream_ned.csv",
        n_members=2,
        seed=np.array([3, 4], dtype=np.uint64),
        duration=12.0,
        decimation=1,
        turbulence="milspec",
        k_sigma=np.array([1.0, 1.3]),
        azimuth_deg=30.0,
        history_members=[0, 1],
        window_start_q_dyn_pa=0.0,
        window_end_q_dyn_pa=0.0,
    )
    return setup, api.run(setup, backend="numpy"), api.run(setup, backend="taichi")


def _check_balance(h, length: float, min_rows: float = 0.8):
    """At every recorded step with running loads: V_base = side force + aero + inertial (1e-9),
    M_base = 0 (1e-9 of the force scale times the length)."""
    rows = h[np.isfinite(h.V_base_z)]
    assert len(rows) > min_rows * len(h)  # the window from the first steps off the pad
    T, dp, dy = rows.thrust.values, rows.gimbal_pitch.values, rows.gimbal_yaw.values
    side = np.stack([-T * np.sin(dy), T * np.sin(dp) * np.cos(dy)], axis=1)  # thrust.thrust_direction
    aero = rows[["fa_y", "fa_z"]].values
    inertial = -(rows.mass.values * G0)[:, None] * rows[["n_y", "n_z"]].values
    base = rows[["V_base_y", "V_base_z"]].values
    scale = np.abs(side) + np.abs(aero) + np.abs(inertial)
    assert np.all(scale > 0.0)
    assert np.all(np.abs(base - (side + aero + inertial)) <= 1e-9 * scale)
    assert np.all(np.abs(rows[["M_base_y", "M_base_z"]].values) <= 1e-9 * scale * length)
    return aero, side


@pytest.mark.parametrize("backend", [1, 2])
def test_the_loads_balance_at_every_recorded_step(flight, backend):
    aero, side = _check_balance(flight[backend].history, 30.0)
    assert np.max(np.abs(aero)) > 1e3 and np.max(np.abs(side)) > 1e3  # both terms act


def test_kernel_equals_numpy_on_the_running_loads(flight):
    _, rn, rk = flight
    cols = [c for c in rn.summary.columns if c.startswith("lds_")]
    assert len(cols) == 21 * 19  # 21 stations of the reference launcher, 19 columns each
    a, b = rk.summary[cols].to_numpy(float), rn.summary[cols].to_numpy(float)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    scale = np.nanmax(np.abs(b), axis=0, initial=0.0)
    assert np.all(np.abs(np.nan_to_num(a - b)) <= 1e-9 * np.maximum(scale, 1e-300))
    m = rn.summary[[c for c in cols if c.startswith("lds_M_max_s")]].to_numpy()
    assert np.all(m[:, 1:-1] > 0.0) and np.all(m[:, -1] == 0.0)  # the nose carries nothing
    for k in ("M_y", "M_z"):  # the envelopes lie within the resultant peak
        hi = rn.summary[[f"lds_{k}_env_max_s{j:02d}" for j in range(21)]].to_numpy()
        assert np.all(np.abs(hi) <= m * (1 + 1e-12) + 1e-9)


# --------------------------------------------------------------------------- the loader's checks
def _variant(tmp_path, old: str, new: str) -> Path:
    text = VEHICLE.read_text()
    aero = resources.shipped_path("shipped:aero/reference_launcher.csv") or (ROOT / "data/aero/reference_launcher.csv")
    text = text.replace('"../aero/reference_launcher.csv"', f'"{Path(aero).as_posix()}"')
    assert old in text
    p = tmp_path / "v.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_the_shipped_tables_load():
    for name in ("reference_launcher.toml", "vega_class.toml"):
        v = load_vehicle(ROOT / "data" / "vehicles" / name)
        assert v.stations is not None and v.stations.body_mass_kg.shape[0] == len(v.bodies)


def test_a_body_mass_mismatch_is_refused(tmp_path):
    p = _variant(tmp_path, "stage2 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 6500.0",
                 "stage2 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 6400.0")  # fmt: skip
    with pytest.raises(InputError) as e:
        load_vehicle(p)
    msg = str(e.value)
    assert "v.toml" in msg and "stations.body_mass_kg.stage2" in msg and "26000.0 kg" in msg
    assert "mismatch -100" in msg and "\n" not in msg


def test_a_centre_of_mass_mismatch_is_refused(tmp_path):
    p = _variant(tmp_path, "stage2 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 6500.0, 6500.0, 6500.0, 6500.0, 0.0",
                 "stage2 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 6500.0, 6500.0, 6400.0, 6600.0, 0.0")  # fmt: skip
    with pytest.raises(InputError, match=r"stations\.body_mass_kg\.stage2.*com_m x = 17\.5 m.*mismatch"):
        load_vehicle(p)


def test_a_centre_of_pressure_mismatch_is_refused(tmp_path):
    p = _variant(tmp_path, "cp_m = 26.000000000000004", "cp_m = 26.01")
    with pytest.raises(InputError) as e:
        load_vehicle(p)
    msg = str(e.value)
    assert "stations.aero[0].cp_m" in msg and "centroid" in msg and "mismatch" in msg and "\n" not in msg


# --------------------------------------------------------------------------- the report's tables
def test_the_design_value_table_and_the_margin_consumption(tmp_path):
    """report.running_load_table on a fabricated summary (2 stations, 500 members): the P50, P99
    and P99.865 are numpy's type-7 percentiles, the extreme and driver members and their times are
    the rows of the summary, the consumption is the P99.865 over the allowable; the section names
    the station of the largest consumption and draws its figure."""
    from taichi_launch.analysis import report

    rng = np.random.default_rng(5)
    n = 500
    cols = {"member": np.arange(n) + 100, "status": np.array(["ok"] * n)}
    M = np.stack([rng.gamma(9.0, 1e4, n), rng.gamma(9.0, 3e4, n)], axis=1)
    for j in range(2):
        s = f"_s{j:02d}"
        cols[f"lds_x{s}"] = np.full(n, 3.0 * j)
        for k, v in (("M", M[:, j]), ("V", M[:, j] / 10.0)):
            cols[f"lds_{k}_max{s}"] = v
            cols[f"lds_{k}_t_max{s}"] = np.arange(n) * 0.1 + j
            cols[f"lds_{k}_h_max{s}"] = np.arange(n) * 10.0
            cols[f"lds_{k}_mach_max{s}"] = np.arange(n) * 1e-3
        for c in ("N", "V_y", "V_z", "M_y", "M_z"):
            cols[f"lds_{c}_env_max{s}"], cols[f"lds_{c}_env_min{s}"] = M[:, j], -M[:, j]
        cols[f"lds_M_allow{s}"] = np.full(n, 4e5 if j == 0 else 6e5)
    used = __import__("pandas").DataFrame(cols)
    t = report.running_load_table(used, "M")
    for j in range(2):
        r = t.iloc[j]
        assert r["P50"] == pytest.approx(np.percentile(M[:, j], 50) * 1e-3, rel=1e-12)
        assert r["P99"] == pytest.approx(np.percentile(M[:, j], 99) * 1e-3, rel=1e-12)
        assert r["P99.865"] == pytest.approx(np.percentile(M[:, j], 99.865) * 1e-3, rel=1e-12)
        k = int(np.argmax(M[:, j]))
        assert r["extreme member"] == 100 + k and r["extreme t [s]"] == pytest.approx(k * 0.1 + j)
        above = np.where(M[:, j] >= np.percentile(M[:, j], 99.865), M[:, j], np.inf)
        assert r["driver member"] == 100 + int(np.argmin(above))
        assert r["consumption"] == pytest.approx(r["P99.865"] / (r["allowable"]), rel=1e-12)
    fig = tmp_path / "figures"
    fig.mkdir()
    blocks = report.running_load_blocks(used, 0.95, fig)
    text = " ".join(getattr(b, "text", "") for b in blocks)
    j = int(np.argmax(t["consumption"]))
    assert f"station {j} (x = {3.0 * j:.4g} m)" in text
    assert (fig / "running_loads.png").stat().st_size > 10_000


# --------------------------------------------------------------------------- a staged vehicle
TWO_STAGE = ROOT / "tests" / "data" / "two_stage.toml"
#: stations for tests/data/two_stage.toml: each body in one 0.1 m segment centred on its com_m
TWO_STAGE_X = [0.0, 0.2, 0.4, 0.95, 1.05, 1.6, 2.2, 2.3, 2.75, 2.85, 2.9, 3.45, 3.55, 3.65, 4.0]
TWO_STAGE_BODIES = {"booster_structure": (3, 60.0), "upper_structure": (8, 20.0), "payload": (11, 10.0),
                    "fairing": (12, 5.0)}  # fmt: skip


def _two_stage_with_stations(tmp_path) -> Path:
    S_ = len(TWO_STAGE_X) - 1
    text = TWO_STAGE.read_text().replace('"../../data/aero/tiny.csv"', f'"{(ROOT / "data/aero/tiny.csv").as_posix()}"')
    lines = ["", "[stations]", f"x_m = {TWO_STAGE_X}", f"axial_fraction = {[1.0 / S_] * S_}",
             "[stations.body_mass_kg]"]  # fmt: skip
    for name, (seg, m) in TWO_STAGE_BODIES.items():
        lines.append(f"{name} = {[m if j == seg else 0.0 for j in range(S_)]}")
    lines += ["[[stations.aero]]", 'name = "spread"', f"fraction = {[1.0 / S_] * S_}"]
    lines += ["[[stations.aero]]", 'name = "tip"', f"fraction = {[0.0] * (S_ - 1) + [1.0]}"]
    p = tmp_path / "two_stage_stations.toml"
    p.write_text(text + "\n".join(lines) + "\n")
    return p


def test_a_staged_vehicle_balances_and_the_kernel_equals_numpy(tmp_path, ti_cpu):
    """tests/data/two_stage.toml with stations: through the booster's burnout, the separation,
    the coast, the upper stage's burn and the fairing's jettison (9 s, every step, the whole
    flight in the window): the loads balance at every step on both backends (the separated and
    jettisoned bodies leave the stations, the upper stage's thruster is the thrust point) and the
    kernel's per-station columns equal numpy's to 1e-9."""
    setup = api.make_setup(
        _two_stage_with_stations(tmp_path), n_members=2, seed=np.array([5, 6], dtype=np.uint64), duration=9.0,
        turbulence="milspec", history_members=[0, 1], decimation=1, stop_at_burnout=False,
        window_start_q_dyn_pa=0.0, window_end_q_dyn_pa=0.0, window_stage_settle_s=0.0,
    )  # fmt: skip
    rn, rk = api.run(setup, backend="numpy"), api.run(setup, backend="taichi")
    assert (rn.summary["t_separation_1"] < 8.0).all() and np.isfinite(rn.summary["t_jettison_fairing"]).all()
    for r in (rn, rk):
        _check_balance(r.history, 4.0, min_rows=0.5)
    cols = [c for c in rn.summary.columns if c.startswith("lds_")]
    a, b = rk.summary[cols].to_numpy(float), rn.summary[cols].to_numpy(float)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    scale = np.nanmax(np.abs(b), axis=0, initial=0.0)
    assert np.all(np.abs(np.nan_to_num(a - b)) <= 1e-9 * np.maximum(scale, 1e-300))
