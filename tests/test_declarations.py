"""The data declarations of taichi_launch.core.system drive both backends (issue 8).

A fabricated state variable (the time integral of q_dyn) and a fabricated history column are
declared through ``system.extended`` alone - no code in either backend - and appear, filled
in and equal, in the numpy and the Taichi results; the value equals an independent sum over the
full-rate history.
"""

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.core import system
from taichi_launch.core.system import Column, Var

pytestmark = pytest.mark.slow  # compiles a whole-simulation kernel


def _setup():
    return api.make_setup(
        n_members=6,
        seed=np.arange(6) + 3,
        duration=3.0,
        decimation=1,
        v0=(60.0, 0.0, 0.0),
        k_sigma=np.linspace(0.7, 1.3, 6),
        history_members=np.arange(6),
    )


@pytest.fixture(scope="module")
def both(ti_cpu):
    from taichi_launch.kernels.backend import Session

    extra_var = Var("q_dyn_impulse", 0, "f64", "Pa s", "time integral of q_dyn", integral_of="q_dyn", summary=True)
    extra_col = Column("q_dyn_impulse", "state", "q_dyn_impulse", None, "Pa s")
    with system.extended(state_vars=(extra_var,), history=(extra_col,)):
        setup = _setup()
        ref = api.run(setup, backend="numpy")
        ker = api.run(setup, backend="taichi", session=Session("cpu"))
    return setup, ref, ker


def test_declared_variable_reaches_both_backends(both):
    setup, ref, ker = both
    for res in (ref, ker):
        assert "q_dyn_impulse_end" in res.summary
        assert "q_dyn_impulse" in res.history
        assert (res.summary["q_dyn_impulse_end"] > 0).all()
    np.testing.assert_allclose(ker.summary["q_dyn_impulse_end"], ref.summary["q_dyn_impulse_end"], rtol=1e-9)
    np.testing.assert_allclose(
        ker.history["q_dyn_impulse"],
        ref.history["q_dyn_impulse"],
        rtol=1e-9,
        atol=1e-9 * ref.history["q_dyn_impulse"].abs().max(),
    )


def test_declared_integral_equals_the_sum_over_the_history(both):
    setup, ref, _ = both
    dt = setup.dt
    for m, h in ref.history.groupby("member"):
        # the state at sample k holds the integral over steps 0..k-1 (rectangle rule, eq. of
        # the declaration); the end value adds the last sample's step (t = duration included)
        impulse = h["q_dyn_impulse"].to_numpy()
        np.testing.assert_allclose(impulse[1:], np.cumsum(h["q_dyn"].to_numpy())[:-1] * dt, rtol=1e-12)
        end = ref.summary.loc[ref.summary.member == m, "q_dyn_impulse_end"].iloc[0]
        assert end == pytest.approx(h["q_dyn"].sum() * dt, rel=1e-12)


def test_declarations_are_restored_and_checked():
    assert "q_dyn_impulse" not in {v.name for v in system.STATE_VARS}
    assert "q_dyn_impulse" not in system.HISTORY_COLUMNS
    with pytest.raises(ValueError, match="integral_of"):
        with system.extended(state_vars=(Var("x", 0, "f64", "-", "", integral_of="nope"),)):
            pass
    with pytest.raises(ValueError, match="unique"):
        with system.extended(state_vars=(Var("r_I", 3, "f64", "m", ""),)):
            pass
