"""The packed host transfers of the ensemble (issue 17, kernels.simulation.transfer_layout): every
state variable, member input and table goes through one flat float64 and one int32 buffer instead
of a from_numpy / to_numpy kernel per field. Checked bit for bit against the arrays themselves,
through Taichi's own per-field to_numpy: a random State (NaN, infinities, negative zero, every
int32 range) survives load and store_state; the uploaded tables and member inputs read back
equal. Only the transfer kernels compile here (not the ensemble step)."""

from pathlib import Path

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.core import system as S

TWO_STAGE = Path(__file__).parent / "data" / "two_stage.toml"


def _random_like(arr: np.ndarray, g: np.random.Generator) -> np.ndarray:
    if arr.dtype.kind == "i":  # int32 fields: the whole range
        return g.integers(-(2**31), 2**31, arr.shape).astype(arr.dtype)
    out = g.normal(0.0, 1e3, arr.shape) * 10.0 ** g.integers(-300, 300, arr.shape)
    special = np.array([np.nan, np.inf, -np.inf, -0.0, 5e-324])
    pick = g.random(arr.shape) < 0.05
    out[pick] = g.choice(special, int(pick.sum()))
    return out


@pytest.fixture(scope="module")
def loaded(ti_cpu):
    from taichi_launch.kernels.simulation import Ensemble

    setup = api.make_setup(TWO_STAGE, n_members=5, seed=np.arange(5, dtype=np.uint64) + 3, duration=1.0)
    sys = S.build_system(setup)
    state = S.initial_state(setup, sys)
    g = np.random.default_rng(17)
    kept = "env_max"  # one big variable left at its declared initial value: filled, not uploaded
    for v in S.STATE_VARS:
        if v.name != kept:
            setattr(state, v.name, _random_like(getattr(state, v.name), g))
    ens = Ensemble(sys, 64, 1, 4)
    ens.load(sys, setup.members, state, np.arange(1))
    back = S.empty_state(5, sys)
    ens.store_state(back)
    return sys, setup, state, ens, back


def test_every_state_variable_round_trips_bit_for_bit(loaded):
    sys, _, state, ens, back = loaded
    assert ens.big_vars and any(v.name == "env_max" for v in ens.big_vars)  # both paths are taken
    for v in S.STATE_VARS:
        want, got = getattr(state, v.name), getattr(back, v.name)
        assert got.shape == want.shape and got.dtype == want.dtype, v.name
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64), err_msg=v.name)  # bits


def test_padded_slots_are_stopped_with_an_identity_attitude(loaded):
    *_, ens, _ = loaded
    status, q = ens.status.to_numpy(), ens.q.to_numpy()
    assert (status[5:] == S.BURNOUT).all()
    np.testing.assert_array_equal(q[5:], np.tile([1.0, 0.0, 0.0, 0.0], (59, 1)))


def test_tables_constants_and_member_inputs_read_back_equal(loaded):
    from taichi_launch.kernels.simulation import MEMBER_SCALARS, tables

    sys, setup, _, ens, _ = loaded
    for name, (arr, _) in tables(sys).items():
        np.testing.assert_array_equal(ens.tab[name].to_numpy(), arr, err_msg=name)
    np.testing.assert_array_equal(ens.c.to_numpy(), list(S.runtime_constants(sys).values()))
    par = ens.par.to_numpy()
    np.testing.assert_array_equal(par[:5], np.stack([getattr(setup.members, k) for k in MEMBER_SCALARS], axis=1))
    assert (par[5:] == 1.0).all()
    body_m, body_p, _ = S.member_bodies(sys, setup.members)
    nb = body_m.shape[1]
    np.testing.assert_array_equal(ens.m_bodies.to_numpy()[:5, :nb], body_m)
    np.testing.assert_array_equal(ens.p_B.to_numpy()[:5, :nb], body_p)
    np.testing.assert_array_equal(ens.hslot.to_numpy()[:2], [0, -1])


def test_big_variables_left_out_start_at_init_and_untouched_ones_come_back_as_a_broadcast(loaded):
    """The backend's upload leaves the binned envelopes (73 kB a member) out of its partial State
    (kernels.backend.Session.run): the fields are filled with the declared value on the device,
    also over what an earlier load left there (the fixture's random env_min), and store_state
    returns a big variable still at that value on every member as a read-only broadcast (no
    download), one that differs anywhere as the members' rows."""
    sys, setup, state, ens, _ = loaded
    big = {v.name for v in ens.big_vars}
    assert np.isfinite(ens.env_min.to_numpy()[:5]).any()  # the earlier load's random values
    partial = S.initial_state(setup, sys, tuple(v.name for v in S.STATE_VARS if v.name not in big))
    ens.load(sys, setup.members, partial, np.arange(1))
    back = S.empty_state(5, sys)
    ens.store_state(back)
    for name in big:
        got = getattr(back, name)
        assert got.shape == getattr(state, name).shape and np.isnan(got).all(), name
        assert not got.flags.writeable and not any(got.strides), name  # a broadcast, not a download
    touched = S.initial_state(setup, sys, tuple(v.name for v in S.STATE_VARS if v.name != "env_max"))
    touched.env_min[3, 7, 2] = -1.5  # one element of one member off its init value
    ens.load(sys, setup.members, touched, np.arange(1))
    ens.store_state(back)
    assert back.env_min.flags.writeable and back.env_min[3, 7, 2] == -1.5
    assert np.isnan(np.delete(back.env_min.reshape(-1), np.ravel_multi_index((3, 7, 2), back.env_min.shape))).all()


def test_a_field_of_another_type_is_refused(ti_cpu):
    import taichi as ti

    from taichi_launch.kernels.simulation import transfer_layout

    with pytest.raises(TypeError, match="u64"):
        transfer_layout({"seed": ti.field(ti.u64, shape=4)})


@pytest.mark.slow
def test_sessions_share_one_ensemble_per_structure_and_a_reused_one_flies_like_numpy(ti_cpu):
    """The process's Ensembles by structure (kernels.backend._ENSEMBLES): a second Session and a
    setup of the same structure with other values (site, turbulence model's seed, members)
    reuse the built Ensemble (no new build), and that run equals the numpy reference (1e-9);
    a larger capacity builds a new one."""
    from test_parity_simulation import assert_runs_agree

    from taichi_launch.kernels.backend import Session

    first = api.make_setup(duration=2.0, n_members=5, seed=9)
    other = api.make_setup(duration=2.0, n_members=3, seed=5, lat_deg=10.0)
    s1, s2 = Session("cpu"), Session("cpu")
    api.run(first, backend="taichi", session=s1)
    ker = api.run(other, backend="taichi", session=s2)
    assert s2.timings["compiled"] == 0.0 and s2._ens is s1._ens
    assert_runs_agree(api.run(other, backend="numpy"), ker)
    big = api.make_setup(duration=0.5, n_members=s1._ens.n + 1, seed=9)
    api.run(big, backend="taichi", session=s2)
    assert s2.timings["compiled"] == 1.0 and s2._ens.n > s1._ens.n
