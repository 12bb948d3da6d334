"""Replay of one campaign member alone on the numpy reference (``taichi-launch replay``): its
history at every step and its summary row against the saved one.

Split out of :mod:`taichi_launch.batch.run` (issue 30), which re-exports every name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.batch.folder import _read_parquet, chunk_paths, load_folder_campaign, read_manifest, verify_chunk
from taichi_launch.batch.progress import RunProgress
from taichi_launch.errors import InputError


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
