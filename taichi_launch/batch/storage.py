"""Storage of result folders: an exclusive folder lock, durable atomic writes, checksums and
one-line messages for I/O failures.

* :class:`FolderLock` — ``fcntl.flock`` on ``<folder>/.lock`` for the life of a run:
  exclusive (a whole run; its body, JSON, names the holder: host, pid, start time, command) or
  shared (``campaign --chunks``: several processes at once, each named by its own file in
  ``<folder>/.lock.d/``). The kernel releases a flock when its process dies, so a lock left by
  a killed run is free and is taken (with a note naming the dead holder); a run the lock
  excludes is refused with :class:`FolderBusy`, naming the holder(s). The lock file is never
  removed on release (see the class).
* :func:`file_lock` — a short exclusive flock on a file of ``.lock.d/`` (the manifest's
  read-modify-write, a chunk's claim), blocking or not.
* :func:`atomic_write_bytes`, :func:`atomic_write_text`, :func:`atomic_path` — write to a
  temporary file of a unique name in the same folder, fsync it, rename it over the target
  (atomic on POSIX) and fsync the folder, so a file is either its old or its new content,
  never a mixture, and is on disk once the call returns. A failed write removes its temporary
  file.
* :func:`sha256_file` — the checksum recorded for each chunk file.
* :func:`io_error` — an ``OSError`` as a :class:`StorageError` (an :class:`InputError`, so the
  CLI prints it as one line and exits 2) that says which file, what happened and what to do:
  a full disk (free space, then run the same command to resume), a read-only folder or one
  without permission, a path component that is a file.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import logging
import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from taichi_launch.errors import InputError

__all__ = [
    "LOCK_NAME",
    "LOCK_DIR",
    "is_lock_entry",
    "file_lock",
    "shared_holders",
    "FolderBusy",
    "StorageError",
    "FolderLock",
    "check_not_locked",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_path",
    "fsync_dir",
    "sha256_file",
    "io_error",
    "is_temporary",
    "remove_temporaries",
]

LOCK_NAME = ".lock"
#: The folder of the other lock files: shared holders' descriptions, the manifest's and the
#: chunks' short locks (never removed while a run may use them).
LOCK_DIR = ".lock.d"
#: Temporary files of an atomic write: ``.<name>.<pid>.<n>.tmp`` in the target's folder.
TMP_SUFFIX = ".tmp"

log = logging.getLogger("taichi_launch.storage")


class StorageError(InputError):
    """An I/O failure on a result folder, worded for the user (file, what happened, what to do)."""

    def __init__(self, message: str, path: str | Path | None = None, errno_: int | None = None):
        ValueError.__init__(self, message)
        self.file, self.row, self.column, self.expected, self.found = (
            None if path is None else str(path),
            None,
            None,
            message,
            None,
        )
        self.errno = errno_


class FolderBusy(StorageError):
    """The folder is locked by another live run."""


def io_error(exc: OSError, path: str | Path | None = None, resume: bool = True) -> StorageError:
    """The StorageError for an OSError raised while writing ``path`` (default: the error's file).

    resume: add that the same command resumes once fixed (campaign folders)."""
    where = path if path is not None else (exc.filename or "a file the system did not name")
    again = "; then run the same command again to resume" if resume else ""
    code = exc.errno
    if code in (errno.ENOSPC, errno.EDQUOT):
        known = path is not None or exc.filename is not None
        folder = _existing_folder(Path(where) if known else Path.cwd())
        free = _free_bytes(folder)
        room = f" ({free / 1e6:.1f} MB free on the disk of {folder})" if free is not None else ""
        msg = f"{where}: no space left on the device{room}: free some space on it or use another --out folder{again}"
    elif code == errno.EROFS:
        msg = f"{where}: the file system is read-only: make it writable or use another --out folder{again}"
    elif code in (errno.EACCES, errno.EPERM):
        msg = f"{where}: permission denied: make the folder writable or use another --out folder{again}"
    elif code == errno.ENOTDIR:
        msg = f"{where}: a part of this path is a file, not a folder: use another --out folder"
    elif code == errno.EISDIR:
        msg = f"{where}: is a folder, expected a file"
    elif code == errno.ENOENT:
        msg = f"{where}: no such file or folder"
    else:
        msg = f"{where}: {exc.strerror or exc}{again}"
    return StorageError(msg, where, code)


def _existing_folder(path: Path) -> Path:
    """The folder ``path`` is in (itself if it is one), or its nearest existing parent."""
    for p in (path, *path.parents):
        if p.is_dir():
            return p
    return path


def _free_bytes(path: Path) -> int | None:
    for p in (path, *path.parents):
        try:
            st = os.statvfs(p)
        except OSError:
            continue
        return st.f_bavail * st.f_frsize
    return None


def fsync_dir(folder: str | Path) -> None:
    """fsync a folder, so that the renames and creations in it are on disk (POSIX)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # e.g. a platform that cannot open folders: nothing more to do
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


_counter = 0


def _tmp_name(path: Path) -> Path:
    global _counter
    _counter += 1
    return path.with_name(f".{path.name}.{os.getpid()}.{_counter}{TMP_SUFFIX}")


def is_lock_entry(path: str | Path) -> bool:
    """True for a folder's lock file and lock folder (never results, never deleted by --force)."""
    return Path(path).name in (LOCK_NAME, LOCK_DIR)


def is_temporary(path: str | Path) -> bool:
    """True for the temporary file of an atomic write (left behind only by a killed process)."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(TMP_SUFFIX)


def remove_temporaries(folder: str | Path) -> int:
    """Delete the temporary files of atomic writes in ``folder`` (call under its lock); returns
    how many there were."""
    n = 0
    folder = Path(folder)
    if not folder.is_dir():
        return 0
    for p in folder.iterdir():
        if p.is_file() and is_temporary(p):
            with contextlib.suppress(OSError):
                p.unlink()
                n += 1
    return n


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to (by any writer: pyarrow, matplotlib);
    on leaving the block without an exception it is fsynced and renamed over ``path`` and the
    folder fsynced; on an exception it is removed. OSErrors become :class:`StorageError`."""
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, StorageError):
            raise io_error(exc, path) from exc
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably (temporary file, fsync, rename, fsync
    of the folder)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()


def atomic_write_text(path: str | Path, text: str, encoding: str = "utf-8") -> None:
    """:func:`atomic_write_bytes` of a text."""
    atomic_write_bytes(path, text.encode(encoding))


def sha256_file(path: str | Path, block: int = 1 << 20) -> str:
    """sha256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _describe(body: dict) -> str:
    return f"host {body.get('host', '?')}, pid {body.get('pid', '?')}, started {body.get('started', '?')}"


class FolderLock:
    """A lock on a folder (``<folder>/.lock``, ``fcntl.flock``), held from :meth:`acquire` to
    :meth:`release` (or a ``with`` block): exclusive (a whole run, a report) or ``shared``
    (``campaign --chunks``: several processes fill one folder at once).

    An exclusive lock excludes every other holder; shared locks exclude exclusive ones only. A
    lock that cannot be had raises :class:`FolderBusy` naming the holder(s) (host, pid, start
    time, command): an exclusive holder writes itself into the lock file's body, a shared one
    into its own file ``<folder>/.lock.d/holder-<host>-<pid>-<token>.json``, which it keeps
    flocked while it holds the lock (so a live holder's file is told from a dead one's). The
    kernel releases a flock when its process dies, so a lock left by a killed run is free and
    is taken; ``stale`` then holds the dead exclusive holder's description (from the body it
    left). The lock file is never removed on release (a process may have opened it and be about
    to lock it: removing it would let two runs lock two different files); a released exclusive
    lock leaves it empty. The folder must exist. On platforms without ``fcntl`` the lock is a
    no-op (logged at debug level).
    """

    def __init__(self, folder: str | Path, what: str = "a run", shared: bool = False):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.what = what
        self.shared = shared
        self.stale: str | None = None
        self._fd: int | None = None
        self._holder: tuple[int, Path] | None = None  # a shared holder's flocked file

    def _body(self) -> dict:
        return {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": " ".join(sys.argv),
            "what": self.what,
        }

    def acquire(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            log.debug("no fcntl: %s is not locked", self.folder)
            return self
        if self.shared:
            self._holder = _register_holder(self.folder, self._body())  # before the flock: a refused
            # exclusive locker then always finds who holds the folder
        try:
            for _ in range(20):
                try:
                    fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
                except OSError as exc:
                    raise io_error(exc, self.path) from exc
                try:
                    fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
                except OSError as exc:
                    body = _read_body(fd)
                    os.close(fd)
                    self._unregister()  # not named among the holders itself
                    if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                        raise FolderBusy(_busy_message(self.folder, body), self.folder) from None
                    raise io_error(exc, self.path) from exc
                # the file locked must still be the one at the path (older versions removed it)
                try:
                    same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
                except FileNotFoundError:
                    same = False
                if not same:
                    os.close(fd)
                    continue
                self._fd = fd
                if not self.shared:
                    self._take_over(fd)
                return self
            raise StorageError(f"{self.path}: could not lock it (it keeps being replaced)", self.path)
        except BaseException:
            self._unregister()
            raise

    def _take_over(self, fd: int) -> None:
        """An exclusive holder: note a dead holder's body, write its own."""
        old = _read_body(fd)
        if old:
            alive = old.get("host") == socket.gethostname() and _pid_alive(int(old.get("pid", -1) or -1))
            self.stale = _describe(old) + ("" if not alive else " (a live process of that pid)")
            log.info("%s: taking the lock left by a run that ended without releasing it (%s)", self.folder, self.stale)
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(self._body()).encode(), 0)
            os.fsync(fd)
        except OSError as exc:
            # a full disk must not keep the run from holding its lock: the body is advisory
            log.debug("%s: lock body not written (%s)", self.path, exc)

    def _unregister(self) -> None:
        if self._holder is None:
            return
        hfd, hpath = self._holder
        self._holder = None
        with contextlib.suppress(OSError):
            os.unlink(hpath)  # its own file (a unique name): nobody else locks it
        with contextlib.suppress(OSError):
            os.close(hfd)

    def release(self, remove: bool = False) -> None:
        """Release the lock. remove (an exclusive holder only, e.g. a failed start removing the
        folder it made): delete the lock file too, safe because :meth:`acquire` checks that the
        file it locked is still the one at the path."""
        if self._fd is None:
            self._unregister()
            return
        fd, self._fd = self._fd, None
        if not self.shared:
            with contextlib.suppress(OSError):
                if remove:
                    os.unlink(self.path)
                else:
                    os.ftruncate(fd, 0)  # free: no holder named (a body left means a dead holder)
        with contextlib.suppress(OSError):
            os.close(fd)
        self._unregister()

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _register_holder(folder: Path, body: dict) -> tuple[int, Path] | None:
    """Write a shared holder's description to ``.lock.d/holder-<host>-<pid>-<token>.json`` and
    keep it flocked: created under a hidden temporary name, flocked, then renamed into place, so
    a file that is visible and not flocked is always a dead holder's. Returns (fd, path); None
    when it cannot be written (the description is advisory)."""
    import fcntl

    d = folder / LOCK_DIR
    name = f"holder-{socket.gethostname()}-{os.getpid()}-{os.urandom(4).hex()}.json"
    try:
        d.mkdir(exist_ok=True)
        tmp = d / f".{name}"
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.pwrite(fd, json.dumps(body).encode(), 0)
        os.replace(tmp, d / name)
    except OSError as exc:
        log.debug("%s: holder not recorded (%s)", d, exc)
        return None
    return fd, d / name


def shared_holders(folder: str | Path) -> list[dict]:
    """The descriptions of the live shared holders of ``folder``'s lock (``--chunks`` runs);
    files of dead holders are removed."""
    import fcntl

    d = Path(folder) / LOCK_DIR
    found = []
    with contextlib.suppress(OSError):
        for p in sorted(d.glob("holder-*.json")):
            try:
                fd = os.open(p, os.O_RDONLY)
            except OSError:
                continue
            try:
                try:
                    fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                except OSError:
                    found.append(_read_body(fd))  # flocked by its live owner
                    continue
                with contextlib.suppress(OSError):
                    os.unlink(p)  # its owner died
            finally:
                os.close(fd)
    return found


def _busy_message(folder: Path, body: dict) -> str:
    """Why ``folder``'s lock cannot be had: the shared holders if there are any, else the
    exclusive holder of ``body``."""
    holders = shared_holders(folder)
    if holders:
        who = "; ".join(_describe(h) + (f", command: {h['command']}" if h.get("command") else "") for h in holders)
        return (
            f"{folder} is in use by {len(holders)} --chunks run(s) ({who}): wait for them to finish, "
            "or use another --out folder"
        )
    cmd = f", command: {body['command']}" if body.get("command") else ""
    who = f"{_describe(body)}{cmd}"
    return f"{folder} is in use by another run ({who}): wait for it to finish, or use another --out folder"


@contextlib.contextmanager
def file_lock(path: str | Path, blocking: bool = True) -> Iterator[bool]:
    """An exclusive flock on ``path`` (created, never removed) for a ``with`` block; yields
    True when held. blocking=False: yields False at once when another process holds it. For the
    short locks of a shared folder (the manifest's read-modify-write, a chunk's claim). Without
    ``fcntl``: yields True."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield True
        return
    path = Path(path)
    try:
        path.parent.mkdir(exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise io_error(exc, path) from exc
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                yield False
                return
            raise io_error(exc, path) from exc
        yield True
    finally:
        os.close(fd)


def check_not_locked(folder: str | Path, shared: bool = False) -> None:
    """Raise :class:`FolderBusy` naming the holder(s) when live runs hold ``folder``'s lock in a
    way that excludes this run: any holder (``shared`` False, a whole run) or an exclusive one
    (``shared``: a ``--chunks`` run). A probe for early refusals; the run itself holds a
    :class:`FolderLock`."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    path = Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return  # no lock file (or none readable): nobody holds it
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)  # a probe never blocks a shared locker
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise FolderBusy(_busy_message(Path(folder), _read_body(fd)), folder) from None
            return
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
    if not shared and shared_holders(folder):
        raise FolderBusy(_busy_message(Path(folder), {}), folder)


def _read_body(fd: int) -> dict:
    try:
        raw = os.pread(fd, 65536, 0)
        body = json.loads(raw.decode("utf-8")) if raw.strip() else {}
    except (OSError, ValueError):
        return {}
    return body if isinstance(body, dict) else {}
