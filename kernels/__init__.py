"""Taichi twins of the numpy reference models (installed as ``taichi_launch.kernels``).

Each module here mirrors the module of the same name in ``taichi_launch.reference``:
same function names, same argument names, one member per call (``@ti.func``, inlined
into the ensemble kernel). Importing this package does not initialise Taichi; the
backend does, once, through :func:`taichi_launch.kernels.runtime.init`.
"""

from taichi_launch.kernels.runtime import fast_class_check

fast_class_check()  # before the modules below define their @ti.func (see its docstring)
