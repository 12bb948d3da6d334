"""Job arrays without an engine (issue 16): ``campaign --chunks`` runs from separate processes fill
one folder at once and a plain run finishes it, bit-identical to a serial run; the lock scheme
(shared folder lock, per-chunk claims, the manifest's short lock) refuses what would mix; chunk
files form Parquet datasets (``chunks/<table>/part-NNNNN.parquet``) and folders of the older
layout resume."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pandas as pd
import pytest
from conftest import REPO
from test_scaleout import TABLES, _campaign

from taichi_launch.batch import run as camp
from taichi_launch.batch import storage


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """12 members in 6 chunks of 2, run serially (numpy): the reference."""
    d = tmp_path_factory.mktemp("serial")
    c = _campaign(d, chunk=2)
    camp.run_campaign(c, d / "out", backend="numpy", build_report=False)
    return c, d / "out"


def _same_results(a, b) -> None:
    for name in TABLES:
        pd.testing.assert_frame_equal(pd.read_parquet(a / name), pd.read_parquet(b / name))


def test_chunk_selections_parse_and_bad_ones_say_what_is_expected():
    assert camp.parse_chunks("4", 10) == [4]
    assert camp.parse_chunks("3-5", 10) == [3, 4, 5]
    assert camp.parse_chunks("7, 0-2,1", 10) == [0, 1, 2, 7]
    assert camp.format_chunks([7, 0, 1, 2, 5, 4]) == "0-2,4-5,7"
    for text, why in [("10", "0..9"), ("5-3", "5-3 is an empty range"), ("x", "a number (4)"), ("", "a range"),
                      ("-1", "0..9"), ("1-", "comma list"), ("1,,2", "0..9")]:  # fmt: skip
        with pytest.raises(camp.ChunkSelectionError, match=rf"^--chunks {text}: expected .*{re.escape(why)}"):
            camp.parse_chunks(text, 10)


def _cli(toml, out, *extra):
    return [sys.executable, "-m", "taichi_launch.cli", "campaign", str(toml), "--backend", "numpy",
            "--out", str(out), "--no-progress", "--no-report", *extra]  # fmt: skip


@pytest.mark.slow
def test_two_chunk_processes_started_together_and_a_plain_run_are_bit_identical_to_serial(serial, tmp_path):
    c, ref = serial
    toml, out = c.source_path, tmp_path / "array"
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM")}
    # overlapping selections on an empty folder, started at once; chunk 5 is left to the plain run
    procs = [subprocess.Popen(_cli(toml, out, "--chunks", sel), cwd=REPO, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for sel in ("0-2", "2-4")]  # fmt: skip
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert all("Traceback" not in err for _, err in outs)
    m = json.loads((out / "manifest.json").read_text())
    assert sorted(int(k) for k in m["chunks"]) == [0, 1, 2, 3, 4] and m["status"] == "running"
    assert "missing 5" in outs[0][0] + outs[1][0]
    assert not (out / "summary.parquet").exists()  # a --chunks run that does not find every chunk combines nothing
    final = subprocess.run(_cli(toml, out), cwd=REPO, env=env, text=True, capture_output=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert "1 chunk(s) simulated, 5 chunk(s) found on disk" in final.stdout
    _same_results(out, ref)
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and sorted(int(k) for k in m["chunks"]) == list(range(6))
    assert all(r["summary_sha256"] == storage.sha256_file(camp.chunk_file(out, "summary", int(k)))
               for k, r in m["chunks"].items())  # fmt: skip
    # the chunk files read as one table per folder (a Parquet dataset)
    for table in ("summary", "envelopes"):
        whole = pd.read_parquet(ref / f"{table}.parquet")
        pd.testing.assert_frame_equal(pd.read_parquet(out / "chunks" / table), whole)


def test_the_chunks_run_that_completes_the_folder_combines_it(serial, tmp_path):
    c, ref = serial
    out = tmp_path / "f"
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:  # --chunks with --workers: the claimed chunks on an executor
        first = camp.run_chunks(c, out, [0, 1, 2, 3], backend="numpy", build_report=False, executor=ex)
    assert sorted(first.run) == [0, 1, 2, 3] and first.missing == [4, 5] and first.finished is None
    again = camp.run_chunks(c, out, [3, 4, 5], backend="numpy", build_report=False)
    assert again.run == [4, 5] and again.found == [3] and again.missing == []
    assert again.finished is not None and again.finished.chunks_skipped == 6 and again.finished.chunks_run == 0
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    _same_results(out, ref)


def test_a_claimed_chunk_is_left_to_its_claimer_and_an_unrecorded_one_is_adopted(serial, tmp_path):
    c, ref = serial
    out = tmp_path / "f"
    camp.run_chunks(c, out, [0], backend="numpy")
    with storage.file_lock(camp._claim_path(out, 1), blocking=False) as held:  # another process's claim
        assert held
        part = camp.run_chunks(c, out, [1, 2], backend="numpy")
    assert part.busy == [1] and part.run == [2]
    m = json.loads((out / "manifest.json").read_text())
    del m["chunks"]["2"]  # killed between saving chunk 2 and recording it
    (out / "manifest.json").write_text(json.dumps(m))
    part = camp.run_chunks(c, out, [2], backend="numpy")
    assert part.found == [2] and part.run == []
    assert "summary_sha256" in json.loads((out / "manifest.json").read_text())["chunks"]["2"]


def test_a_whole_run_and_chunks_runs_refuse_each_other_naming_the_holder(serial, tmp_path):
    c, _ = serial
    out = tmp_path / "f"
    out.mkdir()
    with storage.FolderLock(out, "campaign x --chunks 0-1", shared=True):
        with pytest.raises(storage.FolderBusy, match=rf"in use by 1 --chunks run\(s\) \(host .*, pid {os.getpid()}"):
            camp.run_campaign(c, out, backend="numpy", build_report=False)
        camp.run_chunks(c, out, [0], backend="numpy")  # shared holders do not exclude each other
    with storage.FolderLock(out, "campaign x"):
        with pytest.raises(storage.FolderBusy, match=rf"in use by another run \(host .*, pid {os.getpid()}"):
            camp.run_chunks(c, out, [1], backend="numpy")


def test_a_released_shared_lock_keeps_the_lock_file_so_the_others_still_exclude_a_whole_run(tmp_path):
    a = storage.FolderLock(tmp_path, shared=True).acquire()
    b = storage.FolderLock(tmp_path, shared=True).acquire()
    inode = (tmp_path / storage.LOCK_NAME).stat().st_ino
    a.release()
    assert (tmp_path / storage.LOCK_NAME).stat().st_ino == inode  # not unlinked under the other holder
    with pytest.raises(storage.FolderBusy, match=r"1 --chunks run\(s\)"):
        storage.FolderLock(tmp_path).acquire()
    b.release()
    with storage.FolderLock(tmp_path) as lock:
        assert lock.stale is None
    assert storage.shared_holders(tmp_path) == []
    assert not list((tmp_path / storage.LOCK_DIR).glob("holder-*"))  # each holder removed its own file


def test_a_folder_of_the_old_chunk_layout_resumes(serial, tmp_path):
    """Chunk files named chunks/summary-NNNNN.parquet (before the datasets) are moved, not rerun."""
    import shutil

    c, ref = serial
    out = tmp_path / "old"
    shutil.copytree(ref, out)
    for table in camp.CHUNK_TABLES:
        for p in sorted((out / "chunks" / table).iterdir()):
            p.rename(out / "chunks" / f"{table}-{p.stem.split('-')[1]}.parquet")
        (out / "chunks" / table).rmdir()
    (out / "summary.parquet").unlink()
    run = camp.run_campaign(c, out, backend="numpy", build_report=False)
    assert run.chunks_run == 0 and run.chunks_skipped == 6 and not run.rejected
    assert not list((out / "chunks").glob("*.parquet"))
    _same_results(out, ref)


@pytest.mark.slow
def test_chunks_and_threads_on_the_taichi_kernel_equal_a_serial_kernel_run(tmp_path):
    c = _campaign(tmp_path, members=12, chunk=4)
    ref = camp.run_campaign(c, tmp_path / "serial", backend="taichi", build_report=False)
    part = camp.run_chunks(c, tmp_path / "array", [1], backend="taichi", build_report=False)
    assert part.run == [1] and part.missing == [0, 2]
    run = camp.run_campaign(c, tmp_path / "array", backend="taichi", build_report=False)
    assert run.chunks_run == 2 and run.chunks_skipped == 1
    _same_results(tmp_path / "array", ref.out_dir)
    # chunks sent to one process by two threads (a Dask worker with two threads) share its one
    # kernel: they run one after the other, not over each other's fields
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:
        camp.run_campaign(c, tmp_path / "threads", backend="taichi", build_report=False, executor=ex)
    _same_results(tmp_path / "threads", ref.out_dir)


def test_the_command_with_every_chunk_selected_runs_them_and_finishes(serial, tmp_path, capsys):
    from taichi_launch import cli

    c, ref = serial
    out = tmp_path / "cli"
    assert cli.main(_cli(c.source_path, out, "--chunks", "0-3")[3:]) == 0
    said = capsys.readouterr().out
    assert f"chunks 0-3 of {c.name}: run 0-3" in said and "4 of 6 chunks on disk" in said and "missing 4-5" in said
    assert cli.main(_cli(c.source_path, out, "--chunks", "2-5")[3:]) == 0
    said = capsys.readouterr().out
    assert "run 4-5, found on disk 2-3" in said and "6 chunk(s) found on disk" in said
    assert f"results: {out / 'summary.parquet'}" in said
    _same_results(out, ref)
