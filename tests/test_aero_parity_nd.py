"""Parity of the issue-13 aero @ti.funcs with their numpy twins (probe kernels, Taichi CPU f64):
roll_angle, flow_variables, local_airflow, body_coefficients (body, wind, missile),
rate_damping and model_loads on the shipped sounding rocket and on a random 4-D model with
Mach bands, a local flow and every convention, inside, on and outside the grids."""

import itertools

import numpy as np
import taichi as ti
from conftest import DATA

from taichi_launch.inputs.vehicle_toml import load_vehicle
from taichi_launch.kernels import aero as ka
from taichi_launch.reference import aero as ra

F1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
I1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
V3 = ti.types.ndarray(dtype=ti.math.vec3, ndim=1)
V6 = ti.types.ndarray(dtype=ka.vec6, ndim=1)
RTOL = 1e-13


@ti.kernel
def probe_flow(v: V3, w: V3, r: V3, rcm: V3, a: F1, h: F1, phi: F1, V: F1, x: V6, loc: V3):
    for i in range(v.shape[0]):
        phi[i] = ka.roll_angle(v[i])
        s, xx = ka.flow_variables(v[i], a[i], h[i])
        V[i], x[i] = s, xx
        loc[i] = ka.local_airflow(v[i], w[i], r[i], rcm[i])


@ti.kernel
def probe_body(C: V6, alpha: F1, beta: F1, phi: F1, out_b: V6, out_w: V6, out_m: V6):
    for i in range(C.shape[0]):
        out_b[i] = ka.body_coefficients(C[i], "body", alpha[i], beta[i], phi[i])
        out_w[i] = ka.body_coefficients(C[i], "wind", alpha[i], beta[i], phi[i])
        out_m[i] = ka.body_coefficients(C[i], "missile", alpha[i], beta[i], phi[i])


@ti.kernel
def probe_damping(D: V3, w: V3, V: F1, l_ref: ti.f64, out: V3):
    for i in range(D.shape[0]):
        out[i] = ka.rate_damping(D[i], w[i], V[i], l_ref)


def _close(a, b, rtol=RTOL, atol=0.0):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol)


def _flows(rng, n):
    v = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-2, 3, (n, 1))
    edge = np.array([p for p in itertools.product([-1.0, 0.0, 1.0], repeat=3)])
    v[: len(edge)] = edge * 30.0  # includes V = 0 and the axis flows
    return v


def test_flow_functions_parity(ti_cpu, rng):
    n = 500
    v, w, r, rcm = _flows(rng, n), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    a, h = rng.uniform(280, 340, n), rng.uniform(0, 5e4, n)
    out = [np.zeros(n), np.zeros(n), np.zeros((n, 6)), np.zeros((n, 3))]
    probe_flow(v, w, r, rcm, a, h, *out)
    _close(out[0], ra.roll_angle(v), atol=1e-15)
    V, x = ra.flow_variables(v, a, h)
    _close(out[1], V)
    _close(out[2], x, atol=1e-15)
    _close(out[3], ra.local_airflow(v, w, r, rcm), atol=1e-13)


def test_body_coefficients_and_damping_parity(ti_cpu, rng):
    n = 500
    C = rng.normal(size=(n, 6))
    v = _flows(rng, n)
    _, al, be, _ = ra.aero_angles(v)
    phi = ra.roll_angle(v)
    outs = [np.zeros((n, 6)) for _ in range(3)]
    probe_body(C, al, be, phi, *outs)
    for o, axes in zip(outs, ("body", "wind", "missile")):
        _close(o, ra.body_coefficients(C, axes, al, be, phi), atol=1e-15)
    D, w = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    V = np.abs(rng.normal(size=n)) * 100
    V[:10] = 0.0
    out = np.zeros((n, 3))
    probe_damping(D, w, V, 2.5, out)
    _close(out, ra.rate_damping(D, w, V, 2.5), atol=1e-300)


def _probe_model(contributions):
    """A probe kernel for model_loads of one built model (compiled per model)."""
    m = ra.build_model(contributions)
    names = tuple(m.constants)
    spec = ra.resolve(m.spec, names)
    consts = np.fromiter(m.constants.values(), float)
    axes, values = ka.model_fields(m)
    c = ka.Constants(consts)

    @ti.kernel
    def probe(v: V3, w: V3, a: F1, rho: F1, h: F1, rcm: V3, cx: F1, cn: F1, F: V3, M: V3, mask: I1):
        for i in range(v.shape[0]):
            f, mm, k = ka.model_loads(spec, axes, values, c, v[i], w[i], a[i], rho[i], h[i], rcm[i], cx[i], cn[i], 1, i)
            F[i], M[i], mask[i] = f, mm, k

    def both(v, w, a, rho, h, rcm, cx, cn):
        n = len(v)
        F, M, mask = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n, dtype=np.int32)
        probe(v, w, a, rho, h, rcm, cx, cn, F, M, mask)
        ref = ra.model_loads(
            spec, m.axes_tab, m.values, consts, v, w, a, rho, h, rcm, cx, cn, np.ones(n, dtype=np.int64)
        )
        return (F, M, mask), ref

    return both


def _check_model(both, rng, n, v):
    w = rng.normal(size=(n, 3)) * 0.5
    a, rho = rng.uniform(280, 340, n), rng.uniform(0.01, 1.3, n)
    h = rng.uniform(-1e3, 6e4, n)
    rcm = np.stack([rng.uniform(0, 4, n), rng.normal(0, 0.01, n), rng.normal(0, 0.01, n)], 1)
    cx, cn = rng.uniform(0.8, 1.2, n), rng.uniform(0.8, 1.2, n)
    (F, M, mask), (Fr, Mr, maskr) = both(v, w, a, rho, h, rcm, cx, cn)
    sF = np.abs(Fr).max(axis=1, keepdims=True)
    sM = np.abs(Mr).max(axis=1, keepdims=True)
    assert np.all(np.abs(F - Fr) <= 1e-12 * sF + 1e-300), np.abs(F - Fr).max()
    assert np.all(np.abs(M - Mr) <= 1e-12 * sM + 1e-300), np.abs(M - Mr).max()
    np.testing.assert_array_equal(mask, maskr)
    return maskr


def test_model_loads_parity_sounding_rocket(ti_cpu, rng):
    v = load_vehicle(DATA / "vehicles" / "sounding_rocket.toml")
    both = _probe_model(v.aero_contributions)
    n = 3000
    vel = _flows(rng, n) * rng.uniform(1, 8, (n, 1))  # up to Mach ~ 10: the Mach clamp
    mask = _check_model(both, rng, n, vel)
    assert (mask == 1).any() and (mask == 0).any()


def _write(path, cols, names, rng):
    grid = list(itertools.product(*[range(len(g)) for g in cols.values()]))
    lines = [",".join(list(cols) + names)]
    for idx in grid:
        lines.append(
            ",".join(
                [repr(float(g[i])) for g, i in zip(cols.values(), idx)]
                + [repr(float(x)) for x in rng.normal(size=len(names))]
            )
        )
    path.write_text("\n".join(lines) + "\n")


def test_model_loads_parity_random_4d_model(ti_cpu, rng, tmp_path):
    _write(
        tmp_path / "a.csv",
        {
            "mach": [0, 0.8, 1.2, 3],
            "alpha_deg": [-20, -2, 0, 5, 20],
            "beta_deg": [-10, 0, 10],
            "altitude_m": [0, 1e4, 5e4],
        },
        ["cx", "cy", "cz", "cl", "cm", "cn", "clp", "cmq", "cnr"],
        rng,
    )
    _write(
        tmp_path / "b.csv",
        {"mach": [0.0, 2.0, 5.0], "alpha_tot_deg": [0, 4, 10, 30, 90, 180], "phi_a_deg": [-180, -45, 0, 45, 180]},
        ["ca", "cy", "cn", "cl", "cm", "cyaw"],
        rng,
    )
    _write(tmp_path / "c.csv", {"mach": [0.0, 0.9, 2.0]}, ["cd", "cy", "clift", "cmq"], rng)
    (tmp_path / "v.toml").write_text(
        """
[vehicle]
reference_length_m = 2.0
reference_radius_m = 0.2
moment_reference_point_m = [3.0, 0.0, 0.0]
[[aero]]
name = "nd4"
table = "a.csv"
mach_bands = [0.9, 1.5]
band_scale = { cz = [0.9, 1.3, 1.1], cmq = [1.0, 2.0, 1.5] }
coefficient_scale = { cx = 1.1 }
scale = 0.95
[[aero]]
name = "mis"
axes = "missile"
table = "b.csv"
moment_reference_point_m = [0.5, 0.05, 0.0]
reference_area_m2 = 0.05
local_flow = true
[[aero]]
name = "w"
axes = "wind"
table = "c.csv"
reference_length_m = 0.4
[[body]]
mass_kg = 1.0
com_m = [0.0, 0.0, 0.0]
"""
    )
    v = load_vehicle(tmp_path / "v.toml")
    both = _probe_model(v.aero_contributions)
    n = 3000
    vel = _flows(rng, n) * rng.uniform(1, 4, (n, 1))
    mask = _check_model(both, rng, n, vel)
    assert len(np.unique(mask)) > 4  # several variables clamp, alone and together


def test_constants_reader_reads_positions(ti_cpu):
    c = ka.Constants(np.array([1.5, -2.0, 3.25]))

    @ti.kernel
    def read(out: F1):
        out[0] = c.mck(0, 2)
        out[1] = c.mck(7, 0)

    out = np.zeros(2)
    read(out)
    np.testing.assert_array_equal(out, [3.25, 1.5])
