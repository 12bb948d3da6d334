"""The campaign folder: its manifest, identity and provenance, the inputs it records, the chunk
files and their verification (issue 31), and what a folder of this program is.

Split out of :mod:`taichi_launch.batch.run` (issue 30), which re-exports every name; the folder
layout is described there.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch import __version__
from taichi_launch.batch import storage
from taichi_launch.errors import InputError

log = logging.getLogger("taichi_launch.campaign")


MANIFEST = "manifest.json"
#: The marker of a manifest this program wrote (issue 31): ``"tool"`` and ``"format"`` (the
#: folder layout's version). A folder is a campaign folder only by it (older folders: by their
#: identity's fingerprint and the versions' taichi_launch entry); --force deletes only what its
#: own layout names in a folder that carries it.
TOOL = "taichi-launch"
MANIFEST_FORMAT = 2


class CampaignMismatch(InputError):
    """The output folder belongs to a different campaign, options or backend (a bad-input error)."""

    def __init__(self, message: str, out_dir: Path):
        ValueError.__init__(self, message)
        self.file, self.row, self.column, self.expected, self.found = str(out_dir), None, None, message, None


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


REPORT_STAGE = ".report-stage-"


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


def nominal_system(campaign):
    """The System of a campaign's nominal member (one undispersed member, no history)."""
    from taichi_launch.core import setup as _setup
    from taichi_launch.core import system as S

    return S.build_system(campaign.setup(_setup.make_members(1), history_members=np.arange(0)))


def campaign_flight_kind(campaign) -> str:
    """system.flight_kind of a campaign's System (its nominal member)."""
    from taichi_launch.core import system as S

    return S.flight_kind(nominal_system(campaign))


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
