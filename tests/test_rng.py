"""Truth tests of taichi_launch.reference.rng: Random123 known answers and normal statistics.

References nobody here wrote: the published Philox4x32-10 known-answer vectors of
Random123, scipy.stats (Kolmogorov-Smirnov vs the standard normal), exact rational
arithmetic (fractions) and the Box-Muller identities.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.stats

from taichi_launch.reference.rng import box_muller, philox4x32_10, turbulence_normals, uniforms

# Random123 known-answer vectors, the three "philox4x32 10" lines of tests/kat_vectors
# (format: name rounds ctr[0..3] key[0..1]   expected[0..3], hex 32-bit words).
# Quoted from D. E. Shaw Research's Random123-Boost, libs/random/test/test_philox.cpp
# (commit 916db91ae4c6fd8324ef054a518851321ab41f91, test_kat_philox4x32), whose comment
# says: "The KAT vectors are cut-and-pasted from the kat_vectors file in the original
# Random123 distribution". The same three lines appear in other independent copies of
# kat_vectors (e.g. E. Sarmas's philox.py test table, "copied verbatim from original source").
KAT_LINES = """
philox4x32 10 00000000 00000000 00000000 00000000 00000000 00000000   6627e8d5 e169c58d bc57ac4c 9b00dbd8
philox4x32 10 ffffffff ffffffff ffffffff ffffffff ffffffff ffffffff   408f276d 41c83b0e a20bc7c6 6d5451fd
philox4x32 10 243f6a88 85a308d3 13198a2e 03707344 a4093822 299f31d0   d16cfe09 94fdcceb 5001e420 24126ea1
"""


def kat_vectors():
    """(ctr (3, 4), key (3, 2), expected (3, 4)) uint32 arrays parsed from KAT_LINES."""
    rows = []
    for line in KAT_LINES.strip().splitlines():
        name, rounds, *words = line.split()
        assert (name, rounds) == ("philox4x32", "10")
        rows.append([int(w, 16) for w in words])
    a = np.array(rows, dtype=np.uint32)
    return a[:, 0:4], a[:, 4:6], a[:, 6:10]


def test_philox_known_answers():
    ctr, key, expected = kat_vectors()
    out = philox4x32_10(ctr, key)
    assert out.dtype == np.uint32 and out.shape == (3, 4)
    np.testing.assert_array_equal(out, expected)


def test_philox_rejects_wrong_dtype_and_shape():
    ctr, key, _ = kat_vectors()
    with pytest.raises(ValueError, match="uint32"):
        philox4x32_10(ctr.astype(np.int64), key)
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        philox4x32_10(ctr[:, :3], key)


def test_uniforms_exact_and_open_interval():
    x = np.array([0, 1, 2**31, 2**32 - 2, 2**32 - 1], dtype=np.uint32)
    u = uniforms(x)
    for xi, ui in zip(x, u):
        assert Fraction(ui) == (Fraction(int(xi)) + Fraction(1, 2)) / 2**32
    assert u[0] == 2.0**-33 and u[-1] == 1.0 - 2.0**-33
    assert np.all((u > 0.0) & (u < 1.0))


def test_box_muller_identities():
    """z0^2 + z1^2 = -2 ln u0 and atan2(z1, z0) = 2 pi u1 (mod 2 pi); likewise (z2, z3)."""
    u = np.random.default_rng(3).uniform(1e-12, 1.0, size=(1000, 4))
    z = box_muller(u)
    for i in (0, 2):
        np.testing.assert_allclose(z[:, i] ** 2 + z[:, i + 1] ** 2, -2.0 * np.log(u[:, i]), rtol=1e-13)
        ang = np.mod(np.arctan2(z[:, i + 1], z[:, i]), 2.0 * np.pi)
        d = np.angle(np.exp(1j * (ang - 2.0 * np.pi * u[:, i + 1])))
        assert np.max(np.abs(d)) < 1e-12


def test_turbulence_normals_layout_from_published_block():
    """seed 0, k 0 -> ctr = key = 0: the normals come from KAT line 1's output words."""
    words = [0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8]  # KAT line 1, expected
    u = [(w + 0.5) / 2**32 for w in words]
    rho = math.sqrt(-2.0 * math.log(u[0]))
    expected = [
        rho * math.cos(2 * math.pi * u[1]),
        rho * math.sin(2 * math.pi * u[1]),
        math.sqrt(-2.0 * math.log(u[2])) * math.cos(2 * math.pi * u[3]),
    ]
    got = turbulence_normals(np.zeros(1, dtype=np.uint64), 0)
    assert got.shape == (1, 3)
    np.testing.assert_allclose(got[0], expected, rtol=1e-14)


def test_seed_split_and_counter_words():
    """key = (seed low 32 bits, seed high 32 bits), ctr = (k, 0, 0, 0): checked word by word."""
    seed = 0x0123456789ABCDEF
    k = 4242
    ctr = np.array([[k, 0, 0, 0]], dtype=np.uint32)
    key = np.array([[seed % 2**32, seed // 2**32]], dtype=np.uint32)
    direct = box_muller(uniforms(philox4x32_10(ctr, key)))[:, :3]
    np.testing.assert_array_equal(turbulence_normals(np.array([seed], dtype=np.uint64), k), direct)
    # a per-member k array gives the same as the scalar
    np.testing.assert_array_equal(
        turbulence_normals(np.array([seed, seed], dtype=np.uint64), np.array([k, k])), np.vstack([direct, direct])
    )


@pytest.fixture(scope="module")
def draws():
    """10^6 normals: 1000 random 64-bit seeds x 334 steps x 3 components (flattened)."""
    seeds = np.random.default_rng(11).integers(0, 2**64, size=1000, dtype=np.uint64)
    k = np.arange(334)
    z = turbulence_normals(np.repeat(seeds, k.size), np.tile(k, seeds.size))
    return z.reshape(seeds.size, k.size, 3)


def test_normals_mean_variance_ks(draws):
    z = draws.ravel()
    n = z.size
    assert n >= 10**6
    assert abs(z.mean()) < 5.0 / math.sqrt(n)
    assert abs(z.var() - 1.0) < 5.0 * math.sqrt(2.0 / n)
    assert scipy.stats.kstest(z, scipy.stats.norm.cdf).pvalue > 1e-3
    for c in range(3):  # each of eta_u, eta_v, eta_w on its own
        assert scipy.stats.kstest(draws[..., c].ravel(), "norm").pvalue > 1e-3


def _assert_uncorrelated(a, b):
    r = np.corrcoef(a.ravel(), b.ravel())[0, 1]
    assert abs(r) < 5.0 / math.sqrt(a.size), r


def test_components_uncorrelated(draws):
    for i, j in ((0, 1), (0, 2), (1, 2)):
        _assert_uncorrelated(draws[..., i], draws[..., j])


def test_consecutive_steps_uncorrelated(draws):
    _assert_uncorrelated(draws[:, :-1, :], draws[:, 1:, :])


def test_neighbouring_seeds_uncorrelated():
    """Streams of seeds m and m + 1 (also across the 32-bit word boundary) are independent."""
    base = np.array([0, 1000, 2**32 - 1, 2**40 + 7], dtype=np.uint64)
    m = (base[None, :] + np.arange(200, dtype=np.uint64)[:, None]).ravel()
    k = np.arange(300)
    a = turbulence_normals(np.repeat(m, k.size), np.tile(k, m.size))
    b = turbulence_normals(np.repeat(m + np.uint64(1), k.size), np.tile(k, m.size))
    _assert_uncorrelated(a, b)
    for c in range(3):
        _assert_uncorrelated(a[:, c], b[:, c])


def test_pure_function_of_seed_and_step():
    """A member alone draws what it draws in a batch; the order of members does not matter."""
    seeds = np.random.default_rng(5).integers(0, 2**64, size=64, dtype=np.uint64)
    batch = turbulence_normals(seeds, 17)
    alone = turbulence_normals(seeds[23:24], 17)
    np.testing.assert_array_equal(alone[0], batch[23])
    perm = np.random.default_rng(6).permutation(seeds.size)
    np.testing.assert_array_equal(turbulence_normals(seeds[perm], 17), batch[perm])


def test_turbulence_normals_bad_input():
    with pytest.raises(ValueError, match="seed"):
        turbulence_normals(np.array([-1]), 0)
    with pytest.raises(ValueError, match="seed"):
        turbulence_normals(np.array([1.5]), 0)
    with pytest.raises(ValueError, match="k must"):
        turbulence_normals(np.array([1], dtype=np.uint64), -1)
    with pytest.raises(ValueError, match="k must"):
        turbulence_normals(np.array([1], dtype=np.uint64), 2**32)
