"""The installed `taichi-launch` script, run from a folder outside the checkout: usage, version,
help with units, simulate's folders and unit headers, one-line errors with exit status 2."""

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from conftest import REPO

pytestmark = pytest.mark.slow  # runs the installed command in subprocesses

SCRIPT = Path(sys.executable).with_name("taichi-launch")


def run_cli(args, cwd, timeout=600):
    """The installed console script (the venv's), in ``cwd``; returns the CompletedProcess."""
    assert SCRIPT.is_file(), f"{SCRIPT} missing: install the project (./tl does)"
    # a user's shell: not the variables an in-process cli.main() of another test set in this one
    env = {k: v for k, v in os.environ.items() if k not in ("ENABLE_TAICHI_HEADER_PRINT", "TI_LOG_LEVEL")}
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)


def one_error_line(p) -> str:
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("taichi-launch: error: "), lines[0]
    return lines[0]


def test_a_command_that_draws_nothing_does_not_import_scipy_stats(tmp_path):
    """scipy.stats takes about 0.8 s to import, which every command paid at start-up through the
    campaign layer (batch.uq), doubling the time of a bad input's one-line error (2.1 -> 1.0 s
    measured on the 2-core host). A campaign's load and its run modules now import it on first
    use only; a design or a statistic still finds it (test_uq*)."""
    code = (
        "import sys, taichi_launch.cli.main, taichi_launch.batch.config, taichi_launch.batch.run, "
        "taichi_launch.batch.uq; print(sorted(m for m in sys.modules if m.startswith('scipy.stats')))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    assert p.stdout.strip() == "[]", p.stdout


def test_bare_command_prints_usage_and_exits_0(tmp_path):
    p = run_cli([], tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("usage: taichi-launch")
    for cmd in ("simulate", "campaign", "report", "replay", "export", "compare", "bench"):
        assert cmd in p.stdout


def test_bare_tl_prints_usage(tmp_path):
    p = subprocess.run([str(REPO / "tl")], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("usage: taichi-launch")


def test_version(tmp_path):
    from taichi_launch import __version__

    p = run_cli(["--version"], tmp_path)
    assert p.returncode == 0 and p.stdout.strip() == f"taichi-launch {__version__}"


def test_help_command_shows_one_commands_options(tmp_path):
    p = run_cli(["help", "export"], tmp_path)
    assert p.returncode == 0 and "--format" in p.stdout
    p = run_cli(["help", "nonsense"], tmp_path)
    assert p.returncode == 2 and "nonsense" in one_error_line(p)


def _options():
    from taichi_launch import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        for action in sp._actions:
            if action.option_strings and not isinstance(action, argparse._HelpAction):
                yield name, action


def test_every_option_has_help_and_numeric_options_name_a_unit():
    seen = 0
    for cmd, action in _options():
        seen += 1
        assert action.help and len(action.help) > 10, (cmd, action.option_strings)
        if (
            action.type is not None and action.type is not str and not action.choices and action.metavar != "true|false"
        ):  # a number
            assert re.search(r"\[[^\]]+\]", action.help), (cmd, action.option_strings, action.help)
    assert seen > 40


def test_simulate_writes_a_fresh_folder_per_run_with_units_in_every_header(tmp_path):
    p1 = run_cli(["simulate", "--duration", "2", "--seed", "1", "2", "--turbulence", "milspec"], tmp_path)
    assert p1.returncode == 0, p1.stderr
    p2 = run_cli(["simulate", "--duration", "1", "-q"], tmp_path)
    assert p2.returncode == 0, p2.stderr
    assert p2.stderr == ""  # -q: no messages
    runs = sorted((tmp_path / "reports" / "simulate").iterdir())
    assert len(runs) == 2, runs
    out = runs[0]
    assert "q_max[kPa]" in p1.stdout and "alpha[deg]" in p1.stdout and "F_n[kN]" in p1.stdout and str(out) in p1.stdout
    h = pd.read_parquet(out / "history.parquet")
    assert set(h["member"]) == {0, 1}
    from taichi_launch.analysis import export

    assert export.parquet_units(out / "history.parquet")["alpha"] == "rad"
    for name in ("history.csv", "summary.csv"):
        header = (out / name).read_text().splitlines()[0].split(",")
        assert all(re.fullmatch(r"[^\[\]]+\[[^\[\]?]+\]", c) for c in header), header
    hc, units = export.read_csv(out / "history.csv")
    assert units["alpha"] == "rad" and units["t"] == "s" and units["q_dyn"] == "Pa"
    assert len(hc) == len(h)
    assert abs(hc["alpha"].to_numpy() - h["alpha"].to_numpy()).max() < 1e-12  # radians, as inside
    s, _ = export.read_csv(out / "summary.csv")
    assert list(s["seed"]) == [1, 2]
    assert (out / "trajectory.png").stat().st_size > 10_000


def test_simulate_refuses_a_non_empty_out_without_force(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    p = run_cli(["simulate", "--duration", "1", "--out", str(out)], tmp_path)
    assert p.returncode == 2 and "--force" in one_error_line(p)
    assert not (out / "history.csv").exists()
    p = run_cli(["simulate", "--duration", "1", "--out", str(out), "--force"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert (out / "history.csv").is_file() and (out / "notes.txt").read_text() == "keep me"


def test_bad_vehicle_file_exits_2_with_one_line_naming_file_and_key(tmp_path):
    bad = tmp_path / "v.toml"
    text = (REPO / "data" / "vehicles" / "tiny_test_vehicle.toml").read_text()
    bad.write_text(
        text.replace("isp_s = 250.0", "isp_s = -3.0").replace(
            '"../aero/tiny.csv"', f'"{REPO / "data" / "aero" / "tiny.csv"}"'
        )
    )
    p = run_cli(["simulate", str(bad), "--duration", "1", "--out", str(tmp_path / "o")], tmp_path)
    assert p.returncode == 2
    line = one_error_line(p)
    assert "isp_s" in line and str(bad) in line


@pytest.mark.parametrize(
    "args, words",
    [
        (["simulate", "--duration", "-1"], ["--duration", "> 0"]),
        (["campaign", "no_such_campaign"], ["no_such_campaign", "mc_seed"]),
        (["report", "."], ["manifest.json"]),
        (["replay", ".", "--member", "0"], ["manifest.json"]),
        (["export", ".", "--format", "csv"], ["manifest.json"]),
    ],
)
def test_bad_input_exits_2(tmp_path, args, words):
    p = run_cli(args, tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    text = p.stderr
    for w in words:
        assert w in text, text
    if args[0] != "simulate":  # argparse's own errors print the usage first
        one_error_line(p)


def test_campaign_list_names_the_shipped_campaigns(tmp_path):
    p = run_cli(["campaign", "--list"], tmp_path)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln and not ln.startswith("(")]
    header, rows = lines[0], lines[1:]
    assert header.split()[:2] == ["campaign", "members"]
    names = {ln.split()[0] for ln in rows}
    assert names == {f.stem for f in (REPO / "campaigns").glob("*.toml")}
    # issue 30: every campaign's member count (the sweeps' counted from their lists), aligned
    members = {ln.split()[0]: ln.split()[1] for ln in rows}
    assert members["sensitivity_k_sigma"] == "3" and members["default"] == "1,000"
    end = header.index("members") + len("members")
    assert all(ln[end - 1] != " " and ln[end] == " " for ln in rows)  # right-aligned under the header
