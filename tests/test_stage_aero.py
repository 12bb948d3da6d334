"""Per-stage aerodynamic configurations and dispersible stage events (issue 14).

The two-stage test vehicle (tests/data/two_stage.toml) with its upper stage given its own sparse
aero table (tests/data/tiny_upper.csv: three Mach levels, other coefficients), reference radius,
length and moment reference point:

* numpy: the recorded aero force and moment are those of the stage-1 configuration (tiny.csv,
  the [vehicle] geometry) before the separation and of the stage-2 one from the first step
  after it, each checked against reference.aero.coefficients / aero_loads of the table loaded
  on its own (not the stacked one) at the recorded flight condition and centre of mass;
* kernel vs numpy on a small campaign with the stage-2 geometry, the coast delay and a time
  separation dispersed by path: statuses and event times identical, every summary value and
  history sample to 1e-9 relative (one compile for the module);
* a dispersed coast delay moves the ignition by exactly that delay (and the thrust with it);
* bad files and bad dispersions are one-line InputErrors naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_parity_simulation import _close  # 1e-9 relative, or of the column's scale near zero
from test_staging import _variant  # the two-stage vehicle with text edits and an absolute aero path

from taichi_launch import api
from taichi_launch.batch import config as campaign_config
from taichi_launch.core import setup as setup_mod
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.aero_csv import load_aero_csv
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.reference import aero, simulation

HERE = Path(__file__).parent
TWO_STAGE = HERE / "data" / "two_stage.toml"
AERO = HERE.parent / "data" / "aero" / "tiny.csv"
UPPER = HERE / "data" / "tiny_upper.csv"
DT = 1.0 / 60.0
#: the upper stage's own configuration
R2, L2, MRP2 = 0.12, 2.0, (2.0, 0.0, 0.0)
UPPER_AERO = (
    f'aero_table = "{UPPER}"\nreference_radius_m = {R2}\nreference_length_m = {L2}\n'
    f"moment_reference_point_m = [{MRP2[0]}, {MRP2[1]}, {MRP2[2]}]\n"
)


_UPPER_EDIT = ('name = "upper"\nignition_delay_s = 0.7\n', 'name = "upper"\nignition_delay_s = 0.7\n' + UPPER_AERO)
_TIME_SEP = ('separation = { at = "burnout" }', 'separation = { at = "time", t_s = 6.2 }')

#: extra history columns: the current stage, each tank's propellant and each body's attached flag
EXTRA = (
    (S.Column("stage_now", "state", "stage", None, "-"),)
    + tuple(S.Column(f"m_tank_{j}", "state", "m_tank", j, "kg") for j in range(2))
    + tuple(S.Column(f"attached_{b}", "state", "attached", b, "-") for b in range(4))
)


@pytest.fixture(scope="module")
def vehicles(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stage_aero")
    return {"upper": _variant(tmp, "upper", _UPPER_EDIT), "timed": _variant(tmp, "timed", _UPPER_EDIT, _TIME_SEP)}


@pytest.fixture(scope="module")
def flight(vehicles):
    setup = api.make_setup(
        vehicles["upper"], n_members=1, seed=1, duration=9.0, turbulence="off", history_members=[0], decimation=1,
        stop_at_burnout=False,
    )  # fmt: skip
    with S.extended(history=EXTRA):
        res = api.run(setup, backend="numpy")
    return setup, res


def test_loader_reads_the_stage_configuration(vehicles):
    v = load_vehicle(vehicles["upper"])
    booster, upper = v.stages
    assert not booster.own_aero and upper.own_aero
    assert upper.aero_path == str(UPPER) and upper.l_ref_m == L2 and upper.radius_ref_m == R2
    np.testing.assert_array_equal(upper.mrp_B, MRP2)
    assert str(UPPER) in v.aero_files
    sys = S.build_system(api.make_setup(vehicles["upper"], n_members=1, duration=1.0))
    ae = sys.aero
    assert ae.n_conf == 2 and ae.stage_conf == (0, 1) and ae.conf[1][0] == 6
    assert ae.arrays()[1].shape == (12, 3)  # 2 x 6 rows, padded to the upper table's 3 Mach levels
    assert ae.geometry == {
        "stage2.a_ref": np.pi * R2 * R2, "stage2.l_ref": L2, "stage2.mrp_x": 2.0, "stage2.mrp_y": 0.0,
        "stage2.mrp_z": 0.0,
    }  # fmt: skip
    # an unstaged vehicle and a staged one without per-stage keys keep the one-configuration layout
    for path in (HERE.parent / "data" / "vehicles" / "reference_launcher.toml", TWO_STAGE):
        setup = api.make_setup(path, n_members=1, duration=1.0)
        one = S.build_system(setup).aero
        assert one.n_conf == 1 and one.stage_conf == () and one.geometry == {}
        assert one.table is setup.vehicle.aero


def test_aero_loads_switch_configuration_at_the_separation(flight):
    setup, res = flight
    h = res.history
    t_sep = float(res.summary["t_separation_1"].iloc[0])
    assert 6.5 < t_sep < 6.6
    t = h.t.to_numpy()
    stage = h.stage_now.to_numpy()
    np.testing.assert_array_equal(stage, np.where(t < t_sep - 1e-9, 1, 2))
    # the centre of mass of each sample from the mass model (recorded tanks and attached bodies)
    sys = S.build_system(setup)
    members = setup.members.take(np.zeros(len(h), dtype=np.int64))
    m_tank = h[["m_tank_0", "m_tank_1"]].to_numpy()
    attached = h[[f"attached_{b}" for b in range(4)]].to_numpy().astype(np.int64)
    r_cm = simulation.mass_properties(sys, members, m_tank, attached)[1]
    cond = [h[c].to_numpy() for c in ("mach", "alpha", "beta", "alpha_tot")]
    q = h.q_dyn.to_numpy()
    veh = setup.vehicle
    configs = {
        1: (load_aero_csv(AERO), veh.a_ref_m2, veh.l_ref_m, np.asarray(veh.mrp_B)),
        2: (load_aero_csv(UPPER), np.pi * R2 * R2, L2, np.asarray(MRP2)),
    }
    F_rec = h[["fa_x", "fa_y", "fa_z"]].to_numpy()
    M_rec = h[["ma_x", "ma_y", "ma_z"]].to_numpy()
    want = {}
    for k, (table, a_ref, l_ref, mrp) in configs.items():
        C, _ = aero.coefficients(*table.arrays(), *cond)
        want[k] = aero.aero_loads(C, q, a_ref, l_ref, mrp, r_cm)
    for k in (1, 2):
        sel = stage == k
        assert sel.sum() > 20
        for got, exp in ((F_rec, want[k][0]), (M_rec, want[k][1])):
            scale = np.abs(exp[sel]).max(axis=0) + 1e-300
            np.testing.assert_array_less(np.abs(got[sel] - exp[sel]) / scale, 1e-12)
    # the two configurations differ materially right after the separation
    after = np.flatnonzero(stage == 2)[:5]
    assert (np.abs(want[1][0][after, 0] - want[2][0][after, 0]) > 0.2 * np.abs(want[2][0][after, 0])).all()


def _campaign(tmp: Path, vehicle: Path, dispersions: str, members: int = 8, name: str = "c") -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(
        f"""[campaign]
name = "{name}"
kind = "montecarlo"
members = {members}
seed = 14

[vehicle]
file = "{vehicle}"

[turbulence]
model = "milspec"
seed = "per_member"

[simulation]
duration_s = 9.5
stop_at_burnout = false

[outputs]
history_members = 3

[dispersions]
{dispersions}
"""
    )
    return p


DISPERSED = """vehicle.stages.upper.reference_area_m2 = { dist = "uniform", min = 0.03, max = 0.06 }
vehicle.stages.upper.reference_length_m = { dist = "uniform", min = 1.5, max = 2.5 }
vehicle.stages.upper.moment_reference_point_m.0 = { dist = "uniform", min = 1.5, max = 2.5 }
vehicle.stages.upper.ignition_delay_s = { dist = "uniform", min = 0.2, max = 1.2 }
vehicle.stages.booster.separation.t_s = { dist = "uniform", min = 5.8, max = 6.4 }
vehicle.bodies.fairing.jettison.m = { dist = "uniform", min = 150.0, max = 600.0 }
thrust_scale = { dist = "uniform", min = 0.95, max = 1.05 }
"""


@pytest.fixture(scope="module")
def parity(ti_cpu, vehicles, tmp_path_factory):
    from taichi_launch.kernels.backend import Session

    camp = campaign_config.load_campaign(_campaign(tmp_path_factory.mktemp("camp"), vehicles["timed"], DISPERSED))
    setup = camp.setup()
    return camp, api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=Session("cpu"))


def test_dispersed_paths_map_onto_the_stage_constants(parity):
    camp, _, _ = parity
    c = camp.members().constants
    assert {"stage2.a_ref", "stage2.l_ref", "stage2.mrp_x", "stage2.delay", "stage1.sep_t_s"} <= set(c)
    assert np.ptp(c["stage2.delay"]) > 0.5 and (c["stage1.sep_t_s"] >= 5.8).all()
    assert ((c["jettison0.m"] >= 150.0) & (c["jettison0.m"] <= 600.0)).all()  # the fairing
    # each dispersed constant's column carries its unit, the event thresholds by their kind
    from taichi_launch.analysis import export

    units = {name: export.column_unit(name) for name in c}
    assert "?" not in units.values(), units
    assert (units["stage1.sep_t_s"], units["jettison0.m"], units["stage2.delay"]) == ("s", "m", "s")


def test_kernel_matches_numpy_with_per_stage_aero_and_dispersed_events(parity):
    camp, ref, ker = parity
    s, k = ref.summary, ker.summary
    assert list(k["status"]) == list(s["status"])
    for col in ("stage_end", "phase_end", "t_ignition_2", "t_burnout_2", "t_separation_1", "t_jettison_fairing"):
        np.testing.assert_array_equal(k[col].to_numpy(), s[col].to_numpy(), err_msg=col)
    assert (s["stage_end"] == 2).all() and s["t_separation_1"].nunique() > 1 and s["t_ignition_2"].nunique() > 1
    # the dispersed fairing altitude (150-600 m) drives its jettison time far more than the
    # thrust dispersion (+-5 %) does: later for a higher threshold (rank correlation)
    value = camp.members().constants["jettison0.m"]
    t_jet = s["t_jettison_fairing"].to_numpy()
    assert np.isfinite(t_jet).all() and len(set(t_jet)) > 4
    ranks = [np.argsort(np.argsort(x)) for x in (value, t_jet)]
    assert np.corrcoef(*ranks)[0, 1] > 0.8
    for col in s.select_dtypes("number").columns:
        ok = _close(k[col], s[col])
        assert ok.all(), (col, k[col][~ok].head(), s[col][~ok].head())
    assert len(ker.history) == len(ref.history) > 0
    for col in ref.history.select_dtypes("number").columns:
        ok = _close(ker.history[col], ref.history[col])
        assert ok.all(), (col, ker.history[col][~ok].head(), ref.history[col][~ok].head())


def test_dispersed_delay_moves_the_ignition_by_that_delay(vehicles):
    delays = np.array([0.2, 0.7, 1.5])
    members = setup_mod.make_members(3, constants={"stage2.delay": delays})
    setup = api.make_setup(
        vehicles["upper"], members=members, duration=9.5, turbulence="off", history_members=[0, 1, 2],
        decimation=1, stop_at_burnout=False,
    )  # fmt: skip
    res = api.run(setup, backend="numpy")
    s = res.summary
    t_sep = s["t_separation_1"].to_numpy()
    assert np.ptp(t_sep) == 0.0  # the delay does not touch stage 1
    np.testing.assert_allclose(s["t_ignition_2"].to_numpy() - t_sep, delays, rtol=0, atol=1e-12)
    for i, d in enumerate(delays):  # the thrust starts at the first step at or after the ignition
        h = res.history[res.history.member == i]
        t, thrust = h.t.to_numpy(), h.thrust.to_numpy()
        first = t[(t > t_sep[i]) & (thrust > 0.0)][0]
        assert t_sep[i] + d - 1e-9 <= first < t_sep[i] + d + DT + 1e-9


BAD_FILES = {
    "missing stage table": (
        (_UPPER_EDIT[0], _UPPER_EDIT[0] + 'aero_table = "no_such_table.csv"\n'),
        "stage[1].aero_table",
        "an existing aero table",
    ),
    "negative stage length": (
        (_UPPER_EDIT[0], _UPPER_EDIT[0] + "reference_length_m = -2.0\n"),
        "stage[1].reference_length_m",
        "> 0",
    ),
    "zero stage radius": (
        (_UPPER_EDIT[0], _UPPER_EDIT[0] + "reference_radius_m = 0.0\n"),
        "stage[1].reference_radius_m",
        "> 0",
    ),
    "aero keys on stage 1": (
        ('name = "booster"\n', 'name = "booster"\nreference_length_m = 3.0\n'),
        "stage[0].reference_length_m",
        "no aero keys on stage 1",
    ),
    "per-stage aero with [[aero]]": (
        (_UPPER_EDIT[0], _UPPER_EDIT[0] + "reference_length_m = 3.0\n"),
        "stage[1].reference_length_m",
        "no per-stage aero keys with [[aero]]",
    ),
    "duplicate stage names": (('name = "upper"\n', 'name = "booster"\n'), "stage[1].name", "a name not used"),
}
_DAMPING = HERE.parent / "data" / "aero" / "reference_launcher_damping.csv"
_ND = f'\n[[aero]]\nname = "damping"\ntable = "{_DAMPING}"\n'


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_stage_aero_files_are_one_line_errors(tmp_path, case):
    edit, key, words = BAD_FILES[case]
    path = _variant(tmp_path, "bad", edit)
    if "[[aero]]" in case:
        path.write_text(path.read_text().replace("[[stage]]", _ND + "\n[[stage]]", 1))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and err.value.column == key, msg
    assert words in msg, msg


BAD_DISPERSIONS = {
    "negative delay": (
        'vehicle.stages.upper.ignition_delay_s = { dist = "list", values = [0.5, -0.1] }',
        "dispersions.vehicle.stages.upper.ignition_delay_s",
        ">= 0.0",
    ),
    "time separation at 0": (
        'vehicle.stages.booster.separation.t_s = { dist = "list", values = [6.0, 0.0] }',
        "dispersions.vehicle.stages.booster.separation.t_s",
        "a separation time >",
    ),
    "negative stage area": (
        'vehicle.stages.upper.reference_area_m2 = { dist = "list", values = [0.05, -0.05] }',
        "dispersions.vehicle.stages.upper.reference_area_m2",
        "> 0.0",
    ),
    "inherited geometry is no path": (
        'vehicle.stages.booster.reference_area_m2 = { dist = "list", values = [0.05, 0.06] }',
        "dispersions.vehicle.stages.booster.reference_area_m2",
        "a dispersible path",
    ),
}


@pytest.mark.parametrize("case", list(BAD_DISPERSIONS))
def test_bad_stage_dispersions_are_one_line_errors(vehicles, tmp_path, case):
    line, key, words = BAD_DISPERSIONS[case]
    path = _campaign(tmp_path, vehicles["timed"], line, members=2)
    with pytest.raises(InputError) as err:
        campaign_config.load_campaign(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and err.value.column == key, msg
    assert words in msg, msg


def test_time_separations_out_of_order_per_member(tmp_path):
    """Three stages separating at times: a member whose stage-2 delay puts its ignition after
    its stage-2 separation time is refused (system.check_stage_times), naming the constant."""
    edits = (
        ('separation = { at = "burnout" }', 'separation = { at = "time", t_s = 5.0 }'),
        (
            'name = "upper"\nignition_delay_s = 0.7\n',
            'name = "upper"\nignition_delay_s = 0.7\nseparation = { at = "time", t_s = 6.0 }\n',
        ),
        ('name = "payload"\nstage = 2', 'name = "payload"\nstage = 3'),
    )
    path = _variant(tmp_path, "three", *edits)
    path.write_text(path.read_text() + '\n[[stage]]\nname = "third"\n')
    members = setup_mod.make_members(2, constants={"stage2.delay": np.array([0.7, 1.2])})
    with pytest.raises(ValueError, match=r"stage2.sep_t_s: a separation time > .*6.2 s for member 1"):
        S.build_system(api.make_setup(path, members=members, duration=1.0))
