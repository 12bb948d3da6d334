"""Shared pieces of the command line: the option types (numbers with their bounds), the output
folders (a fresh stamped folder, a writable one), the Taichi initialisation and ``--set``."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from taichi_launch.errors import InputError

log = logging.getLogger("taichi_launch")


def reports_root() -> Path:
    """The default output root: ./reports in the working folder."""
    return Path.cwd() / "reports"


# --------------------------------------------------------------------------- option types
def number(kind, lo=None, lo_open=False, what="", hi=None):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}{what}, found {text!r}"
            ) from None
        if kind is float and v != v:
            raise argparse.ArgumentTypeError(f"expected a number{what}, found {text!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"expected a value {'>' if lo_open else '>='} {lo}{what}, found {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"expected a value <= {hi}{what}, found {text!r}")
        return v

    return parse


POSITIVE_S = number(float, 0.0, True, " [s] > 0")
POSITIVE_INT = number(int, 1)
NONNEG_INT = number(int, 0)
SEED = number(int, 0, what=" (a 64-bit unsigned seed)", hi=2**64 - 1)
NONNEG_FLOAT = number(float, 0.0)
FLOAT = number(float)


# --------------------------------------------------------------------------- output folders
def fresh_folder(base: Path) -> Path:
    """base/<YYYYmmdd-HHMMSS>, with -2, -3, ... appended when that folder exists."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out, k = base / stamp, 2
    while out.exists():
        out, k = base / f"{stamp}-{k}", k + 1
    return out


def writable_folder(out: Path, force: bool, option: str = "--out", create: bool = True) -> Path:
    """``out`` created (``create``; else only checked); a non-empty existing folder needs --force
    (files are then replaced)."""
    if out.exists() and not out.is_dir():
        raise InputError("a folder, not a file", column=option, found=str(out))
    if out.exists() and any(out.iterdir()) and not force:
        raise InputError("an empty or new folder (pass --force to write over its files)", column=option, found=str(out))
    if not create:
        for parent in out.parents:  # a path through a file fails now, not after the run
            if parent.exists():
                if not parent.is_dir():
                    raise InputError("a folder path (a part of it is a file)", column=option, found=str(out))
                break
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from taichi_launch.batch import storage

        raise storage.io_error(exc, out, resume=False) from None
    return out


ARCHS = ("cpu", "cuda", "vulkan", "metal", "opengl", "gpu")


def init_taichi(arch: str) -> None:
    """Initialise Taichi (kernels.runtime.init, the one ti.init); an arch this machine lacks is
    bad input (exit 2), not a traceback."""
    from taichi_launch.kernels import runtime

    try:
        runtime.init(arch)
    except RuntimeError as exc:
        raise InputError(f"a Taichi arch available on this machine ({exc})", column="--arch", found=arch) from None


def add_overrides(p, help_text: str) -> None:
    """The repeatable ``--set KEY=VALUE`` campaign-key overrides (into ``args.overrides``)."""
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help_text)
