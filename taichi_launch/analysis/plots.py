"""Figures (matplotlib, Agg): trajectory pages, boxplots, envelopes. Degrees at the edges.

Each public figure function takes its data (numpy arrays, pandas frames, plain values) and the
PNG path, draws, writes and returns the path. Inside :func:`parallel` they are drawn in worker
processes instead: the call returns the path at once and the block's end waits for every figure.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import inspect
import logging
import os
import pickle
import queue
import subprocess
import sys
import threading
import traceback
from pathlib import Path

import numpy as np

#: The open :func:`parallel` block: its worker processes, their job queues, the calls each has
#: not answered yet, the workers found dead, and the round-robin counter.
_active: dict = {}
_WORKER = "from taichi_launch.analysis.plots import _serve; _serve()"


@functools.cache
def _pyplot():
    """matplotlib.pyplot on the Agg backend, imported by the first figure drawn in this process:
    a campaign whose figures are drawn by worker processes does not load matplotlib (~0.4 s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def default_workers() -> int:
    """Worker processes for a report's figures: 2 where the machine has 2 or more CPUs (drawing
    is single-threaded; a 1,000-member report's 10 figures take ~3.4 s in one process), else 0
    (draw in this process). ``TAICHI_LAUNCH_FIGURE_WORKERS`` overrides (0: in this process)."""
    env = os.environ.get("TAICHI_LAUNCH_FIGURE_WORKERS")
    if env is not None:
        return max(int(env), 0)
    return 2 if (os.cpu_count() or 1) >= 2 else 0


@contextlib.contextmanager
def parallel(workers: int):
    """Draw the figures requested inside the block in ``workers`` worker processes (0: in this
    process, as outside any block). Each call returns its path at once; leaving the block waits
    for every figure requested so far and raises the first error of one. A nested block uses
    the outer block's workers (and still waits for its figures at its end). The arguments of a
    call are pickled later, in a feeder thread: do not change them after the call.

    The workers are fresh interpreters running :func:`_serve` (``python -c``, this process's
    sys.path), fed pickled calls round-robin over a pipe: unlike multiprocessing's spawn they
    never import the caller's ``__main__`` (a user's script without a ``__main__`` guard would
    run again), and unlike fork they copy nothing of a process holding Taichi's threads. A
    worker that cannot start or dies leaves its figures to this process (a logged warning)."""
    if _active:
        try:
            yield
        finally:
            errors = _collect()
        if errors:
            raise errors[0]
        return
    if workers <= 0:
        yield
        return
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([p for p in sys.path if p] + [os.environ.get("PYTHONPATH", "")]))
    try:
        procs = [
            subprocess.Popen([sys.executable, "-c", _WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
            for _ in range(workers)
        ]
    except OSError as exc:
        logging.getLogger(__name__).warning("figure workers could not start (%s): drawing in this process", exc)
        yield
        return
    # one feeder thread per worker writes the pickled calls, so that a call never waits for a
    # busy worker to drain its pipe; None ends the worker's input
    jobs: list[queue.Queue] = [queue.Queue() for _ in procs]
    feeders = [threading.Thread(target=_feed, args=(q, p.stdin), daemon=True) for q, p in zip(jobs, procs)]
    for f in feeders:
        f.start()
    _active.update(procs=procs, jobs=jobs, pending=[collections.deque() for _ in procs], dead=set(), next=0)
    try:
        yield
    finally:
        errors = _collect()
        for q in jobs:
            q.put(None)
        for f, p in zip(feeders, procs):
            f.join()
            p.wait()
        _active.clear()
    if errors:
        raise errors[0]


def _collect() -> list:
    """Wait for the answer of every call sent to the workers of the open block; the errors.
    The calls left with a worker that died are drawn here."""
    errors = []
    for i, p in enumerate(_active["procs"]):
        pending = _active["pending"][i]
        while pending:
            try:
                err = pickle.load(p.stdout)
            except (EOFError, pickle.UnpicklingError, OSError):
                p.wait()
                _active["dead"].add(i)
                logging.getLogger(__name__).warning(
                    "figure worker %d exited with status %s: drawing its %d figure(s) in this process",
                    i, p.returncode, len(pending),
                )  # fmt: skip
                errors += _draw_here(pending)
                break
            pending.popleft()
            if err is not None:
                errors.append(err)
    return errors


def _draw_here(calls) -> list:
    """Draw the (name, args, kwargs) calls in this process; the errors raised (all drawn)."""
    errors = []
    while calls:
        name, args, kwargs = calls.popleft()
        try:
            globals()[name].__wrapped__(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - raised by parallel's end, as from a worker
            errors.append(exc)
    return errors


def _feed(jobs: queue.Queue, pipe) -> None:
    """Feeder thread of :func:`parallel`: pickle each queued call into a worker's stdin until
    None, then close it. A call that does not pickle, or a worker that died, also closes it:
    the worker ends after its earlier calls and :func:`_collect` draws the rest here."""
    try:
        while (job := jobs.get()) is not None:
            data = pickle.dumps(job)
            pipe.write(data)
            pipe.flush()
    except Exception:  # noqa: BLE001 - the calls left are drawn by the caller
        pass
    with contextlib.suppress(OSError):
        pipe.close()


def _serve() -> None:
    """A figure worker (:func:`parallel`): draws each pickled (name, args, kwargs) read from
    stdin with this module's undecorated figure function until EOF, answering each on stdout
    with a pickled None or the error raised (a RuntimeError with the traceback where the error
    does not pickle). What the figures print goes to stderr; Ctrl-C is left to the caller."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the caller, which ends the input
    _pyplot()  # loaded while the caller is still busy (the campaign starts its workers with the run)
    src, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr
    while True:
        try:
            name, args, kwargs = pickle.load(src)
        except EOFError:
            break
        answer = None
        try:
            globals()[name].__wrapped__(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - sent back to the caller, raised there
            answer = exc
            try:
                pickle.dumps(exc)
            except Exception:  # noqa: BLE001
                answer = RuntimeError(f"figure {name}: {traceback.format_exc()}")
        out.write(pickle.dumps(answer))
        out.flush()


def _figure(fn):
    """Mark a figure function (its argument ``path``: the PNG it writes) as one :func:`parallel`
    may draw in a worker."""
    sig = inspect.signature(fn)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if not _active:
            return fn(*args, **kwargs)
        path = Path(sig.bind(*args, **kwargs).arguments["path"])
        i = _active["next"] % len(_active["jobs"])
        _active["next"] += 1
        if i in _active["dead"]:
            fn(*args, **kwargs)
            return path
        _active["jobs"][i].put((fn.__name__, args, kwargs))
        _active["pending"][i].append((fn.__name__, args, kwargs))
        return path

    return call


#: (column, label, scale) of the trajectory page panels.
TRAJECTORY_PANELS = (
    ("altitude", "altitude [km]", 1e-3),
    ("mach", "Mach [-]", 1.0),
    ("q_dyn", "q_dyn [kPa]", 1e-3),
    ("alpha", "alpha [deg]", np.degrees(1.0)),
    ("beta", "beta [deg]", np.degrees(1.0)),
    ("fa_y", "F_y aero [kN]", 1e-3),
    ("gimbal_pitch", "gimbal pitch [deg]", np.degrees(1.0)),
    ("gimbal_yaw", "gimbal yaw [deg]", np.degrees(1.0)),
)


@_figure
def trajectory_page(history, path: str | Path, title: str = "", summary=None) -> Path:
    """Write a PNG page of the TRAJECTORY_PANELS against time, one line per member; with the
    members' ``summary`` rows, the analysis window and the peaks marked (:func:`trajectory_figure`)."""
    path = Path(path)
    fig, _ = trajectory_figure(history, summary, title)
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def _quantity_columns() -> dict:
    """{history column: §6.2 quantity} for the quantities recorded in the history (the same
    output and component: alpha -> alpha, fa_y -> f_y), from the system's declarations."""
    from taichi_launch.core import system

    return {col: q for q, col in system.QUANTITY_HISTORY.items()}


#: Margin around the window's data of an angle panel, as a fraction of its span (and at least
#: ANGLE_MARGIN_DEG), so that the lift-off attitude (alpha near -90 deg at t = 0) does not
#: set the axis.
ANGLE_MARGIN = 0.15
ANGLE_MARGIN_DEG = 0.5


def _window_spans(summary) -> list[tuple[int, float, float]]:
    """(member, first, last accumulated step [s]) of each member whose window opened."""
    if summary is None or "window_start_s" not in summary or "window_end_s" not in summary:
        return []
    out = []
    for _, r in summary.iterrows():
        a, b = float(r["window_start_s"]), float(r["window_end_s"])
        if np.isfinite(a) and np.isfinite(b):
            out.append((int(r["member"]) if "member" in r else 0, a, b))
    return out


def trajectory_figure(history, summary=None, title: str = ""):
    """Host-only. The trajectory page as a matplotlib Figure (not written, not closed) and what
    it marks: ``(fig, marks)``.

    history: long format (member, t, the TRAJECTORY_PANELS columns; SI). summary: the members'
    summary rows (or None): each member's analysis window (``window_start_s`` ..
    ``window_end_s``) is shaded on every panel, and each §6.2 quantity recorded in a panel
    (system.QUANTITY_DECL -> history column: alpha, beta, q_dyn, fa_y ...) gets a marker at
    ``<q>_t_max`` of height ``<q>_max`` (with the sign of the sample there). The y-limits of
    an angle panel (deg) come from its samples inside the windows and the peaks, with a margin
    (ANGLE_MARGIN); samples outside them (the lift-off attitude) are clipped and a note in the
    panel gives their range. marks: {"windows": [(member, t0, t1)], "peaks": [(column,
    quantity, member, t, value in the panel's unit)], "limits": {column: (lo, hi)},
    "clipped": {column: (min, max) of the clipped samples}}.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(4, 2, figsize=(11, 12), sharex=True)
    spans = _window_spans(summary)
    qcols = _quantity_columns()
    marks: dict = {"windows": spans, "peaks": [], "limits": {}, "clipped": {}}
    groups = dict(tuple(history.groupby("member")))
    for ax, (col, label, scale) in zip(axes.flat, TRAJECTORY_PANELS):
        for member, g in groups.items():
            ax.plot(g["t"], g[col] * scale, lw=0.9, label=f"member {member}")
        for k, (_, a, b) in enumerate(spans):
            ax.axvspan(a, b, color="tab:green", alpha=0.12, lw=0, label="analysis window" if k == 0 else None)
        q = qcols.get(col)
        if q is not None and summary is not None and f"{q}_max" in summary and f"{q}_t_max" in summary:
            for _, r in summary.iterrows():
                m, tp, peak = int(r.get("member", 0)), float(r[f"{q}_t_max"]), float(r[f"{q}_max"])
                g = groups.get(m)
                if g is None or not (np.isfinite(tp) and np.isfinite(peak)) or len(g) == 0:
                    continue
                t = g["t"].to_numpy()
                near = g[col].to_numpy()[int(np.argmin(np.abs(t - tp)))]
                y = (-peak if near < 0 else peak) * scale
                first = not marks["peaks"] or marks["peaks"][-1][0] != col
                style = dict(marker="o", ms=7, mfc="none", mec="k", mew=1.4, ls="none")
                ax.plot([tp], [y], label="peak in the window" if first else None, **style)
                if len(groups) == 1:  # the value, left of the marker near the right edge
                    right = tp > 0.8 * float(history["t"].max())
                    where = dict(xytext=(-8 if right else 6, 6), ha="right" if right else "left")
                    ax.annotate(f"{y:.3g} at {tp:.1f} s", (tp, y), textcoords="offset points", fontsize=8, **where)
                marks["peaks"].append((col, q, m, tp, y))
        ax.set_ylabel(label)
        if "[deg]" in label and spans:
            _angle_limits(ax, groups, col, scale, spans, [p[4] for p in marks["peaks"] if p[0] == col], marks)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if len(groups) <= 8 or spans:
        axes.flat[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig, marks


def _label_unit(ax) -> str:
    """The unit in an axis' y label ("alpha [deg]" -> "deg"; "" without one)."""
    text = ax.get_ylabel()
    return text[text.rfind("[") + 1 : text.rfind("]")] if "[" in text else ""


def _angle_limits(ax, groups, col, scale, spans, peaks, marks) -> None:
    """Y-limits of an angle panel from its samples inside each member's window and its peaks,
    with a margin; a note names the range of the samples left outside the limits."""
    inside, every = list(peaks), []
    windows = {m: (a, b) for m, a, b in spans}
    for member, g in groups.items():
        y = g[col].to_numpy() * scale
        every.append(y[np.isfinite(y)])
        if member in windows:
            a, b = windows[member]
            t = g["t"].to_numpy()
            sel = (t >= a) & (t <= b) & np.isfinite(y)
            inside.extend(y[sel].tolist())
    if not inside:
        return
    lo, hi = min(inside), max(inside)
    pad = max(ANGLE_MARGIN * (hi - lo), ANGLE_MARGIN_DEG)
    lo, hi = lo - pad, hi + pad
    ax.set_ylim(lo, hi)
    marks["limits"][col] = (lo, hi)
    y = np.concatenate(every) if every else np.zeros(0)
    out = y[(y < lo) | (y > hi)]
    if out.size:
        marks["clipped"][col] = (float(out.min()), float(out.max()))
        ax.text(
            0.99,
            0.02,
            f"y-axis from the window's data: {out.size} samples off scale ({out.min():.3g} to {out.max():.3g} "
            f"{_label_unit(ax)})",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
            color="0.35",
        )


# --- campaign report figures (taichi_launch.analysis.report). Inputs are already in display units. ---


#: Margins of a panel grid in inches (left, right, bottom, top, top with a title, gap between
#: columns, gap between rows): room for 10-point tick labels of up to 6 characters and an axis
#: label on each side (the report's panels: units km, kPa, deg, kN, member counts).
GRID_MARGINS_IN = (0.9, 0.2, 0.6, 0.2, 0.5, 0.95, 0.75)


def _grid(n_panels: int, ncols: int, panel_size=(4.6, 3.4)):
    """A figure with n_panels axes in rows of ncols (extra axes removed); returns fig, axes list
    (:func:`_finish` lays it out with GRID_MARGINS_IN)."""
    ncols = max(1, min(ncols, n_panels))
    nrows = -(-n_panels // ncols)
    fig, axes = _pyplot().subplots(nrows, ncols, figsize=(panel_size[0] * ncols, panel_size[1] * nrows), squeeze=False)
    flat = list(axes.flat)
    for ax in flat[n_panels:]:
        ax.remove()
    return fig, flat[:n_panels]


def _fixed_layout(fig, title: bool) -> None:
    """Place the panels of a :func:`_grid` figure with the fixed margins GRID_MARGINS_IN
    (inches; rows and columns from its grid). Unlike tight_layout this does not lay every tick
    label out once more before the figure is drawn (~27 % of drawing a report's figures)."""
    nrows, ncols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry()
    w, h = fig.get_size_inches()
    left, right, bottom, top, top_title, gap_x, gap_y = GRID_MARGINS_IN
    top = top_title if title else top
    ax_w = (w - left - right - (ncols - 1) * gap_x) / ncols
    ax_h = (h - bottom - top - (nrows - 1) * gap_y) / nrows
    fig.subplots_adjust(
        left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, wspace=gap_x / ax_w, hspace=gap_y / ax_h
    )


def _finish(fig, path, title: str, dpi: int = 100) -> Path:
    """Title, lay out (:func:`_fixed_layout`), write and close a :func:`_grid` figure."""
    path = Path(path)
    if title:
        fig.suptitle(title)
    _fixed_layout(fig, bool(title))
    fig.savefig(path, dpi=dpi)
    _pyplot().close(fig)
    return path


@_figure
def boxplot_panels(panels, path: str | Path, title: str = "") -> Path:
    """Boxplots (median, IQR box, 1.5 IQR whiskers, outliers) of member peaks (Figs. 6.1–6.4).

    panels: [(ylabel, {box label: (N,) values})], one axis per panel, one box per entry.
    """
    cols = len(panels) if len(panels) <= 3 else 3  # at most three a row: readable labels
    fig, axes = _grid(len(panels), cols, panel_size=(3.2 + 1.2 * max(len(b) for _, b in panels), 4.2))
    for ax, (ylabel, boxes) in zip(axes, panels):
        data = [np.asarray(v, dtype=float)[np.isfinite(v)] for v in boxes.values()]
        ax.boxplot(data, flierprops=dict(markersize=3, alpha=0.5))
        ax.set_xticks(range(1, len(data) + 1), list(boxes))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    return _finish(fig, path, title)


@_figure
def histogram_panels(panels, path: str | Path, title: str = "", bins: int = 40) -> Path:
    """Histograms of member peaks with vertical marker lines.

    panels: [(xlabel, (N,) values, {marker label: value})].
    """
    fig, axes = _grid(len(panels), 2)
    for ax, (xlabel, values, markers) in zip(axes, panels):
        v = np.asarray(values, dtype=float)
        ax.hist(v[np.isfinite(v)], bins=bins, color="tab:blue", alpha=0.75)
        for (label, x), color in zip(markers.items(), ("k", "tab:orange", "tab:red", "tab:purple")):
            ax.axvline(x, color=color, lw=1.2, ls="--", label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("members")
        ax.grid(alpha=0.3)
        if markers:
            ax.legend(fontsize=7)
    return _finish(fig, path, title)


@_figure
def convergence_panels(panels, path: str | Path, title: str = "") -> Path:
    """Running mean and running percentile with its CI bounds (NaN: no bound) vs member count, log x.

    panels: [(ylabel, n (M,), mean (M,), pct (M,), pct_lo (M,), pct_hi (M,), pct label)].
    """
    fig, axes = _grid(len(panels), 2)
    for ax, (ylabel, n, mean, pct, lo, hi, label) in zip(axes, panels):
        ax.plot(n, mean, color="tab:blue", label="running mean")
        ax.plot(n, pct, color="tab:red", label=f"running {label}")
        ax.fill_between(n, lo, hi, color="tab:red", alpha=0.2, lw=0)
        ax.plot(n, lo, color="tab:red", lw=0.8, ls="--", label=f"{label} CI bounds")
        ax.plot(n, hi, color="tab:red", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_xlabel("members")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _finish(fig, path, title)


@_figure
def scatter_grid(xs: dict, ys: dict, path: str | Path, title: str = "") -> Path:
    """Scatter of each y against each x (one row per y; a 2-column grid for one x).

    xs/ys: {axis label: (N,) values}.
    """
    fig, axes = _grid(len(xs) * len(ys), len(xs) if len(xs) > 1 else 2, panel_size=(3.6, 2.8))
    pairs = [(xl, yl) for yl in ys for xl in xs]
    dense = max((np.size(v) for v in ys.values()), default=0) > 500
    for ax, (xl, yl) in zip(axes, pairs):
        ax.scatter(xs[xl], ys[yl], s=4 if dense else 10, alpha=0.4 if dense else 0.8, lw=0)
        ax.set_xlabel(xl, fontsize=8)
        ax.set_ylabel(yl, fontsize=8)
        ax.grid(alpha=0.3)
    return _finish(fig, path, title)


@_figure
def envelope_panels(panels, path: str | Path, title: str = "") -> Path:
    """Time-history envelopes: min/max lines, 5–95 and 25–75 percentile bands, median.

    panels: [(ylabel, envelope DataFrame with columns t, min, max, P5, P25, P50, P75, P95)].
    """
    fig, axes = _grid(len(panels), 2)
    for ax, (ylabel, env) in zip(axes, panels):
        t = env["t"].to_numpy()
        ax.fill_between(t, env["P5"], env["P95"], color="tab:blue", alpha=0.2, lw=0, label="5–95 %")
        ax.fill_between(t, env["P25"], env["P75"], color="tab:blue", alpha=0.45, lw=0, label="25–75 %")
        ax.plot(t, env["P50"], color="tab:blue", lw=1.2, label="median")
        ax.plot(t, env["min"], color="k", lw=0.6, ls=":", label="min / max")
        ax.plot(t, env["max"], color="k", lw=0.6, ls=":")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _finish(fig, path, title)


@_figure
def band_panels(panels, xlabel: str, path: str | Path, title: str = "", log_x: bool = False) -> Path:
    """Binned envelopes across members against one axis, one panel per quantity.

    panels: [(ylabel, bands DataFrame of statistics.binned_bands in display units, label of the
    upper level p, label of 1 - p)];
    drawn per bin (steps): light band P_(1-p) of the minima to P_p of the maxima, dark band
    median minimum to median maximum, dotted the extreme member.
    """
    fig, axes = _grid(len(panels), 2)
    for ax, (ylabel, b, plab, qlab) in zip(axes, panels):
        x = np.append(b["lo"].to_numpy(), b["hi"].to_numpy()[-1:]) if len(b) else np.zeros(1)

        def step(col, b=b):
            v = b[col].to_numpy()
            return np.append(v, v[-1:]) if len(v) else np.zeros(1)

        kw = dict(step="post", lw=0)
        outer = f"{qlab} of min – {plab} of max"
        ax.fill_between(x, step(f"min_{qlab}"), step(f"max_{plab}"), color="tab:red", alpha=0.2, label=outer, **kw)
        inner = "median min – median max"
        ax.fill_between(x, step("min_P50"), step("max_P50"), color="tab:red", alpha=0.45, label=inner, **kw)
        ax.step(x, step("max"), where="post", color="k", lw=0.6, ls=":", label="extreme member")
        ax.step(x, step("min"), where="post", color="k", lw=0.6, ls=":")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    return _finish(fig, path, title)


@_figure
def overlay_panels(series, panels, path: str | Path, title: str = "") -> Path:
    """Time histories of a few cases overlaid, one line per case.

    series: {case label: history DataFrame of one member}; panels: [(column, ylabel, scale)].
    """
    fig, axes = _grid(len(panels), 2)
    for ax, (col, ylabel, scale) in zip(axes, panels):
        for label, g in series.items():
            ax.plot(g["t"], g[col] * scale, lw=0.9, label=label)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    if series and len(series) <= 12:
        axes[0].legend(fontsize=7)
    return _finish(fig, path, title)


@_figure
def prcc_heatmap(M, inputs, quantities, path: str | Path) -> Path:
    """Heatmap of partial rank correlations M (len(inputs), len(quantities)) in [-1, 1], each cell
    labelled with its value ("n/a" where NaN); inputs, quantities: the row and column labels."""
    M = np.asarray(M, dtype=float)
    fig, ax = _pyplot().subplots(figsize=(1.6 + 1.3 * len(quantities), 1.2 + 0.6 * len(inputs)))
    im = ax.imshow(M, cmap="RdBu_r", vmin=-1.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(quantities)), quantities)
    ax.set_yticks(range(len(inputs)), inputs)
    for (r, c), v in np.ndenumerate(M):
        ax.text(c, r, "n/a" if not np.isfinite(v) else f"{v:.2f}", ha="center", va="center", fontsize=9)
    fig.colorbar(im, ax=ax, label="PRCC")
    ax.set_title("PRCC: dispersed inputs x peaks")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _pyplot().close(fig)
    return Path(path)


@_figure
def impact_scatter(east, north, ellipses, path: str | Path, title: str = "", centre=(0.0, 0.0)) -> Path:
    """Ground impact points (issue 26) in local east / north [km] from the pad, with dispersion
    ellipses and the pad at the origin.

    east, north: (N,) [km]; ellipses: [(label, x (K,), y (K,))] closed curves [km]; centre: the
    mean impact point [km], marked."""
    fig, axes = _grid(1, 1, panel_size=(6.4, 6.0))
    ax = axes[0]
    ax.scatter(east, north, s=6 if np.size(east) > 500 else 12, alpha=0.6, lw=0, label="impact points")
    for (label, x, y), ls in zip(ellipses, ("-", "--", ":", "-.")):
        ax.plot(x, y, color="tab:red", lw=1.0, ls=ls, label=label)
    ax.plot([0.0], [0.0], marker="^", color="k", ls="", label="pad")
    ax.plot([centre[0]], [centre[1]], marker="+", color="tab:red", ms=10, ls="", label="mean impact")
    ax.set_xlabel("east [km]")
    ax.set_ylabel("north [km]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _finish(fig, path, title)


@_figure
def orbit_scatter(perigee, apogee, inclination, reached, threshold, path: str | Path, title: str = "") -> Path:
    """The insertion orbits of an orbital ascent: perigee against apogee altitude [km] and
    inclination [deg] against perigee altitude, one dot per member (N,) each; reached (N,) bool
    (filled dots) and the perigee threshold [km] (a dashed line); the dotted diagonal of the first
    panel is a circular orbit. Non-finite values (an escape orbit's apogee) are left out."""
    perigee, apogee, inclination = (np.asarray(x, dtype=float) for x in (perigee, apogee, inclination))
    reached = np.asarray(reached, dtype=bool)
    fig, axes = _grid(2, 2)
    for ax, (x, y, ylabel) in zip(
        axes, ((perigee, apogee, "apogee altitude [km]"), (perigee, inclination, "inclination [deg]"))
    ):
        ok = np.isfinite(x) & np.isfinite(y)
        ax.scatter(x[ok & reached], y[ok & reached], s=14, color="tab:blue", label="reached orbit")
        ax.scatter(
            x[ok & ~reached], y[ok & ~reached], s=14, facecolors="none", edgecolors="tab:red", label="not reached"
        )
        ax.axvline(threshold, color="k", lw=0.8, ls="--", label=f"perigee {threshold:g} km")
        ax.set_xlabel("perigee altitude [km]")
        ax.set_ylabel(ylabel)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    ok = np.isfinite(perigee) & np.isfinite(apogee)
    if ok.any():
        lo, hi = float(min(perigee[ok].min(), threshold)), float(apogee[ok].max())
        axes[0].plot([lo, hi], [lo, hi], color="k", lw=0.6, ls=":")
    return _finish(fig, path, title)


@_figure
def running_load_panels(panels, path: str | Path, title: str = "") -> Path:
    """Running-load envelopes against the station (issue 28), one panel per load.

    panels: [(ylabel, table)] with the table of report.running_load_table for one load in
    display units: columns ``x_m`` (station [m]), ``P50``, ``P99``, ``P99_lo``, ``P99_hi``,
    ``P99.865``, ``P99.865_lo``, ``P99.865_hi``, ``extreme`` (the extreme member's peaks) and,
    where given, ``allowable``. Drawn against x: the median member (nominal), the P99 and
    P99.865 design lines with their confidence bands (an open bound drawn to the sample max),
    the extreme member dotted, the allowable dashed.
    """
    fig, axes = _grid(len(panels), 1, panel_size=(9.0, 3.6))
    for ax, (ylabel, t) in zip(axes, panels):
        x = t["x_m"].to_numpy()
        ax.plot(x, t["P50"], color="tab:blue", lw=1.2, label="P50 (nominal: the median member)")
        for lab, color in (("P99", "tab:orange"), ("P99.865", "tab:red")):
            lo = t[f"{lab}_lo"].to_numpy()
            hi = np.where(np.isfinite(t[f"{lab}_hi"]), t[f"{lab}_hi"], t["extreme"])
            ax.fill_between(x, lo, hi, color=color, alpha=0.18, lw=0)
            ax.plot(x, t[lab], color=color, lw=1.4, label=f"{lab} design line (95 % CI band)")
        ax.plot(x, t["extreme"], color="k", lw=0.8, ls=":", marker=".", ms=3, label="extreme member")
        if "allowable" in t:
            ax.plot(x, t["allowable"], color="tab:green", lw=1.0, ls="--", label="allowable")
        ax.set_xlabel("station x [m] (body axes, from the base; nose at the right)")
        ax.set_ylabel(ylabel)
        ax.set_xlim(x.min(), x.max())
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    return _finish(fig, path, title)
