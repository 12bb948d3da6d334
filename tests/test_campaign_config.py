"""Campaign files: the shipped campaigns against thesis ch. 6, the documented sampling scheme,
statistics of the draws, chunk independence, --set overrides, validation and the fingerprint."""

from __future__ import annotations

import shutil
import textwrap
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from taichi_launch import api
from taichi_launch.batch.config import load_campaign
from taichi_launch.core.setup import MEMBER_SCALARS
from taichi_launch.errors import InputError

REPO = Path(__file__).resolve().parents[1]
CAMPAIGNS = REPO / "campaigns"
VEHICLE = REPO / "data" / "vehicles" / "reference_launcher.toml"
WIND = REPO / "data" / "wind" / "moderate_ned.csv"
SHIPPED = sorted(p.name for p in CAMPAIGNS.glob("*.toml"))

needs_data = pytest.mark.skipif(
    not (VEHICLE.is_file() and WIND.is_file()), reason="reference vehicle / wind data not written yet"
)


def documented_stream(seed: int, name: str) -> np.random.Generator:
    """The stream of one parameter, built as docs/campaigns.md says (not with our code)."""
    ss = np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name.encode("ascii")),))
    return np.random.default_rng(ss)


def write(
    folder: Path, body: str, name: str = "case.toml", vehicle: Path | None = None, wind: Path | None = None
) -> Path:
    """A campaign file in ``folder``: the TOML ``body``, preceded by vehicle / wind paths if given
    (else the defaults: the reference launcher and the moderate wind)."""
    head = "" if vehicle is None else f'[vehicle]\nfile = "{vehicle.as_posix()}"\n'
    head += "" if wind is None else f'[environment]\nwind_file = "{wind.as_posix()}"\n'
    path = folder / name
    path.write_text(head + textwrap.dedent(body), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- shipped campaigns
def test_all_expected_campaigns_are_shipped():
    expected = {
        "sensitivity_k_sigma.toml",
        "sensitivity_wind_east.toml",
        "sensitivity_wind_north.toml",
        "mc_seed.toml",
        "mc_seed_k_sigma.toml",
        "mc_large.toml",
        "default.toml",
    }
    assert expected <= set(SHIPPED)


@needs_data
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_campaign_loads_with_thesis_common_setup(name):
    c = load_campaign(CAMPAIGNS / name)
    cfg = c.config
    if name in ("default.toml", "default_load_relief.toml"):  # the README's loads campaign (issue 28: with load relief)
        m = c.members().take(slice(0, 1))
        s = c.setup(m, [])
        relief = {k: float(v[0]) for k, v in m.constants.items() if k.startswith(("gnc.k_alpha", "gnc.lr_q"))}
        expected = {"gnc.k_alpha": 2.0, "gnc.lr_q_on": 16e3, "gnc.lr_q": 22e3} if "relief" in name else {}
        assert relief == expected
        assert cfg["turbulence"]["model"] == "milspec" and s.options.attitude_scheme == "rk4"
        assert s.options.atmosphere_interpolate and s.options.stop_at_burnout
        assert s.n_steps * s.dt == pytest.approx(120.0) and np.all(s.v0 == 0.0) and c.n_members == 1000
        return
    if name == "sounding_rocket.toml":  # issues 13, 26: the unguided sounding rocket from its rail to impact
        s = c.setup(c.members().take(slice(0, 1)), [])
        assert cfg["turbulence"]["model"] == "milspec" and not s.options.stop_at_burnout
        assert Path(cfg["vehicle"]["file"]).name == "sounding_rocket.toml" and s.vehicle.aero_contributions
        np.testing.assert_array_equal(s.v0, [0.0, 0.0, 0.0])  # at rest at the foot of the rail
        assert 10.0 <= s.rail_length <= 20.0 and s.n_steps * s.dt >= 350.0  # impact at ~305 s
        return
    if name == "whole_ascent.toml":  # issue 14: the Vega-class vehicle, pad to the last stage's burnout
        s = c.setup(c.members().take(slice(0, 1)), [])
        assert Path(cfg["vehicle"]["file"]).name == "vega_class.toml" and s.vehicle.n_stages == 4
        assert cfg["turbulence"]["model"] == "milspec" and s.options.stop_at_burnout
        assert s.n_steps * s.dt == pytest.approx(1800.0) and np.all(s.v0 == 0.0) and c.n_members == 8
        assert s.target is not None and s.target.perigee_altitude == 695e3  # issue 27: Vega VV07's orbit
        return
    if not name.endswith("_milspec.toml"):  # the thesis's setup, named explicitly
        assert cfg["simulation"]["attitude_scheme"] == "improved"
        assert cfg["environment"]["atmosphere_interpolate"] is False
    assert cfg["turbulence"]["model"] == ("milspec" if name.endswith("_milspec.toml") else "thesis")
    assert Path(cfg["vehicle"]["file"]) == VEHICLE.resolve()
    assert Path(cfg["environment"]["wind_file"]) == WIND.resolve()
    assert "moderate" in cfg["campaign"]["description"]
    s = c.chunk_setup(c.chunks()[0])
    if c.kind == "sensitivity":  # §6.3: at rest on the pad, 120 s; §6.4: one fixed realisation
        assert s.n_steps * s.dt == pytest.approx(120.0)
        np.testing.assert_array_equal(s.v0, [0.0, 0.0, 0.0])
        assert np.unique(c.members().seed).size == 1
        assert c.n_members == 3
    else:  # §6.3: [50, 0, 0] m/s in body axes, 30 s; each member its own realisation
        assert s.n_steps * s.dt == pytest.approx(30.0)
        np.testing.assert_array_equal(s.v0, [50.0, 0.0, 0.0])
        assert s.v0_frame == "body"
        assert np.unique(c.members().seed).size == c.n_members


@needs_data
@pytest.mark.parametrize(
    "name, param",
    [
        ("sensitivity_k_sigma.toml", "k_sigma"),
        ("sensitivity_wind_east.toml", "k_e"),
        ("sensitivity_wind_north.toml", "k_n"),
    ],
)
def test_sensitivity_campaigns_sweep_one_parameter(name, param):
    c = load_campaign(CAMPAIGNS / name)
    m = c.members()
    np.testing.assert_array_equal(getattr(m, param), [0.7, 1.0, 1.3])  # §6.4.1 / §6.4.2
    for other in MEMBER_SCALARS:
        if other != param:
            np.testing.assert_array_equal(getattr(m, other), 1.0)
    assert c.dispersed() == [param]


@needs_data
@pytest.mark.parametrize(
    "name, n, varies",
    [
        ("mc_seed.toml", 50, ["seed"]),
        ("mc_seed_k_sigma.toml", 50, ["seed", "k_sigma"]),
        ("mc_large.toml", 10_000, ["seed", "k_sigma"]),
        ("default.toml", 1000, ["seed", "k_sigma"]),
    ],
)
def test_monte_carlo_campaigns(name, n, varies):
    c = load_campaign(CAMPAIGNS / name)
    assert c.n_members == n and c.dispersed() == varies
    k = c.members().k_sigma
    if "k_sigma" in varies:  # §6.5.2: N(1, 0.15) clipped to [0.7, 1.3]
        assert k.min() >= 0.7 and k.max() <= 1.3
        expect = np.clip(documented_stream(c.config["campaign"]["seed"], "k_sigma").normal(1.0, 0.15, n), 0.7, 1.3)
        np.testing.assert_array_equal(k, expect)
    else:  # §6.5.1: the seed only
        np.testing.assert_array_equal(k, 1.0)


# --------------------------------------------------------------------------- sampling
@needs_data
def test_members_follow_the_documented_scheme(tmp_path):
    path = write(
        tmp_path,
        """
        [campaign]
        members = 200
        seed = 77
        [dispersions]
        k_sigma = { dist = "normal_clipped", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }
        thrust_scale = { dist = "normal", mean = 1.0, std = 0.01 }
        isp_scale = { dist = "uniform", min = 0.99, max = 1.01 }
        kp_scale = { dist = "fixed", value = 1.1 }
    """,
    )
    m = load_campaign(path).members()
    np.testing.assert_array_equal(
        m.k_sigma, np.clip(documented_stream(77, "k_sigma").normal(1.0, 0.15, size=200), 0.7, 1.3)
    )
    np.testing.assert_array_equal(m.thrust_scale, documented_stream(77, "thrust_scale").normal(1.0, 0.01, 200))
    np.testing.assert_array_equal(m.isp_scale, documented_stream(77, "isp_scale").uniform(0.99, 1.01, 200))
    np.testing.assert_array_equal(m.kp_scale, np.full(200, 1.1))
    np.testing.assert_array_equal(m.seed, documented_stream(77, "seed").integers(0, 2**64, size=200, dtype=np.uint64))
    assert m.seed.dtype == np.uint64
    for name in ("k_n", "k_e", "k_d", "cx_scale", "cn_scale", "body_mass_scale", "kd_scale"):
        np.testing.assert_array_equal(getattr(m, name), 1.0)


@needs_data
def test_statistics_of_1e5_draws(tmp_path):
    n = 100_000
    mu, sd, lo, hi = 1.0, 0.15, 0.7, 1.3
    path = write(
        tmp_path,
        f"""
        [campaign]
        members = {n}
        seed = 5
        [dispersions]
        thrust_scale = {{ dist = "normal", mean = 2.0, std = 0.05 }}
        isp_scale = {{ dist = "uniform", min = 0.9, max = 1.2 }}
        k_sigma = {{ dist = "normal_clipped", mean = {mu}, std = {sd}, min = {lo}, max = {hi} }}
    """,
    )
    tracemalloc.start()
    try:
        m = load_campaign(path).members()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # the members' check builds their initial states without the envelope bins (78 kB a member):
    # 0.19 GB measured, where the whole State of 10^5 members is 7.8 GB (10^6: 1.7 GB, not 78)
    assert peak < 1e9, peak
    x = m.thrust_scale  # normal: mean, std within 5 standard errors, and a KS test
    assert abs(x.mean() - 2.0) < 5 * 0.05 / np.sqrt(n)
    assert abs(x.std(ddof=1) / 0.05 - 1) < 5 / np.sqrt(2 * n)
    assert stats.kstest(x, stats.norm(2.0, 0.05).cdf).pvalue > 1e-4
    u = m.isp_scale  # uniform on [0.9, 1.2): mean 1.05, std 0.3 / sqrt(12)
    su = 0.3 / np.sqrt(12)
    assert u.min() >= 0.9 and u.max() < 1.2
    assert abs(u.mean() - 1.05) < 5 * su / np.sqrt(n)
    assert abs(u.std(ddof=1) / su - 1) < 5 * np.sqrt(0.8 / n)  # var of s^2/sigma^2 for uniform: 0.8/n
    assert stats.kstest(u, stats.uniform(0.9, 0.3).cdf).pvalue > 1e-4
    k = m.k_sigma  # clipped: bounds respected, the clipped mass sits on the bounds (Phi(-2) each)
    assert k.min() == lo and k.max() == hi
    for bound, p in ((lo, stats.norm.cdf(lo, mu, sd)), (hi, stats.norm.sf(hi, mu, sd))):
        frac = np.mean(k == bound)
        assert abs(frac - p) < 5 * np.sqrt(p * (1 - p) / n), (bound, frac, p)
    inner = k[(k > lo) & (k < hi)]  # between the bounds the draws are the untouched normal
    trunc = stats.truncnorm((lo - mu) / sd, (hi - mu) / sd, loc=mu, scale=sd)
    assert stats.kstest(inner, trunc.cdf).pvalue > 1e-4


@needs_data
def test_chunks_are_slices_of_the_full_draw_and_order_independent(tmp_path):
    body = """
        [campaign]
        members = 2500
        chunk_size = 1000
        seed = 11
        [dispersions]
        k_sigma = { dist = "normal_clipped", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }
        k_e = { dist = "uniform", min = 0.7, max = 1.3 }
        [outputs]
        history_members = [0, 999, 1000, 2499]
    """
    c = load_campaign(write(tmp_path, body))
    full = c.members()
    chunks = c.chunks()
    assert [(s.start, s.stop) for s in chunks] == [(0, 1000), (1000, 2000), (2000, 2500)]
    for sl in (slice(0, 1000), slice(1000, 2000), slice(2000, 2500), slice(17, 18)):
        part = full.take(sl)
        for name, arr in part.to_dict().items():
            np.testing.assert_array_equal(arr, full.to_dict()[name][sl])
    # chunk setups: members and history members (global -> local) of each chunk
    got_hist = []
    for sl in chunks:
        s = c.chunk_setup(sl)
        np.testing.assert_array_equal(s.members.seed, full.seed[sl])
        np.testing.assert_array_equal(s.members.k_e, full.k_e[sl])
        got_hist += list(s.history_members + sl.start)
    assert got_hist == [0, 999, 1000, 2499]
    # another dispersed parameter, or other key order, leaves the k_sigma / seed streams unchanged
    other = load_campaign(
        write(
            tmp_path,
            body.replace(
                'k_e = { dist = "uniform", min = 0.7, max = 1.3 }',
                'thrust_scale = { dist = "normal", mean = 1.0, std = 0.01 }\n        '
                'k_e = { min = 0.7, dist = "uniform", max = 1.3 }',
            ),
            name="other.toml",
        )
    )
    np.testing.assert_array_equal(other.members().k_sigma, full.k_sigma)
    np.testing.assert_array_equal(other.members().k_e, full.k_e)
    np.testing.assert_array_equal(other.members().seed, full.seed)
    # another campaign seed gives other values
    reseeded = load_campaign(write(tmp_path, body), overrides=["campaign.seed=12"])
    assert not np.array_equal(reseeded.members().k_sigma, full.k_sigma)


@needs_data
def test_fixed_turbulence_seed_and_list_sweep(tmp_path):
    c = load_campaign(
        write(
            tmp_path,
            """
        [campaign]
        kind = "sensitivity"
        [turbulence]
        seed = 42
        [dispersions]
        k_n = { dist = "list", values = [0.5, 1.0, 1.5, 2.0] }
    """,
        )
    )
    assert c.n_members == 4  # from the list length
    np.testing.assert_array_equal(c.members().seed, np.full(4, 42, dtype=np.uint64))
    np.testing.assert_array_equal(c.members().k_n, [0.5, 1.0, 1.5, 2.0])
    assert c.dispersed() == ["k_n"]
    off = load_campaign(write(tmp_path, "[turbulence]\nmodel = 'off'\n[campaign]\nmembers = 3\n", name="off.toml"))
    assert off.dispersed() == []  # seeds differ but turbulence is off


# --------------------------------------------------------------------------- defaults
@needs_data
def test_defaults_reproduce_make_setup_defaults(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("# nothing: every key takes its default\n", encoding="utf-8")
    c = load_campaign(path)
    assert (c.name, c.kind, c.n_members, c.chunk_size) == ("empty", "montecarlo", 1, 1000)
    assert c.config["campaign"]["seed"] == 0
    assert Path(c.config["vehicle"]["file"]) == api.DEFAULT_VEHICLE.resolve()
    assert Path(c.config["environment"]["wind_file"]) == api.DEFAULT_WIND.resolve()
    mine = c.setup()
    ref = api.make_setup(members=c.members())  # every option at make_setup's default
    for attr in ("options", "site", "dt", "n_steps", "decimation", "v0_frame", "elevation"):
        assert getattr(mine, attr) == getattr(ref, attr), attr
    np.testing.assert_array_equal(mine.v0, ref.v0)
    np.testing.assert_array_equal(mine.history_members, ref.history_members)
    np.testing.assert_array_equal(mine.wind.wind_N, ref.wind.wind_N)
    assert mine.vehicle.path == ref.vehicle.path


# --------------------------------------------------------------------------- overrides
@needs_data
def test_overrides_apply(tmp_path, monkeypatch):
    base = write(
        tmp_path,
        """
        [campaign]
        members = 10
        [dispersions]
        k_sigma = { dist = "normal", mean = 1.0, std = 0.1 }
    """,
    )
    c = load_campaign(
        base,
        overrides=[
            "turbulence.model=milspec",
            "campaign.members=7",
            "dispersions.k_sigma.std=0.2",
            "simulation.duration_s=5",
            "initial.velocity_mps=[50, 0, 0]",
            "site.epoch=2026-03-01T00:00:00Z",
            'dispersions.thrust_scale={dist="uniform", min=0.9, max=1.1}',
        ],
    )
    assert c.config["turbulence"]["model"] == "milspec" and c.setup().options.turbulence == "milspec"
    assert c.n_members == 7
    assert c.config["dispersions"]["k_sigma"]["std"] == 0.2
    np.testing.assert_array_equal(c.members().k_sigma, documented_stream(0, "k_sigma").normal(1.0, 0.2, 7))
    assert c.setup().n_steps == 300
    np.testing.assert_array_equal(c.setup().v0, [50.0, 0.0, 0.0])
    assert c.setup().site.epoch.startswith("2026-03-01T00:00:00")
    assert c.dispersed() == ["seed", "k_sigma", "thrust_scale"]
    assert c.overrides[0] == "turbulence.model=milspec"
    assert "--set campaign.members=7" in c.resolved_toml()
    calm = load_campaign(base, overrides=["environment.wind_file=none"])
    assert calm.config["environment"]["wind_file"] == "none"
    np.testing.assert_array_equal(calm.setup().wind.wind_N, 0.0)
    # a path given by --set is relative to the working folder
    shutil.copy(WIND, tmp_path / "w.csv")
    monkeypatch.chdir(tmp_path)
    moved = load_campaign(base, overrides=["environment.wind_file=w.csv"])
    assert Path(moved.config["environment"]["wind_file"]) == (tmp_path / "w.csv").resolve()


@pytest.mark.parametrize(
    "override, key",
    [
        ("turbulence.modle=thesis", "turbulence.modle"),
        ("turbulence.model=foo", "turbulence.model"),
        ("campaign.members=abc", "campaign.members"),
        ("campaign.members=2.5", "campaign.members"),
        ("simulation.dt_s=-1", "simulation.dt_s"),
        ("dispersions.k_sigma.std=-1", "dispersions.k_sigma.std"),
        ("dispersions.seed={dist='fixed', value=1}", "dispersions.seed"),
        ("nosection.key=1", "nosection"),
        ("campaign.name.sub=1", "campaign.name"),
        ("dispersions.k_sigma.std.x=1", "dispersions.k_sigma.std.x"),
        ("turbulence.model", "--set"),
        ("members=3", "--set"),
    ],
)
def test_bad_overrides_are_refused(tmp_path, override, key):
    path = write(tmp_path, '[dispersions]\nk_sigma = { dist = "normal", mean = 1.0, std = 0.1 }\n')
    with pytest.raises(InputError) as err:
        load_campaign(path, overrides=[override])
    assert err.value.column == key
    assert err.value.file == str(path.resolve())


# --------------------------------------------------------------------------- invalid files
BAD = [
    ("std_negative", '[dispersions]\nk_sigma = { dist = "normal", mean = 1.0, std = -0.1 }', "dispersions.k_sigma.std"),
    ("min_above_max", '[dispersions]\nk_e = { dist = "uniform", min = 1.3, max = 0.7 }', "dispersions.k_e.min"),
    (
        "clipped_min_above_max",
        '[dispersions]\nk_sigma = { dist = "normal_clipped", mean = 1, std = 0.1, min = 2, max = 1 }',
        "dispersions.k_sigma.min",
    ),
    ("empty_list", '[dispersions]\nk_e = { dist = "list", values = [] }', "dispersions.k_e.values"),
    ("non_numeric_list", '[dispersions]\nk_e = { dist = "list", values = [1.0, "x"] }', "dispersions.k_e.values"),
    ("bool_in_list", '[dispersions]\nk_e = { dist = "list", values = [1.0, true] }', "dispersions.k_e.values"),
    ("nan_value", '[dispersions]\nkp_scale = { dist = "fixed", value = nan }', "dispersions.kp_scale.value"),
    ("string_value", '[dispersions]\nkp_scale = { dist = "fixed", value = "1" }', "dispersions.kp_scale.value"),
    (
        "lists_disagree",
        '[dispersions]\nk_e = { dist = "list", values = [1, 2, 3] }\nk_n = { dist = "list", values = [1, 2] }',
        "dispersions.k_n.values",
    ),
    (
        "list_vs_members",
        '[campaign]\nmembers = 4\n[dispersions]\nk_e = { dist = "list", values = [1, 2, 3] }',
        "dispersions.k_e.values",
    ),
    ("unknown_dist", '[dispersions]\nk_e = { dist = "cauchy", mean = 1, std = 1 }', "dispersions.k_e.dist"),
    ("missing_dist", "[dispersions]\nk_e = { mean = 1, std = 1 }", "dispersions.k_e.dist"),
    (
        "unknown_dist_parameter",
        '[dispersions]\nk_e = { dist = "normal", mean = 1, std = 1, sigma = 2 }',
        "dispersions.k_e.sigma",
    ),
    ("missing_dist_parameter", '[dispersions]\nk_e = { dist = "normal", mean = 1 }', "dispersions.k_e.std"),
    ("unknown_parameter_name", '[dispersions]\nwind_scale = { dist = "fixed", value = 1 }', "dispersions.wind_scale"),
    ("dispersion_not_table", "[dispersions]\nk_e = 1.0", "dispersions.k_e"),
    (
        "negative_k_sigma_draw",
        '[campaign]\nmembers = 100\n[dispersions]\nk_sigma = { dist = "normal", mean = 0.1, std = 1 }',
        "dispersions.k_sigma",
    ),
    ("zero_isp_scale", '[dispersions]\nisp_scale = { dist = "fixed", value = 0.0 }', "dispersions.isp_scale"),
    ("unknown_section", "[campain]\nmembers = 3", "campain"),
    ("unknown_key", "[simulation]\nduration = 3.0", "simulation.duration"),
    ("wrong_type_number", '[simulation]\nduration_s = "long"', "simulation.duration_s"),
    ("bool_as_number", "[site]\nlat_deg = true", "site.lat_deg"),
    ("zero_duration", "[simulation]\nduration_s = 0.0", "simulation.duration_s"),
    ("duration_below_a_step", "[simulation]\nduration_s = 0.001", "simulation.duration_s"),
    ("lat_out_of_range", "[site]\nlat_deg = 95.0", "site.lat_deg"),
    ("bad_epoch", '[site]\nepoch = "2026-06-01 noon"', "site.epoch"),
    ("naive_epoch", '[site]\nepoch = "2026-06-01T12:00:00"', "site.epoch"),
    ("bad_kind", '[campaign]\nkind = "mc"', "campaign.kind"),
    ("zero_members", "[campaign]\nmembers = 0", "campaign.members"),
    ("float_members", "[campaign]\nmembers = 5.0", "campaign.members"),
    ("zero_chunk", "[campaign]\nchunk_size = 0", "campaign.chunk_size"),
    ("negative_seed", "[campaign]\nseed = -1", "campaign.seed"),
    ("bad_turbulence_seed", '[turbulence]\nseed = "each"', "turbulence.seed"),
    ("bad_guidance", '[vehicle]\nguidance = "lqr"', "vehicle.guidance"),
    ("bad_velocity", "[initial]\nvelocity_mps = [50, 0]", "initial.velocity_mps"),
    ("bad_velocity_frame", '[initial]\nvelocity_frame = "wind"', "initial.velocity_frame"),
    ("bad_bool", '[environment]\nearth_rotation = "yes"', "environment.earth_rotation"),
    ("bad_decimation", "[outputs]\ndecimation = 0", "outputs.decimation"),
    ("history_out_of_range", "[campaign]\nmembers = 3\n[outputs]\nhistory_members = [0, 3]", "outputs.history_members"),
    ("history_duplicates", "[outputs]\nhistory_members = [0, 0]", "outputs.history_members"),
    ("section_not_table", "simulation = 3", "simulation"),
]


NEEDS_VEHICLE = ("negative_k_sigma_draw", "zero_isp_scale")  # checked on the draws, after loading


@pytest.mark.parametrize("case, body, key", BAD, ids=[b[0] for b in BAD])
def test_invalid_campaign_names_the_key(tmp_path, case, body, key):
    if case in NEEDS_VEHICLE and not VEHICLE.is_file():
        pytest.skip("needs the reference vehicle")
    path = write(tmp_path, body + "\n")
    with pytest.raises(InputError) as err:
        load_campaign(path)
    assert err.value.column == key, str(err.value)
    assert err.value.file == str(path.resolve())


def test_missing_data_files_and_toml_errors(tmp_path):
    missing = tmp_path / "nowhere" / "vehicle.toml"
    path = write(tmp_path, "", vehicle=missing)
    with pytest.raises(InputError) as err:
        load_campaign(path)
    assert err.value.column == "vehicle.file" and str(missing) in str(err.value)
    if VEHICLE.is_file():
        path = write(tmp_path, "", wind=tmp_path / "nowind.csv")
        with pytest.raises(InputError) as err:
            load_campaign(path)
        assert err.value.column == "environment.wind_file"
    broken = tmp_path / "broken.toml"
    broken.write_text("[campaign]\nmembers = 3\nseed = = 1\n", encoding="utf-8")
    with pytest.raises(InputError) as err:
        load_campaign(broken)
    assert err.value.row == 3
    with pytest.raises(InputError) as err:
        load_campaign(tmp_path / "absent.toml")
    assert err.value.file == str(tmp_path / "absent.toml")


@needs_data
def test_relative_paths_are_relative_to_the_campaign_file(tmp_path):
    (tmp_path / "sub").mkdir()
    shutil.copy(WIND, tmp_path / "wind.csv")
    path = tmp_path / "sub" / "c.toml"
    path.write_text(
        f'[vehicle]\nfile = "{VEHICLE.as_posix()}"\n[environment]\nwind_file = "../wind.csv"\n', encoding="utf-8"
    )
    c = load_campaign(path)
    assert Path(c.config["environment"]["wind_file"]) == (tmp_path / "wind.csv").resolve()


# --------------------------------------------------------------------------- resolved TOML, fingerprint
@needs_data
def test_resolved_toml_reloads_to_the_same_campaign(tmp_path):
    c = load_campaign(CAMPAIGNS / "mc_seed_k_sigma.toml", overrides=["campaign.members=20"])
    (tmp_path / "elsewhere").mkdir()
    again = tmp_path / "elsewhere" / "resolved.toml"
    again.write_text(c.resolved_toml(), encoding="utf-8")
    d = load_campaign(again)
    assert d.config == c.config
    assert d.fingerprint() == c.fingerprint()
    for name, arr in c.members().to_dict().items():
        np.testing.assert_array_equal(d.members().to_dict()[name], arr)


def _copy_data(folder: Path) -> tuple[Path, Path]:
    """The reference vehicle with its aero table and the wind, copied into ``folder``."""
    (folder / "aero").mkdir()
    (folder / "vehicles").mkdir()
    shutil.copy(VEHICLE, folder / "vehicles" / VEHICLE.name)
    aero = Path(api.load_vehicle(VEHICLE).aero_path)
    shutil.copy(aero, folder / "aero" / aero.name)  # the vehicle names it relative to itself
    assert f'"../aero/{aero.name}"' in VEHICLE.read_text(encoding="utf-8")
    shutil.copy(WIND, folder / "wind.csv")
    return folder / "vehicles" / VEHICLE.name, folder / "wind.csv"


@needs_data
def test_fingerprint_tracks_options_and_data_not_formatting(tmp_path):
    vehicle, wind = _copy_data(tmp_path)
    body = """
        [campaign]
        members = 5
        description = "first"
        [turbulence]
        model = "thesis"
        [dispersions]
        k_sigma = { dist = "normal_clipped", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }
    """
    path = write(tmp_path, body, vehicle=vehicle, wind=wind)
    fp = load_campaign(path).fingerprint()
    assert len(fp) == 64 and int(fp, 16) >= 0
    # whitespace, comments, key order, the description: same fingerprint
    reformatted = path.read_text(encoding="utf-8").replace("\n", "   # a comment\n\n")
    reformatted = reformatted.replace('description = "first"', 'description = "second"')
    reformatted = reformatted.replace("members = 5", "members   =   5")
    path.write_text(reformatted, encoding="utf-8")
    assert load_campaign(path).fingerprint() == fp
    # an option: different
    assert load_campaign(path, overrides=["turbulence.model=milspec"]).fingerprint() != fp
    assert load_campaign(path, overrides=["dispersions.k_sigma.std=0.1"]).fingerprint() != fp
    assert load_campaign(path, overrides=["campaign.seed=1"]).fingerprint() != fp
    # a data file: different (wind, vehicle, aero table)
    w = wind.read_text(encoding="utf-8")
    wind.write_text(w.replace("\n0,", "\n0.0,", 1) if "\n0," in w else w + "\n", encoding="utf-8")
    fp_wind = load_campaign(path).fingerprint()
    assert fp_wind != fp
    vehicle.write_text(vehicle.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    fp_vehicle = load_campaign(path).fingerprint()
    assert fp_vehicle != fp_wind
    aero = Path(load_campaign(path).vehicle.aero_path)
    aero.write_text(aero.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    assert load_campaign(path).fingerprint() != fp_vehicle


@needs_data
@pytest.mark.parametrize("campaign", ["default", "sounding_rocket", "whole_ascent"])
def test_initial_state_vars_name_every_variable_the_initial_state_sets(campaign):
    """The members' check builds only system.INITIAL_STATE_VARS: every other variable of the
    whole initial State still holds its declared init value, on the pad, on a rail and for a
    staged orbital vehicle (a variable that initial_state sets but the list leaves out would be
    checked as its init value, or not be found)."""
    from taichi_launch.core import system as S

    setup = load_campaign(REPO / "campaigns" / f"{campaign}.toml", overrides=["campaign.members=3"]).setup()
    sys_ = S.build_system(setup)
    full, part = S.initial_state(setup, sys_), S.initial_state(setup, sys_, S.INITIAL_STATE_VARS)
    for v in S.STATE_VARS:
        a = getattr(full, v.name)
        if v.name in S.INITIAL_STATE_VARS:
            assert np.array_equal(a, getattr(part, v.name), equal_nan=True), v.name
        else:
            assert np.array_equal(a, np.full_like(a, v.init), equal_nan=True), v.name
            with pytest.raises(AttributeError, match="not allocated in this partial State"):
                getattr(part, v.name)
    with pytest.raises(ValueError, match="declared State variables"):
        S.empty_state(2, sys_, ("r_I", "no_such_variable"))
    with pytest.raises(ValueError, match="INITIAL_STATE_VARS"):
        S.initial_state(setup, sys_, ("r_I", "v_I"))
