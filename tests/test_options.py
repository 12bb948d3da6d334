"""The one option schema (taichi_launch/core/options.py) drives campaign files, make_setup, the CLI
and the docs; the 6-DOF options of issue 9 are refused with a one-line error naming the key."""

import inspect
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.batch.config import load_campaign
from taichi_launch.core import options
from taichi_launch.errors import InputError

REPO = Path(__file__).resolve().parents[1]


def test_docs_table_is_generated_from_the_schema():
    assert (REPO / "docs" / "options.md").read_text() == options.docs_page()


def test_make_setup_defaults_come_from_the_schema():
    sig = inspect.signature(api.make_setup).parameters
    for o in options.OPTIONS:
        if o.kw in sig and sig[o.kw].default is not inspect.Parameter.empty and o.default is not None:
            assert sig[o.kw].default == (tuple(o.default) if isinstance(sig[o.kw].default, tuple) else o.default), o.key


def test_every_keyword_option_reaches_make_setup():
    sig = inspect.signature(api.make_setup).parameters
    assert [o.key for o in options.OPTIONS if o.kw and o.kw not in sig] == []


def test_campaign_maps_every_option_onto_make_setup(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(
        "[earth]\nrotation_rate_rad_s = 0.0\nj2 = 0.0\nradius_m = 6371000.0\n"
        '[initial]\nroll_deg = 12.0\nrates_deg_s = [1.0, 2.0, 3.0]\nrates_frame = "body"\n'
        "[simulation]\ngate_airspeed_mps = 5.0\nground_altitude_m = -10.0\nduration_s = 1.0\n"
    )
    s = load_campaign(f).setup()
    assert s.earth.omega_e == 0.0 and s.earth.j2 == 0.0 and s.earth.radius == 6371000.0
    assert s.roll == pytest.approx(np.radians(12.0)) and s.w0_frame == "body"
    np.testing.assert_allclose(s.w0, np.radians([1.0, 2.0, 3.0]))
    assert s.gate_airspeed == 5.0 and s.ground_altitude == -10.0


BAD = [
    ("[initial]\nquaternion = [1.0, 0.1, 0.0, 0.0]", "initial.quaternion", "unit quaternion"),
    ("[initial]\nrates_deg_s = [1.0, 0.0, 0.0]", "initial.rates_frame", "rates without a frame"),
    ("[earth]\nradius_m = -6.4e6", "earth.radius_m", "> 0.0"),
    ("[earth]\nmu_m3_s2 = 0.0", "earth.mu_m3_s2", "> 0.0"),
    (
        '[site]\nlat_deg = 10.0\n[initial]\nposition_m = [7e6, 0.0, 0.0]\nposition_frame = "eci"',
        "site.lat_deg",
        "not both",
    ),
    ("[initial]\nposition_m = [7e6, 0.0, 0.0]", "initial.position_frame", "ecef"),
]


@pytest.mark.parametrize("body, key, text", BAD, ids=[b[1] for b in BAD])
def test_bad_6dof_input_names_the_key(tmp_path, body, key, text):
    f = tmp_path / "bad.toml"
    f.write_text(body + "\n")
    with pytest.raises(InputError) as err:
        load_campaign(f)
    assert err.value.column == key and text in str(err.value)


@pytest.mark.slow
def test_bad_input_from_the_cli_is_one_line_and_exit_2(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(BAD[0][0] + "\n")
    out = subprocess.run(
        [sys.executable, "-m", "taichi_launch.cli", "campaign", str(f), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert out.returncode == 2
    err = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and "initial.quaternion" in err[0], out.stderr
    assert not (tmp_path / "out").exists()  # nothing is run, no folder is made


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(w0_deg_s=(1.0, 0.0, 0.0)), "rates without a frame"),
        (dict(turbulence="gusty"), "turbulence"),
        (dict(roll_deg=[0.0, 400.0]), "roll_deg"),
        (dict(dt=-1.0), "dt"),
    ],
)
def test_make_setup_checks_through_the_schema(kwargs, match):
    with pytest.raises(ValueError, match=match):
        api.make_setup(n_members=2, duration=1.0, **kwargs)


def _simulate(tmp_path, *flags):
    exe = Path(sys.executable).with_name("taichi-launch")
    return subprocess.run(
        [str(exe), "simulate", "--duration", "0.5", "--out", str(tmp_path / "out"), *flags],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )


@pytest.mark.slow
def test_simulate_flags_come_from_the_schema(tmp_path):
    out = _simulate(
        tmp_path,
        "--omega-e",
        "0",
        "--j2",
        "0",
        "--roll",
        "20",
        "--rates",
        "1",
        "2",
        "3",
        "--rates-frame",
        "body",
        "--turbulence",
        "vonkarman",
    )
    assert out.returncode == 0, out.stderr
    import pandas as pd

    s = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    assert s["status"].iloc[0] == "ok" and s["t_end"].iloc[0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    "flags, text",
    [
        (("--rates", "1", "0", "0"), "rates without a frame"),
        (("--quaternion", "1", "0.1", "0", "0"), "q0"),
        (("--earth-radius", "-1"), "earth_radius_m"),
        (("--mu", "0"), "mu"),
        (("--position", "7e6", "0", "0"), "r0_frame"),
    ],
)
@pytest.mark.slow
def test_simulate_bad_6dof_input_is_one_line_exit_2(tmp_path, flags, text):
    out = _simulate(tmp_path, *flags)
    assert out.returncode == 2
    err = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and text in err[0], out.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_campaign_disperses_the_initial_state_per_member(tmp_path):
    """[dispersions.initial]: roll and a rate component per member, reproducible, in the summary
    inputs and in the state at t = 0 (pitch 60 deg: away from the Euler singularity at 90)."""
    from scipy.spatial.transform import Rotation

    from taichi_launch.core import finalize, system

    f = tmp_path / "c.toml"
    f.write_text(
        '[campaign]\nmembers = 6\nseed = 7\n[initial]\nrates_frame = "body"\nelevation_deg = 60.0\n'
        "[simulation]\nduration_s = 0.1\n[dispersions.initial]\n"
        'roll_deg = { dist = "uniform", min = -20.0, max = 20.0 }\n'
        'rates_deg_s.2 = { dist = "normal", mean = 0.0, std = 2.0 }\n'
    )
    c = load_campaign(f)
    assert c.dispersed()[-2:] == ["initial.roll_deg", "initial.rates_deg_s.2"]
    (tmp_path / "resolved.toml").write_text(c.resolved_toml())  # the campaign as run reloads
    again = load_campaign(tmp_path / "resolved.toml")
    assert again.fingerprint() == c.fingerprint()
    np.testing.assert_array_equal(again.members().initial["initial.roll_deg"], c.members().initial["initial.roll_deg"])
    setup = c.chunk_setup(slice(2, 5))
    roll = c.members().initial["initial.roll_deg"][2:5]
    st = system.initial_state(setup, system.build_system(setup))
    cols = finalize.end_state_columns(system.build_system(setup), st, setup.members)
    idx = {k: i for i, k in enumerate(system.FINAL_COLUMNS)}
    np.testing.assert_allclose(np.degrees(cols[:, idx["roll_end"]]), roll, atol=1e-9)
    R = Rotation.from_quat(st.q[:, [1, 2, 3, 0]]).as_matrix()
    earth_B = np.einsum("nji,j->ni", R, [0.0, 0.0, 7.292115e-5])
    np.testing.assert_allclose(
        np.degrees(cols[:, idx["r_end"]] - earth_B[:, 2]), c.members().initial["initial.rates_deg_s.2"][2:5], atol=1e-9
    )
    res = api.run(setup)
    np.testing.assert_array_equal(res.summary["initial.roll_deg"], roll)
    assert list(res.summary["member"]) == [2, 3, 4]


def test_initial_dispersion_values_are_checked(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(
        '[campaign]\nmembers = 50\n[dispersions.initial]\nelevation_deg = { dist = "normal", mean = 89.0, std = 5.0 }\n'
    )
    with pytest.raises(InputError) as err:
        load_campaign(f)
    assert err.value.column == "dispersions.initial.elevation_deg"
    f.write_text(
        '[campaign]\nmembers = 5\n[dispersions.initial]\nrates_deg_s.0 = { dist = "normal", mean = 0.0, std = 5.0 }\n'
    )
    with pytest.raises(InputError, match="rates without a frame"):
        load_campaign(f)
