"""Taichi twin of taichi_launch.reference.atmosphere: the table lookup (thesis §5.2.3).

us76, build_table and AtmosphereTable are host-only; the backend uploads the table to two
1-D f64 fields and passes them here as ti.template() arguments.
"""

import taichi as ti

from taichi_launch.kernels import table


@ti.func
def lookup(rho_tab: ti.template(), a_tab: ti.template(), h: ti.f64, dh: ti.f64, interpolate: ti.template()):
    """Air density [kg m^-3], speed of sound [m s^-1] and clamp flag at geometric h [m].

    rho_tab, a_tab: 1-D f64 fields, values at h = k dh; dh: table step [m];
    interpolate: compile-time bool; False -> nearest lower level floor(h / dh) (the thesis),
    True -> linear interpolation (table.bracket_uniform with x0 = 0, table.lerp). Outside [0,
    (n-1) dh] h is clamped to the edge and
    flag = 1 (ti.i32). A NaN h gives flag = 1 and unspecified (in-range) values.
    Returns (rho, a, flag).
    """
    i, i1, w, flag = table.bracket_uniform(0.0, dh, rho_tab.shape[0], h)
    rho = 0.0
    a = 0.0
    if ti.static(interpolate):
        rho = table.lerp(rho_tab[i], rho_tab[i1], w)
        a = table.lerp(a_tab[i], a_tab[i1], w)
    else:
        k = i
        if w >= 1.0:  # floor(h / dh): i1 only at h = h_max
            k = i1
        rho = rho_tab[k]
        a = a_tab[k]
    return rho, a, flag
