"""The roofline's operation counter on hand-written LLVM IR (known counts) and the peak formula."""

import math

from taichi_launch import roofline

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

    from taichi_launch.bench import roofline_lines

    df = pd.DataFrame([dict(part="whole step", ns_per_member_step=1000.0, flops_per_call=2000.0,
                            transcendental_per_call=10.0)])  # fmt: skip
    peak = roofline.peak_gflops()
    lines = roofline_lines(df)
    assert "1.00 M member-steps/s" in lines[2] and "= 2.00 GFLOP/s" in lines[2]
    assert f"{100 * 2.0 / peak['scalar']:.1f} % of the scalar peak" in lines[2]
    assert f"({peak['cores'] * 1000} ns of one thread)" in lines[0]
