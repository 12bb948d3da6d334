"""GPU check (issue 29 item 3; a check, not a test): the ensemble kernel on ``cuda`` at
10^5-10^6 members, and the default campaign on ``cuda``, with their results written.

Ready to run on a machine with an NVIDIA GPU (the ``device`` tool's machines):

    python scripts/gpu_check.py [--members 100000 300000 1000000] [--steps 600] [--repeats 3]
                                [--campaign-members 100000] [--no-campaign] [--out DIR]

What it writes under ``--out`` (default ``reports/gpu/<date-time>/``):

- ``device.json``: the GPU (``nvidia-smi``'s name, driver, memory), Taichi's version, the host;
- ``bench-cuda.csv``: per member count, the bench workload (``taichi_launch.tools.bench``: reference
  launcher, moderate wind, thesis turbulence, TVC, 600 steps of 1/60 s from the pad) on the
  kernel on ``cuda``: median seconds of ``--repeats`` runs after a warm-up run (the compile is
  timed apart, ``compile_s``), member-steps/s;
- ``campaign/``: ``taichi-launch campaign default --arch cuda --members M`` (its Parquet,
  manifest and report), with its wall time and the run's split in ``campaign.json``.

Where no CUDA GPU is usable (no driver, no device, Taichi falling back to the CPU), it prints
one line ``gpu_check: no CUDA GPU: ...`` on stderr and exits with status 1, before any work.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _nvidia_smi() -> dict:
    """The first GPU as nvidia-smi reports it ({} without nvidia-smi)."""
    exe = shutil.which("nvidia-smi")
    if exe is None:
        return {}
    q = "name,driver_version,memory.total,compute_cap"
    try:
        out = subprocess.run(
            [exe, f"--query-gpu={q}", "--format=csv,noheader"], capture_output=True, text=True, timeout=30
        )
    except (OSError, subprocess.SubprocessError):
        return {}
    line = out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else ""
    return dict(zip(q.split(","), (x.strip() for x in line.split(",")))) if line else {}


def probe() -> dict:
    """Initialise Taichi on cuda in this process; raise RuntimeError (one line) without a GPU."""
    gpu = _nvidia_smi()
    try:
        from taichi_launch.kernels import runtime

        runtime.init("cuda")
    except Exception as exc:  # noqa: BLE001 - any failure to start CUDA is "no GPU" here
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise RuntimeError(why if gpu else f"nvidia-smi not found; {why}") from None
    import taichi as ti

    return dict(gpu=gpu, taichi=".".join(map(str, ti.__version__)), host=platform.platform(), python=sys.version)


def bench_rows(members: list[int], steps: int, repeats: int) -> list[dict]:
    """The bench workload on cuda at each member count: compile (first run) and median run."""
    import numpy as np

    from taichi_launch.kernels.backend import Session
    from taichi_launch.tools import bench

    session = Session("cuda")
    rows = []
    t0 = time.perf_counter()
    session.run(bench._setup(members[0], 60))
    compile_s = time.perf_counter() - t0
    for n in members:
        runs = bench.time_taichi(n, steps, repeats, session)
        med = float(np.median(runs))
        rows.append(
            dict(
                backend="taichi",
                arch="cuda",
                members=n,
                steps=steps,
                median_s=med,
                runs_s=" ".join(f"{r:.4f}" for r in runs),
                member_steps_per_s=n * steps / med,
                compile_s=compile_s,
            )
        )
        print(f"cuda: {n} members x {steps} steps: {med:.3f} s, {n * steps / med / 1e6:.2f} M member-steps/s")
    return rows


def run_campaign(members: int, out: Path) -> dict:
    """``taichi-launch campaign default --arch cuda`` in a subprocess, into out."""
    cmd = [
        sys.executable,
        "-m",
        "taichi_launch.cli",
        "campaign",
        "default",
        "--arch",
        "cuda",
        "--members",
        str(members),
        "--out",
        str(out),
        "--force",
    ]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    info = dict(command=" ".join(cmd[2:]), members=members, wall_s=wall, returncode=done.returncode)
    info["stdout_tail"] = done.stdout[-4000:]
    info["stderr_tail"] = done.stderr[-4000:]
    manifest = out / "manifest.json"
    if manifest.exists():
        m = json.loads(manifest.read_text())
        chunks = list(m.get("chunks", {}).values())
        info["chunks_s"] = float(m.get("wall_s_chunks", float("nan")))
        for key in ("build", "first_window", "run"):
            info[f"{key}_s"] = sum(float(c.get(key, 0.0)) for c in chunks)
    print(f"campaign default on cuda, {members} members: {wall:.1f} s, exit {done.returncode}")
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", type=int, nargs="+", default=[100_000, 300_000, 1_000_000], metavar="N")
    ap.add_argument("--steps", type=int, default=600, metavar="S", help="steps per bench run (600 = 10 s)")
    ap.add_argument("--repeats", type=int, default=3, metavar="R")
    ap.add_argument("--campaign-members", type=int, default=100_000, metavar="M")
    ap.add_argument("--no-campaign", action="store_true", help="the bench only")
    ap.add_argument("--out", default=None, metavar="DIR")
    args = ap.parse_args(argv)
    os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")  # Taichi's banner and fallback warnings
    os.environ.setdefault("TI_LOG_LEVEL", "error")
    try:
        device = probe()
    except RuntimeError as exc:
        print(f"gpu_check: no CUDA GPU: {exc}", file=sys.stderr)
        return 1
    out = Path(args.out) if args.out else REPO / "reports" / "gpu" / time.strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    (out / "device.json").write_text(json.dumps(device, indent=1) + "\n")
    import pandas as pd

    pd.DataFrame(bench_rows(args.members, args.steps, args.repeats)).to_csv(out / "bench-cuda.csv", index=False)
    if not args.no_campaign:
        info = run_campaign(args.campaign_members, out / "campaign")
        (out / "campaign.json").write_text(json.dumps(info, indent=1) + "\n")
        if info["returncode"] != 0:
            print(
                f"gpu_check: the campaign failed (exit {info['returncode']}): see {out / 'campaign.json'}",
                file=sys.stderr,
            )
            return 1
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
