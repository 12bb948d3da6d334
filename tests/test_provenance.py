"""Provenance a reviewer can rerun from (issue 26, part 5): the structured campaign definition in
manifest.json, in the report (readable tables, and JSON to copy) and in tables/; a campaign
rebuilt from what is written to disk has the original's fingerprint, and changing one value of
it changes the fingerprint; provenance values formatted for people; no "None" git commit."""

from __future__ import annotations

import copy
import json
import re
import textwrap

import pytest
from conftest import REPO

from taichi_launch.analysis import report
from taichi_launch.batch import run as camp
from taichi_launch.batch.config import campaign_from_definition, load_campaign

#: A campaign with every part of a definition: a sobol design, dispersions of three kinds (a
#: member scalar, a vehicle path), a correlation, a window, a site azimuth and a stopping rule.
RICH = f"""
[campaign]
name = "rich"
description = "provenance test"
members = 4
chunk_size = 2
seed = 15
design = "sobol"
[vehicle]
file = "{REPO}/data/vehicles/reference_launcher.toml"
[environment]
wind_file = "{REPO}/data/wind/jetstream_ned.csv"
[site]
azimuth_deg = 30.0
[turbulence]
model = "milspec"
seed = "per_member"
[simulation]
duration_s = 2.0
gate_airspeed_mps = 10.0
[window]
# every start key given: the test does not depend on the defaults (which may change)
start_time_s = 1.0
start_q_dyn_pa = 100.0
start_mach = 0.0
start_height_m = 0.0
[dispersions]
k_sigma = {{ dist = "truncated_normal", mean = 1.0, std = 0.15, min = 0.7, max = 1.3 }}
thrust_scale = {{ dist = "uniform", min = 0.97, max = 1.03 }}
vehicle.thrusters.stage1_motor.isp_s = {{ dist = "normal", mean = 280.0, std = 3.0 }}
[correlations]
names = ["thrust_scale", "vehicle.thrusters.stage1_motor.isp_s"]
matrix = [[1.0, -0.6], [-0.6, 1.0]]
[stopping]
quantity = "q_dyn_max"
quantile = 0.9
relative_width = 0.5
min_members = 2
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A finished campaign folder of RICH (4 members x 2 s on numpy) with its report."""
    d = tmp_path_factory.mktemp("prov")
    path = d / "rich.toml"
    path.write_text(textwrap.dedent(RICH))
    c = load_campaign(path)
    camp.run_campaign(c, d / "out", backend="numpy", show_progress=False)
    return d / "out"


def _md_json(md: str) -> dict:
    """The JSON block of the report's appendix (what a reviewer copies)."""
    m = re.search(r"```json\n(.*?)\n```", md, re.S)
    assert m, "no JSON block in report.md"
    return json.loads(m.group(1))


def test_definition_on_disk_rebuilds_the_campaign_with_its_fingerprint(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    fp = manifest["identity"]["fingerprint"]
    on_disk = {
        "manifest.json": manifest["definition"],
        "tables/campaign_definition.json": json.loads((folder / "tables" / report.DEFINITION_FILE).read_text()),
        "report.md": _md_json((folder / "report.md").read_text()),
    }
    for where, definition in on_disk.items():
        assert definition == manifest["definition"], where
        rebuilt = campaign_from_definition(definition, folder / where)
        assert rebuilt.fingerprint() == fp, where
        assert rebuilt.n_members == 4 and rebuilt.config["campaign"]["design"] == "sobol"
    # the definition is the plain data of the fully resolved campaign: defaults filled in
    d = manifest["definition"]
    assert d["simulation"]["dt_s"] == pytest.approx(1 / 60) and d["window"]["end_time_s"] is None
    assert d["dispersions"]["k_sigma"] == {"dist": "truncated_normal", "mean": 1.0, "std": 0.15, "min": 0.7, "max": 1.3}
    assert d["correlations"]["matrix"] == [[1.0, -0.6], [-0.6, 1.0]] and d["stopping"]["min_members"] == 2
    assert d["site"]["azimuth_deg"] == 30.0 and d["site"]["lat_deg"] == 5.236  # given, and a default
    # ... and the data files it read, with the contents' sha256 that the fingerprint hashes
    assert manifest["data_files"]["wind"]["path"].endswith("jetstream_ned.csv")
    assert len(manifest["data_files"]["vehicle"]["sha256"]) == 64


@pytest.mark.parametrize(
    "section, key, value",
    [
        ("window", "start_q_dyn_pa", 200.0),
        ("site", "azimuth_deg", 31.0),
        ("campaign", "design", "mc"),
        ("correlations", "matrix", [[1.0, -0.5], [-0.5, 1.0]]),
        ("stopping", "quantile", 0.8),
        ("simulation", "dt_s", 0.02),
    ],
)
def test_one_changed_value_of_the_definition_changes_the_fingerprint(folder, section, key, value):
    manifest = json.loads((folder / "manifest.json").read_text())
    d = copy.deepcopy(manifest["definition"])
    d[section][key] = value
    assert campaign_from_definition(d).fingerprint() != manifest["identity"]["fingerprint"]
    d = copy.deepcopy(manifest["definition"])
    d["dispersions"]["k_sigma"]["std"] = 0.16
    assert campaign_from_definition(d).fingerprint() != manifest["identity"]["fingerprint"]


def test_report_shows_the_definition_in_tables_and_values_for_people(folder):
    from test_report import md_table

    md = (folder / "report.md").read_text()
    prov = md_table(md, "Provenance (manifest.json and campaign.toml of this folder)").set_index("item")["value"]
    assert prov["dt"] == "1/60 s (0.01667 s)" and prov["duration"] == "2 s"
    assert prov["git commit"] not in ("None", "", "n/a")
    assert "0.016666666666666666" not in md.split("```json")[0]  # only the JSON to copy has full precision
    disp = md_table(md, "Dispersions (each member's value drawn from the distribution; docs/uq.md)")
    row = disp.set_index("parameter").loc["k_sigma"]
    assert row["distribution"] == "truncated_normal"
    assert row.iloc[1] == "mean = 1, std = 0.15, min = 0.7, max = 1.3"
    corr = md_table(md, "Correlations (Gaussian copula over these dispersions)")
    assert corr.iloc[0, 2] == "-0.6" and corr.iloc[1, 1] == "-0.6"
    rule = "opens at the first step with t >= 1 s and q_dyn >= 0.1 kPa and airspeed >= 10 m/s (off the pad"
    win = md_table(md, "Analysis window (the peaks and RMS accumulate inside it)").set_index("key")["value"]
    assert win["rule"].startswith(rule) and win["start_q_dyn_pa"] == "100 Pa" and win["start_mach"] == "0"
    ends = {k: v for k, v in json.loads((folder / "manifest.json").read_text())["definition"]["window"].items()}
    ends = {k: v for k, v in ends.items() if k.startswith("end_")}  # none given: the defaults
    assert all(win[k] == "none" for k, v in ends.items() if v is None)
    # the q_dyn end gate defaults to half the start gate: 0.05 kPa here
    assert "closes for good when q_dyn falls below 0.05 kPa" in win["rule"]
    assert win["rule"].endswith("Why: set by the campaign ([window]).")
    site = md_table(md, "Site and launch azimuth").set_index("key")["value"]
    assert site["azimuth_deg"] == "30 deg"
    stop = md_table(md, "Stopping rule").set_index("key")["value"]
    assert stop["quantity"] == "q_dyn_max" and stop["relative_width"] == "0.5"
    design = md_table(md, "Design and sampling").set_index("key")["value"]
    assert design["design"] == "sobol" and design["members"] == "4"
    every = md_table(md, "Every model choice (the other sections of the definition)").set_index("key")["value"]
    assert every["simulation.dt_s"] == "1/60 s (0.01667 s)" and every["earth.radius_m"] == "6378137 m"
    assert every["environment.atmosphere_file"] == "none"
    html = (folder / "report.html").read_text()
    assert '<pre class="code"><code>{' in html and "Dispersions (each member" in html


def test_no_git_commit_says_not_a_git_checkout(tmp_path):
    """A wheel install records no commit: the manifest has none and the report says so."""
    (tmp_path / "manifest.json").write_text(json.dumps({"campaign": "x", "identity": {"n_members": 3}}))
    prov = report.read_provenance(tmp_path)
    assert prov["git commit"] == "not a git checkout"
    assert "git_commit" not in camp.provenance({"identity": {}})  # not a null in every Parquet file


@pytest.mark.parametrize(
    "value, unit, shown",
    [
        (1 / 60, "s", "1/60 s (0.01667 s)"),
        (120.0, "s", "120 s"),
        (0.1, "s", "0.1 s"),
        (2 / 3, "-", "2/3 (0.6667)"),
        (1.08262668e-3, "", "0.00108262668"),
        (398600441800000.0, "m^3/s^2", "398600441800000 m^3/s^2"),
        (1e12, "s", "1e+12 s"),
        (0.123456789012345, "m", "0.123457 m"),
        (None, "s", "none"),
        (True, "", "true"),
        ([0.0, 0.0, 1.5], "deg/s", "[0, 0, 1.5] deg/s"),
        (2026, "-", "2026"),
        (float("nan"), "s", "n/a"),
    ],
)
def test_format_value(value, unit, shown):
    assert report.format_value(value, unit) == shown


@pytest.mark.parametrize(
    "initial",
    [
        'position_m = [6378137.0, 0.0, 100.0]\nposition_frame = "ecef"',
        "quaternion = [1.0, 0.0, 0.0, 0.0]",
    ],
)
def test_resolved_campaign_with_a_position_or_quaternion_loads_again(tmp_path, initial):
    """Its resolved form holds the site / Euler-angle defaults the file may not give together
    with a Cartesian position or a quaternion: they are left out, so it loads again (a replay
    of such a folder reads its campaign.toml)."""
    path = tmp_path / "c.toml"
    path.write_text(f"[campaign]\nmembers = 2\n[simulation]\nduration_s = 1.0\n[initial]\n{initial}\n")
    c = load_campaign(path)
    again = tmp_path / "again.toml"
    again.write_text(c.resolved_toml())
    assert load_campaign(again).fingerprint() == c.fingerprint()
    assert campaign_from_definition(c.definition()).fingerprint() == c.fingerprint()
