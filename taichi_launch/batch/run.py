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
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import platform
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from taichi_launch import __version__
from taichi_launch.batch import storage
from taichi_launch.errors import InputError

MANIFEST = "manifest.json"
#: The marker of a manifest this program wrote (issue 31): ``"tool"`` and ``"format"`` (the
#: folder layout's version). A folder is a campaign folder only by it (older folders: by their
#: identity's fingerprint and the versions' taichi_launch entry); --force deletes only what its
#: own layout names in a folder that carries it.
TOOL = "taichi-launch"
MANIFEST_FORMAT = 2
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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (storage.atomic_write_bytes: a temporary
    file of a unique name, fsync, rename, fsync of the folder)."""
    storage.atomic_write_bytes(path, data)


def atomic_parquet(df: pd.DataFrame, path: Path, provenance: dict | None = None) -> None:
    """Write a DataFrame as Parquet atomically and durably, with the units of its columns and
    the campaign's provenance as schema metadata (export.parquet_table)."""
    from taichi_launch.analysis import export

    atomic_table(export.parquet_table(df, provenance), path)


def atomic_table(table, path: Path) -> None:
    """Write a pyarrow Table (export.parquet_table: units and provenance in its metadata) as
    Parquet atomically and durably."""
    import pyarrow.parquet as pq

    with storage.atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _write_manifest(out_dir: Path, manifest: dict) -> None:
    storage.atomic_write_bytes(Path(out_dir) / MANIFEST, json.dumps(manifest, indent=2).encode())


def load_manifest_file(path: Path) -> dict:
    """A manifest.json read and parsed; InputError naming the file when it is unreadable or not
    a JSON object (a damaged manifest: the folder cannot be trusted)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise storage.io_error(exc, path, resume=False) from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(
            f"a readable campaign manifest (JSON; it is damaged: {' '.join(str(exc).split())}); "
            "start the folder afresh with --force, or use another --out folder",
            file=path,
        ) from None
    if not isinstance(data, dict) or not isinstance(data.get("identity", {}), dict):
        raise InputError(
            "a campaign manifest (a JSON object with 'identity'); start the folder afresh with --force", file=path
        )
    check_manifest_structure(data, path)
    return data


def is_own_manifest(data) -> bool:
    """True for a manifest this program wrote: its marker (``tool``), or, in a folder of an older
    version, an identity with a fingerprint and the package's version in ``versions``."""
    if not isinstance(data, dict):
        return False
    if data.get("tool") == TOOL:
        return True
    ident, versions = data.get("identity"), data.get("versions")
    return (
        isinstance(ident, dict)
        and isinstance(ident.get("fingerprint"), str)
        and isinstance(versions, dict)
        and "taichi_launch" in versions
    )


def _own_manifest_state(out_dir: Path) -> str:
    """ "own" (a manifest of this program), "damaged" (manifest.json unreadable or not JSON),
    "foreign" (another program's manifest.json) or "none"."""
    mpath = Path(out_dir) / MANIFEST
    if not os.path.lexists(mpath):
        return "none"
    try:
        data = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return "damaged"
    return "own" if is_own_manifest(data) else "foreign"


#: The manifest's keys whose type is checked on load: key -> (type, what is expected).
_MANIFEST_TYPES = {
    "identity": (dict, "an object (the campaign's identity)"),
    "chunks": (dict, "an object of chunk records {index: record}"),
    "status": (str, 'a status string ("running" or "complete")'),
    "combined": (dict, "an object of the combined files' records"),
    "inputs": (dict, "an object of the input files' records"),
    "stopped": (dict, "an object (the stopping rule's verdict)"),
    "dispersed": (list, "an array of names"),
    "versions": (dict, "an object of versions"),
}


def check_manifest_structure(data: dict, path: Path) -> None:
    """Refuse a manifest whose keys have the wrong type (``"chunks": []``, a chunk record set to
    ``"done"``): an InputError naming the file and key, with the way out."""
    way_out = "start the folder afresh with --force, or use another --out folder"
    for key, (kind, what) in _MANIFEST_TYPES.items():
        if key in data and data[key] is not None and not isinstance(data[key], kind):
            raise InputError(f"{what}; the manifest is damaged: {way_out}", file=path, column=key, found=data[key])
    for k, rec in (data.get("chunks") or {}).items():
        if not (isinstance(k, str) and k.isdigit()) or not isinstance(rec, dict):
            raise InputError(
                f"a chunk record (an object) under a chunk index; the manifest is damaged: {way_out}",
                file=path,
                column=f"chunks.{k}",
                found=rec if not isinstance(rec, (dict, list)) else type(rec).__name__,
            )
        fields: tuple[tuple[str, type], ...] = (
            ("range", list),
            ("summary_bytes", int),
            ("summary_sha256", str),
            ("fingerprint", str),
        )
        for field_, ftype in fields:
            if field_ in rec and not isinstance(rec[field_], ftype):
                raise InputError(
                    f"{ftype.__name__} values in the chunk record; the manifest is damaged: {way_out}",
                    file=path,
                    column=f"chunks.{k}.{field_}",
                    found=rec[field_],
                )
    for section in ("combined", "inputs"):
        for name, rec in (data.get(section) or {}).items():
            if not isinstance(rec, dict):
                raise InputError(
                    f"a file record {{bytes, sha256}}; the manifest is damaged: {way_out}",
                    file=path,
                    column=f"{section}.{name}",
                    found=rec,
                )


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
        **({"git_commit": manifest["git_commit"]} if manifest.get("git_commit") else {}),  # only where known
        "command": manifest.get("command"),
        "created": manifest.get("created"),
        "source": manifest.get("source"),
        "overrides": manifest.get("overrides"),
        "setup": manifest.get("setup"),
    }


def _taichi_version():
    """Taichi's version as taichi.__version__ gives it ([1, 7, 4]), read from the installed
    package's metadata (importing taichi costs a second; a numpy campaign needs none of it)."""
    from importlib import metadata

    try:
        text = metadata.version("taichi")
    except metadata.PackageNotFoundError:
        return None
    parts = text.split(".")
    return [int(p) for p in parts[:3]] if all(p.isdigit() for p in parts[:3]) else text


def _versions() -> dict:
    import numpy
    import pandas

    return {
        "taichi_launch": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "pandas": pandas.__version__,
        "taichi": _taichi_version(),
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
    if _own_manifest_state(Path(out_dir)) != "own":  # none, damaged or another program's: no identity
        return {}
    saved = load_manifest_file(mpath).get("identity", {})
    return {k: (saved.get(k), v) for k, v in ident.items() if saved.get(k) != v}


def _entries(out_dir: Path) -> list[Path]:
    """A folder's entries, less its lock file and folder and the temporary files of atomic writes."""
    return [p for p in Path(out_dir).iterdir() if not storage.is_lock_entry(p) and not storage.is_temporary(p)]


def _has_files(folder: Path) -> bool:
    """True when ``folder`` holds a file (temporaries aside) at any depth."""
    return any(p.is_file() and not storage.is_temporary(p) for p in Path(folder).rglob("*"))


#: What prepare() writes before the manifest: a folder holding only these is a start that was
#: killed before its manifest, as good as empty (prepare writes them again).
_STARTED = {"campaign.toml", "members.parquet", "chunks"}


def _is_campaign_folder_or_empty(out_dir: Path) -> bool:
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return True
    if not out_dir.is_dir():
        return False
    state = _own_manifest_state(out_dir)
    if state == "own":
        return True
    if state == "foreign":  # another program's manifest.json: never ours (issue 31)
        return False
    if state == "damaged":  # ours only when everything else is of our layout
        return all(_is_own_entry(p) for p in _entries(out_dir))
    entries = _entries(out_dir)
    if not entries:
        return True
    chunks, toml = out_dir / "chunks", out_dir / "campaign.toml"
    started = {p.name for p in entries} <= _STARTED and (not chunks.is_dir() or not _has_files(chunks))
    # a folder whose manifest was lost (deleted): ours when everything in it is of our layout and
    # its campaign.toml is ours; the run then writes a manifest and adopts the verified chunks
    if not started and not (toml.is_file() and all(_is_own_entry(p) for p in entries)):
        return False
    # only a campaign.toml this program wrote (a user's own campaign file is never overwritten)
    try:
        with open(toml, "rb") as fh:
            return fh.read(14) == b"# resolved fro"
    except OSError:
        return not toml.exists()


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
    """Delete a campaign folder's contents (``--force``), its lock file and folder excepted. Refuses a
    non-empty folder that is not a campaign folder (no manifest.json), so that a mistyped --out
    cannot delete other files."""
    out_dir = Path(out_dir)
    if not out_dir.exists():
        return
    if not _is_campaign_folder_or_empty(out_dir):
        foreign = _own_manifest_state(out_dir) == "foreign"
        raise InputError(
            f"an empty folder or a campaign folder (with the {MANIFEST} of {TOOL}) for --force to start afresh; "
            + (f"its {MANIFEST} was written by another program: " if foreign else "")
            + "refusing to delete the files of another folder (nothing was deleted): use another --out folder",
            file=out_dir,
        )
    kept: list[str] = []
    try:
        _remove_own_files(out_dir, out_dir, kept)
    except OSError as exc:
        raise storage.io_error(exc, out_dir, resume=False) from None
    if kept:
        shown = ", ".join(kept[:5]) + (f" and {len(kept) - 5} more" if len(kept) > 5 else "")
        log.warning("%s: --force left %d file(s) this program did not write: %s", out_dir, len(kept), shown)


#: The files of a campaign folder's layout (what this program writes), by their path relative to
#: the folder: the only files --force deletes (issue 31).
_OWN_TOP = {
    MANIFEST,
    "campaign.toml",
    "members.parquet",
    "summary.parquet",
    "history.parquet",
    "envelopes.parquet",
    "report.html",
    "report.md",
    "report-single.html",
}
_OWN_PATTERNS = (
    r"[^/]+\.nc",  # export --format netcdf: <campaign>.nc
    r"chunks/(summary|history|envelopes)/part-\d{5}\.parquet",
    r"chunks/(summary|history|envelopes)-\d{5}\.parquet",  # the layout before the datasets
    r"chunks/rejected/[^/]+\.parquet",
    r"figures/[^/]+\.(png|svg|pdf)",
    r"tables/[^/]+\.(csv|json|md)",
    r"export/(summary\.csv|history\.csv|provenance\.json)",
)
_OWN_FOLDERS = ("chunks", "figures", "tables", "export")


def _relative(out_dir: Path, p: Path) -> str:
    return p.relative_to(out_dir).as_posix()


def _is_own_entry(p: Path) -> bool:
    """A top-level entry of a campaign folder's layout (a file of it, or one of its folders)."""
    import re

    if p.name in _OWN_TOP or p.name.startswith(REPORT_STAGE) or storage.is_temporary(p):
        return True
    if p.is_dir() and not p.is_symlink():
        return p.name in _OWN_FOLDERS
    return re.fullmatch(_OWN_PATTERNS[0], p.name) is not None


def _is_own_file(out_dir: Path, p: Path) -> bool:
    import re

    rel = _relative(out_dir, p)
    if rel in _OWN_TOP or storage.is_temporary(p):
        return True
    return any(re.fullmatch(pat, rel) for pat in _OWN_PATTERNS)


def _remove_own_files(out_dir: Path, folder: Path, kept: list[str]) -> None:
    """Delete the files of the campaign layout under ``folder`` (lock entries excepted), and the
    folders of the layout left empty; every other file is kept and named in ``kept``."""
    for child in sorted(folder.iterdir()):
        if folder == out_dir and storage.is_lock_entry(child):
            continue
        if folder == out_dir and child.name.startswith(REPORT_STAGE) and child.is_dir():
            shutil.rmtree(child, ignore_errors=True)  # a report's staging folder: all ours
            continue
        if child.is_dir() and not child.is_symlink():
            rel = _relative(out_dir, child)
            if rel.split("/")[0] in _OWN_FOLDERS:
                _remove_own_files(out_dir, child, kept)
                with contextlib.suppress(OSError):
                    child.rmdir()  # only when nothing is left in it
            else:
                kept.append(rel + "/")
        elif _is_own_file(out_dir, child):
            child.unlink()
        else:
            kept.append(_relative(out_dir, child))


def check_out_dir(
    campaign, out_dir: Path, backend: str, arch: str, locked: bool = False, shared: bool = False, forced: bool = False
) -> None:
    """Refuse a folder this run cannot use: an InputError when ``out_dir`` is a file;
    storage.FolderBusy when another run holds it (not probed when ``locked``: this process holds
    the lock; ``shared``: a ``--chunks`` run, refused only by a whole run, not by other
    ``--chunks`` runs); CampaignMismatch when it holds another campaign, other options or another
    backend, or is a non-empty folder without a manifest."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("a folder for the campaign's results, not a file", file=out_dir, column="--out")
    if out_dir.is_dir() and not locked:
        storage.check_not_locked(out_dir, shared)  # a run in progress: say so, not what it has half written
    if out_dir.exists() and not forced and not _is_campaign_folder_or_empty(out_dir):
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
    """HEAD of the checkout the package runs from (with "-dirty" for local changes); None
    outside git, and None where the package's files are not tracked by the repository around
    them (a wheel installed into a virtual environment inside some checkout)."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        subprocess.run(
            ["git", "ls-files", "--error-unmatch", Path(__file__).name],
            cwd=here,
            capture_output=True,
            timeout=10,
            check=True,
        )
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


def _data_files(campaign) -> dict:
    """{role: {"path", "sha256"}} of the data files a campaign reads (Campaign.data_files; the
    fingerprint hashes their contents), so a reviewer can check the copies they rerun with."""
    out = {}
    for role, path in campaign.data_files().items():
        if path is None:
            continue
        try:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            digest = None
        out[role] = {"path": str(path), "sha256": digest}
    return out


def prepare(campaign, out_dir: Path, backend: str, arch: str, forced: bool = False) -> dict:
    """Check the folder for this run (:func:`check_out_dir`) and write its campaign.toml,
    members.parquet and manifest if it has none; move chunk files of the old layout to the
    dataset folders (:func:`migrate_layout`). Call with the folder locked exclusively, or (a
    ``--chunks`` run) under the manifest lock (:func:`manifest_lock`), so that two processes
    starting on one empty folder never both write it. forced: the folder was just cleared by
    --force (files it did not write may be left in it). Returns the manifest."""
    check_out_dir(campaign, out_dir, backend, arch, locked=True, forced=forced)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise storage.io_error(exc) from None
    _make_chunk_folders(out_dir)
    ident = identity(campaign, backend, arch)
    mpath = out_dir / MANIFEST
    if mpath.exists():
        migrate_layout(out_dir)
        return load_manifest_file(mpath)
    manifest = {
        "tool": TOOL,
        "format": MANIFEST_FORMAT,
        "campaign": campaign.name,
        "kind": campaign.kind,
        "identity": ident,
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "status": "running",
        "chunks": {},
        "dispersed": list(campaign.dispersed()),
        "flight_kind": campaign_flight_kind(campaign),  # issue 26 (system.flight_kind)
        "source": str(campaign.source_path),
        "overrides": list(campaign.overrides),
        "command": list(sys.argv),
        # the physical setup as run (also in campaign.toml): recorded in every output file
        "setup": {k: campaign.config[k] for k in ("earth", "environment", "turbulence", "simulation", "window")},
        # the structured definition as run (issue 26): campaign_config.campaign_from_definition
        # rebuilds the campaign, with this fingerprint, from it; and the data files it read
        "definition": campaign.definition(),
        "data_files": _data_files(campaign),
    }
    commit = _git_commit()
    if commit:  # only where known: a wheel install has none
        manifest["git_commit"] = commit
    manifest["inputs"] = write_inputs(campaign, out_dir, manifest)
    _write_manifest(out_dir, manifest)  # last: a folder with a manifest has its inputs
    return manifest


#: The input files of a campaign folder, written by :func:`prepare` and recorded (bytes, sha256)
#: in the manifest's ``inputs`` (issue 31).
INPUT_FILES = ("campaign.toml", "members.parquet")


def _file_record(path: Path) -> dict:
    return {"bytes": path.stat().st_size, "sha256": storage.sha256_file(path)}


def write_inputs(campaign, out_dir: Path, manifest: dict, names=INPUT_FILES) -> dict:
    """Write the folder's campaign.toml (the campaign as run) and members.parquet (every member's
    inputs) from the campaign, deterministically; returns their records {name: {bytes, sha256}}."""
    if "campaign.toml" in names:
        atomic_write_bytes(out_dir / "campaign.toml", campaign.resolved_toml().encode())
    if "members.parquet" in names:
        members = campaign.members()
        df = pd.DataFrame(members.to_dict())
        df.insert(0, "member", np.arange(members.n))
        atomic_parquet(df, out_dir / "members.parquet", provenance(manifest))
    return {name: _file_record(out_dir / name) for name in names}


def _file_problem(out_dir: Path, name: str, record: dict | None) -> str | None:
    """What is wrong with ``out_dir/name`` against its manifest record (None: as recorded; no
    record: when it exists)."""
    p = Path(out_dir) / name
    if not p.is_file():
        return f"{name} is missing"
    if record is None:
        return None
    if p.stat().st_size != record.get("bytes") or storage.sha256_file(p) != record.get("sha256"):
        return f"{name} differs from what was written (its size or sha256 does not match the manifest)"
    return None


def verify_inputs(campaign, out_dir: Path, manifest: dict) -> list[str]:
    """Verify the folder's campaign.toml and members.parquet against the manifest's ``inputs``;
    a damaged or missing one is written again from the campaign (its content depends only on the
    campaign and the manifest) and the manifest's record updated. Returns what was redone, as
    messages (a manifest of an older version without records gets them). Call under the lock."""
    records = manifest.setdefault("inputs", {})
    redo, changed = [], False
    for name in INPUT_FILES:
        problem = _file_problem(out_dir, name, records.get(name))
        if problem is not None:
            redo.append((name, problem))
        elif name not in records:  # a folder of an older version: its file recorded as it is
            records[name] = _file_record(out_dir / name)
            changed = True
    if not redo and not changed:
        return []
    if redo:
        records.update(write_inputs(campaign, out_dir, manifest, [n for n, _ in redo]))
    _write_manifest(out_dir, manifest)
    return [f"{problem}: written again from the campaign" for _, problem in redo]


# --------------------------------------------------------------------------- chunk integrity
#: The tables of a chunk, each a Parquet dataset folder ``chunks/<table>/`` of one
#: ``part-NNNNN.parquet`` per chunk (NNNNN: the chunk index, 5 digits).
CHUNK_TABLES = ("summary", "history", "envelopes")


def chunk_file(out_dir: Path, table: str, c: int) -> Path:
    """The file of chunk c's ``table`` (one of CHUNK_TABLES): ``chunks/<table>/part-NNNNN.parquet``."""
    return Path(out_dir) / "chunks" / table / f"part-{c:05d}.parquet"


def chunk_paths(out_dir: Path, c: int) -> tuple[Path, Path]:
    """(summary, history) files of chunk c."""
    return chunk_file(out_dir, "summary", c), chunk_file(out_dir, "history", c)


def envelope_path(out_dir: Path, c: int) -> Path:
    """The binned-envelope file of chunk c (written before its summary, verified with it)."""
    return chunk_file(out_dir, "envelopes", c)


def _shown(p: Path) -> str:
    """A chunk file as messages name it: ``summary/part-00001.parquet``."""
    return f"{p.parent.name}/{p.name}"


def _make_chunk_folders(out_dir: Path) -> None:
    try:
        for table in CHUNK_TABLES:
            (Path(out_dir) / "chunks" / table).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise storage.io_error(exc) from None


def migrate_layout(out_dir: Path) -> int:
    """Move chunk files of the layout before the Parquet datasets (``chunks/summary-NNNNN.parquet``)
    to theirs (``chunks/summary/part-NNNNN.parquet``); the bytes, and so the manifest's sizes and
    sha256, do not change. Idempotent (a move interrupted by a kill is finished by the next
    run); an old file whose new place is taken is set aside in ``chunks/rejected/``. Call with
    the folder locked (or under the manifest lock). Returns the number of files moved."""
    import re

    chunks = Path(out_dir) / "chunks"
    if not chunks.is_dir():
        return 0
    old = re.compile(r"(summary|history|envelopes)-(\d{5})\.parquet")
    n = 0
    try:
        for p in sorted(chunks.iterdir()):
            m = old.fullmatch(p.name)
            if m is None or not p.is_file():
                continue
            dest = chunk_file(out_dir, m.group(1), int(m.group(2)))
            dest.parent.mkdir(exist_ok=True)
            if dest.exists():
                (chunks / "rejected").mkdir(exist_ok=True)
                os.replace(p, chunks / "rejected" / f"{p.stem}.old-layout{p.suffix}")
                continue
            os.replace(p, dest)
            n += 1
        if n:
            for table in CHUNK_TABLES:
                storage.fsync_dir(chunks / table)
            storage.fsync_dir(chunks)
            log.info("%s: moved %d chunk file(s) to the dataset layout (chunks/<table>/part-NNNNN.parquet)", chunks, n)
    except OSError as exc:
        raise storage.io_error(exc) from None
    return n


def chunk_meta(c: int, a: int, b: int, fingerprint: str) -> dict:
    """What a chunk's Parquet files carry about it (key-value metadata, provenance["chunk"])."""
    return {"index": int(c), "members": [int(a), int(b)], "rows": int(b - a), "fingerprint": fingerprint}


def chunk_record(out_dir: Path, c: int, a: int, b: int, fingerprint: str, history_rows: int) -> dict:
    """The manifest's record of a written chunk: member range, rows, fingerprint, and the size
    and sha256 of both files as they are on disk now."""
    spath, hpath = chunk_paths(out_dir, c)
    rec = {
        "members": int(b - a),
        "range": [int(a), int(b)],
        "rows": int(b - a),
        "history_rows": int(history_rows),
        "fingerprint": fingerprint,
    }
    for kind, p in (("summary", spath), ("history", hpath), ("envelopes", envelope_path(out_dir, c))):
        if kind == "envelopes" and not p.exists():  # chunks of versions before the envelopes
            continue
        rec[f"{kind}_bytes"] = p.stat().st_size
        rec[f"{kind}_sha256"] = storage.sha256_file(p)
    return rec


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:160]}" if text else type(exc).__name__


def _check_chunk_content(out_dir: Path, c: int, a: int, b: int, fingerprint: str) -> tuple[str | None, int]:
    """Verify a chunk's files by their contents (when the manifest has no record of them: the
    run was killed between saving the chunk and recording it). Returns (reason or None,
    history rows)."""
    import pyarrow.parquet as pq

    from taichi_launch.analysis import export

    spath, hpath = chunk_paths(out_dir, c)
    try:
        s = pq.read_table(spath, columns=["member"]).column("member").to_numpy()
        prov_s = export.parquet_provenance(spath)
    except Exception as exc:  # noqa: BLE001 - any damage of the file
        return f"{_shown(spath)} is unreadable ({_first_line(exc)})", 0
    try:
        hm = pq.read_table(hpath).to_pandas()
        h = len(hm)
        prov_h = export.parquet_provenance(hpath)
    except Exception as exc:  # noqa: BLE001
        return f"{_shown(hpath)} is unreadable ({_first_line(exc)})", 0
    for p, prov in ((spath, prov_s), (hpath, prov_h)):
        if prov.get("fingerprint") != fingerprint:
            return f"{_shown(p)} was written by another campaign (fingerprint {str(prov.get('fingerprint'))[:12]})", h
        meta = prov.get("chunk")
        if meta is not None and (meta.get("index"), meta.get("members")) != (c, [a, b]):
            m = meta.get("members") or [0, 0]
            return (
                f"{_shown(p)} holds chunk {meta.get('index')} (members {m[0]}-{m[1] - 1}), not chunk {c} "
                f"(members {a}-{b - 1}): a file copied over it",
                h,
            )
    if len(s) != b - a:
        return f"{_shown(spath)} has {len(s)} rows, expected {b - a} (members {a}-{b - 1})", h
    if not np.array_equal(np.asarray(s, dtype=np.int64), np.arange(a, b)):
        return f"{_shown(spath)} does not hold members {a}-{b - 1} in order", h
    if len(hm) and not hm["member"].isin(range(a, b)).all():
        return f"{_shown(hpath)} holds members outside {a}-{b - 1}", h
    return None, h


def verify_chunk(out_dir: Path, c: int, a: int, b: int, record: dict | None, fingerprint: str):
    """The state of chunk c (members a..b-1) on disk: ("absent", None), ("ok", None),
    ("adopt", None) (its files are right but the manifest has no record of them: record them)
    or ("bad", reason).

    With a manifest record: both files must exist with the recorded size and sha256 (a copied,
    edited, truncated, shortened or emptied file fails). Without one: both files must be
    readable Parquet of this campaign's fingerprint, tagged as chunk c, with one summary row per
    member a..b-1 in order and history rows of those members only.
    """
    spath, hpath = chunk_paths(out_dir, c)
    if not spath.exists():
        return "absent", None
    if not hpath.exists():
        return "bad", f"{_shown(hpath)} is missing"
    if record and "summary_sha256" in record:
        if record.get("range") != [a, b] or record.get("fingerprint") != fingerprint:
            return "bad", f"the manifest's record of chunk {c} is for another member range or campaign"
        files = [("summary", spath), ("history", hpath)]
        if "envelopes_sha256" in record:
            epath = envelope_path(out_dir, c)
            if not epath.exists():
                return "bad", f"{_shown(epath)} is missing"
            files.append(("envelopes", epath))
        for kind, p in files:
            size, want = p.stat().st_size, record[f"{kind}_bytes"]
            if size == 0:
                return "bad", f"{_shown(p)} is empty (0 bytes; {want} were written)"
            if size != want:
                why = f"{_shown(p)} has {size} bytes, {want} were written"
            elif storage.sha256_file(p) != record[f"{kind}_sha256"]:
                why = f"{_shown(p)} differs from what was written (its sha256 does not match the manifest)"
            else:
                continue
            # say what is wrong with it when its contents tell (another chunk's file, rows missing)
            detail, _ = _check_chunk_content(out_dir, c, a, b, fingerprint)
            return "bad", f"{why}: {detail}" if detail else why
        return "ok", None
    reason, _ = _check_chunk_content(out_dir, c, a, b, fingerprint)
    return ("bad", reason) if reason else ("adopt", None)


def _reject_chunk(out_dir: Path, c: int) -> Path:
    """Move a chunk's files that failed verification to chunks/rejected/ as
    ``<table>-part-NNNNN.<time>.parquet`` (kept for inspection; never read again, and outside
    the dataset folders). Returns that folder."""
    dest = Path(out_dir) / "chunks" / "rejected"
    stamp = time.strftime("%Y%m%dT%H%M%S")
    try:
        dest.mkdir(exist_ok=True)
        for table in CHUNK_TABLES:
            p = chunk_file(out_dir, table, c)
            if p.exists():
                os.replace(p, dest / f"{table}-{p.stem}.{stamp}{p.suffix}")
                storage.fsync_dir(p.parent)
        storage.fsync_dir(dest)
    except OSError as exc:
        raise storage.io_error(exc) from None
    return dest


#: The wait of a first kernel launch with a cold Taichi cache (the ensemble's build, its small
#: kernels and the first window's compile), as measured on 2-core hosts: 14, 21 and 32 s in three
#: fresh-cache runs of `campaign default --members 64` on the Zen 3 VM at load 3.6-4.9
#: (23 Dec 2026), 11-25 s reported on a loaded machine (issue 30), 4-7 s on a quiet AVX-512 VM
#: (docs/performance.md).
COLD_COMPILE_RANGE = "5-30 s"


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
            log.info("%s: complete (%d members, finished earlier), rebuilding the report", out_dir, members.n)
            summary = _read_parquet(out_dir / "summary.parquet")
            history = _read_parquet(out_dir / "history.parquet")
            if build_report:
                write_report(out_dir, summary, history, manifest)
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
                write_report(out_dir, summary, history, manifest, envelopes=envelopes, before_moves=files.result)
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


def _verify_combined(out_dir: Path, manifest: dict) -> str | None:
    """None when a complete folder's summary.parquet and history.parquet are as recorded (older
    manifests without a record: when they exist); else what is wrong."""
    rec = manifest.get("combined")
    names = ["summary.parquet", "history.parquet"]
    if rec is not None and "envelopes.parquet" in rec:  # recorded since issue 31
        names.append("envelopes.parquet")
    for name in names:
        problem = _file_problem(out_dir, name, None if rec is None else rec.get(name, {}))
        if problem is not None:
            return problem
    return None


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


REPORT_STAGE = ".report-stage-"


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


def check_verified(out_dir: Path, manifest: dict) -> None:
    """Refuse (InputError naming the file, with the way out) a complete folder whose combined
    files (summary, history, envelopes) or campaign.toml differ from the manifest's records: the
    report, an export or a replay reads only verified files. The campaign command redoes them
    from the verified chunks and the campaign."""
    problem = _verify_combined(out_dir, manifest)
    if problem is None and "inputs" in manifest:
        problem = _file_problem(out_dir, "campaign.toml", manifest["inputs"].get("campaign.toml"))
    if problem is None:
        return
    cmd = manifest.get("command")
    again = f" ({' '.join(str(c) for c in cmd)})" if isinstance(cmd, list) and cmd else ""
    raise InputError(
        f"verified result files: {problem}; run the campaign command of this folder again{again}, which "
        "verifies the chunks and writes it again from them, or start afresh with --force",
        file=out_dir,
    )


def _read_parquet(path: Path) -> pd.DataFrame:
    try:
        return pd.read_parquet(path)
    except OSError as exc:
        raise storage.io_error(exc, path, resume=False) from None
    except Exception as exc:  # noqa: BLE001 - pyarrow's errors on a damaged file
        raise InputError(
            f"a readable Parquet file ({_first_line(exc)}); run the campaign command again to verify and rebuild it",
            file=path,
        ) from None


def write_report(out_dir: Path, summary, history, manifest, envelopes=..., before_moves=None) -> tuple[Path, Path]:
    """Build the report into a staging folder inside ``out_dir`` and move each file into place
    (fsynced, renamed: atomic per file), the figures and tables first and report.md and
    report.html last, so a failure (a full disk) leaves the previous report's files whole and no
    truncated file. Call with the folder locked. Returns (html, md) paths.

    envelopes: the binned envelopes (None: none), by default read from envelopes.parquet;
    before_moves: called once the report is built in its staging folder, before any of its
    files is moved into place (the campaign waits there for its result files, written
    meanwhile: a failure of theirs leaves no new report)."""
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
        **flight_info(out_dir, history),  # issue 26: the kind of flight and its products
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
        for sub in ("figures", "tables"):
            if (out_dir / sub).is_dir():
                storage.fsync_dir(out_dir / sub)
        storage.fsync_dir(out_dir)
    except OSError as exc:
        raise storage.io_error(exc, exc.filename or out_dir) from None  # the folder written to
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out_dir / Path(html).name, out_dir / Path(md).name


def nominal_system(campaign):
    """The System of a campaign's nominal member (one undispersed member, no history)."""
    from taichi_launch.core import setup as _setup
    from taichi_launch.core import system as S

    return S.build_system(campaign.setup(_setup.make_members(1), history_members=np.arange(0)))


def campaign_flight_kind(campaign) -> str:
    """system.flight_kind of a campaign's System (its nominal member)."""
    from taichi_launch.core import system as S

    return S.flight_kind(nominal_system(campaign))


def flight_info(out_dir: Path, history) -> dict:
    """The report's flight entries of a campaign folder (issue 26): ``flight_kind``
    (system.flight_kind of the System of the folder's campaign.toml, nominal member) and, for an
    unguided flight with saved histories, ``static_margin`` (stability.static_margin_history of
    them; None for a staged vehicle). {} with a logged warning when the folder's campaign cannot
    be loaded (data files moved): the report then shows the loads products alone."""
    from taichi_launch.analysis import stability
    from taichi_launch.core import system as S

    try:
        sys_ = nominal_system(load_folder_campaign(out_dir))
    except (InputError, OSError, ValueError) as exc:
        log.warning("the flight products are left out of the report: the campaign of %s: %s", out_dir, exc)
        return {}
    kind = S.flight_kind(sys_)
    margin = None
    if kind == "unguided" and history is not None and len(history) and not sys_.vehicle.staged:
        margin = stability.static_margin_history(sys_, history)
    return {"flight_kind": kind, "static_margin": margin}


def read_manifest(out_dir, complete: bool = False) -> dict:
    """The manifest of a campaign folder. Raises InputError when ``out_dir`` is not a campaign
    folder or its manifest is damaged, or (``complete``) when its campaign has not finished."""
    out_dir = Path(out_dir)
    mpath = out_dir / MANIFEST
    if not mpath.is_file():
        if out_dir.is_dir() and _is_campaign_folder_or_empty(out_dir) and (out_dir / "campaign.toml").is_file():
            raise InputError(
                f"a campaign output folder with its {MANIFEST} (missing): run the campaign command of this folder "
                "again, which verifies the chunks and writes it again",
                file=out_dir,
            )
        raise InputError(f"a campaign output folder (with {MANIFEST}, made by `taichi-launch campaign`)", file=out_dir)
    manifest = load_manifest_file(mpath)
    if not is_own_manifest(manifest):
        raise InputError(
            f'a campaign output folder: its {MANIFEST} was not written by {TOOL} (no \'"tool": "{TOOL}"\')',
            file=out_dir,
        )
    if complete and manifest.get("status") != "complete":
        raise InputError(
            "a complete campaign; run the campaign command again to resume it",
            file=out_dir,
            found=manifest.get("status"),
        )
    return manifest


def load_folder_campaign(out_dir: Path):
    """The Campaign saved in a result folder: its campaign.toml (as run) when it is as the
    manifest recorded it; otherwise (edited, truncated, deleted; issue 31) the manifest's
    structured definition, with a warning."""
    from taichi_launch.batch.config import campaign_from_definition, load_campaign

    out_dir = Path(out_dir)
    toml = out_dir / "campaign.toml"
    try:
        manifest = load_manifest_file(out_dir / MANIFEST)
    except InputError:
        manifest = {}
    record = (manifest.get("inputs") or {}).get("campaign.toml")
    problem = _file_problem(out_dir, "campaign.toml", record) if record is not None else None
    if problem is not None and isinstance(manifest.get("definition"), dict):
        log.warning("%s: %s; using the campaign definition of its manifest", out_dir, problem)
        return campaign_from_definition(manifest["definition"], source=toml)
    return load_campaign(toml)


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


def replay_member(out_dir, member: int, progress=None) -> Replay:
    """Re-run one member of a campaign folder alone on the numpy reference, recording its history.

    progress: optional callable(steps_done, n_steps) (api.run's); a :class:`RunProgress` is
    started (with the flight's duration) once the member is found, before it runs.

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
    c = member // chunk
    a, b = c * chunk, min((c + 1) * chunk, n)
    spath = chunk_paths(out_dir, c)[0]
    state, reason = verify_chunk(
        out_dir, c, a, b, manifest.get("chunks", {}).get(str(c)), manifest["identity"]["fingerprint"]
    )
    if state == "absent":
        raise InputError(
            f"a finished chunk holding member {member}; run the campaign command again to resume it", file=spath
        )
    if state == "bad":
        raise InputError(
            f"an intact chunk holding member {member} ({reason}); run the campaign command again: it "
            "verifies the chunks and runs a damaged one again",
            file=spath,
        )
    rows = _read_parquet(spath)
    rows = rows[rows["member"] == member]
    if rows.empty:
        raise InputError(
            f"a row of member {member}; run the campaign command again: it verifies the chunks and runs a "
            "damaged one again",
            file=spath,
        )
    saved = rows.iloc[0]
    one = campaign.members().take(np.array([member]))
    if isinstance(progress, RunProgress):
        progress.start(campaign.config["simulation"]["duration_s"])
    res = api.run(campaign.setup(one, np.array([0])), backend="numpy", progress=progress)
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


class RunProgress:
    """Progress of one run (``simulate``, ``replay``), in seconds of flight: a callable
    ``(steps_done, n_steps)`` for ``api.run(progress=...)``, the campaign's mechanism for one run.

    :meth:`start` logs what runs (``intro``) and starts the clock, once the inputs are checked
    (so that a bad input ends with its one error line alone). Then a tqdm bar on stderr when
    ``show`` (None: stderr is a terminal and INFO is logged, as :class:`Progress`); otherwise
    each report is logged at INFO ("simulate: 10 of 120 s of flight (8 %), 2.4 s so far, about
    26 s left"), at most one line per ``every_s`` seconds of wall time, plus the last; nothing
    at all when INFO is not logged (``-q``). label: the lines' prefix; duration_s: the flight's
    duration [s] (or given to start); clock: the time source [s].
    """

    def __init__(
        self,
        label: str,
        duration_s: float | None = None,
        intro: str = "",
        show: bool | None = None,
        every_s: float = 5.0,
        clock=None,
    ):
        self.label, self.intro, self.every_s = label, intro, float(every_s)
        self.duration_s = float("nan") if duration_s is None else float(duration_s)
        self.clock = clock or time.perf_counter
        self.t0 = self.clock()
        self._show = show
        self._last_log: float | None = None
        self._bar = None
        self.done_s = 0.0

    def start(self, duration_s: float | None = None) -> None:
        """The run starts: log the intro (``{duration}`` in it: the flight's duration [s]),
        start the clock and the bar."""
        if duration_s is not None:
            self.duration_s = float(duration_s)
        if self.intro:
            log.info(self.intro.replace("{duration}", f"{self.duration_s:g}"))
        self.t0 = self.clock()
        show = self._show
        if show is None:
            show = sys.stderr.isatty() and log.isEnabledFor(logging.INFO)
        if show and math.isfinite(self.duration_s):
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.duration_s,
                desc=self.label,
                unit="s",
                dynamic_ncols=True,
                file=sys.stderr,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s of flight [{elapsed}<{remaining}]",
            )

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Closes the progress: done when the run ended without an exception."""
        self.close(done=exc_type is None)

    def __call__(self, steps_done: int, n_steps: int) -> None:
        frac = steps_done / max(n_steps, 1)
        self.done_s = self.duration_s * frac
        if self._bar is not None:
            self._bar.n = min(self.done_s, self.duration_s)
            self._bar.refresh()
            return
        now = self.clock()
        last = steps_done >= n_steps
        if self._last_log is not None and now - self._last_log < self.every_s and not last:
            return
        self._last_log = now
        wall = now - self.t0
        left = "" if last or frac <= 0 else f", about {_fmt_duration(wall * (1 - frac) / frac)} left"
        log.info(
            "%s: %.4g of %g s of flight (%.0f %%), %.1f s so far%s",
            self.label,
            self.done_s,
            self.duration_s,
            100.0 * frac,
            wall,
            left,
        )

    def close(self, done: bool = True) -> None:
        """Close the bar (if any); ``done``: the run finished, its wall time is logged."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if done:
            log.info("%s: done in %.1f s", self.label, self.clock() - self.t0)
