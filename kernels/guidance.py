"""Taichi twin of :mod:`taichi_launch.reference.guidance` (one member per call).

Same names, arguments and conventions as the numpy reference (its docstrings are the
specification). Tables (the pitch program) are 1-D f64 fields.
"""

import taichi as ti

from taichi_launch.kernels import polymath, table
from taichi_launch.kernels.quaternion import (
    dcm_to_quat,
    quat_conj,
    quat_mul,
    quat_normalize,
    rotate_i2b,
)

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


@ti.func
def pitch_command(t, pitch_t: ti.template(), pitch_rad: ti.template()):
    """Commanded elevation [rad] at t [s]: linear in the program, held at both ends (np.interp)
    (table.bracket on the program's times, table.lerp)."""
    i, i1, w, _ = table.bracket(pitch_t, pitch_t.shape[0], t)
    return table.lerp(pitch_rad[i], pitch_rad[i1], w)


@ti.func
def ned_attitude(pitch, azimuth, R_NE, R_EI):
    """Quaternion of yaw = azimuth, pitch, roll 0 (3-2-1 from NED); R_NE NED->ECEF, R_EI ECEF->ECI."""
    cp, sp = polymath.cos(pitch), polymath.sin(pitch)
    ca, sa = polymath.cos(azimuth), polymath.sin(azimuth)
    R_NB = ti.math.mat3([[cp * ca, -sa, sp * ca], [cp * sa, ca, sp * sa], [-sp, 0.0, cp]])
    return quat_normalize(dcm_to_quat(R_EI @ R_NE @ R_NB))


@ti.func
def velocity_pitch(v_E, R_NE, azimuth):
    """Elevation [rad] of the Earth-relative velocity v_E (ECEF) in the launch plane."""
    v_N = R_NE.transpose() @ v_E
    along = v_N[0] * polymath.cos(azimuth) + v_N[1] * polymath.sin(azimuth)
    return polymath.atan2(-v_N[2], along)


@ti.func
def attitude_error_body(q, q_cmd):
    """Rotation vector [rad], body axes, taking q to q_cmd (q_err = q_cmd (x) q^-1)."""
    qe = quat_normalize(quat_mul(q_cmd, quat_conj(q)))
    vec = ti.math.vec3(qe[1], qe[2], qe[3])
    s = vec.norm()
    angle = 2.0 * polymath.atan2(s, qe[0])
    scale = 2.0
    if s > 1e-300:
        scale = angle / s
    return rotate_i2b(q, vec * scale)


@ti.func
def tvc_command(e_B, w_B, gimbal_prev, kp, kd, max_angle, max_rate, dt, relief):
    """PD gimbal command [pitch, yaw] (vec2) plus the load-relief term relief (vec2) (G1), with
    rate and angle limits, and a saturation flag."""
    raw = ti.math.vec2(kp * e_B[1] - kd * w_B[1], kp * e_B[2] - kd * w_B[2]) + relief
    step = max_rate * dt
    out = ti.math.vec2(0.0)
    saturated = 0
    for j in ti.static(range(2)):
        lim = ti.min(ti.max(raw[j], gimbal_prev[j] - step), gimbal_prev[j] + step)
        out[j] = ti.min(ti.max(lim, -max_angle), max_angle)
        if out[j] != raw[j]:
            saturated = 1
    return out, saturated


@ti.func
def load_relief(v_rel_B, ref_B, rho, k_alpha, q_on, q_full):
    """The load-relief term (vec2) [rad] of (G1): the gain k_alpha scheduled on the dynamic
    pressure (none below q_on, full from q_full [Pa]) times the pitch and yaw components of the rotation vector
    that takes the direction ref_B onto the air-relative velocity v_rel_B (G2)."""
    c = ref_B.cross(v_rel_B)
    s = c.norm()
    q_dyn = 0.5 * rho * v_rel_B.dot(v_rel_B)
    k = k_alpha * ti.min(ti.max((q_dyn - q_on) / (q_full - q_on), 0.0), 1.0)
    f = 0.0
    if s > 0.0:
        f = ti.atan2(s, ref_B.dot(v_rel_B)) / s * k
    return ti.math.vec2(f * c[1], f * c[2])


# --------------------------------------------------------------------------- closed loop (issue 27)
#: Same constants as the reference (reference.guidance).
FRACTION_MAX = 0.9396926207859084
ITERATIONS = 4
DA = 1e-7


@ti.func
def inclination_velocity(r_I, v_I, incl):
    """The current orbit normal and the out-of-plane velocity equivalent of the inclination error (T5)."""
    hv = r_I.cross(v_I)
    hm = hv.norm()
    n = hv / hm
    r = r_I.norm()
    i = polymath.acos(n[2])
    node = ti.math.vec3(0.0, 0.0, 1.0).cross(n)
    node = node / node.norm()
    cos_u = r_I.dot(node) / r
    return n, -(incl - i) * (hm / r) * cos_u


@ti.func
def thrust_integrals(T, tau, ve):
    """b0, b1, c0, c1 of (T2) over a burn of T [s]."""
    b0 = -ve * polymath.log(1.0 - T / tau)
    b1 = b0 * tau - ve * T
    c0 = b0 * T - b1
    c1 = c0 * tau - 0.5 * ve * T * T
    return b0, b1, c0, c1


@ti.func
def linear_tangent_coefficients(b0, b1, c0, c1, dv_r, dr):
    """A, B of (T3) (Cramer's rule)."""
    det = b0 * c1 - b1 * c0
    return (dv_r * c1 - b1 * dr) / det, (b0 * dr - c0 * dv_r) / det


@ti.func
def gravity_term(r, h, a_T, mu):
    """C of (T1)."""
    return (mu / (r * r) - h * h / (r * r * r)) / a_T


@ti.func
def horizontal_fraction(f_r, f_n):
    """sqrt(1 - f_r^2 - f_n^2), at least sqrt(1 - FRACTION_MAX^2)."""
    return ti.sqrt(ti.max(1.0 - f_r * f_r - f_n * f_n, 1.0 - FRACTION_MAX * FRACTION_MAX))


@ti.func
def _limit(f):
    lim = ti.min(ti.max(f, -FRACTION_MAX), FRACTION_MAX)
    flag = 0
    if lim != f:
        flag = 1
    return lim, flag


@ti.func
def burn_time(dh, r, r_T, fh0, fhT, tau, ve):
    """The burn time of (T4)."""
    b0 = dh / (0.25 * (r + r_T) * (fh0 + fhT))
    return tau * (1.0 - polymath.exp(-b0 / ve))


@ti.func
def apogee_radius(r, rdot, h, mu):
    """Apogee radius of the orbit through (r, rdot, h)."""
    energy = 0.5 * (rdot * rdot + h * h / (r * r)) - mu / r
    a = -0.5 * mu / energy
    e = ti.sqrt(ti.max(1.0 - h * h / (mu * a), 0.0))
    return a * (1.0 + e)


@ti.func
def apogee_prediction(A, r, rdot, h, f_n, T, tau, ve, a_T, mu):
    """Apogee radius at the end of a burn of T flown with B = 0 and A."""
    b0, _, c0, _ = thrust_integrals(T, tau, ve)
    rd_b = rdot + b0 * A
    r_b = r + rdot * T + c0 * A
    f0 = A + gravity_term(r, h, a_T, mu)
    fT = A + gravity_term(r_b, h, a_T / (1.0 - T / tau), mu)
    h_b = (
        h + 0.25 * (r + r_b) * (horizontal_fraction(_limit(f0)[0], f_n) + horizontal_fraction(_limit(fT)[0], f_n)) * b0
    )
    return apogee_radius(r_b, rd_b, h_b, mu)


@ti.func
def apogee_steering(A0, r, rdot, h, v_n, T, tau, ve, a_T, mu, r_target):
    """One cycle of the apogee law: (A, f_n, limited)."""
    A = 0.0
    if A0 == A0:  # finite (isfinite): not NaN and not +-inf
        if ti.abs(A0) < ti.math.inf:
            A = A0
    b0 = thrust_integrals(T, tau, ve)[0]
    f_n, lim_n = _limit(-v_n / b0)
    for _ in ti.static(range(ITERATIONS)):
        g0 = apogee_prediction(A, r, rdot, h, f_n, T, tau, ve, a_T, mu) - r_target
        g1 = apogee_prediction(A + DA, r, rdot, h, f_n, T, tau, ve, a_T, mu) - r_target
        A = A - g0 * DA / (g1 - g0)
    return A, f_n, lim_n


@ti.func
def insertion_steering(T0, r, rdot, h, v_n, tau, ve, a_T, mu, r_target, h_target):
    """One cycle of the insertion law: (A, B, T, f_n, limited)."""
    T = tau * (1.0 - polymath.exp(-(ti.abs(h_target / r_target - h / r) + ti.abs(rdot)) / ve))
    if T0 == T0:  # a finite T0 > 0 of the previous cycle (NaN compares false)
        if T0 > 0.0 and T0 < ti.math.inf:
            T = T0
    A, B, f_n, lim_n = 0.0, 0.0, 0.0, 0
    C0 = gravity_term(r, h, a_T, mu)
    for _ in ti.static(range(ITERATIONS)):
        b0, b1, c0, c1 = thrust_integrals(T, tau, ve)
        A, B = linear_tangent_coefficients(b0, b1, c0, c1, -rdot, r_target - r - rdot * T)
        f_n, lim_n = _limit(-v_n / b0)
        f0 = A + C0
        fT = A + B * T + gravity_term(r_target, h_target, a_T / (1.0 - T / tau), mu)
        fh0 = horizontal_fraction(_limit(f0)[0], f_n)
        fhT = horizontal_fraction(_limit(fT)[0], f_n)
        T = burn_time(h_target - h, r, r_target, fh0, fhT, tau, ve)
    return A, B, T, f_n, lim_n


@ti.func
def steering_attitude(r_I, n_T, f_r, f_n, R_NE, R_EI):
    """Quaternion of body x along f_r r_hat + f_n n_T + f_h (n_T x r_hat), and the limit flag."""
    fr, lim_r = _limit(f_r)
    fn, lim_n = _limit(f_n)
    if fr * fr + fn * fn > FRACTION_MAX * FRACTION_MAX:
        lim_n = 1
    r_hat = r_I / r_I.norm()
    f_h = horizontal_fraction(fr, fn)
    u_I = fr * r_hat + fn * n_T + f_h * n_T.cross(r_hat)
    u_N = R_NE.transpose() @ (R_EI.transpose() @ u_I)
    pitch = polymath.atan2(-u_N[2], ti.sqrt(u_N[0] ** 2 + u_N[1] ** 2))
    azimuth = polymath.atan2(u_N[1], u_N[0])
    return ned_attitude(pitch, azimuth, R_NE, R_EI), lim_r | lim_n


@ti.func
def cutoff_due(r_I, v_I, mu, energy_target):
    """1 where the specific orbital energy has reached energy_target."""
    due = 0
    if 0.5 * v_I.dot(v_I) - mu / r_I.norm() >= energy_target:
        due = 1
    return due
