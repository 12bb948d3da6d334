"""Kernel speed of two versions side by side in one run (alternating, same machine state).

    python scripts/bench_compare.py OLD_COMMIT [--members 10000] [--steps 600] [--rounds 3]

Checks OLD_COMMIT out into a temporary git worktree, then alternates subprocesses that time
the Taichi kernel of the old tree and of this working tree on the same workload (after a
warm-up run that compiles or loads the kernel), ``--rounds`` times each, and writes the
medians to ``reports/bench/compare.csv``. Two workloads: ``thesis-setup`` (the old defaults:
thesis turbulence, improved attitude scheme, nearest-lower atmosphere - the same work in both
versions) and ``defaults`` (each version's own defaults: the new one integrates the attitude
inside RK4 and interpolates the atmosphere).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys, time
root = sys.argv[1]
if sys.argv[5] == "isolate":  # the old tree: drop the editable-install finder, tree first on the path
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
    sys.path.insert(0, root)
import numpy as np
from taichi_launch import api
from taichi_launch.kernels.backend import Session
n, steps, workload = int(sys.argv[2]), int(sys.argv[3]), json.loads(sys.argv[4])
def setup(k):
    return api.make_setup(n_members=n, seed=np.arange(n, dtype=np.uint64) + 1, duration=k / 60.0,
                          history_members=np.arange(0), **workload)
s = Session("cpu")
s.run(setup(60))                     # compile (or load from the offline cache)
t0 = time.perf_counter()
s.run(setup(steps))
print(json.dumps({"run_s": time.perf_counter() - t0, "file": api.__file__}))
"""

WORKLOADS = {
    "thesis-setup": {"turbulence": "thesis", "attitude_scheme": "improved", "atmosphere_interpolate": False},
    "defaults": {},
}


def _time(root: Path, n: int, steps: int, workload: dict) -> float:
    mode = "installed" if root == REPO else "isolate"
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(root), str(n), str(steps), json.dumps(workload), mode],
        capture_output=True,
        text=True,
        check=True,
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if not res["file"].startswith(str(root)):
        raise RuntimeError(f"imported {res['file']}, expected a module under {root}")
    return res["run_s"]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", help="git commit of the old version")
    p.add_argument("--members", type=int, default=10000)
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(
            ["git", "-C", str(REPO), "worktree", "add", "--detach", str(old), args.old], check=True, capture_output=True
        )
        link = old / "taichi_launch" / "kernels"
        if not link.exists():  # commits before the tracked symlink
            link.symlink_to(old / "kernels")
        try:
            for name, wl in WORKLOADS.items():
                times = {"old": [], "new": []}
                for _ in range(args.rounds):
                    for label, root in (("old", old), ("new", REPO)):
                        times[label].append(_time(root, args.members, args.steps, wl))
                        print(name, label, f"{times[label][-1]:.3f} s", flush=True)
                for label in ("old", "new"):
                    med = statistics.median(times[label])
                    rows.append(
                        dict(
                            workload=name,
                            version=label,
                            commit=args.old if label == "old" else "working tree",
                            members=args.members,
                            steps=args.steps,
                            median_run_s=med,
                            member_steps_per_s=args.members * args.steps / med,
                            runs_s=" ".join(f"{t:.3f}" for t in times[label]),
                        )
                    )
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(old)], capture_output=True)
    df = pd.DataFrame(rows)
    out = REPO / "reports" / "bench" / "compare.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    print(df.to_string(index=False))
    for name in WORKLOADS:
        r = df[df.workload == name].set_index("version")["member_steps_per_s"]
        print(f"{name}: new/old = {r['new'] / r['old']:.3f}")
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
