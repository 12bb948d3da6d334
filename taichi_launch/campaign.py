"""Running a campaign: chunks saved atomically, resume, manifest, replay of one member.

Output folder layout (``reports/<campaign>/`` by default)::

    campaign.toml        the campaign as run (overrides applied, absolute paths)
    manifest.json        fingerprint, versions, backend, arch, chunking, timings, status
    members.parquet      per-member inputs (seed and every dispersed scalar), all members
    chunks/summary-NNNNN.parquet, chunks/history-NNNNN.parquet,
    chunks/envelopes-NNNNN.parquet                               one set per finished chunk
    summary.parquet, history.parquet, envelopes.parquet          all chunks, once complete
    report.html, report.md, figures/                             the report

Each chunk's files are written to a temporary name and renamed (atomic on POSIX), history
first and summary last, so a chunk counts as done only when its summary exists: a campaign
killed at any moment loses at most the chunk in flight, and the same command resumes it.
Resuming into a folder made by another campaign, other options or another backend is refused
(``--force`` starts it afresh; without ``--out`` the CLI picks ``reports/<name>-<hash>``, see
:func:`default_out_dir`); a complete folder is not run again, its report is rebuilt.
Messages go to the ``taichi_launch.campaign`` logger; :class:`Progress` counts members and
chunks, its rate excluding the kernel compile.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch import __version__
from taichi_launch.errors import InputError

MANIFEST = "manifest.json"
#: Progress updates wanted per chunk on the Taichi backend (the kernel runs in windows of
#: steps between which progress is reported; see kernels.backend.Session.window_samples).
UPDATES_PER_CHUNK = 20

log = logging.getLogger("taichi_launch.campaign")


class CampaignMismatch(InputError):
    """The output folder belongs to a different campaign, options or backend (a bad-input error)."""

    def __init__(self, message: str, out_dir: Path):
        ValueError.__init__(self, message)
        self.file, self.row, self.column, self.expected, self.found = str(out_dir), None, None, message, None


@dataclass
class CampaignRun:
    """A finished campaign: its folder, the combined tables and the manifest.

    ``already_complete``: the folder was complete before this call (nothing was simulated,
    the report was rebuilt); ``chunks_run`` / ``chunks_skipped``: chunks simulated by this call
    and chunks found on disk; ``wall_s``: seconds this call spent (run and report).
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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_parquet(df: pd.DataFrame, path: Path, provenance: dict | None = None) -> None:
    """Write a DataFrame as Parquet atomically (write then rename), with the units of its columns
    and the campaign's provenance as schema metadata (export.write_parquet)."""
    from taichi_launch import export

    tmp = path.with_name(path.name + ".tmp")
    export.write_parquet(df, tmp, provenance)
    os.replace(tmp, path)


def provenance(manifest: dict) -> dict:
    """The provenance written into every Parquet file of a campaign folder (from its manifest)."""
    ident = manifest.get("identity", {})
    return {
        "campaign": manifest.get("campaign"),
        "kind": manifest.get("kind"),
        "fingerprint": ident.get("fingerprint"),
        "backend": ident.get("backend"),
        "arch": ident.get("arch"),
        "members": ident.get("n_members"),
        "version": manifest.get("versions", {}).get("taichi_launch"),
        "git_commit": manifest.get("git_commit"),
        "command": manifest.get("command"),
        "created": manifest.get("created"),
        "source": manifest.get("source"),
        "overrides": manifest.get("overrides"),
        "setup": manifest.get("setup"),
    }


def _versions() -> dict:
    import numpy
    import pandas
    import taichi

    return {
        "taichi_launch": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "pandas": pandas.__version__,
        "taichi": taichi.__version__,
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }


def identity(campaign, backend: str, arch: str) -> dict:
    """What must match for a folder to be resumed: fingerprint, backend, arch, chunking."""
    return {
        "fingerprint": campaign.fingerprint(),
        "backend": backend,
        "arch": arch if backend == "taichi" else "cpu",
        "chunk_size": int(campaign.chunk_size),
        "n_members": int(campaign.n_members),
    }


def identity_differences(out_dir: Path, ident: dict) -> dict:
    """{key: (folder's value, this run's value)} of the identity keys that differ; {} if they
    all match or the folder has no manifest."""
    mpath = Path(out_dir) / MANIFEST
    if not mpath.exists():
        return {}
    saved = json.loads(mpath.read_text()).get("identity", {})
    return {k: (saved.get(k), v) for k, v in ident.items() if saved.get(k) != v}


def _is_campaign_folder_or_empty(out_dir: Path) -> bool:
    return not out_dir.exists() or (out_dir / MANIFEST).exists() or not any(out_dir.iterdir())


def default_out_dir(campaign, base: Path, backend: str, arch: str) -> tuple[Path, str | None]:
    """The output folder when none is given: ``base/<name>``, unless that folder holds another
    campaign or other options; then ``base/<name>-<8 hex digits of this run's identity>``, the
    same folder for the same options (so a rerun resumes there). Returns (folder, note), the
    note saying why the suffixed folder was chosen (None otherwise).
    """
    plain = Path(base) / campaign.name
    ident = identity(campaign, backend, arch)
    if not plain.exists() or (not identity_differences(plain, ident) and _is_campaign_folder_or_empty(plain)):
        return plain, None
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:8]
    other = Path(base) / f"{campaign.name}-{digest}"
    why = ", ".join(identity_differences(plain, ident)) or "files of something else"
    return other, (
        f"{plain} holds another campaign or other options (differs in: {why}); "
        f"using {other} (--out DIR to choose a folder, --force to start {plain} afresh)"
    )


def clear_folder(out_dir: Path) -> None:
    """Delete a campaign folder's contents (``--force``). Refuses a non-empty folder that is not
    a campaign folder (no manifest.json), so that a mistyped --out cannot delete other files."""
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return
    if not _is_campaign_folder_or_empty(out_dir):
        raise InputError(
            f"an empty folder or a campaign folder (with {MANIFEST}) for --force to "
            "start afresh; refusing to delete the files of another folder",
            file=out_dir,
        )
    for child in out_dir.iterdir():
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()


def check_out_dir(campaign, out_dir: Path, backend: str, arch: str) -> None:
    """Refuse a folder this run cannot use: CampaignMismatch when it holds another campaign,
    other options or another backend, or is a non-empty folder without a manifest."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not _is_campaign_folder_or_empty(out_dir):
        raise CampaignMismatch(
            f"{out_dir}: expected an empty folder or a campaign folder (with "
            f"{MANIFEST}); it holds other files: use another --out folder",
            out_dir,
        )
    diff = identity_differences(out_dir, identity(campaign, backend, arch))
    if diff:
        lines = "; ".join(f"{k}: folder has {a!r}, this run has {b!r}" for k, (a, b) in diff.items())
        raise CampaignMismatch(
            f"{out_dir} holds results of a different campaign or options "
            f"({lines}); use another --out folder, or --force to start "
            "this one afresh",
            out_dir,
        )


def _git_commit() -> str | None:
    """HEAD of the checkout the package runs from (with "-dirty" for local changes); None outside git."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "") if head else None


def prepare(campaign, out_dir: Path, backend: str, arch: str) -> dict:
    """Create the folder (or check it for a resume, :func:`check_out_dir`). Returns the manifest."""
    check_out_dir(campaign, out_dir, backend, arch)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "chunks").mkdir(exist_ok=True)
    ident = identity(campaign, backend, arch)
    mpath = out_dir / MANIFEST
    if mpath.exists():
        return json.loads(mpath.read_text())
    manifest = {
        "campaign": campaign.name,
        "kind": campaign.kind,
        "identity": ident,
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "status": "running",
        "chunks": {},
        "dispersed": list(campaign.dispersed()),
        "source": str(campaign.source_path),
        "overrides": list(campaign.overrides),
        "command": list(sys.argv),
        "git_commit": _git_commit(),
        # the physical setup as run (also in campaign.toml): recorded in every output file
        "setup": {k: campaign.config[k] for k in ("earth", "environment", "turbulence", "simulation", "window")},
    }
    atomic_write_bytes(out_dir / "campaign.toml", campaign.resolved_toml().encode())
    members = campaign.members()
    df = pd.DataFrame(members.to_dict())
    df.insert(0, "member", np.arange(members.n))
    atomic_parquet(df, out_dir / "members.parquet", provenance(manifest))
    atomic_write_bytes(mpath, json.dumps(manifest, indent=2).encode())
    return manifest


def compile_message() -> str:
    """What to say before the first kernel launch, worded after the state of Taichi's cache."""
    try:
        import taichi as ti

        cache = Path(ti.lang.impl.current_cfg().offline_cache_file_path)
        cold = not any(cache.glob("*.tic")) if cache.is_dir() else True
    except Exception:  # noqa: BLE001 - the message only; never fail a run over it
        cache, cold = None, False
    if cold:
        return "compiling the kernel (first run only, about 30 s)..."
    return (
        "compiling the kernel (about 30 s for a kernel structure run for the first time on "
        f"this machine, a few seconds when Taichi's offline cache in {cache} holds it)..."
    )


def _window_samples(setup) -> int:
    """History samples per kernel window so that a chunk reports ~UPDATES_PER_CHUNK times."""
    from taichi_launch.kernels.backend import WINDOW_SAMPLES

    n_samples = (setup.n_steps - 1) // setup.decimation + 1
    return int(min(WINDOW_SAMPLES, max(1, math.ceil(n_samples / UPDATES_PER_CHUNK))))


def run_campaign(
    campaign,
    out_dir,
    backend: str = "taichi",
    arch: str = "cpu",
    show_progress: bool | None = None,
    build_report: bool = True,
    force: bool = False,
) -> CampaignRun:
    """Run (or resume) a campaign into ``out_dir``; returns the combined results.

    show_progress: a progress bar on stderr (None: when stderr is a terminal and INFO is
    logged; without the bar each finished chunk is logged at INFO). force: delete the folder's
    contents first (see :func:`clear_folder`). A folder that is already complete is not run
    again: its saved results are read and the report rebuilt (``already_complete``).
    Messages go to the ``taichi_launch.campaign`` logger.
    """
    from taichi_launch import api

    out_dir = Path(out_dir)
    t_start = time.perf_counter()
    if force:
        clear_folder(out_dir)
    manifest = prepare(campaign, out_dir, backend, arch)
    members = campaign.members()
    chunks = [(c, sl.start, sl.stop) for c, sl in enumerate(campaign.chunks())]
    if manifest.get("status") == "complete" and (out_dir / "summary.parquet").exists():
        log.info("%s: complete (%d members, finished earlier), rebuilding the report", out_dir, members.n)
        summary = pd.read_parquet(out_dir / "summary.parquet")
        history = pd.read_parquet(out_dir / "history.parquet")
        if build_report:
            make_report(out_dir, summary, history, manifest)
        return CampaignRun(
            out_dir=out_dir,
            summary=summary,
            history=history,
            manifest=manifest,
            already_complete=True,
            chunks_skipped=len(chunks),
            wall_s=time.perf_counter() - t_start,
        )
    done = [(c, a, b) for c, a, b in chunks if (out_dir / "chunks" / f"summary-{c:05d}.parquet").exists()]
    if done:
        log.info(
            "resuming: %d of %d chunks (%d members) already on disk",
            len(done),
            len(chunks),
            sum(b - a for _, a, b in done),
        )
    session = None
    progress = Progress(campaign.name, members.n, len(chunks), show=show_progress)
    progress.skip(sum(b - a for _, a, b in done), len(done))
    n_run = 0
    for c, a, b in chunks:
        spath = out_dir / "chunks" / f"summary-{c:05d}.parquet"
        if spath.exists():
            continue
        setup = campaign.chunk_setup(slice(a, b))  # its members keep their global numbers
        compiling = False
        if backend == "taichi" and session is None:
            from taichi_launch.kernels.backend import Session

            session = Session(arch, window_samples=_window_samples(setup))
            compiling = True
            log.info(compile_message())
        progress.start_chunk(c, a, b, compiling=compiling)

        def on_window(k, n_steps, _m=b - a):
            progress.update(_m * k / n_steps)

        t0 = time.perf_counter()
        res = api.run(setup, backend=backend, arch=arch, progress=on_window, session=session)
        wall = time.perf_counter() - t0
        atomic_parquet(res.history, out_dir / "chunks" / f"history-{c:05d}.parquet", provenance(manifest))
        atomic_parquet(res.envelopes, out_dir / "chunks" / f"envelopes-{c:05d}.parquet", provenance(manifest))
        atomic_parquet(res.summary, spath, provenance(manifest))
        timing = {"members": b - a, "wall_s": wall}
        if session is not None:
            timing.update({k: float(v) for k, v in session.timings.items()})
        manifest["chunks"][str(c)] = timing
        atomic_write_bytes(out_dir / MANIFEST, json.dumps(manifest, indent=2).encode())
        progress.end_chunk(wall)
        n_run += 1
    progress.close()
    summary, history = combine(out_dir, len(chunks), provenance(manifest))
    manifest["status"] = "complete"
    manifest["wall_s_this_invocation"] = time.perf_counter() - t_start
    manifest["wall_s_chunks"] = sum(v["wall_s"] for v in manifest["chunks"].values())
    atomic_write_bytes(out_dir / MANIFEST, json.dumps(manifest, indent=2).encode())
    if build_report:
        make_report(out_dir, summary, history, manifest)
    return CampaignRun(
        out_dir=out_dir,
        summary=summary,
        history=history,
        manifest=manifest,
        chunks_run=n_run,
        chunks_skipped=len(done),
        wall_s=time.perf_counter() - t_start,
    )


def combine(out_dir: Path, n_chunks: int, prov: dict | None = None):
    """Concatenate the chunk files into summary.parquet and history.parquet (atomically)."""
    parts = [pd.read_parquet(out_dir / "chunks" / f"summary-{c:05d}.parquet") for c in range(n_chunks)]
    summary = pd.concat(parts, ignore_index=True)
    hparts = [pd.read_parquet(out_dir / "chunks" / f"history-{c:05d}.parquet") for c in range(n_chunks)]
    hparts = [h for h in hparts if len(h)]
    history = pd.concat(hparts, ignore_index=True) if hparts else pd.DataFrame()
    atomic_parquet(summary, out_dir / "summary.parquet", prov)
    atomic_parquet(history, out_dir / "history.parquet", prov)
    eparts = [pd.read_parquet(out_dir / "chunks" / f"envelopes-{c:05d}.parquet") for c in range(n_chunks)]
    atomic_parquet(pd.concat(eparts, ignore_index=True), out_dir / "envelopes.parquet", prov)
    return summary, history


def make_report(out_dir: Path, summary=None, history=None, manifest=None):
    """(Re)build the report of a campaign folder from its saved results."""
    from taichi_launch import report

    out_dir = Path(out_dir)
    if manifest is None:
        manifest = read_manifest(out_dir, complete=True)
    if summary is None:
        summary = pd.read_parquet(out_dir / "summary.parquet")
    if history is None:
        history = pd.read_parquet(out_dir / "history.parquet")
    info = {
        "name": manifest["campaign"],
        "kind": manifest["kind"],
        "dispersed": manifest.get("dispersed", []),
        "backend": manifest["identity"]["backend"],
        "arch": manifest["identity"]["arch"],
        "n_members": manifest["identity"]["n_members"],
        "wall_s": manifest.get("wall_s_chunks"),
        "versions": manifest.get("versions", {}),
    }
    epath = out_dir / "envelopes.parquet"
    envelopes = pd.read_parquet(epath) if epath.exists() else None
    return report.build_report(summary, history, info, out_dir, envelopes=envelopes)


def read_manifest(out_dir, complete: bool = False) -> dict:
    """The manifest of a campaign folder. Raises InputError when ``out_dir`` is not a campaign
    folder, or (``complete``) when its campaign has not finished."""
    out_dir = Path(out_dir)
    mpath = out_dir / MANIFEST
    if not mpath.is_file():
        raise InputError(f"a campaign output folder (with {MANIFEST}, made by `taichi-launch campaign`)", file=out_dir)
    manifest = json.loads(mpath.read_text())
    if complete and manifest.get("status") != "complete":
        raise InputError(
            "a complete campaign; run the campaign command again to resume it",
            file=out_dir,
            found=manifest.get("status"),
        )
    return manifest


def load_folder_campaign(out_dir: Path):
    """The Campaign saved in a result folder (its campaign.toml, as run)."""
    from taichi_launch.campaign_config import load_campaign

    return load_campaign(Path(out_dir) / "campaign.toml")


@dataclass
class Replay:
    """One member re-run alone: the saved and replayed summary rows, the replayed history
    (every sample, SI units), the largest relative difference over the numeric summary
    columns, the campaign backend and the tolerance that applies to it."""

    member: int
    saved: pd.Series
    new: pd.Series
    history: pd.DataFrame
    worst: float
    backend: str
    tolerance: float


def replay_member(out_dir, member: int) -> Replay:
    """Re-run one member of a campaign folder alone on the numpy reference, recording its history.

    The comparison covers every numeric summary column; the difference is relative to
    max(|saved|, 1e-300), with columns that are exactly equal counting 0. Tolerance: 0 for a
    numpy campaign (bit for bit), 1e-9 for a kernel one. Raises InputError for a folder that is
    not a campaign folder or a member out of range.
    """
    from taichi_launch import api

    out_dir = Path(out_dir)
    manifest = read_manifest(out_dir)
    campaign = load_folder_campaign(out_dir)
    n = manifest["identity"]["n_members"]
    if not 0 <= member < n:
        raise InputError(
            f"a member in 0..{n - 1} (the campaign has {n} members)", file=out_dir, column="--member", found=member
        )
    chunk = manifest["identity"]["chunk_size"]
    spath = out_dir / "chunks" / f"summary-{member // chunk:05d}.parquet"
    if not spath.is_file():
        raise InputError(
            f"a finished chunk holding member {member}; run the campaign command again to resume it", file=spath
        )
    saved = pd.read_parquet(spath)
    saved = saved[saved["member"] == member].iloc[0]
    one = campaign.members().take(np.array([member]))
    res = api.run(campaign.setup(one, np.array([0])), backend="numpy")
    new = res.summary.iloc[0].copy()  # the member keeps its global number
    history = res.history.copy()
    worst = 0.0
    for col in saved.index:
        a, b = saved[col], new[col]
        if isinstance(a, str) or isinstance(b, str):
            if a != b:
                worst = np.inf
            continue
        a, b = float(a), float(b)
        if a == b or (np.isnan(a) and np.isnan(b)):
            continue
        worst = max(worst, abs(a - b) / max(abs(a), 1e-300))
    backend = manifest["identity"]["backend"]
    return Replay(
        member=member,
        saved=saved,
        new=new,
        history=history,
        worst=worst,
        backend=backend,
        tolerance=0.0 if backend == "numpy" else 1e-9,
    )


def replay(out_dir, member: int):
    """Re-run one member alone on the numpy reference; returns (saved row, replayed row, max rel diff).

    See :func:`replay_member` (which also returns the replayed history).
    """
    r = replay_member(out_dir, member)
    return r.saved, r.new, r.worst


def _fmt_duration(s: float | None) -> str:
    """Seconds as "42 s", "3 min 05 s" or "1 h 02 min"; "?" when unknown."""
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


def _fmt_rate(rate: float) -> str:
    """A rate in members/s with 3 significant digits ("0.52 members/s", "1,230 members/s")."""
    return f"{rate:,.0f} members/s" if rate >= 100 else f"{rate:.3g} members/s"


class Progress:
    """Campaign progress counted in members and chunks.

    The rate [members/s] and the remaining time count only the time after the kernel compile:
    the clock starts at the first progress report of the chunk that compiles (its first kernel
    window includes the JIT compile) and starts again at the first report of the next chunk
    (the end of the compiling chunk also compiles the small copy-out kernels); until the new
    start has data the previous estimate is shown. So a 30 s compile does not make the rate
    or the remaining time wrong. Shown as
    a tqdm bar on stderr when ``show`` (None: stderr is a terminal and INFO is logged);
    otherwise each finished chunk is logged at INFO. ``clock``: the time source (seconds).
    """

    def __init__(self, name: str, n_members: int, n_chunks: int, show: bool | None = None, clock=time.perf_counter):
        self.name, self.n_members, self.n_chunks = name, int(n_members), int(n_chunks)
        self.clock = clock
        self.done = 0.0  # members finished, fractional within the running chunk
        self.chunks_done = 0
        self._chunk: tuple[int, int, int] | None = None  # (c, a, b) of the running chunk
        self._chunk_base = 0.0  # members done before the running chunk
        self._mark: tuple[float, float] | None = None  # (time, members done): rate measured from
        self._compiling = False
        self._remark = False  # restart the rate at the next report (after a compile)
        self._compiled_chunk: tuple[int, int, int] | None = None
        self._rate_at_update: float | None = None
        self._last_rate: float | None = None  # the estimate before the latest restart
        if show is None:
            show = sys.stderr.isatty() and log.isEnabledFor(logging.INFO)
        self._bar = None
        if show:
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.n_members,
                desc=name,
                unit="member",
                dynamic_ncols=True,
                file=sys.stderr,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total_fmt} members [{elapsed}]{postfix}",
            )

    def skip(self, members: int, chunks: int) -> None:
        """Count chunks found on disk (a resume) as done, outside the rate."""
        self.done += members
        self.chunks_done += chunks
        self._refresh()

    def start_chunk(self, c: int, a: int, b: int, compiling: bool = False) -> None:
        """Chunk c (members a..b-1) starts; ``compiling``: its first window compiles the kernel."""
        after_compile = self._chunk is not None and self._compiled_chunk == self._chunk
        self._chunk, self._chunk_base, self._compiling = (c, a, b), self.done, compiling
        self._chunk_t0 = self.clock()
        if compiling:
            self._compiled_chunk = self._chunk
        elif after_compile:
            self._remark, self._mark, self._last_rate = True, None, self._rate_at_update
        elif self._mark is None:
            self._mark = (self.clock(), self.done)
        self._refresh()

    def update(self, members_in_chunk: float) -> None:
        """Members of the running chunk done so far (fractional: steps done / steps)."""
        self.done = self._chunk_base + members_in_chunk
        if self._compiling:
            log.info("kernel ready: compiled and first steps run in %.1f s", self.clock() - self._chunk_t0)
        if self._compiling or self._remark:
            self._compiling = self._remark = False
            self._mark = (self.clock(), self.done)
        self._rate_at_update = self.rate()
        self._refresh()

    def end_chunk(self, wall_s: float) -> None:
        """The running chunk is saved; wall_s [s] its run time."""
        assert self._chunk is not None
        c, a, b = self._chunk
        self.done = self._chunk_base + (b - a)
        self.chunks_done += 1
        self._refresh()
        if self._bar is None:
            rate = self.rate()
            log.info(
                "chunk %d/%d (members %d-%d) done in %.1f s; %d/%d members, %s, %s left",
                self.chunks_done,
                self.n_chunks,
                a,
                b - 1,
                wall_s,
                round(self.done),
                self.n_members,
                "rate n/a" if rate is None else _fmt_rate(rate),
                _fmt_duration(self.remaining_s()),
            )

    def rate(self) -> float | None:
        """Members per second since the compile ended (None until measurable)."""
        if self._mark is None:
            return self._last_rate
        dt, dn = self.clock() - self._mark[0], self.done - self._mark[1]
        return dn / dt if dt > 0 and dn > 0 else self._last_rate

    def remaining_s(self) -> float | None:
        """Seconds left at the current rate (None while unknown)."""
        rate = self.rate()
        return None if rate is None else (self.n_members - self.done) / rate

    def _refresh(self) -> None:
        if self._bar is None:
            return
        self._bar.n = min(self.done, self.n_members)
        chunk = min(self.chunks_done + 1, self.n_chunks)
        if self._compiling:
            tail = "compiling the kernel"
        else:
            rate = self.rate()
            tail = (
                "measuring the rate" if rate is None else f"{_fmt_rate(rate)}, {_fmt_duration(self.remaining_s())} left"
            )
        self._bar.set_postfix_str(f"chunk {chunk}/{self.n_chunks}, {tail}", refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        """Close the bar (if any)."""
        if self._bar is not None:
            self._bar.close()
