"""Taichi twin of :mod:`taichi_launch.reference.staging` (one member): burn clock, event
conditions, burnout. ``kind`` is a compile-time EVENT_KINDS index (``ti.template()``)."""

import taichi as ti

from taichi_launch.reference.staging import ALTITUDE_EVENT, BURNOUT_EVENT, TIME_EVENT

__all__ = ["burn_clock", "event_due", "burnt_out"]


@ti.func
def burn_clock(t: ti.f64, t_start: ti.f64):
    """(tau [s] = t - t_start, lit i32: 1 when t >= t_start, 0 while t_start is NaN)."""
    tau = t - t_start
    lit = 0
    if tau >= 0.0:
        lit = 1
    return tau, lit


@ti.func
def event_due(
    kind: ti.template(), value: ti.f64, t: ti.f64, h: ti.f64, q_dyn: ti.f64, q_dyn_max: ti.f64, armed: ti.i32
):
    """1 when the event is due at the end of a step (reference.staging.event_due), else 0."""
    due = 0
    if ti.static(kind == BURNOUT_EVENT):
        due = armed
    elif ti.static(kind == TIME_EVENT):
        if t >= value:
            due = 1
    elif ti.static(kind == ALTITUDE_EVENT):
        if armed == 1 and h > value:
            due = 1
    else:
        if armed == 1 and q_dyn < value and q_dyn_max >= value:
            due = 1
    return due


@ti.func
def burnt_out(burning: ti.i32, thrust_next: ti.f64) -> ti.i32:
    """1 when a stage that has burnt (burning == 1) has thrust_next [N] <= 0 at t_k+1."""
    out = 0
    if burning == 1 and thrust_next <= 0.0:
        out = 1
    return out
