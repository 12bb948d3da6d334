"""Taichi twins of the numpy reference models (installed as ``taichi_launch.kernels``).

Each module here mirrors the module of the same name in ``taichi_launch.reference``:
same function names, same argument names, one member per call (``@ti.func``, inlined
into the ensemble kernel). Importing this package does not initialise Taichi; the
backend does, once, through :func:`taichi_launch.kernels.runtime.init`.
"""

import os
import sys


def fast_class_check() -> bool:
    """Answer Taichi's "is this ``@ti.func`` / ``@ti.kernel`` defined in a class body?" at once
    for a function defined at module level (taichi 1.7).

    At each decoration Taichi reads the source line of the frame ``level`` up
    (``kernel_impl._inside_class``: ``inspect.getframeinfo``). For a module-level function
    that frame is importlib's, ``<frozen importlib._bootstrap>``, whose source does not exist.
    inspect then walks every loaded module twice looking for it before Taichi's check fails
    and answers False: 2.5 ms a decoration, 121 of them, 0.3 s of every process that imports
    the kernels. Those frames get False directly; every other frame gets Taichi's own check
    (tests/test_runtime.py compares both on every decoration of the package). Applied by
    ``taichi_launch.kernels`` before its modules are imported; off with
    ``TAICHI_LAUNCH_FRONTEND_MEMO=0`` (as runtime.memoize_frontend). Lives here, not in
    runtime (a backend-layer module), because it must run before the model modules load.
    Returns whether the check is patched.
    """
    if os.environ.get("TAICHI_LAUNCH_FRONTEND_MEMO", "1") == "0":
        return False
    from taichi.lang import kernel_impl

    original = getattr(kernel_impl, "_inside_class", None)
    if original is None or getattr(original, "_tl_fast", False):
        return original is not None

    def _inside_class(level_of_class_stackframe):
        try:  # the frame Taichi's check reads (one level up from here, as from it)
            name = sys._getframe(level_of_class_stackframe).f_code.co_filename
        except ValueError:
            name = ""
        if name.startswith("<frozen "):
            return False
        return original(level_of_class_stackframe + 1)

    _inside_class.__wrapped__ = original  # type: ignore[attr-defined]
    _inside_class._tl_fast = True  # type: ignore[attr-defined]
    kernel_impl._inside_class = _inside_class
    return True


fast_class_check()  # before the model modules define their @ti.func (see its docstring)
