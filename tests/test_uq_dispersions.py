"""The dispersions that issue 15 left for last: a per-member choice among several wind profiles,
the sparse aero table's reference geometry and the launch site, as per-member runtime constants.

Whole-simulation kernel vs numpy parity (the style of tests/test_uq_parity.py, 1e-9), and the
exactness rule of the wind choice: a member whose profile is A flies bit for bit as in a run
where A is the only profile, on both backends.
"""

from pathlib import Path

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch import system as S
from taichi_launch.setup import make_members

N = 24
TESTS_DATA = Path(__file__).parent / "data"
#: The profiles: the shipped moderate wind (161 rows), a 3-row test profile, calm (1 row).
WINDS = (api.DEFAULT_WIND, TESTS_DATA / "wind_short_ned.csv", None)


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
    g = np.random.default_rng(7)
    members = make_members(
        n,
        seed=g.integers(0, 2**63, n, dtype=np.uint64),
        k_sigma=g.uniform(0.7, 1.3, n),
        k_e=g.uniform(0.5, 1.5, n),
        constants=_constants(n) if constants is None else constants,
    )
    return api.make_setup(
        wind=list(wind) if isinstance(wind, tuple) else wind,
        members=members,
        duration=duration,
        turbulence="milspec",
        history_members=np.arange(0, n, 5),
        decimation=6,
        v0=(50.0, 0.0, 0.0),
    )


def _numeric(df):
    return [c for c in df.select_dtypes("number").columns]


def _close(a, b, rel=1e-9):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    both_nan = np.isnan(a) & np.isnan(b)
    scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 0.0
    return both_nan | (np.abs(a - b) <= rel * np.maximum(np.abs(b), scale))


# --------------------------------------------------------------------------- host side (no kernel)
def test_the_new_constants_are_dispersible_and_checked():
    sys = S.build_system(_setup(n=3, duration=1.0))
    assert sys.wind.n_profiles == 3 and sys.wind.names == ("moderate_ned.csv", "wind_short_ned.csv", "none")
    assert tuple(sys.wind.p_n) == (161, 3, 1) and sys.wind.p_alt.shape == (3, 161)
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
    assert len(ker.history) == len(ref.history) > 0
    for col in _numeric(ref.history):
        assert _close(ker.history[col], ref.history[col]).all(), col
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
        for m in (0, 15):  # recorded members flying profile 0
            x = hm[hm["member"] == m][_numeric(ho)].to_numpy(float)
            y = ho[ho["member"] == m][_numeric(ho)].to_numpy(float)
            assert x.size > 0
            np.testing.assert_array_equal(x, y)
