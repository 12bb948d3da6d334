"""Bad inputs never end in a traceback (issue 12): every loader, fed random mutations of the
shipped files, either loads or raises the documented InputError (file named, one line); the CLI,
given bad arguments and bad folders, exits 2 with one line ``taichi-launch: error: ...``.

Mutations (hypothesis): bytes replaced (also by non-UTF-8 bytes), lines deleted, duplicated or
swapped, a junk line inserted, the file truncated, a number replaced by an odd one (nan, inf,
-1e400, 1e308, -0, empty, text).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from conftest import DATA, REPO
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_launch import cli
from taichi_launch.errors import InputError

ODD_NUMBERS = ["nan", "inf", "-inf", "-1e400", "1e308", "-0", "", "abc", "1e-320", "-1", "0", "99999999999999999999"]
NUMBER = re.compile(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?")


class Mutated:
    """A mutated file's bytes, shown by hypothesis as the mutations (not 40 kB of bytes)."""

    def __init__(self, data: bytes, ops: list):
        self.data, self.ops = data, ops

    def __repr__(self) -> str:
        return f"Mutated({len(self.data)} bytes, {self.ops})"


@st.composite
def mutated(draw, original: bytes) -> Mutated:
    """One or two random mutations of a file's bytes."""
    data = original
    ops: list = []
    for _ in range(draw(st.integers(1, 2))):
        lines = data.split(b"\n")
        op = draw(
            st.sampled_from(["bytes", "delete_line", "dup_line", "swap_lines", "junk_line", "truncate", "number"])
        )
        if op == "bytes" and data:
            i = draw(st.integers(0, len(data) - 1))
            n = draw(st.integers(1, 8))
            junk = draw(st.binary(min_size=1, max_size=8) | st.sampled_from([b"\xff\xfe", b"\xc3(", b"\x00", b'"']))
            data = data[:i] + junk + data[i + n :]
        elif op == "delete_line" and len(lines) > 1:
            i = draw(st.integers(0, len(lines) - 1))
            data = b"\n".join(lines[:i] + lines[i + 1 :])
        elif op == "dup_line" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            data = b"\n".join(lines[: i + 1] + lines[i:])
        elif op == "swap_lines" and len(lines) > 1:
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif op == "junk_line":
            i = draw(st.integers(0, len(lines)))
            junk = draw(st.sampled_from([b"x = ", b"[table", b",,,", b"1,2", b"= 3", b"\xff\xfe\xfd", b"a,b,c,d,e"]))
            data = b"\n".join(lines[:i] + [junk] + lines[i:])
        elif op == "truncate" and data:
            data = data[: draw(st.integers(0, len(data) - 1))]
        elif op == "number":
            spans = [m.span() for m in NUMBER.finditer(data)]
            if spans:
                a, b = draw(st.sampled_from(spans))
                data = data[:a] + draw(st.sampled_from(ODD_NUMBERS)).encode() + data[b:]
        ops.append(op)
    return Mutated(data, ops)


def _check(load, path: Path) -> None:
    """The loader loads the file or raises InputError naming it in one line; anything else fails."""
    try:
        load(path)
    except InputError as exc:
        msg = str(exc)
        assert msg and (exc.file is None or Path(exc.file).name in msg), msg
        assert path.name in msg or "--set" in msg or "vehicle" in msg or "aero" in msg or "wind" in msg, msg


SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """A copy of data/ and campaigns/ (the shipped files name each other relatively)."""
    root = tmp_path_factory.mktemp("bad")
    shutil.copytree(DATA, root / "data")
    shutil.copytree(REPO / "campaigns", root / "campaigns")
    return root


def _sweep(tree: Path, rel: str, load):
    path = tree / rel
    original = path.read_bytes()  # the copy of the shipped file (or a file the test wrote)

    @SETTINGS
    @given(data=mutated(original))
    def run(data):
        path.write_bytes(data.data)
        try:
            _check(load, path)
        finally:
            path.write_bytes(original)

    run()


def test_vehicle_loader_never_tracebacks(tree):
    from taichi_launch.inputs.vehicle_toml import load_vehicle

    _sweep(tree, "data/vehicles/reference_launcher.toml", load_vehicle)


def test_aero_loader_never_tracebacks(tree):
    from taichi_launch.inputs.aero_csv import load_aero_csv

    _sweep(tree, "data/aero/reference_launcher.csv", load_aero_csv)


def test_wind_loader_never_tracebacks(tree):
    from taichi_launch.inputs.wind_csv import load_wind_csv

    _sweep(tree, "data/wind/moderate_ned.csv", load_wind_csv)


def test_nd_vehicle_and_table_loaders_never_traceback(tree):
    from taichi_launch.inputs.aero_csv import load_aero_nd_csv
    from taichi_launch.inputs.vehicle_toml import load_vehicle

    _sweep(tree, "data/vehicles/sounding_rocket.toml", load_vehicle)
    _sweep(tree, "data/aero/sounding_rocket_fins.csv", lambda p: load_aero_nd_csv(p, "missile"))


def test_atmosphere_loader_never_tracebacks(tree):
    from taichi_launch.inputs.atmosphere_csv import load_atmosphere_csv

    rows = "0,1.2250,340.29\n500,1.1673,338.37\n1000,1.1117,336.43\n5000,0.7364,320.55\n"
    (tree / "data" / "atm.csv").write_text("# a sounding\naltitude_m,density_kg_m3,speed_of_sound_mps\n" + rows)
    _sweep(tree, "data/atm.csv", lambda p: load_atmosphere_csv(p, dh=10.0))


def test_campaign_loader_never_tracebacks(tree):
    from taichi_launch.batch.config import load_campaign

    _sweep(tree, "campaigns/mc_seed.toml", lambda p: load_campaign(p, ["campaign.members=2"]))


# --------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A finished tiny campaign folder, one whose chunk lost a member's row, an unfinished one,
    one with a damaged manifest, and a plain file."""
    import pandas as pd

    from taichi_launch.batch import run as camp
    from taichi_launch.batch.config import load_campaign

    root = tmp_path_factory.mktemp("cli")
    c = load_campaign(
        REPO / "campaigns" / "mc_seed.toml",
        ["campaign.members=2", "simulation.duration_s=0.5", "outputs.history_members=1"],
    )
    done = root / "done"
    camp.run_campaign(c, done, backend="numpy", build_report=False)
    short = root / "short"
    shutil.copytree(done, short)
    p = short / "chunks" / "summary" / "part-00000.parquet"
    pd.read_parquet(p).iloc[:1].to_parquet(p)
    m = json.loads((short / "manifest.json").read_text())
    m["chunks"]["0"].pop("summary_sha256")  # as an older folder: checked by its contents
    (short / "manifest.json").write_text(json.dumps(m))
    unfinished = root / "unfinished"
    shutil.copytree(done, unfinished)
    m["status"] = "running"
    (unfinished / "manifest.json").write_text(json.dumps(m))
    broken = root / "broken"
    shutil.copytree(done, broken)
    (broken / "manifest.json").write_text('{"campaign": "mc_seed", ')
    (root / "afile").write_text("x")
    return root


def _cases(root: Path) -> list[tuple[list[str], str]]:
    camp = str(REPO / "campaigns" / "mc_seed.toml")
    run = ["campaign", camp, "--backend", "numpy", "--no-progress", "--no-report"]
    return [
        (["simulate", "--seed", "-1"], "--seed"),
        (["simulate", "--seed", str(2**64)], "--seed"),
        (["simulate", "--duration", "nan"], "--duration"),
        (["simulate", "--duration", "-3", "--out", str(root / "sim-new")], "duration"),
        (["simulate", "--dt", "0"], "dt"),
        (["simulate", "--decimation", "0"], "decimation"),
        (["simulate", "--dt", "5", "--duration", "20"], "allow-coarse-dt"),
        (["simulate", "--duration", "1e9"], "memory"),
        (["simulate", "--out", str(root / "afile")], "afile"),
        (["simulate", "no_such_vehicle.toml"], "no_such_vehicle.toml"),
        (["campaign", "no_such_campaign"], "no_such_campaign"),
        ([*run, "--out", str(root / "afile")], "not a file"),
        ([*run, "--out", str(root / "afile" / "sub")], "afile"),
        ([*run, "--set", "simulation.dt_s=5"], "allow_coarse_dt"),
        ([*run, "--chunks", "0-99"], "--chunks 0-99: expected chunk indices in 0..0"),
        ([*run, "--chunks", "3-1"], "--chunks 3-1: expected"),
        ([*run, "--chunks", "1,x"], "--chunks 1,x: expected"),
        ([*run, "--chunks", "0", "--force"], "--chunks 0: expected no --force"),
        ([*run, "--set", "simulation.duration_s=1e7"], "memory"),
        ([*run, "--members", "1000000000"], "memory"),
        ([*run, "--set", "nodot=1"], "--set"),
        ([*run, "--set", "simulation.duration_s"], "--set"),
        ([*run, "--arch", "foo"], "--arch"),
        (["report", str(root / "unfinished")], "complete campaign"),
        (["report", str(root / "broken")], "manifest.json"),
        (["report", str(root / "nowhere")], "campaign output folder"),
        (["replay", str(root / "done"), "--member", "5"], "--member"),
        (["replay", str(root / "short"), "--member", "1"], "summary/part-00000.parquet"),
        (["replay", str(root / "broken"), "--member", "0"], "manifest.json"),
        (["export", str(root / "unfinished")], "complete campaign"),
        (["compare", str(root / "done"), str(root / "broken")], "manifest.json"),
        (["help", "nonsense"], "nonsense"),
    ]


def test_cli_bad_input_sweep_counts_zero_tracebacks(folders, capsys):
    tracebacks, wrong = [], []
    for argv, must in _cases(folders):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: usage and one error line, status 2
            code = exc.code
        except BaseException as exc:  # noqa: BLE001 - what the sweep counts
            tracebacks.append((argv, repr(exc)))
            continue
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if "error:" in ln]
        if code != 2 or len(lines) != 1 or must not in lines[0]:
            wrong.append((argv, code, err[-400:]))
    assert not tracebacks, tracebacks
    assert not wrong, wrong
    assert not (folders / "nowhere").exists() and not (folders / "sim-new").exists()  # no folder from a failure
