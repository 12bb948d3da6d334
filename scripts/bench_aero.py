"""Cost of each aero option of issue 13 on the kernel, measured side by side with the machinery
of ``taichi-launch bench`` (taichi_launch.tools.bench: its workload, warm-up and timing).

Run ``python scripts/bench_aero.py [--members N] [--steps S] [--repeats R]``. Every configuration
is the bench workload (reference launcher from the pad, moderate wind, `thesis` turbulence, TVC,
Earth rotation, 600 steps) with another aerodynamic model; each has its own compiled Session,
warmed up first; then the configurations run in turn, ``--repeats`` rounds, and the median of
each is reported with its ratio to the sparse table (the thesis's model, the default vehicle).
Writes reports/bench/aero_options.csv.

Configurations (vehicle files written to a temporary folder, tables from data/aero/):
  off        aero off (simulation.aero = false)
  sparse     data/vehicles/reference_launcher.toml (Table 5.5 format, one angle per coefficient)
  missile    one N-D contribution: C_A, C_N, C_m over (Mach, alpha_tot) in the missile convention
  bands      missile + Mach bands (3 bands on ca, cn, cm)
  damping    bands + the slender-body damping table over Mach (= reference_launcher_nd.toml)
  wind_inc   damping + a wind-axis drag increment over Mach (a fourth table, one more contribution)
  local      wind_inc with the increment at its own (local) airflow (a second flow)
  sparse_damp the sparse table plus the damping contribution
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
VEH = (ROOT / "data" / "vehicles" / "reference_launcher.toml").read_text()
AERO = ROOT / "data" / "aero"

BODY = f"""
[[aero]]
name = "body"
axes = "missile"
table = "{AERO / "reference_launcher_missile.csv"}"
"""
BANDS = "mach_bands = [0.8, 1.2]\nband_scale = { ca = [1.0, 1.0, 1.0], cn = [1.0, 1.0, 1.0], cm = [1.0, 1.0, 1.0] }\n"
DAMP = f"""
[[aero]]
name = "damping"
table = "{AERO / "reference_launcher_damping.csv"}"
"""
INC = f"""
[[aero]]
name = "increment"
axes = "wind"
table = "{AERO / "sounding_rocket_protuberances.csv"}"
moment_reference_point_m = [20.0, 0.0, 0.0]
"""


def vehicles(folder: Path) -> dict[str, tuple[Path, bool]]:
    sparse = VEH.replace(
        'aero_table = "../aero/reference_launcher.csv"', f'aero_table = "{AERO / "reference_launcher.csv"}"'
    )
    nd = VEH.replace('aero_table = "../aero/reference_launcher.csv"\n', "")
    at = nd.index("[[body]]")

    def write(name, text):
        p = folder / f"{name}.toml"
        p.write_text(text)
        return p

    parts = {
        "missile": BODY,
        "bands": BODY + BANDS,
        "damping": BODY + BANDS + DAMP,
        "wind_inc": BODY + BANDS + DAMP + INC,
        "local": BODY + BANDS + DAMP + INC + "local_flow = true\n",
    }
    out = {"off": (write("off", sparse), False), "sparse": (write("sparse", sparse), True)}
    for name, extra in parts.items():
        out[name] = (write(name, nd[:at] + extra + "\n" + nd[at:]), True)
    at_s = sparse.index("[[body]]")
    out["sparse_damp"] = (write("sparse_damp", sparse[:at_s] + DAMP + "\n" + sparse[at_s:]), True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--members", type=int, default=10000)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=ROOT / "reports" / "bench")
    args = p.parse_args(argv)
    from taichi_launch.kernels.backend import Session
    from taichi_launch.tools import bench

    base = dict(bench.WORKLOAD)
    with tempfile.TemporaryDirectory() as tmp:
        configs = vehicles(Path(tmp))

        def setup(name, steps):
            path, aero_on = configs[name]
            bench.WORKLOAD = dict(base, vehicle=path, aero=aero_on)
            try:
                return bench._setup(args.members, steps)
            finally:
                bench.WORKLOAD = base

        sessions = {}
        for name in configs:
            t0 = time.perf_counter()
            sessions[name] = Session("cpu")
            sessions[name].run(setup(name, 60))  # compile (or load from the offline cache)
            print(f"{name}: ready in {time.perf_counter() - t0:.1f} s", flush=True)
        times: dict[str, list[float]] = {n: [] for n in configs}
        for r in range(args.repeats):
            for name in configs:
                s = setup(name, args.steps)
                t0 = time.perf_counter()
                sessions[name].run(s)
                times[name].append(time.perf_counter() - t0)
                print(f"round {r + 1} {name}: {times[name][-1]:.3f} s", flush=True)
    ref = statistics.median(times["sparse"])
    rows = []
    for name, ts in times.items():
        med = statistics.median(ts)
        rows.append(
            dict(
                config=name,
                members=args.members,
                steps=args.steps,
                median_run_s=med,
                member_steps_per_s=args.members * args.steps / med,
                time_vs_sparse=med / ref,
                runs_s=" ".join(f"{t:.3f}" for t in ts),
            )
        )
    df = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out / "aero_options.csv", index=False)
    with pd.option_context("display.width", 160):
        print(df.drop(columns="runs_s").to_string(index=False))
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
