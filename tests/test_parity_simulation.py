"""Whole-simulation parity: the Taichi ensemble kernel against the numpy reference (issue 4).

Two configurations cover the compile-time variants and the edge cases:

A. reference launcher from rest on the pad, `thesis` turbulence, moderate wind, spherical
   altitude, improved attitude, TVC on; k_sigma, k_N, k_E dispersed (64 members, 20 s);
B. tiny vehicle at a high-latitude site, `milspec` turbulence, jet-stream wind, WGS-84 altitude,
   previous attitude scheme, interpolated atmosphere, no stop at burnout; thrust and Isp
   dispersed so that some members never lift off (ground contact), some burn out and fall back;
C. the 6-DOF options of issue 9: non-rotating Earth, point-mass gravity, another radius, given
   attitude (yaw, pitch, dispersed roll) and dispersed body rates, attitude inside RK4; an
   analysis window (opens at q_dyn >= 300 Pa, closes after 7 s);
D. an unpowered tumbling brick (no tank, no thruster) with aero, given quaternion and rates;
E. (issue 13) the sounding rocket: N-D tables in missile and wind axes, Mach bands, rate
   damping, fins at their local airflow, aero factors dispersed per member; F. the sparse table
   plus an N-D damping contribution.

Every per-member summary value and every recorded history sample agrees to 1e-9 relative
(near zero: 1e-9 of the column's largest magnitude); statuses are identical. Measured: worst
1.3e-11 (B, gust_v), typically 1e-14. Batch split, window length and thread
count do not change the kernel's results (bit-identical).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import DATA

from taichi_launch import api
from taichi_launch.kernels.backend import Session

pytestmark = pytest.mark.slow  # compiles whole-simulation kernels

N = 64


def _setup_a(n=N, duration=20.0):
    g = np.random.default_rng(1)
    return api.make_setup(
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=duration,
        window_start_q_dyn_pa=0.0,  # the whole flight: these runs stay below 20 kPa
        turbulence="thesis",
        k_sigma=g.uniform(0.7, 1.3, n),
        k_n=g.uniform(0.5, 1.5, n),
        k_e=g.uniform(0.5, 1.5, n),
        history_members=np.arange(0, n, 8),
        decimation=5,
    )


def _setup_b(n=N, duration=20.0):
    g = np.random.default_rng(2)
    thrust_scale = np.where(np.arange(n) % 8 == 0, 0.3, g.uniform(0.9, 1.1, n))
    isp_scale = np.where(np.arange(n) % 8 == 1, 0.05, 1.0)
    return api.make_setup(
        DATA / "vehicles" / "tiny_test_vehicle.toml",
        DATA / "wind" / "jetstream_ned.csv",
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=duration,
        window_start_q_dyn_pa=0.0,  # the whole flight: these runs stay below 20 kPa
        turbulence="milspec",
        altitude_model="wgs84",
        attitude_scheme="previous",
        atmosphere_interpolate=True,
        stop_at_burnout=False,
        hold_down=False,  # the underpowered members sink and impact (edge cases); test_pad holds them
        lat_deg=67.9,
        lon_deg=21.1,
        h_m=330.0,
        azimuth_deg=30.0,
        k_sigma=g.uniform(0.7, 1.3, n),
        k_n=g.uniform(0.5, 1.5, n),
        k_e=g.uniform(0.5, 1.5, n),
        thrust_scale=thrust_scale,
        isp_scale=isp_scale,
        history_members=np.arange(0, n, 4),
        decimation=3,
    )


def _setup_c(n=32, duration=8.0):
    """New 6-DOF options: non-rotating Earth, point-mass gravity, another radius, given yaw,
    pitch, roll and body rates (inertial), milspec turbulence, the reference launcher."""
    g = np.random.default_rng(3)
    return api.make_setup(
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=duration,
        turbulence="milspec",
        window_start_q_dyn_pa=300.0,
        window_end_time_s=7.0,
        omega_e=0.0,
        j2=0.0,
        earth_radius_m=6371e3,
        yaw_deg=10.0,
        elevation_deg=85.0,
        roll_deg=g.uniform(-30, 30, n),
        w0_deg_s=g.normal(0, 3, (n, 3)),
        w0_frame="body",
        earth_relative=False,
        v0=(30.0, 0.0, 0.0),
        k_sigma=g.uniform(0.7, 1.3, n),
        history_members=np.arange(0, n, 4),
        decimation=4,
    )


def _setup_d(n=16, duration=10.0):
    """An unpowered tumbling brick (no tank, no thruster) with aero on, dropped at 5 km."""
    g = np.random.default_rng(4)
    return api.make_setup(
        Path(__file__).parent / "data" / "brick.toml",
        DATA / "wind" / "moderate_ned.csv",
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=duration,
        window_start_q_dyn_pa=0.0,  # the whole flight: these runs stay below 20 kPa
        h_m=5000.0,
        ground_m=0.0,
        w0_deg_s=g.normal(0, 20, (n, 3)),
        w0_frame="body",
        q0=[0.5, 0.5, 0.5, 0.5],
        v0=(0.0, 50.0, 0.0),
        v0_frame="ned",
        history_members=np.arange(0, n, 4),
        decimation=2,
    )


def _setup_e(n=32, duration=12.0):
    """Issue 13: the unguided sounding rocket from rail exit - N-D missile-convention body with
    Mach bands and damping, fins at their own (local) airflow with roll damping, a wind-axis
    drag increment - through transonic; milspec turbulence, cx/cn scales dispersed."""
    from taichi_launch.core.setup import make_members

    g = np.random.default_rng(5)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        cx_scale=g.uniform(0.9, 1.1, n),
        cn_scale=g.uniform(0.9, 1.1, n),
        k_sigma=g.uniform(0.7, 1.3, n),
        constants={  # the aero model's factors, per member (issue 15's mechanism)
            "aero.fins.scale": g.uniform(0.8, 1.2, n),
            "aero.body.band1_cn": g.uniform(0.8, 1.2, n),
            "aero.body.band2_cm": g.uniform(0.8, 1.2, n),
        },
    )
    return api.make_setup(
        DATA / "vehicles" / "sounding_rocket.toml",
        DATA / "wind" / "jetstream_ned.csv",
        members=members,
        duration=duration,
        window_start_q_dyn_pa=0.0,  # the whole flight: these runs stay below 20 kPa
        turbulence="milspec",
        elevation_deg=84.0,
        v0=(30.0, 0.0, 0.0),
        w0_deg_s=g.normal(0, 5, (n, 3)),
        w0_frame="body",
        history_members=np.arange(0, n, 4),
        decimation=3,
    )


def _setup_f(n=16, duration=6.0):
    """Issue 13: the sparse table and an N-D contribution together - the reference launcher's
    sparse table plus its slender-body damping (a body-axis N-D table over Mach), TVC on."""
    g = np.random.default_rng(6)
    return api.make_setup(
        Path(__file__).parent / "data" / "launcher_sparse_plus_damping.toml",
        n_members=n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        duration=duration,
        window_start_q_dyn_pa=0.0,  # the whole flight: these runs stay below 20 kPa
        turbulence="thesis",
        w0_deg_s=g.normal(0, 2, (n, 3)),
        w0_frame="body",
        v0=(20.0, 0.0, 0.0),
        history_members=np.arange(0, n, 4),
        decimation=4,
    )


_SETUPS = {"A": _setup_a, "B": _setup_b, "C": _setup_c, "D": _setup_d, "E": _setup_e, "F": _setup_f}


@pytest.fixture(scope="module")
def session(ti_cpu):
    return Session("cpu")


@pytest.fixture(scope="module", params=list(_SETUPS))
def pair(request, session):
    setup = _SETUPS[request.param]()
    return (request.param, setup, api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=session))


def _close(a, b, rel=1e-9):
    """|a - b| <= 1e-9 |b|, or 1e-9 of the column's largest |b| where b is near zero.

    "Near zero" is relative to the quantity's own scale: a lateral force of 250 N on a flight
    whose F_y reaches 50 kN is near zero, and its last digits are set by the rounding of a
    cancellation (transcendentals differ by an ulp between numpy's SIMD routines and libm).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    both_nan = np.isnan(a) & np.isnan(b)
    scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 0.0
    return both_nan | (np.abs(a - b) <= rel * np.maximum(np.abs(b), scale))


def assert_runs_agree(ref, ker):
    """Statuses identical, every numeric summary value and history sample of the kernel's run
    ``ker`` within _close of the numpy run ``ref`` (used by other parity tests too)."""
    assert list(ker.summary["status"]) == list(ref.summary["status"])
    for col in ref.summary.select_dtypes("number").columns:
        ok = _close(ker.summary[col], ref.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref.summary[col][~ok].head())
    assert_histories_agree(ref.history, ker.history)


def assert_histories_agree(ref, ker):
    """Every numeric history sample of ``ker`` within _close of ``ref`` (DataFrames). The base
    station's section loads (issue 28) are the loads-balance residual, zero up to the rounding of
    sums of the size of the thrust: compared on that scale (the running loads' own parity and
    balance: tests/test_running_loads.py)."""
    assert len(ker) == len(ref) > 0
    force = float(np.nanmax(np.abs(ref["thrust"]))) + float(np.nanmax(np.abs(ref["fa_x"])))
    residual = {"V_base_y": force, "V_base_z": force, "M_base_y": force * 30.0, "M_base_z": force * 30.0}
    for col in ref.select_dtypes("number").columns:
        if col in residual:
            a, b = ker[col].to_numpy(float), ref[col].to_numpy(float)
            assert np.array_equal(np.isnan(a), np.isnan(b)), col
            assert np.all(np.abs(np.nan_to_num(a - b)) <= 1e-9 * residual[col]), col
            continue
        ok = _close(ker[col], ref[col])
        assert ok.all(), (col, ker[col][~ok].head(), ref[col][~ok].head())


def test_statuses_identical(pair):
    name, setup, ref, ker = pair
    assert list(ker.summary["status"]) == list(ref.summary["status"])
    if name == "B":  # the edge cases really happen
        assert (ref.summary["status"] == "impact").sum() >= N // 8


def test_every_summary_value_agrees(pair):
    _, _, ref, ker = pair
    num = ref.summary.select_dtypes("number").columns
    for col in num:
        ok = _close(ker.summary[col], ref.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref.summary[col][~ok].head())


def test_every_history_sample_agrees(pair):
    _, setup, ref, ker = pair
    assert len(ker.history) == len(ref.history) > 0
    assert set(ker.history["member"]) == set(setup.history_members)
    assert_histories_agree(ref.history, ker.history)


def test_results_do_not_depend_on_batch_split_or_window(session):
    setup = _setup_a(duration=6.0)
    whole = api.run(setup, backend="taichi", session=session).summary
    first = api.run(setup.with_members(setup.members.take(np.arange(0, 40))), backend="taichi", session=session).summary
    second = api.run(
        setup.with_members(setup.members.take(np.arange(40, N))), backend="taichi", session=session
    ).summary
    assert list(second["member"]) == list(range(40, N))  # chunks keep global member numbers
    split = pd.concat([first, second], ignore_index=True)
    assert split.equals(whole)
    ref_hist = api.run(setup, backend="taichi", session=session).history
    default = session.window_samples
    session.window_samples = 7  # same compiled kernel, 7-sample windows
    try:
        again = api.run(setup, backend="taichi", session=session)
    finally:
        session.window_samples = default
    assert again.summary.equals(whole)
    assert again.history.equals(ref_hist)


_THREADS = r"""
import json, sys
import numpy as np
from taichi_launch.kernels import runtime
runtime.init("cpu", cpu_max_num_threads=1)
sys.path.insert(0, sys.argv[1])
from test_parity_simulation import _setup_a
from taichi_launch import api
s = api.run(_setup_a(duration=6.0), backend="taichi").summary
print(json.dumps(s.select_dtypes("number").to_numpy().tolist()))
"""


def test_results_do_not_depend_on_thread_count(session, tmp_path):
    here = str(__import__("pathlib").Path(__file__).parent)
    out = subprocess.run(
        [sys.executable, "-c", _THREADS, here], capture_output=True, text=True, check=True, timeout=600
    )
    one_thread = np.array(json.loads(out.stdout.strip().splitlines()[-1]))
    many = api.run(_setup_a(duration=6.0), backend="taichi", session=session).summary
    assert np.array_equal(one_thread, many.select_dtypes("number").to_numpy(), equal_nan=True)


def test_unknown_or_missing_arch_is_a_clear_error():
    from taichi_launch.kernels import runtime

    with pytest.raises(ValueError, match="unknown Taichi arch"):
        runtime.init("tpu")
