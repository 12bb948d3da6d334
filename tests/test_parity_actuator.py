"""Parity (issue 28 item 4): the Taichi twins of the actuator and the load-relief term against
the numpy reference, the kernel's step response against the analytic one, and the whole
simulation with load relief and the second-order actuator on (dispersed gains and actuator
parameters, limits hit): every summary value and history sample to 1e-9."""

from pathlib import Path

import numpy as np
import pytest
import taichi as ti
from test_actuator import ACTUATOR, _vehicle, analytic_step
from test_parity_simulation import assert_runs_agree

from taichi_launch import api
from taichi_launch.core.setup import make_members
from taichi_launch.kernels import actuator as ka
from taichi_launch.kernels import guidance as kg
from taichi_launch.kernels.backend import Session
from taichi_launch.reference import actuator as ra
from taichi_launch.reference import guidance as rg

RTOL = 1e-12
CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns"


@ti.kernel
def _probe_actuator(
    d: ti.types.ndarray(),
    r: ti.types.ndarray(),
    c: ti.types.ndarray(),
    wn: ti.types.ndarray(),
    zeta: ti.types.ndarray(),
    amax: ti.types.ndarray(),
    rmax: ti.types.ndarray(),
    h: ti.f64,
    d_out: ti.types.ndarray(),
    r_out: ti.types.ndarray(),
    hit: ti.types.ndarray(),
):
    for i in range(d.shape[0]):
        dd, rr, hh = ka.second_order_step(
            ti.math.vec2(d[i, 0], d[i, 1]),
            ti.math.vec2(r[i, 0], r[i, 1]),
            ti.math.vec2(c[i, 0], c[i, 1]),
            wn[i],
            zeta[i],
            amax[i],
            rmax[i],
            h,
        )
        for j in ti.static(range(2)):
            d_out[i, j] = dd[j]
            r_out[i, j] = rr[j]
        hit[i] = hh


@ti.kernel
def _probe_relief(
    v: ti.types.ndarray(),
    ref: ti.types.ndarray(),
    rho: ti.types.ndarray(),
    k: ti.types.ndarray(),
    out: ti.types.ndarray(),
):
    for i in range(v.shape[0]):
        o = kg.load_relief(
            ti.math.vec3(v[i, 0], v[i, 1], v[i, 2]),
            ti.math.vec3(ref[i, 0], ref[i, 1], ref[i, 2]),
            rho[i],
            k[i],
            5e3,
            2e4,
        )
        out[i, 0], out[i, 1] = o[0], o[1]


def _kernel_step(d, r, c, wn, zeta, amax, rmax, h):
    d_out, r_out, hit = np.zeros_like(d), np.zeros_like(r), np.zeros(d.shape[0], dtype=np.int32)
    _probe_actuator(d, r, c, wn, zeta, amax, rmax, h, d_out, r_out, hit)
    return d_out, r_out, hit.astype(bool)


def test_actuator_step_matches_numpy(ti_cpu, rng):
    n = 600
    d, r = rng.normal(0, 0.05, (n, 2)), rng.normal(0, 0.5, (n, 2))
    c = rng.normal(0, 0.08, (n, 2))
    wn = rng.uniform(5, 120, n)
    zeta = np.concatenate([rng.uniform(0, 3, n - 60), np.ones(30), [0.0] * 30])
    amax, rmax = rng.uniform(0.05, 0.15, n), rng.uniform(0.2, 2.0, n)
    ker = _kernel_step(d, r, c, wn, zeta, amax, rmax, 1 / 60)
    ref = ra.second_order_step(d, r, c, wn, zeta, amax, rmax, 1 / 60)
    assert np.allclose(ker[0], ref[0], rtol=RTOL, atol=1e-15)
    assert np.allclose(ker[1], ref[1], rtol=RTOL, atol=1e-14)
    assert np.array_equal(ker[2], ref[2]) and ref[2].any() and not ref[2].all()


@pytest.mark.parametrize("zeta", [0.3, 1.0, 2.0])
def test_kernel_step_response_matches_the_analytic_response(ti_cpu, zeta):
    wn, h, n = 25.0, 1 / 60, 120
    d, r = np.zeros((1, 2)), np.zeros((1, 2))
    c = np.array([[1.0, -0.5]])
    one = np.ones(1)
    got = []
    for _ in range(n):
        d, r, _hit = _kernel_step(d, r, c, wn * one, zeta * one, 10 * one, 1e6 * one, h)
        got.append(d[0].copy())
    y, _ = analytic_step(wn, zeta, h * np.arange(1, n + 1))
    got = np.array(got)
    assert np.max(np.abs(got[:, 0] - y)) < 1e-9 and np.max(np.abs(got[:, 1] + 0.5 * y)) < 1e-9


def test_load_relief_matches_numpy(ti_cpu, rng):
    n = 500
    v = rng.normal(0, 30, (n, 3)) + [300, 0, 0]
    ref = np.where(rng.uniform(size=(n, 1)) < 0.5, [1.0, 0.0, 0.0], v + rng.normal(0, 20, (n, 3)))
    ref[:5] = v[:5]  # parallel: no angle
    rho, k = rng.uniform(0.05, 1.2, n), rng.uniform(0, 2, n)
    out = np.zeros((n, 2))
    _probe_relief(v, np.ascontiguousarray(ref), rho, k, out)
    assert np.allclose(out, rg.load_relief(v, ref, rho, k, 5e3, 2e4), rtol=RTOL, atol=1e-15)


@pytest.fixture(scope="module")
def session(ti_cpu):
    return Session("cpu")


@pytest.fixture(scope="module", params=["wind", "total"])
def pair(request, session, tmp_path_factory):
    """The reference launcher with load relief (either angle; gain dispersed) and a second-order
    actuator (wn, zeta dispersed; 3 deg/s: its rate limit acts), from 30 m/s along its axis
    through 8 s of wind and milspec turbulence."""
    tmp = tmp_path_factory.mktemp("act")
    tvc = ACTUATOR + "actuator_max_rate_deg_s = 3.0\n"
    control = f'load_relief_k_alpha = 0.6\nload_relief_q_pa = 300.0\nload_relief_angle = "{request.param}"\n'
    p = _vehicle(tmp, control=control, tvc=tvc)
    n = 16
    g = np.random.default_rng(11)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        k_sigma=g.uniform(0.7, 1.3, n),
        constants={
            "gnc.k_alpha": g.uniform(0.0, 1.5, n),
            "gnc.act_wn": g.uniform(15.0, 60.0, n),
            "gnc.act_zeta": np.where(np.arange(n) % 4 == 0, 1.0, g.uniform(0.3, 2.0, n)),
        },
    )
    setup = api.make_setup(
        str(p),
        members=members,
        duration=8.0,
        window_start_q_dyn_pa=0.0,
        turbulence="milspec",
        v0=(30.0, 0.0, 0.0),
        w0_deg_s=g.normal(0, 2, (n, 3)),
        w0_frame="body",
        history_members=np.arange(0, n, 3),
        decimation=3,
    )
    return setup, api.run(setup, backend="numpy"), api.run(setup, backend="taichi", session=session)


def test_simulation_with_relief_and_actuator_agrees(pair):
    _, ref, ker = pair
    assert_runs_agree(ref, ker)
    # the limits really act, and are counted (with where they first acted)
    assert (ref.summary["n_actuator_limited"] > 0).all()
    assert np.isfinite(ref.summary["actuator_limited_t_first"]).all()


@pytest.mark.slow
def test_load_relief_lowers_q_alpha_on_the_default_campaign(session):
    """Acceptance (issue 28): the shipped default_load_relief campaign against default, the same
    4 members (seeds, k_sigma) through the jet stream to 60 s: every member's peak q alpha_tot
    lower by more than 8 % and its peak running bending moment lower (measured at 500 members:
    P99 -14.7 % and -17.6 %, docs/models/guidance.md), and the trajectory deviates (the altitude
    at 60 s higher: the relief lofts it)."""
    from taichi_launch.batch import run as camp
    from taichi_launch.batch.config import load_campaign

    over = ["campaign.members=4", "campaign.chunk_size=4", "simulation.duration_s=60"]
    base, relief = (
        camp.run_chunk(load_campaign(CAMPAIGNS / f"{n}.toml", overrides=over), 0, "taichi", session=session).summary
        for n in ("default", "default_load_relief")
    )
    ratio = relief["q_alpha_tot_max"].to_numpy() / base["q_alpha_tot_max"].to_numpy()
    assert (ratio < 0.92).all(), ratio
    peak_m = [
        df[[c for c in df.columns if c.startswith("lds_M_max_s")]].max(axis=1).to_numpy() for df in (base, relief)
    ]
    assert peak_m[0].size and (peak_m[1] < peak_m[0]).all(), peak_m
    assert (relief["altitude_end"].to_numpy() > base["altitude_end"].to_numpy()).all()
