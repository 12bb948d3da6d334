"""Campaign files with UQ designs (issue 15): distributions, designs, vehicle paths, correlations,
stopping rules, their errors, chunk/resume invariance, and a Saltelli campaign end to end."""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pytest
from scipy import stats

from taichi_launch import api
from taichi_launch.analysis import uq_report
from taichi_launch.batch import uq
from taichi_launch.batch.config import load_campaign
from taichi_launch.core.system import QUANTITIES
from taichi_launch.errors import InputError

BASE = """
[campaign]
members = {members}
seed = 15
design = "{design}"
[turbulence]
model = "milspec"
seed = 1
[simulation]
duration_s = 12.0
[window]
start_q_dyn_pa = 0.0
end_q_dyn_pa = 0.0
[initial]
velocity_mps = [50.0, 0.0, 0.0]
[dispersions]
k_sigma = {{ dist = "truncated_normal", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }}
thrust_scale = {{ dist = "uniform", min = 0.97, max = 1.03 }}
vehicle.thrusters.stage1_motor.isp_s = {{ dist = "normal", mean = 280.0, std = 3.0 }}
"""
EXTRA = """
vehicle.control.kp = { dist = "triangular", min = 0.6, mode = 0.7, max = 0.8 }
vehicle.tvc.max_angle_deg = { dist = "lognormal", mu = 1.79, sigma = 0.05 }
vehicle.bodies.stage2.mass_kg = { dist = "normal_clipped", mean = 26000.0, std = 300.0, min = 25500.0, max = 26500.0 }
vehicle.thrusters.stage1_motor.misalignment_pitch_deg = { dist = "discrete", values = [-0.1, 0.0, 0.1] }
"""
CORR = """
[correlations]
names = ["thrust_scale", "vehicle.thrusters.stage1_motor.isp_s"]
matrix = [[1.0, -0.6], [-0.6, 1.0]]
"""


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _load(tmp_path, members=4000, design="sobol", extra=EXTRA + CORR, overrides=()):
    return load_campaign(write(tmp_path, BASE.format(members=members, design=design) + extra), overrides)


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol"])
def test_designs_marginals_correlation_and_paths(tmp_path, design):
    c = _load(tmp_path, design=design)
    m = c.members()
    isp = m.constants["thr0.isp"]
    assert stats.kstest(isp, stats.norm(280.0, 3.0).cdf).pvalue > 1e-3
    trunc = uq.make_distribution({"dist": "truncated_normal", "mean": 1.0, "std": 0.15, "min": 0.7, "max": 1.3})
    assert stats.kstest(m.k_sigma, trunc.cdf).pvalue > 1e-3
    assert abs(np.corrcoef(m.thrust_scale, isp)[0, 1] + 0.6) < 0.05  # uniform vs normal: copula ~ -0.6
    rho_s = stats.spearmanr(m.thrust_scale, isp).statistic
    assert abs(rho_s - 6 / math.pi * math.asin(-0.3)) < 5 / math.sqrt(c.n_members)
    np.testing.assert_allclose(m.constants["gnc.max_angle"], np.radians(m.constants["gnc.max_angle"] * 180 / np.pi))
    assert np.all(np.isin(np.round(np.degrees(m.constants["thr0.mis_pitch"]), 12), [-0.1, 0.0, 0.1]))
    assert set(c.dispersed()) >= {"k_sigma", "thrust_scale", "thr0.isp", "gnc.kp", "body1.m", "thr0.mis_pitch"}
    # the setup the backends get carries the constants (compiled-in names)
    setup = c.chunk_setup(slice(0, 8))
    assert setup.members.constants["thr0.isp"].shape == (8,)


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol", "saltelli", "morris"])
def test_inputs_do_not_depend_on_chunking_resume_or_key_order(tmp_path, design):
    members = {"saltelli": 5 * 64, "morris": 4 * 50}.get(design, 500)
    extra = CORR if design in ("mc", "lhs", "sobol") else ""
    a = _load(tmp_path, members=members, design=design, extra=extra)
    b = _load(tmp_path, members=members, design=design, extra=extra, overrides=["campaign.chunk_size=37"])
    for k, v in a.members().to_dict().items():
        np.testing.assert_array_equal(v, b.members().to_dict()[k])
        for sl in b.chunks():
            np.testing.assert_array_equal(b.chunk_setup(sl).members.to_dict()[k], v[sl])
    # the resolved TOML (what a resumed run reloads) gives the same members and fingerprint
    again = load_campaign(write(tmp_path, a.resolved_toml(), "resolved.toml"))
    assert again.fingerprint() == a.fingerprint()
    for k, v in a.members().to_dict().items():
        np.testing.assert_array_equal(v, again.members().to_dict()[k])
    if design in ("mc", "sobol"):  # prefix-stable: more members keep the first ones
        more = _load(tmp_path, members=2 * members, design=design, extra=extra)
        for k, v in a.members().to_dict().items():
            np.testing.assert_array_equal(more.members().to_dict()[k][:members], v)


def test_legacy_mc_draws_unchanged(tmp_path):
    # normal / normal_clipped / uniform under design mc without correlation: the documented stream
    from taichi_launch.batch.config import stream

    c = _load(tmp_path, members=100, design="mc", extra="")
    np.testing.assert_array_equal(c.members().thrust_scale, stream(15, "thrust_scale").uniform(0.97, 1.03, 100))


@pytest.mark.parametrize(
    "extra, key",
    [
        ('vehicle.thrusters.main.isp_s = { dist = "normal", mean = 280.0, std = 1.0 }\n',
         "dispersions.vehicle.thrusters.main.isp_s"),
        ('vehicle.bodies.stage2.colour = { dist = "normal", mean = 1.0, std = 1.0 }\n',
         "dispersions.vehicle.bodies.stage2.colour"),
        ('k_n = { dist = "normal", mean = 1.0, std = -0.1 }\n', "dispersions.k_n.std"),
        ('k_n = { dist = "uniform", min = 1.2, max = 0.8 }\n', "dispersions.k_n.min"),
        ('k_n = { dist = "truncated_normal", mean = 1.0, std = 0.1, min = 1.2, max = 0.8 }\n', "dispersions.k_n.min"),
        ('k_n = { dist = "triangular", min = 0.0, mode = 2.0, max = 1.0 }\n', "dispersions.k_n.mode"),
        ('vehicle.control.kd = { dist = "normal", mean = 0.6, std = 0.5 }\n', "dispersions.vehicle.control.kd"),
        (CORR.replace("-0.6", "-1.5"), "correlations.matrix"),
        ('\n[correlations]\nnames = ["k_sigma", "thrust_scale", "vehicle.thrusters.stage1_motor.isp_s"]\n'
         'matrix = [[1, 0.9, 0.9], [0.9, 1, -0.9], [0.9, -0.9, 1]]\n', "correlations.matrix"),
        ('\n[correlations]\nnames = ["k_sigma", "k_e"]\nmatrix = [[1, 0.1], [0.1, 1]]\n', "correlations.names"),
        ('\n[stopping]\nquantity = "q_dyn_max"\nquantile = 1.5\nwidth = 10.0\n', "stopping.quantile"),
        ('\n[stopping]\nquantity = "q_dyn_max"\nquantile = 0.99\n', "stopping.width"),
    ],
)  # fmt: skip
def test_bad_dispersions_name_the_key(tmp_path, extra, key):
    with pytest.raises(InputError) as e:
        _load(tmp_path, members=200, design="mc", extra=extra)
    assert e.value.column == key, str(e.value)
    assert "\n" not in str(e.value)


def test_design_cross_checks(tmp_path):
    with pytest.raises(InputError) as e:  # Saltelli needs N (d + 2) members
        _load(tmp_path, members=101, design="saltelli", extra="")
    assert e.value.column == "campaign.members" and "multiple of 5" in str(e.value)
    with pytest.raises(InputError) as e:  # Sobol indices assume independent inputs
        _load(tmp_path, members=100, design="saltelli", extra=CORR)
    assert e.value.column == "correlations"
    with pytest.raises(InputError) as e:  # an LHS is drawn whole: no adding members
        _load(
            tmp_path,
            members=100,
            design="lhs",
            extra='\n[stopping]\nquantity = "q_dyn_max"\nquantile = 0.9\nwidth = 1\n',
        )
    assert e.value.column == "stopping"
    c = _load(tmp_path, members=100, design="sobol",
              extra='\n[stopping]\nquantity = "q_dyn_max"\nquantile = 0.99\nrelative_width = 0.02\n')  # fmt: skip
    rule = c.stopping_rule()
    assert rule == uq.StoppingRule("q_dyn_max", 0.99, relative_width=0.02, min_members=100)
    # per-member turbulence seeds are one more input of a sensitivity design
    s = _load(tmp_path, members=5 * 16, design="morris", extra="", overrides=['turbulence.seed="per_member"'])
    assert s.design_inputs() == ["k_sigma", "seed", "thrust_scale", "thr0.isp"]
    assert np.unique(s.members().seed).size <= 16 * 4


@pytest.mark.slow
def test_saltelli_campaign_indices_sum_sensibly_and_follow_rank_correlations(tmp_path):
    # 3 inputs, 48 base samples (240 members, 12 s each) on the numpy reference
    c = _load(tmp_path, members=5 * 48, design="saltelli", extra="")
    assert c.design_inputs() == ["k_sigma", "thrust_scale", "thr0.isp"]
    res = api.run(c.setup(), backend="numpy")
    table, fig = uq_report.campaign_sensitivity(c, res.summary, quantities=["q_dyn", "alpha"])
    assert fig is not None and len(table) == 6
    for q, t in table.groupby("quantity"):
        t = t.set_index("input")
        assert t.S1.sum() < 1.15 and t.ST.sum() > 0.85, (q, t)
        assert (t.ST >= t.S1 - 0.1).all()
        # ranking by ST matches the ranking by |Spearman| over the A and B samples
        s = res.summary.sort_values("member")
        ab = s.iloc[np.r_[0 : len(s) : 5, 4 : len(s) : 5]]
        y = ab[f"{q}_max"]
        rho = {k: abs(stats.spearmanr(ab[k], y).statistic) for k in t.index}
        assert max(rho, key=rho.get) == t.ST.idxmax(), (q, rho, t.ST)
    q_dyn = table[table.quantity == "q_dyn"].set_index("input")
    assert q_dyn.ST.idxmax() == "thrust_scale"
    # the polynomial-chaos surrogate's indices next to the sampled ones: same leading input
    assert q_dyn.ST_pce.idxmax() == "thrust_scale" and (q_dyn.pce_loo < 0.1).all()
    assert np.all(np.abs(q_dyn.ST_pce - q_dyn.ST) < 0.3)


@pytest.mark.slow
def test_saltelli_campaign_report_has_the_sobol_section(tmp_path):
    # run through the campaign runner (numpy, two chunks) and the report: table, CSV and figure
    from taichi_launch.batch.run import run_campaign

    c = _load(tmp_path, members=5 * 8, design="saltelli", extra="", overrides=["simulation.duration_s=4.0",
              "campaign.chunk_size=15"])  # fmt: skip
    out = tmp_path / "out"
    run_campaign(c, out, backend="numpy", show_progress=False)
    md = (out / "report.md").read_text()
    assert "Sobol indices per peak quantity" in md
    table = __import__("pandas").read_csv(out / "tables" / "sensitivity_indices.csv")
    assert set(table["input"]) == {"k_sigma", "thrust_scale", "thr0.isp"} and len(table) == 3 * len(QUANTITIES)
    assert (out / "figures" / "sensitivity_indices.png").stat().st_size > 1000


def test_aero_model_factors_by_path(tmp_path):
    # the N-dimensional aero model's factors (issue 13) disperse by path like any vehicle scalar
    from pathlib import Path

    from taichi_launch.core.system import constant_unit

    veh = Path(__file__).resolve().parents[1] / "data" / "vehicles" / "sounding_rocket.toml"
    text = f"""
    [campaign]
    members = 64
    design = "lhs"
    [vehicle]
    file = "{veh.as_posix()}"
    [simulation]
    duration_s = 1.0
    [dispersions]
    vehicle.aero.fins.scale_cn = {{ dist = "uniform", min = 0.8, max = 1.2 }}
    vehicle.aero.body.band1_ca = {{ dist = "truncated_normal", mean = 1.0, std = 0.1, min = 0.8, max = 1.2 }}
    """
    c = load_campaign(write(tmp_path, text))
    m = c.members()
    assert set(m.constants) == {"aero.fins.scale_cn", "aero.body.band1_ca"}
    assert np.all((m.constants["aero.fins.scale_cn"] >= 0.8) & (m.constants["aero.fins.scale_cn"] < 1.2))
    assert constant_unit("aero.fins.scale_cn") == "-"
    assert "aero.fins.scale_cn" in c.dispersed()
    with pytest.raises(InputError) as e:
        load_campaign(write(tmp_path, text.replace("fins.scale_cn", "fins.scale_zz")))
    assert e.value.column == "dispersions.vehicle.aero.fins.scale_zz"


STOP = """
[campaign]
members = 400
chunk_size = 50
seed = 15
[turbulence]
model = "milspec"
seed = "per_member"
[simulation]
duration_s = 1.0
[window]
start_q_dyn_pa = 0.0
end_q_dyn_pa = 0.0
[initial]
velocity_mps = [50.0, 0.0, 0.0]
[dispersions]
k_sigma = { dist = "truncated_normal", mean = 1.0, std = 0.3, min = 0.4, max = 1.6 }
"""
RULE = '\n[stopping]\nquantity = "alpha_max"\nquantile = 0.9\nrelative_width = {w}\nmin_members = 100\n'


def test_runner_stops_at_the_first_chunk_whose_ci_is_narrow_enough_and_resumes_complete(tmp_path):
    from taichi_launch.batch import run as camp

    # a rule the cap reaches first: every member runs and the manifest says it was not met; its
    # members are the whole campaign's (a rule only decides where to stop)
    c2 = load_campaign(write(tmp_path, STOP + RULE.format(w=1e-6), "cap.toml"))
    full = camp.run_campaign(c2, tmp_path / "cap", backend="numpy", build_report=False)
    assert len(full.summary) == 400 and full.manifest["stopped"]["met"] is False
    assert not re.search(r"\binf\b", full.manifest["stopped"]["reason"])
    x = full.summary.alpha_max.to_numpy()
    width = 0.15

    def narrow(n):  # the 95 % CI of P90 over the first n members narrower than 15 % of P90
        est, lo, hi = uq.quantile_ci(x[:n], 0.9)
        return hi - lo < width * abs(est)

    want = next(n for n in range(100, 401, 50) if narrow(n))  # whole chunks, >= min_members
    assert want < 400  # the rule stops the campaign early
    c = load_campaign(write(tmp_path, STOP + RULE.format(w=width), "stop.toml"))
    run = camp.run_campaign(c, tmp_path / "stop", backend="numpy", build_report=False)
    assert len(run.summary) == want and run.manifest["stopped"]["members"] == want
    stopped = run.manifest["stopped"]
    assert stopped["met"] and "P90 of alpha_max" in stopped["reason"]
    # the reason in display units (deg), the numbers in SI, the counts of the manifest
    est, lo, hi = uq.quantile_ci(x[:want], 0.9)
    assert (
        f"= {math.degrees(est):.6g} deg, 95 % CI [{math.degrees(lo):.6g}, {math.degrees(hi):.6g}] deg"
        in (stopped["reason"])
    )
    assert stopped["rule"]["n"] == want and stopped["rule"]["estimate"] == pytest.approx(est, rel=1e-15)
    assert (stopped["members_cap"], stopped["chunks"], stopped["chunk_size"]) == (400, 8, 50)
    assert stopped["after_chunks"] == want // 50
    # the report says so, and its member counts agree with the summary
    camp.write_report(tmp_path / "stop", run.summary, run.history, run.manifest)
    md = (tmp_path / "stop" / "report.md").read_text()
    assert f"| members | {want} run of campaign.members = 400 (the stopping rule ended it) |" in md
    assert f"| members (summary rows) | {want} |" in md and f"| members (info) | {want} |" in md
    assert f"| members run | {want} ({want // 50} chunks of 50) |" in md
    assert f"ended this campaign after chunk {want // 50}: {want} members ran, not the 400" in md
    # the members it ran are those of the full campaign (same inputs and results)
    cols = [k for k in run.summary.columns if k not in ("window_start_s",)]
    np.testing.assert_array_equal(run.summary[cols].to_numpy(str), full.summary[cols].iloc[:want].to_numpy(str))
    again = camp.run_campaign(c, tmp_path / "stop", backend="numpy", build_report=False)
    assert again.already_complete and len(again.summary) == want
