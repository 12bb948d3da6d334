"""The one place where Taichi is initialised."""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import os
import textwrap
import warnings

import numpy as np
import taichi as ti

from taichi_launch.kernels import polymath

# The ensemble kernel reads declared record fields by name with getattr at compile time
# (kernels/simulation.py); Taichi warns about every such call although it is what we mean.
warnings.filterwarnings("ignore", message=r'.*Calling non-taichi function "getattr"', category=SyntaxWarning)

_FRONTEND_ENV = "TAICHI_LAUNCH_FRONTEND_MEMO"  # "0": Taichi's front end as shipped (for measurements)


def memoize_frontend() -> bool:
    """Memoise two pure steps of Taichi's Python front end that it repeats for every inlined
    call of a ``@ti.func`` (taichi 1.7): reading a function's source (``inspect.getsourcelines``,
    which tokenises the whole function again at each call site; then its lines' textwrap.fill
    and the text's dedent, :class:`MemoTextwrap`) and formatting the source
    position of each AST node (``ASTTransformerContext.get_pos_info``: a textwrap of the line and
    its caret hint, ~58,000 times for the ensemble kernel, for the debug info of error messages).
    The ~20,000 positions that are not repeats are formatted with :class:`FastWrapper`, which
    gives textwrap's lines at once for a line that fits.

    Both give the same string for the same function and node position in a process, so each is
    computed once, keyed on the function object and on (file, line offset, function name,
    indent, node class and position); the kernels, their IR and the offline-cache keys are
    unchanged (tests/test_runtime.py checks the strings against Taichi's own functions).
    Measured in docs/performance.md. Applied once, by :func:`init`; returns False (nothing
    patched) where Taichi's internals are not the ones this was written for, or where
    ``TAICHI_LAUNCH_FRONTEND_MEMO=0``.
    """
    if os.environ.get(_FRONTEND_ENV, "1") == "0":
        return False
    try:
        from taichi.lang import kernel_impl
        from taichi.lang.ast import ast_transformer_utils as atu
    except ImportError:  # pragma: no cover - another Taichi layout
        return False
    ctx = getattr(atu, "ASTTransformerContext", None)
    if getattr(kernel_impl, "_tl_memo", False):
        return True
    if ctx is None or not hasattr(ctx, "get_pos_info") or not hasattr(kernel_impl, "getsourcelines"):
        return False  # pragma: no cover
    kernel_impl.getsourcelines = _memo_by_object(kernel_impl.getsourcelines)
    kernel_impl.getsourcefile = _memo_by_object(kernel_impl.getsourcefile)
    ctx.get_pos_info = _memo_pos_info(ctx.get_pos_info)
    if getattr(atu, "TextWrapper", None) is textwrap.TextWrapper:
        atu.TextWrapper = FastWrapper
    if getattr(kernel_impl, "textwrap", None) is textwrap:
        kernel_impl.textwrap = MemoTextwrap
    kernel_impl._tl_memo = True
    return True


class MemoTextwrap:
    """The two textwrap functions that Taichi's ``_get_tree_and_ctx`` calls each time it inlines
    a ``@ti.func`` (taichi 1.7: ``textwrap.fill`` of every source line at width 9999, then
    ``textwrap.dedent`` of the function's text, ~1,550 times for the ensemble kernel: 0.7 s of a
    5 s warm build), each computed once per argument: pure functions of strings, so the same
    strings (tests/test_runtime.py compares them with textwrap's on every line of this package)."""

    fill = staticmethod(functools.lru_cache(maxsize=None)(textwrap.fill))
    dedent = staticmethod(functools.lru_cache(maxsize=None)(textwrap.dedent))


class FastWrapper(textwrap.TextWrapper):
    """textwrap.TextWrapper whose ``wrap`` answers at once for a text that fits on one line:
    printable ASCII (no tab or other whitespace than the space, so nothing to expand or
    replace), no longer than ``width``, no indent or line limit. textwrap then gives the text
    without its trailing spaces, or no line for a text of spaces alone; anything else goes to
    textwrap itself. Taichi's get_pos_info wraps every source line and caret hint at 80
    columns, and ~60 % of its front end's time on a new position went to textwrap's chunking
    (tests/test_runtime.py compares the two on every line of this package and on edge cases)."""

    def wrap(self, text: str) -> list[str]:
        if (
            len(text) <= self.width
            and text.isascii()
            and text.isprintable()
            and not self.initial_indent
            and self.max_lines is None
        ):
            line = text.rstrip(" ")
            return [line] if line else []
        return super().wrap(text)


def _memo_by_object(fn):
    """fn(obj) computed once per obj (the source lines come back as a new list each call)."""
    cache: dict = {}

    def memo(obj):
        try:
            hit = cache[obj]
        except KeyError:
            hit = cache[obj] = fn(obj)
        except TypeError:  # pragma: no cover - unhashable: not cached
            return fn(obj)
        return (list(hit[0]), hit[1]) if isinstance(hit, tuple) else hit

    memo.__wrapped__ = fn
    return memo


def _memo_pos_info(fn):
    """get_pos_info(self, node) computed once per function and node position."""
    cache: dict[tuple, str] = {}

    def get_pos_info(self, node):
        key = (
            self.file, self.lineno_offset, self.indent, getattr(self.func.func, "__qualname__", None),
            self.func.func.__name__, type(node).__name__,
            node.lineno, node.col_offset, getattr(node, "end_lineno", None), getattr(node, "end_col_offset", None),
        )  # fmt: skip
        try:
            return cache[key]
        except KeyError:
            msg = cache[key] = fn(self, node)
            return msg

    get_pos_info.__wrapped__ = fn
    return get_pos_info


_ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "metal": "metal", "gpu": "gpu", "opengl": "opengl"}
_state: dict[str, str] = {}


#: Archs whose code generators have no float64 sin, cos, exp, log, atan2, acos: they need the
#: polynomial transcendentals (kernels/polymath.py).
_POLY_ONLY = ("vulkan", "metal", "opengl")


def current_arch() -> str | None:
    """The arch Taichi runs on since :func:`init` (None before): the one asked for, or for
    "gpu" the one Taichi chose (cuda, vulkan, metal or opengl)."""
    return _state.get("arch")


def resolved_arch(asked: str, chosen: str) -> str:
    """The arch that runs when ``asked`` was requested and Taichi initialised ``chosen`` (the
    name of ``ti.lang.impl.current_cfg().arch``): ``asked``, except "gpu", which is whatever
    Taichi chose. The kernels' math mode and the SPIR-V workarounds follow this arch."""
    return chosen if asked == "gpu" else asked


def spirv() -> bool:
    """True when Taichi runs on a SPIR-V backend (vulkan, metal, opengl)."""
    return current_arch() in _POLY_ONLY


def field(dtype, shape, k: int = 0):
    """A Taichi field (k == 0) or vector field of k components; on SPIR-V backends a 4-byte
    field of an odd element count is followed by a one-element pad, so that every float64
    field after it starts 8-byte aligned: Taichi 1.7's gfx backends pack root fields without
    padding and address an f64 at a 4 mod 8 offset one slot low, over the previous field's
    last element (taichi-dev/taichi#8803, seen here on lavapipe: the thrust table's row count
    overwritten)."""
    f = ti.field(dtype, shape=shape) if k == 0 else ti.Vector.field(k, dtype, shape=shape)
    count = int(np.prod(shape, dtype=np.int64)) * max(k, 1)
    if spirv() and dtype in (ti.i32, ti.u32, ti.f32) and count % 2 == 1:
        ti.field(ti.i32, shape=())
    return f


def math_mode(arch: str, math: str | None = None) -> str:
    """The kernels' transcendentals for ``arch``: ``math`` if given, else the environment's
    ``TL_KERNEL_MATH``, else "libm" on cpu/cuda/gpu and "poly" where libm has no float64.
    Raises ValueError for an unknown mode or "libm" on an arch that has none."""
    mode = math or os.environ.get("TL_KERNEL_MATH") or ("poly" if arch in _POLY_ONLY else "libm")
    if mode not in polymath.MODES:
        raise ValueError(f"unknown kernel math {mode!r}; expected one of {list(polymath.MODES)}")
    if mode == "libm" and arch in _POLY_ONLY:
        raise ValueError(f"Taichi's {arch} backend has no float64 libm functions; use math='poly'")
    return mode


#: Seconds after which Taichi's offline-cache lock file is taken as left by a killed process.
STALE_LOCK_S = 600.0


def clear_stale_cache_lock(now: float | None = None) -> bool:
    """Remove Taichi's offline-cache lock (``<cache>/ticache.lock``; the cache folder from
    ``TI_OFFLINE_CACHE_FILE_PATH``, else ``~/.cache/taichi/ticache``) when it is older than
    STALE_LOCK_S. Taichi holds that file only while it writes the cache (well under a second);
    a process killed meanwhile leaves it behind, and every later run then prints "[W ...] Lock
    .../ticache.lock failed" and never writes its cache. Returns True when one was removed."""
    import time
    from pathlib import Path

    folder = Path(os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") or Path.home() / ".cache" / "taichi" / "ticache")
    lock = folder / "ticache.lock"
    try:
        age = (time.time() if now is None else now) - lock.stat().st_mtime
        if age > STALE_LOCK_S:
            lock.unlink()
            logging.getLogger(__name__).info("removed a stale Taichi cache lock %s (%.0f s old)", lock, age)
            return True
    except OSError:
        pass
    return False


#: The offline cache's size limit [bytes]: Taichi's default is 100 MB, beyond which its "lru"
#: cleaning removes a quarter of the files, and the suite's kernels (or a few campaigns') outgrow
#: it, so a second run compiled again; 1 GiB (Taichi keeps the limit in a 32-bit int) (:func:`init`).
CACHE_MAX_BYTES = 1 << 30
CACHE_SIZE_ENV = "TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES"


def init(arch: str = "cpu", *, math: str | None = None, **kwargs) -> str:
    """Initialise Taichi once with float64 defaults; later calls must ask for the same arch.

    Floating point is strict (fast_math off: NaN checks and parity with numpy hold); the
    unrolling warning is off (the history record unrolls its 38 stores on purpose). Taichi's
    control-flow-graph optimisation of its own IR is off (``cfg_optimization``: store
    forwarding and dead-store elimination over the whole kernel, which LLVM's optimiser does
    again on the code it gets): the cold compile of the ensemble kernel drops from 17 to 9.5 s
    with bit-identical results and the same run rate, measured side by side; so is Taichi's
    ``advanced_optimization`` (its further IR simplification passes; LLVM's -O3 pipeline does
    the same work again): 8.9-10.8 -> 6.0-6.6 s, same bits, same run rate (docs/performance.md;
    ``opt_level=0`` compiles in 7 s but runs 9 % slower). Taichi's own environment variables
    still choose: ``TI_CFG_OPTIMIZATION=1`` / ``TI_ADVANCED_OPTIMIZATION=1`` turn the passes back
    on, ``TI_OPT_LEVEL=0`` trades run speed for the fastest compile. The offline cache may grow
    to :data:`CACHE_MAX_BYTES` (Taichi's own limit, 100 MB, is less than the suite's or a few
    campaigns' kernels: it then evicts the least recently used and a warm run compiles again);
    ``TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES`` (bytes) chooses another.

    arch: "cpu" (default), "cuda", "vulkan", "metal", "opengl" or "gpu".
    math: the kernels' transcendentals, "libm" or "poly" (:func:`math_mode` gives the default;
    chosen at compile time, so once per process like the arch).
    Returns the arch name in use ("gpu": the one Taichi chose; the math mode follows it).
    Raises ValueError for an unknown arch and RuntimeError when the requested arch is not
    available on this machine (Taichi would otherwise fall back to the CPU silently).
    """
    if arch not in _ARCHS:
        raise ValueError(f"unknown Taichi arch {arch!r}; expected one of {sorted(_ARCHS)}")
    mode = math_mode(arch, math)
    if _state:
        if arch == _state["asked"]:
            mode = math_mode(_state["arch"], math)
        if _state["asked"] != arch or _state["math"] != mode:
            raise RuntimeError(
                f"Taichi already initialised with arch={_state['arch']!r}, math={_state['math']!r}; "
                f"cannot switch to arch={arch!r}, math={mode!r} in the same process"
            )
        return _state["arch"]
    polymath.MODE = mode
    clear_stale_cache_lock()
    # ti.init prints "[Taichi] Starting on arch=..." to stdout: pass it to the log instead
    # (shown by `taichi-launch -v`), so that stdout carries results only.
    memoize_frontend()
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        ti.init(
            arch=getattr(ti, _ARCHS[arch]),
            default_fp=ti.f64,
            default_ip=ti.i32,
            offline_cache=True,
            fast_math=False,
            unrolling_limit=0,
            **({} if "TI_CFG_OPTIMIZATION" in os.environ else {"cfg_optimization": False}),
            **({} if "TI_ADVANCED_OPTIMIZATION" in os.environ else {"advanced_optimization": False}),
            **({} if CACHE_SIZE_ENV in os.environ else {"offline_cache_max_size_of_files": CACHE_MAX_BYTES}),
            **kwargs,
        )
    for line in printed.getvalue().splitlines():
        logging.getLogger(__name__).debug(line)
    got = ti.lang.impl.current_cfg().arch
    if arch != "cpu" and got in (ti.x64, ti.arm64):
        raise RuntimeError(
            f"Taichi arch {arch!r} is not available on this machine (Taichi fell back to the CPU); use --arch cpu"
        )
    runs = resolved_arch(arch, getattr(got, "name", str(got)))
    if runs != arch:  # "gpu" became cuda (libm) or vulkan, metal, opengl (poly only): its own math mode
        mode = polymath.MODE = math_mode(runs, math)
    _state.update(asked=arch, arch=runs, math=mode)
    return runs
