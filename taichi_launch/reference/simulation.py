"""The numpy wiring of all models: derivative evaluation (Fig. 4.1) and the time step (design.md).

This is the ONE place where the numpy reference models are wired together; its twin is
``taichi_launch.kernels.simulation``. The static System, the declarations of state, outputs
and history, the initial state and the finalisation are backend-neutral
(:mod:`taichi_launch.core.system`). Both backends follow the same order:

At step k, from the state at t_k:
1. environment at t_k (altitude, atmosphere, wind) and the gust-free relative airflow;
   turbulence: the step's normals, one Dryden update, gusts held over the step;
2. guidance and control: TVC command once, held over the step;
6. accumulators, declared integrals and the history sample from this first evaluation at t_k;
3-4. RK4 (4.5-4.9) on [r_I, v_I, w_I, q, m_tank] (attitude scheme "rk4", the default: every
   stage evaluates forces, torques, mass flows and mass properties at its own state; q is
   normalised at the end of each segment), or on [r_I, v_I, w_I, m_tank] with the attitude held
   and advanced by eq. 5.7-5.11 ("improved") or 5.3-5.4 ("previous") from w_I and dw_I at the
   segment's start. The step is flown in SEGMENTS (issue 27, ``integrate_step``): each ends at
   the next known time where the derivatives jump (a thrust-curve node, an ignition, a time
   threshold; ``next_breakpoint``) or at the step's end; when a state event is due at a
   segment's end (a tank running dry, release from the pad, rail exit, tower clearance, ground
   contact, an altitude or q_dyn threshold, the guidance's cut-off at the target energy;
   ``events_due``), the segment's length is bisected
   down to system.EVENT_TOL_S and the segment ends there. At each segment's end the events are
   applied (``segment_end``: tanks emptied, the cut-off, release, rail exit, impact, burnouts,
   separations, ignitions, jettisons); NaN/Inf -> diverged (state kept at the segment's start). Within a
   segment the tanks' emptiness, the stage, the attachments, gusts and commands are held, and
   each thrust curve is read on the piece where the segment starts. Stopped members are frozen.
At k = n_steps (t = duration) steps 1, 2 and 6 run once more without integration, so the
history and the peaks include the end of the run.

Arrays carry a leading member axis N (vectors (N, 3), quaternions (N, 4) scalar first).
"""

from __future__ import annotations

import numpy as np

from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.core.system import BURNOUT, DIVERGED, IMPACT, LIFTOFF_MARGIN_M, RUNNING, State, System
from taichi_launch.reference import (
    actuator,
    aero,
    airflow,
    atmosphere,
    attitude,
    debris,
    dynamics,
    frames,
    gravity,
    guidance,
    integrator,
    loads,
    mass,
    pad,
    quaternion,
    rail,
    rng,
    staging,
    table,
    thrust,
    turbulence,
    wind,
)


def mass_properties(sys: System, members, m_tank, attached=None):
    """Total mass (N,), centre of mass r_cm_B (N,3), inertia I_B (N,3,3) (eqs. 4.10–4.15).

    attached: (N, B') int, 1 while each body is on the vehicle (state ``attached``; None: all):
    a separated or jettisoned body counts with mass and inertia 0 (issue 14).

    Each tank's propellant by its model (sys.vehicle.tank_model, reference.mass.TANK_MODELS):
    the thesis's solid cylinder at the tank's centre (4.15), the liquid column settled aft
    (``mass.liquid_column``: its centre moves aft as it drains) or the port-burning grain
    (``mass.grain_inertia``, centre fixed); geometry and density per member where dispersed."""
    veh = sys.vehicle
    n = m_tank.shape[0]
    m_b, p_b, I_b = S.member_bodies(sys, members)  # per-member bodies (issue 15)
    if attached is not None:  # issue 14: the bodies that left the vehicle weigh nothing
        off = attached[:, : m_b.shape[1]] == 0
        m_b = np.where(off, 0.0, m_b)
        I_b = np.where(off[:, :, None, None], 0.0, I_b)
    mc = S.member_constant
    p_t = np.broadcast_to(veh.tank_center, (n,) + veh.tank_center.shape).copy()
    I_t = np.zeros((n, veh.tank_m0.size, 3, 3))
    for j, model in enumerate(veh.tank_model):
        radius = mc(members, f"tank{j}.radius", veh.tank_radius[j])
        length = mc(members, f"tank{j}.length", veh.tank_length[j])
        density = mc(members, f"tank{j}.density", veh.tank_density[j])
        name = mass.TANK_MODELS[model]
        if name == "liquid":
            roll = mc(members, f"tank{j}.roll", veh.tank_roll[j])
            dx, I_t[:, j] = mass.liquid_column(m_tank[:, j], radius, length, density, roll)
            p_t[:, j, 0] = p_t[:, j, 0] + dx
        elif name == "grain":
            I_t[:, j] = mass.grain_inertia(m_tank[:, j], radius, length, density)
        else:
            I_t[:, j] = mass.cylinder_inertia(m_tank[:, j], radius, length)
    m_all = np.concatenate([m_b, m_tank], axis=1)
    p_all = np.concatenate([p_b, p_t], axis=1)
    return mass.composite(m_all, p_all, np.concatenate([I_b, I_t], axis=1))


def era(sys: System, t):
    """Rotation angle [rad] of the Earth-fixed frame at simulation time t: the ERA of the epoch
    (eq. 5.16-5.17) plus omega_e t, so the frame turns at the configured rate (constant when
    omega_e = 0) and a body at rest on the ground stays at rest (the ERA formula's own rate,
    7.2921151467e-5 rad/s, differs from Omega_E = 7.292115e-5 by 2e-14 relative: 9 um/s at the
    equator)."""
    e = sys.earth
    return e.theta0 + e.omega_e * t


def rotations(sys: System, t):
    """cos, sin of the Earth rotation angle at t and at the RK4 stages' t + dt/2 and t + dt:
    ((c, s), (c_half, s_half), (c_step, s_step)), scalars; the stages' by angle addition
    (frames.rotation_advance with the System's cos/sin of omega_e dt/2 and dt), so a step takes
    one cosine and one sine for its five Earth rotations."""
    e = sys.earth
    theta = era(sys, t)
    c, s = np.cos(theta), np.sin(theta)
    return (
        (c, s),
        frames.rotation_advance(c, s, e.cos_half, e.sin_half),
        frames.rotation_advance(c, s, e.cos_step, e.sin_step),
    )


def _r_theta_at(sys: System, t, n: int, cs=None):
    """ECI -> ECEF rotation (n, 3, 3) at time t: from cs = (cos, sin) of the Earth rotation
    angle (one of rotations()) when given, else frames.r_theta of era(t)."""
    if cs is None:
        return frames.r_theta(S.per_member(era(sys, t), n))
    return frames.r_theta_cs(S.per_member(cs[0], n), S.per_member(cs[1], n))


def environment(sys: System, members, t, r_I, v_I, q, cs=None):
    """Altitude, frames, atmosphere, mean wind and the gust-free airflow at (t, r_I, v_I, q).

    cs: (cos, sin) of the Earth rotation angle at t (one of rotations()), or None: from era(t).

    Returns the ENV_FIELDS record as a dict: theta, h (N,), R_NE, R_EI (N,3,3), rho, a (N,),
    wind_N, wind_B, v_air_B (N,3) (relative airflow without gusts), clamp flags atm_flag,
    wind_flag (N,) bool.
    """
    n = r_I.shape[0]
    e = sys.earth
    theta = S.per_member(era(sys, t), n)
    R_IE_T = _r_theta_at(sys, t, n, cs)
    r_E = np.einsum("nij,nj->ni", R_IE_T, r_I)
    h, R_NE = frames.altitude_ned(r_E, e.altitude_model, e.radius)
    rho, a, atm_flag = atmosphere.lookup(
        sys.atm.rho, sys.atm.a, h, sys.atm.dh, sys.atm.interpolate, *sys.atm.segments()
    )
    wind_N, wind_flag = S.member_wind(sys, members, h)  # each member's profile (issue 15)
    R_EI = np.swapaxes(R_IE_T, 1, 2)
    wind_B = wind.wind_to_body(wind_N, R_NE, R_EI, q)
    v_air_B = airflow.relative_airflow(v_I, r_I, wind_B, np.zeros_like(wind_B), q, e.omega_e)
    return dict(
        theta=theta,
        h=h,
        R_NE=R_NE,
        R_EI=R_EI,
        rho=rho,
        a=a,
        wind_N=wind_N,
        wind_B=wind_B,
        v_air_B=v_air_B,
        atm_flag=atm_flag,
        wind_flag=wind_flag,
    )


def thrust_directions(sys: System, members, gimbal):
    """Unit thrust direction of every thruster in body axes, (N, n_thrusters, 3): the gimbal
    (N, 2) [rad] plus the thruster's misalignment (issue 15; 0 unless dispersed). The gimbal is
    held over the step, so a step computes this once for its four RK4 stages."""
    veh = sys.vehicle
    mc = S.member_constant
    n = gimbal.shape[0]
    dirs = np.zeros((n, len(veh.thr_tank), 3))
    for j in range(len(veh.thr_tank)):
        dirs[:, j] = thrust.thrust_direction(
            gimbal[:, 0] + mc(members, f"thr{j}.mis_pitch", 0.0), gimbal[:, 1] + mc(members, f"thr{j}.mis_yaw", 0.0)
        )
    return dirs


def thrust_state(
    sys: System, members, t, m_tank, gimbal, r_cm_B, dirs=None, staging_state=None, t_piece=None, cutoff=None
):
    """Thrust force/moment (body, about the CM), total thrust and mass flow per tank at t.

    dirs: thrust_directions of the gimbal (computed from gimbal when None); staging_state:
    (stage (N,) int, t_stage_start (N,) [s]) for a staged vehicle (issue 14): only the current
    stage's thrusters burn, their curves read at the stage's burn clock (staging.burn_clock; 0
    before its ignition); None: every thruster at t; a third item, or cutoff: (N,) the
    guidance's cut-off flag (issue 27: 1 stops every thruster). t_piece: None (t itself) or (N,)
    [s] the time that picks each curve's piece and whether its stage is lit
    (thrust.thrust_magnitude; issue 27: just after the RK4 segment's start)."""
    if cutoff is None and staging_state is not None and len(staging_state) > 2:
        cutoff = staging_state[2]
    veh = sys.vehicle
    n = m_tank.shape[0]
    F = np.zeros((n, 3))
    M = np.zeros((n, 3))
    total = np.zeros(n)
    mdot = np.zeros_like(m_tank)
    if not veh.thrust_on:
        return F, M, total, mdot
    if dirs is None:
        dirs = thrust_directions(sys, members, gimbal)
    t_arr = S.per_member(t, n)
    mc = S.member_constant
    constants = getattr(members, "constants", {})
    for j, tank in enumerate(veh.thr_tank):
        k = veh.thr_n[j]
        empty = m_tank[:, tank] <= 0.0
        t_j, t_p = t_arr, t_arr if t_piece is None else S.per_member(t_piece, n)
        if staging_state is not None:
            t_j, _ = staging.burn_clock(t_arr, staging_state[1])
            t_p, lit = staging.burn_clock(t_p, staging_state[1])
            empty = empty | ~(lit & (staging_state[0] == veh.thr_stage[j]))
        if cutoff is not None and sys.gnc.closed_loop_stage > 0:
            empty = empty | (cutoff == 1)
        T = thrust.thrust_magnitude(t_j, veh.thr_t[j, :k], veh.thr_thrust[j, :k], empty, t_p)
        T = T * members.thrust_scale * mc(members, f"thr{j}.scale", 1.0)
        pos = veh.thr_pos[j]  # (3,), or (N, 3) where the members disperse it
        if any(f"thr{j}.{ax}" in constants for ax in "xyz"):
            pos = np.broadcast_to(pos, (n, 3)).copy()
            for c, ax in enumerate("xyz"):
                pos[:, c] = mc(members, f"thr{j}.{ax}", pos[:, c])
        Fj, Mj = thrust.thrust_loads(T, dirs[:, j], pos, r_cm_B)
        F, M, total = F + Fj, M + Mj, total + T
        mdot[:, tank] += thrust.mass_flow(T, mc(members, f"thr{j}.isp", veh.thr_isp[j]) * members.isp_scale)
    return F, M, total, mdot


def evaluate(
    sys: System, members, t, r_I, v_I, w_I, q, m_tank, gust_B, gimbal, mp, env=None, dirs=None, staging_state=None,
    t_piece=None,
):  # fmt: skip
    """Derivatives of [r_I, v_I, w_I, q] and the outputs (order of Fig. 4.1).

    mp: (m, r_cm_B, I_B) held over the step; env: a precomputed environment at the same
    (t, r_I, v_I, q), or None; dirs: the step's thrust_directions of the gimbal, or None;
    staging_state, t_piece: see thrust_state.
    Inside an RK4 step q need not be unit: the rotations use q/|q| (an RK4 stage drifts off the
    unit sphere by O(dt^2); rotating with the projected q cuts the tumbling-body error about
    eightfold), the kinematics dq/dt use q itself. Returns the OUTPUTS
    record as a dict (dv, dw (N,3), dq (N,4),
    V, alpha, ..., q_alpha_tot, F_aero_B, M_aero_B, aero_flag, thrust, mdot, mass) plus env.
    """
    if sys.num.attitude_scheme == "rk4":  # q is integrated: its rate; rotations with q/|q|
        dq = attitude.quaternion_rate(q, w_I)
        q = quaternion.quat_normalize(q)
    else:  # the thesis's schemes hold q (unit) over the step and update it afterwards
        dq = np.zeros_like(q)
    if env is None:
        env = environment(sys, members, t, r_I, v_I, q)
    m, r_cm_B, I_B = mp
    v_rel_B = env["v_air_B"] - gust_B
    V, alpha, beta, alpha_tot = aero.aero_angles(v_rel_B)
    mach, q_dyn = aero.mach_qdyn(V, env["rho"], env["a"])
    ae = sys.aero
    F_aero_B = np.zeros_like(r_I)
    M_aero_B = np.zeros_like(r_I)
    aero_flag = np.zeros(r_I.shape[0], dtype=bool)
    # the current stage selects the aero configuration and contributions (issue 14; 1: no [[stage]])
    stage = staging_state[0] if staging_state is not None else np.ones(r_I.shape[0], dtype=np.int64)
    if ae.on and ae.legacy:  # the sparse table (thesis §5.3.4) of each member's configuration
        C, aero_flag, a_ref, l_ref, mrp = stage_coefficients(sys, members, stage, mach, alpha, beta, alpha_tot)
        C = C * np.concatenate([members.cx_scale[:, None], np.repeat(members.cn_scale[:, None], 5, axis=1)], axis=1)
        F_aero_B, M_aero_B = aero.aero_loads(C, q_dyn, a_ref, l_ref[:, None], mrp, r_cm_B)
    if ae.nd:  # the N-dimensional contributions (issue 13), body rates relative to the air
        w_air_B = quaternion.rotate_i2b(q, w_I - np.array([0.0, 0.0, sys.earth.omega_e]))
        spec, consts = S.aero_model(sys, members)
        F_nd, M_nd, clamped = aero.model_loads(
            spec, ae.axes_tab, ae.model.values, consts, v_rel_B, w_air_B, env["a"], env["rho"], env["h"], r_cm_B,
            members.cx_scale, members.cn_scale, stage,
        )  # fmt: skip
        F_aero_B, M_aero_B = F_aero_B + F_nd, M_aero_B + M_nd
        aero_flag = aero_flag | (clamped != 0)
    F_T_B, M_T_B, T_total, mdot = thrust_state(sys, members, t, m_tank, gimbal, r_cm_B, dirs, staging_state, t_piece)
    F_I = quaternion.rotate_b2i(q, F_aero_B + F_T_B)
    M_I = quaternion.rotate_b2i(q, M_aero_B + M_T_B)
    a_I, dw_I = dynamics.rigid_body_derivatives(F_I, M_I, m, I_B, q, w_I)
    e = sys.earth
    a_I = a_I + gravity.gravity_accel(r_I, e.mu, e.j2, e.radius)
    n = r_I.shape[0]
    mrp = np.stack(
        [S.per_member(S.member_constant(members, f"aero.mrp_{c}", ae.mrp_B[j]), n) for j, c in enumerate("xyz")],
        axis=-1,
    )
    F_n, M_mrp_B, M_n, n_B, n_lat = dynamics.load_indicators(F_aero_B, M_aero_B, F_T_B, m, r_cm_B, mrp)
    return dict(
        dv=a_I,
        dw=dw_I,
        dq=dq,
        env=env,
        V=V,
        alpha=alpha,
        beta=beta,
        alpha_tot=alpha_tot,
        mach=mach,
        q_dyn=q_dyn,
        q_alpha_tot=q_dyn * alpha_tot,
        F_aero_B=F_aero_B,
        M_aero_B=M_aero_B,
        F_n=F_n,
        M_mrp_B=M_mrp_B,
        M_n=M_n,
        n_B=n_B,
        n_lat=n_lat,
        aero_flag=aero_flag,
        thrust=T_total,
        mdot=mdot,
        mass=m,
        V_base=np.full((n, 2), np.nan),  # issue 28: set by running_loads_update where computed
        M_base=np.full((n, 2), np.nan),
    )


def stage_coefficients(sys: System, members, stage, mach, alpha, beta, alpha_tot):
    """The sparse table's coefficients and reference geometry of each member's current aero
    configuration (issue 14, system.Aero): the members flying configuration c (stage (N,)
    1-based -> Aero.stage_configuration) evaluate its six rows ``base .. base + 5`` of the
    stacked table (aero.coefficients) with its A_ref, l_ref, MRP constants (per member where
    dispersed; a vehicle without per-stage aero has the one configuration, the [vehicle] table
    and ``aero.*`` geometry). mach, alpha, beta, alpha_tot: (N,) [-, rad]. Returns C (N, 6), flag (N,) bool,
    a_ref (N,) [m^2], l_ref (N,) [m], mrp (N, 3) [m]."""
    ae = sys.aero
    n = np.shape(mach)[0]
    shared = {"aero.a_ref": ae.a_ref, "aero.l_ref": ae.l_ref, **dict(zip(S._CONF1[2], ae.mrp_B)), **ae.geometry}
    conf = ae.stage_configuration(stage)
    arrays = ae.arrays()
    only = np.unique(conf) if len(ae.conf) > 1 else (0,)
    if len(only) == 1:  # every member flies one configuration: no selection (the same values)
        base, k_a, k_l, k_mrp = ae.conf[int(only[0])]
        C, flag = aero.coefficients(*arrays, mach, alpha, beta, alpha_tot, base)  # type: ignore[call-arg]
        mrp = quaternion.stack_last(*(_member_value(members, name, shared, n) for name in k_mrp))
        a_ref, l_ref = (np.asarray(_member_value(members, k, shared, n), dtype=np.float64) for k in (k_a, k_l))
        return C, flag, a_ref, l_ref, mrp
    C, flag = np.zeros((n, 6)), np.zeros(n, dtype=bool)
    a_ref, l_ref, mrp = np.zeros(n), np.zeros(n), np.zeros((n, 3))
    for c, (base, k_a, k_l, k_mrp) in enumerate(ae.conf):
        sel = conf == c
        if not np.any(sel):
            continue
        C[sel], flag[sel] = aero.coefficients(*arrays, mach[sel], alpha[sel], beta[sel], alpha_tot[sel], base)  # type: ignore[call-arg]

        a_ref[sel], l_ref[sel] = (
            _member_value(members, k_a, shared, n)[sel],
            _member_value(members, k_l, shared, n)[sel],
        )
        for j, name in enumerate(k_mrp):
            mrp[sel, j] = _member_value(members, name, shared, n)[sel]
    return C, flag, a_ref, l_ref, mrp


def _member_value(members, name: str, shared: dict, n: int):
    """Runtime constant ``name`` for the members (n,): their own values where dispersed, else shared[name]."""
    return S.per_member(S.member_constant(members, name, shared[name]), n)


def guidance_command(sys: System, members, t, state: State, env):
    """TVC gimbal angles (N,2) for the step and the saturation flag (guidance + PD control)."""
    g, e = sys.gnc, sys.earth
    n = state.q.shape[0]
    if g.mode == "off":
        return np.zeros((n, 2)), np.zeros(n, dtype=bool)
    t_g = pad.flight_time(t, state.held, state.t_liftoff)  # the clock starts at lift-off
    pitch = guidance.pitch_command(t_g, g.pitch_t, g.pitch_rad)
    azimuth = S.per_member(S.member_constant(members, "earth.azimuth", e.azimuth), n)  # issue 15
    turn = t_g >= g.gravity_turn_start
    if g.mode == "gravity_turn" and np.any(turn):
        v_E = np.einsum("nji,nj->ni", env["R_EI"], state.v_I - frames.corotation_velocity(state.r_I, e.omega_e))
        with np.errstate(invalid="ignore", divide="ignore"):
            pitch = np.where(turn, guidance.velocity_pitch(v_E, env["R_NE"], azimuth), pitch)
    q_cmd = guidance.ned_attitude(pitch, azimuth, env["R_NE"], env["R_EI"])
    limited = np.zeros(n, dtype=bool)
    if g.closed_loop_stage > 0:  # issue 27: the upper stages to the target orbit
        q_cmd, limited = closed_loop_command(sys, members, t, state, env, q_cmd)
    e_B = guidance.attitude_error_body(state.q, q_cmd)
    w_B = quaternion.rotate_i2b(state.q, state.w_I)
    mc = S.member_constant  # per-member gains and limits where dispersed (issue 15)
    relief = np.zeros((n, 2))
    if g.load_relief != "off":  # issue 28: angle-of-attack feedback (the air-relative velocity, gusts included)
        v_rel = env["v_air_B"] - state.gust_B
        ref = np.broadcast_to([1.0, 0.0, 0.0], v_rel.shape)  # "total": from body x
        if g.load_relief == "wind":  # the wind's angle: from the Earth-relative velocity, body axes
            ref = env["v_air_B"] + env["wind_B"]
        k_alpha = mc(members, "gnc.k_alpha", g.k_alpha)
        q_on, q_full = mc(members, "gnc.lr_q_on", g.lr_q_on), mc(members, "gnc.lr_q", g.lr_q)
        relief = guidance.load_relief(v_rel, ref, env["rho"], k_alpha, q_on, q_full)
    gimbal, saturated = guidance.tvc_command(
        e_B,
        w_B,
        state.gimbal_cmd,
        mc(members, "gnc.kp", g.kp) * members.kp_scale,
        mc(members, "gnc.kd", g.kd) * members.kd_scale,
        _column(mc(members, "gnc.max_angle", g.max_angle)),
        _column(mc(members, "gnc.max_rate", g.max_rate)),
        g.period,
        relief,
    )
    return gimbal, saturated | limited


def actuator_update(sys: System, members, state: State, dt, run):
    """Issue 28: the gimbal that the thrust sees over the step from t_k, and the actuator's
    advance to t_k + dt (in place, for the running members run (N,) bool). Ideal actuator: the
    gimbal is the command (state ``gimbal_cmd``). Second order (reference.actuator): the gimbal
    is the actuator's angle at t_k (state ``act``, advanced over the previous step), held over
    the step as the command is; then ``act`` is advanced over dt [s] with the step's command
    held. Returns the limit-hit flag (N,) bool."""
    g = sys.gnc
    if not g.actuator:
        state.gimbal = np.where(run[:, None], state.gimbal_cmd, state.gimbal)
        return np.zeros(run.shape[0], dtype=bool)
    mc = S.member_constant
    state.gimbal = np.where(run[:, None], state.act[:, :2], state.gimbal)
    delta, rate, hit = actuator.second_order_step(
        state.act[:, :2],
        state.act[:, 2:],
        state.gimbal_cmd,
        mc(members, "gnc.act_wn", g.act_wn),
        mc(members, "gnc.act_zeta", g.act_zeta),
        mc(members, "gnc.act_max_angle", g.act_max_angle),
        mc(members, "gnc.act_max_rate", g.act_max_rate),
        dt,
    )
    state.act = np.where(run[:, None], np.concatenate([delta, rate], axis=1), state.act)
    return hit & run


def closed_loop_command(sys: System, members, t, state: State, env, q_open):
    """Issue 27: the closed-loop attitude command (reference.guidance) of the members flying a
    stage from Gnc.closed_loop_stage on, q_open (N,4) (the pitch program's) for the others.

    A cycle whose solution is not finite (a state outside the law's domain, e.g. an unreachable
    target) keeps the last solution, or the open-loop command q_open where the stage has none
    yet, and is reported as limited.
    The current stage's thrust T [N] and mass flow at t (thrust_state with the state's
    gimbal), the mass m [kg] (mass_properties) give a_T = T / m, v_e = T / mdot; a stage that
    is not thrusting (a coast, the cut-off) is commanded its own attitude (no error: the PD
    loop damps the rates). The last stage flies the ``insertion`` law and its cut-off is set
    here (state ``cutoff``) once the target energy is reached; the stages before it fly the
    ``apogee`` law (aiming at Gnc.coast_apogee). The solution, with C of (T1) at its time, is
    stored in state ``guid`` for the running members and held whole (C included: a solid's
    tail-off would make it grow without bound) once the burn time left is below Gnc.freeze_time.
    Returns (q_cmd (N,4), limited (N,) bool)."""
    g, e, veh = sys.gnc, sys.earth, sys.vehicle
    n = state.q.shape[0]
    run = state.status == RUNNING
    stage = state.stage if veh.staged else np.ones(n, dtype=np.int64)
    mp = mass_properties(sys, members, state.m_tank, state.attached if veh.staged else None)
    sst = (state.stage, state.t_stage_start, state.cutoff) if veh.staged else None
    _, _, T, mdot = thrust_state(
        sys, members, t, state.m_tank, state.gimbal, mp[1], None, sst, t + S.EVENT_TOL_S, state.cutoff
    )  # fmt: skip
    flow = -mdot.sum(axis=1)  # the propellant flow [kg/s] > 0 (mdot is the tanks' dm/dt)
    thrusting = (stage >= g.closed_loop_stage) & (T > 0.0) & (state.held == 0)
    if not np.any(thrusting & run):
        q = np.where((stage >= g.closed_loop_stage)[:, None], state.q, q_open)
        return q, np.zeros(n, dtype=bool)
    m = mp[0]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        a_T, ve = T / m, T / flow
        r_I, v_I = state.r_I, state.v_I
        incl = S.per_member(g.target_incl, n)
        n_T, v_n = guidance.inclination_velocity(r_I, v_I, incl)
        r = np.linalg.norm(r_I, axis=1)
        r_hat = r_I / r[:, None]
        rdot = np.sum(r_hat * v_I, axis=1)
        h = r * np.sum(np.cross(n_T, r_hat) * v_I, axis=1)
        mu = e.mu
        last = stage == veh.n_stages
        G = state.guid
        fresh = G[:, 5] != stage  # a new stage starts its own solution
        left = G[:, 3] - (t - G[:, 2])  # the burn time left by the stored solution
        # the insertion law (the last stage): perigee of the target, rdot = 0, its angular momentum
        r_T = S.per_member(g.target_rp, n)
        a_tgt = 0.5 * (g.target_rp + g.target_ra)
        h_T = r_T * np.sqrt(mu * (2.0 / r_T - 1.0 / a_tgt))
        tau_i = m / flow
        Ai, Bi, Ti, fni, lim_i = guidance.insertion_steering(
            np.where(fresh, np.nan, left), r, rdot, h, v_n, tau_i, ve, a_T, mu, r_T, h_T
        )
        # the apogee law (a solid stage before the last): burn time and impulse left
        burn_end = g.burn_end[np.clip(stage - 1, 0, veh.n_stages - 1)]
        T_b = burn_end - (t - state.t_stage_start) if veh.staged else burn_end - t
        m_prop = np.zeros(n)
        for j, st in enumerate(veh.tank_stage or (1,) * veh.tank_m0.size):
            m_prop = m_prop + np.where(stage == st, state.m_tank[:, j], 0.0)
        dv_left = ve * np.log(m / (m - m_prop))
        tau_a = T_b / (1.0 - np.exp(-dv_left / ve))
        r_coast = S.per_member(g.coast_apogee, n)
        Aa, fna, lim_a = guidance.apogee_steering(
            np.where(fresh, np.nan, G[:, 0]), r, rdot, h, v_n, T_b, tau_a, ve, a_T, mu, r_coast
        )
        solve = fresh | np.where(last, left > g.freeze_time, T_b > g.apogee_freeze_time)
        new = np.stack(
            [
                np.where(last, Ai, Aa),
                np.where(last, Bi, 0.0),
                S.per_member(t, n),
                np.where(last, Ti, T_b),
                np.where(last, fni, fna),
                stage.astype(np.float64),
                guidance.gravity_term(r, h, a_T, mu),
            ],
            axis=1,
        )
        valid = np.all(np.isfinite(new), axis=1)  # outside the law's domain: the last solution held
        G = np.where((solve & valid & thrusting & run)[:, None], new, G)
        solved = G[:, 5] == stage  # a solution of this stage exists (else the open-loop command)
        f_r = G[:, 0] + G[:, 1] * (t - G[:, 2]) + G[:, 6]  # C of the last solution (held when frozen)
        q_cl, lim_s = guidance.steering_attitude(r_I, n_T, f_r, G[:, 4], env["R_NE"], env["R_EI"])
        q_cl = np.where(solved[:, None], q_cl, q_open)
        lim_s = (lim_s & solved) | (solve & ~valid)
        cut = run & thrusting & last & guidance.cutoff_due(r_I, v_I, mu, np.full(n, target_energy(sys)))
    state.guid = np.where(run[:, None], G, state.guid)
    state.cutoff = np.where(cut, 1, state.cutoff)
    q = np.where(thrusting[:, None], q_cl, np.where((stage >= g.closed_loop_stage)[:, None], state.q, q_open))
    limited = thrusting & solve & np.where(last, lim_i, lim_a) | (thrusting & lim_s)
    return q, limited


def _column(x):
    """A per-member (N,) limit as (N, 1), to broadcast over the two gimbal axes."""
    return x[:, None] if np.ndim(x) == 1 else x


def _component(x, j):
    return x if j is None else x[:, j]


def window_update(sys: System, members, state: State, out, t, run):
    """The analysis window (setup.AnalysisWindow) at the outputs of time t: opens when every
    start condition holds (the height above each member's ground, ``earth.h_pad``), closes for
    good at the first end condition (time, Mach or altitude above, q_dyn below its end gate).
    Returns the members whose step at t is accumulated (window
    open and airspeed at least the gate)."""
    w, h = sys.win, out["env"]["h"]
    opens = (
        (state.win == 0)
        & (t >= w.start_time)
        & (out["q_dyn"] >= w.start_q_dyn)
        & (out["mach"] >= w.start_mach)
        & (h - S.member_constant(members, "earth.h_pad", sys.earth.h_pad) >= w.start_height)
        & (out["V"] >= sys.num.gate_airspeed)
        & (state.held == 0)  # never while held on the pad (the wind over a fixed body)
    )
    win = np.where(run & opens, 1, state.win)
    ends = (t > w.end_time) | (out["mach"] > w.end_mach) | (h > w.end_altitude) | (out["q_dyn"] < w.end_q_dyn)
    win = np.where(run & (win == 1) & ends, 2, win)
    state.win = win
    acc = run & (win == 1) & (out["V"] >= sys.num.gate_airspeed)
    if sys.vehicle.staged:
        acc = acc & ~stage_settling(state, t, w.stage_settle)
    state.t_win_first = np.where(acc & np.isnan(state.t_win_first), t, state.t_win_first)
    state.t_win_last = np.where(acc, t, state.t_win_last)
    return acc


def stage_settling(state: State, t, settle):
    """The members (N,) bool within ``settle`` [s] after the separation that started their
    current stage (stage >= 2) or after its ignition (``t_stage_start``) at time t [s]: the
    transients of the events, left out of the window."""
    rows = np.arange(state.stage.shape[0])
    upper = state.stage >= 2
    t_sep = state.t_separation[rows, np.maximum(state.stage - 2, 0)]
    after_sep = upper & (t - t_sep < settle)
    after_ign = upper & (t >= state.t_stage_start) & (t - state.t_stage_start < settle)
    return after_sep | after_ign


def envelope_update(bins: S.Bins, state: State, vals, coords, acc) -> None:
    """The binned envelopes (system.Bins): for each axis of ENVELOPE_AXES, the signed max and min
    of the quantities ``vals`` (N, Q) in the bin of ``coords[a]`` (N,) [s, m, -] for the
    accumulated members ``acc``; steps outside an axis' range counted in ``env_out``."""
    offsets = [off for *_, off in bins.spec()]  # each axis' first bin, as the kernel's bin_spec
    for a, (lo, inv, n) in enumerate(bins.axes()):
        u = (coords[a] - lo) * inv
        ok = acc & (u >= 0.0) & (u <= n)  # the last bin is closed (system.Bins)
        state.env_out[:, a] += acc & ~ok
        rows = np.nonzero(ok)[0]
        b = offsets[a] + np.minimum(u[rows].astype(np.int64), n - 1)
        v = vals[rows]
        hi, lo_ = state.env_max[rows, b], state.env_min[rows, b]
        state.env_max[rows, b] = np.where(np.isnan(hi) | (v > hi), v, hi)
        state.env_min[rows, b] = np.where(np.isnan(lo_) | (v < lo_), v, lo_)


def _accumulate(sys: System, state: State, out, t, acc, run, dt):
    """The §6.2 peaks/RMS of QUANTITIES and the binned envelopes over the accumulated members
    ``acc`` and the declared integrals over the running ones, from the outputs at t. The RMS
    sums are weighted by the step that the sample at t starts, w = dt / Numerics.dt in base
    steps (issue 27 item 4: the sample holds over its step; RMS = sqrt(sumsq / w_acc), a left
    Riemann sum in time; w = 1 exactly on a uniform grid)."""
    vals = np.stack([_component(out[q.source], q.component) for q in S.QUANTITY_DECL], axis=1)
    envelope_update(sys.bins, state, vals, (np.broadcast_to(t, acc.shape), out["env"]["h"], out["mach"]), acc)
    x = np.abs(vals)
    better = (x > state.peak) & acc[:, None]
    fn = better[:, S.F_N_INDEX]  # the clock angle of the normal force at its peak
    state.clock_f_n = np.where(fn, np.arctan2(out["F_aero_B"][:, 1], out["F_aero_B"][:, 2]), state.clock_f_n)
    state.peak = np.where(better, x, state.peak)
    state.t_peak = np.where(better, t, state.t_peak)
    state.h_peak = np.where(better, out["env"]["h"][:, None], state.h_peak)
    state.mach_peak = np.where(better, out["mach"][:, None], state.mach_peak)
    w = dt / sys.num.dt
    state.sumsq = state.sumsq + np.where(acc[:, None], x * x * w, 0.0)
    state.count = state.count + acc
    state.w_acc = state.w_acc + np.where(acc, w, 0.0)
    if sys.vehicle.staged:  # issue 14: the same accumulators per stage (the current one)
        stage_accumulate(state, x, t, out["env"]["h"], out["mach"], acc, w)
    for v in S.STATE_VARS:
        if v.integral_of is not None:
            inc = dt * np.asarray(out[v.integral_of], dtype=np.float64)
            old = getattr(state, v.name)
            setattr(state, v.name, old + np.where(run.reshape((-1,) + (1,) * (old.ndim - 1)), inc, 0.0))


def running_loads_update(sys: System, members, state: State, out, t, acc, mp, dirs, staging_state) -> None:
    """The running loads (issue 28, reference.loads) at t from the step's first evaluation
    ``out`` (its accelerations dv, dw and aerodynamic loads), the mass properties mp held over the
    step and the thrust of the step's gimbal (thrust_state as in evaluate), for the accumulated
    members ``acc`` off the pad and the rail (elsewhere the pad or the rail carries a load the
    station model does not have): out["V_base"], out["M_base"] (the base station's section loads;
    NaN for the others) and the per-station accumulators (loads_accumulate)."""
    ld, veh = sys.loads, sys.vehicle
    sel = acc & (state.held == 0) & (state.on_rail == 0)
    if not np.any(sel):
        return
    n = state.q.shape[0]
    m, r_cm_B, _ = mp
    m_b, _, I_b = S.member_bodies(sys, members)
    if veh.staged:  # the bodies that left the vehicle weigh nothing (as mass_properties)
        off = state.attached[:, : m_b.shape[1]] == 0
        m_b, I_b = np.where(off, 0.0, m_b), np.where(off[:, :, None, None], 0.0, I_b)
    if m_b.shape[1] == 0:
        m_b, I_b = np.zeros((n, 1)), np.zeros((n, 1, 3, 3))
    mc = S.member_constant
    tanks = []
    for j, model in enumerate(veh.tank_model):
        geo = [np.broadcast_to(mc(members, f"tank{j}.{k}", getattr(veh, f"tank_{k}")[j]), (n,)) for k in
               ("radius", "length", "density", "roll")]  # fmt: skip
        cx = np.broadcast_to(veh.tank_center[j, 0], (n,))
        tanks.append((state.m_tank[:, j], cx, geo[1], geo[0], geo[2], geo[3], model))
    F_T_B, M_T_B, _, _ = thrust_state(sys, members, t, state.m_tank, state.gimbal, r_cm_B, dirs, staging_state,
                                      t + S.EVENT_TOL_S)  # fmt: skip
    stage = state.stage if veh.staged else np.ones(n, dtype=np.int64)
    x_T = np.zeros(n)
    for k, j in enumerate(ld.stage_thruster):
        if j >= 0:
            x_T = np.where(stage == k + 1, np.broadcast_to(mc(members, f"thr{j}.x", veh.thr_pos[j, 0]), (n,)), x_T)
    e = sys.earth
    q = state.q
    g_B = quaternion.rotate_i2b(q, gravity.gravity_accel(state.r_I, e.mu, e.j2, e.radius))
    a_B, w_B, dw_B = (quaternion.rotate_i2b(q, v) for v in (out["dv"], state.w_I, out["dw"]))
    F_sec, M_sec = loads.running_loads(
        ld, m_b, I_b, tanks, out["F_aero_B"], out["M_aero_B"], F_T_B, M_T_B, x_T, stage, r_cm_B, a_B, g_B, w_B, dw_B
    )
    out["V_base"] = np.where(sel[:, None], F_sec[:, 0, 1:3], np.nan)
    out["M_base"] = np.where(sel[:, None], M_sec[:, 0, 1:3], np.nan)
    F_sec[:, 0], M_sec[:, 0] = 0.0, 0.0  # the base is a free end: its load is 0 (the computed one: V_base, M_base)
    loads_accumulate(state, F_sec, M_sec, t, out["env"]["h"], out["mach"], sel)


def loads_accumulate(state: State, F_sec, M_sec, t, h, mach, sel) -> None:
    """The per-station accumulators (issue 28) of the members ``sel`` (N,) bool from the section
    loads F_sec, M_sec (N, S+1, 3) at time t [s], altitude h and Mach (N,): the peaks of the
    resultants |M| = sqrt(M_y^2 + M_z^2), |V| = sqrt(V_y^2 + V_z^2) (strict >, as the §6.2 peaks)
    with their time, altitude and Mach, and the signed min/max of N, V_y, V_z, M_y, M_z."""
    M_y, M_z, V_y, V_z = M_sec[..., 1], M_sec[..., 2], F_sec[..., 1], F_sec[..., 2]
    x = np.stack([np.sqrt(M_y * M_y + M_z * M_z), np.sqrt(V_y * V_y + V_z * V_z)], axis=-1)
    better = (x > state.lds_peak) & sel[:, None, None]
    state.lds_peak = np.where(better, x, state.lds_peak)
    state.lds_t = np.where(better, t, state.lds_t)
    state.lds_h = np.where(better, h[:, None, None], state.lds_h)
    state.lds_mach = np.where(better, mach[:, None, None], state.lds_mach)
    v = np.concatenate([F_sec, M_sec[..., 1:3]], axis=-1)  # N, V_y, V_z, M_y, M_z
    s = sel[:, None, None]
    hi, lo = state.lds_max, state.lds_min
    state.lds_max = np.where(s & (np.isnan(hi) | (v > hi)), v, hi)
    state.lds_min = np.where(s & (np.isnan(lo) | (v < lo)), v, lo)


def stage_accumulate(state: State, x, t, h, mach, acc, w) -> None:
    """The per-stage peaks/RMS (issue 14): |QUANTITIES| x (N, Q) at time t [s], altitude h (N,)
    [m] and Mach (N,) into the row ``stage - 1`` of the ``*_stage`` accumulators (N, S, Q) of the
    accumulated members ``acc`` (N,) bool; the same strict ``>`` as the whole-flight peaks, so
    the whole-flight peak is the max over the stages; the RMS sums weighted by the step w in
    base steps."""
    rows = np.arange(x.shape[0])
    s = state.stage - 1
    names = (
        "peak_stage",
        "t_peak_stage",
        "h_peak_stage",
        "mach_peak_stage",
        "sumsq_stage",
        "count_stage",
        "w_acc_stage",
    )
    for name in names:
        setattr(state, name, getattr(state, name).copy())  # the state at t_k keeps its own
    better = (x > state.peak_stage[rows, s]) & acc[:, None]
    for name, v in zip(names[:4], (x, t, h, mach)):
        arr = getattr(state, name)
        v = np.broadcast_to(np.reshape(v, (-1, 1)) if np.ndim(v) == 1 else v, x.shape)  # h, Mach (N,); t scalar
        arr[rows, s] = np.where(better, v, arr[rows, s])
    state.sumsq_stage[rows, s] += np.where(acc[:, None], x * x * w, 0.0)
    state.count_stage[rows, s] += acc
    state.w_acc_stage[rows, s] += np.where(acc, w, 0.0)


def history_sample(t, state: State, out) -> np.ndarray:
    """The flat HISTORY sample (N, C) from the state at t (r, v, q, w; gusts and gimbal of the
    step) and the first-stage outputs at t."""
    n = state.q.shape[0]
    records = {"state": state.as_dict(), "env": out["env"], "out": out, "time": {"t": np.full(n, t)}}
    cols = [_component(np.asarray(records[c.record][c.source], dtype=np.float64), c.component) for c in S.HISTORY]
    return np.stack(cols, axis=1)


def _stage_state(x0, k, h):
    """x0 + h k per component (h scalar or (N,) [s], broadcast over each component's trailing axes)."""
    return tuple(x + integrator._per_member(np.asarray(h), x) * d for x, d in zip(x0, k))


def _derivatives(o, v):
    return (v, o["dv"], o["dw"], o["dq"])


def step(sys: System, members, state: State, k: int, integrate: bool = True, tick=None, dt=None):
    """Advance every running member from t_k to t_k+1 (in place; the module docstring gives the
    order). Returns the first evaluation's outputs at t_k and the state at t_k (with the step's
    gusts and gimbal) for the history sample.

    integrate=False (the run's end): only the outputs at t_k (turbulence, guidance, accumulators).
    tick: the step's start in base steps (issue 27 item 4: t_k = tick Numerics.dt; None: k, the
    uniform grid); dt: the step's length [s] (None: Numerics.dt). The turbulence normals are
    those of the tick (rng counter), the controller samples at the ticks that are multiples of
    control_every.
    """
    tick = k if tick is None else tick
    t = tick * sys.num.dt
    dt = sys.num.dt if dt is None else dt
    run = state.status == RUNNING
    cs0, cs_half, cs_step = rotations(sys, t)
    # 1. environment and turbulence (gusts held over the step)
    env = environment(sys, members, t, state.r_I, state.v_I, state.q, cs0)
    if sys.wind.turbulence != "off":
        eta = rng.turbulence_normals(members.seed, tick)
        turb, gust, _ = turbulence.dryden_step(
            state.turb, eta, env["h"], np.abs(env["v_air_B"][:, 0]), members.k_sigma, dt, sys.wind.turbulence
        )
        state.turb = np.where(run[:, None], turb, state.turb)
        state.gust_B = np.where(run[:, None], gust, state.gust_B)
    # 2. guidance and control, sampled every control_every steps (the controller's period,
    # issue 27): the command held over the steps between samples (a zero-order hold)
    saturated = np.zeros(run.shape[0], dtype=bool)
    if tick % sys.num.control_every == 0:
        gimbal, saturated = guidance_command(sys, members, t, state, env)
        state.gimbal_cmd = np.where(run[:, None], gimbal, state.gimbal_cmd)
    act_hit = actuator_update(sys, members, state, dt, run)  # issue 28: the gimbal held over the step
    at_tk = State(**state.as_dict())
    staged = sys.vehicle.staged
    mp = mass_properties(sys, members, state.m_tank, state.attached if staged else None)
    held = (state.m_tank, state.gust_B, state.gimbal, mp)
    dirs = thrust_directions(sys, members, state.gimbal)  # held with the gimbal
    sst = (state.stage, state.t_stage_start, state.cutoff) if staged else None
    out1 = evaluate(
        sys, members, t, state.r_I, state.v_I, state.w_I, state.q, *held, env=env, dirs=dirs, staging_state=sst,
        t_piece=t + S.EVENT_TOL_S,
    )  # fmt: skip
    # 6. accumulators and flags from the first-stage evaluation at t_k
    acc = window_update(sys, members, state, out1, t, run)
    _accumulate(sys, state, out1, t, acc, run, dt)
    if sys.loads.on:  # issue 28: the running loads, once per step, from this evaluation (never in RK4)
        running_loads_update(sys, members, state, out1, t, acc, mp, dirs, sst)
    flight_accumulate(state, out1, t, run)  # issue 26: apogee and max Mach over the whole flight
    flags = np.stack([env["atm_flag"], env["wind_flag"], out1["aero_flag"], saturated, act_hit], axis=1)
    state.flags = state.flags + (flags & run[:, None])
    first = (flags != 0) & run[:, None] & np.isnan(state.t_flag)  # where each flag first acts
    state.t_flag = np.where(first, t, state.t_flag)
    state.h_flag = np.where(first, env["h"][:, None], state.h_flag)
    state.mach_flag = np.where(first, out1["mach"][:, None], state.mach_flag)
    if not integrate:
        return out1, at_tk
    # 3-4. RK4 on [r, v, w, q, m_tank] in segments split at the events (integrate_step)
    if sys.num.hold_down:  # released at t_k when the thrust already exceeds the weight there
        e = sys.earth
        g = gravity.gravity_accel(state.r_I, e.mu, e.j2, e.radius)
        now = run & (state.held == 1) & pad.released(out1["thrust"], out1["mass"], g)
        state.t_liftoff = np.where(now, t, state.t_liftoff)
        state.held = np.where(now, 0, state.held)
    state.burning = state.burning | (run & (out1["thrust"] > 0.0))
    state.member_steps = state.member_steps + run
    k1 = rail_derivatives(sys, state, out1, state.r_I, state.v_I, _derivatives(out1, state.v_I)) + (out1["mdot"],)
    integrate_step(sys, members, state, t, dt, k1, out1, dirs, cs0, run)
    return out1, at_tk


def _x_state(state: State):
    """The integrated state (r_I, v_I, w_I, q, m_tank) of the State, in that order."""
    return (state.r_I, state.v_I, state.w_I, state.q, state.m_tank)


def _put_x(state: State, x, sel) -> None:
    """Write the integrated state x (as _x_state) of the members ``sel`` (N,) bool into state."""
    for name, value in zip(("r_I", "v_I", "w_I", "q", "m_tank"), x):
        setattr(state, name, np.where(sel[:, None], value, getattr(state, name)))


def segment_rotations(sys: System, tau, dt, cs0):
    """cos, sin of the Earth rotation angle at s0 + tau/2 and s0 + tau (each a pair of (N,)) from
    cs0 = (cos, sin) at the segment start s0: by angle addition with the System's cos/sin of
    omega_e dt/2 and omega_e dt where the segment is the whole step (tau == dt), else with
    cos/sin of omega_e tau/2 and omega_e tau. tau: (N,) [s]."""
    e = sys.earth
    whole = tau == dt
    a = e.omega_e * tau
    ch, sh = np.where(whole, e.cos_half, np.cos(a / 2)), np.where(whole, e.sin_half, np.sin(a / 2))
    cf, sf = np.where(whole, e.cos_step, np.cos(a)), np.where(whole, e.sin_step, np.sin(a))
    return frames.rotation_advance(cs0[0], cs0[1], ch, sh), frames.rotation_advance(cs0[0], cs0[1], cf, sf)


def stage_derivatives(sys: System, members, state: State, tt, x, cs, dirs, t_piece):
    """The derivatives (dr, dv, dw, dq, dm) of the integrated state x = (r_I, v_I, w_I, q, m_tank)
    at time tt (N,) [s] of an RK4 stage (cs: cos, sin of the Earth rotation angle there): the
    mass properties from the stage's own tank masses (a trial stage past a tank's emptying reads
    0 there, never a negative mass), the tanks' emptiness, gusts, gimbal, stage and attachments
    held at the segment's start (state); the thrust curves' pieces from t_piece (N,) [s]."""
    full = sys.num.attitude_scheme == "rk4"
    staged = sys.vehicle.staged
    r, v, w, q, m = x
    q_s = q if full else state.q
    mp = mass_properties(sys, members, np.maximum(m, 0.0), state.attached if staged else None)
    env = environment(sys, members, tt, r, v, quaternion.quat_normalize(q_s) if full else q_s, cs)
    sst = (state.stage, state.t_stage_start, state.cutoff) if staged else None
    o = evaluate(
        sys, members, tt, r, v, w, q_s, state.m_tank, state.gust_B, state.gimbal, mp, env=env, dirs=dirs,
        staging_state=sst, t_piece=t_piece,
    )  # fmt: skip
    return rail_derivatives(sys, state, o, r, v, _derivatives(o, v)) + (o["mdot"],)


def propagate(sys: System, members, state: State, s0, tau, k1, cs0, dirs):
    """One RK4 segment (4.5-4.9) of length tau (N,) [s] from the state at s0 (N,) [s] (``state``;
    k1 its derivatives, cs0 the Earth rotation there): the stages at s0 + tau/2 and s0 + tau, the
    combination, the attitude (normalised, or the thesis's schemes from w and k1's dw), then the
    constraints: the members held on the pad follow the Earth, those on the launch rail are put
    on it (rail_project). Returns (x, (s_rail, sd_rail) or None, cs_end): x = (r, v, w, q, m) at
    s0 + tau, the rail travel and speed there, cos/sin of the Earth rotation angle there."""
    x0 = _x_state(state)
    cs_half, cs_end = segment_rotations(sys, tau, sys.num.dt, cs0)
    mid, piece = s0 + tau / 2, s0 + S.EVENT_TOL_S  # the segment's thrust pieces: just after s0
    k2 = stage_derivatives(sys, members, state, mid, _stage_state(x0, k1, tau / 2), cs_half, dirs, piece)
    k3 = stage_derivatives(sys, members, state, mid, _stage_state(x0, k2, tau / 2), cs_half, dirs, piece)
    k4 = stage_derivatives(sys, members, state, s0 + tau, _stage_state(x0, k3, tau), cs_end, dirs, piece)
    r, v, w, q, m = (integrator.rk4_combine(x, a, b, c, d, tau) for x, a, b, c, d in zip(x0, k1, k2, k3, k4))
    if sys.num.attitude_scheme == "rk4":
        q = quaternion.quat_normalize(q)
    elif sys.num.attitude_scheme == "improved":  # the thesis's schemes from w and dw at s0
        q = attitude.attitude_improved(state.q, state.w_I, k1[2], tau)
    else:
        q = attitude.attitude_previous(state.q, state.w_I, tau)
    e = sys.earth
    rail_sd = None
    if sys.num.hold_down or sys.num.rail:
        fixed = pad.earth_fixed_step(state.r_I, state.v_I, state.w_I, state.q, e.omega_e, tau)
        if sys.num.hold_down:  # the pad: held members follow the Earth
            keep = state.held == 1
            r, v, w, q = (np.where(keep[:, None], f, y) for f, y in zip(fixed, (r, v, w, q)))
        if sys.num.rail:  # issue 26: the members on the launch rail stay on it (reference.rail)
            on = ((state.on_rail == 1) & (state.held == 0))[:, None]
            R_IE = _r_theta_at(sys, s0 + tau, r.shape[0], cs_end)
            r_p, v_p, s1, sd1 = rail.rail_project(r, v, state.pad_E, state.rail_E, R_IE, e.omega_e)
            r, v, w, q = (
                np.where(on, r_p, r),
                np.where(on, v_p, v),
                np.where(on, fixed[2], w),
                np.where(on, fixed[3], q),
            )
            rail_sd = (s1, sd1)
    return (r, v, w, q, m), rail_sd, cs_end


def _total_mass(sys: System, members, state: State, m_tank):
    """(N,) [kg]: the vehicle's mass with the tank masses m_tank (N, T) and the bodies attached."""
    m_b = S.member_bodies(sys, members)[0]
    if sys.vehicle.staged:
        m_b = np.where(state.attached[:, : m_b.shape[1]] == 1, m_b, 0.0)
    return np.sum(m_b, axis=1) + np.sum(m_tank, axis=1)


def q_dyn_at(sys: System, members, state: State, s, r, v, q, cs):
    """(N,) [Pa]: the dynamic pressure at time s (N,) [s] of the state r, v (N, 3), q (N, 4)
    (cs: the Earth rotation there), with the step's gusts; for the q_dyn thresholds of events."""
    full = sys.num.attitude_scheme == "rk4"
    env = environment(sys, members, s, r, v, quaternion.quat_normalize(q) if full else q, cs)
    return aero.mach_qdyn(np.linalg.norm(env["v_air_B"] - state.gust_B, axis=1), env["rho"], env["a"])[1]


def has_q_dyn_event(sys: System) -> bool:
    """Host-only. Whether a separation or jettison of the vehicle has a q_dyn threshold."""
    from taichi_launch.reference.staging import QDYN_EVENT

    veh = sys.vehicle
    return veh.staged and (QDYN_EVENT in tuple(veh.sep_kind) or QDYN_EVENT in tuple(veh.jet_kind))


def events_due(sys: System, members, state: State, s, x, rail_sd, cs, dirs, s0):
    """(N,) bool: a state event happened between the segment's start (the discrete ``state``) and
    the trial state x (as propagate) at s (N,) [s] of the segment from s0 (N,) [s] (cs: the Earth
    rotation there; rail_sd: the rail travel and speed there): a tank with propellant at the
    start is dry (m <= 0); a held member's thrust exceeds its weight; the rail travel reached the
    rail length; the height above the ground reached the tower (once) or fell below 0 after
    lift-off; the current stage's armed
    altitude or q_dyn separation, or an attached body's altitude or q_dyn jettison, is due; the
    guided last stage (cutoff_armed) reached the target orbit's energy (target_energy). Time
    events are known times (next_breakpoint), not located."""
    from taichi_launch.reference.staging import ALTITUDE_EVENT, QDYN_EVENT

    r, v, w, q, m = x
    e, veh, mc = sys.earth, sys.vehicle, S.member_constant
    due = np.any((state.m_tank > 0.0) & (m <= 0.0), axis=1)
    if sys.num.hold_down:
        held = state.held == 1
        if np.any(held):
            sst = (state.stage, state.t_stage_start, state.cutoff) if veh.staged else None
            piece = s0 + S.EVENT_TOL_S
            T = thrust_state(sys, members, s, state.m_tank, state.gimbal, np.zeros_like(r), dirs, sst, piece)[2]
            g = gravity.gravity_accel(r, e.mu, e.j2, e.radius)
            due |= held & pad.released(T, _total_mass(sys, members, state, np.maximum(m, 0.0)), g)
    if rail_sd is not None:
        on = (state.on_rail == 1) & (state.held == 0)
        due |= on & (rail_sd[0] >= mc(members, "earth.rail_length", e.rail_length))
    h = end_altitude(sys, s, r, cs) - mc(members, "earth.h_pad", e.h_pad)
    due |= np.isnan(state.t_tower) & (h >= max(e.tower_height, LIFTOFF_MARGIN_M))
    due |= (h < 0.0) & ((state.lifted == 1) | (h < -LIFTOFF_MARGIN_M))
    if sys.gnc.closed_loop_stage > 0 and veh.staged:  # the guidance's cut-off, located (issue 27)
        armed = cutoff_armed(sys, state)
        if np.any(armed):
            e_T = np.full(r.shape[0], target_energy(sys))
            due |= armed & ~guidance.cutoff_due(state.r_I, state.v_I, e.mu, e_T) & guidance.cutoff_due(r, v, e.mu, e_T)
    if veh.staged:
        kinds = [(k, veh.sep_kind[k - 1]) for k in range(1, veh.n_stages)]
        located = [kd for kd in kinds if kd[1] in (ALTITUDE_EVENT, QDYN_EVENT)]
        jets = [j for j, kind in enumerate(veh.jet_kind) if kind in (ALTITUDE_EVENT, QDYN_EVENT)]
        if located or jets:
            h_abs = end_altitude(sys, s, r, cs)
            q_dyn = q_dyn_at(sys, members, state, s, r, v, q, cs) if has_q_dyn_event(sys) else np.zeros_like(h_abs)
            for k, kind in located:
                armed = ~np.isnan(state.t_burnout[:, k - 1])
                value = mc(members, staging.separation_constant(k, kind), veh.sep_value[k - 1])
                due |= (state.stage == k) & staging.event_due(kind, value, s, h_abs, q_dyn, state.q_dyn_max, armed)
            for j in jets:
                value = mc(members, staging.jettison_constant(j, veh.jet_kind[j]), veh.jet_value[j])
                ok = state.attached[:, veh.jet_body[j]] == 1
                due |= ok & staging.event_due(veh.jet_kind[j], value, s, h_abs, q_dyn, state.q_dyn_max, ok)
    return due


def target_energy(sys: System) -> float:
    """The specific orbital energy of the target orbit, -mu / (r_p + r_a) [J/kg] (issue 27)."""
    return -sys.earth.mu / (sys.gnc.target_rp + sys.gnc.target_ra)


def cutoff_armed(sys: System, state: State):
    """(N,) bool: the members whose guided last stage burns and is not cut off yet, i.e. whose
    cut-off (the target energy reached) is a state event of the segment (issue 27)."""
    g, veh = sys.gnc, sys.vehicle
    last = (state.stage == veh.n_stages) & (state.stage >= g.closed_loop_stage)
    return last & (state.burning == 1) & (state.cutoff == 0) & (state.held == 0)


def next_breakpoint(sys: System, members, state: State, s0):
    """(N,) [s]: the first known time after s0 (N,) [s] (by more than EVENT_TOL_S) where the
    derivatives jump, +inf where none is: a node of a burning thruster's thrust curve (its stage's
    burn clock; table.next_point), the current stage's ignition, its time separation, an attached
    body's time jettison."""
    from taichi_launch.reference.staging import TIME_EVENT

    veh, mc = sys.vehicle, S.member_constant
    tol = S.EVENT_TOL_S
    nxt = np.full(s0.shape, np.inf)
    if veh.thrust_on:
        for j, tank in enumerate(veh.thr_tank):
            k = veh.thr_n[j]
            live = state.m_tank[:, tank] > 0.0
            t0 = np.zeros_like(s0)
            if veh.staged:
                t0 = state.t_stage_start
                live = live & (state.stage == veh.thr_stage[j])
            with np.errstate(invalid="ignore"):
                node = t0 + table.next_point(veh.thr_t[j, :k], k, s0 - t0 + tol)
            nxt = np.where(live & (node < nxt), node, nxt)
    if veh.staged:
        ign = state.t_stage_start
        nxt = np.where((ign > s0 + tol) & (ign < nxt), ign, nxt)
        for k in range(1, veh.n_stages):
            if veh.sep_kind[k - 1] == TIME_EVENT:
                v = np.broadcast_to(
                    mc(members, staging.separation_constant(k, TIME_EVENT), veh.sep_value[k - 1]), s0.shape
                )
                nxt = np.where((state.stage == k) & (v > s0 + tol) & (v < nxt), v, nxt)
        for j, b in enumerate(veh.jet_body):
            if veh.jet_kind[j] == TIME_EVENT:
                v = np.broadcast_to(mc(members, staging.jettison_constant(j, TIME_EVENT), veh.jet_value[j]), s0.shape)
                nxt = np.where((state.attached[:, b] == 1) & (v > s0 + tol) & (v < nxt), v, nxt)
    return nxt


def _pick(mask, a, b) -> tuple[np.ndarray, ...]:
    """Per member, the components of the tuple a where mask (N,) bool holds, else those of b
    (tuples of (N, ...) arrays of matching shapes)."""
    return tuple(np.where(np.reshape(mask, (-1,) + (1,) * (np.ndim(x) - 1)), x, y) for x, y in zip(a, b))


def segment_length(nxt, s0, t_stop):
    """(N,) [s]: the length of the segment from s0 (N,) to the next breakpoint nxt (N,) or the
    step's end t_stop [s], whichever comes first; a breakpoint within EVENT_TOL_S after t_stop
    ends the step itself (a curve's node at the step's end, off the grid by rounding, is met)."""
    return np.where(nxt <= t_stop + S.EVENT_TOL_S, nxt, t_stop) - s0


def integrate_step(sys: System, members, state: State, t, dt, k1, out1, dirs, cs0, run) -> None:
    """Steps 3-4 of design.md for the running members ``run`` (N,) bool, from t to t + dt [s] (in
    place): RK4 segments from one event to the next (issue 27). Each member's segment runs from
    its start s0 to the next known time (next_breakpoint) or the step's end; when a state event
    is due at its end (events_due), the segment's length is bisected down to EVENT_TOL_S and the
    segment ends at the bracket's upper end (where the event is due); at each segment's end
    segment_end applies the events. k1: the derivatives (dr, dv, dw, dq, dm) at t (the step's
    first evaluation ``out1``); cs0: cos, sin of the Earth rotation angle at t. A non-finite
    trial diverges (the state kept at the segment's start)."""
    n = run.shape[0]
    tol = S.EVENT_TOL_S
    t_end = t + dt
    s0 = np.full(n, float(t))
    cs: tuple[np.ndarray, ...] = (np.full(n, cs0[0]), np.full(n, cs0[1]))
    active = run.copy()
    have_k1 = np.ones(n, dtype=bool)
    bisect = np.zeros(n, dtype=bool)
    lo, hi = np.zeros(n), np.zeros(n)
    x_hi: tuple[np.ndarray, ...] = _x_state(state)
    sd_hi: tuple[np.ndarray, ...] | None = None
    cs_hi = cs
    H = segment_length(next_breakpoint(sys, members, state, s0), s0, t_end)
    for _ in range(S.MAX_SEGMENTS):
        if not np.any(active):
            break
        need = active & ~have_k1
        if np.any(need):  # a later segment: its own first stage at s0
            k_new = stage_derivatives(sys, members, state, s0, _x_state(state), cs, dirs, s0 + tol)
            k1 = _pick(need, k_new, k1)
            have_k1 = have_k1 | need
        tau = np.where(bisect, 0.5 * (lo + hi), np.where(active, H, tol))  # tol: a harmless trial for the done
        x, rail_sd, cs_end = propagate(sys, members, state, s0, tau, k1, cs, dirs)
        finite = np.all(np.concatenate([np.isfinite(a) for a in x], axis=1), axis=1)
        bad = active & ~finite
        state.status = np.where(bad, DIVERGED, state.status)
        state.t_end = np.where(bad, s0 + tau, state.t_end)  # the end of the segment that diverged
        active = active & finite
        due = active & events_due(sys, members, state, s0 + tau, x, rail_sd, cs_end, dirs, s0)
        start = active & ~bisect & due  # an event in the segment: bisect it
        into_hi = (active & bisect & due) | start
        lo = np.where(start, 0.0, np.where(active & bisect & ~due, tau, lo))
        hi = np.where(into_hi, tau, hi)
        x_hi = _pick(into_hi, x, x_hi)
        if rail_sd is not None:
            sd_hi = _pick(into_hi, rail_sd, sd_hi if sd_hi is not None else rail_sd)
        cs_hi = _pick(into_hi, cs_end, cs_hi)
        bisect = bisect | start
        plain = active & ~bisect & ~due  # the segment ends at its known time, no event in it
        located = active & bisect & (hi - lo <= tol)
        commit = plain | located
        if not np.any(commit):
            continue
        x_c = _pick(plain, x, x_hi)
        sd_c = None if rail_sd is None or sd_hi is None else _pick(plain, rail_sd, sd_hi)
        cs = _pick(commit, _pick(plain, cs_end, cs_hi), cs)
        s0 = np.where(plain, s0 + tau, np.where(located, s0 + hi, s0))
        segment_end(sys, members, state, s0, x_c, sd_c, cs, commit, out1, dirs, t_end)
        bisect = bisect & ~commit
        have_k1 = have_k1 & ~commit
        active = active & (state.status == RUNNING) & ~(commit & (s0 >= t_end - tol))
        H = np.where(commit, segment_length(next_breakpoint(sys, members, state, s0), s0, t_end), H)
    if np.any(active):  # MAX_SEGMENTS exceeded
        state.t_end = np.where(active, s0 + tau, state.t_end)
        state.status = np.where(active, DIVERGED, state.status)


def segment_end(sys: System, members, state: State, s, x, rail_sd, cs, sel, out1, dirs, t_step_end) -> None:
    """The events at the end s (N,) [s] of a segment of the members ``sel`` (N,) bool, with their
    integrated state x there (as propagate; cs: the Earth rotation there; rail_sd: the rail
    travel and speed): the state written; a tank at or below 0 (the located emptying) set to 0;
    the guidance's cut-off (state ``cutoff``) where the armed last stage reached the target energy;
    release from the pad (thrust > weight); the rail exit (its time and speed); the time ``t_end``;
    lift-off, tower clearance (time and drift) and ground contact (status impact, its time and
    position); then for a staged vehicle staging_events (burnouts, separations, ignitions,
    jettisons; a tracked stage released at s flies on to the step's end t_step_end [s]), else the
    burnout (stop_at_burnout)."""
    e, veh, mc = sys.earth, sys.vehicle, S.member_constant
    r, v, w, q, m = x
    _put_x(state, (r, v, w, q, np.where(m <= 0.0, 0.0, m)), sel)
    if sys.gnc.closed_loop_stage > 0 and veh.staged:  # the located cut-off: no thrust after s
        reached = guidance.cutoff_due(state.r_I, state.v_I, e.mu, np.full(sel.shape[0], target_energy(sys)))
        state.cutoff = np.where(sel & cutoff_armed(sys, state) & reached, 1, state.cutoff)
    sst = (state.stage, state.t_stage_start, state.cutoff) if veh.staged else None
    T = np.zeros(sel.shape[0])
    if veh.thrust_on:
        T = thrust_state(sys, members, s, state.m_tank, state.gimbal, np.zeros_like(r), dirs, sst, s - S.EVENT_TOL_S)[2]
    if sys.num.hold_down:
        g = gravity.gravity_accel(state.r_I, e.mu, e.j2, e.radius)
        rel = sel & (state.held == 1) & pad.released(T, _total_mass(sys, members, state, state.m_tank), g)
        state.t_liftoff = np.where(rel, s, state.t_liftoff)
        state.held = np.where(rel, 0, state.held)
    if rail_sd is not None:
        on = sel & (state.on_rail == 1)
        state.s_rail = np.where(on, rail_sd[0], state.s_rail)
        state.sd_rail = np.where(on, rail_sd[1], state.sd_rail)
        leave = on & (rail_sd[0] >= mc(members, "earth.rail_length", e.rail_length))
        state.t_rail_exit = np.where(leave, s, state.t_rail_exit)
        state.v_rail_exit = np.where(leave, rail_sd[1], state.v_rail_exit)
        state.on_rail = np.where(leave, 0, state.on_rail)
    state.burning = state.burning | (sel & (T > 0.0))
    state.t_end = np.where(sel, s, state.t_end)
    h_pad = mc(members, "earth.h_pad", e.h_pad)  # per member (issue 15)
    h = end_altitude(sys, s, state.r_I, cs) - h_pad
    state.lifted = state.lifted | (sel & (h > LIFTOFF_MARGIN_M))
    clear = sel & np.isnan(state.t_tower) & (h >= max(e.tower_height, LIFTOFF_MARGIN_M))
    if np.any(clear):
        r_E = np.einsum("nij,nj->ni", _r_theta_at(sys, s, h.shape[0], cs), state.r_I)
        state.t_tower = np.where(clear, s, state.t_tower)
        state.tower_drift = np.where(clear, pad.horizontal_drift(r_E, state.pad_E, state.up_E), state.tower_drift)
    impact = sel & (h < 0.0) & ((state.lifted == 1) | (h < -LIFTOFF_MARGIN_M))
    state.t_ground = np.where(impact, s, state.t_ground)
    state.r_ground = np.where(impact[:, None], state.r_I, state.r_ground)
    status = np.where(impact, IMPACT, state.status)
    if veh.staged:  # issue 14: burnouts, separations, ignitions, jettisons
        q_now = q_dyn_at(sys, members, state, s, r, v, q, cs) if has_q_dyn_event(sys) else out1["q_dyn"]
        status = staging_events(
            sys, members, state, out1, s, h + h_pad, sel & ~impact, status, dirs, t_step_end, q_now
        )  # fmt: skip
    elif sys.num.stop_at_burnout and veh.thrust_on:  # the thrust just after s (a curve's end is a node)
        T_after = thrust_state(sys, members, s + S.EVENT_TOL_S, state.m_tank, state.gimbal, np.zeros_like(r), dirs)[2]
        status = np.where(sel & ~impact & (state.burning == 1) & (T_after <= 0.0), BURNOUT, status)
    state.status = status


def flight_accumulate(state: State, out, t, run) -> None:
    """Issue 26: the apogee (max altitude ``h_apogee`` [m] of the outputs' environment at t
    [s], its time and ECI position, the state's r_I at t), the max Mach number and the max
    axial load factor (and its time) of the running members ``run`` (N,) bool, every running
    step (not the analysis window)."""
    h = out["env"]["h"]
    up = run & ~(h <= state.h_apogee)  # NaN (nothing yet) compares False: the first step counts
    state.h_apogee = np.where(up, h, state.h_apogee)
    state.t_apogee = np.where(up, t, state.t_apogee)
    state.r_apogee = np.where(up[:, None], state.r_I, state.r_apogee)
    faster = run & ~(out["mach"] <= state.max_mach)
    state.max_mach = np.where(faster, out["mach"], state.max_mach)
    n_x = out["n_B"][:, 0]
    harder = run & ~(n_x <= state.max_n_x)
    state.max_n_x = np.where(harder, n_x, state.max_n_x)
    state.t_max_n_x = np.where(harder, t, state.t_max_n_x)


def rail_derivatives(sys: System, state: State, o, r_I, v_I, k):
    """Issue 26: the RK4 stage derivatives k = (dr, dv, dw, dq) with, for the members on the
    launch rail (state ``on_rail``), dv the rail-constrained acceleration
    (rail.rail_acceleration of the stage's dv at its r_I, v_I (N, 3), the rail direction in ECI
    at the stage's time from its environment `o["env"]["R_EI"]`) and dw = 0; unchanged without a
    rail (Numerics.rail)."""
    if not sys.num.rail:
        return k
    on = (state.on_rail == 1)[:, None]
    u_I = np.einsum("nij,nj->ni", o["env"]["R_EI"], state.rail_E)
    a = rail.rail_acceleration(o["dv"], r_I, v_I, u_I, sys.earth.omega_e)
    return (k[0], np.where(on, a, k[1]), np.where(on, 0.0, k[2]), k[3])


def staging_events(
    sys: System, members, state: State, out1, t_next, h_next, live, status, dirs=None, t_step_end=None, q_now=None
):
    """Step 7 for a staged vehicle (reference.staging), for the members ``live`` (N,) bool (a
    segment's end, no ground contact), with the state at t_next [s] (N,) (masses updated) and
    altitude h_next (N,) [m]: the phase and the max q_dyn from the step's first evaluation
    ``out1``; the current stage's burnout (its thrust at t_next 0 after burning); its
    separation (sys.vehicle.sep_kind; bodies detached, tanks emptied, the burn clock of the
    next stage started after its coast delay); the ignition time once the clock has started;
    the jettisons (dirs: the step's thrust_directions). Returns the status with BURNOUT where
    the LAST stage burnt out (stop_at_burnout). An event at t_next takes effect from t_next (issue
    27; a tracked stage released there flies on to the step's end t_step_end [s]). The burnout
    reads the thrust just after t_next (t_next + EVENT_TOL_S: a curve's end is a node); the q_dyn
    thresholds the dynamic pressure q_now (N,) [Pa] at t_next (None: out1's)."""
    q_now = out1["q_dyn"] if q_now is None else q_now
    veh = sys.vehicle
    n = live.shape[0]
    mc = S.member_constant  # delays and separation thresholds per member where dispersed (issue 14)
    for name in ("t_burnout", "t_separation", "t_ignition", "t_jettison", "attached", "m_tank", *DEBRIS_VARS):
        setattr(state, name, getattr(state, name).copy())  # the state at t_k (history) keeps its own
    state.phase = np.where(live, (out1["thrust"] > 0.0).astype(np.int64), state.phase)
    state.q_dyn_max = np.where(live, np.maximum(state.q_dyn_max, out1["q_dyn"]), state.q_dyn_max)
    cur = state.stage.copy()  # the stage that flew the step
    T_next = np.zeros(n)
    if veh.thrust_on:
        sst = (cur, state.t_stage_start, state.cutoff)
        t_after = t_next + S.EVENT_TOL_S  # the thrust just after the event (a curve's end is a node)
        T_next = thrust_state(sys, members, t_after, state.m_tank, state.gimbal, np.zeros((n, 3)), dirs, sst)[2]
    out = live & staging.burnt_out(state.burning, T_next)
    for k in range(1, veh.n_stages + 1):
        first = out & (cur == k) & np.isnan(state.t_burnout[:, k - 1])
        state.t_burnout[:, k - 1] = np.where(first, t_next, state.t_burnout[:, k - 1])
    for k in range(1, veh.n_stages):  # the separation of stage k
        armed = ~np.isnan(state.t_burnout[:, k - 1])
        name = staging.separation_constant(k, veh.sep_kind[k - 1])
        sep_value = mc(members, name, veh.sep_value[k - 1])  # per member where dispersed
        due = staging.event_due(veh.sep_kind[k - 1], sep_value, t_next, h_next, q_now, state.q_dyn_max, armed)
        due = live & (cur == k) & due
        state.t_separation[:, k - 1] = np.where(due, t_next, state.t_separation[:, k - 1])
        state.stage = np.where(due, k + 1, state.stage)
        state.burning = np.where(due, 0, state.burning)
        delay = mc(members, f"stage{k + 1}.delay", veh.stage_delay[k])
        state.t_stage_start = np.where(due, t_next + delay, state.t_stage_start)
        if k in veh.track_stage:  # the stage flies on as a point mass (reference.debris)
            d = veh.track_stage.index(k)
            debris_release(sys, members, state, d, k, due, h_next)
            on = due & (t_step_end > t_next) if t_step_end is not None else np.zeros_like(due)
            if np.any(on):  # released inside the step: on to its end
                debris_advance(sys, members, state, d, t_next, np.where(on, t_step_end - t_next, 1.0), on)
        for j, st in enumerate(veh.tank_stage):
            if st == k:
                state.m_tank[:, j] = np.where(due, 0.0, state.m_tank[:, j])
        for b, st in enumerate(veh.body_stage):
            if st == k:
                state.attached[:, b] = np.where(due, 0, state.attached[:, b])
    _, lit = staging.burn_clock(t_next, state.t_stage_start)
    for k in range(2, veh.n_stages + 1):  # the ignition, once the stage's clock has started
        ign = live & (state.stage == k) & lit & np.isnan(state.t_ignition[:, k - 1])
        state.t_ignition[:, k - 1] = np.where(ign, state.t_stage_start, state.t_ignition[:, k - 1])
    for j, b in enumerate(veh.jet_body):  # jettisons (a fairing)
        name = staging.jettison_constant(j, veh.jet_kind[j])
        value = mc(members, name, veh.jet_value[j])  # per member where dispersed
        due = staging.event_due(veh.jet_kind[j], value, t_next, h_next, q_now, state.q_dyn_max, np.ones(n, dtype=bool))
        due = live & (state.attached[:, b] == 1) & due
        state.attached[:, b] = np.where(due, 0, state.attached[:, b])
        state.t_jettison[:, j] = np.where(due, t_next, state.t_jettison[:, j])
    if sys.num.stop_at_burnout and veh.thrust_on:
        status = np.where(out & (cur == veh.n_stages), BURNOUT, status)
    return status


#: The state variables of the tracked separated stages (issue 14).
DEBRIS_VARS = ("deb_r", "deb_v", "deb_m", "deb_h", "deb_flying", "t_impact", "r_impact")


def debris_release(sys: System, members, state: State, d: int, k: int, due, h_next) -> None:
    """The separation of tracked stage k (its index d in Vehicle.track_stage) for the members
    ``due`` (N,) bool, before its bodies and tanks leave: the point mass starts at the vehicle's
    position and velocity at t_next, with the mass of the stage's bodies still attached and its
    tanks' propellant [kg] (summed in declaration order) and its height h_next (N,) [m] above
    the member's ground."""
    veh = sys.vehicle
    m_b = S.member_bodies(sys, members)[0]
    m = np.zeros(due.shape[0])
    for b, st in enumerate(veh.body_stage):
        if st == k:
            m = m + m_b[:, b] * state.attached[:, b]
    for j, st in enumerate(veh.tank_stage):
        if st == k:
            m = m + state.m_tank[:, j]
    h_pad = S.member_constant(members, "earth.h_pad", sys.earth.h_pad)
    state.deb_r[:, d] = np.where(due[:, None], state.r_I, state.deb_r[:, d])
    state.deb_v[:, d] = np.where(due[:, None], state.v_I, state.deb_v[:, d])
    state.deb_m[:, d] = np.where(due, m, state.deb_m[:, d])
    state.deb_h[:, d] = np.where(due, h_next - h_pad, state.deb_h[:, d])
    state.deb_flying[:, d] = np.where(due, 1, state.deb_flying[:, d])


def debris_accel(sys: System, r_I, v_I, m, cda):
    """The acceleration (N, 3) [m/s^2] of tracked stages at r_I, v_I (N, 3) (reference.debris),
    the density from the atmosphere table at their altitude (the altitude model's altitude of
    r_I itself: it does not change under the Earth's rotation about z)."""
    e = sys.earth
    h = frames.altitude_ned(r_I, e.altitude_model, e.radius)[0]
    rho = atmosphere.lookup(sys.atm.rho, sys.atm.a, h, sys.atm.dh, sys.atm.interpolate, *sys.atm.segments())[0]
    return debris.acceleration(r_I, v_I, rho, m, cda, e.mu, e.j2, e.radius, e.omega_e)


def debris_step(sys: System, members, state: State, t, dt) -> None:
    """Advance the flying tracked stages from t_k = t to t_k+1 = t + dt [s] (debris_advance over
    the whole step, whatever the vehicle's status)."""
    for name in DEBRIS_VARS:
        setattr(state, name, getattr(state, name).copy())
    n = state.deb_flying.shape[0]
    for d in range(len(sys.vehicle.track_stage)):
        fly = state.deb_flying[:, d] == 1
        if np.any(fly):
            debris_advance(sys, members, state, d, np.full(n, t), np.full(n, dt), fly)


def debris_advance(sys: System, members, state: State, d: int, t0, h, fly) -> None:
    """Advance tracked stage d of the members ``fly`` (N,) bool by one RK4 step of h (N,) [s]
    from t0 (N,) [s] (in place); a step ending below the member's ground is the impact, its time
    and position interpolated linearly in the height over the step (debris.impact_fraction)."""
    e = sys.earth
    h_pad = S.member_constant(members, "earth.h_pad", e.h_pad)
    k_stage = sys.vehicle.track_stage[d]  # C_D A per member where dispersed
    m, cda = state.deb_m[:, d], S.member_constant(members, f"stage{k_stage}.drag_area", sys.vehicle.track_cda[d])
    r0, v0 = state.deb_r[:, d], state.deb_v[:, d]
    hc = h[:, None]
    a1 = debris_accel(sys, r0, v0, m, cda)
    r2, v2 = r0 + hc / 2 * v0, v0 + hc / 2 * a1
    a2 = debris_accel(sys, r2, v2, m, cda)
    r3, v3 = r0 + hc / 2 * v2, v0 + hc / 2 * a2
    a3 = debris_accel(sys, r3, v3, m, cda)
    r4, v4 = r0 + hc * v3, v0 + hc * a3
    a4 = debris_accel(sys, r4, v4, m, cda)
    r1 = integrator.rk4_combine(r0, v0, v2, v3, v4, h)
    v1 = integrator.rk4_combine(v0, a1, a2, a3, a4, h)
    h1 = frames.altitude_ned(r1, e.altitude_model, e.radius)[0] - h_pad
    hit = fly & (h1 < 0.0)
    f = debris.impact_fraction(state.deb_h[:, d], h1)
    state.t_impact[:, d] = np.where(hit, t0 + f * h, state.t_impact[:, d])
    state.r_impact[:, d] = np.where(hit[:, None], r0 + f[:, None] * (r1 - r0), state.r_impact[:, d])
    state.deb_r[:, d] = np.where(fly[:, None], r1, r0)
    state.deb_v[:, d] = np.where(fly[:, None], v1, v0)
    state.deb_h[:, d] = np.where(fly, h1, state.deb_h[:, d])
    state.deb_flying[:, d] = np.where(hit, 0, state.deb_flying[:, d])


def end_altitude(sys: System, t, r_I, cs=None):
    """Altitude (N,) of positions r_I at time t in the configured altitude model; cs: (cos, sin)
    of the Earth rotation angle at t, or None (from era(t))."""
    r_E = np.einsum("nij,nj->ni", _r_theta_at(sys, t, r_I.shape[0], cs), r_I)
    return frames.altitude_ned(r_E, sys.earth.altitude_model, sys.earth.radius)[0]


def run(setup, progress=None, window: int = 600) -> F.RawResults:
    """Run all members of a Setup on the numpy reference; returns RawResults.

    progress: optional callable(steps_done, n_steps) called after each window of steps.
    """
    sys = S.build_system(setup)
    members = setup.members
    state = S.initial_state(setup, sys)
    hm = setup.history_members
    num = sys.num
    history = np.full((hm.size, F.n_samples(sys), len(S.HISTORY)), np.nan)
    tracked = len(sys.vehicle.track_stage) > 0
    tick, k = 0, 0  # the step's start in base steps and its index (the history's sample counter)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        while tick <= num.n_steps:
            running = state.status == RUNNING
            nxt = schedule_tick(sys, members, state, tick, running) if tick < num.n_steps else tick + 1
            dt = (nxt - tick) * num.dt if num.schedule else num.dt
            if tracked and tick < num.n_steps:  # issue 14: the separated stages fly on (before step k releases)
                debris_step(sys, members, state, tick * num.dt, dt)
            if not np.any(running):
                if tracked and np.any(state.deb_flying == 1):
                    tick, k = nxt, k + 1
                    continue
                break
            out, at_tk = step(sys, members, state, k, integrate=tick < num.n_steps, tick=tick, dt=dt)
            if hm.size and k % num.decimation == 0:
                sample = history_sample(tick * num.dt, at_tk, out)[hm]
                sample[~running[hm]] = np.nan
                history[:, k // num.decimation] = sample
            if progress is not None and tick < num.n_steps and (nxt // window > tick // window or nxt >= num.n_steps):
                progress(min(nxt, num.n_steps), num.n_steps)
            tick, k = nxt, k + 1
        return F.finalize(sys, members, state, history, hm)


def member_phase(sys: System, state: State, t):
    """Issue 27 item 4: each member's phase at its step's start t [s]: (stage (N,) int, coast
    (N,) bool, altitude (N,) [m], the next ignition (N,) [s] still to come, inf where none).
    Coasting: a staged vehicle's current stage not lit yet (t < t_stage_start), burnt out or cut
    off; an unstaged one with every tank dry (or no thrust)."""
    veh = sys.vehicle
    n = state.status.shape[0]
    h = end_altitude(sys, t, state.r_I)
    ign = np.full(n, np.inf)
    if veh.staged:
        stage = state.stage
        burnt = ~np.isnan(state.t_burnout[np.arange(n), stage - 1])
        unlit = t < state.t_stage_start
        coast = unlit | burnt | (state.cutoff == 1)
        ign = np.where(unlit, state.t_stage_start, ign)
    else:
        stage = np.ones(n, dtype=np.int64)
        coast = np.all(state.m_tank <= 0.0, axis=1) | (not veh.thrust_on)
    return stage, coast, h, ign


def schedule_tick(sys: System, members, state: State, tick: int, live) -> int:
    """Issue 27 item 4: the end tick of the step from ``tick`` on the campaign's common grid:
    the smallest step in ticks that the phases of the live members (N,) bool ask for
    (system.phase_ticks of member_phase), clipped at the next ignition and the run's end
    (system.next_tick); tick + 1 for a uniform grid (no schedule)."""
    num = sys.num
    if not num.schedule:
        return tick + 1
    m, t_ign = 1, np.inf
    if np.any(live):
        stage, coast, h, ign = member_phase(sys, state, tick * num.dt)
        m = int(np.min(S.phase_ticks(num.schedule, stage, coast, h)[live]))
        t_ign = float(np.min(ign[live]))
    return S.next_tick(tick, m, S.ignition_tick(t_ign, num.dt), num.n_steps)


__all__ = [
    "window_update",
    "stage_settling",
    "flight_accumulate",
    "running_loads_update",
    "loads_accumulate",
    "rail_derivatives",
    "integrate_step",
    "propagate",
    "stage_derivatives",
    "segment_rotations",
    "events_due",
    "q_dyn_at",
    "has_q_dyn_event",
    "next_breakpoint",
    "segment_end",
    "segment_length",
    "debris_advance",
    "mass_properties",
    "era",
    "rotations",
    "environment",
    "thrust_directions",
    "thrust_state",
    "evaluate",
    "stage_coefficients",
    "staging_events",
    "stage_accumulate",
    "debris_release",
    "debris_accel",
    "debris_step",
    "member_phase",
    "schedule_tick",
    "guidance_command",
    "closed_loop_command",
    "step",
    "end_altitude",
    "run",
]
