"""The Taichi backend: run a Setup on the ensemble kernel, return the same RawResults as numpy.

Host-only. Taichi is initialised here (through runtime.init), once per process. During a run
the state and accumulators live in the Ensemble's fields; between windows of steps the host
copies out the decimated histories of the recorded members and reports progress. A
:class:`Session` runs on the process's compiled Ensemble of the static system (vehicle, tables,
options) and capacity, one per structure shared by every Session (``_ENSEMBLES``), so the
chunks of a campaign, and repeated runs of one structure, compile once; capacities are powers of two and every
value that is not a shape or an option is uploaded at run time, so Taichi's offline cache
serves later processes with setups of the same structure.
"""

from __future__ import annotations

import time

import numpy as np

from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.kernels import runtime

#: History samples per window at most (the history field's length; a window is
#: window_samples * decimation steps, window_samples <= WINDOW_SAMPLES).
WINDOW_SAMPLES = 100


#: The Ensembles built in this process, by :func:`ensemble_key`: every Session of the process
#: reuses the one built for the same structure (rebuilt only for a larger capacity). Building
#: one re-traces every kernel, about 20 s a run on this project's 2-core host even with Taichi's
#: offline cache warm; its fields are Taichi root fields, which live as long as the process
#: anyway. Runs share it one after the other (a run uploads everything it reads: load).
_ENSEMBLES: dict[tuple, object] = {}


def ensemble_key(arch: str, sys) -> tuple:
    """Host-only. What an Ensemble's fields and kernels are built from: the arch, the System's
    structure (system.structure_key: the static fields and every array shape), the names of its
    runtime and per-member constants, the state and history declarations."""
    return (arch, S.structure_key(sys), tuple(S.runtime_constants(sys)), tuple(sys.disp.names), S.STATE_VARS,
            S.HISTORY)  # fmt: skip


class Session:
    """Runs Setups on the Taichi kernel, reusing the compiled Ensemble across calls.

    arch: Taichi arch ("cpu" default). timings: seconds of the last run ('build' fields and
    upload, 'first_window' first kernel launch incl. JIT compile when not cached, 'run' all
    windows, 'compiled' whether a new Ensemble was built).
    """

    def __init__(self, arch: str = "cpu", window_samples: int = WINDOW_SAMPLES):
        if not 1 <= window_samples <= WINDOW_SAMPLES:
            raise ValueError(f"window_samples must be in 1..{WINDOW_SAMPLES}, got {window_samples}")
        self.arch = runtime.init(arch)
        self.window_samples = window_samples
        self._ens = None
        self.timings: dict[str, float] = {}

    def _ensemble(self, sys, n, n_hist):
        from taichi_launch.kernels.simulation import Ensemble, capacity_for

        key = ensemble_key(self.arch, sys)
        e = _ENSEMBLES.get(key)
        built = e is None or e.n < n or e.n_hist < max(n_hist, 1)
        if built:
            e = _ENSEMBLES[key] = Ensemble(sys, capacity_for(n), capacity_for(n_hist, 16), WINDOW_SAMPLES)
        self._ens = e
        return e, built

    def run(self, setup, progress=None) -> F.RawResults:
        t0 = time.perf_counter()
        sys = S.build_system(setup)
        hm = setup.history_members
        ens, built = self._ensemble(sys, setup.n, hm.size)
        # the big variables (the binned envelopes, 73 kB a member) start at their declared value:
        # filled on the device, never allocated on the host for the upload (Ensemble.state_values)
        state = S.initial_state(setup, sys, tuple(v.name for v in S.STATE_VARS if v not in ens.big_vars))
        n_active = ens.load(sys, setup.members, state, hm)
        t1 = time.perf_counter()
        n_total = F.n_samples(sys)
        num = sys.num
        history = np.full((hm.size, n_total, len(S.HISTORY)), np.nan)
        spw = self.window_samples * num.decimation
        first = None
        last = num.n_steps + 1  # steps 0 .. n_steps (the last one only records)
        if num.schedule:  # issue 27 item 4: the per-phase grid, one launch per step
            first = _scheduled(ens, num, n_active, hm.size, history, n_total, spw, self.window_samples, progress, t1)
        for k0 in range(0, last if not num.schedule else 0, spw):
            n = min(spw, last - k0)
            s0 = k0 // num.decimation
            if hm.size:
                ens.hist.fill(np.nan)
            ens.advance(k0, n, s0, num.decimation, n_active, num.n_steps)
            if hm.size:
                s1 = min(s0 + self.window_samples, n_total)
                history[:, s0:s1] = ens.hist.to_numpy()[: hm.size, : s1 - s0]
            if first is None:
                _sync()
                first = time.perf_counter() - t1
            if progress is not None:
                progress(min(k0 + n, num.n_steps), num.n_steps)
            if not _flying(ens, n_active, len(sys.vehicle.track_stage) > 0):
                break  # as the numpy twin's loop: nothing runs or flies, the later windows would record nothing
        _sync()
        t2 = time.perf_counter()
        ens.store_state(state)
        self.timings = dict(build=t1 - t0, first_window=first or 0.0, run=t2 - t1, compiled=float(built))
        return F.finalize(sys, setup.members, state, history, hm)


def _flying(ens, n_active: int, tracked: bool) -> bool:
    """Host-only. Whether one of the first n_active members still runs, or (tracked: the
    vehicle tracks separated stages) one of its separated stages still flies: the numpy twin's
    loop (reference.simulation.run) ends where neither holds, and so does the kernel's (the
    history rows after it stay NaN in both; a member that stopped records nothing)."""
    if (ens.status.to_numpy()[:n_active] == S.RUNNING).any():
        return True
    return tracked and bool((ens.deb_flying.to_numpy()[:n_active] == 1).any())


def _scheduled(ens, num, n_active, n_hist, history, n_total, spw, window_samples, progress, t1):
    """Issue 27 item 4, twin of reference simulation.run's loop on the per-phase grid: one
    launch per step (Ensemble.scheduled_step: the reduction over the running members, the
    step's end tick and every member's step, the grid carried in ``ens.sched`` on the device),
    the grid read back and the history window copied out every ``window_samples`` steps (a
    divisor of ``spw``, so every window is copied before the next one starts; the launches
    after the run's end, at most window_samples - 1, do nothing). Returns the seconds to the
    first step's end (the compile included)."""
    first = None
    ens.sched.fill(0.0)
    k = 0
    while True:
        if k % spw == 0 and n_hist:
            ens.hist.fill(np.nan)
        ens.scheduled_step(k, (k // spw) * (spw // num.decimation), num.decimation, n_active, num.n_steps)
        if first is None:
            _sync()
            first = time.perf_counter() - t1
        k += 1
        if k % window_samples:
            continue
        sched = ens.sched.to_numpy()
        tick, over = int(sched[4]), sched[5] == 1.0
        if n_hist and (k % spw == 0 or over):
            s0 = ((k - 1) // spw) * (spw // num.decimation)
            s1 = min(s0 + window_samples, n_total)
            history[:, s0:s1] = ens.hist.to_numpy()[:n_hist, : s1 - s0]
        if progress is not None:
            progress(min(tick, num.n_steps), num.n_steps)
        if over:
            return first


def run(setup, arch: str = "cpu", progress=None, session: Session | None = None):
    """Run all members of ``setup`` on the Taichi kernel; returns reference-layout RawResults."""
    return (session or Session(arch)).run(setup, progress=progress)


def _sync():
    import taichi as ti

    ti.sync()
