"""Where the shipped data and campaigns are, installed or in a source checkout.

The repository keeps ``data/`` (vehicles, aero tables, winds) and ``campaigns/`` at its top
level; a wheel installs them inside the package as ``taichi_launch/data/`` and
``taichi_launch/campaigns/`` (``pyproject.toml``, ``[tool.setuptools]``). Both layouts keep the
two folders side by side, so the campaign files' ``../data/...`` paths work in either.
:func:`shipped_dir` is the one resolver: it looks in the installed package first
(``importlib.resources``) and then in the source checkout the package was imported from
(an editable install such as ``./tl``'s ``.venv``, or ``PYTHONPATH=.``).

    >>> from taichi_launch import resources
    >>> resources.data_file("vehicles", "reference_launcher.toml").name
    'reference_launcher.toml'
    >>> "mc_seed" in resources.shipped_campaigns()
    True
"""

from __future__ import annotations

import errno
import importlib.resources
import os
import stat
from pathlib import Path

from taichi_launch.errors import InputError

__all__ = ["SHIPPED_PREFIX", "shipped_dir", "data_file", "shipped_path", "shipped_campaigns", "campaign_file"]

#: The prefix that names a shipped data file from a user's file or call, wherever a data path is
#: taken: ``shipped:vehicles/vega_class.toml``, ``shipped:wind/moderate_ned.csv`` (the path under
#: the shipped ``data/`` folder, installed or in a checkout; ``data_file``).
SHIPPED_PREFIX = "shipped:"

_KINDS = ("data", "campaigns")


def shipped_dir(kind: str) -> Path:
    """The folder of the shipped ``"data"`` or ``"campaigns"`` as a real path on disk.

    Installed (wheel): ``<site-packages>/taichi_launch/<kind>``. Source checkout or editable
    install: ``<repository>/<kind>``. Raises RuntimeError when neither exists (a broken
    install: the package data were not installed).
    """
    if kind not in _KINDS:
        raise ValueError(f"unknown shipped folder {kind!r}; expected one of {_KINDS}")
    package = Path(str(importlib.resources.files("taichi_launch")))
    for candidate in (package / kind, package.parent / kind):
        if candidate.is_dir():
            return candidate
    raise RuntimeError(
        f"the shipped {kind}/ folder is missing: looked in {package / kind} "
        f"(installed package) and {package.parent / kind} (source checkout); "
        "reinstall taichi-launch"
    )


def data_file(*parts: str) -> Path:
    """A shipped data file, e.g. ``data_file("wind", "moderate_ned.csv")`` (need not exist)."""
    return shipped_dir("data").joinpath(*parts)


def shipped_path(value) -> Path | None:
    """The shipped data file that ``value`` names with SHIPPED_PREFIX (``"shipped:wind/x.csv"``
    -> ``<data>/wind/x.csv``), None when value does not start with the prefix. Raises
    InputError naming the value and the shipped folder when no such file is shipped."""
    if not isinstance(value, (str, Path)) or not str(value).startswith(SHIPPED_PREFIX):
        return None
    rel = str(value)[len(SHIPPED_PREFIX) :].strip().lstrip("/")
    rel = rel[len("data/") :] if rel.startswith("data/") else rel
    p = data_file(*Path(rel).parts) if rel else shipped_dir("data")
    if not rel or not p.is_file():
        kinds = ", ".join(sorted(d.name for d in shipped_dir("data").iterdir() if d.is_dir()))
        raise InputError(
            f"a shipped data file, {SHIPPED_PREFIX}<folder>/<file> with a folder of {shipped_dir('data')} ({kinds})",
            column="shipped",
            found=str(value),
        )
    return p


def shipped_campaigns() -> dict[str, Path]:
    """The shipped campaign files by name (file stem), sorted by name."""
    return {p.stem: p for p in sorted(shipped_dir("campaigns").glob("*.toml"))}


def campaign_file(name_or_path: str | Path | None) -> Path:
    """Resolve the campaign argument of ``taichi-launch campaign``.

    None -> the shipped ``default`` campaign; an existing file -> that file (relative to the
    working folder); otherwise a shipped campaign name (``mc_seed`` or ``mc_seed.toml``), also
    where a folder of that name is in the working folder (a folder is no campaign file).
    Raises InputError naming the argument and the shipped names when it is neither.
    """
    shipped = shipped_campaigns()
    if name_or_path is None:
        return shipped["default"]
    p = Path(name_or_path).expanduser()
    if p.is_file():
        return resolve(p)
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    bare = p.parent == Path(".") and name in shipped
    if bare and p.is_dir():  # a folder is never a campaign file: the shipped name is meant
        return shipped[name]
    if os.path.lexists(p):  # there, but not a readable file: a folder, a symlink loop
        raise InputError(f"a campaign file; {p} is {file_problem(p)}", column="campaign")
    if bare:
        return shipped[name]
    raise InputError(
        f"an existing campaign file or a shipped campaign name ({', '.join(shipped)})",
        column="campaign",
        found=str(name_or_path),
    )


def file_problem(path: str | Path) -> str | None:
    """Why ``path`` is not a readable regular file, in words ("no such file", "a symlink loop",
    "a folder, not a file", ...); None when it is one."""
    try:
        st = os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "a symlink loop (the link points back at itself)"
        if exc.errno == errno.ENOENT:
            return "a broken symlink (its target does not exist)" if os.path.islink(path) else "no such file"
        if exc.errno == errno.ENOTDIR:
            return "a part of the path is a file, not a folder"
        if exc.errno in (errno.EACCES, errno.EPERM):
            return "not readable (permission denied)"
        if exc.errno == errno.ENAMETOOLONG:
            return "a path too long for the file system"
        return exc.strerror or str(exc)
    except ValueError:  # an embedded NUL byte
        return "not a path (it holds a NUL character)"
    if stat.S_ISDIR(st.st_mode):
        return "a folder, not a file"
    if not stat.S_ISREG(st.st_mode):
        return "not a regular file (a device, pipe or socket)"
    if not os.access(path, os.R_OK):
        return "not readable (permission denied)"
    return None


def resolve(path: str | Path) -> Path:
    """An absolute path with the symlinks that can be followed resolved (os.path.realpath): a
    symlink loop is left as it is (``Path.resolve`` raises RuntimeError on one), so that
    :func:`file_problem` can name it."""
    try:
        return Path(os.path.realpath(Path(path).expanduser()))
    except (OSError, ValueError, RuntimeError):
        return Path(os.path.abspath(Path(path)))
