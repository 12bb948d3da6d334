"""Loader for mean-wind profile CSV files (thesis §5.2.5, Table 5.4; design.md "File formats").

Format (read with :func:`taichi_launch.inputs.csvtable.read_csv_table`)::

    # frame: NED                       <- optional metadata line before the header
    altitude_m,north_mps,east_mps,down_mps
    3500,-4.0,6.5,0.10
    ...

* NED files have the columns ``altitude_m, north_mps, east_mps, down_mps``; ENU files
  ``altitude_m, east_mps, north_mps, up_mps`` (any column order; names case-insensitive);
* ``altitude_m``: geometric altitude in m, strictly increasing; at least one row (one row is
  a constant wind); every cell a finite number;
* the frame comes from the ``frame`` argument (the config), the ``# frame:`` line, or the
  columns (``down_mps`` -> NED, ``up_mps`` -> ENU); sources that disagree are an error.

ENU is mapped to NED on load: north = north, east = east, down = -up.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_launch.errors import InputError
from taichi_launch.inputs.csvtable import CsvTable, read_csv_table, read_lines, require_increasing

__all__ = ["FRAME_COLUMNS", "WindProfile", "load_wind_csv"]

FRAME_COLUMNS = {
    "NED": ("altitude_m", "north_mps", "east_mps", "down_mps"),
    "ENU": ("altitude_m", "east_mps", "north_mps", "up_mps"),
}
_VERTICAL = {"down_mps": "NED", "up_mps": "ENU"}


@dataclass(frozen=True)
class WindProfile:
    """A mean-wind table in NED components.

    altitude_m: (K,) geometric altitude, m, strictly increasing.
    wind_N: (K, 3) wind velocity, m/s, NED components [north, east, down].
    frame_in: the frame the file was written in, "NED" or "ENU".
    path: the file read.
    """

    altitude_m: np.ndarray
    wind_N: np.ndarray
    frame_in: str
    path: str


def load_wind_csv(path: str | Path, frame: str | None = None) -> WindProfile:
    """Host-only. Read a wind CSV file into a :class:`WindProfile` (NED components).

    path: the CSV file. frame: "NED", "ENU" (case-insensitive) or None, the frame named by
    the config; None lets the file's ``# frame:`` line or its columns decide.
    Raises InputError naming the file, line and column for: a missing file, a missing or
    unknown column, a non-number, NaN or infinite cell, altitudes that do not strictly
    increase, an unknown frame name, a config frame that disagrees with the file's
    ``# frame:`` line, columns that do not match the frame, or no way to tell the frame.
    """
    path = Path(path)
    loose = read_csv_table(path, required=["altitude_m"], optional=["north_mps", "east_mps", "down_mps", "up_mps"])
    declared, source = _declared_frame(path, loose, frame)
    if declared is None:
        declared, source = _frame_from_columns(path, loose)
    table = _read_frame_columns(path, declared, source)
    require_increasing(table, "altitude_m")
    c = table.columns
    if declared == "NED":
        down = c["down_mps"]
    else:
        down = 0.0 - c["up_mps"]  # 0.0 - x, not -x: an up of 0.0 gives a down of +0.0
    wind_N = np.stack([c["north_mps"], c["east_mps"], down], axis=1)
    altitude_m = c["altitude_m"].copy()
    for arr in (altitude_m, wind_N):
        arr.flags.writeable = False  # a shared table: nobody edits it in place
    return WindProfile(altitude_m=altitude_m, wind_N=wind_N, frame_in=declared, path=str(path))


def _frame_name(value: str, path: Path, row: int | None, source: str) -> str:
    name = value.strip().upper()
    if name not in FRAME_COLUMNS:
        raise InputError(f"a wind frame 'NED' or 'ENU' ({source})", file=path, row=row, column="frame", found=value)
    return name


def _declared_frame(path: Path, table: CsvTable, frame: str | None):
    """The frame named by the config and/or the ``# frame:`` line; (None, None) if neither."""
    config = None if frame is None else _frame_name(str(frame), path, None, "the config")
    if "frame" not in table.meta:
        return config, (None if config is None else "the config")
    line = _meta_line(path, "frame")
    meta = _frame_name(table.meta["frame"], path, line, "the '# frame:' line")
    if config is not None and meta != config:
        raise InputError(f"the frame given in the config ({config!r})", file=path, row=line, column="frame", found=meta)
    return meta, f"the '# frame:' line {line}"


def _frame_from_columns(path: Path, table: CsvTable):
    """Infer the frame from the vertical column (down_mps -> NED, up_mps -> ENU)."""
    found = sorted({_VERTICAL[c] for c in table.columns if c in _VERTICAL})
    if len(found) != 1:
        raise InputError(
            "exactly one of the columns 'down_mps' (NED) or 'up_mps' (ENU), "
            "or a '# frame: NED|ENU' line, or a frame in the config",
            file=path,
            row=_header_line(path),
            column="down_mps/up_mps",
            found=sorted(table.columns),
        )
    return found[0], "the columns"


def _read_frame_columns(path: Path, frame: str, source: str) -> CsvTable:
    """Read exactly the columns of ``frame``; re-raise a column error with the frame named."""
    cols = list(FRAME_COLUMNS[frame])
    try:
        return read_csv_table(path, required=cols)
    except InputError as err:
        raise InputError(
            f"the {frame} wind columns {cols} (frame {frame} from {source})",
            file=err.file,
            row=err.row,
            column=err.column,
            found=err.found,
        ) from None


def _scan(path: Path):
    """(line number, stripped text) of the non-empty lines up to and including the header."""
    with contextlib.nullcontext(read_lines(path)) as fh:
        for lineno, raw in enumerate(fh, start=1):
            text = raw.strip()
            if text:
                yield lineno, text
                if not text.startswith("#"):
                    return


def _meta_line(path: Path, key: str) -> int | None:
    """Line number of the last ``# key: value`` metadata line (the one read_csv_table keeps)."""
    found = None
    for lineno, text in _scan(path):
        name, sep, _ = text[1:].partition(":")
        if text.startswith("#") and sep and name.strip().lower() == key:
            found = lineno
    return found


def _header_line(path: Path) -> int | None:
    """Line number of the header (the first non-comment, non-empty line)."""
    last = None
    for lineno, text in _scan(path):
        last = lineno if not text.startswith("#") else None
    return last
