"""Floating-point work of one member-step, the machine's float64 peak, and the fraction reached.

Host-only, for ``taichi-launch bench --profile``. The operations are counted in the optimised
LLVM IR that Taichi generates for the profile microkernels (:mod:`taichi_launch.tools.profiling`)
compiled with one call per member: every ``fadd``/``fsub``/``fmul``/``fdiv``/``fneg`` counts
one flop per double lane, ``llvm.fma``/``llvm.fmuladd`` two, ``llvm.sqrt`` one (it is listed
apart too), and calls of libm functions (sin, cos, atan2, ...) are counted as transcendental
calls. The count is static: both arms of a branch count, so it is an upper bound of what one
call executes; loops left in the IR (after Taichi's compile-time unrolling and LLVM's) are
reported, since their bodies count once.

The peak is this host's (detect_host: the ISA and FMA from the CPU flags of lscpu or
/proc/cpuinfo, the clock from lscpu's max MHz, cpufreq or /proc/cpuinfo's nominal MHz, the usable
cores from os.sched_getaffinity), or the figures the user states (stated_host; ``bench --isa
--clock-ghz --cores``): cores x clock x flops per cycle per lane (4 with two FMA pipes, 2
without FMA) x lanes, for the scalar code the kernel is (lanes = 1) and for the ISA's widest
float64 vector (AVX-512 8 lanes, AVX2/AVX 4, SSE2/NEON 2).
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

_BINOP = re.compile(r"=\s*(fadd|fsub|fmul|fdiv|fneg)\b[^<d]*(?:<(\d+) x double>|double)")
_CALL = re.compile(r"call [^@]*@([A-Za-z_][\w.]*)\(")
_LIBM = {"sin", "cos", "tan", "atan", "atan2", "asin", "acos", "exp", "log", "pow", "sinh", "cosh", "tanh", "log1p"}
_LIBM |= {f + "f" for f in _LIBM}


def count_ops(ll: str) -> dict:
    """Static operation counts of one LLVM IR module's kernel body functions.

    ll: LLVM IR text. Returns {"flops", "vector_flops", "div", "sqrt", "transcendental", "loops"}:
    flops per the module docstring, the part of them in instructions of more than one double lane
    (what LLVM's vectorisers packed), divisions and square roots (also in flops), libm calls, and back-edges
    (a ``br`` to a label defined earlier in the same function) in the ``function_body``
    functions, i.e. loops whose bodies are counted once.
    """
    out = {"flops": 0, "vector_flops": 0, "div": 0, "sqrt": 0, "transcendental": 0, "loops": 0}

    def add_flops(flops: int, width: int) -> None:
        out["flops"] += flops
        if width > 1:
            out["vector_flops"] += flops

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
            add_flops(width, width)
            if m.group(1) == "fdiv":
                out["div"] += width
            continue
        c = _CALL.search(line)
        if c:
            name = c.group(1)
            lanes = re.search(r"\.v(\d+)f64", name)
            width = int(lanes.group(1)) if lanes else 1
            if name.startswith(("llvm.fma.", "llvm.fmuladd.")) and name.endswith("f64"):
                add_flops(2 * width, width)
            elif name.startswith("llvm.sqrt.") and name.endswith("f64"):
                add_flops(width, width)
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
from taichi_launch.tools import bench
from taichi_launch.tools import profiling as profile
from taichi_launch.kernels.backend import Session
s = Session("cpu")
s.run(bench._setup(64, 60))
import taichi as ti
sink = ti.field(ti.f64, shape=s._ens.n)
for name, kern in profile.KERNELS.items():
    for reps in (0, 1):
        kern(s._ens, sink, 64, reps, 30.0)
"""


def kernel_name(ll: str) -> str | None:
    """The Python name of the Taichi kernel whose optimised LLVM IR module ``ll`` is (its first
    ``define ... @<name>_c<k>_<j>_kernel...``), None for a module of no kernel."""
    names = re.findall(r"^define\s[^@]*@(\w+?)_c\d+_\d+_kernel", ll, flags=re.M)
    return names[0] if names else None


def microkernel_ops() -> dict[str, dict]:
    """Host-only. Operation counts (count_ops) of ONE call of each profile microkernel's part:
    the counts of the microkernel compiled with 1 call per member minus those with 0 calls (the
    loop of one trip and of none leave no loop; the setup, kept alive in both, cancels),
    compiled in a subprocess with an empty offline cache; and "advance": the whole kernel's
    static count. Returns {part: counts}; a part whose difference is not positive gets NaN."""
    from taichi_launch.tools import profiling as profile

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(Path(tmp) / "cache"))
        subprocess.run([sys.executable, "-c", _CHILD], cwd=tmp, env=env, check=True, capture_output=True, text=True)
        by_name = {kern.__name__: part for part, kern in profile.KERNELS.items()}
        found: dict[str, list[dict]] = {}
        for f in sorted(Path(tmp).glob("*llvm_ir_optimized*.ll")):  # in compile order
            ll = f.read_text()
            name = kernel_name(ll)
            if name in by_name or name == "advance":
                found.setdefault(by_name.get(name, "advance"), []).append(count_ops(ll))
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


# float64 lanes of each instruction set's widest vector register, widest first
ISA_LANES = {"avx512": 8, "avx2": 4, "avx": 4, "sse2": 2, "neon": 2, "scalar": 1}


@dataclass(frozen=True)
class Host:
    """The float64 arithmetic of a machine, as detected or stated.

    name: the CPU model string; arch: the machine architecture (x86_64, aarch64, ...); isa: the
    widest vector instruction set with float64 lanes (ISA_LANES); fma: fused multiply-add
    present; clock_ghz: the clock [GHz] (NaN when unknown); cores: the usable cores [-];
    ``source``: where each figure came from ({"isa", "clock", "cores"} -> words).

    The peak [GFLOP/s] = cores x clock x flops per cycle per lane x lanes, where a core retires
    per cycle 2 FMA (2 flops each: 4 flops) with FMA, or 1 add and 1 multiply (2 flops) without
    it: the two FMA pipes of Zen 2-4, Haswell-Skylake client and Neoverse cores. A CPU with one
    AVX-512 FMA port (some Xeon Silver/Bronze) or with 128-bit halves behind 256-bit
    instructions (Zen 1) has half the vector peak printed: state ``fma_units`` for those.
    """

    name: str
    arch: str
    isa: str
    fma: bool
    clock_ghz: float
    cores: int
    fma_units: int = 2
    source: dict = field(default_factory=dict)

    @property
    def vector_lanes(self) -> int:
        """float64 lanes of the ISA's widest vector [-]."""
        return ISA_LANES[self.isa]

    @property
    def flops_per_cycle(self) -> int:
        """float64 flops one core retires per cycle per lane [-]: 2 x fma_units with FMA, else 2."""
        return 2 * self.fma_units if self.fma else 2

    @property
    def scalar(self) -> float:
        """The scalar float64 peak of all the cores [GFLOP/s] (one lane)."""
        return self.cores * self.clock_ghz * self.flops_per_cycle

    @property
    def vector(self) -> float:
        """The SIMD float64 peak of all the cores [GFLOP/s] (every lane of the ISA)."""
        return self.scalar * self.vector_lanes

    def describe(self) -> str:
        """One line: the host's name, ISA, clock, cores and both peaks, with their sources."""
        fma = "+FMA" if self.fma else " (no FMA)"
        return (
            f"host: {self.name} ({self.arch}): {self.isa}{fma}, {self.vector_lanes} float64 lanes "
            f"[{self.source.get('isa', '?')}], {self.clock_ghz:.3g} GHz [{self.source.get('clock', '?')}], "
            f"{self.cores} cores [{self.source.get('cores', '?')}]: float64 peak {self.scalar:.1f} GFLOP/s "
            f"scalar, {self.vector:.1f} GFLOP/s {self.isa} "
            f"({self.cores} x {self.clock_ghz:.3g} GHz x {self.flops_per_cycle} flops/cycle x "
            f"{self.vector_lanes} lanes)"
        )


def _field(text: str, *names: str) -> str | None:
    """The value of the first ``name : value`` line of /proc/cpuinfo or lscpu text, or None."""
    for name in names:
        m = re.search(rf"^\s*{re.escape(name)}\s*:\s*(.*?)\s*$", text, flags=re.M | re.I)
        if m and m.group(1):
            return m.group(1)
    return None


def isa_from_flags(flags: set[str], arch: str) -> tuple[str, bool]:
    """The widest float64 vector ISA and FMA from CPU flags (/proc/cpuinfo's ``flags`` or
    ``Features``, lscpu's ``Flags``). Returns (isa, fma): x86 avx512f -> avx512, avx2 -> avx2,
    avx -> avx, sse2 -> sse2 (fma: the ``fma`` flag, FMA3); ARM ``asimd`` (every AArch64 core:
    2 lanes, FMLA always present) -> neon; nothing known -> scalar (fma: ``fma`` flag or
    AArch64). SVE's width is not in the flags: an SVE core is counted as neon (state the ISA)."""
    aarch64 = arch in ("aarch64", "arm64")
    if "avx512f" in flags:
        isa = "avx512"
    elif "avx2" in flags:
        isa = "avx2"
    elif "avx" in flags:
        isa = "avx"
    elif "sse2" in flags:
        isa = "sse2"
    elif "asimd" in flags or aarch64:
        isa = "neon"
    else:
        isa = "scalar"
    return isa, ("fma" in flags or aarch64 or "asimd" in flags)


def detect_host(
    cpuinfo: str | None = None,
    lscpu: str | None = None,
    usable_cpus: int | None = None,
    max_khz: float | None = None,
    arch: str | None = None,
) -> Host:
    """Host-only. The float64 arithmetic of this machine (or of the texts given, for tests).

    cpuinfo: /proc/cpuinfo's text; lscpu: ``lscpu``'s output; usable_cpus: the logical CPUs this
    process may run on (os.sched_getaffinity); max_khz: cpufreq's ``cpuinfo_max_freq`` [kHz];
    arch: platform.machine(). Each left None is read from this machine ("" where it has none).
    Clock: lscpu's ``CPU max MHz``, else cpufreq's maximum, else the highest ``cpu MHz`` of
    /proc/cpuinfo (a VM's nominal clock: turbo is not visible), else NaN (state it). Cores: the
    usable logical CPUs divided by lscpu's ``Thread(s) per core`` (SMT siblings share the FMA
    pipes). Name: ``model name`` / lscpu's ``Model name``, else ``CPU part`` (ARM).
    """
    if cpuinfo is None:
        p = Path("/proc/cpuinfo")
        cpuinfo = p.read_text(errors="replace") if p.exists() else ""
    if lscpu is None:
        try:
            lscpu = subprocess.run(
                ["lscpu"], capture_output=True, text=True, timeout=10, env=dict(os.environ, LC_ALL="C")
            ).stdout
        except (OSError, subprocess.SubprocessError):
            lscpu = ""
    if usable_cpus is None:
        usable_cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if max_khz is None:
        f = Path("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq")
        try:
            max_khz = float(f.read_text()) if f.exists() else None
        except (OSError, ValueError):
            max_khz = None
    if arch is None:
        arch = _field(lscpu, "Architecture") or platform.machine()
    source: dict[str, str] = {}
    flag_text = _field(lscpu, "Flags") or _field(cpuinfo, "flags", "Features") or ""
    isa, fma = isa_from_flags(set(flag_text.split()), arch)
    source["isa"] = "lscpu flags" if _field(lscpu, "Flags") else "/proc/cpuinfo flags" if flag_text else "architecture"
    mhz_max = _field(lscpu, "CPU max MHz")
    cpu_mhz = [float(x) for x in re.findall(r"^cpu MHz\s*:\s*([\d.]+)", cpuinfo, flags=re.M | re.I)]
    if mhz_max:
        clock, source["clock"] = float(mhz_max) / 1000.0, "lscpu CPU max MHz"
    elif max_khz:
        clock, source["clock"] = max_khz / 1e6, "cpufreq cpuinfo_max_freq"
    elif cpu_mhz:
        clock, source["clock"] = max(cpu_mhz) / 1000.0, "/proc/cpuinfo cpu MHz: nominal, turbo not visible"
    else:
        clock, source["clock"] = float("nan"), "unknown: state it"
    tpc = _field(lscpu, "Thread(s) per core")
    threads = int(tpc) if tpc and tpc.isdigit() and int(tpc) > 0 else 1
    cores = max(1, usable_cpus // threads)
    source["cores"] = "usable CPUs" + (f" / {threads} threads per core" if threads > 1 else "")
    name = _field(lscpu, "Model name") or _field(cpuinfo, "model name")
    if not name:
        part = _field(cpuinfo, "CPU part")
        name = f"{_field(cpuinfo, 'CPU implementer') or '?'}:{part}" if part else "unknown CPU"
    return Host(name=name, arch=arch, isa=isa, fma=fma, clock_ghz=clock, cores=cores, source=source)


def stated_host(
    host: Host,
    isa: str | None = None,
    fma: bool | None = None,
    clock_ghz: float | None = None,
    cores: int | None = None,
    fma_units: int | None = None,
) -> Host:
    """The host with the figures the user states in place of the detected ones (None keeps one).

    isa: a key of ISA_LANES; clock_ghz [GHz] > 0; cores [-] >= 1; fma_units [-] >= 1. Raises
    ValueError naming a bad value."""
    source = dict(host.source)
    changes: dict = {}
    if isa is not None:
        if isa not in ISA_LANES:
            raise ValueError(f"ISA {isa!r} is not one of {', '.join(ISA_LANES)}")
        changes["isa"], source["isa"] = isa, "stated"
    if fma is not None:
        changes["fma"], source["isa"] = bool(fma), "stated"
    if clock_ghz is not None:
        if not clock_ghz > 0:
            raise ValueError(f"the clock must be > 0 GHz, found {clock_ghz}")
        changes["clock_ghz"], source["clock"] = float(clock_ghz), "stated"
    if cores is not None:
        if cores < 1:
            raise ValueError(f"the core count must be >= 1, found {cores}")
        changes["cores"], source["cores"] = int(cores), "stated"
    if fma_units is not None:
        if fma_units < 1:
            raise ValueError(f"the FMA units must be >= 1, found {fma_units}")
        changes["fma_units"] = int(fma_units)
    return replace(host, source=source, **changes)


def peak_gflops(host: Host | None = None) -> dict:
    """Host-only. The float64 peak of this machine (or of ``host``) [GFLOP/s]: {"name",
    "isa", "clock_ghz", "cores", "fma", "fma_units", "flops_per_cycle", "vector_lanes",
    "scalar", "vector"}; the formula is Host's."""
    h = detect_host() if host is None else host
    return dict(
        name=h.name,
        isa=h.isa,
        clock_ghz=h.clock_ghz,
        cores=h.cores,
        fma=h.fma,
        fma_units=h.fma_units,
        flops_per_cycle=h.flops_per_cycle,
        vector_lanes=h.vector_lanes,
        scalar=h.scalar,
        vector=h.vector,
    )


__all__ = [
    "ISA_LANES",
    "Host",
    "count_ops",
    "detect_host",
    "isa_from_flags",
    "microkernel_ops",
    "peak_gflops",
    "stated_host",
]


if __name__ == "__main__":  # pragma: no cover - a manual probe
    print(json.dumps(microkernel_ops(), indent=1))
    print(detect_host().describe())
