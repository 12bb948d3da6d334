"""One API shaped like the campaign file (issue 30 item 2): every key of every Setup section of
the one option schema, given as a campaign-file section, as a ``--set`` key and as an
``api.make_setup`` section (a dict and a ``Section`` record), gives the same Setup, field by
field (``setup.differences``), and one that differs from the defaults' (the key has an effect);
an unknown section or key is a one-line error naming it and the nearest valid name."""

import json

import numpy as np
import pytest

from taichi_launch import api
from taichi_launch.batch.config import load_campaign
from taichi_launch.core import options
from taichi_launch.core.setup import differences
from taichi_launch.errors import InputError

#: The campaign every case starts from (two members, a short flight); a case's keys replace these.
BASE = {"campaign": {"members": 2}, "simulation": {"duration_s": 0.5}}

SHIPPED = api.REPO_DATA


def _atmosphere(tmp_path):
    """A user atmosphere file: an isothermal layer (rho = 1.2 exp(-h / 8.4 km), a = 330 m/s)."""
    z = np.arange(0.0, 5001.0, 500.0)
    rows = [f"{h:.1f},{1.2 * np.exp(-h / 8400.0):.10g},330.0" for h in z]
    f = tmp_path / "atm.csv"
    f.write_text("altitude_m,density_kg_m3,speed_of_sound_mps\n" + "\n".join(rows) + "\n")
    return str(f)


def _unframed_wind(tmp_path):
    """The moderate ENU wind profile without its "# frame:" line (its frame is then wind_frame's)."""
    text = (SHIPPED / "wind" / "moderate_enu.csv").read_text()
    f = tmp_path / "wind_noframe.csv"
    f.write_text("".join(line for line in text.splitlines(keepends=True) if "frame" not in line))
    return str(f)


_TARGET = {
    "vehicle.file": str(SHIPPED / "vehicles" / "vega_class.toml"),  # closed-loop upper-stage guidance
    "target.perigee_altitude_m": 200e3,
    "target.apogee_altitude_m": 300e3,
    "target.inclination_deg": 98.0,
}

#: key -> (value, other keys the value needs); a callable value takes tmp_path.
CASES = {
    "vehicle.file": (str(SHIPPED / "vehicles" / "sounding_rocket.toml"), {}),
    "vehicle.guidance": ("gravity_turn", {}),
    "environment.wind_file": ("none", {}),
    "environment.wind_frame": ("ENU", {"environment.wind_file": _unframed_wind}),
    "environment.altitude_model": ("wgs84", {}),
    "environment.earth_rotation": (False, {}),
    "environment.atmosphere_file": (_atmosphere, {}),
    "environment.atmosphere_interpolate": (False, {}),
    "earth.rotation_rate_rad_s": (0.0, {}),
    "earth.radius_m": (6371000.0, {}),
    "earth.mu_m3_s2": (3.9e14, {}),
    "earth.j2": (0.0, {}),
    "turbulence.model": ("off", {}),
    "turbulence.seed": (7, {}),
    "site.lat_deg": (10.0, {}),
    "site.lon_deg": (20.0, {}),
    "site.h_m": (100.0, {}),
    "site.azimuth_deg": (45.0, {}),
    "site.tower_height_m": (30.0, {}),
    "site.rail_length_m": (5.0, {}),
    "site.epoch": ("2027-01-01T00:00:00Z", {}),
    "initial.velocity_mps": ([1.0, 2.0, 3.0], {}),
    "initial.velocity_frame": ("ned", {}),
    "initial.elevation_deg": (80.0, {}),
    "initial.yaw_deg": (10.0, {}),
    "initial.roll_deg": (5.0, {}),
    "initial.quaternion": ([0.0, 1.0, 0.0, 0.0], {}),
    "initial.rates_deg_s": ([1.0, 2.0, 3.0], {"initial.rates_frame": "body"}),
    "initial.rates_frame": ("inertial", {}),
    "initial.earth_relative": (False, {}),
    "initial.velocity_earth_relative": (False, {}),
    "initial.rates_earth_relative": (False, {}),
    "initial.position_m": ([7e6, 0.0, 0.0], {"initial.position_frame": "eci"}),
    "initial.position_frame": ("ecef", {"initial.position_m": [0.0, 7e6, 0.0]}),
    "simulation.duration_s": (2.0, {}),
    "simulation.dt_s": (0.02, {}),
    "simulation.attitude_scheme": ("improved", {}),
    "simulation.stop_at_burnout": (False, {}),
    "simulation.hold_down": (False, {}),
    "simulation.aero": (False, {}),
    "simulation.thrust": (False, {}),
    "simulation.running_loads": (False, {}),
    "simulation.dt_schedule": ([{"dt_s": 1 / 30, "coast": True}], {}),
    "simulation.gate_airspeed_mps": (5.0, {}),
    "simulation.ground_altitude_m": (-10.0, {}),
    "window.start_time_s": (1.0, {}),
    "window.start_q_dyn_pa": (30000.0, {}),
    "window.start_mach": (0.5, {}),
    "window.start_height_m": (10.0, {}),
    "window.end_q_dyn_pa": (5000.0, {}),
    "window.stage_settle_s": (1.0, {}),
    "window.end_time_s": (100.0, {}),
    "window.end_mach": (5.0, {}),
    "window.end_altitude_m": (50000.0, {}),
    "envelopes.time_bins": (10, {}),
    "envelopes.time_max_s": (50.0, {}),
    "envelopes.altitude_bins": (20, {}),
    "envelopes.altitude_min_m": (100.0, {}),
    "envelopes.altitude_max_m": (50000.0, {}),
    "envelopes.mach_bins": (7, {}),
    "envelopes.mach_max": (4.0, {}),
    "target.perigee_altitude_m": (250e3, {k: v for k, v in _TARGET.items() if "perigee" not in k}),
    "target.apogee_altitude_m": (400e3, {k: v for k, v in _TARGET.items() if "apogee" not in k}),
    "target.inclination_deg": (51.6, {k: v for k, v in _TARGET.items() if "inclination" not in k}),
    "target.coast_apogee_bias_m": (1000.0, _TARGET),
    "outputs.decimation": (3, {}),
    "outputs.history_members": (1, {}),
}

API_KEYS = [o.key for o in options.OPTIONS if o.section in options.SETUP_SECTIONS and not o.campaign_only]


def test_every_key_of_a_setup_section_has_a_case():
    assert sorted(CASES) == sorted(API_KEYS)
    assert set(options.SETUP_SECTIONS) | set(options.CAMPAIGN_ONLY_SECTIONS) == set(options.SCHEMA)


def _sections(keys: dict) -> dict:
    out: dict = {}
    for key, v in keys.items():
        section, name = key.split(".", 1)
        out.setdefault(section, {})[name] = v
    return out


def _value(v) -> str:
    """A TOML value: JSON's strings, numbers, booleans and arrays are TOML's; a dict an inline table."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return json.dumps(v)


def _toml(sections: dict) -> str:
    lines = [f"[{s}]\n" + "".join(f"{k} = {_value(v)}\n" for k, v in kv.items()) for s, kv in sections.items()]
    return "".join(lines)


def _keys(key, tmp_path) -> dict:
    value, others = CASES[key]
    keys = {k: (v(tmp_path) if callable(v) else v) for k, v in others.items()}
    keys[key] = value(tmp_path) if callable(value) else value
    return keys


def _base(tmp_path):
    f = tmp_path / "base.toml"
    f.write_text(_toml(BASE))
    return f


@pytest.mark.parametrize("key", sorted(CASES))
def test_toml_section_set_key_and_api_section_give_the_same_setup(key, tmp_path):
    keys = _keys(key, tmp_path)
    merged = {s: dict(kv) for s, kv in BASE.items()}
    for s, kv in _sections(keys).items():
        merged.setdefault(s, {}).update(kv)
    f = tmp_path / "case.toml"
    f.write_text(_toml(merged))
    camp = load_campaign(f)
    from_toml = camp.setup()
    from_set = load_campaign(_base(tmp_path), overrides=[f"{k}={_value(v)}" for k, v in keys.items()]).setup()
    api_sections = {s: kv for s, kv in merged.items() if s != "campaign"}
    # the members are the campaign's (drawn from campaign.seed); turbulence.seed sets them itself
    members = {"n_members": 2} if key == "turbulence.seed" else {"members": camp.members()}
    from_dict = api.make_setup(**api_sections, **members)
    records = {s: options.Section(s, **kv) for s, kv in api_sections.items()}
    from_record = api.make_setup(**records, **members)
    assert differences(from_toml, from_set) == []
    assert differences(from_toml, from_dict) == []
    assert differences(from_toml, from_record) == []
    default = load_campaign(_base(tmp_path)).setup()
    assert differences(from_toml, default) != [], f"{key} = {keys[key]!r} changed nothing"


def test_flat_keywords_are_shorthands_of_the_sections():
    """Each flat keyword (the schema's ``kw``) and its section key give the same Setup."""
    checked = 0
    for o in options.OPTIONS:
        if not o.kw or o.kw in ("vehicle", "wind") or o.key not in CASES:
            continue
        value, others = CASES[o.key]
        if callable(value) or any(callable(v) for v in others.values()):
            continue
        short = {"simulation.duration_s": 0.5} if o.key != "simulation.duration_s" else {}
        sections = _sections({**short, **others})
        members = {"n_members": 2}
        flat = api.make_setup(**{o.kw: value}, **sections, **members)
        sections.setdefault(o.section, {})[o.name] = value
        assert differences(flat, api.make_setup(**sections, **members)) == [], o.key
        checked += 1
    assert checked >= 55


def _typo(name: str) -> str:
    """A misspelt name: its last character doubled (lat_deg -> lat_degg)."""
    return name + name[-1]


def _errors(tmp_path, section: str, name: str) -> list[str]:
    """The error texts of ``[section] name = 1`` in a campaign file, as ``--set section.name=1``
    and as ``make_setup(section={name: 1})``."""
    f = tmp_path / "typo.toml"
    f.write_text(f"[{section}]\n{name} = 1\n")
    with pytest.raises(InputError) as toml_err:
        load_campaign(f)
    with pytest.raises(InputError) as set_err:
        load_campaign(_base(tmp_path), overrides=[f"{section}.{name}=1"])
    with pytest.raises(ValueError) as api_err:
        api.make_setup(**{section: {name: 1}})
    return [str(e.value) for e in (toml_err, set_err, api_err)]


@pytest.mark.parametrize("key", API_KEYS)
def test_an_unknown_key_names_the_section_key_and_nearest(key, tmp_path):
    section, name = key.split(".", 1)
    for text in _errors(tmp_path, section, _typo(name)):
        assert "\n" not in text and f"{section}.{_typo(name)}" in text and f"nearest {key}" in text, text


@pytest.mark.parametrize("section", options.SETUP_SECTIONS)
def test_an_unknown_section_names_the_nearest(section, tmp_path):
    for text in _errors(tmp_path, _typo(section), "x"):
        assert "\n" not in text and _typo(section) in text and f"nearest [{section}]" in text, text
    with pytest.raises(ValueError, match=rf"\[{_typo(section)}\].*nearest \[{section}\]"):
        options.Section(_typo(section))


def test_conflicts_and_campaign_only_keys_are_one_line_errors():
    with pytest.raises(ValueError, match="site.lat_deg given twice"):
        api.make_setup(site={"lat_deg": 1.0}, lat_deg=2.0)
    with pytest.raises(ValueError, match="simulation.allow_coarse_dt: a campaign-file key only"):
        api.make_setup(simulation={"allow_coarse_dt": True})
    with pytest.raises(ValueError, match=r"site.lat_deg: expected a number >= -90.0 and <= 90.0, found 95.0"):
        options.Section("site", lat_deg=95.0)
    with pytest.raises(ValueError, match="turbulence.seed: give it or members / seed"):
        api.make_setup(turbulence={"seed": 3}, seed=[1, 2])


def test_a_section_record_reads_like_the_file():
    rec = options.Section("site", lat_deg=12.5)
    assert rec.lat_deg == 12.5 and rec.h_m == options.by_key("site.h_m").default
    assert rec == options.Section("site", lat_deg=12.5) and rec != options.Section("site", lat_deg=12.0)
    assert rec.as_dict().keys() == options.SCHEMA["site"].keys()
    with pytest.raises(AttributeError, match="nearest site.lat_deg"):
        rec.lat  # noqa: B018


def test_a_new_option_declared_once_reaches_every_door(tmp_path):
    """A fabricated option, declared once in the schema (options.extended), is a key of the API's
    section records, of the campaign validation and of --set, a keyword of make_setup's
    signature, a flag of simulate with its help and a row of the docs table; only the physics
    that reads it would be another edit."""
    from taichi_launch import cli

    new = options.Option(
        "site.fabricated_m", 1.5, options._number(0.0), "m", "a fabricated option", kw="fabricated_m", flag="--fab"
    )
    with options.extended(new):
        rec = options.Section("site", fabricated_m=2.0)
        assert rec.fabricated_m == 2.0 and options.Section("site").fabricated_m == 1.5
        assert options.api_keywords({"site": rec}, {}) == {"fabricated_m": 2.0}
        with pytest.raises(ValueError, match=r"site.fabricated_m: expected a number >= 0.0, found -1.0"):
            options.Section("site", fabricated_m=-1.0)
        f = tmp_path / "fab.toml"
        f.write_text("[site]\nfabricated_m = -1.0\n")
        with pytest.raises(InputError, match="a number >= 0.0") as err:
            load_campaign(f)
        assert err.value.column == "site.fabricated_m"
        with pytest.raises(InputError, match=r"a number >= 0.0 \(value from --set site.fabricated_m=-2\)"):
            load_campaign(_base(tmp_path), overrides=["site.fabricated_m=-2"])
        assert "fabricated_m" in api._signature().parameters
        simulate = cli.build_parser()._subparsers._group_actions[0].choices["simulate"]
        shown = " ".join(simulate.format_help().split())
        assert "--fab X a fabricated option [m] (default 1.5); campaign key site.fabricated_m" in shown
        assert "| `site.fabricated_m` | m | `1.5` | `fabricated_m` | `--fab` | a fabricated option |" in (
            options.docs_page()
        )
    assert "fabricated_m" not in options.SCHEMA["site"] and "fabricated_m" not in api._signature().parameters
