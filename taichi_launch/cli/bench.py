"""``taichi-launch bench``: its options (the run is taichi_launch.tools.bench)."""

from __future__ import annotations

import argparse

from taichi_launch.cli.common import (
    POSITIVE_INT,
    add_overrides,
)


def add_bench(sub, common):
    p = sub.add_parser(
        "bench",
        parents=[common],
        help="measure member-steps/s of the kernel, numpy and a scalar loop",
        description="Benchmark: kernel vs numpy vs a "
        "one-member-at-a-time loop on the same physics; CSV to reports/bench/.",
    )
    p.add_argument(
        "--members",
        type=POSITIVE_INT,
        nargs="+",
        default=None,
        metavar="N",
        help="member counts [-] (default 100 1000 10000 100000)",
    )
    p.add_argument(
        "--steps", type=POSITIVE_INT, default=600, metavar="S", help="steps per run [-] (default 600 = 10 s at 60 Hz)"
    )
    p.add_argument(
        "--repeats",
        type=POSITIVE_INT,
        default=3,
        metavar="R",
        help="repetitions [-], the median is reported (default 3)",
    )
    p.add_argument("--quick", action="store_true", help="small sizes only (a smoke run)")
    p.add_argument(
        "--against",
        default=None,
        metavar="REV",
        help="time the kernel of git commit REV and of this checkout side by side, alternating, "
        "--repeats rounds at the first --members count (default 10000): compare.csv",
    )
    p.add_argument(
        "--math",
        action="store_true",
        help="the kernel with libm and with the polynomial transcendentals (TL_KERNEL_MATH) side by side, "
        "alternating, --repeats rounds at the first --members count (default 10000), the first round "
        "from an empty cache (the cold compile): math.csv",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="time each part of the step (microkernels on a flight at 40 s, the first --members count, "
        "default 4096) and count its flops: profile.csv and roofline.txt",
    )
    p.add_argument(
        "--lanes",
        action="store_true",
        help="the lanes experiment: the kernel's stage derivative with one member a loop iteration and with "
        "blocks of 4 and 8 members unrolled (for LLVM's SLP vectoriser), alternating, --repeats rounds "
        "(at least 5) at the first --members count (default 10000), with libm and poly math: lanes.csv",
    )
    p.add_argument(
        "--campaign",
        default=None,
        metavar="NAME|FILE",
        help="time a campaign's members (all, or the first --members count) on the kernel and on numpy: "
        "members/s and member-steps/s, campaign-<name>.csv",
    )
    p.add_argument(
        "--end-to-end",
        default=None,
        metavar="NAME|FILE",
        help="run `taichi-launch campaign NAME` (with its report) in fresh processes, on an empty "
        "Taichi offline cache and again on the filled one, --repeats rounds alternating: process wall "
        "time and the run's split, end-to-end-<name>.csv (the main job: default)",
    )
    p.add_argument(
        "--numpy-repeats",
        type=int,
        default=1,
        metavar="R",
        help="numpy runs with --campaign [-] (default 1; 0 skips numpy)",
    )
    add_overrides(
        p,
        "with --campaign, override a campaign key (repeatable), e.g. "
        "--set 'simulation.dt_schedule=[{dt_s = 2.0, coast = true}]'",
    )
    p.add_argument(
        "--numpy-duration",
        type=float,
        default=None,
        metavar="S",
        help="with --campaign, numpy flies only the first S seconds [s] (a whole ascent takes numpy tens of minutes)",
    )
    h = p.add_argument_group("the host of --profile's roofline (each one not given is detected)")
    h.add_argument(
        "--isa",
        default=None,
        choices=["avx512", "avx2", "avx", "sse2", "neon", "scalar"],
        help="the widest float64 vector ISA (default: from the CPU flags)",
    )
    h.add_argument(
        "--fma",
        default=None,
        action=argparse.BooleanOptionalAction,
        help="fused multiply-add present (default: from the CPU flags)",
    )
    h.add_argument(
        "--clock-ghz",
        type=float,
        default=None,
        metavar="GHZ",
        help="the clock [GHz] (default: lscpu's max MHz, else the nominal MHz of /proc/cpuinfo)",
    )
    h.add_argument(
        "--cores",
        type=POSITIVE_INT,
        default=None,
        metavar="N",
        help="the cores [-] (default: the usable CPUs / threads per core)",
    )
    h.add_argument(
        "--fma-units", type=POSITIVE_INT, default=None, metavar="N", help="FMA pipes per core [-] (default 2)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="CSV folder (default reports/bench)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    """Run the benchmark (taichi_launch.tools.bench)."""
    from taichi_launch.tools import bench

    return bench.main(args)
