"""The one place where Taichi is initialised."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings

import taichi as ti

# The ensemble kernel reads declared record fields by name with getattr at compile time
# (kernels/simulation.py); Taichi warns about every such call although it is what we mean.
warnings.filterwarnings("ignore", message=r'.*Calling non-taichi function "getattr"', category=SyntaxWarning)

_ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "metal": "metal", "gpu": "gpu", "opengl": "opengl"}
_state: dict[str, str] = {}


def init(arch: str = "cpu", **kwargs) -> str:
    """Initialise Taichi once with float64 defaults; later calls must ask for the same arch.

    Floating point is strict (fast_math off: NaN checks and parity with numpy hold); the
    unrolling warning is off (the history record unrolls its 38 stores on purpose). Taichi's
    control-flow-graph optimisation of its own IR is off (``cfg_optimization``: store
    forwarding and dead-store elimination over the whole kernel, which LLVM's optimiser does
    again on the code it gets): the cold compile of the ensemble kernel drops from 17 to 9.5 s
    with bit-identical results and the same run rate, measured side by side
    (docs/performance.md; ``opt_level=0`` compiles in 7 s but runs 9 % slower). Taichi's own
    environment variables still choose: ``TI_CFG_OPTIMIZATION=1`` turns the pass back on,
    ``TI_OPT_LEVEL=0`` trades run speed for the fastest compile.

    arch: "cpu" (default), "cuda", "vulkan", "metal", "opengl" or "gpu".
    Returns the arch name in use. Raises ValueError for an unknown arch and RuntimeError
    when the requested arch is not available on this machine (Taichi would otherwise
    fall back to the CPU silently).
    """
    if arch not in _ARCHS:
        raise ValueError(f"unknown Taichi arch {arch!r}; expected one of {sorted(_ARCHS)}")
    if _state:
        if _state["arch"] != arch:
            raise RuntimeError(
                f"Taichi already initialised with arch={_state['arch']!r}; "
                f"cannot switch to {arch!r} in the same process"
            )
        return _state["arch"]
    # ti.init prints "[Taichi] Starting on arch=..." to stdout: pass it to the log instead
    # (shown by `taichi-launch -v`), so that stdout carries results only.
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
            **kwargs,
        )
    for line in printed.getvalue().splitlines():
        logging.getLogger(__name__).debug(line)
    got = ti.lang.impl.current_cfg().arch
    if arch != "cpu" and got in (ti.x64, ti.arm64):
        raise RuntimeError(
            f"Taichi arch {arch!r} is not available on this machine (Taichi fell back to the CPU); use --arch cpu"
        )
    _state["arch"] = arch
    return arch
