"""Floating-point work of one member-step, the machine's float64 peak, and the fraction reached.

Host-only, for ``taichi-launch bench --profile``. The operations are counted in the optimised
LLVM IR that Taichi generates for the profile microkernels (:mod:`taichi_launch.profiling`)
compiled with one call per member: every ``fadd``/``fsub``/``fmul``/``fdiv``/``fneg`` counts
one flop per double lane, ``llvm.fma``/``llvm.fmuladd`` two, ``llvm.sqrt`` one (it is listed
apart too), and calls of libm functions (sin, cos, atan2, ...) are counted as transcendental
calls. The count is static: both arms of a branch count, so it is an upper bound of what one
call executes; loops left in the IR (after Taichi's compile-time unrolling and LLVM's) are
reported, since their bodies count once.

The peak: cores x clock x double lanes x 2 (FMA) x FMA units, for the scalar code the kernel is
(one member per thread, lanes = 1) and for the widest vector unit the CPU reports (AVX-512:
8 lanes), with the clock from /proc/cpuinfo (a VM's nominal clock; turbo is not visible).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

_BINOP = re.compile(r"=\s*(fadd|fsub|fmul|fdiv|fneg)\b[^<d]*(?:<(\d+) x double>|double)")
_CALL = re.compile(r"call [^@]*@([A-Za-z_][\w.]*)\(")
_LIBM = {"sin", "cos", "tan", "atan", "atan2", "asin", "acos", "exp", "log", "pow", "sinh", "cosh", "tanh", "log1p"}
_LIBM |= {f + "f" for f in _LIBM}


def count_ops(ll: str) -> dict:
    """Static operation counts of one LLVM IR module's kernel body functions.

    ll: LLVM IR text. Returns {"flops", "div", "sqrt", "transcendental", "loops"}: flops per the
    module docstring, divisions and square roots (also in flops), libm calls, and back-edges
    (a ``br`` to a label defined earlier in the same function) in the ``function_body``
    functions, i.e. loops whose bodies are counted once.
    """
    out = {"flops": 0, "div": 0, "sqrt": 0, "transcendental": 0, "loops": 0}
    in_body = False
    labels: set[str] = set()
    for line in ll.splitlines():
        if line.startswith("define"):
            in_body = "@function_body" in line
            labels = set()
            continue
        if not in_body:
            continue
        if line.startswith("}"):
            in_body = False
            continue
        lab = re.match(r"^([\w.]+):", line)
        if lab:
            labels.add(lab.group(1))
            continue
        m = _BINOP.search(line)
        if m:
            width = int(m.group(2) or 1)
            out["flops"] += width
            if m.group(1) == "fdiv":
                out["div"] += width
            continue
        c = _CALL.search(line)
        if c:
            name = c.group(1)
            lanes = re.search(r"\.v(\d+)f64", name)
            width = int(lanes.group(1)) if lanes else 1
            if name.startswith(("llvm.fma.", "llvm.fmuladd.")) and name.endswith("f64"):
                out["flops"] += 2 * width
            elif name.startswith("llvm.sqrt.") and name.endswith("f64"):
                out["flops"] += width
                out["sqrt"] += width
            elif name in _LIBM:
                out["transcendental"] += 1
            continue
        if " br " in line or line.strip().startswith("br "):
            for target in re.findall(r"label %([\w.]+)", line):
                if target in labels:
                    out["loops"] += 1
    return out


_CHILD = r"""
import json, sys
from taichi_launch.kernels import runtime
runtime.init("cpu", print_kernel_llvm_ir_optimized=True)
from taichi_launch import bench
from taichi_launch import profiling as profile
from taichi_launch.kernels.backend import Session
s = Session("cpu")
s.run(bench._setup(64, 60))
import taichi as ti
sink = ti.field(ti.f64, shape=s._ens.n)
for name, kern in profile.KERNELS.items():
    for reps in (0, 1):
        kern(s._ens, sink, 64, reps, 30.0)
"""


def microkernel_ops() -> dict[str, dict]:
    """Host-only. Operation counts (count_ops) of ONE call of each profile microkernel's part:
    the counts of the microkernel compiled with 1 call per member minus those with 0 calls (the
    loop of one trip and of none leave no loop; the setup, kept alive in both, cancels),
    compiled in a subprocess with an empty offline cache; and "advance": the whole kernel's
    static count. Returns {part: counts}; a part whose difference is not positive gets NaN."""
    from taichi_launch import profiling as profile

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(Path(tmp) / "cache"))
        subprocess.run([sys.executable, "-c", _CHILD], cwd=tmp, env=env, check=True, capture_output=True, text=True)
        by_name = {kern.__name__: part for part, kern in profile.KERNELS.items()}
        found: dict[str, list[dict]] = {}
        for f in sorted(Path(tmp).glob("*llvm_ir_optimized*.ll")):  # in compile order
            ll = f.read_text()
            names = re.findall(r"^define\s[^@]*@(\w+?)_c\d+_\d+_kernel", ll, flags=re.M)
            if names and (names[0] in by_name or names[0] == "advance"):
                found.setdefault(by_name.get(names[0], "advance"), []).append(count_ops(ll))
    out: dict[str, dict] = {"advance": found["advance"][0]}
    for part, counts in found.items():
        if part == "advance":
            continue
        zero, single = counts[0], counts[1]
        one = {k: single[k] - zero[k] for k in zero}
        if one["flops"] <= 0 and part != "loop overhead":
            one = {k: float("nan") for k in zero}
        out[part] = one
    return out


def peak_gflops() -> dict:
    """Host-only. The float64 peak of this machine [GFLOP/s]: {"clock_ghz", "cores", "fma_units",
    "vector_lanes", "scalar", "vector"} (cores x clock x 2 flops per FMA x FMA units x lanes)."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    mhz = [float(x) for x in re.findall(r"cpu MHz\s*:\s*([\d.]+)", text)]
    bogo = re.search(r"bogomips\s*:\s*([\d.]+)", text)
    clock = (max(mhz) if mhz else (float(bogo.group(1)) / 2 if bogo else 2000.0)) / 1000.0
    found = re.search(r"flags\s*:\s*(.*)", text)
    flags = set(found.group(1).split()) if found else set()
    lanes = 8 if "avx512f" in flags else 4 if "avx2" in flags else 2
    fma_units = 2 if "fma" in flags else 1
    cores = os.cpu_count() or 1
    scalar = cores * clock * 2 * fma_units
    return dict(
        clock_ghz=clock, cores=cores, fma_units=fma_units, vector_lanes=lanes, scalar=scalar, vector=scalar * lanes
    )


__all__ = ["count_ops", "microkernel_ops", "peak_gflops"]


if __name__ == "__main__":  # pragma: no cover - a manual probe
    print(json.dumps(microkernel_ops(), indent=1))
    print(json.dumps(peak_gflops(), indent=1))
