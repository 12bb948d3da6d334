"""Stage-selected N-dimensional aero contributions: the ``[[aero]]`` key ``stages`` (issue 14).

The two-stage test vehicle (tests/data/two_stage.toml) without its sparse table, with two
contributions from the sounding rocket's tables (data/aero): the fins on the booster
(``stages = [1]``) and the body on the upper stage (``stages = [2]``):

* numpy: the recorded aero force and moment are the fins' alone before the separation and the
  body's alone from the first step after it, each checked against reference.aero.model_loads of
  a model built from that one contribution (without ``stages``) at the recorded flight
  condition, body rates and centre of mass;
* the clamp flag: a contribution that is off does not raise it (numpy, a grid edge only the
  inactive contribution reaches), and a probe kernel of model_loads matches numpy on random
  stages (loads and clamp masks);
* kernel vs numpy on a small staged campaign (a local-flow booster contribution, an all-stages
  one, a dispersed contribution scale): statuses and event times identical, every summary value
  and history sample to 1e-9 relative (one compile for the module);
* ``stages`` listing every stage flies bit-identically to no ``stages`` key (numpy);
* bad ``stages`` values are one-line InputErrors naming the file and the key.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from conftest import write_edited
from test_parity_simulation import _close  # 1e-9 relative, or of the column's scale near zero

from taichi_launch import api
from taichi_launch.batch import config as campaign_config
from taichi_launch.core import system as S
from taichi_launch.errors import InputError
from taichi_launch.inputs.aero_csv import VARIABLES
from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.kernels import aero as ka
from taichi_launch.reference import aero, quaternion, simulation

HERE = Path(__file__).parent
TWO_STAGE = HERE / "data" / "two_stage.toml"
AERO_DIR = HERE.parent / "data" / "aero"
FINS = AERO_DIR / "sounding_rocket_fins.csv"
BODY = AERO_DIR / "sounding_rocket_body.csv"
PROTUBERANCES = AERO_DIR / "sounding_rocket_protuberances.csv"
F1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
_SPARSE = 'aero_table = "../../data/aero/tiny.csv"\n'


def _contribution(name, table, mrp, stages=None, extra=""):
    line = "" if stages is None else f"stages = {stages}\n"
    return (
        f'\n[[aero]]\nname = "{name}"\naxes = "missile"\ntable = "{table}"\n'
        f"moment_reference_point_m = [{mrp}, 0.0, 0.0]\nreference_length_m = 0.36\n{line}{extra}"
    )


def _vehicle(tmp: Path, name: str, contributions: str, edits=()) -> Path:
    """The two-stage vehicle without its sparse table, with these [[aero]] contributions."""
    text = TWO_STAGE.read_text()
    assert _SPARSE in text
    text = text.replace(_SPARSE, "").replace("\n[[stage]]", contributions + "\n[[stage]]", 1)
    return write_edited(tmp / f"{name}.toml", text, edits)


#: fins on the booster, body on the upper stage
SELECTED = _contribution("booster_fins", FINS, 0.3, "[1]") + _contribution("upper_body", BODY, 4.0, "[2]")
#: the parity vehicle: the fins looked up at their own airflow, plus an all-stages drag increment
PARITY = (
    _contribution("booster_fins", FINS, 0.3, "[1]", "local_flow = true\n")
    + _contribution("upper_body", BODY, 4.0, "[2]")
    + f'\n[[aero]]\nname = "lugs"\naxes = "wind"\ntable = "{PROTUBERANCES}"\n'
    "moment_reference_point_m = [2.0, 0.0, 0.0]\nreference_length_m = 0.36\n"
)

EXTRA = (
    (S.Column("stage_now", "state", "stage", None, "-"),)
    + tuple(S.Column(f"m_tank_{j}", "state", "m_tank", j, "kg") for j in range(2))
    + tuple(S.Column(f"attached_{b}", "state", "attached", b, "-") for b in range(4))
    + tuple(S.Column(f"vair_{c}", "env", "v_air_B", j, "m/s") for j, c in enumerate("xyz"))
    + (S.Column("sound", "env", "a", None, "m/s"), S.Column("density", "env", "rho", None, "kg/m^3"))
)


@pytest.fixture(scope="module")
def vehicles(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("aero_stages")
    return {"selected": _vehicle(tmp, "selected", SELECTED), "parity": _vehicle(tmp, "parity", PARITY)}


@pytest.fixture(scope="module")
def flight(vehicles):
    setup = api.make_setup(
        vehicles["selected"], n_members=1, seed=1, duration=8.5, turbulence="off", history_members=[0],
        decimation=1, stop_at_burnout=False,
    )  # fmt: skip
    with S.extended(history=EXTRA):
        res = api.run(setup, backend="numpy")
    return setup, res


def _alone(contribution, v_rel, w_air, a, rho, h, r_cm, cx, cn):
    """model_loads of a model built from this one contribution, with every stage (no `stages`)."""
    m = aero.build_model([dataclasses.replace(contribution, stages=())])
    spec = aero.resolve(m.spec, tuple(m.constants))
    consts = np.fromiter(m.constants.values(), float)
    ones = np.ones(len(v_rel), dtype=np.int64)
    return aero.model_loads(spec, m.axes_tab, m.values, consts, v_rel, w_air, a, rho, h, r_cm, cx, cn, ones)


def test_loader_and_spec_carry_the_stages(vehicles):
    v = load_vehicle(vehicles["selected"])
    assert [c.stages for c in v.aero_contributions] == [(1,), (2,)]
    assert v.aero_path is None and v.n_stages == 2
    spec = aero.build_model(v.aero_contributions).spec
    assert [c.stages for c in spec.contributions] == [(1,), (2,)]
    assert len(spec.axis_stages) == len(spec.axes) and set(spec.axis_stages) <= {(1,), (2,), (1, 2)}
    # the stages are part of the compiled structure: the same files without them differ
    same = S.build_system(api.make_setup(vehicles["selected"], n_members=1, duration=1.0))
    text = vehicles["selected"].read_text().replace("stages = [1]\n", "").replace("stages = [2]\n", "")
    plain = vehicles["selected"].with_name("plain.toml")
    plain.write_text(text)
    other = S.build_system(api.make_setup(plain, n_members=1, duration=1.0))
    assert S.structure_key(same) != S.structure_key(other)
    assert S.runtime_constants(same).keys() == S.runtime_constants(other).keys()


def test_each_stage_flies_its_own_contribution(flight):
    setup, res = flight
    h = res.history
    t_sep = float(res.summary["t_separation_1"].iloc[0])
    assert 6.0 < t_sep < 7.0
    t, stage = h.t.to_numpy(), h.stage_now.to_numpy()
    np.testing.assert_array_equal(stage, np.where(t < t_sep - 1e-9, 1, 2))
    sys = S.build_system(setup)
    n = len(h)
    members = setup.members.take(np.zeros(n, dtype=np.int64))
    m_tank = h[["m_tank_0", "m_tank_1"]].to_numpy()
    attached = h[[f"attached_{b}" for b in range(4)]].to_numpy().astype(np.int64)
    r_cm = simulation.mass_properties(sys, members, m_tank, attached)[1]
    v_rel = h[["vair_x", "vair_y", "vair_z"]].to_numpy() - h[["gust_u", "gust_v", "gust_w"]].to_numpy()
    q = h[["q_w", "q_x", "q_y", "q_z"]].to_numpy()
    w_I = h[["w_x", "w_y", "w_z"]].to_numpy()
    w_air = quaternion.rotate_i2b(q, w_I - np.array([0.0, 0.0, sys.earth.omega_e]))
    flow = (h.sound.to_numpy(), h.density.to_numpy(), h.altitude.to_numpy(), r_cm, members.cx_scale, members.cn_scale)
    fins, body = setup.vehicle.aero_contributions
    want = {1: _alone(fins, v_rel, w_air, *flow), 2: _alone(body, v_rel, w_air, *flow)}
    got = (h[["fa_x", "fa_y", "fa_z"]].to_numpy(), h[["ma_x", "ma_y", "ma_z"]].to_numpy())
    for k in (1, 2):
        sel = stage == k
        assert sel.sum() > 50
        for j in range(2):
            exp = want[k][j][sel]
            scale = np.abs(exp).max() + 1e-300  # of the vector (the roll moment is ~1e-6 N m)
            np.testing.assert_array_less(np.abs(got[j][sel] - exp) / scale, 1e-12)
        # the other contribution would have given a materially different axial force
        other = want[3 - k][0][sel, 0]
        assert np.abs(other - want[k][0][sel, 0]).max() > 0.2 * np.abs(want[k][0][sel, 0]).max()
    assert np.abs(want[1][0][stage == 1, 0]).max() > 10.0  # the check is not about zero forces


def test_inactive_contribution_raises_no_clamp_flag(vehicles, tmp_path):
    v = load_vehicle(vehicles["selected"])
    fins, body = v.aero_contributions
    # the upper stage's body table cut to Mach <= 0.5: its Mach axis is its own, and reached
    # only by it
    cut = _cut(body, body.table.grids[0] <= 0.5)
    m = aero.build_model([fins, cut])
    spec = aero.resolve(m.spec, tuple(m.constants))
    mach_axes = [k for k, (flow, var, _) in enumerate(spec.axes) if var == 0]
    assert sorted(spec.axis_stages[k] for k in mach_axes) == [(1,), (2,)]
    consts = np.fromiter(m.constants.values(), float)
    n = 4
    v_rel = np.tile([340.0, 0.0, 5.0], (n, 1))  # Mach 1 at a = 340 m/s: beyond the cut grid only
    stage = np.array([1, 2, 1, 2])
    args = (np.zeros((n, 3)), np.full(n, 340.0), np.full(n, 1.0), np.zeros(n), np.zeros((n, 3)), np.ones(n), np.ones(n))
    F, M, mask = aero.model_loads(spec, m.axes_tab, m.values, consts, v_rel, args[0], *args[1:], stage)
    bit = 1 << VARIABLES.index("mach")
    np.testing.assert_array_equal(mask & bit, np.where(stage == 2, bit, 0))
    # the loads of each member are those of its stage's contribution
    Ff, Mf, _ = _alone(fins, v_rel, *args)
    Fb, Mb, _ = _alone(cut, v_rel, *args)
    on1 = (stage == 1)[:, None]
    np.testing.assert_array_equal(F, np.where(on1, Ff, Fb))
    np.testing.assert_array_equal(M, np.where(on1, Mf, Mb))


def _cut(contribution, keep, stages=None):
    """The contribution with its table cut to the Mach levels ``keep`` (and other stages)."""
    t = contribution.table
    t = dataclasses.replace(t, grids=(t.grids[0][keep], *t.grids[1:]), values=t.values[keep])
    return dataclasses.replace(contribution, table=t, stages=contribution.stages if stages is None else stages)


def test_model_loads_kernel_parity_on_random_stages(ti_cpu, vehicles, rng):
    v = load_vehicle(vehicles["parity"])
    fins, body, lugs = v.aero_contributions
    # own Mach axes: the upper-stage body's cut to Mach <= 0.5, the lugs' (stages 1, 3) to >= 0.5
    contributions = [fins, _cut(body, body.table.grids[0] <= 0.5), _cut(lugs, lugs.table.grids[0] >= 0.5, (1, 3))]
    m = aero.build_model(contributions)
    spec = aero.resolve(m.spec, tuple(m.constants))
    consts = np.fromiter(m.constants.values(), float)
    axes, values = ka.model_fields(m)
    c = ka.Constants(consts)

    @ti.kernel
    def probe(v: V3, w: V3, a: F1, rho: F1, h: F1, rcm: V3, st: I1, F: V3, M: V3, mask: I1):
        for i in range(v.shape[0]):
            f, mm, k = ka.model_loads(spec, axes, values, c, v[i], w[i], a[i], rho[i], h[i], rcm[i], 1.0, 1.0, st[i], i)
            F[i], M[i], mask[i] = f, mm, k

    n = 2000
    vel = rng.normal(size=(n, 3)) * 30.0
    vel[:, 0] += rng.uniform(0.0, 1500.0, n)  # up to Mach ~ 4.5: past the cut grid and some of the others
    w = rng.normal(size=(n, 3)) * 0.5
    a, rho, h = np.full(n, 330.0), rng.uniform(0.1, 1.2, n), rng.uniform(0.0, 3e4, n)
    rcm = np.stack([rng.uniform(1.0, 3.0, n), np.zeros(n), np.zeros(n)], 1)
    stage = rng.integers(1, 4, n).astype(np.int32)
    F, M, mask = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, dtype=np.int32)
    probe(vel, w, a, rho, h, rcm, stage, F, M, mask)
    Fr, Mr, maskr = aero.model_loads(
        spec, m.axes_tab, m.values, consts, vel, w, a, rho, h, rcm, np.ones(n), np.ones(n), stage
    )
    for got, exp in ((F, Fr), (M, Mr)):
        scale = np.abs(exp).max(axis=1, keepdims=True) + 1e-300
        assert np.all(np.abs(got - exp) <= 1e-12 * scale), np.abs(got - exp).max()
    np.testing.assert_array_equal(mask, maskr)
    bit = 1 << VARIABLES.index("mach")
    fast = vel[:, 0] > 1.2 * 330.0
    # every stage differs: 2 flies the body only, 3 the lugs only, 1 the fins and the lugs
    for k in (1, 2, 3):
        assert (np.abs(Fr[stage == k]).max(axis=1) > 0).all()
    assert ((maskr & bit)[fast & (stage == 2)] == bit).all()  # the cut body's Mach axis
    assert ((maskr & bit)[(vel[:, 0] < 1.9 * 330.0) & (stage != 2)] == 0).any()
    # below the lugs' first Mach level (0.5) only stages 1 and 3, where the lugs act, are clamped
    slow = np.linalg.norm(vel, axis=1) < 0.45 * 330.0
    assert (slow & (stage == 2)).sum() > 10 and ((maskr & bit)[slow & (stage == 2)] == 0).all()
    assert ((maskr & bit)[slow & (stage != 2)] == bit).all()


CAMPAIGN = """[campaign]
name = "aero_stages"
kind = "montecarlo"
members = 6
seed = 14

[vehicle]
file = "{vehicle}"

[turbulence]
model = "milspec"
seed = "per_member"

[simulation]
duration_s = 8.5
stop_at_burnout = false

[outputs]
history_members = 2

[dispersions]
thrust_scale = {{ dist = "uniform", min = 0.95, max = 1.05 }}
vehicle.aero.upper_body.scale = {{ dist = "uniform", min = 0.8, max = 1.2 }}
vehicle.aero.booster_fins.scale = {{ dist = "uniform", min = 0.8, max = 1.2 }}
"""


@pytest.fixture(scope="module")
def parity(ti_cpu, vehicles, tmp_path_factory):
    from taichi_launch.kernels.backend import Session

    p = tmp_path_factory.mktemp("camp") / "c.toml"
    p.write_text(CAMPAIGN.format(vehicle=vehicles["parity"]))
    setup = campaign_config.load_campaign(p).setup()
    return api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=Session("cpu"))


def test_kernel_matches_numpy_with_stage_selected_contributions(parity):
    ref, ker = parity
    s, k = ref.summary, ker.summary
    assert list(k["status"]) == list(s["status"])
    for col in ("stage_end", "phase_end", "t_ignition_2", "t_burnout_2", "t_separation_1", "t_jettison_fairing"):
        np.testing.assert_array_equal(k[col].to_numpy(), s[col].to_numpy(), err_msg=col)
    assert (s["stage_end"] == 2).all() and s["t_separation_1"].nunique() > 1
    for col in s.select_dtypes("number").columns:
        ok = _close(k[col], s[col])
        assert ok.all(), (col, k[col][~ok].head(), s[col][~ok].head())
    assert len(ker.history) == len(ref.history) > 0
    for col in ref.history.select_dtypes("number").columns:
        ok = _close(ker.history[col], ref.history[col])
        assert ok.all(), (col, ker.history[col][~ok].head(), ref.history[col][~ok].head())


def test_stages_listing_every_stage_is_bit_identical_to_none(tmp_path):
    runs = []
    for name, stages in (("none", None), ("all", "[2, 1]")):
        path = _vehicle(tmp_path, name, _contribution("body", BODY, 4.0, stages))
        setup = api.make_setup(
            path, n_members=2, seed=3, duration=7.5, history_members=[0, 1], stop_at_burnout=False
        )  # fmt: skip
        runs.append(api.run(setup, backend="numpy"))
    a, b = runs
    assert (a.summary["stage_end"] == 2).all()
    for x, y in ((a.summary, b.summary), (a.history, b.history)):
        assert list(x.columns) == list(y.columns)
        for col in x.columns:
            np.testing.assert_array_equal(x[col].to_numpy(), y[col].to_numpy(), err_msg=col)


BAD_STAGES = {
    "empty": ("[]", "a non-empty list"),
    "zero": ("[0]", "stage numbers 1..2"),
    "beyond the last stage": ("[3]", "stage numbers 1..2"),
    "repeated": ("[1, 1]", "distinct"),
    "a string": ('"1"', "a non-empty list"),
    "a float": ("[1.0]", "integers"),
    "a bool": ("[true]", "integers"),
}


@pytest.mark.parametrize("case", list(BAD_STAGES))
def test_bad_stages_are_one_line_errors(tmp_path, case):
    value, words = BAD_STAGES[case]
    path = _vehicle(tmp_path, "bad", _contribution("fins", FINS, 0.3) + _contribution("body", BODY, 4.0, value))
    with pytest.raises(InputError) as err:
        load_vehicle(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and err.value.column == "aero[1].stages", msg
    assert words in msg, msg


def test_stages_on_a_vehicle_without_stage_tables(tmp_path):
    text = (HERE.parent / "data" / "vehicles" / "sounding_rocket.toml").read_text()
    text = text.replace('table = "../aero/', f'table = "{AERO_DIR}/')
    ok = tmp_path / "one.toml"
    ok.write_text(text.replace("local_flow = true", "local_flow = true\nstages = [1]"))
    assert load_vehicle(ok).aero_contributions[1].stages == (1,)
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("local_flow = true", "local_flow = true\nstages = [2]"))
    with pytest.raises(InputError) as err:
        load_vehicle(bad)
    assert err.value.column == "aero[1].stages" and "1..1" in str(err.value)
