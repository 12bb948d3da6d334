"""Scale-out benchmark (issue 16; a benchmark, not a test): the wall time of a campaign (default
``mc_large``) on one process and on N worker processes (``--workers N``), with the kernel
compile included (a cold Taichi offline cache: a fresh ``TI_OFFLINE_CACHE_FILE_PATH`` folder)
and excluded (the same folder, warm: the kernel is loaded from it).

Each run is the installed command in a subprocess, as a user runs it, into a fresh ``--out``
folder, with ``--no-report`` (the report is the same work either way and is not what scales):
``taichi-launch campaign CAMPAIGN --members M --no-report --no-progress -q [--workers N]``.
One process uses Taichi's default threads (all cores); each of N workers gets cores / N
threads (campaign.local_executor). Per run: the command's wall time [s] (process start to exit,
Python imports included), the campaign call's own time and the sum of the chunks' times [s]
from the manifest, the longest first kernel window of a chunk [s] (where a compile lands) and
the 1-minute load average before and after (other users of the machine slow every number).
Cold: ``--cold`` runs per mode (each with its own fresh cache); warm: ``--repeats`` runs after
them on the last cold run's cache. Rows of every run and one ``median`` row per (mode, cache)
go to ``--csv`` (default reports/bench/scaleout.csv).

    python scripts/bench_scaleout.py [--campaign mc_large] [--members M] [--workers 2]
                                     [--repeats 3] [--cold 1] [--csv reports/bench/scaleout.csv]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]


def one_run(campaign: str, members: int | None, workers: int, cache: Path, work: Path) -> dict:
    """One campaign run in a subprocess with Taichi's offline cache in ``cache``; returns its row."""
    out = Path(tempfile.mkdtemp(dir=work))
    cmd = [sys.executable, "-m", "taichi_launch.cli", "campaign", campaign, "--out", str(out / "run"),
           "--no-report", "--no-progress", "-q", "--workers", str(workers)]  # fmt: skip
    if members is not None:
        cmd += ["--members", str(members)]
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache))
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=work)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"bench_scaleout: {' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()[-400:]}")
    m = json.loads((out / "run" / "manifest.json").read_text())
    chunks = m["chunks"].values()
    shutil.rmtree(out, ignore_errors=True)
    return {
        "members": m["identity"]["n_members"],
        "chunks": len(m["chunks"]),
        "wall_s": wall,
        "campaign_call_s": m["wall_s_this_invocation"],
        "chunks_sum_s": m["wall_s_chunks"],
        "first_window_max_s": max(r.get("first_window", 0.0) for r in chunks),
        "load1_before": load0,
        "load1_after": os.getloadavg()[0],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--campaign", default="mc_large", help="a shipped campaign name or a file (default mc_large)")
    ap.add_argument("--members", type=int, default=None, help="override the member count (default: the campaign's)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the scale-out mode (default 2)")
    ap.add_argument("--repeats", type=int, default=3, help="warm runs per mode (default 3)")
    ap.add_argument("--cold", type=int, default=1, help="cold-cache runs per mode (default 1)")
    ap.add_argument("--csv", default=str(REPO / "reports" / "bench" / "scaleout.csv"), help="output CSV")
    args = ap.parse_args(argv)
    cpus = os.cpu_count() or 1
    modes = [("1 process", 1), (f"{args.workers} workers", args.workers)]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-scaleout-") as tmp:
        work = Path(tmp)
        for mode, workers in modes:
            threads = cpus if workers == 1 else max(1, cpus // workers)
            cache = work / "cache-none"
            runs = [("cold", k) for k in range(args.cold)] + [("warm", k) for k in range(args.repeats)]
            for kind, k in runs:
                if kind == "cold":
                    cache = Path(tempfile.mkdtemp(prefix="ticache-", dir=work))  # nothing compiled yet
                row = {"mode": mode, "workers": workers, "threads_per_process": threads, "cache": kind, "repeat": k}
                row.update(one_run(args.campaign, args.members, workers, cache, work))
                rows.append(row)
                print(
                    f"{mode:10s} {kind} #{k}: {row['wall_s']:7.1f} s (chunks {row['chunks_sum_s']:.1f} s, "
                    f"first window <= {row['first_window_max_s']:.1f} s, load {row['load1_before']:.2f})",
                    flush=True,
                )
    df = pd.DataFrame(rows)
    med = df.groupby(["mode", "workers", "threads_per_process", "cache"], sort=False).median(numeric_only=True)
    med = med.reset_index().assign(repeat="median")
    df = pd.concat([df, med], ignore_index=True)
    df["campaign"] = args.campaign
    df["machine"] = f"{platform.machine()}, {cpus} CPUs, {platform.platform()}"
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.csv, index=False, float_format="%.3f")
    print(med[["mode", "cache", "members", "wall_s", "chunks_sum_s", "first_window_max_s", "load1_before"]]
          .to_string(index=False, float_format=lambda x: f"{x:.2f}"))  # fmt: skip
    print(f"written {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
