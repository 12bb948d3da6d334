"""Taichi twin of :mod:`taichi_launch.reference.guidance` (one member per call).

Same names, arguments and conventions as the numpy reference (its docstrings are the
specification). Tables (the pitch program) are 1-D f64 fields.
"""

import taichi as ti

from taichi_launch.kernels import table
from taichi_launch.kernels.quaternion import (
    dcm_to_quat,
    quat_conj,
    quat_mul,
    quat_normalize,
    rotate_i2b,
)

__all__ = ["pitch_command", "ned_attitude", "velocity_pitch", "attitude_error_body", "tvc_command"]


@ti.func
def pitch_command(t, pitch_t: ti.template(), pitch_rad: ti.template()):
    """Commanded elevation [rad] at t [s]: linear in the program, held at both ends (np.interp)
    (table.bracket on the program's times, table.lerp)."""
    i, i1, w, _ = table.bracket(pitch_t, pitch_t.shape[0], t)
    return table.lerp(pitch_rad[i], pitch_rad[i1], w)


@ti.func
def ned_attitude(pitch, azimuth, R_NE, R_EI):
    """Quaternion of yaw = azimuth, pitch, roll 0 (3-2-1 from NED); R_NE NED->ECEF, R_EI ECEF->ECI."""
    cp, sp = ti.cos(pitch), ti.sin(pitch)
    ca, sa = ti.cos(azimuth), ti.sin(azimuth)
    R_NB = ti.math.mat3([[cp * ca, -sa, sp * ca], [cp * sa, ca, sp * sa], [-sp, 0.0, cp]])
    return quat_normalize(dcm_to_quat(R_EI @ R_NE @ R_NB))


@ti.func
def velocity_pitch(v_E, R_NE, azimuth):
    """Elevation [rad] of the Earth-relative velocity v_E (ECEF) in the launch plane."""
    v_N = R_NE.transpose() @ v_E
    along = v_N[0] * ti.cos(azimuth) + v_N[1] * ti.sin(azimuth)
    return ti.atan2(-v_N[2], along)


@ti.func
def attitude_error_body(q, q_cmd):
    """Rotation vector [rad], body axes, taking q to q_cmd (q_err = q_cmd (x) q^-1)."""
    qe = quat_normalize(quat_mul(q_cmd, quat_conj(q)))
    vec = ti.math.vec3(qe[1], qe[2], qe[3])
    s = vec.norm()
    angle = 2.0 * ti.atan2(s, qe[0])
    scale = 2.0
    if s > 1e-300:
        scale = angle / s
    return rotate_i2b(q, vec * scale)


@ti.func
def tvc_command(e_B, w_B, gimbal_prev, kp, kd, max_angle, max_rate, dt):
    """PD gimbal command [pitch, yaw] (vec2) with rate and angle limits, and a saturation flag."""
    raw = ti.math.vec2(kp * e_B[1] - kd * w_B[1], kp * e_B[2] - kd * w_B[2])
    step = max_rate * dt
    out = ti.math.vec2(0.0)
    saturated = 0
    for j in ti.static(range(2)):
        lim = ti.min(ti.max(raw[j], gimbal_prev[j] - step), gimbal_prev[j] + step)
        out[j] = ti.min(ti.max(lim, -max_angle), max_angle)
        if out[j] != raw[j]:
            saturated = 1
    return out, saturated
