"""Progress of a campaign (members, chunks, rate excluding the kernel compile) and of one run,
on a terminal or in log lines.

Split out of :mod:`taichi_launch.batch.run` (issue 30), which re-exports every name.
"""

from __future__ import annotations

import logging
import math
import sys
import time

log = logging.getLogger("taichi_launch.campaign")


def _fmt_duration(s: float | None) -> str:
    """Seconds as "42 s", "3 min 05 s" or "1 h 02 min"; "?" when unknown."""
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


def _fmt_rate(rate: float) -> str:
    """A rate in members/s with 3 significant digits ("0.52 members/s", "1,230 members/s")."""
    return f"{rate:,.0f} members/s" if rate >= 100 else f"{rate:.3g} members/s"


class Progress:
    """Campaign progress counted in members and chunks.

    The rate [members/s] and the remaining time count only the time after the kernel compile:
    the clock starts at the first progress report of the chunk that compiles (its first kernel
    window includes the JIT compile) and starts again at the first report of the next chunk
    (the end of the compiling chunk also compiles the small copy-out kernels); until the new
    start has data the previous estimate is shown. So a 30 s compile does not make the rate
    or the remaining time wrong. Shown as
    a tqdm bar on stderr when ``show`` (None: stderr is a terminal and INFO is logged);
    otherwise each finished chunk is logged at INFO. ``clock``: the time source (seconds).
    """

    def __init__(self, name: str, n_members: int, n_chunks: int, show: bool | None = None, clock=time.perf_counter):
        self.name, self.n_members, self.n_chunks = name, int(n_members), int(n_chunks)
        self.clock = clock
        self.done = 0.0  # members finished, fractional within the running chunk
        self.chunks_done = 0
        self._chunk: tuple[int, int, int] | None = None  # (c, a, b) of the running chunk
        self._chunk_base = 0.0  # members done before the running chunk
        self._mark: tuple[float, float] | None = None  # (time, members done): rate measured from
        self._compiling = False
        self._remark = False  # restart the rate at the next report (after a compile)
        self._compiled_chunk: tuple[int, int, int] | None = None
        self._rate_at_update: float | None = None
        self._last_rate: float | None = None  # the estimate before the latest restart
        if show is None:
            show = sys.stderr.isatty() and log.isEnabledFor(logging.INFO)
        self._bar = None
        if show:
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.n_members,
                desc=name,
                unit="member",
                dynamic_ncols=True,
                file=sys.stderr,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total_fmt} members [{elapsed}]{postfix}",
            )

    def skip(self, members: int, chunks: int) -> None:
        """Count chunks found on disk (a resume) as done, outside the rate."""
        self.done += members
        self.chunks_done += chunks
        self._refresh()

    def start_chunk(self, c: int, a: int, b: int, compiling: bool = False) -> None:
        """Chunk c (members a..b-1) starts; ``compiling``: its first window compiles the kernel."""
        after_compile = self._chunk is not None and self._compiled_chunk == self._chunk
        self._chunk, self._chunk_base, self._compiling = (c, a, b), self.done, compiling
        self._chunk_t0 = self.clock()
        if compiling:
            self._compiled_chunk = self._chunk
        elif after_compile:
            self._remark, self._mark, self._last_rate = True, None, self._rate_at_update
        elif self._mark is None:
            self._mark = (self.clock(), self.done)
        self._refresh()

    def update(self, members_in_chunk: float) -> None:
        """Members of the running chunk done so far (fractional: steps done / steps)."""
        self.done = self._chunk_base + members_in_chunk
        if self._compiling:
            log.info("kernel ready: compiled and first steps run in %.1f s", self.clock() - self._chunk_t0)
        if self._compiling or self._remark:
            self._compiling = self._remark = False
            self._mark = (self.clock(), self.done)
        self._rate_at_update = self.rate()
        self._refresh()

    def end_chunk(self, wall_s: float) -> None:
        """The running chunk is saved; wall_s [s] its run time."""
        assert self._chunk is not None
        c, a, b = self._chunk
        self.done = self._chunk_base + (b - a)
        self.chunks_done += 1
        self._refresh()
        if self._bar is None:
            rate = self.rate()
            log.info(
                "chunk %d/%d (members %d-%d) done in %.1f s; %d/%d members, %s, %s left",
                self.chunks_done,
                self.n_chunks,
                a,
                b - 1,
                wall_s,
                round(self.done),
                self.n_members,
                "rate n/a" if rate is None else _fmt_rate(rate),
                _fmt_duration(self.remaining_s()),
            )

    def rate(self) -> float | None:
        """Members per second since the compile ended (None until measurable)."""
        if self._mark is None:
            return self._last_rate
        dt, dn = self.clock() - self._mark[0], self.done - self._mark[1]
        return dn / dt if dt > 0 and dn > 0 else self._last_rate

    def remaining_s(self) -> float | None:
        """Seconds left at the current rate (None while unknown)."""
        rate = self.rate()
        return None if rate is None else (self.n_members - self.done) / rate

    def _refresh(self) -> None:
        if self._bar is None:
            return
        self._bar.n = min(self.done, self.n_members)
        chunk = min(self.chunks_done + 1, self.n_chunks)
        if self._compiling:
            tail = "compiling the kernel"
        else:
            rate = self.rate()
            tail = (
                "measuring the rate" if rate is None else f"{_fmt_rate(rate)}, {_fmt_duration(self.remaining_s())} left"
            )
        self._bar.set_postfix_str(f"chunk {chunk}/{self.n_chunks}, {tail}", refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        """Close the bar (if any)."""
        if self._bar is not None:
            self._bar.close()


class RunProgress:
    """Progress of one run (``simulate``, ``replay``), in seconds of flight: a callable
    ``(steps_done, n_steps)`` for ``api.run(progress=...)``, the campaign's mechanism for one run.

    :meth:`start` logs what runs (``intro``) and starts the clock, once the inputs are checked
    (so that a bad input ends with its one error line alone). Then a tqdm bar on stderr when
    ``show`` (None: stderr is a terminal and INFO is logged, as :class:`Progress`); otherwise
    each report is logged at INFO ("simulate: 10 of 120 s of flight (8 %), 2.4 s so far, about
    26 s left": the time left at the rate since the first report, which comes after the first
    window and so after the kernel's compile; "measuring the rate" before a second report), at
    most one line per ``every_s`` seconds of wall time, plus the last; nothing
    at all when INFO is not logged (``-q``). label: the lines' prefix; duration_s: the flight's
    duration [s] (or given to start); bound: the duration is an upper bound (a flight that ends
    at its ground impact), so the time left is "at most about ..."; clock: the time source [s].
    """

    def __init__(
        self,
        label: str,
        duration_s: float | None = None,
        intro: str = "",
        show: bool | None = None,
        every_s: float = 5.0,
        clock=None,
        bound: bool = False,
    ):
        self.label, self.intro, self.every_s, self.bound = label, intro, float(every_s), bool(bound)
        self.duration_s = float("nan") if duration_s is None else float(duration_s)
        self.clock = clock or time.perf_counter
        self.t0 = self.clock()
        self._show = show
        self._last_log: float | None = None
        self._first: tuple[float, float] | None = None  # (clock, fraction) of the first report
        self._last_steps: int | None = None
        self._bar = None
        self.done_s = 0.0

    def start(self, duration_s: float | None = None) -> None:
        """The run starts: log the intro (``{duration}`` in it: the flight's duration [s]),
        start the clock and the bar."""
        if duration_s is not None:
            self.duration_s = float(duration_s)
        if self.intro:
            log.info(self.intro.replace("{duration}", f"{self.duration_s:g}"))
        self.t0 = self.clock()
        show = self._show
        if show is None:
            show = sys.stderr.isatty() and log.isEnabledFor(logging.INFO)
        if show and math.isfinite(self.duration_s):
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.duration_s,
                desc=self.label,
                unit="s",
                dynamic_ncols=True,
                file=sys.stderr,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s of flight [{elapsed}<{remaining}]",
            )

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """Closes the progress: done when the run ended without an exception."""
        self.close(done=exc_type is None)

    def __call__(self, steps_done: int, n_steps: int) -> None:
        frac = steps_done / max(n_steps, 1)
        self.done_s = self.duration_s * frac
        if self._bar is not None:
            self._bar.n = min(self.done_s, self.duration_s)
            self._bar.refresh()
            return
        if steps_done == self._last_steps:  # the same report again (the run's final recording step)
            return
        self._last_steps = steps_done
        now = self.clock()
        last = steps_done >= n_steps
        if self._first is None:  # the first report comes after the first window: the compile
            self._first = (now, frac)
        if self._last_log is not None and now - self._last_log < self.every_s and not last:
            return
        self._last_log = now
        wall = now - self.t0
        t1, f1 = self._first  # the rate since the first report, so the compile is not extrapolated
        left = ""
        if not last:
            rate = (frac - f1) / (now - t1) if frac > f1 and now > t1 else None
            about = "at most about" if self.bound else "about"
            left = ", measuring the rate" if rate is None else f", {about} {_fmt_duration((1 - frac) / rate)} left"
        log.info(
            "%s: %.4g of %g s of flight (%.0f %%), %.1f s so far%s",
            self.label,
            self.done_s,
            self.duration_s,
            100.0 * frac,
            wall,
            left,
        )

    def close(self, done: bool = True) -> None:
        """Close the bar (if any); ``done``: the run finished, its wall time is logged."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if done:
            log.info("%s: done in %.1f s", self.label, self.clock() - self.t0)
