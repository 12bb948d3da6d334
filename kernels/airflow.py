"""Taichi twin of :mod:`taichi_launch.reference.airflow` (thesis §5.2.5, eqs. 5.28–5.33).

One member per call (``@ti.func``); the numpy docstrings are the specification.
``launch_state`` is host-only (no twin).
"""

import taichi as ti

from taichi_launch.constants import OMEGA_E
from taichi_launch.kernels.frames import corotation_velocity
from taichi_launch.kernels.quaternion import rotate_i2b

__all__ = ["relative_airflow"]


@ti.func
def relative_airflow(
    v_I: ti.math.vec3,
    r_I: ti.math.vec3,
    wind_B: ti.math.vec3,
    gust_B: ti.math.vec3,
    q: ti.math.vec4,
    omega_e: ti.f64 = OMEGA_E,
) -> ti.math.vec3:
    """v_rel_B = R(q)^T (v_I - omega_e z x r_I) - wind_B - gust_B [m/s] (eqs. 5.28–5.33)."""
    v_B = rotate_i2b(q, v_I - corotation_velocity(r_I, omega_e))
    return v_B - wind_B - gust_B
