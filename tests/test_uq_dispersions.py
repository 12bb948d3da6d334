"""The dispersions that issue 15 left for last: a per-member choice among several wind profiles,
the sparse aero table's reference geometry and the launch site, as per-member runtime constants.

Whole-simulation kernel vs numpy parity (the style of tests/test_uq_parity.py, 1e-9), and the
exactness rule of the wind choice: a member whose profile is A flies bit for bit as in a run
where A is the only profile, on both backends.
"""

from pathlib import Path

import numpy as np
import pytest
from test_parity_simulation import _close, assert_histories_agree
from test_uq_parity import _setup as _parity_setup

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.core.setup import make_members
from taichi_launch.inputs.wind_csv import load_wind_csv

N = 24
WF = "dispersions.environment.wind_file"
TESTS_DATA = Path(__file__).parent / "data"
#: The profiles: the shipped moderate wind (ROWS rows), a 3-row test profile, calm (1 row).
WINDS = (api.DEFAULT_WIND, TESTS_DATA / "wind_short_ned.csv", None)
ROWS = load_wind_csv(api.DEFAULT_WIND).altitude_m.size


def _constants(n, profiles=True):
    """The new per-member constants (and every member's profile, members cycling 0, 1, 2)."""
    g = np.random.default_rng(151)
    h = g.uniform(0.0, 40.0, n)
    out = {
        "aero.a_ref": g.normal(7.07, 0.2, n),
        "aero.l_ref": g.normal(30.0, 0.5, n),
        "aero.mrp_x": g.normal(30.0, 0.3, n),
        "aero.mrp_z": g.normal(0.0, 0.02, n),
        "earth.lat": np.radians(g.normal(5.2, 0.5, n)),
        "earth.lon": np.radians(g.normal(-52.8, 0.5, n)),
        "earth.h_site": h,
        "earth.h_pad": h,
        "earth.azimuth": np.radians(g.uniform(60.0, 120.0, n)),
    }
    if profiles:
        out["wind.profile"] = (np.arange(n) % 3).astype(np.float64)
    return out


def _setup(wind=WINDS, constants=None, n=N, duration=12.0):
    """tests/test_uq_parity.py's setup (history of every 8th member) with these constants."""
    return _parity_setup(
        n, duration, _constants(n) if constants is None else constants, list(wind) if isinstance(wind, tuple) else wind
    )


def _numeric(df):
    return [c for c in df.select_dtypes("number").columns]


# --------------------------------------------------------------------------- host side (no kernel)
def test_the_new_constants_are_dispersible_and_checked():
    sys = S.build_system(_setup(n=3, duration=1.0))
    assert sys.wind.n_profiles == 3 and sys.wind.names == ("moderate_ned.csv", "wind_short_ned.csv", "none")
    assert tuple(sys.wind.p_n) == (ROWS, 3, 1) and sys.wind.p_alt.shape == (3, ROWS)
    assert set(_constants(3)) <= set(sys.disp.names) <= set(S.dispersible_constants(sys))
    assert ("wind", "n_profiles", 3) in S.structure_key(sys)
    one = S.build_system(_setup(WINDS[0], constants={}, n=3, duration=1.0))
    assert one.wind.n_profiles == 1 and "wind.profile" not in S.dispersible_constants(one)
    with pytest.raises(ValueError, match="wind.profile"):  # one profile: nothing to choose
        S.build_system(_setup(WINDS[0], constants={"wind.profile": np.zeros(3)}, n=3, duration=1.0))
    with pytest.raises(ValueError, match=r"wind.profile: a profile index in 0..2 .* 3.0 for member 1"):
        S.build_system(_setup(constants={"wind.profile": np.array([0.0, 3.0, 1.0])}, n=3, duration=1.0))
    with pytest.raises(ValueError, match="wind.profile"):
        S.build_system(_setup(constants={"wind.profile": np.array([0.0, 0.5, 1.0])}, n=3, duration=1.0))
    with pytest.raises(ValueError, match="earth.omega_e"):  # a physical constant, not an input
        S.build_system(_setup(constants={"earth.omega_e": np.zeros(3)}, n=3, duration=1.0))
    assert S.constant_unit("aero.a_ref") == "m^2" and S.constant_unit("earth.azimuth") == "rad"


def test_initial_state_follows_each_members_site():
    setup = _setup(n=3, duration=1.0)
    sys = S.build_system(setup)
    c = setup.members.constants
    state = S.initial_state(setup, sys)
    for j in range(3):  # member j alone, with its site as the setup's
        one = api.make_setup(
            members=make_members(1),
            lat_deg=np.degrees(c["earth.lat"][j]),
            lon_deg=np.degrees(c["earth.lon"][j]),
            h_m=c["earth.h_site"][j],
            azimuth_deg=np.degrees(c["earth.azimuth"][j]),
            v0=(50.0, 0.0, 0.0),
        )
        ref = S.initial_state(one, S.build_system(one))
        for name in ("r_I", "v_I", "q", "w_I", "pad_E", "up_E", "held"):
            np.testing.assert_array_equal(getattr(state, name)[j], getattr(ref, name)[0], err_msg=name)


def test_numpy_member_with_the_shared_values_flies_as_an_undispersed_one():
    shared = S.runtime_constants(S.build_system(_setup(n=2, duration=1.0, constants={})))
    c = {k: np.array([shared[k], v[1]]) for k, v in _constants(2, profiles=False).items()}
    disp = api.run(_setup(WINDS[0], constants=c, n=2, duration=3.0), backend="numpy").summary
    plain = api.run(_setup(WINDS[0], constants={}, n=2, duration=3.0), backend="numpy").summary
    num = [k for k in _numeric(plain) if k in disp]
    np.testing.assert_array_equal(disp[num].iloc[0].to_numpy(), plain[num].iloc[0].to_numpy())
    assert disp["q_dyn_max"].iloc[1] != plain["q_dyn_max"].iloc[1]  # the dispersion matters


# --------------------------------------------------------------------------- both backends
@pytest.fixture(scope="module")
def runs(ti_cpu):
    """numpy and kernel results of the three-profile setup and of the same members with the
    moderate wind as the only profile."""
    from taichi_launch.kernels.backend import Session

    session = Session("cpu")
    multi = _setup()
    only_a = _setup(WINDS[0], constants=_constants(N, profiles=False))
    return {
        "multi": (api.run(multi, backend="numpy"), api.run(multi, backend="taichi", session=session)),
        "only_a": (api.run(only_a, backend="numpy"), api.run(only_a, backend="taichi", session=session)),
    }


@pytest.mark.slow
def test_kernel_matches_numpy_with_wind_profiles_geometry_and_site(runs):
    ref, ker = runs["multi"]
    assert list(ker.summary["status"]) == list(ref.summary["status"])
    worst = 0.0
    for col in _numeric(ref.summary):
        ok = _close(ker.summary[col], ref.summary[col])
        assert ok.all(), (col, ker.summary[col][~ok].head(), ref.summary[col][~ok].head())
        a, b = ker.summary[col].to_numpy(float), ref.summary[col].to_numpy(float)
        fin = np.isfinite(b) & (b != 0)
        worst = max(worst, float(np.max(np.abs(a[fin] - b[fin]) / np.abs(b[fin]), initial=0.0)))
    assert_histories_agree(ref.history, ker.history)
    print(f"worst summary relative difference kernel vs numpy: {worst:.2e}")
    # each member flew its own profile: the names, and the spread is real
    s = ref.summary
    assert list(s["wind.profile"]) == [j % 3 for j in range(N)]
    assert list(s["wind.profile_name"][:3]) == ["moderate_ned.csv", "wind_short_ned.csv", "none"]
    assert list(ker.summary["wind.profile_name"]) == list(s["wind.profile_name"])
    assert s.groupby("wind.profile")["v_east_end"].mean().nunique() == 3
    assert s["q_alpha_tot_max"].std() > 0


@pytest.mark.slow
def test_members_of_profile_a_fly_exactly_as_with_a_alone(runs):
    """Bit for bit, on both backends: the stacked-table lookup is today's lookup."""
    a = np.arange(N) % 3 == 0
    for backend in (0, 1):
        multi, only = runs["multi"][backend].summary, runs["only_a"][backend].summary
        cols = [c for c in _numeric(only) if c in multi]
        np.testing.assert_array_equal(multi.loc[a, cols].to_numpy(float), only.loc[a, cols].to_numpy(float))
        assert not np.array_equal(multi.loc[~a, "v_east_end"], only.loc[~a, "v_east_end"])
        hm, ho = runs["multi"][backend].history, runs["only_a"][backend].history
        recorded = [m for m in ho["member"].unique() if m % 3 == 0]
        assert recorded  # recorded members flying profile 0
        for m in recorded:
            x = hm[hm["member"] == m][_numeric(ho)].to_numpy(float)
            y = ho[ho["member"] == m][_numeric(ho)].to_numpy(float)
            assert x.size > 0
            np.testing.assert_array_equal(x, y)


# --------------------------------------------------------------------------- campaign files
CAMPAIGN = """
[campaign]
members = {members}
seed = 15
design = "{design}"
chunk_size = {chunk}
[turbulence]
model = "milspec"
[simulation]
duration_s = {duration}
[initial]
velocity_mps = [50.0, 0.0, 0.0]
[dispersions]
k_sigma = {{ dist = "uniform", min = 0.7, max = 1.3 }}
environment.wind_file = {{ dist = "discrete", values = ["winds/a.csv", "winds/b.csv", "none"], weights = [2, 1, 1] }}
site.azimuth_deg = {{ dist = "normal", mean = 90.0, std = 5.0 }}
site.h_m = {{ dist = "uniform", min = 0.0, max = 30.0 }}
site.lat_deg = {{ dist = "normal", mean = 5.2, std = 0.1 }}
vehicle.aero.reference_area_m2 = {{ dist = "normal", mean = 7.07, std = 0.1 }}
vehicle.aero.moment_reference_point_m.0 = {{ dist = "uniform", min = 29.5, max = 30.5 }}
"""


def _campaign(tmp_path, members=2000, design="sobol", chunk=500, duration=12.0, extra="", overrides=(), folder="c"):
    import shutil

    from taichi_launch.batch.config import load_campaign

    d = tmp_path / folder
    if not (d / "winds").is_dir():
        (d / "winds").mkdir(parents=True)
        shutil.copy(api.DEFAULT_WIND, d / "winds" / "a.csv")
        shutil.copy(TESTS_DATA / "wind_short_ned.csv", d / "winds" / "b.csv")
    p = d / "case.toml"
    p.write_text(CAMPAIGN.format(members=members, design=design, chunk=chunk, duration=duration) + extra)
    return load_campaign(p, overrides)


@pytest.mark.parametrize("design", ["mc", "lhs", "sobol"])
def test_campaign_draws_profiles_with_their_weights_and_the_new_paths(tmp_path, design):
    c = _campaign(tmp_path, design=design)
    m = c.members().constants
    p = m["wind.profile"]
    assert set(np.unique(p)) == {0.0, 1.0, 2.0}
    shares = np.bincount(p.astype(int)) / p.size
    np.testing.assert_allclose(shares, [0.5, 0.25, 0.25], atol=4 * np.sqrt(0.25 / p.size))
    assert [w.altitude_m.size for w in c.winds] == [ROWS, 3, 1]
    assert c.config["environment"]["wind_file"].endswith("a.csv")  # the resolved campaign names profile 0
    np.testing.assert_allclose(np.degrees(m["earth.azimuth"]).mean(), 90.0, atol=0.5)
    np.testing.assert_array_equal(m["earth.h_pad"], m["earth.h_site"])  # the ground follows the pad
    assert np.all((m["earth.h_site"] >= 0) & (m["earth.h_site"] <= 30))
    assert {"aero.a_ref", "aero.mrp_x", "earth.lat"} <= set(m)
    assert {"wind.profile", "earth.azimuth", "aero.a_ref", "earth.h_site"} <= set(c.dispersed())
    assert "earth.h_pad" not in c.dispersed()
    setup = c.chunk_setup(slice(10, 20))
    assert len(setup.wind_profiles) == 3 and setup.members.constants["wind.profile"].shape == (10,)
    assert set(c.data_files()) >= {"wind.0", "wind.1", "wind.2"} and c.data_files()["wind.2"] is None


def test_campaign_inputs_do_not_depend_on_chunking_resume_or_folder(tmp_path):
    import shutil

    from taichi_launch.batch.config import load_campaign

    a = _campaign(tmp_path, members=300)
    b = _campaign(tmp_path, members=300, overrides=["campaign.chunk_size=37"])
    for k, v in a.members().to_dict().items():
        np.testing.assert_array_equal(v, b.members().to_dict()[k])
        for sl in b.chunks():
            np.testing.assert_array_equal(b.chunk_setup(sl).members.to_dict()[k], v[sl])
    again = load_campaign(_write(tmp_path / "elsewhere", a.resolved_toml()))  # what a resume reloads
    assert again.fingerprint() == a.fingerprint()
    for k, v in a.members().to_dict().items():
        np.testing.assert_array_equal(v, again.members().to_dict()[k])
    more = _campaign(tmp_path, members=600)  # sobol: a prefix-stable design
    np.testing.assert_array_equal(more.members().constants["wind.profile"][:300], a.members().constants["wind.profile"])
    shutil.copytree(tmp_path / "c", tmp_path / "moved")  # the files' contents count, not where they are
    moved = _campaign(tmp_path, members=300, folder="moved")
    assert moved.fingerprint() == a.fingerprint()
    (tmp_path / "moved" / "winds" / "b.csv").write_text(
        (TESTS_DATA / "wind_short_ned.csv").read_text() + "9500,0,0,0\n"
    )
    assert _campaign(tmp_path, members=300, folder="moved").fingerprint() != a.fingerprint()


def _write(folder, text):
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "resolved.toml"
    p.write_text(text)
    return p


def test_a_list_of_wind_files_is_a_sweep(tmp_path):
    extra = '\nk_e = { dist = "fixed", value = 1.0 }\n'
    c = _campaign(
        tmp_path,
        members=4,
        design="mc",
        extra=extra,
        overrides=[WF + '={dist="list", values=["winds/b.csv", "none", "winds/b.csv", "winds/a.csv"]}'],
    )
    np.testing.assert_array_equal(c.members().constants["wind.profile"], [0.0, 1.0, 0.0, 2.0])
    assert [w.altitude_m.size for w in c.winds] == [3, 1, ROWS]


def test_site_height_leaves_a_given_ground_alone(tmp_path):
    c = _campaign(tmp_path, members=50, overrides=["simulation.ground_altitude_m=0.0"])
    assert "earth.h_site" in c.members().constants and "earth.h_pad" not in c.members().constants


@pytest.mark.parametrize(
    "override, key",
    [
        (WF + '={dist="normal", mean=1.0, std=0.1}', WF + ".dist"),
        (WF + '={dist="discrete", values=[1, 2]}', WF + ".values"),
        ('dispersions.environment.wind_file={dist="discrete", values=["winds/a.csv", "nope.csv"]}',
         "dispersions.environment.wind_file.values"),
        ('dispersions.environment.wind_file={dist="discrete", values=["winds/a.csv", "winds/a.csv"]}',
         "dispersions.environment.wind_file.values"),
        ('dispersions.environment.wind_file={dist="discrete", values=["winds/a.csv", "none"], weights=[1.0]}',
         "dispersions.environment.wind_file.weights"),
        ('dispersions.environment.wind_file={dist="discrete", values=["winds/a.csv", "none"], weights=[-1.0, 2.0]}',
         "dispersions.environment.wind_file.weights"),
        ('dispersions.environment.wind_file={dist="discrete", values=["winds/a.csv"], mean=1.0}',
         "dispersions.environment.wind_file.mean"),
        ("environment.wind_file=" + str(api.DEFAULT_WIND.parent / "jetstream_ned.csv"), "environment.wind_file"),
        ('dispersions.environment.wind_frame={dist="fixed", value=1.0}', "dispersions.environment.wind_frame"),
        ('dispersions.site.lat_deg={dist="normal", mean=89.9, std=1.0}', "dispersions.site.lat_deg"),
        ('dispersions.site.colour={dist="normal", mean=1.0, std=1.0}', "dispersions.site.colour"),
        ('dispersions.vehicle.aero.reference_area_m2={dist="normal", mean=0.01, std=1.0}',
         "dispersions.vehicle.aero.reference_area_m2"),
        ('dispersions.vehicle.aero.reference_radius_m={dist="normal", mean=1.5, std=0.01}',
         "dispersions.vehicle.aero.reference_radius_m"),
        ('correlations.names=["environment.wind_file", "k_sigma"]', "correlations.names"),
        ("initial.position_m=[6378137.0, 0.0, 0.0]", "dispersions.site.lat_deg"),
    ],
)  # fmt: skip
def test_bad_new_dispersions_name_the_key(tmp_path, override, key):
    from taichi_launch.errors import InputError

    extra = {
        "initial.position_m": ['initial.position_frame="ecef"'],
        "correlations.names": ["correlations.matrix=[[1.0, 0.5], [0.5, 1.0]]"],
    }.get(override.partition("=")[0], [])
    with pytest.raises(InputError) as e:
        _campaign(tmp_path, members=200, design="mc", overrides=[override, *extra])
    assert e.value.column == key, str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.slow
def test_campaign_runs_and_reports_the_profiles(tmp_path):
    """numpy, two chunks, through the runner and the report: the summary records each member's
    profile, the report shows the peaks by profile (the window open from lift-off: 3 s of flight
    never reach the default window's 20 kPa) and the drivers leave the category out."""
    import pandas as pd

    from taichi_launch.batch.run import run_campaign

    lift_off = ["window.start_q_dyn_pa=0.0", "window.end_q_dyn_pa=0.0"]
    c = _campaign(tmp_path, members=8, design="mc", chunk=4, duration=3.0, overrides=lift_off)
    out = tmp_path / "out"
    run_campaign(c, out, backend="numpy", show_progress=False)
    s = pd.read_parquet(out / "summary.parquet")
    names = ["a.csv", "b.csv", "none"]
    assert list(s["wind.profile_name"]) == [names[int(j)] for j in c.members().constants["wind.profile"]]
    md = (out / "report.md").read_text()
    assert "Peaks by wind.profile_name" in md and (out / "figures" / "box_by_wind_profile.png").stat().st_size > 1000
    tab = pd.read_csv(out / "tables" / "peaks_by_wind_profile.csv")
    assert tab["members"].sum() == 8 and set(tab["wind.profile_name"]) <= set(names)
    drivers = pd.read_csv(out / "tables" / "drivers.csv")
    assert "wind.profile" not in set(drivers["input"]) and "earth.azimuth" in set(drivers["input"])
