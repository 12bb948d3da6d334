"""Sanity limits checked before anything is created or allocated: the time step against what
the models resolve, and the memory a run needs against what the machine has.

* :data:`DT_MAX_S` — the largest time step accepted without ``simulation.allow_coarse_dt =
  true`` (campaigns) or ``--allow-coarse-dt`` (simulate). Above it the models are not resolved:
  the default 1/60 s is what the TVC loop (gimbal rate limit, PD gains) and the attitude
  dynamics were designed and tested at, and the Dryden filters' time constants L/V are a
  fraction of a second near the ground (L_w = h at low altitude); at dt = 5 s a member flies to
  status ``ok`` with alpha of 130-170 deg. 0.1 s is six default steps.
* :func:`memory_estimate` / :func:`check_memory` — bytes a campaign or a simulate run needs:
  the drawn members and summary rows of all members, the working state of one chunk and the
  decimated histories (as raw arrays, DataFrames and the combined table); refused with the
  estimate when it exceeds the memory available (``MemAvailable`` of /proc/meminfo, else the
  physical memory).
"""

from __future__ import annotations

import os

from taichi_launch.errors import InputError

__all__ = [
    "DT_MAX_S",
    "check_dt",
    "memory_estimate",
    "available_memory",
    "check_memory",
    "fmt_bytes",
]

DT_MAX_S = 0.1
#: Bytes per member of all members: drawn inputs (~100 B), the members table, the summary rows
#: (~150 float64 columns) of the chunks and of the combined table.
BYTES_PER_MEMBER = 3_000
#: Working bytes per member of a running chunk (numpy reference: state plus the (N, 3, 3)
#: temporaries of a step; the Taichi fields are 1,224 B per member).
BYTES_PER_CHUNK_MEMBER = 20_000
#: float64 values per history sample: the declared columns plus member, lat, lon, h_geodetic.
HISTORY_VALUES = 44
#: Copies of a history held at once (raw array, DataFrame, Parquet buffers / concatenation).
HISTORY_COPIES = 3


def check_dt(dt: float, allow: bool, error) -> None:
    """Refuse ``dt`` > DT_MAX_S unless ``allow``; ``error(expected, found)`` builds the InputError."""
    if dt > DT_MAX_S and not allow:
        raise error(
            f"a time step <= {DT_MAX_S} s: with dt = {dt:g} s the TVC loop, the attitude dynamics and "
            "the Dryden turbulence filters are not resolved (the default is 1/60 s); set "
            "simulation.allow_coarse_dt = true (simulate: --allow-coarse-dt) to run it anyway",
            dt,
        )


def memory_estimate(n_members: int, chunk: int, n_history: int, n_history_chunk: int, n_samples: int) -> int:
    """Bytes a run needs: all members (n_members), one chunk's working state (chunk members),
    the histories of n_history members in the combined table and of n_history_chunk members
    in the running chunk, n_samples samples each."""
    sample = HISTORY_VALUES * 8 * int(n_samples)
    return int(
        n_members * BYTES_PER_MEMBER
        + chunk * BYTES_PER_CHUNK_MEMBER
        + n_history * sample * 2
        + n_history_chunk * sample * HISTORY_COPIES
    )


def available_memory() -> int | None:
    """Bytes of memory available now (MemAvailable), else the physical memory; None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def fmt_bytes(n: float) -> str:
    """Bytes as "512 kB", "3.2 GB", "58 TB" (powers of 1000)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def check_memory(
    n_members: int,
    chunk: int,
    n_history: int,
    n_history_chunk: int,
    n_samples: int,
    file=None,
    column: str | None = None,
    advice: str = "",
    available: int | None = None,
) -> int:
    """Refuse (InputError naming ``file``/``column``, with the estimate) a run whose
    :func:`memory_estimate` exceeds the available memory; returns the estimate."""
    need = memory_estimate(n_members, chunk, n_history, n_history_chunk, n_samples)
    have = available_memory() if available is None else available
    if have is not None and need > have:
        raise InputError(
            f"a run that fits in memory: {n_members:,} members ({chunk:,} per chunk) and {n_history:,} "
            f"saved histories of {n_samples:,} samples need about {fmt_bytes(need)}, and this machine has "
            f"{fmt_bytes(have)} available{'; ' + advice if advice else ''}",
            file=file,
            column=column,
        )
    return need
