"""Running a campaign: chunks saved atomically, resume, manifest, replay of one member.

Output folder layout (``reports/<campaign>/`` by default)::

    campaign.toml        the campaign as run (overrides applied, absolute paths)
    manifest.json        fingerprint, versions, backend, arch, chunking, timings, status
    members.parquet      per-member inputs (seed and every dispersed scalar), all members
    chunks/summary/part-NNNNN.parquet, chunks/history/part-NNNNN.parquet,
    chunks/envelopes/part-NNNNN.parquet      one part per finished chunk: each folder a Parquet
                                             dataset (pandas.read_parquet(OUT/"chunks"/"summary"))
    chunks/rejected/                         chunk files that failed verification
    summary.parquet, history.parquet, envelopes.parquet          all chunks, once complete
    report.html, report.md, figures/                             the report
    .lock, .lock.d/                          the folder lock, the shared holders and short locks

Each chunk's files are written to a temporary name, fsynced and renamed (atomic on POSIX;
the folder fsynced too), history first and summary last, and recorded in the manifest (member
range, rows, fingerprint, size and sha256 of both files; the Parquet key-value metadata carries
the range and the fingerprint too): a campaign killed at any moment loses at most the chunk in
flight, and the same command resumes it, after verifying every chunk on disk (one that fails is
moved to ``chunks/rejected/`` and run again, with a warning naming it and why). The folder is
locked (``.lock``, storage.FolderLock) for the life of a run: a second run on it is refused,
naming the holder. ``--chunks`` runs (:func:`run_chunks`, job arrays) hold it shared, claim each
chunk they run and merge their records into the manifest under a short lock; a whole run and
they refuse each other. The report is built in a staging folder and moved into place; the
manifest says ``complete`` only after it.
Resuming into a folder made by another campaign, other options or another backend is refused
(``--force`` starts it afresh; without ``--out`` the CLI picks ``reports/<name>-<hash>``, see
:func:`default_out_dir`); a complete folder is not run again, its report is rebuilt.
Messages go to the ``taichi_launch.campaign`` logger; :class:`Progress` counts members and
chunks, its rate excluding the kernel compile.

The jobs of a campaign folder live in modules of their own (issue 30), whose names this module
re-exports: :mod:`taichi_launch.batch.folder` (manifest, identity, inputs, chunk files and their
verification), :mod:`taichi_launch.batch.progress` (:class:`Progress`, :class:`RunProgress`),
:mod:`taichi_launch.batch.replay` (one member again); here: running, resuming, executors, job
arrays (``--chunks``), combining the chunks and writing the report.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from taichi_launch.batch import storage
from taichi_launch.batch.folder import (  # noqa: F401 (re-exported: the module's names before the split)
    CHUNK_TABLES,
    INPUT_FILES,
    MANIFEST,
    MANIFEST_FORMAT,
    REPORT_STAGE,
    TOOL,
    CampaignMismatch,
    _file_record,
    _is_campaign_folder_or_empty,
    _read_parquet,
    _reject_chunk,
    _verify_combined,
    _write_manifest,
    atomic_parquet,
    atomic_table,
    atomic_write_bytes,
    campaign_flight_kind,
    check_manifest_structure,
    check_out_dir,
    check_verified,
    chunk_file,
    chunk_meta,
    chunk_paths,
    chunk_record,
    clear_folder,
    default_out_dir,
    envelope_path,
    identity,
    identity_differences,
    is_own_manifest,
    load_folder_campaign,
    load_manifest_file,
    migrate_layout,
    nominal_system,
    prepare,
    provenance,
    read_manifest,
    verify_chunk,
    verify_inputs,
    write_inputs,
)
from taichi_launch.batch.progress import (  # noqa: F401 (re-exported: the module's names before the split)
    Progress,
    RunProgress,
)
from taichi_launch.batch.replay import (  # noqa: F401 (re-exported: the module's names before the split)
    Replay,
    replay,
    replay_member,
)
from taichi_launch.errors import InputError

#: Progress updates wanted per chunk on the Taichi backend (the kernel runs in windows of
#: steps between which progress is reported; see kernels.backend.Session.window_samples).
UPDATES_PER_CHUNK = 20

log = logging.getLogger("taichi_launch.campaign")


@dataclass
class CampaignRun:
    """A finished campaign: its folder, the combined tables and the manifest.

    ``already_complete``: the folder was complete before this call (nothing was simulated,
    the report was rebuilt); ``chunks_run`` / ``chunks_skipped``: chunks simulated by this call
    and chunks found on disk (verified); ``wall_s``: seconds this call spent (run and report);
    ``rejected``: (chunk, reason) of the chunks found damaged, set aside and run again.
    """

    out_dir: Path
    summary: pd.DataFrame
    history: pd.DataFrame
    manifest: dict
    already_complete: bool = False
    chunks_run: int = 0
    chunks_skipped: int = 0
    wall_s: float = 0.0
    messages: list = field(default_factory=list)
    rejected: list = field(default_factory=list)  # [(chunk, reason)] found damaged and run again


#: The wait of a first kernel launch with a cold Taichi cache (the ensemble's build, its small
#: kernels and the first window's compile), as measured on 2-core hosts: 14, 21 and 32 s in three
#: fresh-cache runs of `campaign default --members 64` on the Zen 3 VM at load 3.6-4.9
#: (23 Dec 2026), 11-25 s reported on a loaded machine (issue 30), 4-7 s on a quiet AVX-512 VM
#: (docs/performance.md); 42.6 s for whole_ascent's larger kernel (staging, closed-loop guidance,
#: the per-phase step) on the quiet Zen 3 VM (24 Dec 2026).
COLD_COMPILE_RANGE = "5-45 s"


def compile_message() -> str:
    """What to say before the first kernel launch, worded after the state of Taichi's cache
    (the measured range of the wait: COLD_COMPILE_RANGE)."""
    try:
        import taichi as ti

        cache = Path(ti.lang.impl.current_cfg().offline_cache_file_path)
        cold = not any(cache.glob("*.tic")) if cache.is_dir() else True
    except Exception:  # noqa: BLE001 - the message only; never fail a run over it
        cache, cold = None, False
    if cold:
        return (
            f"compiling the kernel (first run only: {COLD_COMPILE_RANGE} on 2 cores, the longer on a busy machine)..."
        )
    return (
        f"compiling the kernel ({COLD_COMPILE_RANGE} on 2 cores for a kernel structure run for the first time on "
        f"this machine, a few seconds when Taichi's offline cache in {cache} holds it)..."
    )


def _window_samples(setup) -> int:
    """History samples per kernel window so that a chunk reports ~UPDATES_PER_CHUNK times."""
    from taichi_launch.kernels.backend import WINDOW_SAMPLES

    n_samples = (setup.n_steps - 1) // setup.decimation + 1
    return int(min(WINDOW_SAMPLES, max(1, math.ceil(n_samples / UPDATES_PER_CHUNK))))


def _check_arch(arch: str) -> None:
    """Initialise Taichi on ``arch`` (kernels.runtime.init); an arch this machine lacks is bad
    input (InputError naming --arch), found before any folder is made."""
    from taichi_launch.kernels import runtime

    try:
        runtime.init(arch)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"a Taichi arch available on this machine ({exc})", column="--arch", found=arch) from None


def _make_folder(out_dir: Path) -> bool:
    """Create ``out_dir`` (and its parents); True when it did not exist. A file in its place or
    an unwritable parent is an InputError / StorageError."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("a folder for the campaign's results, not a file", file=out_dir, column="--out")
    existed = out_dir.is_dir()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise storage.io_error(exc, out_dir, resume=False) from None
    return not existed


def output_estimate(campaign) -> int:
    """Bytes a campaign folder will hold, roughly: the summary rows (~1.5 kB per member, plus 19
    float64 a station with the running loads, issue 28) and the saved histories (48 float64 per
    sample), twice (the chunks and the combined files), plus per chunk ~100 kB of Parquet schema
    and provenance (and ~380 B a running-load column) and ~200 kB for the other files."""
    sim = campaign.config["simulation"]
    n_steps = max(1, int(round(sim["duration_s"] / sim["dt_s"])))
    n_samples = n_steps // int(campaign.config["outputs"]["decimation"]) + 1
    stations = getattr(campaign.vehicle, "stations", None)
    load_cols = 19 * len(stations.x_m) if stations is not None and sim.get("running_loads", True) else 0
    data = campaign.n_members * (1500 + 8 * load_cols) + campaign.history_members().size * n_samples * 48 * 8
    return int(2 * data + (100_000 + 380 * load_cols) * len(campaign.chunks()) + 200_000)


def _warn_if_disk_small(campaign, out_dir: Path) -> None:
    try:
        st = os.statvfs(out_dir)
    except OSError:
        return
    free, need = st.f_bavail * st.f_frsize, output_estimate(campaign)
    if need > free:
        from taichi_launch.batch.limits import fmt_bytes

        log.warning(
            "%s: the results need about %s and its disk has %s free; a full disk stops the run "
            "(the same command resumes it once space is freed)",
            out_dir,
            fmt_bytes(need),
            fmt_bytes(free),
        )


def _clear_if_unused(out_dir: Path) -> None:
    """Empty a folder this run created (call with its lock held; the lock file stays) when it
    holds no manifest, i.e. nothing of a campaign that a rerun could resume."""
    if (out_dir / MANIFEST).exists():
        return
    with contextlib.suppress(OSError):
        for child in out_dir.iterdir():
            if storage.is_lock_entry(child):
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child, ignore_errors=True)
            else:
                child.unlink()


@dataclass
class ChunkResult:
    """What :func:`run_chunk` returns: the chunk's index, its member range [a, b), its tables
    (results.Results layouts: summary, history, envelopes) and timings (``wall_s`` and, on the
    Taichi kernel, the Session's build / first_window / run seconds)."""

    index: int
    members: tuple[int, int]
    summary: pd.DataFrame
    history: pd.DataFrame
    envelopes: pd.DataFrame
    timings: dict


#: One Taichi Session per process and arch, reused by the chunks a process runs (a worker of an
#: executor compiles the kernel once, or loads it from Taichi's offline cache).
_SESSIONS: dict[str, Any] = {}
#: Held while a chunk runs on the Taichi kernel: the kernel's fields and Session are one per
#: process, so chunks sent to one process by several threads (a Dask worker with more than one
#: thread) run one after the other instead of corrupting each other.
_KERNEL_LOCK = threading.Lock()


def run_chunk(campaign, index: int, backend: str = "taichi", arch: str = "cpu", session=None, progress=None):
    """Run chunk ``index`` of a campaign and return its :class:`ChunkResult`; pure: no file is
    read or written. Member i's inputs and results depend only on the campaign and i, so any
    process (an executor's worker) computes the same chunk bit for bit; on the Taichi kernel,
    chunks called from several threads of one process run one at a time. session: a
    kernels.backend.Session to reuse (default: this process's own); progress: optional
    callable(steps_done, n_steps)."""
    from taichi_launch import api

    chunks = campaign.chunks()
    if not 0 <= index < len(chunks):
        raise ValueError(f"chunk {index} of {campaign.name}: expected 0..{len(chunks) - 1}")
    sl = chunks[index]
    setup = campaign.chunk_setup(sl)  # its members keep their global numbers
    with _KERNEL_LOCK if backend == "taichi" else contextlib.nullcontext():
        if backend == "taichi" and session is None:
            from taichi_launch.kernels.backend import Session

            session = _SESSIONS.get(arch)
            if session is None:
                session = _SESSIONS[arch] = Session(arch)
            session.window_samples = _window_samples(setup)  # progress granularity only
        t0 = time.perf_counter()
        res = api.run(setup, backend=backend, arch=arch, progress=progress, session=session)
        timings = {"wall_s": time.perf_counter() - t0}
        if session is not None:
            timings.update({k: float(v) for k, v in session.timings.items()})
    return ChunkResult(index, (sl.start, sl.stop), res.summary, res.history, res.envelopes, timings)


def run_campaign(
    campaign,
    out_dir,
    backend: str = "taichi",
    arch: str = "cpu",
    show_progress: bool | None = None,
    build_report: bool = True,
    force: bool = False,
    executor=None,
) -> CampaignRun:
    """Run (or resume) a campaign into ``out_dir``; returns the combined results.

    show_progress: a progress bar on stderr (None: when stderr is a terminal and INFO is
    logged; without the bar each finished chunk is logged at INFO). force: delete the folder's
    contents first (see :func:`clear_folder`). A folder that is already complete is not run
    again: its saved results are verified and read and the report rebuilt (``already_complete``).

    The folder is locked for the whole call (storage.FolderLock; another run on it raises
    storage.FolderBusy naming the holder). Chunks found on disk are verified
    (:func:`verify_chunk`); one that fails is moved to chunks/rejected/ and run again, with a
    warning saying which and why (``CampaignRun.rejected``). The arch is checked before the
    folder is created; a folder this call created is removed again when the call fails before
    anything of the campaign is in it. Messages go to the ``taichi_launch.campaign`` logger.

    executor: any ``concurrent.futures``-style executor (``submit`` returning futures, e.g. a
    ProcessPoolExecutor or a Dask client's ``get_executor()``); the pending chunks are
    submitted to it as :func:`run_chunk` calls and this process writes each result as it comes
    back (files, manifest, progress). Results are bit-identical to a serial run. Not with a
    [stopping] rule (its decision needs the chunks in order).
    """
    out_dir = Path(out_dir)
    if executor is not None and getattr(campaign, "stopping_rule", lambda: None)() is not None:
        raise InputError("one process (a [stopping] rule decides on the chunks in order)", column="--workers")
    t_start = time.perf_counter()
    if backend == "taichi":
        _check_arch(arch)
    if not force:
        check_out_dir(campaign, out_dir, backend, arch)  # refuse early, before creating anything
    created = _make_folder(out_dir)
    _warn_if_disk_small(campaign, out_dir)
    lock = storage.FolderLock(out_dir, f"campaign {campaign.name}")
    lock.acquire()  # refused: another run (which may have made the folder at the same moment) owns it
    try:
        with _figure_workers(build_report):
            return _run_locked(campaign, out_dir, backend, arch, show_progress, build_report, force, t_start, executor)
    except BaseException:
        if created:
            _clear_if_unused(out_dir)
        raise
    finally:
        unused = created and not (out_dir / MANIFEST).exists()
        lock.release(remove=unused)
        if unused:
            with contextlib.suppress(OSError):
                out_dir.rmdir()  # only when empty: a failed start leaves no folder behind


def _figure_workers(build_report: bool):
    """The report's figure workers (plots.parallel), started with the run when it ends with a
    report: they load matplotlib while the kernel compiles on one core, then wait idle until the
    report sends its figures. A null context without a report."""
    if not build_report:
        return contextlib.nullcontext()
    from taichi_launch.analysis import plots

    return plots.parallel(plots.default_workers())


def _rule_values(summary: pd.DataFrame, rule) -> np.ndarray:
    """Host-only. The stopping rule's quantity (SI) of the members of a chunk's summary that the
    report's statistics use (status in statistics.DEFAULT_STATUSES), in member order: the rule
    decides on the members its numbers are then reported for."""
    from taichi_launch.analysis import statistics

    mask, _ = statistics.member_filter(summary, statistics.DEFAULT_STATUSES)
    return summary[rule.quantity].to_numpy(float)[mask]


def _stopped_record(state, after_chunks: int, members_run: int, chunks) -> dict:
    """Host-only. The manifest's ``stopped`` entry: after_chunks (chunks run), members (members
    run: whole chunks), met, reason (one line, display units), members_cap (campaign.members),
    chunks (of the campaign) and chunk_size (members per chunk), and the rule's numbers
    (uq.StoppingState.record, SI) under ``rule``."""
    return {
        "after_chunks": after_chunks,
        "members": members_run,
        "met": bool(state.met),
        "reason": state.reason(),
        "members_cap": chunks[-1][2] if chunks else 0,
        "chunks": len(chunks),
        "chunk_size": chunks[0][2] - chunks[0][1] if chunks else 0,
        "rule": state.record(),
    }


def _run_locked(campaign, out_dir, backend, arch, show_progress, build_report, force, t_start, executor=None):

    for folder in (out_dir, out_dir / "chunks", *(out_dir / "chunks" / t for t in CHUNK_TABLES)):
        storage.remove_temporaries(folder)  # left by a killed run; nobody else writes here now
    _remove_report_stages(out_dir)
    if force:
        clear_folder(out_dir)
    manifest = prepare(campaign, out_dir, backend, arch, forced=force)
    for note in verify_inputs(campaign, out_dir, manifest):
        log.warning("%s: %s", out_dir, note)
    fingerprint = manifest["identity"]["fingerprint"]
    members = campaign.members()
    chunks = [(c, sl.start, sl.stop) for c, sl in enumerate(campaign.chunks())]
    # verify every chunk on disk before trusting it
    records = manifest.setdefault("chunks", {})
    rejected: list[tuple[int, str]] = []
    done: list[tuple[int, int, int]] = []
    changed = False
    for c, a, b in chunks:
        state, reason, changed_c = _check_chunk(out_dir, c, a, b, records, fingerprint)
        changed |= changed_c
        if state == "rejected":
            rejected.append((c, str(reason)))
        if state == "ok":
            done.append((c, a, b))
    if changed:
        _write_manifest(out_dir, manifest)
    rule = campaign.stopping_rule() if hasattr(campaign, "stopping_rule") else None
    if rule is not None:
        from taichi_launch.batch import uq
    if manifest.get("status") == "complete":
        problem = _verify_combined(out_dir, manifest)
        n_needed = manifest.get("stopped", {}).get("after_chunks", len(chunks)) if rule else len(chunks)
        if problem is None and not rejected and len({c for c, _, _ in done if c < n_needed}) < n_needed:
            problem = f"{n_needed - len(done)} chunk(s) missing"
        elif problem is None and rejected:
            problem = f"{len(rejected)} damaged chunk(s)"
        if problem is None:
            then = "rebuilding the report" if build_report else "no report (--no-report)"
            log.info("%s: complete (%d members, finished earlier), %s", out_dir, members.n, then)
            summary = _read_parquet(out_dir / "summary.parquet")
            history = _read_parquet(out_dir / "history.parquet")
            if build_report:
                write_report(out_dir, summary, history, manifest, campaign=campaign)
            return CampaignRun(
                out_dir=out_dir,
                summary=summary,
                history=history,
                manifest=manifest,
                already_complete=True,
                chunks_skipped=len(chunks),
                wall_s=time.perf_counter() - t_start,
            )
        log.warning("%s was complete, but %s: running what is needed and combining the chunks again", out_dir, problem)
        manifest["status"] = "running"
        _write_manifest(out_dir, manifest)
    if done:
        log.info(
            "resuming: %d of %d chunks (%d members) already on disk, verified",
            len(done),
            len(chunks),
            sum(b - a for _, a, b in done),
        )
    done_set = {c for c, _, _ in done}
    progress = Progress(campaign.name, members.n, len(chunks), show=show_progress)
    progress.skip(sum(b - a for _, a, b in done), len(done))
    n_run = 0
    n_used, stopped = len(chunks), None
    # the last chunk's files and the combined ones are written while the report is built: the
    # writes (pyarrow, fsync) release the GIL and overlap the report's statistics and figures
    defer, held = build_report and rule is None and executor is None, None
    values: list[np.ndarray] = []  # the stopping rule's quantity of the chunks so far, in order
    try:
        for c, a, b in chunks:
            if rule is not None and c > 0:  # chunks run in order: decide on chunks 0 .. c-1 alone
                state = uq.stopping_state(np.concatenate(values), rule)
                if state.met:
                    n_used, stopped = c, _stopped_record(state, c, a, chunks)
                    log.info("stopping rule met after %d chunk(s): %s", c, stopped["reason"])
                    break
            if c in done_set:
                if rule is not None:
                    values.append(_rule_values(_read_parquet(chunk_paths(out_dir, c)[0]), rule))
                continue
            if executor is not None:
                continue  # submitted below
            compiling = backend == "taichi" and arch not in _SESSIONS
            if compiling:
                log.info(compile_message())
            progress.start_chunk(c, a, b, compiling=compiling)

            def on_window(k, n_steps, _m=b - a):
                progress.update(_m * k / n_steps)

            res = run_chunk(campaign, c, backend, arch, progress=on_window)
            if defer and c == chunks[-1][0]:
                held = res  # its files are written while the report is built (below)
            else:
                _save_chunk(out_dir, res, manifest, records, fingerprint)
            progress.end_chunk(res.timings["wall_s"])
            n_run += 1
            if rule is not None:
                values.append(_rule_values(res.summary, rule))
        if executor is not None:
            todo = [c for c, _, _ in chunks if c not in done_set]
            for res in executor_results(executor, campaign, todo, backend, arch):
                progress.start_chunk(res.index, *res.members)
                _save_chunk(out_dir, res, manifest, records, fingerprint)
                progress.end_chunk(res.timings["wall_s"])
                n_run += 1
    except storage.StorageError as exc:
        raise _with_space_needed(exc, records, len(chunks)) from None
    finally:
        progress.close()
    if rule is not None:
        if stopped is None:  # every chunk ran: the member count capped the campaign
            state = uq.stopping_state(np.concatenate(values), rule)
            stopped = _stopped_record(state, len(chunks), members.n, chunks)
            if not state.met:
                log.warning(
                    "stopping rule not met with all %d members (campaign.members caps it): %s",
                    members.n,
                    stopped["reason"],
                )
        manifest["stopped"] = stopped
    n_members = stopped["members"] if stopped else members.n
    summary, history, envelopes = combined_frames(
        out_dir, n_used, n_members=n_members, held={held.index: held} if held else None
    )
    tables = combined_tables(summary, history, envelopes, provenance(manifest))
    manifest["wall_s_this_invocation"] = time.perf_counter() - t_start
    manifest["wall_s_chunks"] = sum(v.get("wall_s") or 0.0 for v in records.values())
    manifest["wall_s_chunks"] += held.timings["wall_s"] if held else 0.0
    if rejected:
        manifest.setdefault("rejected_chunks", []).extend(
            {"chunk": c, "reason": r, "at": time.strftime("%Y-%m-%dT%H:%M:%S%z")} for c, r in rejected
        )

    def write_files() -> dict:
        if held is not None:
            _save_chunk(out_dir, held, manifest, records, fingerprint)
        return write_combined(out_dir, tables)

    try:
        if build_report:
            import concurrent.futures as cf

            with cf.ThreadPoolExecutor(1, thread_name_prefix="taichi-launch-write") as pool:
                files = pool.submit(write_files)
                write_report(
                    out_dir, summary, history, manifest, envelopes=envelopes, before_moves=files.result,
                    campaign=campaign,
                )  # fmt: skip
            manifest["combined"] = files.result()
        else:
            manifest["combined"] = write_files()
    except storage.StorageError as exc:
        raise _with_space_needed(exc, records, len(chunks)) from None
    manifest["status"] = "complete"
    manifest["report"] = bool(build_report)
    _write_manifest(out_dir, manifest)
    return CampaignRun(
        out_dir=out_dir,
        summary=summary,
        history=history,
        manifest=manifest,
        chunks_run=n_run,
        chunks_skipped=len(done),
        wall_s=time.perf_counter() - t_start,
        rejected=rejected,
    )


def _check_chunk(out_dir: Path, c: int, a: int, b: int, records: dict, fingerprint: str):
    """Verify chunk c (members a..b-1) on disk against ``records`` (the manifest's, updated in
    place) and act on it: an unrecorded intact chunk is recorded, a damaged one set aside in
    chunks/rejected/ (with a warning) and its record dropped. Returns (state, reason, changed):
    state "ok" (on disk and usable), "absent" or "rejected"; changed: ``records`` was modified."""
    state, reason = verify_chunk(out_dir, c, a, b, records.get(str(c)), fingerprint)
    if state == "absent":
        return "absent", None, records.pop(str(c), None) is not None
    if state == "bad":
        dest = _reject_chunk(out_dir, c)
        records.pop(str(c), None)
        log.warning(
            "chunk %d (members %d-%d) failed verification: %s; moved to %s, running it again", c, a, b - 1, reason, dest
        )
        return "rejected", reason, True
    if state == "adopt":
        import pyarrow.parquet as pq

        rows = pq.read_metadata(chunk_paths(out_dir, c)[1]).num_rows
        # keep what an older manifest recorded (timings), add the checks
        old = records.get(str(c)) or {}
        records[str(c)] = {"wall_s": None, **old, **chunk_record(out_dir, c, a, b, fingerprint, rows)}
        return "ok", None, True
    return "ok", None, False


#: How often a worker checks that the process that started it is still alive [s].
PARENT_POLL_S = 0.25
#: How many times one chunk is run again after the worker running it was lost (killed, out of
#: memory) before the run gives up.
CHUNK_RETRIES = 3


def _watch_parent(parent: int) -> None:
    """A worker's watcher thread: end the worker at once (os._exit) when its parent is gone
    (its parent pid changes: it was reparented), so that no worker outlives a killed run."""
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            os._exit(3)


def worker_init(
    backend: str, arch: str, threads: int, taichi_log: str | None = None, parent: int | None = None
) -> None:
    """Initialiser of a worker process: a watcher thread that ends it when its parent ``parent``
    (pid) dies (issue 31), and Taichi on ``arch`` with ``threads`` CPU threads (the worker's share
    of the cores), so that N workers do not oversubscribe the machine.

    taichi_log: Taichi's log level in the worker ("error" unless -v: the workers share Taichi's
    offline cache, and the one that finds its ``ticache.lock`` taken by another prints Taichi's
    raw "[W ...] Lock .../ticache.lock failed" and goes on without writing the cache, which is
    harmless; local_executor says so once, in one line)."""
    if parent is not None:
        if os.getppid() != parent:  # the parent died while this worker started
            os._exit(3)
        threading.Thread(target=_watch_parent, args=(parent,), name="taichi-launch-parent", daemon=True).start()
    if backend == "taichi":
        if taichi_log:
            os.environ["TI_LOG_LEVEL"] = taichi_log
        from taichi_launch.kernels import runtime

        kw: dict[str, Any] = {"cpu_max_num_threads": int(threads)} if arch == "cpu" else {}
        if taichi_log:
            import taichi as ti

            ti.set_logging_level(taichi_log)
            kw["log_level"] = taichi_log
        runtime.init(arch, **kw)


@contextlib.contextmanager
def local_executor(workers: int, backend: str, arch: str):
    """A ProcessPoolExecutor of ``workers`` spawned processes (None for one worker: the chunks
    then run in this process), each initialised by :func:`worker_init` with its share of the
    cores."""
    if workers <= 1:
        yield None
        return
    import concurrent.futures as cf
    import multiprocessing as mp

    threads = max(1, (os.cpu_count() or 1) // workers)
    ctx = mp.get_context("spawn")  # never fork a process that has started Taichi's threads
    verbose = log.getEffectiveLevel() <= logging.DEBUG
    if backend == "taichi" and not verbose:
        log.info(
            "%d workers share Taichi's kernel cache; its warning when a worker finds the cache's lock held by "
            "another ('Lock .../ticache.lock failed': that worker leaves the cache to the other, harmless) is "
            "hidden (-v shows Taichi's log)",
            workers,
        )
    taichi_log = None if verbose else "error"
    parent = os.getpid()
    pool = LocalPool(
        lambda: cf.ProcessPoolExecutor(
            workers,
            mp_context=ctx,
            initializer=worker_init,
            initargs=(backend, arch, threads, taichi_log, parent),
        )
    )
    try:
        yield pool
    finally:
        pool.shutdown()


class LocalPool:
    """A ProcessPoolExecutor that can be started again (:meth:`restart`) after one of its
    workers was lost (a BrokenProcessPool): :func:`executor_results` then runs the lost chunks
    again in the new pool."""

    def __init__(self, make):
        self._make = make
        self._pool = make()
        self.restarts = 0

    def submit(self, fn, *args, **kwargs):
        return self._pool.submit(fn, *args, **kwargs)

    def restart(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._make()
        self.restarts += 1

    def shutdown(self, wait: bool = True) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)


class WorkerLost(InputError):
    """A chunk whose workers were lost more than CHUNK_RETRIES times (exit 2, one line)."""

    def __init__(self, message: str):
        ValueError.__init__(self, message)
        self.file, self.row, self.column, self.expected, self.found = None, None, "--workers", message, None


def executor_results(executor, campaign, todo, backend: str, arch: str, retries: int = CHUNK_RETRIES):
    """Run chunks ``todo`` on ``executor`` and yield their ChunkResults as they finish. A chunk
    whose worker was lost (killed, out of memory: concurrent.futures' BrokenProcessPool) is run
    again in a restarted pool (an executor with ``restart``, :class:`LocalPool`), at most
    ``retries`` times per chunk, with a warning; results do not depend on which worker runs a
    chunk, so the run stays identical to a serial one."""
    import concurrent.futures as cf
    from concurrent.futures.process import BrokenProcessPool

    attempts = {c: 0 for c in todo}
    pending = {executor.submit(run_chunk, campaign, c, backend, arch): c for c in todo}
    while pending:
        done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
        lost = []
        for fut in done:
            c = pending.pop(fut)
            try:
                res = fut.result()
            except BrokenProcessPool:
                lost.append(c)
                continue
            yield res
        if not lost:
            continue
        if not hasattr(executor, "restart"):
            raise WorkerLost(f"a worker running chunk {lost[0]} was lost; run the same command again to resume")
        # the pool is broken: every chunk still pending in it is lost with it
        for fut, c in list(pending.items()):
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                continue  # finished before the pool broke: collected on the next pass
            lost.append(c)
            del pending[fut]
        for c in lost:
            attempts[c] += 1
        worst = max(lost, key=lambda c: attempts[c])
        if attempts[worst] > retries:
            raise WorkerLost(
                f"the worker running chunk {worst} was lost {attempts[worst]} times (killed, or out of memory): "
                "lower --workers or the chunk size, then run the same command again to resume"
            )
        log.warning(
            "a worker process was lost (killed, or out of memory); running chunk(s) %s again in a new pool",
            format_chunks(lost),
        )
        executor.restart()
        pending.update({executor.submit(run_chunk, campaign, c, backend, arch): c for c in lost})


def _write_chunk_files(out_dir: Path, res: ChunkResult, manifest: dict, fingerprint: str) -> dict:
    """Write a chunk's files (history and envelopes first, summary last: a chunk counts as written
    once its summary exists); returns its manifest record (chunk_record and the timings)."""
    c, (a, b) = res.index, res.members
    prov = {**provenance(manifest), "chunk": chunk_meta(c, a, b, fingerprint)}
    spath, hpath = chunk_paths(out_dir, c)
    atomic_parquet(res.history, hpath, prov)
    atomic_parquet(res.envelopes, envelope_path(out_dir, c), prov)
    atomic_parquet(res.summary, spath, prov)
    rec = chunk_record(out_dir, c, a, b, fingerprint, len(res.history))
    rec.update(res.timings)
    return rec


def _save_chunk(out_dir: Path, res: ChunkResult, manifest: dict, records: dict, fingerprint: str) -> None:
    """Write a chunk's files and record it in the manifest (a whole run: this process alone
    writes the manifest)."""
    records[str(res.index)] = _write_chunk_files(out_dir, res, manifest, fingerprint)
    _write_manifest(out_dir, manifest)


# --------------------------------------------------------------------------- job arrays: --chunks
class ChunkSelectionError(InputError):
    """A ``--chunks`` selection that is malformed or out of range (a bad-input error, worded
    ``--chunks TEXT: expected ...``)."""

    def __init__(self, text: str, expected: str):
        ValueError.__init__(self, f"--chunks {text}: expected {expected}")
        self.file, self.row, self.column, self.expected, self.found = None, None, "--chunks", expected, text


def parse_chunks(text: str, n_chunks: int) -> list[int]:
    """The chunk indices of a ``--chunks`` selection, sorted, each once: a number (``4``), an
    inclusive range (``3-5``) or a comma list of those (``0-2,7``); indices are 0-based, in
    0..n_chunks-1. Raises :class:`ChunkSelectionError` for anything else."""
    form = f"chunk indices in 0..{n_chunks - 1} as a number (4), a range (3-5) or a comma list (0-2,7)"
    picked: set[int] = set()
    for part in str(text).split(","):
        lo, sep, hi = part.strip().partition("-")
        if not lo.strip().isdigit() or (sep and not hi.strip().isdigit()):
            raise ChunkSelectionError(text, form)
        a, b = int(lo), int(hi) if sep else int(lo)
        if a > b:
            raise ChunkSelectionError(text, f"{form}; {part.strip()} is an empty range")
        if b >= n_chunks:
            raise ChunkSelectionError(text, f"{form} (the campaign has {n_chunks} chunk(s))")
        picked.update(range(a, b + 1))
    return sorted(picked)


def format_chunks(chunks) -> str:
    """Chunk indices as a ``--chunks`` selection: [0, 1, 2, 7] -> "0-2,7"."""
    out: list[str] = []
    for c in sorted(set(int(c) for c in chunks)):
        if out and "-" not in out[-1] and int(out[-1]) == c - 1:
            out[-1] = f"{c - 1}-{c}"
        elif out and "-" in out[-1] and int(out[-1].split("-")[1]) == c - 1:
            out[-1] = f"{out[-1].split('-')[0]}-{c}"
        else:
            out.append(str(c))
    return ",".join(out)


@contextlib.contextmanager
def manifest_lock(out_dir: Path):
    """The short exclusive lock (``.lock.d/manifest``, blocking) under which a ``--chunks`` run
    prepares the folder and merges its chunk records into the manifest (read, modify, write)."""
    with storage.file_lock(Path(out_dir) / storage.LOCK_DIR / "manifest"):
        yield


def _claim_path(out_dir: Path, c: int) -> Path:
    """The lock file of chunk c's claim (held by the one process that runs or checks it)."""
    return Path(out_dir) / storage.LOCK_DIR / f"chunk-{c:05d}"


def _merge_records(out_dir: Path, update: dict, drop=()) -> dict:
    """Merge chunk records into the manifest on disk under :func:`manifest_lock`: ``update``
    {chunk: record} is set, the chunks in ``drop`` removed; a manifest that said complete says
    running again when a chunk changed (the combined files must be rebuilt). Returns it."""
    with manifest_lock(out_dir):
        manifest = load_manifest_file(Path(out_dir) / MANIFEST)
        records = manifest.setdefault("chunks", {})
        records.update(update)
        for c in drop:
            records.pop(str(c), None)
        if manifest.get("status") == "complete":
            manifest["status"] = "running"
        _write_manifest(out_dir, manifest)
    return manifest


def _remove_chunk_temporaries(out_dir: Path, c: int) -> None:
    """Delete the temporaries of chunk c's files left by a killed process (call holding its claim:
    no live process writes them)."""
    for table in CHUNK_TABLES:
        p = chunk_file(out_dir, table, c)
        for tmp in p.parent.glob(f".{p.name}.*{storage.TMP_SUFFIX}"):
            with contextlib.suppress(OSError):
                tmp.unlink()


@dataclass
class ChunksRun:
    """What :func:`run_chunks` did. ``chunks``: the selection; ``run``: the chunks it simulated;
    ``found``: already on disk and verified; ``busy``: claimed by another process at the time
    (left to it); ``rejected``: (chunk, reason) found damaged, set aside and run again;
    ``missing``: chunks of the campaign not on disk when it ended; ``finished``: the
    :class:`CampaignRun` when it found every chunk on disk and combined the campaign (None
    otherwise, ``note`` saying why); ``wall_s`` [s]: seconds this call spent."""

    out_dir: Path
    chunks: list
    run: list = field(default_factory=list)
    found: list = field(default_factory=list)
    busy: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    missing: list = field(default_factory=list)
    finished: CampaignRun | None = None
    note: str | None = None
    wall_s: float = 0.0


def run_chunks(
    campaign,
    out_dir,
    chunks,
    backend: str = "taichi",
    arch: str = "cpu",
    show_progress: bool | None = None,
    build_report: bool = True,
    finish: bool = True,
    executor=None,
) -> ChunksRun:
    """Run only the chunks ``chunks`` (indices) of a campaign into ``out_dir`` (``campaign
    --chunks``): one task of a job array, any number of which fill one folder at once; a later
    :func:`run_campaign` on the folder verifies what they saved and finishes.

    Locks (docs/campaigns.md, "Job arrays"): the folder's lock is held shared (storage.FolderLock;
    a whole run, which holds it exclusively, is refused while any ``--chunks`` run holds it, and
    refuses them); the folder is prepared (campaign.toml, members.parquet, manifest, or the
    identity checked) under the short manifest lock, so processes starting together on an empty
    folder write it once; each chunk is claimed (an exclusive non-blocking flock on
    ``.lock.d/chunk-NNNNN``) from its verification to its record, so no two processes write one
    chunk (a chunk claimed elsewhere is skipped: ``busy``); a chunk's files are written as in
    a whole run and its record merged into the manifest under the manifest lock.

    finish: when every chunk of the campaign is on disk at the end, release the shared lock and
    finish the campaign as a plain run would (:func:`run_campaign`: verify, combine, report;
    ``finished``) if the exclusive lock can be had; when another run still holds the folder the
    last one to end does it (``note``). executor: as in :func:`run_campaign` (the claimed
    chunks run on it). Raises ChunkSelectionError for indices out of range.
    """
    out_dir = Path(out_dir)
    n = len(campaign.chunks())
    chunks = sorted({int(c) for c in chunks})
    bad = [c for c in chunks if not 0 <= c < n]
    if not chunks or bad:
        raise ChunkSelectionError(format_chunks(bad) or "(none)", f"chunk indices in 0..{n - 1}")
    if getattr(campaign, "stopping_rule", lambda: None)() is not None:
        raise InputError("a campaign without a [stopping] rule (it decides on the chunks in order)", column="--chunks")
    t_start = time.perf_counter()
    if backend == "taichi":
        _check_arch(arch)
    check_out_dir(campaign, out_dir, backend, arch, shared=True)  # refuse early, before creating anything
    _make_folder(out_dir)
    _warn_if_disk_small(campaign, out_dir)
    result = ChunksRun(out_dir=out_dir, chunks=chunks)
    manifest: dict = {}
    lock = storage.FolderLock(out_dir, f"campaign {campaign.name} --chunks {format_chunks(chunks)}", shared=True)
    lock.acquire()
    try:
        with manifest_lock(out_dir):
            storage.remove_temporaries(out_dir)  # a killed writer's manifest (writers hold this lock)
            manifest = prepare(campaign, out_dir, backend, arch)
        _run_claimed(campaign, out_dir, backend, arch, manifest, result, show_progress, executor)
        records = load_manifest_file(out_dir / MANIFEST).get("chunks", {})
        result.missing = [c for c in range(n) if str(c) not in records or not chunk_paths(out_dir, c)[0].exists()]
    except storage.StorageError as exc:
        raise _with_space_needed(exc, manifest.get("chunks", {}), n) from None
    finally:
        lock.release()
    if finish and not result.missing:
        try:
            result.finished = run_campaign(campaign, out_dir, backend, arch, show_progress, build_report)
        except storage.FolderBusy as exc:
            result.note = f"every chunk is on disk; the run that still holds the folder combines them ({exc})"
            log.info(result.note)
    elif not result.missing:
        result.note = "every chunk is on disk; run the campaign without --chunks to combine them"
    result.wall_s = time.perf_counter() - t_start
    return result


def _run_claimed(campaign, out_dir, backend, arch, manifest, result: ChunksRun, show_progress, executor) -> None:
    """The work of :func:`run_chunks` under the shared folder lock: claim each selected chunk,
    verify it, run it if needed, save it and merge its record (``result`` filled in)."""
    fingerprint = manifest["identity"]["fingerprint"]
    ranges = {c: (sl.start, sl.stop) for c, sl in enumerate(campaign.chunks())}
    members = sum(ranges[c][1] - ranges[c][0] for c in result.chunks)
    progress = Progress(campaign.name, members, len(result.chunks), show=show_progress)

    def claim(c: int, stack: contextlib.ExitStack) -> bool:
        """Claim chunk c (held until ``stack`` closes) and verify it; True when it must be run."""
        if not stack.enter_context(storage.file_lock(_claim_path(out_dir, c), blocking=False)):
            result.busy.append(c)
            log.info("chunk %d is being run by another process: left to it", c)
            return False
        _remove_chunk_temporaries(out_dir, c)
        a, b = ranges[c]
        records = load_manifest_file(out_dir / MANIFEST).get("chunks", {})
        state, reason, changed = _check_chunk(out_dir, c, a, b, records, fingerprint)
        if changed:  # recorded (an unrecorded intact chunk) or dropped (damaged, or gone)
            rec = records.get(str(c))
            _merge_records(out_dir, {} if rec is None else {str(c): rec}, [c] if rec is None else [])
        if state == "ok":
            result.found.append(c)
            progress.skip(b - a, 1)
            return False
        if state == "rejected":
            result.rejected.append((c, str(reason)))
        return True

    def save(res: ChunkResult) -> None:
        _merge_records(out_dir, {str(res.index): _write_chunk_files(out_dir, res, manifest, fingerprint)})
        progress.end_chunk(res.timings["wall_s"])
        result.run.append(res.index)

    try:
        if executor is None:
            for c in result.chunks:
                with contextlib.ExitStack() as stack:  # one claim at a time: overlapping selections share the work
                    if not claim(c, stack):
                        continue
                    compiling = backend == "taichi" and arch not in _SESSIONS
                    if compiling:
                        log.info(compile_message())
                    a, b = ranges[c]
                    progress.start_chunk(c, a, b, compiling=compiling)

                    def on_window(k, n_steps, _m=b - a):
                        progress.update(_m * k / n_steps)

                    save(run_chunk(campaign, c, backend, arch, progress=on_window))
        else:
            with contextlib.ExitStack() as stack:
                todo = [c for c in result.chunks if claim(c, stack)]  # all claimed before any runs
                for res in executor_results(executor, campaign, todo, backend, arch):
                    progress.start_chunk(res.index, *res.members)
                    save(res)
    finally:
        progress.close()


def _with_space_needed(exc: storage.StorageError, records: dict, n_chunks: int) -> storage.StorageError:
    """A full-disk error with the space the rest of the campaign needs (from the chunks saved so
    far: their mean size times the chunks left, and the combined files as large again)."""
    import errno

    if exc.errno not in (errno.ENOSPC, errno.EDQUOT) or not records:
        return exc
    sizes = [r.get("summary_bytes", 0) + r.get("history_bytes", 0) for r in records.values()]
    need = sum(sizes) / len(sizes) * (n_chunks - len(records)) + sum(sizes) / len(sizes) * n_chunks
    from taichi_launch.batch.limits import fmt_bytes

    more = f": the rest of the campaign needs about {fmt_bytes(need)}; free some space"
    text = str(exc).replace(": free some space", more, 1)
    return storage.StorageError(text, exc.file, exc.errno)


def combined_frames(out_dir: Path, n_chunks: int, n_members: int | None = None, held=None):
    """The results of chunks 0..n_chunks-1 concatenated: (summary, history, envelopes), envelopes
    None where a chunk of an older version has none. Each chunk's frames come from ``held``
    (index -> ChunkResult computed here and not yet written) or from its files.
    n_members: the combined summary must hold members 0..n_members-1 in order, once each."""
    held = held or {}

    def part(c: int, k: int):
        if c in held:
            return (held[c].summary, held[c].history, held[c].envelopes)[k]
        path = (*chunk_paths(out_dir, c), envelope_path(out_dir, c))[k]
        return pd.read_parquet(path) if k < 2 or path.exists() else None

    summary = pd.concat([part(c, 0) for c in range(n_chunks)], ignore_index=True)
    if n_members is not None and not np.array_equal(summary["member"].to_numpy(), np.arange(n_members)):
        raise InputError(
            f"the chunks of {out_dir} to hold members 0..{n_members - 1} once each; run the same command "
            "again (it verifies and redoes chunks), or --force to start afresh",
            file=out_dir / "chunks",
        )
    hparts = [h for h in (part(c, 1) for c in range(n_chunks)) if len(h)]
    history = pd.concat(hparts, ignore_index=True) if hparts else pd.DataFrame()
    eparts = [part(c, 2) for c in range(n_chunks)]
    envelopes = pd.concat(eparts, ignore_index=True) if all(e is not None for e in eparts) else None
    return summary, history, envelopes


def combined_tables(summary, history, envelopes, prov: dict | None) -> dict:
    """{file name: pyarrow Table} of the combined files (export.parquet_table: units and
    provenance in their metadata); envelopes.parquet only where envelopes is not None."""
    from taichi_launch.analysis import export

    frames = {"summary.parquet": summary, "history.parquet": history, "envelopes.parquet": envelopes}
    return {name: export.parquet_table(df, prov) for name, df in frames.items() if df is not None}


def write_combined(out_dir: Path, tables: dict) -> dict:
    """Write the combined files (combined_tables) atomically; returns the manifest's ``combined``
    record: {name: {bytes, sha256}} of summary.parquet and history.parquet."""
    for name, table in tables.items():
        atomic_table(table, out_dir / name)
    if "envelopes.parquet" not in tables:
        log.warning("%s: chunks without binned envelopes (an older version); the report shows none", out_dir)
    names = [n for n in ("summary.parquet", "history.parquet", "envelopes.parquet") if n in tables]
    return {name: _file_record(out_dir / name) for name in names}


def _remove_report_stages(out_dir: Path) -> None:
    """Remove the staging folders of reports interrupted by a killed process."""
    with contextlib.suppress(OSError):
        for p in Path(out_dir).iterdir():
            if p.name.startswith(REPORT_STAGE) and p.is_dir():
                shutil.rmtree(p, ignore_errors=True)


def make_report(out_dir: Path, summary=None, history=None, manifest=None):
    """(Re)build the report of a complete campaign folder from its saved results, with the
    folder locked (a campaign running on it: storage.FolderBusy). Returns (html, md) paths."""
    out_dir = Path(out_dir)
    if manifest is None:
        manifest = read_manifest(out_dir, complete=True)
    with storage.FolderLock(out_dir, "report"):
        check_verified(out_dir, manifest)  # the report only from verified files (issue 31)
        _remove_report_stages(out_dir)
        if summary is None:
            summary = _read_parquet(out_dir / "summary.parquet")
        if history is None:
            history = _read_parquet(out_dir / "history.parquet")
        return write_report(out_dir, summary, history, manifest)


def write_report(
    out_dir: Path, summary, history, manifest, envelopes=..., before_moves=None, campaign=None
) -> tuple[Path, Path]:
    """Build the report into a staging folder inside ``out_dir`` and move each file into place
    (fsynced, renamed: atomic per file), the figures and tables first and report.md and
    report.html last, so a failure (a full disk) leaves the previous report's files whole and no
    truncated file. Call with the folder locked. Returns (html, md) paths.

    envelopes: the binned envelopes (None: none), by default read from envelopes.parquet;
    before_moves: called once the report is built in its staging folder, before any of its
    files is moved into place (the campaign waits there for its result files, written
    meanwhile: a failure of theirs leaves no new report); campaign: the folder's Campaign where
    the caller holds it (a run), else flight_info loads it from the folder."""
    from taichi_launch.analysis import plots, report

    out_dir = Path(out_dir)
    info = {
        "name": manifest["campaign"],
        "kind": manifest["kind"],
        "dispersed": manifest.get("dispersed", []),
        "backend": manifest["identity"]["backend"],
        "arch": manifest["identity"]["arch"],
        "n_members": (manifest.get("stopped") or {}).get("members", manifest["identity"]["n_members"]),
        "stopped": manifest.get("stopped"),
        "wall_s": manifest.get("wall_s_chunks"),
        "versions": manifest.get("versions", {}),
        **flight_info(out_dir, history, campaign),  # issue 26: the kind of flight and its products
    }
    stage = out_dir / f"{REPORT_STAGE}{os.getpid()}"
    try:
        shutil.rmtree(stage, ignore_errors=True)
        stage.mkdir()
        if (out_dir / "campaign.toml").is_file():  # the provenance the report reads
            shutil.copyfile(out_dir / "campaign.toml", stage / "campaign.toml")
        # the manifest as it stands now (a stopping rule's verdict is in it before it is on disk)
        (stage / MANIFEST).write_text(json.dumps(manifest, indent=2), encoding="utf-8")
        if envelopes is ...:
            epath = out_dir / "envelopes.parquet"
            envelopes = pd.read_parquet(epath) if epath.exists() else None
        html, md = report.build_report(
            summary, history, info, stage, envelopes=envelopes, figure_workers=plots.default_workers()
        )
        if before_moves is not None:
            before_moves()
        moves = [p for sub in ("figures", "tables") if (stage / sub).is_dir() for p in sorted((stage / sub).iterdir())]
        moves += [stage / Path(md).name, stage / Path(html).name]
        for p in moves:
            if not p.is_file():
                continue
            with open(p, "rb+") as fh:
                os.fsync(fh.fileno())
            dest = out_dir / p.relative_to(stage)
            dest.parent.mkdir(exist_ok=True)
            os.replace(p, dest)
        if (out_dir / "figures").is_dir():
            report.remove_stale_figures(out_dir / "figures", {p.name for p in moves if p.parent.name == "figures"})
        for sub in ("figures", "tables"):
            if (out_dir / sub).is_dir():
                storage.fsync_dir(out_dir / sub)
        storage.fsync_dir(out_dir)
    except OSError as exc:
        raise storage.io_error(exc, exc.filename or out_dir) from None  # the folder written to
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out_dir / Path(html).name, out_dir / Path(md).name


def flight_info(out_dir: Path, history, campaign=None) -> dict:
    """The report's flight entries of a campaign folder (issue 26): ``flight_kind``
    (system.flight_kind of the System of the folder's campaign.toml, nominal member) and, for an
    unguided flight with saved histories, ``static_margin`` (stability.static_margin_history of
    them; None for a staged vehicle). {} with a logged warning when the folder's campaign cannot
    be loaded (data files moved): the report then shows the loads products alone.

    campaign: the folder's Campaign, where the caller holds it (a run: not loaded and checked
    again, its vehicle read and its members checked a second time), else loaded from the folder.
    """
    from taichi_launch.analysis import stability
    from taichi_launch.core import system as S

    try:
        sys_ = nominal_system(campaign if campaign is not None else load_folder_campaign(out_dir))
    except (InputError, OSError, ValueError) as exc:
        log.warning("the flight products are left out of the report: the campaign of %s: %s", out_dir, exc)
        return {}
    kind = S.flight_kind(sys_)
    margin = None
    if kind == "unguided" and history is not None and len(history) and not sys_.vehicle.staged:
        margin = stability.static_margin_history(sys_, history)
    return {"flight_kind": kind, "static_margin": margin}
