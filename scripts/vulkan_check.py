"""Vulkan check (issue 29 item 3; a check by hand, not a test): the ensemble kernel compiled
for Taichi's ``vulkan`` backend with the polynomial transcendentals (kernels/polymath.py), run,
and compared with the numpy twin.

    python scripts/vulkan_check.py [--duration 2.0] [--out reports/gpu/vulkan.json]

On a host without a GPU, Mesa's software driver lavapipe (Debian: ``apt-get install
mesa-vulkan-drivers libvulkan1``; it has shaderFloat64 and shaderInt64) makes this a compile
check and a correctness check, not a speed figure. It prints and writes: the device Vulkan
reports, the first run's wall time (compile included), and the largest deviation of the
kernel's history from the numpy twin's per column (relative to the column's largest |value|).
Exit status 0 when the kernel compiled and ran, 1 when Vulkan is not usable.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _device() -> str:
    exe = shutil.which("vulkaninfo")
    if exe is None:
        return "unknown (no vulkaninfo)"
    out = subprocess.run([exe], capture_output=True, text=True)
    names = [ln.split("=", 1)[1].strip() for ln in out.stdout.splitlines() if "deviceName" in ln]
    return names[0] if names else "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="flight time [s] (default 2)")
    ap.add_argument("--out", type=Path, default=REPO / "reports" / "gpu" / "vulkan.json")
    args = ap.parse_args()
    from taichi_launch import api
    from taichi_launch.kernels import runtime

    try:
        runtime.init("vulkan")
    except RuntimeError as exc:
        print(f"vulkan_check: no Vulkan device: {exc}", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    got = api.simulate(backend="taichi", arch="vulkan", duration=args.duration).history
    first_s = time.perf_counter() - t0
    ref = api.simulate(backend="numpy", duration=args.duration).history
    dev = {}
    for c in ref.columns:
        if ref[c].dtype.kind == "f" and c in got:
            a, b = got[c].to_numpy(), ref[c].to_numpy()
            scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 1.0
            both_nan = np.isnan(a) & np.isnan(b)
            d = np.where(both_nan, 0.0, np.abs(a - b) / (scale or 1.0))
            dev[c] = float(np.nanmax(np.where(np.isnan(d), np.inf, d)))
    worst = sorted(dev.items(), key=lambda kv: -kv[1])[:8]
    result = dict(
        device=_device(),
        math="poly",
        duration_s=args.duration,
        first_run_s=round(first_s, 2),
        max_rel_deviation=max(dev.values()),
        worst_columns=dict(worst),
        agrees_1e9=bool(max(dev.values()) <= 1e-9),
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
