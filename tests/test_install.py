"""Packaging: the shipped data and campaigns are package data, found by one resolver in the
checkout (editable) layout and in a built wheel; the wheel runs from a folder outside the
checkout. (.ci/run also installs the wheel with its dependencies in a fresh venv.)"""

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from fnmatch import fnmatch
from pathlib import Path

import pytest
from conftest import REPO

pytestmark = pytest.mark.slow  # builds a wheel

SHIPPED = ("data", "campaigns")


def _shipped_files():
    for top in SHIPPED:
        for p in sorted((REPO / top).rglob("*")):
            if p.is_file() and "__pycache__" not in p.parts:
                yield p.relative_to(REPO)


def _package_of(rel: Path) -> str:
    return ".".join(("taichi_launch", *rel.parent.parts))


def test_resolver_finds_the_checkout_folders_in_the_editable_layout():
    from taichi_launch import api, resources

    assert resources.shipped_dir("data") == REPO / "data"
    assert resources.shipped_dir("campaigns") == REPO / "campaigns"
    assert api.DEFAULT_VEHICLE.is_file() and api.DEFAULT_WIND.is_file()
    assert set(resources.shipped_campaigns()) == {p.stem for p in (REPO / "campaigns").glob("*.toml")}
    with pytest.raises(ValueError):
        resources.shipped_dir("reports")


def test_every_shipped_campaign_loads_by_name():
    from taichi_launch import resources
    from taichi_launch.batch.config import load_campaign

    for name in resources.shipped_campaigns():
        c = load_campaign(resources.campaign_file(name))
        assert Path(c.config["vehicle"]["file"]).is_file(), name
    assert resources.campaign_file(None) == REPO / "campaigns" / "default.toml"
    assert resources.campaign_file("mc_seed.toml") == REPO / "campaigns" / "mc_seed.toml"


def test_a_folder_named_like_a_shipped_campaign_does_not_hide_it(tmp_path, monkeypatch):
    """A folder ``whole_ascent/`` in the working folder (a user's own notes, an old output) made
    ``taichi-launch campaign whole_ascent`` stop with "is a folder, not a file"; a folder is no
    campaign file, so the shipped name is meant. A folder given as a path, or named like no
    shipped campaign, is still refused, and a file of the name still wins."""
    from taichi_launch import resources
    from taichi_launch.errors import InputError

    monkeypatch.chdir(tmp_path)
    (tmp_path / "whole_ascent").mkdir()
    (tmp_path / "mine").mkdir()
    (tmp_path / "sub" / "mc_seed").mkdir(parents=True)
    assert resources.campaign_file("whole_ascent") == REPO / "campaigns" / "whole_ascent.toml"
    for bad in ("mine", "sub/mc_seed"):
        with pytest.raises(InputError, match="folder"):
            resources.campaign_file(bad)
    (tmp_path / "mc_seed.toml").write_text("[campaign]\n")
    assert resources.campaign_file("mc_seed.toml") == tmp_path / "mc_seed.toml"


def test_pyproject_declares_every_shipped_file_as_package_data():
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages, globs = set(cfg["packages"]), cfg["package-data"]
    for top in SHIPPED:
        assert cfg["package-dir"][f"taichi_launch.{top}"] == top
    missing = [
        str(rel)
        for rel in _shipped_files()
        if _package_of(rel) not in packages or not any(fnmatch(rel.name, g) for g in globs.get(_package_of(rel), []))
    ]
    assert not missing, f"not installed by pyproject.toml [tool.setuptools]: {missing}"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    p = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if p.returncode != 0 and ("Could not find a version" in p.stderr or "NewConnectionError" in p.stderr):
        pytest.skip(f"no package index to fetch the build backend: {p.stderr.strip()[-200:]}")
    assert p.returncode == 0, p.stderr
    (whl,) = out.glob("taichi_launch-*.whl")
    return whl


def test_wheel_holds_the_data_campaigns_and_kernels(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in _shipped_files():
        assert f"taichi_launch/{rel.as_posix()}" in names, rel
    assert "taichi_launch/kernels/simulation.py" in names
    assert not any(n.startswith(("kernels/", "data/", "campaigns/")) for n in names)


def test_wheel_runs_from_outside_the_checkout(wheel, tmp_path):
    """The wheel's files (dependencies from this venv) simulate and name campaigns from tmp."""
    target = tmp_path / "site"
    p = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    env = {**os.environ, "PYTHONPATH": str(target)}
    work = tmp_path / "work"
    work.mkdir()
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import taichi_launch.resources as r, taichi_launch.api as a;"
            "print(r.shipped_dir('data')); print(r.campaign_file('mc_seed')); "
            "print(a.DEFAULT_VEHICLE)",
        ],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=120,
    )
    assert probe.returncode == 0, probe.stderr
    data, camp, vehicle = probe.stdout.split()
    assert Path(data) == target / "taichi_launch" / "data"
    assert Path(camp) == target / "taichi_launch" / "campaigns" / "mc_seed.toml"
    assert Path(vehicle).is_file() and str(REPO) not in probe.stdout
    sim = subprocess.run(
        [sys.executable, "-m", "taichi_launch.cli", "simulate", "--duration", "1", "--out", "s"],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=300,
    )
    assert sim.returncode == 0, sim.stderr
    assert (work / "s" / "history.csv").is_file()
    c = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_launch.cli",
            "campaign",
            "mc_seed",
            "--backend",
            "numpy",
            "--members",
            "2",
            "--set",
            "simulation.duration_s=1",
            "-q",
        ],
        capture_output=True,
        text=True,
        cwd=work,
        env=env,
        timeout=300,
    )
    assert c.returncode == 0, c.stderr
    manifest = (work / "reports" / "mc_seed" / "manifest.json").read_text()
    assert str(target / "taichi_launch" / "campaigns" / "mc_seed.toml") in manifest
    # issue 26: a wheel install knows no git commit; the report says so instead of "None"
    assert "git_commit" not in json.loads(manifest)
    assert "| git commit | not a git checkout |" in (work / "reports" / "mc_seed" / "report.md").read_text()
    assert (
        str(target / "taichi_launch" / "data" / "wind" / "moderate_ned.csv")
        in (work / "reports" / "mc_seed" / "campaign.toml").read_text()
    )
