"""Issue 31 (hardening): every bad input refused before anything is written, every file of a
campaign folder verified, --force that deletes only its own files, names that are names, no
orphaned workers.

In-process runs of the CLI (numpy backend, 4 members x 0.5 s, no report): each reproducer of the
issue exits 2 with one line naming the file or key and leaves no output folder; a complete folder
with each of its files edited, truncated or deleted is redone identical to a clean run or refused
with the way out. The worker tests (marked slow) run the real command in subprocesses and kill
its parent or one of its workers.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from conftest import REPO

from taichi_launch import cli
from taichi_launch.batch import run as camp

CAMP = REPO / "campaigns" / "mc_seed_k_sigma.toml"
VEH = REPO / "data" / "vehicles" / "reference_launcher.toml"
SMALL = ["--backend", "numpy", "--set", "campaign.members=4", "--set", "simulation.duration_s=0.5", "--no-report"]


def _main(argv, capsys) -> tuple[int, list[str], str]:
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, [line for line in cap.err.splitlines() if line.strip()], cap.out


def _campaign_copy(d: Path, extra: str = "", vehicle: Path | None = None, edit=None) -> Path:
    """mc_seed_k_sigma with absolute data paths (optionally another vehicle, an edit, more text)."""
    text = CAMP.read_text().replace('"../data/', f'"{REPO}/data/')
    if edit is not None:
        text = edit(text)
    if vehicle is not None:
        text = text.replace(f'file = "{REPO}/data/vehicles/reference_launcher.toml"', f'file = "{vehicle}"')
    p = d / "c.toml"
    p.write_text(text + "\n" + extra)
    return p


def _vehicle_copy(d: Path, edit) -> Path:
    p = d / "v.toml"
    p.write_text(edit(VEH.read_text().replace('"../aero/', f'"{REPO}/data/aero/')))
    return p


def _sets(*sets):
    return lambda d: [CAMP, *[x for s in sets for x in ("--set", s)]]


_K_N = '[dispersions]\nk_n = { dist = "normal", mean = 1.0, std = 0.1 }'
WIND = f"{REPO}/data/wind"

#: name -> a function of a temporary folder returning [campaign, *more arguments]
REPRODUCERS = {
    "epoch shifted out of range": _sets('site.epoch="0001-01-01T00:00:00+14:00"'),
    "turbulence seed 2**64": _sets("turbulence.seed=18446744073709551616"),
    "lognormal mu = 1000": _sets('dispersions.k_sigma={dist="lognormal", mu=1000.0, sigma=1.0}'),
    "uniform over +-1e308": _sets('dispersions.k_n={dist="uniform", min=-1e308, max=1e308}'),
    "members with 4,000 digits (file)": lambda d: [
        _campaign_copy(d, edit=lambda t: t.replace("members = 50", "members = " + "9" * 4000))
    ],
    "members with 4,000 digits (--set)": _sets("campaign.members=" + "9" * 4000),
    "campaign nested 800 deep": lambda d: [_campaign_copy(d, "[outputs2]\nx = " + "[" * 800 + "]" * 800)],
    "vehicle nested 800 deep": lambda d: [
        _campaign_copy(d, vehicle=_vehicle_copy(d, lambda t: t + "\nxx = " + "{ a = " * 800 + "1" + " }" * 800))
    ],
    "self-symlinked vehicle": lambda d: (
        os.symlink(d / "v.toml", d / "v.toml"),
        [_campaign_copy(d, vehicle=d / "v.toml")],
    )[1],
    "self-symlinked wind": lambda d: (
        os.symlink(d / "w.csv", d / "w.csv"),
        [CAMP, "--set", f"environment.wind_file={d / 'w.csv'}"],
    )[1],
    "self-symlinked atmosphere": lambda d: (
        os.symlink(d / "a.csv", d / "a.csv"),
        [CAMP, "--set", f"environment.atmosphere_file={d / 'a.csv'}"],
    )[1],
    "vehicle file is a folder": lambda d: ((d / "vd").mkdir(), [CAMP, "--set", f"vehicle.file={d / 'vd'}"])[1],
    "tank radius 1e308 (vehicle file)": lambda d: [
        _campaign_copy(d, vehicle=_vehicle_copy(d, lambda t: t.replace("radius_m = 1.4", "radius_m = 1e308")))
    ],
    "tank radius 1e308 (dispersion)": _sets(
        'dispersions.vehicle.tanks.stage1_grain.radius_m={dist="fixed", value=1e308}'
    ),
    "grain radius 0 (dispersion)": _sets('dispersions.vehicle.tanks.stage1_grain.radius_m={dist="fixed", value=0.0}'),
    "stopping quantity nonexistent": lambda d: [
        _campaign_copy(d, '[stopping]\nquantity = "nonexistent"\nquantile = 0.9\nrelative_width = 0.1\n')
    ],
    "tvc.max_angle_deg fixed at 1e6": _sets('dispersions.vehicle.tvc.max_angle_deg={dist="fixed", value=1e6}'),
    "inertia breaking the triangle inequality (dispersion)": lambda d: [
        _campaign_copy(d, '"vehicle.bodies.stage2.inertia_kgm2.0" = { dist = "fixed", value = 1e6 }')
    ],
    "inertia [1e308, 0, 0] (vehicle file)": lambda d: [
        _campaign_copy(
            d,
            vehicle=_vehicle_copy(
                d, lambda t: t.replace("inertia_kgm2 = [11700.0, 127700.0, 127700.0]", "inertia_kgm2 = [1e308, 0, 0]")
            ),
        )
    ],
    "inertia 1e308 (dispersion)": lambda d: [
        _campaign_copy(d, '"vehicle.bodies.stage2.inertia_kgm2.0" = { dist = "fixed", value = 1e308 }')
    ],
    "wind-profile weights [inf, 1.0]": lambda d: [
        _campaign_copy(
            d,
            f'[dispersions.environment]\nwind_file = {{ dist = "discrete", values = ["{WIND}/moderate_ned.csv", '
            f'"{WIND}/jetstream_ned.csv"], weights = [inf, 1.0] }}\n',
        )
    ],
    "correlation matrix of strings": lambda d: [
        _campaign_copy(
            d,
            '[correlations]\nnames = ["k_sigma", "k_n"]\nmatrix = [["a", "b"], ["c", "d"]]\n',
            edit=lambda t: t.replace("[dispersions]", _K_N),
        )
    ],
    "correlation matrix of booleans": lambda d: [
        _campaign_copy(
            d,
            '[correlations]\nnames = ["k_sigma", "k_n"]\nmatrix = [[true, false], [false, true]]\n',
            edit=lambda t: t.replace("[dispersions]", _K_N),
        )
    ],
    "site.h_m = -1e308": _sets("site.h_m=-1e308"),
    "envelope bins 2**63": _sets(f"envelopes.time_bins={2**63}"),
    "body mass scale 1e308": _sets('dispersions.body_mass_scale={dist="fixed", value=1e308}'),
    "atmosphere up to 1e12 m": lambda d: (
        (d / "a.csv").write_text("altitude_m,density_kg_m3,speed_of_sound_mps\n0,1.225,340.3\n1e12,0.001,300\n"),
        [CAMP, "--set", f"environment.atmosphere_file={d / 'a.csv'}"],
    )[1],
    "campaign name ../x": _sets('campaign.name="../x"'),
    "campaign name /abs": _sets('campaign.name="/tmp/tl-issue31-abs"'),
    "campaign name ..": _sets('campaign.name=".."'),
}


@pytest.mark.parametrize("name", list(REPRODUCERS))
def test_each_reproducer_exits_2_with_one_line_and_leaves_no_folder(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first, *more = REPRODUCERS[name](tmp_path)
    out = tmp_path / "out"
    rc, err, _ = _main(["campaign", first, *SMALL, *more, "--out", out], capsys)
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("taichi-launch: error: ")
    assert not out.exists() and not (tmp_path / "reports").exists()
    assert not Path("/tmp/tl-issue31-abs").exists()
    # the line names the file (campaign, vehicle, table) or the key
    assert any(s in err[0] for s in ("c.toml", "v.toml", "mc_seed_k_sigma.toml", "a.csv", "column/key")), err[0]


def test_a_valid_campaign_passes_check_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    rc, err, stdout = _main(["campaign", CAMP, *SMALL, "--out", out, "--check"], capsys)
    assert rc == 0 and "valid" in stdout and "nothing written" in stdout
    assert not out.exists()


# --------------------------------------------------------------------------- names and --force
def _foreign(folder: Path) -> dict[str, str]:
    """A web app's folder with its own manifest.json."""
    files = {
        "manifest.json": json.dumps({"name": "webapp", "manifest_version": 3, "background": "background.js"}),
        "index.html": "<html></html>",
        "src/app.js": "console.log(1)",
        "background.js": "// extension",
        "report.html": "<p>not ours</p>",
    }
    for rel, text in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    return files


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_force_on_a_folder_with_another_programs_manifest_deletes_nothing(tmp_path, capsys):
    ext = tmp_path / "ext"
    _foreign(ext)
    before = _tree(ext)
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--out", ext, "--force"], capsys)
    assert rc == 2 and len(err) == 1 and "another program" in err[0] and "nothing was deleted" in err[0]
    assert _tree(ext) == before
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--out", ext], capsys)  # without --force: refused too
    assert rc == 2 and len(err) == 1 and _tree(ext) == before
    rc, err, _ = _main(["report", ext], capsys)
    assert rc == 2 and len(err) == 1 and "not written by taichi-launch" in err[0]


def test_a_campaign_named_with_dots_cannot_reach_another_folder(tmp_path, capsys, monkeypatch):
    web = tmp_path / "webapp"
    _foreign(web)
    before = _tree(web)
    (tmp_path / "a" / "b").mkdir(parents=True)
    monkeypatch.chdir(tmp_path / "a" / "b")
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--set", 'campaign.name="../../webapp"', "--force"], capsys)
    assert rc == 2 and len(err) == 1 and "campaign.name" in err[0]
    assert _tree(web) == before and not (tmp_path / "a" / "b" / "reports").exists()


def test_force_deletes_only_the_files_it_wrote(tmp_path, capsys):
    out = tmp_path / "out"
    assert _main(["campaign", CAMP, *SMALL, "--out", out], capsys)[0] == 0
    (out / "notes.txt").write_text("mine")
    (out / "chunks" / "mine.txt").write_text("mine too")
    assert (
        _main(["campaign", CAMP, *SMALL, "--out", out, "--set", "simulation.duration_s=0.25", "--force"], capsys)[0]
        == 0
    )
    assert (out / "notes.txt").read_text() == "mine" and (out / "chunks" / "mine.txt").read_text() == "mine too"
    m = json.loads((out / "manifest.json").read_text())
    assert m["tool"] == "taichi-launch" and m["format"] == camp.MANIFEST_FORMAT and m["status"] == "complete"


def test_the_netcdf_export_stays_inside_the_folder(tmp_path, complete):
    from taichi_launch.analysis import export
    from taichi_launch.errors import InputError

    out = tmp_path / "deep" / "out"
    shutil.copytree(complete, out)
    m = json.loads((out / "manifest.json").read_text())
    m["campaign"] = "../../escaped"
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(InputError, match="file name"):
        export.export_campaign(out, "netcdf")
    assert not (tmp_path / "escaped.nc").exists() and not list(tmp_path.rglob("*.nc"))


# --------------------------------------------------------------------------- a complete folder's files
@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    out = tmp_path_factory.mktemp("hard") / "clean"
    argv = ["campaign", CAMP, *SMALL, "--set", "campaign.chunk_size=2", "--out", out, "-q"]
    assert cli.main([str(a) for a in argv]) == 0
    return out


def _same(a: Path, b: Path) -> None:
    for name in ("summary.parquet", "history.parquet", "envelopes.parquet", "members.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(a / name), pd.read_parquet(b / name))
    assert (a / "campaign.toml").read_bytes() == (b / "campaign.toml").read_bytes()


def _damage(p: Path, how: str) -> None:
    if how == "deleted":
        p.unlink()
    elif how == "truncated":
        p.write_bytes(p.read_bytes()[: max(1, p.stat().st_size // 2)])
    elif p.suffix == ".toml":  # edited: a different duration, as the issue found
        p.write_text(p.read_text().replace("duration_s = 0.5", "duration_s = 99.0"))
    elif p.suffix == ".json":
        m = json.loads(p.read_text())
        m["chunks"]["0"] = "done"
        p.write_text(json.dumps(m))
    else:  # a Parquet file with one value changed, readable and plausible
        df = pd.read_parquet(p)
        col = next(c for c in df.columns if df[c].dtype.kind == "f")
        df.loc[df.index[0], col] = df[col].iloc[0] + 1.0
        df.to_parquet(p)


FILES = ["summary.parquet", "history.parquet", "envelopes.parquet", "members.parquet", "campaign.toml", "manifest.json"]


@pytest.mark.parametrize("how", ["edited", "truncated", "deleted"])
@pytest.mark.parametrize("name", FILES)
def test_each_file_of_a_complete_folder_damaged_is_redone_identical_or_refused_with_the_way_out(
    name, how, complete, tmp_path, capsys
):
    out = tmp_path / "out"
    shutil.copytree(complete, out)
    _damage(out / name, how)
    if name != "members.parquet":  # a file the report reads: never used unverified
        rc, err, _ = _main(["report", out], capsys)
        assert rc == 2 and len(err) == 1 and ("again" in err[0] or "--force" in err[0]), err
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--set", "campaign.chunk_size=2", "--out", out, "-q"], capsys)
    if rc == 0:
        _same(out, complete)
    else:
        assert rc == 2 and len(err) == 1 and ("--force" in err[0] or "another --out" in err[0]), err
        assert name == "manifest.json", err  # only a damaged manifest is refused: the rest is redone


def test_a_manifest_with_chunks_as_a_list_is_refused_naming_the_key(complete, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(complete, out)
    m = json.loads((out / "manifest.json").read_text())
    m["chunks"] = []
    (out / "manifest.json").write_text(json.dumps(m))
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--set", "campaign.chunk_size=2", "--out", out], capsys)
    assert rc == 2 and len(err) == 1 and "'chunks'" in err[0] and "--force" in err[0]
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--set", "campaign.chunk_size=2", "--out", out, "--force"], capsys)
    assert rc == 0
    _same(out, complete)


# --------------------------------------------------------------------------- workers (real processes)
WORKERS = [
    sys.executable,
    "-m",
    "taichi_launch.cli",
    "campaign",
    str(CAMP),
    "--backend",
    "numpy",
    "--members",
    "12",
    "--chunk-size",
    "2",
    "--set",
    "simulation.duration_s=2",
    "--no-report",
    "-q",
]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-eo", "pid=,ppid="], capture_output=True, text=True).stdout
    return [int(a) for a, b in (line.split() for line in out.splitlines()) if int(b) == pid]


def _cmdline(pid: int) -> str:
    """The process's command line; empty when it exited between `ps` and the read (a short-lived child)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _start(out: Path) -> tuple[subprocess.Popen, list[int]]:
    p = subprocess.Popen([*WORKERS, "--workers", "2", "--out", str(out)], cwd=REPO, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline:  # both workers started and running chunks
        kids = [k for k in _children(p.pid) if _cmdline(k) and "resource_tracker" not in _cmdline(k)]
        if len(kids) >= 2 and (out / "manifest.json").exists():
            return p, _children(p.pid)
        time.sleep(0.2)
    p.kill()
    raise AssertionError("the workers did not start")


@pytest.mark.slow
def test_sigkill_of_the_parent_leaves_no_process_of_the_run(tmp_path):
    p, kids = _start(tmp_path / "out")
    assert kids
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    time.sleep(5)
    assert [k for k in kids if _alive(k)] == []


@pytest.mark.slow
def test_sigkill_of_a_worker_the_run_completes_identical_to_a_serial_run(tmp_path):
    p, kids = _start(tmp_path / "out")
    worker = next(k for k in kids if _cmdline(k) and "resource_tracker" not in _cmdline(k))
    os.kill(worker, signal.SIGKILL)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()[-2000:]
    assert "worker process was lost" in err.decode()
    subprocess.run([*WORKERS, "--out", str(tmp_path / "serial")], cwd=REPO, check=True, capture_output=True)
    for name in ("summary.parquet", "history.parquet", "envelopes.parquet"):
        pd.testing.assert_frame_equal(
            pd.read_parquet(tmp_path / "out" / name), pd.read_parquet(tmp_path / "serial" / name)
        )


# --------------------------------------------------------------------------- what was left out, messages
def test_the_cli_says_what_was_left_out(tmp_path, capsys):
    never = ["--set", "window.start_q_dyn_pa=1e9", "-q"]
    rc, err, _ = _main(["campaign", CAMP, *SMALL, *never, "--out", tmp_path / "never"], capsys)
    assert rc == 0
    assert any("never opened for any of the 4 members" in e and "n = 0" in e for e in err), err
    outside = ["--set", "envelopes.altitude_max_m=10.0", "--set", "envelopes.altitude_bins=4", "-q"]
    rc, err, _ = _main(["campaign", CAMP, *SMALL, *outside, "--out", tmp_path / "outside"], capsys)
    assert rc == 0
    assert any("outside the envelopes' bins" in e and "altitude:" in e for e in err), err
    # the reports: no empty box plots, histograms or scatter plots where no member has a peak, and
    # no figure of an earlier report left in figures/
    from taichi_launch.analysis.report import NO_PEAKS
    from taichi_launch.analysis.report_loads import NO_BINS

    peak_figures = {"box_angles.png", "box_loads.png", "box_moments.png", "histograms.png", "scatter.png"}
    (tmp_path / "never" / "figures").mkdir()
    (tmp_path / "never" / "figures" / "box_angles.png").write_bytes(b"an earlier report's")  # removed
    for folder, opened in (("never", False), ("outside", True)):
        rc, err, _ = _main(["report", tmp_path / folder, "-q"], capsys)
        assert rc == 0, err
        figures = {f.name for f in (tmp_path / folder / "figures").glob("*.png")}
        page = (tmp_path / folder / "report.html").read_text()
        said = NO_PEAKS in page
        assert (NO_BINS in page) == (not opened) and "made by an older version" not in page, folder
        assert (figures >= peak_figures - {"scatter.png"}, said) == (opened, not opened), (folder, figures)
        assert opened or not figures & peak_figures, figures


def test_the_full_disk_message_names_the_folder_and_its_own_free_space(tmp_path):
    import errno

    from taichi_launch.batch import storage

    exc = OSError(errno.ENOSPC, "No space left on device")  # as matplotlib raises it: no file name
    text = str(storage.io_error(exc, tmp_path / "report"))
    assert str(tmp_path / "report") in text and f"free on the disk of {tmp_path}" in text
    assert "?" not in str(storage.io_error(exc))


def test_a_folder_of_an_older_version_is_still_ours_and_gets_its_records(complete, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(complete, out)
    m = json.loads((out / "manifest.json").read_text())
    for k in ("tool", "format", "inputs"):
        m.pop(k)
    m["combined"].pop("envelopes.parquet")
    (out / "manifest.json").write_text(json.dumps(m))
    toml = (out / "campaign.toml").read_bytes()
    rc, err, _ = _main(["campaign", CAMP, *SMALL, "--set", "campaign.chunk_size=2", "--out", out, "-q"], capsys)
    assert rc == 0 and not any("written again" in e for e in err), err
    m = json.loads((out / "manifest.json").read_text())
    assert set(m["inputs"]) == {"campaign.toml", "members.parquet"}
    assert (out / "campaign.toml").read_bytes() == toml  # recorded as it was, not rewritten
    _same(out, complete)
