"""Nothing mixed, nothing silently wrong (issue 12): folder lock, verified chunks, clean
failures, NaN peaks of diverged members.

In-process tests (numpy backend, 6 members x 1 s in 3 chunks, no report) damage a finished
folder in every way the issue lists and resume it; the tests marked slow run the real command
in subprocesses: two campaigns on one folder, the same campaign twice, SIGINT and resume, a
full disk (a small tmpfs) and a read-only folder (a tmpfs remounted read-only), each skipped
where a tmpfs cannot be mounted.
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

import numpy as np
import pandas as pd
import pytest
from conftest import REPO

from taichi_launch.batch import run as camp
from taichi_launch.batch import storage
from taichi_launch.batch.config import load_campaign
from taichi_launch.errors import InputError

FILE = REPO / "campaigns" / "mc_seed_k_sigma.toml"
SMALL = ["simulation.duration_s=1", "outputs.history_members=3"]
CLI = [sys.executable, "-m", "taichi_launch.cli"]


def _campaign(members=6, chunk=2, extra=()):
    return load_campaign(FILE, [f"campaign.members={members}", f"campaign.chunk_size={chunk}", *SMALL, *extra])


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A clean, uninterrupted run (the reference every damaged folder must end up equal to)."""
    out = tmp_path_factory.mktemp("robust") / "clean"
    run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert run.chunks_run == 3 and not run.rejected
    return out


def _same_results(a: Path, b: Path) -> None:
    for name in ("summary.parquet", "history.parquet", "envelopes.parquet"):
        pd.testing.assert_frame_equal(pd.read_parquet(a / name), pd.read_parquet(b / name))


def _rewrite(path: Path, df: pd.DataFrame) -> None:
    """Write a changed table back with the file's own metadata (a plausible, readable file)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata
    table = pa.Table.from_pandas(df, preserve_index=False)
    pq.write_table(table.replace_schema_metadata(meta), path)


def _copied(d):
    shutil.copyfile(d / "summary" / "part-00000.parquet", d / "summary" / "part-00001.parquet")


def _flipped(d):
    p = d / "summary" / "part-00001.parquet"
    df = pd.read_parquet(p)
    df.loc[0, "k_sigma"] += 0.01
    _rewrite(p, df)


def _row_deleted(d):
    p = d / "summary" / "part-00001.parquet"
    _rewrite(p, pd.read_parquet(p).iloc[1:])


def _truncated(d):
    p = d / "summary" / "part-00001.parquet"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _zero_length(d):
    (d / "summary" / "part-00001.parquet").write_bytes(b"")


def _envelopes_flipped(d):
    p = d / "envelopes" / "part-00001.parquet"
    df = pd.read_parquet(p)
    df.loc[0, "q_dyn_max"] *= 1.01
    _rewrite(p, df)


def _history_copied(d):
    shutil.copyfile(d / "history" / "part-00000.parquet", d / "history" / "part-00001.parquet")


DAMAGE = {  # damage of chunk 1 (members 2-3) -> what the resume must say about it
    "copied": (_copied, "holds chunk 0 (members 0-1), not chunk 1 (members 2-3): a file copied over it"),
    "value_flipped": (_flipped, "differs from what was written (its sha256 does not match the manifest)"),
    "row_deleted": (_row_deleted, "has 1 rows, expected 2 (members 2-3)"),
    "truncated": (_truncated, "is unreadable"),
    "zero_length": (_zero_length, "summary/part-00001.parquet is empty (0 bytes"),
    "history_copied": (_history_copied, "history/part-00001.parquet has"),
    "envelopes_flipped": (_envelopes_flipped, "envelopes/part-00001.parquet differs from what was written"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damaged_chunk_is_detected_set_aside_and_redone(clean, tmp_path, case, caplog):
    out = tmp_path / "f"
    shutil.copytree(clean, out)
    damage, why = DAMAGE[case]
    damage(out / "chunks")
    with caplog.at_level("WARNING", logger="taichi_launch.campaign"):
        run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert [c for c, _ in run.rejected] == [1], run.rejected
    assert why in run.rejected[0][1]
    assert run.chunks_run == 1 and run.chunks_skipped == 2 and not run.already_complete
    assert "chunk 1 (members 2-3) failed verification" in caplog.text
    assert len(list((out / "chunks" / "rejected").iterdir())) == 3  # the chunk's files kept for inspection
    _same_results(out, clean)
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and m["rejected_chunks"][0]["chunk"] == 1
    again = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert again.already_complete and not again.rejected


def test_chunk_saved_but_not_recorded_is_verified_by_content(clean, tmp_path):
    """Killed between saving a chunk and recording it: the files are checked by their contents
    (fingerprint, chunk index and range in the Parquet metadata, rows, member numbers)."""
    out = tmp_path / "f"
    shutil.copytree(clean, out)
    m = json.loads((out / "manifest.json").read_text())
    del m["chunks"]["1"], m["chunks"]["2"]
    m["status"] = "running"
    (out / "manifest.json").write_text(json.dumps(m))
    _copied(out / "chunks")  # chunk 1 unrecorded and holding chunk 0's rows; chunk 2 intact
    run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert [c for c, _ in run.rejected] == [1] and "holds chunk 0 (members 0-1)" in run.rejected[0][1]
    assert run.chunks_run == 1
    _same_results(out, clean)
    assert "summary_sha256" in json.loads((out / "manifest.json").read_text())["chunks"]["2"]


def test_a_folder_from_before_the_checksums_is_verified_by_content_and_stays_complete(clean, tmp_path):
    out = tmp_path / "old"
    shutil.copytree(clean, out)
    m = json.loads((out / "manifest.json").read_text())
    del m["combined"]
    m["chunks"] = {c: {"members": r["members"], "wall_s": r["wall_s"]} for c, r in m["chunks"].items()}
    (out / "manifest.json").write_text(json.dumps(m))
    run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert run.already_complete and not run.rejected
    rec = json.loads((out / "manifest.json").read_text())["chunks"]["1"]
    assert rec["wall_s"] == m["chunks"]["1"]["wall_s"] and rec["range"] == [2, 4] and "summary_sha256" in rec


def test_chunk_metadata_names_range_rows_and_fingerprint(clean):
    from taichi_launch.analysis import export

    m = json.loads((clean / "manifest.json").read_text())
    for c, (a, b) in enumerate([(0, 2), (2, 4), (4, 6)]):
        rec = m["chunks"][str(c)]
        assert rec["range"] == [a, b] and rec["rows"] == b - a
        for kind in ("summary", "history"):
            p = camp.chunk_file(clean, kind, c)
            assert rec[f"{kind}_sha256"] == storage.sha256_file(p)
            meta = export.parquet_provenance(p)["chunk"]
            assert meta == {"index": c, "members": [a, b], "rows": b - a, "fingerprint": m["identity"]["fingerprint"]}


def test_damaged_combined_file_is_rebuilt_from_the_chunks(clean, tmp_path):
    out = tmp_path / "f"
    shutil.copytree(clean, out)
    p = out / "summary.parquet"
    df = pd.read_parquet(p)
    df.loc[3, "q_dyn_max"] = 0.0
    _rewrite(p, df)
    run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    assert not run.already_complete and run.chunks_run == 0
    _same_results(out, clean)


def test_a_report_that_fails_leaves_no_partial_file_and_the_manifest_not_complete(clean, tmp_path, monkeypatch):
    import errno

    from taichi_launch.analysis import report

    out = tmp_path / "f"
    shutil.copytree(clean, out)
    m = json.loads((out / "manifest.json").read_text())
    m["status"] = "running"  # killed after its chunks, before combining
    (out / "manifest.json").write_text(json.dumps(m))
    real = report.build_report

    def disk_full(summary, history, info, out_dir, **kw):
        (Path(out_dir) / "figures").mkdir(exist_ok=True)
        (Path(out_dir) / "figures" / "box_angles.png").write_bytes(b"\x89PNG\r\n")  # a truncated figure
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(out_dir) / "figures" / "box_loads.png"))

    monkeypatch.setattr(report, "build_report", disk_full)
    with pytest.raises(storage.StorageError, match="no space left"):
        camp.run_campaign(_campaign(), out, backend="numpy")
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    assert not (out / "figures").exists() and not (out / "report.html").exists()
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == [storage.LOCK_NAME]  # no stage, no temporary
    assert (out / storage.LOCK_NAME).read_text() == ""  # the lock released (its file stays, naming nobody)
    monkeypatch.setattr(report, "build_report", real)
    run = camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)  # fixed: resumes
    assert run.chunks_run == 0 and not run.rejected
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    _same_results(out, clean)


def test_a_start_killed_before_its_manifest_is_taken_up_but_a_users_files_are_not(clean, tmp_path):
    out = tmp_path / "started"
    out.mkdir()
    for name in ("campaign.toml", "members.parquet"):  # what prepare writes before the manifest
        shutil.copyfile(clean / name, out / name)
    (out / "chunks").mkdir()
    camp.run_campaign(_campaign(), out, backend="numpy", build_report=False)
    _same_results(out, clean)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "campaign.toml").write_text("[campaign]\nname = 'x'\n")
    with pytest.raises(camp.CampaignMismatch, match="holds other files"):
        camp.run_campaign(_campaign(), mine, backend="numpy", build_report=False)
    assert (mine / "campaign.toml").read_text() == "[campaign]\nname = 'x'\n"


def test_lock_refuses_a_second_holder_naming_it_and_takes_a_dead_ones(tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys,time; from taichi_launch.batch.storage import FolderLock; "
            f"FolderLock({str(tmp_path)!r}).acquire(); print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(storage.FolderBusy, match=rf"in use by another run \(host .*, pid {holder.pid}, started "):
            storage.FolderLock(tmp_path).acquire()
    finally:
        holder.kill()
        holder.wait()
    # the holder died without releasing: its lock file (naming a dead pid) is left, its flock is gone
    body = json.loads((tmp_path / storage.LOCK_NAME).read_text())
    assert body["pid"] == holder.pid
    with storage.FolderLock(tmp_path) as lock:
        assert lock.stale is not None and str(holder.pid) in lock.stale
        assert json.loads((tmp_path / storage.LOCK_NAME).read_text())["pid"] == os.getpid()
    assert (tmp_path / storage.LOCK_NAME).read_text() == ""  # released: the file stays (never unlinked), empty
    storage.check_not_locked(tmp_path)


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    p = tmp_path / "a.txt"
    storage.atomic_write_text(p, "old")
    with pytest.raises(RuntimeError), storage.atomic_path(p) as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer failed")
    assert p.read_text() == "old" and [q.name for q in tmp_path.iterdir()] == ["a.txt"]


def test_io_errors_are_one_line_with_file_and_advice(tmp_path):
    import errno

    e = storage.io_error(OSError(errno.ENOSPC, "No space left on device"), tmp_path / "x")
    assert "no space left" in str(e) and str(tmp_path / "x") in str(e) and "same command" in str(e)
    e = storage.io_error(OSError(errno.EROFS, "Read-only file system"), tmp_path)
    assert "read-only" in str(e) and "\n" not in str(e)


def test_a_failed_start_leaves_no_folder(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(InputError, match="--arch"):
        camp.run_campaign(_campaign(), out, backend="taichi", arch="foo")
    assert not out.exists()


def test_diverging_member_has_nan_peaks_and_the_others_equal_a_run_without_it():
    from taichi_launch import api
    from taichi_launch.analysis import statistics

    kw = dict(duration=1.0, v0=(50.0, 0.0, 0.0), window_start_q_dyn_pa=0.0)  # the whole flight
    with_bad = api.run(api.make_setup(n_members=3, seed=[1, 2, 3], thrust_scale=np.array([1.0, 1e60, 1.0]), **kw))
    without = api.run(api.make_setup(n_members=2, seed=[1, 3], **kw))
    s = with_bad.summary
    bad = s.iloc[1]
    assert bad["status"] == "diverged" and bad["t_end"] > 0
    peak_cols = [c for c in s.columns if c.endswith(("_max", "_rms"))]
    assert np.isnan(bad[peak_cols].to_numpy(dtype=float)).all()
    assert not bad[[c for c in s.columns if c.endswith("_on_edge")]].any()
    good = s.iloc[[0, 2]].drop(columns="member").reset_index(drop=True)
    pd.testing.assert_frame_equal(good, without.summary.drop(columns="member").reset_index(drop=True))
    stats = statistics.peak_statistics(s)
    assert (stats["n"] == 2).all() and (stats["n_status_excluded"] == 1).all()


def test_a_campaign_with_a_diverging_member_lists_it_and_keeps_it_out_of_the_statistics(tmp_path, capsys, monkeypatch):
    from taichi_launch import cli
    from taichi_launch.batch import config as campaign_config
    from taichi_launch.batch import sampling

    # a thrust scale of 1e60 is refused as input (issue 31: scales of magnitude <= 1e6); allowed
    # here, it stands for a member that diverges in flight
    monkeypatch.setattr(sampling, "SCALAR_MAX", 1e300)
    monkeypatch.setattr(campaign_config, "_check_first_steps", lambda camp, ctx: None)  # it diverges in them
    out = tmp_path / "div"
    disp = 'dispersions.thrust_scale={dist="list", values=[1.0, 1e60, 1.0]}'
    argv = _cli(out, "--set", disp, members=3, chunk=3)[3:]
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    assert "status: diverged 1, ok 2" in captured.out
    assert "excluded from the statistics" in captured.err and "1 diverged (member (t_end): 1 (" in captured.err
    s = pd.read_parquet(out / "summary.parquet")
    assert np.isnan(s.loc[1, [c for c in s.columns if c.endswith("_max")]].to_numpy(dtype=float)).all()
    assert np.isfinite(s.loc[[0, 2], "q_dyn_max"]).all()


# --------------------------------------------------------------------------- real processes
def _cli(out, *extra, members=6, chunk=2):
    return CLI + [
        "campaign",
        str(FILE),
        "--backend",
        "numpy",
        "--members",
        str(members),
        "--chunk-size",
        str(chunk),
        "--out",
        str(out),
        "--no-progress",
        "--no-report",
        *[a for s in SMALL for a in ("--set", s)],
        *extra,
    ]


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO, **kw)


def _one_line_error(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.startswith("taichi-launch: error:")]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def _wait_for(path: Path, proc, timeout=120.0):
    deadline = time.time() + timeout
    while not path.exists():
        assert proc.poll() is None, "the process ended early"
        assert time.time() < deadline, f"{path} did not appear"
        time.sleep(0.05)


def _start(cmd):
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_two_campaigns_started_together_on_one_folder_never_mix(clean, tmp_path):
    out = tmp_path / "shared"
    procs = {"thesis": _start(_cli(out)), "milspec": _start(_cli(out, "--set", "turbulence.model=milspec"))}
    errs = {k: p.communicate(timeout=300)[1] for k, p in procs.items()}
    codes = {k: p.returncode for k, p in procs.items()}
    assert sorted(codes.values()) == [0, 2], errs
    loser = next(k for k, c in codes.items() if c == 2)
    line = _one_line_error(errs[loser])
    assert "in use by another run" in line or "different campaign" in line
    winner = next(k for k, c in codes.items() if c == 0)
    if winner == "thesis":
        _same_results(out, clean)
    else:
        solo = camp.run_campaign(
            _campaign(extra=["turbulence.model=milspec"]), tmp_path / "solo", backend="numpy", build_report=False
        )
        pd.testing.assert_frame_equal(pd.read_parquet(out / "summary.parquet"), solo.summary)
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


@pytest.mark.slow
def test_same_campaign_twice_one_is_refused_or_finds_it_complete_never_a_crash(clean, tmp_path):
    out = tmp_path / "twice"
    procs = [_start(_cli(out)) for _ in range(2)]
    errs = [p.communicate(timeout=300)[1] for p in procs]
    for p, err in zip(procs, errs):
        assert p.returncode in (0, 2) and "Traceback" not in err, err
        if p.returncode == 2:
            assert "in use by another run (host" in _one_line_error(err)
    assert 0 in [p.returncode for p in procs]
    _same_results(out, clean)


def test_a_locked_folder_is_refused_naming_the_holder(tmp_path, capsys):
    """A real process holds the lock; the command (in-process here) is refused before it writes."""
    out = tmp_path / "held"
    out.mkdir()
    code = (
        "import time; from taichi_launch.batch.storage import FolderLock; "
        f"FolderLock({str(out)!r}).acquire(); print('held', flush=True); time.sleep(60)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert holder.stdout.readline().strip() == "held"
        from taichi_launch import cli

        status = cli.main(_cli(out)[3:])
    finally:
        holder.kill()
        holder.wait()
    line = _one_line_error(capsys.readouterr().err)
    assert status == 2
    assert f"is in use by another run (host {os.uname().nodename}, pid {holder.pid}, started" in line
    assert [q.name for q in out.iterdir()] == [storage.LOCK_NAME]  # nothing written by the refused run


@pytest.mark.slow
def test_sigint_says_how_to_resume_and_the_resume_is_identical(clean, tmp_path):
    out = tmp_path / "int"
    proc = subprocess.Popen(
        _cli(out, members=6, chunk=1), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    _wait_for(camp.chunk_file(out, "summary", 1), proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal")
    assert proc.returncode == 130, err
    assert "interrupted; run the same command to resume" in err and "Traceback" not in err
    assert (out / storage.LOCK_NAME).read_text() == ""  # released
    again = _run(_cli(out, members=6, chunk=1))
    assert again.returncode == 0, again.stderr
    # chunk size 1 vs 2 in the reference: results do not depend on chunking
    _same_results(out, clean)


def test_result_files_written_while_the_report_is_built(clean, tmp_path, monkeypatch):
    """The last chunk's files and the combined ones are written in a thread while the report is
    built: the same files as without a report; a full disk there leaves no new report, the last
    chunk unrecorded and the manifest not complete, and the same command then completes."""
    import errno
    import threading

    from taichi_launch.analysis import report

    def small_report(summary, history, info, out_dir, **kw):  # the report's files, not its figures
        built.append(threading.current_thread().name)
        (Path(out_dir) / "figures").mkdir()
        (Path(out_dir) / "figures" / "f.png").write_bytes(b"png")
        for name in ("report.html", "report.md"):
            (Path(out_dir) / name).write_text(f"{len(summary)} members", encoding="utf-8")
        return Path(out_dir) / "report.html", Path(out_dir) / "report.md"

    built: list[str] = []
    monkeypatch.setattr(report, "build_report", small_report)  # the real one: test_report.py, 5 s a call
    out = tmp_path / "r"
    writers = []
    real = camp.write_combined

    def full(out_dir, tables):
        writers.append(threading.current_thread().name)
        raise storage.io_error(OSError(errno.ENOSPC, "No space left on device", str(out_dir / "history.parquet")))

    monkeypatch.setattr(camp, "write_combined", full)
    with pytest.raises(storage.StorageError, match="no space left"):
        camp.run_campaign(_campaign(), out, backend="numpy")
    assert writers and writers[0].startswith("taichi-launch-write")  # not the main thread
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "running" and "combined" not in m and sorted(m["chunks"]) == ["0", "1", "2"]
    assert not (out / "report.html").exists() and not (out / "figures").exists()
    monkeypatch.setattr(camp, "write_combined", real)
    run = camp.run_campaign(_campaign(), out, backend="numpy")  # resumes: nothing to run again
    assert run.chunks_run == 0 and (out / "report.html").is_file()
    _same_results(out, clean)
    fresh = tmp_path / "s"
    run = camp.run_campaign(_campaign(), fresh, backend="numpy")  # the last chunk held, then written
    assert run.chunks_run == 3 and json.loads((fresh / "manifest.json").read_text())["status"] == "complete"
    _same_results(fresh, clean)
    for c in range(3):
        for a, b in zip(camp.chunk_paths(fresh, c), camp.chunk_paths(clean, c)):
            assert pd.read_parquet(a).equals(pd.read_parquet(b))
    assert built == ["MainThread"] * 3 and (fresh / "figures" / "f.png").is_file()  # the files: main thread


def _mount_tmpfs(where: Path, size: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    return p.returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    mnt = tmp_path / "mnt"
    # the inputs and a first chunk (~490 kB: a summary of ~1,000 columns with the running loads) fit, the
    # rest does not, and the estimate before the run (~1 MB, output_estimate) exceeds it
    if not _mount_tmpfs(mnt, "600k"):
        pytest.skip("cannot mount a tmpfs here (needs root and mount)")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.slow
def test_full_disk_gives_one_line_and_resumes_identically_once_freed(clean, tmpfs):
    out = tmpfs / "c"
    p = _run(_cli(out))
    assert p.returncode == 2, p.stderr
    assert "the results need about" in p.stderr  # warned before it started
    line = _one_line_error(p.stderr)
    assert "no space left" in line and "run the same command again to resume" in line
    assert "the rest of the campaign needs about" in line
    assert not [q for q in out.rglob("*") if storage.is_temporary(q)]  # no half-written file left
    subprocess.run(["mount", "-o", "remount,size=8m", str(tmpfs)], check=True)
    again = _run(_cli(out))
    assert again.returncode == 0, again.stderr
    _same_results(out, clean)


@pytest.mark.slow
def test_read_only_folder_gives_one_line_and_resumes_identically_once_writable(clean, tmpfs):
    subprocess.run(["mount", "-o", "remount,size=8m", str(tmpfs)], check=True)
    out = tmpfs / "c"
    shutil.copytree(clean, out)
    m = json.loads((out / "manifest.json").read_text())
    del m["chunks"]["2"]
    m["status"] = "running"
    (out / "manifest.json").write_text(json.dumps(m))
    for p in (out / "chunks").glob("*-00002.parquet"):
        p.unlink()
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    p = _run(_cli(out))
    assert p.returncode == 2, p.stderr
    assert "read-only" in _one_line_error(p.stderr)
    subprocess.run(["mount", "-o", "remount,rw", str(tmpfs)], check=True)
    again = _run(_cli(out))
    assert again.returncode == 0, again.stderr
    _same_results(out, clean)
