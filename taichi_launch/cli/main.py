"""The entry point: the parser of every command, logging, the one error exit, signals."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import time

from taichi_launch import __version__
from taichi_launch.cli.bench import add_bench
from taichi_launch.cli.campaign import add_campaign
from taichi_launch.cli.common import (
    log,
)
from taichi_launch.cli.folders import add_folder_commands
from taichi_launch.cli.simulate import add_simulate
from taichi_launch.cli.weather import add_weather
from taichi_launch.errors import InputError

EPILOG = """examples:
  taichi-launch campaign                    run the shipped default campaign (1,000 members, ~110 s of flight each)
  taichi-launch campaign mc_seed --members 50 --set simulation.duration_s=5
  taichi-launch campaign --list             the shipped campaigns
  taichi-launch simulate --duration 60 --seed 1 2 3
  taichi-launch report reports/default --single-file
  taichi-launch replay reports/default --member 7 --out reports/replay-7
  taichi-launch export reports/default --format netcdf
  taichi-launch compare reports/mc_seed reports/mc_seed_k_sigma
  taichi-launch weather era5.nc --site 5.24,-52.77 --times all --out winds/june
  taichi-launch help campaign               options of one command
Outputs go to ./reports/ unless --out is given."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``taichi-launch`` (all subcommands)."""
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("output")
    g.add_argument(
        "-q",
        "--quiet",
        dest="verbosity",
        action="store_const",
        const=-1,
        default=argparse.SUPPRESS,
        help="warnings and errors only, no progress bar",
    )
    g.add_argument(
        "-v",
        "--verbose",
        dest="verbosity",
        action="store_const",
        const=1,
        default=argparse.SUPPRESS,
        help="debug messages, Taichi's banner and log",
    )
    parser = argparse.ArgumentParser(
        prog="taichi-launch",
        parents=[common],
        description="Launcher-ascent 6-DOF simulator for Monte Carlo campaigns of "
        "aerodynamic loads (numpy reference, Taichi ensemble kernel).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_simulate(sub, common)
    add_campaign(sub, common)
    add_folder_commands(sub, common)
    add_bench(sub, common)
    add_weather(sub, common)
    h = sub.add_parser("help", help="show the options of a command")
    h.add_argument("topic", nargs="?", default=None, metavar="COMMAND", help="a command name")
    h.set_defaults(func=lambda a: _help(parser, sub, a.topic))
    return parser


def _help(parser, sub, topic) -> int:
    if topic is None:
        parser.print_help()
        return 0
    if topic not in sub.choices:
        raise InputError(f"a command name ({', '.join(sorted(sub.choices))})", column="help", found=topic)
    sub.choices[topic].print_help()
    return 0


class _Handler(logging.StreamHandler):
    """Messages to stderr, through tqdm.write while a progress bar is on screen."""

    def emit(self, record):
        try:
            msg = self.format(record)
            from tqdm import tqdm

            tqdm.write(msg, file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging must not raise
            self.handleError(record)


def setup_logging(verbosity: int) -> None:
    """Logging for the CLI (-1 quiet, 0 normal, 1 verbose) and Taichi's banner and log level.

    Taichi prints its banner at import and its log at ti.init; both are silenced (environment
    ENABLE_TAICHI_HEADER_PRINT and TI_LOG_LEVEL, read by Taichi) unless verbose, or unless the
    user has set those variables.
    """
    level = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}[verbosity]
    root = logging.getLogger("taichi_launch")
    root.handlers[:] = []
    handler = _Handler()
    fmt = "%(levelname)s %(name)s: %(message)s" if verbosity > 0 else "%(message)s"
    handler.setFormatter(_Formatter(fmt))
    root.addHandler(handler)
    root.setLevel(level)
    root.propagate = False
    if verbosity <= 0:
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
        os.environ.setdefault("TI_LOG_LEVEL", "warn")


class _Formatter(logging.Formatter):
    def format(self, record):
        text = super().format(record)
        if record.levelno >= logging.WARNING and "%(levelname)" not in self._fmt:
            text = f"taichi-launch: {record.levelname.lower()}: {text}"
        return text


def fail(exc: BaseException) -> int:
    """The one error exit: one line on stderr, status 2 (an OSError is worded by
    storage.io_error: the file, what happened, what to do)."""
    if isinstance(exc, OSError):
        from taichi_launch.batch import storage

        exc = storage.io_error(exc, resume=False)
    elif isinstance(exc, MemoryError):
        exc = RuntimeError(
            "out of memory: lower the member count, the chunk size, the saved histories or the duration "
            "(a campaign resumes from its saved chunks with the same command)"
        )
    msg = " ".join(str(exc).split()) or type(exc).__name__
    print(f"taichi-launch: error: {msg}", file=sys.stderr)
    return 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (the folder's lock released, temporary files removed)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    """Entry point of the ``taichi-launch`` script; returns the exit status.

    OpenBLAS runs on one thread unless OPENBLAS_NUM_THREADS says otherwise (set here, before
    numpy is first imported): the host's BLAS calls are 3x3 products and small factorisations,
    and OpenBLAS's idle worker threads spin against the kernel's threads (~0.15 s of a default
    campaign on 2 cores, docs/performance.md)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return 0
    args = parser.parse_args(argv)
    setup_logging(getattr(args, "verbosity", 0))
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    import signal

    previous = None
    with contextlib.suppress(ValueError):  # not the main thread: leave SIGTERM alone
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    t_start = time.perf_counter()
    log.debug(
        "%s %s: %s",
        parser.prog,
        args.command,
        ", ".join(f"{k}={v!r}" for k, v in sorted(vars(args).items()) if k not in ("func", "verbosity")),
    )
    try:
        rc = args.func(args)
        log.debug("%s: done in %.2f s, exit status %s", args.command, time.perf_counter() - t_start, rc)
        return rc
    except (InputError, ValueError, OSError, MemoryError) as exc:
        return fail(exc)
    except KeyboardInterrupt as exc:
        again = "; run the same command to resume" if args.command == "campaign" else ""
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"taichi-launch: {what}{again}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
