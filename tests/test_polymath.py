"""The polynomial transcendentals of kernels/polymath.py against numpy's libm (issue 29).

10^6 points per function over its documented range (uniform, plus log-uniform magnitudes where
the range spans decades); the error in units in the last place of numpy's result is asserted
at the bound the module's docstring states.
"""

import numpy as np
import pytest
import taichi as ti

N = 1_000_000


@pytest.fixture(scope="module")
def poly(ti_cpu):
    from taichi_launch.kernels import polymath as pm

    @ti.kernel
    def run(x: ti.types.ndarray(), y: ti.types.ndarray(), out: ti.types.ndarray(), which: ti.i32):
        for i in range(x.shape[0]):
            v = 0.0
            if which == 0:
                v = pm.poly_exp(x[i])
            elif which == 1:
                v = pm.poly_log(x[i])
            elif which == 2:
                v = pm.poly_sin(x[i])
            elif which == 3:
                v = pm.poly_cos(x[i])
            elif which == 4:
                v = pm.poly_atan2(y[i], x[i])
            else:
                v = pm.poly_acos(x[i])
            out[i] = v

    names = ["exp", "log", "sin", "cos", "atan2", "acos"]

    def call(name, x, y=None):
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.zeros_like(x) if y is None else np.ascontiguousarray(y, dtype=np.float64)
        out = np.empty_like(x)
        run(x, y, out, names.index(name))
        return out

    return call


def ulp_error(got, ref):
    """|got - ref| in units of the spacing of doubles at |ref|, for normal ref. Both are scaled
    by 2^600 (exact) where |ref| < 2^-400: Taichi's CPU runtime sets flush-to-zero in this
    process, so numpy's spacing of a number near the bottom of the normal range (a subnormal)
    would read 0."""
    scale = np.where(np.abs(ref) < 2.0**-400, 2.0**600, 1.0)
    return np.abs(got * scale - ref * scale) / np.spacing(np.abs(ref * scale))


def _mixed(rng, lo, hi, n=N):
    """Half uniform on [lo, hi], half log-uniform magnitudes in [1e-12, max|lo|,|hi|] with signs in range."""
    u = rng.uniform(lo, hi, n // 2)
    top = max(abs(lo), abs(hi))
    mag = 10.0 ** rng.uniform(-12.0, np.log10(top), n - n // 2)
    sgn = rng.choice([-1.0, 1.0], mag.size) if lo < 0 else np.ones(mag.size)
    return np.concatenate([u, np.clip(sgn * mag, lo, hi)])


def test_exp(poly, rng):
    x = _mixed(rng, -708.0, 709.0)
    err = ulp_error(poly("exp", x), np.exp(x))
    assert err.max() <= 1.0, err.max()
    # IEEE limits: overflow to inf, underflow to 0, NaN through
    edge = poly("exp", np.array([710.0, -746.0, -1500.0, 1500.0, np.nan, 0.0]))
    assert edge[0] == np.inf and edge[1] == 0.0 and edge[2] == 0.0 and edge[3] == np.inf
    assert np.isnan(edge[4]) and edge[5] == 1.0


def test_log(poly, rng):
    x = np.concatenate([10.0 ** rng.uniform(-300.0, 300.0, N // 2), rng.uniform(0.5, 2.0, N - N // 2)])
    err = ulp_error(poly("log", x), np.log(x))
    assert err.max() <= 1.0, err.max()
    edge = poly("log", np.array([0.0, -1.0, 1.0]))
    assert edge[0] == -np.inf and np.isnan(edge[1]) and edge[2] == 0.0


@pytest.mark.parametrize("name", ["sin", "cos"])
def test_sin_cos(poly, rng, name):
    x = np.concatenate([_mixed(rng, -1e5, 1e5, N // 2), rng.uniform(-2 * np.pi, 2 * np.pi, N - N // 2)])
    got, ref = poly(name, x), getattr(np, name)(x)
    err = ulp_error(got, ref)
    assert err.max() <= 1.0, (err.max(), x[err.argmax()])


def test_atan2(poly, rng):
    y = _mixed(rng, -1e3, 1e3)
    x = rng.permutation(_mixed(rng, -1e3, 1e3))
    err = ulp_error(poly("atan2", x, y), np.arctan2(y, x))
    assert err.max() <= 2.0, err.max()
    # axes and the octant boundaries
    yy = np.array([0.0, 1.0, 0.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.0])
    xx = np.array([1.0, 0.0, -1.0, 0.0, 1.0, 1.0, -1.0, -1.0, 0.0])
    np.testing.assert_array_max_ulp(poly("atan2", xx, yy), np.arctan2(yy, xx), maxulp=2)


def test_acos(poly, rng):
    x = np.concatenate([rng.uniform(-1.0, 1.0, N // 2), 1.0 - 10.0 ** rng.uniform(-16.0, 0.0, N - N // 2)])
    got, ref = poly("acos", x), np.arccos(x)
    err = ulp_error(got, ref)
    near_one = ref < 1e-4
    assert err[~near_one].max() <= 2.0, err[~near_one].max()
    assert np.abs(got - ref)[near_one].max() <= 1e-16
    assert poly("acos", np.array([1.0]))[0] == 0.0


def test_math_mode_choice(monkeypatch):
    from taichi_launch.kernels import runtime

    monkeypatch.delenv("TL_KERNEL_MATH", raising=False)
    assert runtime.math_mode("cpu") == "libm" and runtime.math_mode("cuda") == "libm"
    assert runtime.math_mode("vulkan") == "poly" and runtime.math_mode("metal") == "poly"
    assert runtime.math_mode("cpu", "poly") == "poly"
    monkeypatch.setenv("TL_KERNEL_MATH", "poly")
    assert runtime.math_mode("cpu") == "poly"
    with pytest.raises(ValueError, match="unknown kernel math 'fast'"):
        runtime.math_mode("cpu", "fast")
    with pytest.raises(ValueError, match="vulkan backend has no float64 libm"):
        runtime.math_mode("vulkan", "libm")


def test_gpu_takes_the_math_of_the_arch_taichi_chose(monkeypatch):
    """init("gpu") runs on whatever Taichi chose; the math mode (and the SPIR-V workarounds)
    follow that arch: poly where "gpu" became vulkan, an explicit libm there refused."""
    from taichi_launch.kernels import runtime

    monkeypatch.delenv("TL_KERNEL_MATH", raising=False)
    assert runtime.resolved_arch("gpu", "vulkan") == "vulkan" and runtime.resolved_arch("gpu", "cuda") == "cuda"
    assert runtime.resolved_arch("cpu", "x64") == "cpu" and runtime.resolved_arch("vulkan", "vulkan") == "vulkan"
    assert runtime.math_mode(runtime.resolved_arch("gpu", "vulkan")) == "poly"
    assert runtime.math_mode(runtime.resolved_arch("gpu", "cuda")) == "libm"
    with pytest.raises(ValueError, match="vulkan backend has no float64 libm"):
        runtime.math_mode(runtime.resolved_arch("gpu", "vulkan"), "libm")


def test_a_stale_cache_lock_is_removed_and_a_fresh_one_kept(tmp_path, monkeypatch):
    """Taichi's offline-cache lock left by a killed process (older than STALE_LOCK_S) is removed
    before the next run; a lock of a run writing its cache now is left alone."""
    import os

    from taichi_launch.kernels import runtime

    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path))
    lock = tmp_path / "ticache.lock"
    lock.write_text("")
    assert not runtime.clear_stale_cache_lock() and lock.exists()
    old = lock.stat().st_mtime - runtime.STALE_LOCK_S - 1.0
    os.utime(lock, (old, old))
    assert runtime.clear_stale_cache_lock() and not lock.exists()
    assert not runtime.clear_stale_cache_lock()  # none there: nothing to do
