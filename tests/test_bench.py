"""taichi-launch bench --end-to-end: a campaign as a user runs it, cold and warm cache."""

import numpy as np
import pytest

from taichi_launch.tools import bench


def test_end_to_end_runs_the_campaign_cold_then_warm():
    """Two fresh processes of `taichi-launch campaign mc_seed` (4 members flown 2 s, no report)
    on one new offline cache: the cold run compiles its kernels into the cache, the warm run
    finds every one of them there (it adds no kernel file); each process takes longer than its
    chunks, and the rows carry what the command was given."""
    sets = ["--set", "simulation.duration_s=2", "--no-report"]
    df = bench.end_to_end("mc_seed", members=4, rounds=1, extra_args=sets)
    assert list(df.cache) == ["cold", "warm"] and (df.members == 4).all() and (df.campaign == "mc_seed").all()
    cold, warm = df.iloc[0], df.iloc[1]
    assert cold.kernels_compiled > 0 and warm.kernels_compiled == 0, df
    assert (df.wall_s > df.chunks_s).all() and (df.chunks_s >= df.run_s).all() and (df.run_s > 0).all(), df
    assert ((df.other_s - (df.wall_s - df.chunks_s)).abs() < 1e-9).all()


def test_campaign_bench_reports_the_schedule_and_the_uniform_grid():
    """bench --campaign on a campaign with a per-phase schedule (issue 27 item 4): one run gives
    rows for both grids and both backends, the member-steps the members flew (every step at
    2 base steps: half the uniform grid's), the same on the kernel and on numpy."""
    from taichi_launch.tools.bench import campaign_bench

    sets = ["simulation.duration_s=1.0", "simulation.dt_schedule=[{dt_s = 0.03333333333333333}]"]
    df = campaign_bench("mc_seed", 2, 1, 1, overrides=sets)
    assert list(zip(df.grid, df.backend)) == [(g, b) for g in ("schedule", "uniform") for b in ("taichi", "numpy")]
    steps = df.set_index(["grid", "backend"]).member_steps
    assert steps["uniform", "taichi"] == steps["uniform", "numpy"] == 2 * 60
    assert steps["schedule", "taichi"] == steps["schedule", "numpy"] == 2 * 30
    assert (df.median_s > 0).all() and (df.members == 2).all()


@pytest.mark.slow  # flies the bench workload on the kernel and compiles 11 microkernels
def test_profile_times_every_part_of_the_step(ti_cpu):
    """bench --profile's microkernels (tools.profiling) call the Ensemble's physics functions
    with their current signatures (a changed one broke the command once, found by running it):
    every microkernel compiles and runs and gets a finite time per call (at 16 members the times
    themselves mean little: the launch overhead subtracted from them can exceed a part's time,
    and bench.profile clips at 0), and the whole step too."""
    from taichi_launch.tools import profiling

    df = bench.profile(16, 0.5, 2, 1, with_ops=False).set_index("part")
    assert set(profiling.KERNELS) <= set(df.index) and "whole step" in df.index
    timed = df.loc[list(profiling.KERNELS)]
    assert np.isfinite(timed.ns_per_call).all(), timed
    assert df.loc["whole step", "ns_per_member_step"] > 0


@pytest.mark.slow  # a child process compiles the bench workload and two block kernels from an empty cache
def test_bench_lanes_blocks_compute_each_members_own_derivative(tmp_path):
    """bench --lanes end to end (its child process, the IR count, the CSV) on 12 members flown
    5 s (off the pad, each in its own turbulence: 12 distinct sums), at a size that says nothing
    about speed: the block kernel (tools.profiling.stage_blocks) with 2 members unrolled gives
    every member the sum of the one-member form (lanes 1) to the last bits, so no member is left
    out, counted twice or given its neighbour's slot; one row per lane count, every round's time
    kept, and the 2-lane block's IR holds about twice the one-member kernel's flops. A lane count
    that does not divide the members is refused."""
    from taichi_launch.tools import profiling

    df = bench.compare_lanes(12, 2, tmp_path, lanes=(1, 2), t_state=5.0, reps=3, modes=("libm",))
    assert (tmp_path / "lanes.csv").is_file()
    assert list(df.lanes) == [1, 2] and (df.math == "libm").all() and df.ratio_to_lanes_1.iloc[0] == 1.0
    assert (df.members_distinct == 12).all() and df.max_rel_diff_to_lanes_1.iloc[1] < 1e-13, df
    assert (df.ns_per_member_call > 0).all() and all(len(r.split()) == 2 for r in df.runs_ns)
    f1, f2 = df.flops_per_block
    assert 1.5 * f1 < f2 < 2.5 * f1, df
    with pytest.raises(ValueError, match="multiple"):
        profiling.time_lanes(None, 10, 5.0, 2, 2, lanes=(1, 4))


def test_bench_lanes_refuses_a_member_count_the_blocks_do_not_divide_before_flying(tmp_path):
    """A --members that is not a positive multiple of every lane count is refused in one line
    before a child process flies the workload (it failed inside the child after the flight);
    two bench modes at once are refused rather than one of them run silently."""
    import argparse

    from taichi_launch.errors import InputError

    for bad in (100, 0):
        with pytest.raises(InputError, match="multiple of every lane count"):
            bench.compare_lanes(bad, 5, tmp_path)
    assert not (tmp_path / "lanes.csv").exists()
    with pytest.raises(InputError, match="--math, --lanes"):
        bench.main(argparse.Namespace(math=True, lanes=True))
