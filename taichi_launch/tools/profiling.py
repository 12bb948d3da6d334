"""Microkernels that time each part of the ensemble kernel's step (``taichi-launch bench --profile``).

Host-only entry :func:`time_parts`. Each microkernel loops over the members (parallel, as
``Ensemble.advance`` does) and calls ONE part of the step ``reps`` times per member on the
members' current state (a flight stopped part-way, so tables, wind and aero are in use), with
every input nudged by ``1e-9 * j`` at repetition j so that the compiler cannot hoist the call
out of the loop, and sums a few outputs into a sink field so it cannot drop it. What a part
needs from other parts (the environment, mass properties) is computed once before the loop
and also summed into the sink, so that the microkernel with 0 calls keeps it: the operations
of one call are the 1-call kernel's minus the 0-call kernel's (taichi_launch.tools.roofline). The parts are
the Ensemble's own ``@ti.func`` (the same inlined code as in the kernel), so a part's time per
call times its calls per step is its share of a member-step; what the parts do not cover (the
RK4 combination, events, loop overhead) is the difference from the whole step, timed by
``Ensemble.advance`` on the same members.
"""

import time

import taichi as ti

from taichi_launch.kernels import aero, gravity, rng, turbulence

vec3 = ti.math.vec3

#: part -> calls per member-step in Ensemble.step (4 RK4 stages; once-per-step parts 1)
CALLS_PER_STEP = {
    "environment": 4,
    "aero": 4,
    "thrust": 4,
    "gravity": 4,
    "evaluate": 4,
    "random numbers": 1,
    "turbulence filter": 1,
    "guidance": 1,
    "mass properties": 1,
    "accumulate": 1,
}

#: parts whose time is inside another part's (evaluate holds aero, thrust and gravity)
INSIDE = {"aero": "evaluate", "thrust": "evaluate", "gravity": "evaluate"}


@ti.kernel
def _environment(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        cs = ens.rotations(t)[1]  # a stage's: by angle addition, once a step
        for j in range(reps):
            e = 1e-9 * j
            env = ens.environment(i, t + e, ens.r_I[i] + e, ens.v_I[i] + e, ens.q[i], cs)
            acc += env.rho + env.a + env.h + env.v_air_B[0] + env.wind_B[1] + env.R_EI[0, 1]
        sink[i] += acc


@ti.kernel
def _evaluate(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        env = ens.environment(i, t, ens.r_I[i], ens.v_I[i], ens.q[i], ens.rotations(t)[0])
        m, r_cm_B, I_B = ens.mass_properties(i, ens.m_tank[i])
        dirs = ens.thrust_directions(i, ens.gimbal[i])
        acc = env.h + env.rho + env.v_air_B[0] + env.R_EI[0, 1] + m + r_cm_B[0] + I_B[1, 1] + dirs[0, 0]  # the setup
        for j in range(reps):
            e = 1e-9 * j
            o = ens.evaluate(
                i, t + e, ens.r_I[i] + e, ens.v_I[i], ens.w_I[i], ens.q[i], ens.m_tank[i], ens.gust_B[i] + e,
                dirs, m, r_cm_B, I_B, env, t + e,
            )  # fmt: skip
            acc += o.dv[0] + o.dw[1] + o.dq[2] + o.alpha + o.q_dyn + o.thrust
        sink[i] += acc


@ti.kernel
def _aero(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        env = ens.environment(i, t, ens.r_I[i], ens.v_I[i], ens.q[i], ens.rotations(t)[0])
        m, r_cm_B, _I = ens.mass_properties(i, ens.m_tank[i])
        acc = env.v_air_B[0] + env.rho + env.a + env.h + r_cm_B[0] + m  # the setup
        for j in range(reps):
            e = 1e-9 * j
            v_rel_B = env.v_air_B - ens.gust_B[i] + e
            V, alpha, beta, alpha_tot = aero.aero_angles(v_rel_B)
            mach, q_dyn = aero.mach_qdyn(V, env.rho, env.a)
            if ti.static(ens.opt["aero"] and ens.opt["aero_legacy"]):
                C, flag = aero.coefficients(*ens.aero_tables, mach, alpha, beta, alpha_tot)
                acc += C[0] + C[2] + C[4] + flag
            if ti.static(ens.opt["aero_nd"]):
                p = ens.par[i]
                F, M, clamped = aero.model_loads(
                    ens.aero_spec, ens.tab["aero_axes"], ens.aero_nd, ens, v_rel_B, ens.w_I[i], env.a, env.rho,
                    env.h, r_cm_B, p[0], p[0], ens.stage[i], i,
                )  # fmt: skip
                acc += F[0] + M[1] + clamped
            acc += q_dyn
        sink[i] += acc


@ti.kernel
def _thrust(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        dirs = ens.thrust_directions(i, ens.gimbal[i])
        for j in range(reps):
            e = 1e-9 * j
            F, M, T, mdot = ens.thrust_state(i, t + e, ens.m_tank[i], dirs, vec3(e), t + e)
            acc += F[0] + M[1] + T + mdot[0]
        sink[i] += acc


@ti.kernel
def _gravity(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        for j in range(reps):
            g = gravity.gravity_accel(
                ens.r_I[i] + 1e-9 * j, ens.cst("earth.mu"), ens.cst("earth.j2"), ens.cst("earth.radius")
            )
            acc += g[0] + g[2]
        sink[i] += acc


@ti.kernel
def _random(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        for j in range(reps):
            eta = rng.turbulence_normals(ens.seed[i], j)
            acc += eta[0] + eta[1] + eta[2]
        sink[i] += acc


@ti.kernel
def _turbulence(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        if ti.static(ens.opt["turbulence"] != "off"):
            env = ens.environment(i, t, ens.r_I[i], ens.v_I[i], ens.q[i], ens.rotations(t)[0])
            acc += env.h + env.v_air_B[0]  # the setup
            for j in range(reps):
                e = 1e-9 * j
                st, gust, _ = turbulence.dryden_step(
                    ens.turb[i], vec3(e, -e, 0.5 * e), env.h + e, ti.abs(env.v_air_B[0]), ens.par[i][0], 1 / 60,
                    ens.opt["turbulence"],
                )  # fmt: skip
                acc += st[0] + gust[1] + gust[2]
        sink[i] += acc


@ti.kernel
def _guidance(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        env = ens.environment(i, t, ens.r_I[i], ens.v_I[i], ens.q[i], ens.rotations(t)[0])
        m, r_cm_B, _ = ens.mass_properties(i, ens.m_tank[i])  # load relief's moment arm (issue 28)
        acc = env.R_NE[0, 0] + env.R_EI[0, 1] + env.R_NE[2, 2] + env.R_EI[1, 0] + m + r_cm_B[0]  # the setup
        for j in range(reps):
            e = 1e-9 * j
            w = ens.w_I[i] + e
            g, sat = ens.guidance_command(
                i, t + e, ens.r_I[i], ens.v_I[i], w, ens.q[i], ens.gimbal[i], env, m, r_cm_B
            )  # fmt: skip
            acc += g[0] + g[1] + sat
        sink[i] += acc


@ti.kernel
def _mass(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        for _ in range(reps):
            m, r_cm_B, I_B = ens.mass_properties(i, ens.m_tank[i])
            acc += m + r_cm_B[0] + I_B[1, 1]
        sink[i] += acc


@ti.kernel
def _accumulate(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        env = ens.environment(i, t, ens.r_I[i], ens.v_I[i], ens.q[i], ens.rotations(t)[0])
        m, r_cm_B, I_B = ens.mass_properties(i, ens.m_tank[i])
        dirs = ens.thrust_directions(i, ens.gimbal[i])
        o = ens.evaluate(
            i, t, ens.r_I[i], ens.v_I[i], ens.w_I[i], ens.q[i], ens.m_tank[i], ens.gust_B[i], dirs, m, r_cm_B, I_B,
            env, t,
        )  # fmt: skip
        acc = o.q_dyn + o.alpha + o.beta + o.mach + env.h + o.F_aero_B[1] + o.alpha_tot + o.V  # the setup
        for j in range(reps):
            ens.accumulate(i, t + 1e-9 * j, env, o, 1 / 60)
        sink[i] += ens.count[i] + acc


@ti.kernel
def _empty(ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64):
    for i in range(n):
        acc = 0.0
        for j in range(reps):
            acc += t + 1e-9 * j
        sink[i] += acc


@ti.func
def stage_derivative(ens: ti.template(), i, t, e, cs):
    """One RK4 stage's derivative of member i (the step's hot part: 4 evaluations a step; the
    thrust directions are computed once a step there, here with each derivative): the
    environment, the mass properties, the thrust directions and the evaluation, exactly the
    Ensemble's own functions on its current state with every state input nudged by e (see the
    module docstring; the attitude q is not, a nudged quaternion is no rotation), at t [s] with
    the Earth rotation [cos, sin] cs. Returns a sum of outputs [-]."""
    r = ens.r_I[i] + e
    v = ens.v_I[i] + e
    m_tank = ens.m_tank[i] + e
    env = ens.environment(i, t + e, r, v, ens.q[i], cs)
    m, r_cm_B, I_B = ens.mass_properties(i, m_tank)
    dirs = ens.thrust_directions(i, ens.gimbal[i] + e)
    o = ens.evaluate(
        i, t + e, r, v, ens.w_I[i] + e, ens.q[i], m_tank, ens.gust_B[i] + e, dirs, m, r_cm_B, I_B, env, t + e,
    )  # fmt: skip
    return o.dv[0] + o.dw[1] + o.dq[2] + o.alpha + o.q_dyn + o.thrust + env.rho


@ti.kernel
def stage_blocks(
    ens: ti.template(), sink: ti.template(), n: ti.i32, reps: ti.template(), t: ti.f64, lanes: ti.template()
):
    """The lanes experiment (issue 29 item 2; ``taichi-launch bench --lanes``): ``reps`` stage
    derivatives (stage_derivative) of each of the first n members (n a multiple of lanes), one
    parallel loop iteration per block of ``lanes`` consecutive members whose lanes are the
    one-member function unrolled at compile time (``ti.static``), so that LLVM's SLP vectoriser
    may pack the lanes' isomorphic operations into vector instructions. lanes = 1 is the scalar
    kernel's form (one member an iteration)."""
    for b in range(n // lanes):
        cs = ens.rotations(t)[1]
        acc = ti.Vector([0.0 for _ in range(lanes)], dt=ti.f64)
        for j in range(reps):
            e = 1e-9 * j
            for k in ti.static(range(lanes)):
                acc[k] += stage_derivative(ens, b * lanes + k, t, e, cs)
        for k in ti.static(range(lanes)):
            sink[b * lanes + k] += acc[k]


def time_lanes(ens, n: int, t: float, reps: int, rounds: int, lanes=(1, 4, 8)) -> dict:
    """Host-only. Seconds per stage derivative per member of stage_blocks at each lane count,
    the lane counts alternating in each of ``rounds`` rounds after one compiling launch each:
    {lanes: (median s per member-call, [every round's s per member-call], compile s, largest
    relative difference of the members' sums from the first lane count's [-], distinct member
    sums [-])}. ens: an Ensemble whose first n members (n a multiple of every lane count) fly at
    t [s]. The difference shows that a block computes each member's own derivative (the same inlined
    function; a packed instruction may round or contract differently)."""
    import numpy as np

    if any(n % k for k in lanes):
        raise ValueError(f"members {n} is not a multiple of every lane count {lanes}")
    sink = ti.field(ti.f64, shape=ens.n)
    first, sums = {}, {}
    for k in lanes:
        sink.fill(0.0)
        t0 = time.perf_counter()
        stage_blocks(ens, sink, n, reps, t, k)
        ti.sync()
        first[k] = time.perf_counter() - t0
        sums[k] = sink.to_numpy()[:n]
    ref = sums[lanes[0]]
    diff = {k: float(np.max(np.abs(v - ref) / np.maximum(np.abs(ref), 1e-300))) for k, v in sums.items()}
    runs: dict = {k: [] for k in lanes}
    for _ in range(rounds):
        for k in lanes:
            t0 = time.perf_counter()
            stage_blocks(ens, sink, n, reps, t, k)
            ti.sync()
            runs[k].append((time.perf_counter() - t0) / (n * reps))
    return {
        k: (float(np.median(r)), r, max(first[k] - float(np.median(r)) * n * reps, 0.0), diff[k], len(set(sums[k])))
        for k, r in runs.items()
    }


KERNELS = {
    "environment": _environment,
    "evaluate": _evaluate,
    "aero": _aero,
    "thrust": _thrust,
    "gravity": _gravity,
    "random numbers": _random,
    "turbulence filter": _turbulence,
    "guidance": _guidance,
    "mass properties": _mass,
    "accumulate": _accumulate,
    "loop overhead": _empty,
}


def time_parts(ens, n: int, t: float, reps: int, repeats: int) -> dict:
    """Host-only. Seconds per call of each part, per member: {part: (median s/call, compile s)}.

    ens: an Ensemble whose first n members hold a flight state at time t [s]; reps: calls per
    member per timing; repeats: timings per part (median). Compile time is the first launch's
    excess over the median.
    """
    import numpy as np

    sink = ti.field(ti.f64, shape=ens.n)
    out = {}
    for name, kern in KERNELS.items():
        t0 = time.perf_counter()
        kern(ens, sink, n, reps, t)
        ti.sync()
        first = time.perf_counter() - t0
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            kern(ens, sink, n, reps, t)
            ti.sync()
            runs.append(time.perf_counter() - t0)
        med = float(np.median(runs))
        out[name] = (med / (n * reps), max(first - med, 0.0))
    return out


__all__ = ["CALLS_PER_STEP", "INSIDE", "KERNELS", "stage_blocks", "stage_derivative", "time_lanes", "time_parts"]
