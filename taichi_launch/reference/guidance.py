"""Guidance and TVC attitude control (issue 3; the thesis's thruster has a fixed direction, §4.5).

Guidance gives a commanded attitude once per step: vertical rise and pitch-over by a pitch
program (elevation of body x above the local horizontal, in the launch plane of azimuth A),
optionally followed by a zero-lift gravity turn that aligns body x with the Earth-relative
velocity. A PD law on the attitude error commands the two gimbal angles of the thrust
vector, limited in rate and in angle (a physical actuator limit, reported as saturation).

Shapes: N members; angles in radians; rates in rad/s.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference import quaternion, table

__all__ = ["pitch_command", "ned_attitude", "velocity_pitch", "attitude_error_body", "tvc_command"]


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


def tvc_command(e_B, w_B, gimbal_prev, kp, kd, max_angle, max_rate, dt):
    """PD gimbal command with rate and angle limits.

    e_B (N,3) attitude error [rad] body axes; w_B (N,3) body rate [rad/s]; gimbal_prev (N,2)
    [pitch, yaw] [rad]; kp [rad/rad], kd [rad/(rad/s)] (N,); max_angle [rad]; max_rate [rad/s];
    dt [s]. Pitch gimbal acts about body y, yaw gimbal about body z (thrust.thrust_direction's signs:
    a positive angle gives a positive moment for a thruster aft of the centre of mass).
    Returns (gimbal (N,2), saturated (N,) bool: a rate or angle limit was active).
    """
    raw = quaternion.stack_last(kp * e_B[:, 1] - kd * w_B[:, 1], kp * e_B[:, 2] - kd * w_B[:, 2])
    step = max_rate * dt
    limited = np.minimum(np.maximum(raw, gimbal_prev - step), gimbal_prev + step)
    out = np.minimum(np.maximum(limited, -max_angle), max_angle)
    saturated = (out != raw).any(axis=1)
    return out, saturated
