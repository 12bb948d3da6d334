"""Guidance and TVC attitude control (issue 3; the thesis's thruster has a fixed direction, §4.5).

Guidance gives a commanded attitude once per step: vertical rise and pitch-over by a pitch
program (elevation of body x above the local horizontal, in the launch plane of azimuth A),
optionally followed by a zero-lift gravity turn that aligns body x with the Earth-relative
velocity. A PD law on the attitude error commands the two gimbal angles of the thrust
vector, limited in rate and in angle (a physical actuator limit, reported as saturation).

Closed-loop upper-stage guidance to a target orbit (issue 27): from the ignition of the vehicle's
``closed_loop_stage`` the attitude command comes from a linear-sine steering law solved each
guidance cycle for the target (the first stages keep their pitch program and gravity turn).
The law is the explicit two-parameter form of Teren & Spurlock (NASA TN D-3189, 1966) that the
Shuttle's Powered Explicit Guidance inherits (Jaggers, "An explicit solution to the exoatmospheric
powered flight guidance and trajectory optimization problem for rocket propelled vehicles",
AIAA 77-1051, 1977; McHenry et al., "Space Shuttle ascent guidance, navigation and control",
J. Astronaut. Sci. 27, 1979): the radial component of the unit thrust vector is

    f_r(t) = A + B (t - t0) + C(t),    C = (mu / r^2 - h^2 / r^3) / a_T            (T1)

where C cancels gravity less the centrifugal term so that the radial acceleration is
a_T (A + B t); with the thrust acceleration of an ideal rocket a_T(t) = v_e / (tau - t) the
radial velocity and position gained over a burn of T seconds are linear in A and B through the
thrust integrals (Jaggers' L, J, S, Q; the b_n, c_n of the "Orbiter" PEG summary)

    b0 = -v_e ln(1 - T / tau),  b1 = b0 tau - v_e T,  c0 = b0 T - b1,  c1 = c0 tau - v_e T^2 / 2  (T2)
    rdot_T - rdot = b0 A + b1 B,   r_T - r - rdot T = c0 A + c1 B                 (T3)

The horizontal component follows from the angular momentum, dh/dt = r a_T f_h with
f_h = sqrt(1 - f_r^2 - f_n^2), taken with the mean radius and the mean of f_h at both ends:

    h_T - h = (r + r_T) / 2 * (f_h(0) + f_h(T)) / 2 * b0(T),   T = tau (1 - exp(-b0 / v_e))  (T4)

(the burn-time update of PEG, solved for T in closed form). The out-of-plane component
f_n = -v_n / b0 nulls, over the remaining burn, the out-of-plane velocity equivalent of the
inclination error (:func:`inclination_velocity`, T5). Two laws use these pieces:

* ``insertion`` (the last stage, a liquid stage that can stop): (T3) for r_T = the target
  perigee radius and rdot_T = 0 with the burn time from (T4), iterated from the previous
  cycle's T; the engine is cut off (the state's ``cutoff`` flag, honoured by thrust_state)
  where the specific orbital energy reaches the target's, -mu / (r_p + r_a): a state event
  located inside the step (reference.simulation.events_due, to system.EVENT_TOL_S), with the
  check at each controller sample kept as a fallback;
* ``apogee`` (a solid stage before it, whose burn time and impulse are fixed): B = 0 and A
  solved (Newton) so that the orbit at the end of the remaining burn has its apogee at the
  target perigee radius, where the last stage then inserts after a coast. The remaining
  burn time is the stage's thrust curve's end less its burn clock, the remaining
  velocity increment v_e ln(m / (m - m_prop)) from the propellant left, tau from both.

Both laws stop re-solving (the last solution is held, A + B (t - t0) with C of the current state)
once fewer than ``freeze_time`` seconds of burn are left, where (T3) becomes singular (PEG's
terminal freeze). Where the solution asks for |f_r| or |f_n| above ``FRACTION_MAX`` the
command is limited to it (the law's domain: a thrust vector at most 70 deg off the horizontal
plane) and the cycle reports it (``limited``), counted with the TVC saturation flag.

Shapes: N members; angles in radians; rates in rad/s.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference import quaternion, table

__all__ = [
    "pitch_command",
    "ned_attitude",
    "velocity_pitch",
    "attitude_error_body",
    "tvc_command",
    "load_relief",
    "inclination_velocity",
    "thrust_integrals",
    "linear_tangent_coefficients",
    "gravity_term",
    "horizontal_fraction",
    "burn_time",
    "apogee_radius",
    "apogee_prediction",
    "apogee_steering",
    "insertion_steering",
    "steering_attitude",
    "cutoff_due",
]

#: The largest |f_r| or |f_n| of a command (sin 70 deg): see the module docstring.
FRACTION_MAX = 0.9396926207859084
#: Newton (apogee law) and burn-time (insertion law) iterations per guidance cycle.
ITERATIONS = 4
#: The Newton step's finite-difference increment of A [-].
DA = 1e-7


def pitch_command(t, pitch_t, pitch_rad):
    """Commanded elevation [rad] at times t (N,) [s] from the program pitch_t (P,) [s],
    pitch_rad (P,) [rad]: linear inside (table.bracket, table.lerp), held at both ends (the
    program's first and last values, as np.interp; the hold is the program, not a flag)."""
    pitch_t = np.asarray(pitch_t, dtype=np.float64)
    pitch_rad = np.asarray(pitch_rad, dtype=np.float64)
    i, i1, w, _ = table.bracket(pitch_t, pitch_t.size, t)
    return table.lerp(pitch_rad[i], pitch_rad[i1], w)


def ned_attitude(pitch, azimuth, R_NE, R_EI):
    """Quaternion (N, 4) of a body frame with yaw = azimuth, pitch = elevation, roll 0 (3-2-1 from NED).

    pitch (N,) [rad] elevation of body x above the horizontal; azimuth (N,) [rad] from north;
    R_NE (N,3,3) NED->ECEF; R_EI (N,3,3) ECEF->ECI. At pitch 90 deg body x is up and body z points
    horizontally towards the azimuth, so the pitch plane x-z is the launch plane.
    """
    cp, sp = np.cos(pitch), np.sin(pitch)
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    # columns: body x, y, z in NED (+ 0.0 turns an exact -0.0 into +0.0)
    R_NB = quaternion.stack_last(cp * ca, -sa + 0.0, sp * ca, cp * sa, ca + 0.0, sp * sa, -sp + 0.0, 0.0, cp + 0.0)
    R_IB = R_EI @ R_NE @ R_NB.reshape(R_NB.shape[:-1] + (3, 3))
    return quaternion.quat_normalize(quaternion.dcm_to_quat(R_IB))


def velocity_pitch(v_E, R_NE, azimuth):
    """Elevation [rad] of the Earth-relative velocity v_E (N,3, ECEF) in the launch plane.

    The zero-lift (gravity-turn) command: atan2(up speed, horizontal speed along the azimuth).
    """
    v_N = np.einsum("nji,nj->ni", R_NE, v_E)
    along = v_N[:, 0] * np.cos(azimuth) + v_N[:, 1] * np.sin(azimuth)
    return np.arctan2(-v_N[:, 2], along)


def attitude_error_body(q, q_cmd):
    """Rotation vector (N,3) [rad], body axes, that takes attitude q to q_cmd (inertial left composition).

    q_err = q_cmd (x) q^-1 = exp(e_I / 2); returned as e_B = R(q)^T e_I, the shortest rotation.
    """
    qe = quaternion.quat_normalize(quaternion.quat_mul(q_cmd, quaternion.quat_conj(q)))
    vec = qe[:, 1:]
    s = np.linalg.norm(vec, axis=1)
    angle = 2.0 * np.arctan2(s, qe[:, 0])
    scale = np.where(s > 1e-300, angle / np.where(s > 1e-300, s, 1.0), 2.0)
    e_I = vec * scale[:, None]
    return quaternion.rotate_i2b(q, e_I)


def tvc_command(e_B, w_B, gimbal_prev, kp, kd, max_angle, max_rate, dt, relief):
    """PD gimbal command with rate and angle limits, plus the load-relief term.

    e_B (N,3) attitude error [rad] body axes; w_B (N,3) body rate [rad/s]; gimbal_prev (N,2)
    [pitch, yaw], in rad, the previous command; kp [rad/rad], kd [rad/(rad/s)] (N,); max_angle [rad];
    max_rate [rad/s]; dt [s]; relief (N,2) [rad] the load-relief term added to the PD command
    (load_relief; zeros without it). Pitch gimbal acts about body y, yaw gimbal about body z
    (thrust.thrust_direction's signs: a positive angle gives a positive moment for a thruster
    aft of the centre of mass):

        delta = kp e_B - kd w_B + relief     (y and z components)                   (G1)

    Returns (gimbal (N,2), saturated (N,) bool: a rate or angle limit was active).
    """
    raw = quaternion.stack_last(kp * e_B[:, 1] - kd * w_B[:, 1], kp * e_B[:, 2] - kd * w_B[:, 2]) + relief
    step = max_rate * dt
    limited = np.minimum(np.maximum(raw, gimbal_prev - step), gimbal_prev + step)
    out = np.minimum(np.maximum(limited, -max_angle), max_angle)
    saturated = (out != raw).any(axis=1)
    return out, saturated


def load_relief(v_rel_B, ref_B, rho, k_alpha, q_on, q_full):
    """The load-relief term (N,2) [rad] of (G1) (issue 28): angle-of-attack feedback that turns
    body x towards the air-relative velocity, so that the vehicle turns into the wind and the
    aerodynamic normal load through max q drops; its gain scheduled on the dynamic pressure:

        relief = k [e_y, e_z],   k = k_alpha clip((q_dyn - q_on) / (q_full - q_on), 0, 1),
        q_dyn = rho |v_rel|^2 / 2
        e = atan2(|c|, ref . v_rel) c / |c|,   c = ref x v_rel                             (G2)

    e (body axes) is the rotation vector that takes the direction ref_B (N,3) onto the
    air-relative velocity v_rel_B (N,3) [m/s] (the vehicle's velocity through the air, gusts
    included: what the aerodynamic load sees). With ref = body x ([control]
    load_relief_angle = "total") e is the whole angle of attack, alpha_tot about the axis
    x_B x v_rel: its pitch component is -alpha (small angles), its yaw component beta. With
    ref = the Earth-relative velocity ("wind") it is the wind's part of the angle of attack
    alone, so that the pitch program's own angle is not fed back. A positive pitch gimbal
    turns the nose towards -z_B, so the term drives the angle out. The schedule is the
    design's, not a limit: none below q_on [Pa], the full gain from q_full [Pa] > q_on on (the
    high-q region), linear between; none at lift-off, where the wind over a low airspeed gives
    angles up to 90 deg that the vehicle must not turn into. rho (N,) [kg/m^3]; k_alpha [rad of
    gimbal per rad] (N,) or scalar; 0 where ref and v_rel are parallel."""
    c = np.cross(ref_B, v_rel_B)
    s = np.linalg.norm(c, axis=1)
    dot = np.sum(ref_B * v_rel_B, axis=1)
    q_dyn = 0.5 * rho * np.sum(v_rel_B * v_rel_B, axis=1)
    k = k_alpha * np.minimum(np.maximum((q_dyn - q_on) / (q_full - q_on), 0.0), 1.0)
    f = np.where(s > 0.0, np.arctan2(s, dot) / np.where(s > 0.0, s, 1.0), 0.0) * k
    return quaternion.stack_last(f * c[:, 1], f * c[:, 2])


# --------------------------------------------------------------------------- closed loop (issue 27)
def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _unit(a):
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def inclination_velocity(r_I, v_I, incl):
    """The out-of-plane command's inputs (issue 27): the unit normal n (N,3) of the current orbit
    plane (r_I x v_I / |r_I x v_I|, ECI) and the out-of-plane velocity v_n (N,) [m/s] that
    the normal component f_n = -v_n / b0 nulls over the remaining burn:

        v_n = -(i_T - i) (h / r) cos u                                            (T5)

    with i = acos(h_z / h) the current inclination, i_T = incl (N,) [rad], u the argument of
    latitude (cos u = r_hat . node, node = z x n / |z x n|). By Gauss's equation
    di/dt = r cos u a_n / h (e.g. Vallado, Fundamentals of Astrodynamics, eq. 9-24) a normal
    velocity increment b0 f_n changes i by cos u b0 f_n / (h / r), so f_n = -v_n / b0 removes
    the fraction cos^2 u of the error per solution: the whole error where the vehicle is near
    a node, nothing at the orbit's vertex (u = 90 deg), where no normal thrust changes the
    inclination and where a target plane through the current position (the other form of
    plane control) turns without bound. r_I (N,3) [m], v_I (N,3) [m/s]."""
    hv = np.cross(r_I, v_I)
    hm = np.linalg.norm(hv, axis=-1)
    n = hv / hm[:, None]
    r = np.linalg.norm(r_I, axis=-1)
    i = np.arccos(n[:, 2])
    z = np.zeros_like(r_I)
    z[:, 2] = 1.0
    node = _unit(np.cross(z, n))
    cos_u = _dot(r_I, node) / r
    return n, -(incl - i) * (hm / r) * cos_u


def thrust_integrals(T, tau, ve):
    """The thrust integrals (T2) of an ideal rocket over a burn of T (N,) [s]: b0 [m/s] the
    velocity gained, b1 [m] its first moment, c0 [m] the displacement, c1 [m s] its moment;
    tau (N,) [s] = v_e / a_T the time to burn the whole mass at the current flow, ve (N,) [m/s]
    the exhaust velocity (Jaggers 1977 eqs. for L, J, S, Q with J = b0 T - b1 ...)."""
    b0 = -ve * np.log(1.0 - T / tau)
    b1 = b0 * tau - ve * T
    c0 = b0 * T - b1
    c1 = c0 * tau - 0.5 * ve * T * T
    return b0, b1, c0, c1


def linear_tangent_coefficients(b0, b1, c0, c1, dv_r, dr):
    """A [-], B [1/s] of (T3) for the radial velocity to gain dv_r (N,) [m/s] and the radial
    distance dr = r_T - r - rdot T (N,) [m] (Cramer's rule on the 2x2 system)."""
    det = b0 * c1 - b1 * c0
    return (dv_r * c1 - b1 * dr) / det, (b0 * dr - c0 * dv_r) / det


def gravity_term(r, h, a_T, mu):
    """C of (T1) (N,) [-]: (mu / r^2 - h^2 / r^3) / a_T, gravity less the centrifugal
    acceleration of the horizontal motion (h [m^2/s] the in-plane angular momentum) over the
    thrust acceleration a_T [m/s^2]."""
    return (mu / (r * r) - h * h / (r * r * r)) / a_T


def horizontal_fraction(f_r, f_n):
    """f_h = sqrt(1 - f_r^2 - f_n^2) (N,) [-], the component of the unit thrust vector along
    the in-plane horizontal, at least sqrt(1 - FRACTION_MAX^2) (cos 70 deg: where f_r and f_n,
    each limited to FRACTION_MAX, together leave the law's domain; the command is then reported
    as limited by steering_attitude)."""
    return np.sqrt(np.maximum(1.0 - f_r * f_r - f_n * f_n, 1.0 - FRACTION_MAX * FRACTION_MAX))


def _limit(f):
    lim = np.minimum(np.maximum(f, -FRACTION_MAX), FRACTION_MAX)
    return lim, lim != f


def burn_time(dh, r, r_T, fh0, fhT, tau, ve):
    """The burn time (T4) [s] (N,) that gains the angular momentum dh (N,) [m^2/s] from r to r_T
    [m] with the horizontal fractions fh0, fhT at both ends: T = tau (1 - exp(-b0 / v_e)),
    b0 = dh / ((r + r_T) / 2 * (fh0 + fhT) / 2)."""
    b0 = dh / (0.25 * (r + r_T) * (fh0 + fhT))
    return tau * (1.0 - np.exp(-b0 / ve))


def apogee_radius(r, rdot, h, mu):
    """Apogee radius [m] (N,) of the two-body orbit through radius r [m] with radial velocity
    rdot [m/s] and angular momentum h [m^2/s]: a = -mu / (2 E), e = sqrt(1 - h^2 / (mu a)),
    r_a = a (1 + e) (vis-viva)."""
    energy = 0.5 * (rdot * rdot + h * h / (r * r)) - mu / r
    a = -0.5 * mu / energy
    e = np.sqrt(np.maximum(1.0 - h * h / (mu * a), 0.0))  # e^2 < 0 only by rounding (circular)
    return a * (1.0 + e)


def apogee_prediction(A, r, rdot, h, f_n, T, tau, ve, a_T, mu):
    """The apogee radius [m] (N,) of the orbit at the end of a burn of T [s] flown with B = 0
    and radial parameter A [-]: (T3) for rdot_T and r_T, (T4) for the angular momentum, with
    C of (T1) at both ends (the end's thrust acceleration a_T / (1 - T / tau), its h the
    current one). r [m], rdot [m/s], h [m^2/s], f_n [-], tau [s], ve [m/s], a_T [m/s^2]."""
    b0, _, c0, _ = thrust_integrals(T, tau, ve)
    rd_b = rdot + b0 * A
    r_b = r + rdot * T + c0 * A
    f0 = A + gravity_term(r, h, a_T, mu)
    fT = A + gravity_term(r_b, h, a_T / (1.0 - T / tau), mu)
    h_b = (
        h + 0.25 * (r + r_b) * (horizontal_fraction(_limit(f0)[0], f_n) + horizontal_fraction(_limit(fT)[0], f_n)) * b0
    )
    return apogee_radius(r_b, rd_b, h_b, mu)


def apogee_steering(A0, r, rdot, h, v_n, T, tau, ve, a_T, mu, r_target):
    """One cycle of the ``apogee`` law: ITERATIONS Newton steps on A (N,) [-] from A0, the previous
    cycle's value (NaN: from 0) for apogee_prediction = r_target [m], with f_n = -v_n / b0(T)
    (v_n (N,) [m/s] the velocity normal to the target plane). Returns (A, f_n, limited (N,)
    bool). Inputs as apogee_prediction."""
    A = np.where(np.isfinite(A0), A0, 0.0)
    b0 = thrust_integrals(T, tau, ve)[0]
    f_n, lim_n = _limit(-v_n / b0)
    for _ in range(ITERATIONS):
        g0 = apogee_prediction(A, r, rdot, h, f_n, T, tau, ve, a_T, mu) - r_target
        g1 = apogee_prediction(A + DA, r, rdot, h, f_n, T, tau, ve, a_T, mu) - r_target
        A = A - g0 * DA / (g1 - g0)
    return A, f_n, lim_n


def insertion_steering(T0, r, rdot, h, v_n, tau, ve, a_T, mu, r_target, h_target):
    """One cycle of the ``insertion`` law for the burn time T0 (N,) [s] of the previous cycle (NaN
    or <= 0: from the ideal burn that gains the horizontal speed still missing): ITERATIONS of
    (T2)-(T4) for rdot_T = 0 at r_target [m] with the angular momentum h_target [m^2/s].
    Returns (A [-], B [1/s], T [s], f_n [-], limited (N,) bool)."""
    dv0 = np.abs(h_target / r_target - h / r) + np.abs(rdot)
    T = np.where(np.isfinite(T0) & (T0 > 0.0), T0, tau * (1.0 - np.exp(-dv0 / ve)))
    A = np.zeros_like(T)
    B = np.zeros_like(T)
    f_n = np.zeros_like(T)
    lim_n = np.zeros(T.shape, dtype=bool)
    C0 = gravity_term(r, h, a_T, mu)
    for _ in range(ITERATIONS):
        b0, b1, c0, c1 = thrust_integrals(T, tau, ve)
        A, B = linear_tangent_coefficients(b0, b1, c0, c1, -rdot, r_target - r - rdot * T)
        f_n, lim_n = _limit(-v_n / b0)
        f0 = A + C0
        fT = A + B * T + gravity_term(r_target, h_target, a_T / (1.0 - T / tau), mu)
        fh0 = horizontal_fraction(_limit(f0)[0], f_n)
        fhT = horizontal_fraction(_limit(fT)[0], f_n)
        T = burn_time(h_target - h, r, r_target, fh0, fhT, tau, ve)
    return A, B, T, f_n, lim_n


def steering_attitude(r_I, n_T, f_r, f_n, R_NE, R_EI):
    """Quaternion (N,4) of the command: body x along u = f_r r_hat + f_n n_T + f_h (n_T x r_hat)
    (ECI; f_r, f_n limited to FRACTION_MAX first, f_h = horizontal_fraction), given in NED as
    an elevation and azimuth and built by ned_attitude (roll 0). r_I (N,3) [m], n_T (N,3) the
    target plane's normal, R_NE, R_EI as ned_attitude. Returns (q_cmd, limited (N,) bool)."""
    f_r, lim_r = _limit(f_r)
    f_n, lim_n = _limit(f_n)
    lim_n = lim_n | (f_r * f_r + f_n * f_n > FRACTION_MAX * FRACTION_MAX)
    r_hat = _unit(r_I)
    f_h = horizontal_fraction(f_r, f_n)
    u_I = f_r[:, None] * r_hat + f_n[:, None] * n_T + f_h[:, None] * np.cross(n_T, r_hat)
    u_E = np.einsum("nji,nj->ni", R_EI, u_I)
    u_N = np.einsum("nji,nj->ni", R_NE, u_E)
    pitch = np.arctan2(-u_N[:, 2], np.sqrt(u_N[:, 0] ** 2 + u_N[:, 1] ** 2))
    azimuth = np.arctan2(u_N[:, 1], u_N[:, 0])
    return ned_attitude(pitch, azimuth, R_NE, R_EI), lim_r | lim_n


def cutoff_due(r_I, v_I, mu, energy_target):
    """(N,) bool: the specific orbital energy v^2 / 2 - mu / r [J/kg] of (r_I, v_I) (N,3) [m, m/s]
    has reached energy_target (N,) [J/kg] = -mu / (r_p + r_a) of the target orbit."""
    r = np.linalg.norm(r_I, axis=1)
    return 0.5 * _dot(v_I, v_I) - mu / r >= energy_target
