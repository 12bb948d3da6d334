"""Per-member runtime constants (issue 15): kernel vs numpy parity, and the lookup's semantics.

The reference launcher with its TVC gains and limits, thruster Isp, position, thrust scale and
misalignment, tank radius, a body's mass, centre of mass and inertia dispersed per member;
every summary value and history sample of the kernel agrees with the numpy reference to 1e-9
(the style of tests/test_parity_simulation.py).
"""

import numpy as np
import pytest
from test_parity_simulation import assert_runs_agree

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.core.setup import make_members

N = 32


def _constants(n):
    g = np.random.default_rng(15)
    return {
        "gnc.kp": g.uniform(0.5, 0.9, n),
        "gnc.kd": g.uniform(0.4, 0.8, n),
        "gnc.max_angle": np.radians(g.uniform(3.0, 6.0, n)),
        "gnc.max_rate": np.radians(g.uniform(10.0, 20.0, n)),
        "thr0.isp": g.normal(280.0, 3.0, n),
        "thr0.scale": g.normal(1.0, 0.02, n),
        "thr0.mis_pitch": np.radians(g.normal(0.0, 0.2, n)),
        "thr0.mis_yaw": np.radians(g.normal(0.0, 0.2, n)),
        "thr0.x": g.normal(2.0, 0.05, n),
        "tank0.radius": g.uniform(1.3, 1.45, n),
        "body0.m": g.normal(7400.0, 200.0, n),
        "body1.com_x": g.normal(17.5, 0.1, n),
        "body2.Iyy": g.normal(17900.0, 500.0, n),
    }


def _setup(n=N, duration=12.0, constants=None, wind=api.DEFAULT_WIND):
    """The reference launcher's setup with per-member constants (tests/test_uq_dispersions.py
    reuses it with several wind profiles: ``wind`` a list)."""
    g = np.random.default_rng(3)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        k_sigma=g.uniform(0.7, 1.3, n),
        constants=_constants(n) if constants is None else constants,
    )
    return api.make_setup(
        wind=wind,
        members=members,
        duration=duration,
        turbulence="milspec",
        history_members=np.arange(0, n, 8),
        decimation=6,
        v0=(50.0, 0.0, 0.0),
        window_start_q_dyn_pa=0.0,  # the whole flight: the 12 s stay below the default 20 kPa
    )


def test_dispersed_names_are_compiled_in_and_checked():
    setup = _setup(n=4, duration=1.0)
    sys = S.build_system(setup)
    assert sys.disp.names == tuple(_constants(4))
    assert ("disp", "names", tuple(_constants(4))) in S.structure_key(sys)
    plain = S.build_system(_setup(n=4, duration=1.0, constants={}))
    assert S.structure_key(plain) != S.structure_key(sys)
    consts = S.runtime_constants(plain)
    assert consts["thr0.scale"] == 1.0 and consts["thr0.mis_pitch"] == 0.0 and consts["body0.m"] == 7400.0
    assert set(_constants(4)) <= set(S.dispersible_constants(plain))
    with pytest.raises(ValueError, match="earth.j2"):
        S.build_system(_setup(n=4, duration=1.0, constants={"earth.j2": np.zeros(4)}))
    # chunks carry their slice of the constants
    part = setup.members.take(slice(1, 3))
    np.testing.assert_array_equal(part.constants["thr0.isp"], setup.members.constants["thr0.isp"][1:3])
    assert "thr0.isp" in setup.members.to_dict()


def test_numpy_reads_the_member_values():
    # a member whose constants equal the shared ones flies exactly as an undispersed member
    shared = S.runtime_constants(S.build_system(_setup(n=2, duration=1.0, constants={})))
    c = {k: np.array([shared[k], v[0]]) for k, v in _constants(2).items()}
    disp = api.run(_setup(n=2, duration=3.0, constants=c), backend="numpy").summary
    plain = api.run(_setup(n=2, duration=3.0, constants={}), backend="numpy").summary
    num = [k for k in plain.select_dtypes("number").columns if k in disp]
    np.testing.assert_array_equal(disp[num].iloc[0].to_numpy(), plain[num].iloc[0].to_numpy())
    assert disp["mass_end"].iloc[1] != plain["mass_end"].iloc[1]


@pytest.fixture(scope="module")
def pair(ti_cpu):
    from taichi_launch.kernels.backend import Session

    setup = _setup()
    return setup, api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=Session("cpu"))


@pytest.mark.slow
def test_kernel_matches_numpy_with_dispersed_constants(pair):
    _, ref, ker = pair
    assert_runs_agree(ref, ker)
    # the dispersion matters: the spread of the peaks is real
    assert ref.summary["q_alpha_tot_max"].std() > 0 and ref.summary["mass_end"].std() > 0


def test_member_bodies_are_each_members_own_and_read_only():
    """member_bodies keeps its last answer (issue 30): asked again for the same System and
    members it gives the same arrays, read-only; for other members (another body0.m) their own."""
    setup = _setup(n=2, duration=1.0, constants={"body0.m": np.array([7000.0, 7800.0])})
    sys = S.build_system(setup)
    m, _, _ = S.member_bodies(sys, setup.members)
    assert S.member_bodies(sys, setup.members)[0] is m and not m.flags.writeable
    np.testing.assert_array_equal(m[:, 0], np.array([7000.0, 7800.0]) * setup.members.body_mass_scale)
    other = _setup(n=2, duration=1.0, constants={"body0.m": np.array([6000.0, 6500.0])})
    m2 = S.member_bodies(sys, other.members)[0]
    np.testing.assert_array_equal(m2[:, 0], np.array([6000.0, 6500.0]) * other.members.body_mass_scale)
    np.testing.assert_array_equal(S.member_bodies(sys, setup.members)[0], m)  # back to the first


def test_aero_model_constants_are_each_members_own_and_read_only():
    """aero_model keeps its last answer (issue 30, as member_bodies): the same System and
    members give the same read-only constants; other members (another aero.mrp_x) their own,
    and the first members theirs again. Each member's column is the value it was given."""

    def setup(mrp_x):
        members = make_members(2, constants={"aero.mrp_x": np.asarray(mrp_x, dtype=float)})
        return api.make_setup(members=members, duration=1.0)

    first = setup([10.0, 11.0])
    sys = S.build_system(first)
    spec, consts = S.aero_model(sys, first.members)
    j = list(S.runtime_constants(sys)).index("aero.mrp_x")
    assert S.aero_model(sys, first.members)[1] is consts and not consts.flags.writeable
    np.testing.assert_array_equal(consts[:, j], [10.0, 11.0])
    other = setup([12.0, 13.0])
    np.testing.assert_array_equal(S.aero_model(sys, other.members)[1][:, j], [12.0, 13.0])
    np.testing.assert_array_equal(S.aero_model(sys, first.members)[1][:, j], [10.0, 11.0])
    shared = S.aero_model(sys)[1]  # no members: the System's values, (K,)
    assert shared.shape == (len(S.runtime_constants(sys)),) and shared[j] == sys.aero.mrp_B[0]
