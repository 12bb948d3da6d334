"""Counter-based random numbers: Philox4x32-10, uniforms, Box-Muller, turbulence normals.

The turbulence noise of the thesis (eq. 5.35: three standard normals per step, drawn in the
thesis from a Mersenne Twister) is produced here by the counter-based generator
Philox4x32-10 (Salmon, Moraes, Dror, Shaw, "Parallel random numbers: as easy as 1, 2, 3",
SC11, 2011; the Random123 library). A block of four 32-bit words is a pure function of a
128-bit counter and a 64-bit key, so the normals of member m at step k are a pure function
of (seed_m, k): a member replays alone, the numpy reference and the Taichi kernel draw
identical numbers, and nothing depends on batch size, thread count or worker count.

Conventions (design.md, "Random numbers"):

* key = the member's 64-bit turbulence seed as two uint32 words (low word first);
* counter = (k, stream, 0, 0), stream 0 for turbulence, k = step index;
* uniforms u = (x + 0.5) * 2^-32, strictly inside (0, 1);
* two Box-Muller pairs give four normals; eta_u, eta_v, eta_w are the first three.
"""

from __future__ import annotations

import numpy as np

from taichi_launch.reference.quaternion import stack_last

__all__ = ["philox4x32_10", "uniforms", "box_muller", "turbulence_normals"]

#: Philox4x32 round multipliers (Salmon et al. 2011, Table 2; Random123 ``philox.h``).
PHILOX_M0 = 0xD2511F53
PHILOX_M1 = 0xCD9E8D57
#: Weyl-sequence key increments ("bump key"): golden ratio and sqrt(3) - 1, 32-bit.
PHILOX_W0 = 0x9E3779B9
PHILOX_W1 = 0xBB67AE85
PHILOX_ROUNDS = 10
#: Counter word 1 for the turbulence stream.
TURBULENCE_STREAM = 0

_MASK32 = np.uint64(0xFFFFFFFF)
_SHIFT32 = np.uint64(32)


def _mulhilo(a, b):
    """hi and lo 32-bit words of the 64-bit product of two uint32 arrays (as uint64 arrays)."""
    prod = np.asarray(a, dtype=np.uint64) * np.uint64(b)
    return prod >> _SHIFT32, prod & _MASK32


def philox4x32_10(ctr, key):
    """Philox4x32-10 block function (Random123): four uint32 words from counter and key.

    ctr: (N, 4) uint32 counter words; key: (N, 2) uint32 key words. Returns (N, 4) uint32.
    One round maps (c0, c1, c2, c3) with key (k0, k1) to
    (hi(M1 c2) ^ c1 ^ k0, lo(M1 c2), hi(M0 c0) ^ c3 ^ k1, lo(M0 c0)); between rounds the key
    is bumped by (W0, W1) modulo 2^32. Ten rounds, the first with the key as given.
    Products are formed in uint64 and split into hi/lo words; all arithmetic is modulo 2^32.
    """
    ctr = np.asarray(ctr)
    key = np.asarray(key)
    if ctr.dtype != np.uint32 or key.dtype != np.uint32:
        raise ValueError(f"philox4x32_10: ctr and key must be uint32 arrays, got {ctr.dtype} and {key.dtype}")
    if ctr.shape[-1:] != (4,) or key.shape[-1:] != (2,):
        raise ValueError(f"philox4x32_10: expected ctr (N, 4) and key (N, 2), got {ctr.shape} and {key.shape}")
    c0, c1, c2, c3 = (ctr[..., i].astype(np.uint64) for i in range(4))
    k0, k1 = (key[..., i].astype(np.uint64) for i in range(2))
    for rnd in range(PHILOX_ROUNDS):
        if rnd > 0:
            k0 = (k0 + np.uint64(PHILOX_W0)) & _MASK32
            k1 = (k1 + np.uint64(PHILOX_W1)) & _MASK32
        hi0, lo0 = _mulhilo(c0, PHILOX_M0)
        hi1, lo1 = _mulhilo(c2, PHILOX_M1)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    out = np.empty(c0.shape + (4,), dtype=np.uint32)
    out[..., 0], out[..., 1], out[..., 2], out[..., 3] = c0, c1, c2, c3
    return out


def uniforms(x):
    """Uniforms in the open interval (0, 1) from uint32 words: u = (x + 0.5) * 2^-32.

    x: uint32 array of any shape (typically (N, 4)). Returns float64 of the same shape;
    the smallest value is 2^-33 and the largest 1 - 2^-33, both exact in float64, so
    log(u) and log(1 - u) are finite.
    """
    return (np.asarray(x, dtype=np.float64) + 0.5) * 2.0**-32


def box_muller(u):
    """Four standard normals from four uniforms in (0, 1) (two Box-Muller pairs).

    u: (N, 4) float64 in (0, 1). Returns (N, 4) float64
    z0 = rho0 cos(2 pi u1), z1 = rho0 sin(2 pi u1), z2 = rho2 cos(2 pi u3), z3 = rho2 sin(2 pi u3)
    with rho0 = sqrt(-2 ln u0), rho2 = sqrt(-2 ln u2).
    """
    u = np.asarray(u, dtype=np.float64)
    rho01 = np.sqrt(-2.0 * np.log(u[..., 0]))
    rho23 = np.sqrt(-2.0 * np.log(u[..., 2]))
    th01 = 2.0 * np.pi * u[..., 1]
    th23 = 2.0 * np.pi * u[..., 3]
    return stack_last(rho01 * np.cos(th01), rho01 * np.sin(th01), rho23 * np.cos(th23), rho23 * np.sin(th23))


def _seed_key(seed):
    """(N,) uint64 seeds -> (N, 2) uint32 key words (low 32 bits, high 32 bits)."""
    seed = np.asarray(seed)
    if seed.dtype != np.uint64:
        if not np.issubdtype(seed.dtype, np.integer) or np.any(seed < 0):
            raise ValueError(f"turbulence_normals: seed must be non-negative integers (uint64), got dtype {seed.dtype}")
        seed = seed.astype(np.uint64)
    key = np.empty(seed.shape + (2,), dtype=np.uint32)
    key[..., 0] = seed & _MASK32
    key[..., 1] = seed >> _SHIFT32
    return key


def turbulence_normals(seed, k):
    """The step's three turbulence normals eta_u, eta_v, eta_w (eq. 5.35) of each member.

    seed: (N,) uint64 turbulence seed per member (non-negative integers are accepted and
    converted). k: step index, int or (N,) ints, 0 <= k < 2^32. Returns (N, 3) float64
    standard normals: the first three of box_muller(uniforms(philox4x32_10(
    ctr = (k, TURBULENCE_STREAM, 0, 0), key = (seed & 0xFFFFFFFF, seed >> 32)))).
    """
    key = _seed_key(seed)
    k = np.asarray(k)
    if not np.issubdtype(k.dtype, np.integer) or ((k < 0) | (k > 0xFFFFFFFF)).any():
        raise ValueError(f"turbulence_normals: k must be integers in [0, 2^32), got {k!r}")
    n = key.shape[:-1]
    ctr = np.zeros(n + (4,), dtype=np.uint32)
    ctr[..., 0] = k
    ctr[..., 1] = TURBULENCE_STREAM
    return box_muller(uniforms(philox4x32_10(ctr, key)))[..., :3]
