"""The ``taichi-launch`` command: simulate, campaign, report, replay, export, compare, bench.

Conventions: results (tables, the paths written) go to stdout; messages and progress go to
stderr through ``logging`` (``-q``: warnings and errors only, no progress bar; ``-v``: debug
messages, Taichi's banner and log). Bad input (a file, a key, an option value) ends with one
line ``taichi-launch: error: ...`` on stderr and exit status 2; a replay outside its tolerance
exits 1. Files are SI (angles in rad) with the unit of each CSV column in its header
(``alpha[rad]``); printed tables use the report's units (deg, kPa, kN), named in their headers.

The package holds one module a command (``simulate``, ``campaign``, ``weather``, ``folders``:
report, replay, export and compare; ``bench``), the shared option types and folders
(``common``), and ``main``: the parser, logging and the one error exit.
"""

from taichi_launch.cli.main import EPILOG, build_parser, fail, main, setup_logging

__all__ = ["EPILOG", "build_parser", "fail", "main", "setup_logging"]
