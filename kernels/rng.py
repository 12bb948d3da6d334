"""Taichi twin of ``taichi_launch.reference.rng``: Philox4x32-10 and the turbulence normals.

One member per call (``@ti.func``). Integer arithmetic is on ``ti.u32`` words with the
32 x 32 -> 64-bit products formed in ``ti.u64`` (so a backend needs 64-bit integers, as
CPU and CUDA have). The member's seed is passed as ONE ``ti.u64`` (argument ``seed``, as in
numpy) and split into the key words (low 32 bits, high 32 bits) here.
"""

import taichi as ti

from taichi_launch.kernels import polymath
from taichi_launch.reference.rng import PHILOX_M0, PHILOX_M1, PHILOX_ROUNDS, PHILOX_W0, PHILOX_W1, TURBULENCE_STREAM

__all__ = ["u32x4", "u32x2", "philox4x32_10", "uniforms", "box_muller", "turbulence_normals"]

#: Four and two uint32 words (counter / output block, key).
u32x4 = ti.types.vector(4, ti.u32)
u32x2 = ti.types.vector(2, ti.u32)

_MASK32 = 0xFFFFFFFF


@ti.func
def _mulhilo(a: ti.u32, m: ti.u32):
    """hi and lo 32-bit words of the 64-bit product a * m."""
    prod = ti.u64(a) * ti.u64(m)
    return ti.u32(prod >> ti.u64(32)), ti.u32(prod & ti.u64(_MASK32))


@ti.func
def philox4x32_10(ctr: u32x4, key: u32x2) -> u32x4:
    """Philox4x32-10 block (Random123) for one member: ctr 4 x u32, key 2 x u32 -> 4 x u32."""
    c = ctr
    k = key
    for rnd in ti.static(range(PHILOX_ROUNDS)):
        if ti.static(rnd > 0):
            k = u32x2(k[0] + ti.u32(PHILOX_W0), k[1] + ti.u32(PHILOX_W1))
        hi0, lo0 = _mulhilo(c[0], ti.u32(PHILOX_M0))
        hi1, lo1 = _mulhilo(c[2], ti.u32(PHILOX_M1))
        c = u32x4(hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0)
    return c


@ti.func
def uniforms(x: u32x4) -> ti.math.vec4:
    """(x + 0.5) * 2^-32 for each of the four words: uniforms in (0, 1), f64.

    Computed as f64(2 x + 1) * 2^-33: the odd integer 2 x + 1 < 2^33 is formed in u64 and
    converted exactly, then scaled by a power of two (exact). The value is the same as
    numpy's (x + 0.5) * 2^-32, bit for bit, and it has no floating-point addition that
    fast-math reassociation could fuse with the products that follow (2 pi u in box_muller).
    """
    odd = ti.cast(x, ti.u64) * ti.u64(2) + ti.u64(1)
    return ti.cast(odd, ti.f64) * (2.0**-33)


@ti.func
def box_muller(u: ti.math.vec4) -> ti.math.vec4:
    """Four standard normals from four uniforms in (0, 1): two Box-Muller pairs (u0, u1), (u2, u3)."""
    rho01 = ti.sqrt(-2.0 * polymath.log(u[0]))
    rho23 = ti.sqrt(-2.0 * polymath.log(u[2]))
    th01 = 2.0 * ti.math.pi * u[1]
    th23 = 2.0 * ti.math.pi * u[3]
    return ti.math.vec4(
        rho01 * polymath.cos(th01), rho01 * polymath.sin(th01), rho23 * polymath.cos(th23), rho23 * polymath.sin(th23)
    )


@ti.func
def turbulence_normals(seed: ti.u64, k: ti.i32) -> ti.math.vec3:
    """eta_u, eta_v, eta_w (eq. 5.35) of one member at step k: seed is one u64, k >= 0."""
    key = u32x2(ti.u32(seed & ti.u64(_MASK32)), ti.u32(seed >> ti.u64(32)))
    ctr = u32x4(ti.u32(k), ti.u32(TURBULENCE_STREAM), ti.u32(0), ti.u32(0))
    z = box_muller(uniforms(philox4x32_10(ctr, key)))
    return ti.math.vec3(z[0], z[1], z[2])
