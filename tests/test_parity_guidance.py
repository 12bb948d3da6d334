"""Parity: the Taichi twin ``taichi_launch.kernels.guidance`` against the numpy reference."""

import numpy as np
import taichi as ti
from scipy.spatial.transform import Rotation

from taichi_launch.kernels import guidance as kg
from taichi_launch.reference import frames
from taichi_launch.reference import guidance as rg

RTOL = 1e-12


@ti.func
def _m3(a: ti.template(), i):
    m = ti.math.mat3(0.0)
    for r, c in ti.static(ti.ndrange(3, 3)):
        m[r, c] = a[i, r, c]
    return m


@ti.kernel
def _probe_pitch(t: ti.types.ndarray(), pt: ti.template(), pr: ti.template(), out: ti.types.ndarray()):
    for i in range(t.shape[0]):
        out[i] = kg.pitch_command(t[i], pt, pr)


@ti.kernel
def _probe_attitude(
    pitch: ti.types.ndarray(),
    az: ti.types.ndarray(),
    R_NE: ti.types.ndarray(),
    R_EI: ti.types.ndarray(),
    v_E: ti.types.ndarray(),
    q: ti.types.ndarray(),
    vp: ti.types.ndarray(),
):
    for i in range(pitch.shape[0]):
        qq = kg.ned_attitude(pitch[i], az[i], _m3(R_NE, i), _m3(R_EI, i))
        for j in ti.static(range(4)):
            q[i, j] = qq[j]
        ve = ti.math.vec3(v_E[i, 0], v_E[i, 1], v_E[i, 2])
        vp[i] = kg.velocity_pitch(ve, _m3(R_NE, i), az[i])


@ti.kernel
def _probe_control(
    q: ti.types.ndarray(),
    qc: ti.types.ndarray(),
    w: ti.types.ndarray(),
    prev: ti.types.ndarray(),
    kp: ti.f64,
    kd: ti.f64,
    amax: ti.f64,
    rmax: ti.f64,
    dt: ti.f64,
    rel: ti.types.ndarray(),
    e: ti.types.ndarray(),
    g: ti.types.ndarray(),
    sat: ti.types.ndarray(),
):
    for i in range(q.shape[0]):
        qi = ti.math.vec4(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        qci = ti.math.vec4(qc[i, 0], qc[i, 1], qc[i, 2], qc[i, 3])
        ee = kg.attitude_error_body(qi, qci)
        wi = ti.math.vec3(w[i, 0], w[i, 1], w[i, 2])
        gg, s = kg.tvc_command(
            ee, wi, ti.math.vec2(prev[i, 0], prev[i, 1]), kp, kd, amax, rmax, dt, ti.math.vec2(rel[i, 0], rel[i, 1])
        )
        for j in ti.static(range(3)):
            e[i, j] = ee[j]
        g[i, 0], g[i, 1] = gg[0], gg[1]
        sat[i] = s


def test_pitch_command(ti_cpu, rng):
    pt = np.array([0.0, 5.0, 10.0, 20.0, 60.0, 120.0])
    pr = np.radians([90.0, 90.0, 86.0, 85.0, 73.0, 62.0])
    fpt, fpr = ti.field(ti.f64, pt.size), ti.field(ti.f64, pr.size)
    fpt.from_numpy(pt)
    fpr.from_numpy(pr)
    t = np.concatenate([rng.uniform(-10, 150, 500), pt, [0.0, 120.0, 1e9, -1e9]])
    out = np.zeros_like(t)
    _probe_pitch(t, fpt, fpr, out)
    assert np.allclose(out, rg.pitch_command(t, pt, pr), rtol=RTOL, atol=0)


def test_ned_attitude_and_velocity_pitch(ti_cpu, rng):
    n = 300
    pitch = np.concatenate([rng.uniform(-np.pi / 2, np.pi / 2, n - 3), [np.pi / 2, 0.0, -np.pi / 2]])
    az = rng.uniform(0, 2 * np.pi, n)
    R_NE = frames.ned_to_ecef_wgs84(rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n))
    R_EI = np.ascontiguousarray(np.swapaxes(frames.r_theta(rng.uniform(0, 6.3, n)), 1, 2))
    v_E = rng.normal(0, 500, (n, 3))
    q = np.zeros((n, 4))
    vp = np.zeros(n)
    _probe_attitude(pitch, az, np.ascontiguousarray(R_NE), R_EI, v_E, q, vp)
    assert np.allclose(q, rg.ned_attitude(pitch, az, R_NE, R_EI), rtol=RTOL, atol=1e-15)
    assert np.allclose(vp, rg.velocity_pitch(v_E, R_NE, az), rtol=RTOL, atol=1e-15)


def test_attitude_error_and_tvc_command(ti_cpu, rng):
    n = 400
    a = Rotation.random(n, random_state=3)
    b = Rotation.from_rotvec(rng.normal(0, 0.2, (n, 3))) * a
    q = np.ascontiguousarray(a.as_quat()[:, [3, 0, 1, 2]])
    q = np.where(q[:, :1] < 0, -q, q)
    qc = np.ascontiguousarray(b.as_quat()[:, [3, 0, 1, 2]])
    qc[:5] = q[:5]  # zero error
    w = rng.normal(0, 0.05, (n, 3))
    prev = rng.uniform(-0.12, 0.12, (n, 2))
    args = (0.7, 0.6, np.radians(6.0), np.radians(20.0), 1 / 60)
    e, g, sat = np.zeros((n, 3)), np.zeros((n, 2)), np.zeros(n, dtype=np.int32)
    rel = rng.normal(0, 0.02, (n, 2))  # a load-relief term (issue 28)
    rel[:5] = 0.0
    _probe_control(q, qc, w, prev, *args, rel, e, g, sat)
    e_ref = rg.attitude_error_body(q, qc)
    g_ref, sat_ref = rg.tvc_command(e_ref, w, prev, *args, rel)  # w plays the body rate w_B
    assert np.allclose(e, e_ref, rtol=RTOL, atol=1e-15)
    assert np.allclose(g, g_ref, rtol=RTOL, atol=1e-15)
    assert np.array_equal(sat.astype(bool), sat_ref)
    assert sat_ref.any() and not sat_ref.all()
