"""The roofline's operation counter on hand-written LLVM IR (known counts), the host detection on
stored /proc/cpuinfo and lscpu texts (hand-computed peaks) and the peak formula."""

import math

import pytest

from taichi_launch.tools import roofline

IR = """
define void @k_c80_0_kernel_0_range_for(%struct.RuntimeContext.7* %context) {
  %1 = fadd double %a, %b
  ret void
}
define internal void @function_body(%struct.RuntimeContext.7* %0, i8* %1, i32 %2) #1 {
entry:
  %10 = fadd reassoc ninf nsz double %9, 1.000000e+00
  br label %for_loop_body
for_loop_body:
  %19 = fmul reassoc ninf nsz double %18, %9
  %20 = tail call double @sin(double noundef %19) #0
  %21 = fsub double %19, %20
  %22 = fdiv reassoc ninf nsz <4 x double> %x, %y
  %23 = tail call double @llvm.fma.f64(double %1, double %2, double %3)
  %24 = tail call <2 x double> @llvm.fmuladd.v2f64(<2 x double> %a, <2 x double> %b, <2 x double> %c)
  %25 = tail call double @llvm.sqrt.f64(double %24)
  %26 = tail call double @atan2(double %1, double %2)
  %27 = fneg double %26
  %28 = fcmp olt double %27, 0.0
  br i1 %28, label %for_loop_body, label %after_for
after_for:
  ret void
}
"""


def test_count_ops_on_known_ir():
    c = roofline.count_ops(IR)
    # fadd 1 + fmul 1 + fsub 1 + fdiv 4 lanes + fma 2 + fmuladd 2x2 + sqrt 1 + fneg 1 (the
    # kernel wrapper's fadd is outside function_body and not counted; fcmp is no flop)
    assert c["flops"] == 1 + 1 + 1 + 4 + 2 + 4 + 1 + 1
    assert c["vector_flops"] == 4 + 4  # the <4 x double> fdiv and the v2f64 fmuladd
    assert c["div"] == 4
    assert c["sqrt"] == 1
    assert c["transcendental"] == 2  # sin, atan2
    assert c["loops"] == 1  # the back-edge to for_loop_body


def test_peak_formula():
    p = roofline.peak_gflops()
    assert p["cores"] >= 1 and p["clock_ghz"] > 0
    expected = p["cores"] * p["clock_ghz"] * 2 * p["fma_units"]
    assert math.isclose(p["scalar"], expected)
    assert math.isclose(p["vector"], expected * p["vector_lanes"])


def test_roofline_summary_reads_the_profile_as_wall_time_on_all_threads():
    """profile()'s ns per member-step are elapsed time / (members x steps) of a kernel running
    the members on every core: 1000 ns is 1 M member-steps/s for the whole machine (not per
    thread), and 2000 flops a member-step then make 2 GFLOP/s."""
    import pandas as pd

    from taichi_launch.tools.bench import roofline_lines

    df = pd.DataFrame([dict(part="whole step", ns_per_member_step=1000.0, flops_per_call=2000.0,
                            transcendental_per_call=10.0)])  # fmt: skip
    peak = roofline.peak_gflops()
    lines = roofline_lines(df)
    assert "1.00 M member-steps/s" in lines[2] and "= 2.00 GFLOP/s" in lines[2]
    assert f"{100 * 2.0 / peak['scalar']:.1f} % of this host's scalar peak" in lines[2]
    assert peak["name"] in lines[1] and peak["name"] in lines[2]
    assert f"({peak['cores'] * 1000} ns of one thread)" in lines[0]


# --- the host detection, on stored texts (the peaks below computed by hand) -------------------

XEON_AVX512_LSCPU = """Architecture:                         x86_64
CPU(s):                               8
Model name:                           Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz
Thread(s) per core:                   2
Core(s) per socket:                   4
CPU max MHz:                          3500.0000
CPU min MHz:                          800.0000
Flags:                                fpu sse sse2 ssse3 fma sse4_1 sse4_2 avx f16c avx2 avx512f avx512dq avx512cd
"""

ZEN3_VM_CPUINFO = """processor	: 0
vendor_id	: AuthenticAMD
model name	: AMD EPYC
cpu MHz		: 2445.406
flags		: fpu sse sse2 pni ssse3 fma sse4_1 sse4_2 avx f16c avx2 bmi2
bogomips	: 4890.81

processor	: 1
vendor_id	: AuthenticAMD
model name	: AMD EPYC
cpu MHz		: 2445.406
flags		: fpu sse sse2 pni ssse3 fma sse4_1 sse4_2 avx f16c avx2 bmi2
bogomips	: 4890.81
"""

SANDY_BRIDGE_LSCPU = """Architecture:        x86_64
Model name:          Intel(R) Xeon(R) CPU E5-2670 0 @ 2.60GHz
Thread(s) per core:  2
Flags:               fpu sse sse2 ssse3 sse4_1 sse4_2 popcnt aes xsave avx
"""

CORE2_CPUINFO = """processor	: 0
model name	: Intel(R) Core(TM)2 Duo CPU     E6400  @ 2.13GHz
cpu MHz		: 2133.000
flags		: fpu sse sse2 ssse3 lm
"""

GRAVITON2_CPUINFO = """processor	: 0
BogoMIPS	: 243.75
Features	: fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid asimdrdm lrcpc dcpop asimddp ssbs
CPU implementer	: 0x41
CPU architecture: 8
CPU variant	: 0x3
CPU part	: 0xd0c
CPU revision	: 1
"""

GRAVITON2_LSCPU = """Architecture:                    aarch64
CPU(s):                          4
Model name:                      Neoverse-N1
Thread(s) per core:              1
CPU max MHz:                     2500.0000
Flags:                           fp asimd evtstrm aes pmull sha1 sha2 crc32 atomics fphp asimdhp cpuid
"""


@pytest.mark.parametrize(
    "texts, expect",
    [
        # 8 logical CPUs / 2 threads per core = 4 cores x 3.5 GHz (max MHz) x 4 flops/cycle = 56;
        # x 8 AVX-512 lanes = 448
        (dict(cpuinfo="", lscpu=XEON_AVX512_LSCPU, usable_cpus=8, max_khz=None, arch=None),
         dict(isa="avx512", fma=True, clock=3.5, cores=4, scalar=56.0, vector=448.0,
              name="Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz")),
        # this project's Zen 3 VM: no lscpu text, no cpufreq: 2 x 2.445406 GHz (nominal) x 4 =
        # 19.563248; x 4 AVX2 lanes = 78.252992
        (dict(cpuinfo=ZEN3_VM_CPUINFO, lscpu="", usable_cpus=2, max_khz=None, arch="x86_64"),
         dict(isa="avx2", fma=True, clock=2.445406, cores=2, scalar=19.563248, vector=78.252992,
              name="AMD EPYC")),
        # AVX without FMA: 16 / 2 = 8 cores x 3.3 GHz (cpufreq 3300000 kHz) x 2 flops/cycle =
        # 52.8; x 4 lanes = 211.2
        (dict(cpuinfo="", lscpu=SANDY_BRIDGE_LSCPU, usable_cpus=16, max_khz=3_300_000.0, arch=None),
         dict(isa="avx", fma=False, clock=3.3, cores=8, scalar=52.8, vector=211.2,
              name="Intel(R) Xeon(R) CPU E5-2670 0 @ 2.60GHz")),
        # SSE2 only, no FMA: 2 x 2.133 x 2 = 8.532; x 2 lanes = 17.064
        (dict(cpuinfo=CORE2_CPUINFO, lscpu="", usable_cpus=2, max_khz=None, arch="x86_64"),
         dict(isa="sse2", fma=False, clock=2.133, cores=2, scalar=8.532, vector=17.064,
              name="Intel(R) Core(TM)2 Duo CPU     E6400  @ 2.13GHz")),
        # aarch64 (Graviton 2): 4 x 2.5 GHz x 4 (two FMLA pipes) = 40; x 2 NEON lanes = 80
        (dict(cpuinfo=GRAVITON2_CPUINFO, lscpu=GRAVITON2_LSCPU, usable_cpus=4, max_khz=None, arch=None),
         dict(isa="neon", fma=True, clock=2.5, cores=4, scalar=40.0, vector=80.0, name="Neoverse-N1")),
    ],
    ids=["avx512", "avx2+fma", "avx-no-fma", "sse2-no-fma", "aarch64"],
)  # fmt: skip
def test_detect_host_on_stored_texts(texts, expect):
    h = roofline.detect_host(**texts)
    assert (h.isa, h.fma, h.cores, h.name) == (expect["isa"], expect["fma"], expect["cores"], expect["name"])
    assert math.isclose(h.clock_ghz, expect["clock"], rel_tol=1e-12)
    assert math.isclose(h.scalar, expect["scalar"], rel_tol=1e-9)
    assert math.isclose(h.vector, expect["vector"], rel_tol=1e-9)
    line = h.describe()
    assert expect["name"] in line and f"{expect['scalar']:.1f} GFLOP/s scalar" in line


def test_aarch64_without_lscpu_names_the_part_and_asks_for_the_clock():
    """/proc/cpuinfo alone on ARM has no model name and no clock: the part number names it, the
    clock is NaN until stated; stated (2.5 GHz) it gives the Graviton 2's 40 / 80 GFLOP/s."""
    h = roofline.detect_host(cpuinfo=GRAVITON2_CPUINFO, lscpu="", usable_cpus=4, max_khz=None, arch="aarch64")
    assert h.isa == "neon" and h.fma and h.name == "0x41:0xd0c"
    assert math.isnan(h.clock_ghz) and "state it" in h.source["clock"]
    s = roofline.stated_host(h, clock_ghz=2.5)
    assert math.isclose(s.scalar, 40.0) and math.isclose(s.vector, 80.0) and s.source["clock"] == "stated"


def test_stated_figures_replace_the_detected_ones():
    h = roofline.detect_host(cpuinfo=ZEN3_VM_CPUINFO, lscpu="", usable_cpus=2, max_khz=None, arch="x86_64")
    # the AVX-512 host docs/performance.md used to state: 2 x 2.6 GHz x 4 = 20.8, x 8 = 166.4
    s = roofline.stated_host(h, isa="avx512", clock_ghz=2.6)
    assert math.isclose(s.scalar, 20.8) and math.isclose(s.vector, 166.4)
    assert s.source["isa"] == "stated" and s.source["cores"] == "usable CPUs"
    # one FMA pipe: half the peak; no FMA: 2 flops a cycle
    assert math.isclose(roofline.stated_host(s, fma_units=1).vector, 83.2)
    assert math.isclose(roofline.stated_host(h, fma=False, cores=1).scalar, 2.445406 * 2)
    for bad in (dict(isa="avx1024"), dict(clock_ghz=0.0), dict(cores=0), dict(fma_units=0)):
        with pytest.raises(ValueError):
            roofline.stated_host(h, **bad)


def test_bench_cli_states_the_host():
    from taichi_launch.cli import build_parser
    from taichi_launch.tools import bench

    args = build_parser().parse_args(
        ["bench", "--profile", "--isa", "sse2", "--no-fma", "--clock-ghz", "3", "--cores", "5"]
    )
    h = bench.host_of(args)
    assert (h.isa, h.fma, h.clock_ghz, h.cores) == ("sse2", False, 3.0, 5)
    assert math.isclose(h.scalar, 5 * 3.0 * 2) and math.isclose(h.vector, 60.0)


def test_gpu_check_script_fails_cleanly_without_a_gpu(tmp_path):
    """scripts/gpu_check.py on a machine without a CUDA GPU: exit status 1, one line on stderr,
    nothing written (where nvidia-smi exists the script would run the check: skipped)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    if shutil.which("nvidia-smi"):
        pytest.skip("a GPU driver is present: the check would run")
    script = Path(__file__).resolve().parents[1] / "scripts" / "gpu_check.py"
    p = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "gpu")], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    # Taichi's own log lines (e.g. "[W ...] Lock ... ticache.lock failed" while another process
    # compiles on the same offline cache) are not the script's
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith(("[W ", "[I ", "[Taichi]"))]
    assert p.returncode == 1 and len(lines) == 1 and lines[0].startswith("gpu_check: no CUDA GPU: "), p.stderr
    assert not (tmp_path / "gpu").exists()
