"""Transcendental functions for the kernels: the host's libm, or branch-free polynomials (issue 29).

Every kernel module calls ``polymath.sin`` / ``cos`` / ``exp`` / ``log`` / ``atan2`` / ``acos``
instead of ``ti.sin`` ...; which code they compile to is chosen once, at compile time
(``ti.static`` on :data:`MODE`, set by ``runtime.init(math=...)`` before the first kernel):

- ``"libm"`` (default on cpu and cuda): Taichi's own functions, i.e. LLVM's calls to the
  platform's libm (CPU) or libdevice (CUDA);
- ``"poly"`` (forced on vulkan, metal and opengl, whose code generators reject float64
  sin, cos, exp, log, atan2 and acos; optional on cpu): the functions below, written with
  float64 arithmetic, ``ti.floor``, ``ti.sqrt``, bit casts and ``ti.select`` only: no call,
  no branch (so that LLVM's SLP vectoriser may keep lanes of members in one register).

The numpy twin keeps numpy's libm: the kernel-vs-numpy parity tests hold at 1e-9 either way.

Accuracy of the polynomials (``tests/test_polymath.py``: 10^6 points each against numpy,
error in units of the last place of the correctly rounded result, asserted there):

=========  ===========================================  ==============
function   documented range                             asserted ulp
=========  ===========================================  ==============
exp        -708 <= x <= 709                             <= 1
log        0 < x < inf, normal numbers                  <= 1
sin, cos   |x| <= 1e5                                   <= 1
atan2      finite y, x                                  <= 2
acos       -1 <= x <= 1                                 <= 2
=========  ===========================================  ==============

Method: Cody-Waite range reduction with split constants (fdlibm's ln2 and pi/2 splits), then
Taylor polynomials in Horner form, of a degree whose truncation error is below 1e-17 relative
on the reduced range, evaluated in fdlibm's forms that carry the leading term's rounding error
(e_log.c, k_sin.c, k_cos.c); the power of two by building the exponent bits; atan by two reductions to
|u| <= tan(pi/16). Outside the documented ranges the results are not promised (exp saturates to
inf / 0 as IEEE does; log of a negative number is NaN, of 0 is -inf).
"""

import taichi as ti

__all__ = ["MODE", "MODES", "sin", "cos", "exp", "log", "atan2", "acos"]

#: The choices of :data:`MODE`.
MODES = ("libm", "poly")
#: Which code the kernels compile to (read at compile time; set by ``runtime.init``).
MODE = "libm"

_LOG2E = 1.44269504088896338700e00
# fdlibm's split of ln 2: _LN2_HI has 32 trailing zero bits, so k * _LN2_HI is exact for |k| < 2^20.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
# fdlibm's split of pi/2: _PIO2_1 has 33 bits, so k * _PIO2_1 is exact for |k| < 2^20.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_1T = 6.07710050650619224932e-11  # pi/2 - _PIO2_1
_TWO_OVER_PI = 6.36619772367581382433e-01
_PI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16
_PIO2 = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676588613e-17
_PIO8 = 3.92699081698724139500e-01
_TAN_PIO8 = 4.14213562373095048802e-01  # sqrt(2) - 1
_TAN_PIO16 = 1.98912367379658006911e-01
_TAN_3PIO16 = 6.68178637919298919998e-01
_SQRT2 = 1.41421356237309504880e00


def _factorials(n: int) -> list[float]:
    out, f = [], 1.0
    for i in range(n + 1):
        f = f * i if i > 0 else 1.0
        out.append(1.0 / f)
    return out


_INV_FACT = _factorials(20)
# Horner coefficients (highest power first) of the truncated Taylor series, on z = r^2 for sin/cos.
_EXP_C = [_INV_FACT[i] for i in range(13, -1, -1)]  # sum_{i<=13} r^i / i!   (|r| <= ln2/2: 4e-18)
_SIN_S1 = -_INV_FACT[3]
_SIN_R = [(-1.0) ** j * _INV_FACT[2 * j + 1] for j in range(8, 1, -1)]  # x^5..x^17 terms over x^5
_COS_R = [(-1.0) ** j * _INV_FACT[2 * j] for j in range(9, 1, -1)]  # x^4..x^18 terms over x^4
_ATAN_C = [(-1.0) ** j / (2 * j + 1) for j in range(12, -1, -1)]  # u * P(z), up to u^25
_LOG_R = [2.0 / (2 * j + 1) for j in range(11, 0, -1)]  # R(z) / z, z^0..z^10


@ti.func
def _horner(c: ti.template(), z):
    """sum c[i] z^(n-1-i) for the Python list c (highest power first), unrolled."""
    acc = c[0] * z + c[1]
    for i in ti.static(range(2, len(c))):
        acc = acc * z + c[i]
    return acc


@ti.func
def _pow2(k):
    """2^k (f64) for an integer-valued f64 k in [-1022, 1023], from its exponent bits."""
    bits = ti.cast(ti.cast(k, ti.i64) + 1023, ti.u64) << ti.u64(52)
    return ti.bit_cast(bits, ti.f64)


@ti.func
def poly_exp(x: ti.f64) -> ti.f64:
    """e^x (f64): x = k ln2 + r, |r| <= ln2/2; e^r by its Taylor polynomial; 2^k in two halves
    (so that k up to 1024 and down to -1075, the subnormal results, need no branch)."""
    k = ti.floor(x * _LOG2E + 0.5)
    k = ti.min(ti.max(k, -2000.0), 2000.0)  # beyond, the result is 0 or inf either way
    r = (x - k * _LN2_HI) - k * _LN2_LO
    p = _horner(_EXP_C, r)
    k1 = ti.floor(k * 0.5)
    return p * _pow2(k1) * _pow2(k - k1)


@ti.func
def poly_log(x: ti.f64) -> ti.f64:
    """ln x (f64) for a positive normal x (fdlibm's e_log.c scheme, Taylor coefficients):
    x = (1 + f) 2^e with 1 + f in [sqrt(1/2), sqrt(2)), s = f / (2 + f), |s| <= 0.1716,
    ln(1 + f) = f - (f^2/2 - s (f^2/2 + R(s^2))), R(z) = sum_{j>=1} 2 z^j / (2j + 1) to z^11."""
    bits = ti.bit_cast(x, ti.u64)
    e = ti.cast(ti.cast(bits >> ti.u64(52), ti.i64) - 1023, ti.f64)
    m = ti.bit_cast((bits & ti.u64(0x000FFFFFFFFFFFFF)) | ti.u64(0x3FF0000000000000), ti.f64)
    big = m > _SQRT2
    m = ti.select(big, m * 0.5, m)
    e = ti.select(big, e + 1.0, e)
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    R = z * _horner(_LOG_R, z)
    hfsq = 0.5 * f * f
    res = e * _LN2_HI - ((hfsq - (s * (hfsq + R) + e * _LN2_LO)) - f)
    nan = ti.bit_cast(ti.u64(0x7FF8000000000000), ti.f64)
    ninf = ti.bit_cast(ti.u64(0xFFF0000000000000), ti.f64)
    return ti.select(x > 0.0, res, ti.select(x == 0.0, ninf, nan))


@ti.func
def _reduce_pio2(x: ti.f64):
    """x = k pi/2 + (y0 + y1) with |y0| <= pi/4 for |x| < 2^19 pi/2 (fdlibm's medium-size
    reduction: k pi/2 in three exact 33-bit parts, the remainder carried in two doubles y0 + y1);
    returns y0, y1 (f64) and k mod 4 (i32)."""
    k = ti.floor(x * _TWO_OVER_PI + 0.5)
    r = x - k * _PIO2_1  # exact
    w = k * _PIO2_1T
    y0 = r - w
    y1 = (r - y0) - w
    return y0, y1, ti.cast(k, ti.i32) & 3


@ti.func
def _sin_reduced(x: ti.f64, y: ti.f64) -> ti.f64:
    """sin(x + y), |x| <= pi/4, |y| <= ulp(x)/2 (fdlibm k_sin.c's form, Taylor to x^17)."""
    z = x * x
    v = z * x
    r = _horner(_SIN_R, z)
    return x - ((z * (0.5 * y - v * r) - y) - v * _SIN_S1)


@ti.func
def _cos_reduced(x: ti.f64, y: ti.f64) -> ti.f64:
    """cos(x + y), |x| <= pi/4 (fdlibm k_cos.c's form: w = 1 - z/2 and its rounding error
    carried, Taylor to x^18)."""
    z = x * x
    r = z * z * _horner(_COS_R, z)
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (r - x * y))


@ti.func
def poly_sin(x: ti.f64) -> ti.f64:
    """sin x (f64), |x| <= 1e5: sin or cos of the reduced argument by quadrant."""
    y0, y1, n = _reduce_pio2(x)
    s = _sin_reduced(y0, y1)
    c = _cos_reduced(y0, y1)
    return ti.select(n == 0, s, ti.select(n == 1, c, ti.select(n == 2, -s, -c)))


@ti.func
def poly_cos(x: ti.f64) -> ti.f64:
    """cos x (f64), |x| <= 1e5."""
    y0, y1, n = _reduce_pio2(x)
    s = _sin_reduced(y0, y1)
    c = _cos_reduced(y0, y1)
    return ti.select(n == 0, c, ti.select(n == 1, -s, ti.select(n == 2, -c, s)))


@ti.func
def poly_atan2(y: ti.f64, x: ti.f64) -> ti.f64:
    """atan2(y, x) (f64) in [-pi, pi]: t = min/max of |y|, |x| in [0, 1], reduced by
    atan t = j pi/8 + atan((t - tan(j pi/8)) / (1 + t tan(j pi/8))), j in {0, 1, 2}, to
    |u| <= tan(pi/16); then the octant, the half plane and y's sign bit. (0, 0) gives 0."""
    ax = ti.abs(x)
    ay = ti.abs(y)
    mx = ti.max(ax, ay)
    t = ti.select(mx > 0.0, ti.min(ax, ay) / ti.select(mx > 0.0, mx, 1.0), 0.0)
    j = ti.select(t <= _TAN_PIO16, 0.0, ti.select(t <= _TAN_3PIO16, 1.0, 2.0))
    tc = ti.select(j == 0.0, 0.0, ti.select(j == 1.0, _TAN_PIO8, 1.0))
    u = (t - tc) / (1.0 + t * tc)
    a = j * _PIO8 + u * _horner(_ATAN_C, u * u)
    a = ti.select(ay > ax, (_PIO2 - a) + _PIO2_LO, a)
    a = ti.select(x < 0.0, (_PI - a) + _PI_LO, a)
    neg = (ti.bit_cast(y, ti.u64) >> ti.u64(63)) == ti.u64(1)
    return ti.select(neg, -a, a)


@ti.func
def poly_acos(x: ti.f64) -> ti.f64:
    """acos x (f64), |x| <= 1, as atan2(sqrt((1 - x)(1 + x)), x) (no cancellation near |x| = 1)."""
    return poly_atan2(ti.sqrt((1.0 - x) * (1.0 + x)), x)


@ti.func
def exp(x):
    """e^x: libm or :func:`poly_exp` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_exp(x)
    else:
        return ti.exp(x)


@ti.func
def log(x):
    """ln x: libm or :func:`poly_log` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_log(x)
    else:
        return ti.log(x)


@ti.func
def sin(x):
    """sin x: libm or :func:`poly_sin` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_sin(x)
    else:
        return ti.sin(x)


@ti.func
def cos(x):
    """cos x: libm or :func:`poly_cos` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_cos(x)
    else:
        return ti.cos(x)


@ti.func
def atan2(y, x):
    """atan2(y, x): libm or :func:`poly_atan2` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_atan2(y, x)
    else:
        return ti.atan2(y, x)


@ti.func
def acos(x):
    """acos x: libm or :func:`poly_acos` by :data:`MODE`."""
    if ti.static(MODE == "poly"):
        return poly_acos(x)
    else:
        return ti.acos(x)
