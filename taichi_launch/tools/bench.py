"""``taichi-launch bench``: member-steps per second of the kernel, the numpy reference and a
one-member-at-a-time loop of the reference, on the same physics, in one run.

The workload is the full model: reference launcher, moderate wind, `thesis` turbulence, TVC on,
Earth rotation, spherical altitude, from rest on the pad, dt = 1/60 s. Every figure is the median
of ``--repeats`` runs. Compile time is measured in fresh subprocesses: "cold" with an empty
Taichi offline cache, "warm" with the cache the cold run filled. Kernel runs exclude compile
(one warm-up window first); numpy runs have no compile. Results: a table on stdout and CSV
files in reports/bench/.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

WORKLOAD: dict[str, Any] = dict(turbulence="thesis", k_sigma=1.0)


def _setup(n: int, steps: int, dt: float = 1.0 / 60.0, **kw):
    from taichi_launch import api

    return api.make_setup(
        n_members=n,
        seed=np.arange(n, dtype=np.uint64) + 1,
        duration=steps * dt,
        dt=dt,
        history_members=np.arange(0),
        **WORKLOAD,
        **kw,
    )


#: The running-loads rows (issue 28): the workload with the analysis window open from lift-off
#: (every flying step accumulates, the running loads at the reference launcher's 21 stations
#: computed at each), with and without the running loads, in the same run and session.
LOADS_ROWS = (("taichi, window open, running loads", True), ("taichi, window open, no running loads", False))


def time_running_loads(n: int, steps: int, repeats: int, session) -> list[dict]:
    """Rows (backend, members, steps, median_s, runs) of the kernel with and without the running
    loads (LOADS_ROWS); compile excluded by a warm-up run of each."""
    rows = []
    for label, on in LOADS_ROWS:
        kw = dict(window_start_q_dyn_pa=0.0, window_end_q_dyn_pa=0.0, running_loads=on)
        setup = _setup(n, steps, **kw)
        session.run(_setup(n, min(steps, 60), **kw))
        t = _timed(lambda setup=setup: session.run(setup), repeats)
        rows.append(dict(backend=label, members=n, steps=steps, median_s=float(np.median(t)), runs=repeats))
    return rows


def _timed(run, repeats: int) -> list[float]:
    """Wall seconds of ``repeats`` calls of run()."""
    return _timed_last(run, repeats)[0]


def _timed_last(run, repeats: int):
    """(wall seconds of ``repeats`` calls of run(), the last call's result)."""
    out, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = run()
        out.append(time.perf_counter() - t0)
    return out, res


def time_taichi(n: int, steps: int, repeats: int, session) -> list[float]:
    """Seconds per run of the kernel (compile excluded by a warm-up run)."""
    setup = _setup(n, steps)
    session.run(_setup(n, min(steps, 60)))
    return _timed(lambda: session.run(setup), repeats)


def time_numpy(n: int, steps: int, repeats: int) -> list[float]:
    from taichi_launch.reference import simulation

    setup = _setup(n, steps)
    return _timed(lambda: simulation.run(setup), repeats)


def time_scalar(n: int, steps: int, repeats: int) -> list[float]:
    """One member at a time through the reference (what a scalar simulator does)."""
    from taichi_launch.reference import simulation

    setups = [_setup(1, steps) for _ in range(n)]
    return _timed(lambda: [simulation.run(s) for s in setups], repeats)


def memory_per_member(session) -> float:
    """Bytes of per-member fields of the Ensemble (state, parameters, accumulators)."""
    ens = session._ens
    total = 0
    for name, val in vars(ens).items():
        shape = getattr(val, "shape", None)
        if shape is None or name in ("hist",) or not hasattr(val, "to_numpy"):
            continue
        if len(shape) >= 1 and shape[0] == ens.n:
            per = int(np.prod(shape[1:])) if len(shape) > 1 else 1
            n_el = getattr(val, "n", 1) * getattr(val, "m", 1)
            total += per * n_el * 8
    return total / 1.0


_COMPILE_PROBE = r"""
import json, time, numpy as np
t0 = time.perf_counter()
from taichi_launch.tools.bench import _setup
from taichi_launch.kernels.backend import Session
s = Session("cpu")
t1 = time.perf_counter()
s.run(_setup(64, 60))
t2 = time.perf_counter()
s.run(_setup(64, 60))
t3 = time.perf_counter()
print(json.dumps({"import_init": t1 - t0, "first": t2 - t1, "second": t3 - t2}))
"""


def compile_times() -> dict:
    """Cold (empty offline cache) and warm (filled cache) first-run times, in subprocesses."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=cache)
        res = {}
        for label in ("cold", "warm"):
            p = subprocess.run(
                [sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True, check=True
            )
            d = json.loads(p.stdout.strip().splitlines()[-1])
            res[label] = d["first"] - d["second"]
        return res


def profile(n: int, t_state: float, reps: int, repeats: int, with_ops: bool = True) -> pd.DataFrame:
    """Host-only. Per-part profile of one member-step of the bench workload (taichi_launch.tools.profiling).

    Flies n members to t_state [s] on the kernel, then times each part's microkernel on that
    state (``reps`` calls per member, median of ``repeats``) and the whole step
    (``Ensemble.advance`` over ``reps`` steps from there). Returns one row per part: ns per
    call, calls per step, ns per member-step, share of the whole step, compile s, and (with_ops)
    the flop and transcendental counts per call from the optimised IR (roofline.microkernel_ops);
    the whole step's count is the advance kernel's static count plus three more copies of the
    stage loop's environment and evaluation.
    """
    import taichi as ti

    from taichi_launch.kernels.backend import Session
    from taichi_launch.tools import profiling as kp
    from taichi_launch.tools import roofline

    session = Session("cpu")
    k_state = int(round(t_state * 60))
    session.run(_setup(n, k_state))
    ens = session._ens
    assert ens is not None
    parts = kp.time_parts(ens, n, k_state / 60.0, reps, repeats)
    steps = []
    for _ in range(repeats):  # the whole step, continuing the flight from t_state
        t0 = time.perf_counter()
        ens.advance(k_state, reps, 0, 1, n, k_state + 10 * reps * repeats)
        ti.sync()
        steps.append(time.perf_counter() - t0)
        k_state += reps
    step_ns = float(np.median(steps)) / (n * reps) * 1e9
    ops = roofline.microkernel_ops() if with_ops else {}
    rows = []
    overhead = parts["loop overhead"][0] * 1e9
    for name, (s_call, compile_s) in parts.items():
        calls = kp.CALLS_PER_STEP.get(name, 0)
        ns = max(s_call * 1e9 - overhead, 0.0) if name != "loop overhead" else s_call * 1e9
        o = ops.get(name, {})
        rows.append(
            dict(
                part=name,
                inside=kp.INSIDE.get(name, ""),
                ns_per_call=ns,
                calls_per_step=calls,
                ns_per_member_step=ns * calls,
                share_of_step=ns * calls / step_ns,
                compile_s=compile_s,
                flops_per_call=o.get("flops", np.nan),
                transcendental_per_call=o.get("transcendental", np.nan),
                loops_in_ir=o.get("loops", np.nan),
            )
        )
    top = [r for r in rows if r["calls_per_step"] and not r["inside"]]
    covered = sum(r["ns_per_member_step"] for r in top)
    # the whole step: the advance kernel's static count holds the stage loop's body (the
    # environment and the evaluation) once; it runs four times
    adv = ops.get("advance", {})
    stage = [ops.get(p, {}) for p in ("environment", "evaluate")]
    flops = adv.get("flops", np.nan) + 3 * sum(o.get("flops", np.nan) for o in stage)
    trans = adv.get("transcendental", np.nan) + 3 * sum(o.get("transcendental", np.nan) for o in stage)
    rows.append(
        dict(part="rest of the step (RK4 combination, events, pad)", ns_per_member_step=step_ns - covered,
             share_of_step=1 - covered / step_ns, calls_per_step=1)
    )  # fmt: skip
    rows.append(
        dict(part="whole step", ns_per_member_step=step_ns, share_of_step=1.0, calls_per_step=1,
             flops_per_call=flops, transcendental_per_call=trans)
    )  # fmt: skip
    return pd.DataFrame(rows)


def campaign_bench(
    name: str, members: int | None, repeats: int, numpy_repeats: int, overrides=(), numpy_duration: float | None = None
) -> pd.DataFrame:
    """Host-only. A shipped campaign (or campaign file) on the kernel and on the numpy reference.

    All its members (``members`` overrides campaign.members) in one Setup without history, as
    a campaign chunk runs them; the kernel after a warm-up run (compile, or the offline cache),
    ``repeats`` times, numpy ``numpy_repeats`` times (over the first ``numpy_duration`` [s] of
    the flight when given: a whole ascent takes numpy tens of minutes). Member-steps are the
    steps the members flew (the state ``member_steps``: members stop at burnout or impact). A
    campaign with a per-phase schedule (``simulation.dt_schedule``, issue 27 item 4) is run on
    it (grid "schedule") and on the uniform base step (grid "uniform", the schedule emptied), so
    one run reports both. Returns one row per grid and backend: grid, members, duration_s,
    member_steps, median_s, members_per_s, member_steps_per_s, runs, t_end_s (the members' mean
    end time).
    """
    from taichi_launch import resources
    from taichi_launch.batch.config import load_campaign
    from taichi_launch.core import system as S
    from taichi_launch.kernels.backend import Session
    from taichi_launch.reference import simulation

    over = list(overrides) + ["outputs.history_members=0"]
    if members is not None:
        over.append(f"campaign.members={int(members)}")
        over.append(f"campaign.chunk_size={int(members)}")
    camp = load_campaign(resources.campaign_file(name), over)
    grids = [("schedule" if camp.config["simulation"].get("dt_schedule") else "uniform", over)]
    if grids[0][0] == "schedule":
        grids.append(("uniform", over + ["simulation.dt_schedule=[]"]))
    rows = []
    session = Session("cpu")
    for grid, sets in grids:
        for backend, reps in (("taichi", repeats), ("numpy", numpy_repeats)):
            if reps <= 0:
                continue
            cut = [f"simulation.duration_s={numpy_duration!r}"] if backend == "numpy" and numpy_duration else []
            camp = load_campaign(resources.campaign_file(name), sets + cut)
            setup = camp.chunk_setup(slice(0, camp.n_members))
            if backend == "taichi":  # warm-up: compile or load the kernel (a short flight of the same structure)
                session.run(_warm_up(load_campaign, resources.campaign_file(name), sets, setup))
            run = functools.partial(session.run if backend == "taichi" else simulation.run, setup)
            times, raw = _timed_last(run, reps)
            med = float(np.median(times))
            steps = float(np.sum(raw.extra["member_steps"]))
            rows.append(
                dict(
                    campaign=camp.name,
                    grid=grid,
                    backend=backend,
                    members=setup.n,
                    duration_s=float(camp.config["simulation"]["duration_s"]),
                    member_steps=steps,
                    median_s=med,
                    members_per_s=setup.n / med,
                    member_steps_per_s=steps / med,
                    runs=reps,
                    t_end_s=float(np.mean(raw.final[:, list(S.FINAL_COLUMNS).index("t_end")])),
                )
            )
    return pd.DataFrame(rows)


def _warm_up(load_campaign, path, sets, setup):
    """Host-only. A setup of the campaign over 10 s when it compiles to the same kernel as
    ``setup`` (system.structure_key), else ``setup`` itself."""
    from taichi_launch.core import system as S

    short = load_campaign(path, [*sets, "simulation.duration_s=10.0"])
    s = short.chunk_setup(slice(0, short.n_members))
    return s if S.structure_key(S.build_system(s)) == S.structure_key(S.build_system(setup)) else setup


def _machine() -> str:
    """Host-only. The machine, in words: CPU model, architecture, CPU count, platform."""
    from taichi_launch.tools import roofline

    return f"{roofline.detect_host().name}, {platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}"


def end_to_end(name: str, members: int | None, rounds: int, extra_args=()) -> pd.DataFrame:
    """Host-only. A campaign as a user runs it: ``taichi-launch campaign NAME`` (its report
    included) in a fresh interpreter on an empty Taichi offline cache ("cold"), then again on
    the cache that run filled ("warm"), ``rounds`` times, each round with its own new cache.

    extra_args: more arguments of ``campaign`` (e.g. ``--set KEY=VALUE``, ``--no-report``).
    Returns one row per run: round, cache, wall_s (the process, start to exit), chunks_s (the
    chunks, from its manifest), build_s, first_window_s (the compile or the cached kernel's load,
    with the first window), run_s (the chunks' kernel windows), other_s = wall_s - chunks_s
    (interpreter start, set-up, combining the results, the report), kernels_compiled (the
    kernel files, ``*.tic``, that the run added to the offline cache or wrote again; 0 for a run
    that found every kernel cached), members, machine.
    """
    rows = []
    extra = (["--members", str(int(members))] if members else []) + [str(a) for a in extra_args]
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(Path(tmp) / f"cache{r}"))
            for label in ("cold", "warm"):
                folder = Path(tmp) / f"run{r}-{label}"
                cmd = [sys.executable, "-m", "taichi_launch.cli", "campaign", name, "--out", str(folder)]
                cache = Path(env["TI_OFFLINE_CACHE_FILE_PATH"])
                before = _kernel_files(cache)
                t0 = time.perf_counter()
                subprocess.run([*cmd, "-q", "--no-progress", *extra], env=env, check=True, capture_output=True)
                wall = time.perf_counter() - t0
                after = _kernel_files(cache)
                compiled = sum(1 for f, t in after.items() if before.get(f) != t)
                manifest = json.loads((folder / "manifest.json").read_text())
                chunks = list(manifest["chunks"].values())
                chunks_s = float(manifest["wall_s_chunks"])
                rows.append(
                    dict(
                        campaign=manifest["campaign"],
                        round=r,
                        cache=label,
                        wall_s=wall,
                        chunks_s=chunks_s,
                        build_s=sum(c["build"] for c in chunks),
                        first_window_s=sum(c["first_window"] for c in chunks),
                        run_s=sum(c["run"] for c in chunks),
                        other_s=wall - chunks_s,
                        kernels_compiled=compiled,
                        members=sum(c["members"] for c in chunks),
                        machine=_machine(),
                    )
                )
    return pd.DataFrame(rows)


def _kernel_files(cache: Path) -> dict:
    """Host-only. {path: mtime_ns} of the compiled kernels (``*.tic``, Taichi 1.7's offline
    cache files, in any subfolder) under ``cache``; empty where it does not exist."""
    return {p: p.stat().st_mtime_ns for p in cache.rglob("*.tic")} if cache.is_dir() else {}


def roofline_lines(df: pd.DataFrame, host=None) -> list[str]:
    """Host-only. The roofline summary of a profile() frame: flops per member-step, the
    achieved GFLOP/s of the whole step on all cores, and its fraction of the float64 peaks of
    ``host`` (a roofline.Host; default: this machine, roofline.detect_host), named with its CPU
    model, ISA, clock and cores.

    The profile's ns per member-step are wall time of the kernel on all its threads (members in
    parallel: elapsed time / (members x steps)), so the rate is 1e9 / ns on the whole machine
    and one thread spends threads x ns on each of its member-steps."""
    from taichi_launch.tools import roofline

    h = roofline.detect_host() if host is None else host
    whole = df[df.part == "whole step"].iloc[0]
    rate = 1e9 / whole.ns_per_member_step  # member-steps/s, all threads together
    threads = h.cores
    gflops = whole.flops_per_call * rate / 1e9
    return [
        f"one member-step: {whole.flops_per_call:.0f} flops (static count, an upper bound), "
        f"{whole.transcendental_per_call:.0f} libm calls, {whole.ns_per_member_step:.0f} ns of wall time on "
        f"{threads} threads ({threads * whole.ns_per_member_step:.0f} ns of one thread)",
        h.describe(),
        f"kernel: {rate / 1e6:.2f} M member-steps/s on {threads} threads = {gflops:.2f} GFLOP/s, "
        f"{100 * gflops / h.scalar:.1f} % of this host's scalar peak, {100 * gflops / h.vector:.2f} % of "
        f"its {h.isa} peak ({h.name})",
    ]


def host_of(args):
    """Host-only. This machine's roofline.Host with the figures stated on the command line
    (--isa, --fma/--no-fma, --clock-ghz, --cores, --fma-units; each absent one detected)."""
    from taichi_launch.tools import roofline

    return roofline.stated_host(
        roofline.detect_host(),
        isa=getattr(args, "isa", None),
        fma=getattr(args, "fma", None),
        clock_ghz=getattr(args, "clock_ghz", None),
        cores=getattr(args, "cores", None),
        fma_units=getattr(args, "fma_units", None),
    )


def _out_dir(args) -> Path:
    """Host-only. The folder the bench writes its files to (made): --out, else reports/bench
    under the current folder."""
    out = Path(args.out) if args.out else Path.cwd() / "reports" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    return out


def main(args) -> int:
    from taichi_launch.kernels.backend import Session

    chosen = [f for f in ("profile", "math", "lanes", "against", "campaign", "end_to_end") if getattr(args, f, None)]
    if len(chosen) > 1:
        from taichi_launch.errors import InputError

        flags = ", ".join("--" + f.replace("_", "-") for f in chosen)
        raise InputError("one of --profile, --math, --lanes, --against, --campaign, --end-to-end", found=flags)
    if getattr(args, "campaign", None):
        out = _out_dir(args)
        df = campaign_bench(
            args.campaign, (args.members or [None])[0], args.repeats, args.numpy_repeats,
            overrides=getattr(args, "overrides", None) or (), numpy_duration=getattr(args, "numpy_duration", None),
        )  # fmt: skip
        df.to_csv(out / f"campaign-{df.campaign.iloc[0]}.csv", index=False)
        print(df.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        for grid, g in df.groupby("grid", sort=False):
            r = g.set_index("backend").member_steps_per_s
            if "numpy" in r and "taichi" in r:
                print(f"{grid}: kernel / numpy: {r['taichi'] / r['numpy']:.3g}")
        if df.grid.nunique() == 2:
            steps = df.set_index(["backend", "grid"]).member_steps
            for b in dict.fromkeys(df.backend):  # each backend's own flights (numpy's may be cut short)
                print(f"{b}: member-steps uniform / schedule: {steps[b, 'uniform'] / steps[b, 'schedule']:.3g}")
        print(f"written {out / ('campaign-' + df.campaign.iloc[0] + '.csv')}")
        return 0
    if getattr(args, "end_to_end", None):
        out = _out_dir(args)
        df = end_to_end(args.end_to_end, (args.members or [None])[0], args.repeats)
        path = out / f"end-to-end-{df.campaign.iloc[0]}.csv"
        df.to_csv(path, index=False)
        print(df.drop(columns=["machine"]).to_string(index=False, float_format=lambda x: f"{x:.3g}"))
        for label in ("cold", "warm"):
            print(f"{label}: median wall {df[df.cache == label].wall_s.median():.1f} s")
        print(f"written {path}")
        return 0
    if getattr(args, "profile", False):
        out = _out_dir(args)
        host = host_of(args)  # a bad stated figure fails before the profile runs
        df = profile((args.members or [4096])[0], 40.0, 200, args.repeats)
        df.to_csv(out / "profile.csv", index=False)
        print(df.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        lines = roofline_lines(df, host)
        (out / "roofline.txt").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
        print(f"written {out / 'profile.csv'} and {out / 'roofline.txt'}")
        return 0
    if getattr(args, "math", False):
        out = _out_dir(args)
        df = compare_math((args.members or [10000])[0], args.steps, args.repeats, out)
        print(df.drop(columns=["runs_s", "machine"]).to_string(index=False))
        r = df.set_index("math")["member_steps_per_s"]
        print(f"poly / libm member-steps/s = {r['poly'] / r['libm']:.3f}; machine: {df.machine.iloc[0]}")
        print(f"written {out / 'math.csv'}")
        return 0
    if getattr(args, "lanes", False):
        out = _out_dir(args)
        df = compare_lanes((args.members or [10000])[0], max(args.repeats, 5), out)
        print(df.drop(columns=["runs_ns", "machine"]).to_string(index=False, float_format=lambda x: f"{x:.4g}"))
        print(f"machine: {df.machine.iloc[0]}; written {out / 'lanes.csv'}")
        return 0
    if getattr(args, "against", None):
        out = _out_dir(args)
        df = compare_versions(args.against, (args.members or [10000])[0], args.steps, args.repeats, out)
        print(df.drop(columns=["runs_s"]).to_string(index=False))
        for name in VERSION_WORKLOADS:
            r = df[df.workload == name].set_index("version")["member_steps_per_s"]
            print(f"{name}: new/old member-steps/s = {r['new'] / r['old']:.3f}")
        print(f"written {out / 'compare.csv'}")
        return 0

    sizes = args.members or ([100, 1000] if args.quick else [100, 1000, 10000, 100000])
    steps = 60 if args.quick else args.steps
    reps = args.repeats
    numpy_max = 10000
    rows = []
    session = Session("cpu")
    for n in sizes:
        tt = time_taichi(n, steps, reps, session)
        rows.append(dict(backend="taichi", members=n, steps=steps, median_s=float(np.median(tt)), runs=reps))
        if n <= numpy_max:
            tn = time_numpy(n, steps, reps)
            rows.append(dict(backend="numpy", members=n, steps=steps, median_s=float(np.median(tn)), runs=reps))
    rows += time_running_loads(min(sizes[-1], 10000), steps, reps, session)  # issue 28
    n_scalar = 2 if args.quick else 3
    ts = time_scalar(n_scalar, steps, max(1, min(reps, 2)))
    rows.append(
        dict(
            backend="scalar-loop",
            members=n_scalar,
            steps=steps,
            median_s=float(np.median(ts)),
            runs=max(1, min(reps, 2)),
        )
    )
    df = pd.DataFrame(rows)
    df["member_steps_per_s"] = df["members"] * df["steps"] / df["median_s"]
    mem = memory_per_member(session)
    comp = compile_times()
    out = _out_dir(args)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    machine = _machine()
    df["machine"] = machine
    df.to_csv(out / f"bench-{stamp}.csv", index=False)
    df.to_csv(out / "latest.csv", index=False)
    extra = pd.DataFrame(
        [dict(compile_cold_s=comp["cold"], compile_warm_s=comp["warm"], bytes_per_member=mem, machine=machine)]
    )
    extra.to_csv(out / "latest-compile-memory.csv", index=False)
    print(df.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    ratio = _ratios(df)
    for k, v in ratio.items():
        print(f"{k}: {v:.3g}")
    print(
        f"JIT compile: cold {comp['cold']:.2f} s, warm (offline cache) {comp['warm']:.2f} s; "
        f"per-member fields {mem:.0f} bytes; machine: {machine}"
    )
    print(f"CSV: {out / 'latest.csv'}")
    return 0


def _ratios(df: pd.DataFrame) -> dict:
    rate = {(r.backend, r.members): r.member_steps_per_s for r in df.itertuples()}
    out = {}
    for n in sorted({m for b, m in rate if b == "taichi"}):
        if ("numpy", n) in rate:
            out[f"kernel / numpy at {n} members"] = rate[("taichi", n)] / rate[("numpy", n)]
    on, off = (next((v for (b, _), v in rate.items() if b == label), None) for label, _ in LOADS_ROWS)
    if on is not None and off is not None:
        out["running loads: with / without (member-steps/s)"] = on / off
    scal = [v for (b, _), v in rate.items() if b == "scalar-loop"]
    if scal:
        best = max(v for (b, _), v in rate.items() if b == "taichi")
        out["best kernel / scalar loop"] = best / scal[0]
    return out


# --------------------------------------------------------------------------- old vs new, one run
_VERSION_CHILD = r"""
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
t0 = time.perf_counter()
s = Session("cpu")
s.run(setup(60))                     # compile (or load from the offline cache)
t1 = time.perf_counter()
s.run(setup(steps))
print(json.dumps({"run_s": time.perf_counter() - t1, "first_s": t1 - t0, "file": api.__file__}))
"""

VERSION_WORKLOADS = {
    "thesis-setup": {"turbulence": "thesis", "attitude_scheme": "improved", "atmosphere_interpolate": False},
    "defaults": {},
}


def _child_run(root: Path, repo: Path, n: int, steps: int, workload: dict, env: dict | None = None) -> dict:
    """One child process on the tree ``root``: {"run_s": the timed run, "first_s": Taichi's
    start and the first (compiling or cache-loading) run}; ``env`` adds environment variables."""
    mode = "installed" if root == repo else "isolate"
    out = subprocess.run(
        [sys.executable, "-c", _VERSION_CHILD, str(root), str(n), str(steps), json.dumps(workload), mode],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if not res["file"].startswith(str(root)):
        raise RuntimeError(f"imported {res['file']}, expected a module under {root}")
    return res


def _time_version(root: Path, repo: Path, n: int, steps: int, workload: dict) -> float:
    return _child_run(root, repo, n, steps, workload)["run_s"]


def compare_math(members: int, steps: int, rounds: int, out_dir: Path) -> pd.DataFrame:
    """Host-only. The kernel with libm and with the polynomial transcendentals (kernels/polymath.py,
    ``TL_KERNEL_MATH``) side by side: child processes alternate libm, poly ``rounds`` times on the
    default workload; the first round of each starts from an empty offline cache (its ``first_s``
    is the cold compile), the others load it. Writes ``math.csv`` (medians and every run)."""
    repo = Path(__file__).resolve().parents[2]
    times: dict[str, list[float]] = {"libm": [], "poly": []}
    cold: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(rounds):
            for mode in times:
                env = {"TL_KERNEL_MATH": mode, "TI_OFFLINE_CACHE_FILE_PATH": str(Path(tmp) / mode)}
                res = _child_run(repo, repo, members, steps, {}, env)
                times[mode].append(res["run_s"])
                if k == 0:
                    cold[mode] = res["first_s"]
                print(f"{mode} {res['run_s']:.3f} s (first run {res['first_s']:.1f} s)", flush=True)
    rows = []
    for mode, ts in times.items():
        med = float(np.median(ts))
        rows.append(
            dict(
                math=mode,
                members=members,
                steps=steps,
                median_run_s=med,
                member_steps_per_s=members * steps / med,
                cold_first_run_s=cold[mode],
                runs_s=" ".join(f"{t:.3f}" for t in ts),
                machine=_machine(),
            )
        )
    df = pd.DataFrame(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_dir / "math.csv", index=False)
    return df


_LANES_CHILD = r"""
import json, sys
from pathlib import Path
n, t_state, reps, rounds = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
lanes = tuple(int(k) for k in sys.argv[5].split(","))
from taichi_launch.kernels import polymath, runtime
runtime.init("cpu", print_kernel_llvm_ir_optimized=True)
from taichi_launch.kernels.backend import Session
from taichi_launch.tools import bench, profiling, roofline
s = Session("cpu")
s.run(bench._setup(n, int(round(t_state * 60))))
res = profiling.time_lanes(s._ens, n, t_state, reps, rounds, lanes)
ops = []
for f in sorted(Path(".").glob("*llvm_ir_optimized*.ll")):  # in compile order: the lane counts' order
    ll = f.read_text()
    if roofline.kernel_name(ll) == "stage_blocks":
        ops.append(roofline.count_ops(ll))
print(json.dumps({"math": polymath.MODE, "res": {str(k): v for k, v in res.items()}, "ops": ops}))
"""


def compare_lanes(
    members: int,
    rounds: int,
    out_dir: Path,
    lanes=(1, 4, 8),
    t_state: float = 30.0,
    reps: int = 50,
    modes=("libm", "poly"),
):
    """Host-only. The lanes experiment (issue 29 item 2): the kernel's stage derivative
    (tools.profiling.stage_derivative: environment, mass properties, thrust directions and
    evaluation, 4 of them a step) in tools.profiling.stage_blocks with each lane count of
    ``lanes`` (1: one member a loop iteration, the scalar kernel's form; L: blocks of L members
    unrolled in one iteration; the first count is the ratios' base), the counts alternating
    ``rounds`` times in one child process per math mode of ``modes`` (libm and the polynomial
    transcendentals, ``TL_KERNEL_MATH``), each on an empty offline cache, on ``members`` members
    of the bench workload flown to ``t_state`` [s], ``reps`` calls per member per timing. The
    optimised LLVM IR of each block kernel is counted (roofline.count_ops): ``vector_flops`` are
    the flops in instructions of more than one double lane, what the vectorisers packed. Writes
    ``lanes.csv``: one row per math mode and lane count, ns per member-call (median and every
    round), member-calls/s, the ratio to the base of the same mode, the members' outputs'
    largest relative difference from the base and the number of distinct member outputs
    (time_lanes), compile s and the counts. Raises InputError for members that are not a
    positive multiple of every lane count, before any child starts."""
    from taichi_launch.errors import InputError

    if members <= 0 or any(members % k for k in lanes):
        raise InputError(f"a positive multiple of every lane count {list(lanes)}", column="--members", found=members)
    rows = []
    for mode in modes:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "TL_KERNEL_MATH": mode, "TI_OFFLINE_CACHE_FILE_PATH": str(Path(tmp) / "cache")}
            args = [str(members), str(t_state), str(reps), str(rounds), ",".join(str(k) for k in lanes)]
            out = subprocess.run(
                [sys.executable, "-c", _LANES_CHILD, *args], cwd=tmp, env=env, capture_output=True, text=True
            )
            if out.returncode != 0:
                raise RuntimeError(f"the lanes child ({mode}) failed:\n{out.stderr[-2000:]}")
            got = json.loads(out.stdout.strip().splitlines()[-1])
        ops = got["ops"] if len(got["ops"]) == len(lanes) else [{}] * len(lanes)
        base = got["res"][str(lanes[0])][0]
        for k, o in zip(lanes, ops):
            med, runs, compile_s, diff, distinct = got["res"][str(k)]
            rows.append(
                dict(
                    math=got["math"],
                    lanes=k,
                    members=members,
                    t_state_s=t_state,
                    ns_per_member_call=med * 1e9,
                    member_calls_per_s=1.0 / med,
                    ratio_to_lanes_1=base / med,
                    max_rel_diff_to_lanes_1=diff,
                    members_distinct=distinct,
                    compile_s=compile_s,
                    flops_per_block=o.get("flops", np.nan),
                    vector_flops_per_block=o.get("vector_flops", np.nan),
                    transcendental_per_block=o.get("transcendental", np.nan),
                    rounds=rounds,
                    runs_ns=" ".join(f"{r * 1e9:.1f}" for r in runs),
                    machine=_machine(),
                )
            )
            print(f"{mode} lanes {k}: {med * 1e9:.1f} ns a member-call (compile {compile_s:.1f} s)", flush=True)
    df = pd.DataFrame(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_dir / "lanes.csv", index=False)
    return df


def compare_versions(old: str, members: int, steps: int, rounds: int, out_dir: Path) -> pd.DataFrame:
    """Host-only. Kernel run time of git commit ``old`` and of this checkout side by side.

    ``old`` is checked out into a temporary git worktree; subprocesses alternate between the two
    trees on the same workload (after a warm-up run that compiles or loads the kernel),
    ``rounds`` times each, for two workloads: ``thesis-setup`` (thesis turbulence, improved
    attitude scheme, nearest-lower atmosphere: the same work in both versions) and ``defaults``
    (each version's own defaults). Writes ``compare.csv`` (medians and every run) to out_dir.
    """
    import subprocess
    import tempfile

    repo = Path(__file__).resolve().parents[2]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old_tree = Path(tmp) / "old"
        subprocess.run(
            ["git", "-C", str(repo), "worktree", "add", "--detach", str(old_tree), old], check=True, capture_output=True
        )
        link = old_tree / "taichi_launch" / "kernels"
        if not link.exists():  # commits before the tracked symlink
            link.symlink_to(old_tree / "kernels")
        try:
            for name, wl in VERSION_WORKLOADS.items():
                times: dict[str, list[float]] = {"old": [], "new": []}
                for _ in range(rounds):
                    for label, root in (("old", old_tree), ("new", repo)):
                        times[label].append(_time_version(root, repo, members, steps, wl))
                        print(f"{name} {label} {times[label][-1]:.3f} s", flush=True)
                for label in ("old", "new"):
                    med = float(np.median(times[label]))
                    rows.append(
                        dict(
                            workload=name,
                            version=label,
                            commit=old if label == "old" else "working tree",
                            members=members,
                            steps=steps,
                            median_run_s=med,
                            member_steps_per_s=members * steps / med,
                            runs_s=" ".join(f"{t:.3f}" for t in times[label]),
                        )
                    )
        finally:
            subprocess.run(
                ["git", "-C", str(repo), "worktree", "remove", "--force", str(old_tree)], capture_output=True
            )
    df = pd.DataFrame(rows)
    out_dir.mkdir(parents=True, exist_ok=True)
    df.to_csv(out_dir / "compare.csv", index=False)
    return df
