"""The ``taichi-launch`` command: simulate, campaign, report, replay, export, compare, bench.

Conventions: results (tables, the paths written) go to stdout; messages and progress go to
stderr through ``logging`` (``-q``: warnings and errors only, no progress bar; ``-v``: debug
messages, Taichi's banner and log). Bad input (a file, a key, an option value) ends with one
line ``taichi-launch: error: ...`` on stderr and exit status 2; a replay outside its tolerance
exits 1. Files are SI (angles in rad) with the unit of each CSV column in its header
(``alpha[rad]``); printed tables use the report's units (deg, kPa, kN), named in their headers.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import time
from pathlib import Path

from taichi_launch import __version__
from taichi_launch.errors import InputError

log = logging.getLogger("taichi_launch")

EPILOG = """examples:
  taichi-launch campaign                    run the shipped default campaign (1,000 members, ~110 s of flight each)
  taichi-launch campaign mc_seed --members 50 --set simulation.duration_s=5
  taichi-launch campaign --list             the shipped campaigns
  taichi-launch simulate --duration 60 --seed 1 2 3
  taichi-launch report reports/default --single-file
  taichi-launch replay reports/default --member 7 --out reports/replay-7
  taichi-launch export reports/default --format netcdf
  taichi-launch compare reports/mc_seed reports/mc_seed_k_sigma
  taichi-launch weather era5.nc --site 5.24,-52.77 --times all --out winds/june
  taichi-launch help campaign               options of one command
Outputs go to ./reports/ unless --out is given."""


def _reports() -> Path:
    """The default output root: ./reports in the working folder."""
    return Path.cwd() / "reports"


# --------------------------------------------------------------------------- option types
def _number(kind, lo=None, lo_open=False, what="", hi=None):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}{what}, found {text!r}"
            ) from None
        if kind is float and v != v:
            raise argparse.ArgumentTypeError(f"expected a number{what}, found {text!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"expected a value {'>' if lo_open else '>='} {lo}{what}, found {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"expected a value <= {hi}{what}, found {text!r}")
        return v

    return parse


POSITIVE_S = _number(float, 0.0, True, " [s] > 0")
POSITIVE_INT = _number(int, 1)
NONNEG_INT = _number(int, 0)
SEED = _number(int, 0, what=" (a 64-bit unsigned seed)", hi=2**64 - 1)
NONNEG_FLOAT = _number(float, 0.0)
FLOAT = _number(float)


# --------------------------------------------------------------------------- output folders
def _fresh_folder(base: Path) -> Path:
    """base/<YYYYmmdd-HHMMSS>, with -2, -3, ... appended when that folder exists."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out, k = base / stamp, 2
    while out.exists():
        out, k = base / f"{stamp}-{k}", k + 1
    return out


def _writable_folder(out: Path, force: bool, option: str = "--out", create: bool = True) -> Path:
    """``out`` created (``create``; else only checked); a non-empty existing folder needs --force
    (files are then replaced)."""
    if out.exists() and not out.is_dir():
        raise InputError("a folder, not a file", column=option, found=str(out))
    if out.exists() and any(out.iterdir()) and not force:
        raise InputError("an empty or new folder (pass --force to write over its files)", column=option, found=str(out))
    if not create:
        for parent in out.parents:  # a path through a file fails now, not after the run
            if parent.exists():
                if not parent.is_dir():
                    raise InputError("a folder path (a part of it is a file)", column=option, found=str(out))
                break
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from taichi_launch.batch import storage

        raise storage.io_error(exc, out, resume=False) from None
    return out


ARCHS = ("cpu", "cuda", "vulkan", "metal", "opengl", "gpu")


def _init_taichi(arch: str) -> None:
    """Initialise Taichi (kernels.runtime.init, the one ti.init); an arch this machine lacks is
    bad input (exit 2), not a traceback."""
    from taichi_launch.kernels import runtime

    try:
        runtime.init(arch)
    except RuntimeError as exc:
        raise InputError(f"a Taichi arch available on this machine ({exc})", column="--arch", found=arch) from None


# --------------------------------------------------------------------------- simulate
def _add_simulate(sub, common):
    p = sub.add_parser(
        "simulate",
        parents=[common],
        help="run one trajectory (or a few seeds) and write its history, summary and figure",
        description="Run one trajectory per seed "
        "(numpy reference by default) and write history.parquet/.csv, summary.parquet/"
        ".csv and trajectory.png into a fresh folder reports/simulate/<date-time>/ "
        "(or --out DIR). CSV values are SI (angles in rad), each header names its unit.",
    )
    p.add_argument(
        "vehicle", nargs="?", default=None, help="vehicle TOML file (default: the shipped reference launcher)"
    )
    p.add_argument(
        "--wind",
        default=None,
        metavar="FILE",
        help="mean-wind CSV, altitude [m] and wind [m/s] (default: the shipped moderate_ned.csv); 'none' = calm",
    )
    p.add_argument(
        "--seed",
        type=SEED,
        nargs="+",
        default=[1],
        metavar="N",
        help="turbulence seed(s) [-], one member each (default 1)",
    )
    p.add_argument(
        "--k-sigma", type=NONNEG_FLOAT, default=1.0, metavar="X", help="turbulence intensity scale [-] (default 1)"
    )
    p.add_argument("--k-north", type=FLOAT, default=1.0, metavar="X", help="north mean-wind scale [-] (default 1)")
    p.add_argument("--k-east", type=FLOAT, default=1.0, metavar="X", help="east mean-wind scale [-] (default 1)")
    # every simulation option of the one schema (taichi_launch/core/options.py, docs/options.md)
    from taichi_launch.core import options

    options.add_cli_flags(p)
    p.add_argument(
        "--allow-coarse-dt",
        action="store_true",
        help="accept a time step above 0.1 s, which the TVC loop, attitude and turbulence models do not resolve",
    )
    p.add_argument(
        "--backend", choices=["numpy", "taichi"], default="numpy", help="numpy reference (default) or the Taichi kernel"
    )
    p.add_argument(
        "--arch",
        choices=ARCHS,
        default="cpu",
        help="Taichi arch for --backend taichi: cpu (default), cuda, vulkan, metal, opengl, gpu",
    )
    p.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default: a fresh reports/simulate/<date-time>/)"
    )
    p.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args) -> int:
    """Run the trajectories, write the files, print the summary table (deg, kPa, kN)."""
    import numpy as np

    from taichi_launch import api
    from taichi_launch.analysis import export, plots
    from taichi_launch.batch import limits
    from taichi_launch.core import options

    kw = options.cli_keywords(args)
    wind = api.DEFAULT_WIND if args.wind is None else (None if args.wind.lower() == "none" else args.wind)
    duration = kw.get("duration", options.default("duration"))
    dt = kw.get("dt", options.default("dt"))
    limits.check_dt(dt, args.allow_coarse_dt, lambda exp, found: InputError(exp, column="--dt", found=found))
    decimation = kw.get("decimation", options.default("decimation"))
    if dt > 0 and duration > 0 and decimation >= 1:  # otherwise make_setup says what is wrong
        n_samples = max(1, int(round(duration / dt))) // int(decimation) + 1
        n = len(args.seed)
        limits.check_memory(n, n, n, n, n_samples, column="--duration", advice="lower --duration or raise --decimation")
    if args.backend == "taichi":
        _init_taichi(args.arch)
    out = _writable_folder(Path(args.out), args.force, create=False) if args.out else None
    log.debug("simulate: %d member(s) x %g s on %s", len(args.seed), duration, args.backend)
    if args.backend == "taichi":
        from taichi_launch.batch.run import compile_message

        log.info(compile_message())
    from taichi_launch.batch.run import RunProgress

    where = "the numpy reference" if args.backend == "numpy" else f"the Taichi kernel ({args.arch})"
    setup = api.make_setup(  # checked before anything is said (a bad input: its one error line)
        args.vehicle or api.DEFAULT_VEHICLE,
        wind,
        seed=np.array(args.seed, dtype=np.uint64),
        k_sigma=args.k_sigma,
        k_n=args.k_north,
        k_e=args.k_east,
        **kw,
    )
    intro = f"simulate: {len(args.seed)} member(s) x {{duration}} s of flight on {where}"
    progress = RunProgress("simulate", setup.n_steps * setup.dt, intro)
    progress.start()
    with progress:
        res = api.run(setup, backend=args.backend, arch=args.arch, progress=progress)
    turbulence = kw.get("turbulence", options.default("turbulence"))
    if out is None:
        out = _fresh_folder(_reports() / "simulate")
    _writable_folder(out, True)  # created only now that the run succeeded
    export.write_parquet(res.history, out / "history.parquet")
    export.write_csv(res.history, out / "history.csv")
    export.write_parquet(res.summary, out / "summary.parquet")
    export.write_csv(res.summary, out / "summary.csv")
    rule = _window_rule_of(kw)
    fig = plots.trajectory_page(
        res.history,
        out / "trajectory.png",
        title=f"taichi-launch simulate - seeds {args.seed}, turbulence {turbulence}\nanalysis window "
        + rule.replace("; closes", ";\ncloses"),
        summary=res.summary,
    )
    _print_member_table(res.summary)
    print(window_line(res.summary, rule))
    print(
        f"written to {out}: history.parquet/.csv, summary.parquet/.csv (SI, angles in rad, "
        f"units in the CSV headers), {fig.name}"
    )
    return 0


#: The peaks of the per-member table of simulate and replay: (quantity, header).
MEMBER_TABLE = (
    ("alpha", "alpha"),
    ("beta", "beta"),
    ("q_dyn", "q_max"),
    ("q_alpha_tot", "q.alpha_tot"),
    ("f_y", "F_y"),
    ("f_z", "F_z"),
    ("f_n", "F_n"),
    ("m_n", "M_n,mrp"),
    ("n_lat", "n_lat"),
)


def _window_rule_of(kw: dict) -> str:
    """The analysis window's rule of a simulate run in words (its --window-* flags, else the
    options' defaults; report.window_rule)."""
    from taichi_launch.analysis.report import window_rule
    from taichi_launch.core import options

    window = {o.name: kw.get(o.kw, o.default) if o.kw else o.default for o in options.OPTIONS if o.section == "window"}
    return window_rule(window, kw.get("gate_airspeed", options.default("gate_airspeed")), why=False)


def window_line(summary, rule: str) -> str:
    """ "window: t = 22.6-109.8 s (opened at q_dyn >= 20 kPa ...)": each member's analysis
    window from the summary columns window_start_s / window_end_s (one span when they agree),
    and its rule."""
    import math

    spans = []
    for _, r in summary.iterrows():
        a, b = float(r.get("window_start_s", math.nan)), float(r.get("window_end_s", math.nan))
        spans.append((int(r["member"]), f"t = {a:.1f}-{b:.1f} s" if math.isfinite(a) else "never opened (no peaks)"))
    texts = {t for _, t in spans}
    shown = spans[0][1] if len(texts) == 1 else ", ".join(f"member {m} {t}" for m, t in spans)
    return f"window: {shown} ({rule})"


def print_peaks(row, heading: str) -> None:
    """A member's §6.2 peaks (every quantity of system.QUANTITIES in the summary row, in the
    report's units) with their time, altitude, Mach number and whether the peak is on an edge
    of the analysis window."""
    import math

    from taichi_launch.analysis import statistics
    from taichi_launch.core import system

    print(heading)
    print(f"  {'quantity':<12} {'peak':>10} {'unit':<8} {'t[s]':>7} {'h[km]':>7} {'Mach[-]':>7}  on window edge")
    for q in system.QUANTITIES:
        if f"{q}_max" not in row:
            continue
        unit, factor = statistics.display_value(q)
        v = float(row[f"{q}_max"])

        def get(suffix, f=1.0, digits=2, q=q):
            x = float(row.get(f"{q}{suffix}", math.nan))
            return f"{x * f:.{digits}f}" if math.isfinite(x) else "n/a"

        edge = row.get(f"{q}_on_edge")
        edge_text = "n/a" if edge is None else ("yes" if bool(edge) else "no")
        value = f"{v * factor:.5g}" if math.isfinite(v) else "n/a"
        print(
            f"  {q:<12} {value:>10} {unit:<8} {get('_t_max'):>7} {get('_h_max', 1e-3, 3):>7} "
            f"{get('_mach_max', 1.0, 3):>7}  {edge_text}"
        )


def _print_member_table(s) -> None:
    """The per-member peaks in display units (system.QUANTITY_DECL), the Mach number at max q,
    and a '*' on every peak that sits on the analysis window's first or last step."""
    import numpy as np

    from taichi_launch.analysis import statistics

    cols = [(q, f"{h}[{statistics.display_value(q)[0].replace(' ', '')}]") for q, h in MEMBER_TABLE]
    widths = [max(len(h), 10) for _, h in cols]
    head = f"{'member':>6} {'seed':>6} {'status':>9} {'t_end[s]':>8} " + " ".join(
        f"{h:>{w}}" for (_, h), w in zip(cols, widths)
    )
    print(head + f" {'Mach@qmax':>9}")
    for _, r in s.iterrows():
        vals = []
        for (q, _h), w in zip(cols, widths):
            x = float(r.get(f"{q}_max", np.nan)) * statistics.display_value(q)[1]
            edge = "*" if bool(r.get(f"{q}_on_edge", False)) else " "
            vals.append(f"{x:{w - 1}.4g}{edge}")
        line = f"{int(r.member):6d} {int(r.seed):6d} {r.status:>9} {r.t_end:8.2f} " + " ".join(vals)
        print(line + f" {r.q_dyn_mach_max:9.2f}")
    if any(bool(r.get(f"{q}_on_edge", False)) for _, r in s.iterrows() for q, _ in cols):
        print("* the peak is on the first or last step of the analysis window: the window, not the flight, bounds it")


# --------------------------------------------------------------------------- campaign
def _add_campaign(sub, common):
    p = sub.add_parser(
        "campaign",
        parents=[common],
        help="run (or resume) a campaign and build its report",
        description="Run a campaign in chunks (each saved atomically), resume it if "
        "interrupted, and build its report. A finished folder is not run again: its "
        "report is rebuilt. Without --out the folder is reports/<name>/, or "
        "reports/<name>-<hash>/ when reports/<name>/ holds other options.",
    )
    p.add_argument(
        "file",
        nargs="?",
        default=None,
        metavar="CAMPAIGN",
        help="a campaign TOML file, or the name of a shipped campaign (default: default; see --list)",
    )
    p.add_argument("--list", action="store_true", help="list the shipped campaigns and exit")
    p.add_argument(
        "--members",
        type=POSITIVE_INT,
        default=None,
        metavar="N",
        help="override the member count [-] (campaign.members)",
    )
    p.add_argument(
        "--chunk-size",
        type=POSITIVE_INT,
        default=None,
        metavar="N",
        help="members per saved chunk [-] (campaign.chunk_size)",
    )
    p.add_argument(
        "--backend",
        choices=["taichi", "numpy"],
        default="taichi",
        help="Taichi kernel (default) or the numpy reference",
    )
    p.add_argument(
        "--arch", choices=ARCHS, default="cpu", help="Taichi arch: cpu (default), cuda, vulkan, metal, opengl, gpu"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default reports/<campaign name>/)")
    _add_overrides(
        p,
        "override any campaign key in its units, e.g. --set turbulence.model=milspec, "
        "--set simulation.duration_s=5 [s] (repeatable)",
    )
    p.add_argument("--force", action="store_true", help="delete the output folder's results and start afresh")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (finished chunks are logged instead)")
    p.add_argument(
        "--workers",
        type=POSITIVE_INT,
        default=1,
        metavar="N",
        help="run the chunks in N worker processes [-] (each with its share of the cores); results are "
        "bit-identical to one process",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the chunks on an existing Dask cluster (tcp://HOST:PORT; pip install 'taichi-launch[dask]')",
    )
    p.add_argument(
        "--chunks",
        default=None,
        metavar="LIST",
        help="run only these chunks (0-based indices [-]: 4, 3-5 or 0-2,7), e.g. one task of a SLURM job array "
        "(--chunks $SLURM_ARRAY_TASK_ID); any number of such runs fill one --out folder at once, and a run "
        "without --chunks (or the --chunks run that finds every chunk on disk) combines them",
    )
    p.add_argument(
        "--no-report",
        action="store_true",
        help="combine the results but build no report (later: taichi-launch report OUT)",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="validate the campaign, its vehicle, tables, dispersions (every member) and the output folder, "
        "then exit without writing anything (exit 0: valid; 2: the one-line error)",
    )
    p.set_defaults(func=cmd_campaign)


def _list_campaigns() -> int:
    """The shipped campaigns, one line each in aligned columns: name, members (campaign.members,
    or counted from the list dispersions of a sweep by loading the file), description."""
    import tomllib

    from taichi_launch import resources
    from taichi_launch.batch.config import load_campaign

    rows = []
    for name, path in resources.shipped_campaigns().items():
        try:
            c = tomllib.loads(path.read_text()).get("campaign", {})
        except (OSError, tomllib.TOMLDecodeError):
            c = {}
        n = c.get("members")
        if n is None:  # a sweep: its members are its list dispersions' length
            try:
                n = load_campaign(path).n_members
            except (InputError, OSError, ValueError):
                n = "?"
        rows.append((name, f"{n:,}" if isinstance(n, int) else str(n), c.get("description", "")))
    w_name = max(len(r[0]) for r in rows)
    w_n = max(len("members"), *(len(r[1]) for r in rows))
    print(f"{'campaign':{w_name}}  {'members':>{w_n}}  description")
    for name, n, text in rows:
        print(f"{name:{w_name}}  {n:>{w_n}}  {text}")
    print(f"(files in {resources.shipped_dir('campaigns')})")
    return 0


def cmd_campaign(args) -> int:
    """Run or resume the campaign, print its statistics and the report's path."""
    from taichi_launch import resources
    from taichi_launch.batch import run as camp
    from taichi_launch.batch.config import load_campaign

    if args.list:
        return _list_campaigns()
    overrides = list(args.overrides)
    if args.members is not None:
        overrides.append(f"campaign.members={args.members}")
    if args.chunk_size is not None:
        overrides.append(f"campaign.chunk_size={args.chunk_size}")
    c = load_campaign(resources.campaign_file(args.file), overrides)
    selected = None
    if args.chunks is not None:
        selected = camp.parse_chunks(args.chunks, len(c.chunks()))
        if args.force:
            raise camp.ChunkSelectionError(
                args.chunks, "no --force with it (it would delete the other tasks' chunks): clear the folder first"
            )
    if args.out:
        out = Path(args.out)
    elif args.force:
        out = _reports() / c.name
    else:
        out, note = camp.default_out_dir(c, _reports(), args.backend, args.arch)
        if note:
            log.warning(note)
    if args.check:  # everything validated, nothing written (the Taichi arch is checked by a run)
        if not args.force:
            camp.check_out_dir(c, out, args.backend, args.arch, shared=selected is not None)
        elif out.exists() and not camp._is_campaign_folder_or_empty(out):
            camp.clear_folder(out)  # refuses: another program's folder (nothing is deleted)
        print(
            f"campaign {c.name}: valid ({c.n_members:,} members in {len(c.chunks())} chunk(s), "
            f"{c.config['simulation']['duration_s']:g} s each; output folder {out}); nothing written"
        )
        return 0
    if args.backend == "taichi":
        _init_taichi(args.arch)  # before any folder is made
    if not args.force:
        camp.check_out_dir(c, out, args.backend, args.arch, shared=selected is not None)
    elif not camp._is_campaign_folder_or_empty(out):
        camp.clear_folder(out)  # refuses to delete another folder's files, before anything runs
    log.info(
        "campaign %s: %d members x %g s on %s%s -> %s",
        c.name,
        c.n_members,
        c.config["simulation"]["duration_s"],
        args.backend,
        "/" + args.arch if args.backend == "taichi" else "",
        out,
    )
    show = False if (args.no_progress or not log.isEnabledFor(logging.INFO)) else None
    if args.workers < 1:
        raise InputError("an integer >= 1", column="--workers", found=str(args.workers))
    if selected is not None:
        with _executor(args) as executor:
            part = camp.run_chunks(
                c,
                out,
                selected,
                backend=args.backend,
                arch=args.arch,
                show_progress=show,
                build_report=not args.no_report,
                executor=executor,
            )
        _print_chunks_run(part, c)
        if part.finished is None:
            return 0
        run = part.finished
    else:
        with _executor(args) as executor:
            run = camp.run_campaign(
                c,
                out,
                backend=args.backend,
                arch=args.arch,
                show_progress=show,
                force=args.force,
                build_report=not args.no_report,
                executor=executor,
            )
    _print_campaign_summary(run)
    if args.no_report:
        print(f"results: {out / 'summary.parquet'}, {out / 'history.parquet'} (no report: taichi-launch report {out})")
    else:
        print(f"report: {out / 'report.html'} (and report.md)")
    return 0


@contextlib.contextmanager
def _executor(args):
    """The executor of --workers N (local processes) or --scheduler ADDRESS (a Dask cluster)."""
    from taichi_launch.batch import run as camp

    if args.scheduler is None:
        with camp.local_executor(args.workers, args.backend, args.arch) as ex:
            yield ex
        return
    try:
        from distributed import Client
    except ImportError:
        raise InputError("the dask extra installed (pip install 'taichi-launch[dask]')", column="--scheduler") from None
    try:
        client = Client(args.scheduler, timeout=30)
    except OSError as exc:
        found = f"{args.scheduler} ({exc})"
        raise InputError("a reachable Dask scheduler", column="--scheduler", found=found) from None
    with client:
        yield client.get_executor()


def _print_chunks_run(part, campaign) -> None:
    """What a --chunks run did, and what the folder still lacks."""
    from taichi_launch.batch.run import format_chunks

    n = len(campaign.chunks())
    done = []
    for what, cs in (("run", part.run), ("found on disk", part.found), ("left to another process", part.busy)):
        if cs:
            done.append(f"{what} {format_chunks(cs)}")
    print(f"chunks {format_chunks(part.chunks)} of {campaign.name}: " + ", ".join(done) + f" ({part.wall_s:.1f} s)")
    for c, reason in part.rejected:
        log.warning("chunk %d was damaged (%s) and was run again", c, reason)
    if part.missing:
        print(
            f"{n - len(part.missing)} of {n} chunks on disk in {part.out_dir} (missing {format_chunks(part.missing)}); "
            "the other tasks, or the same command without --chunks, finish the campaign"
        )
    elif part.note:
        print(part.note)


def _insertion_line(s) -> str:
    """One line on the insertion state and orbit of an orbital ascent's members (min-max, km, km/s,
    deg) and how many reached orbit."""
    import math

    from taichi_launch.analysis.report import value_span
    from taichi_launch.core.system import ORBIT_PERIGEE_MIN_M

    deg = 180.0 / math.pi
    return (
        f"insertion ({int(s['insertion_cutoff'].sum())} of {len(s)} at the last burnout): "
        f"{value_span(s['insertion_speed'], 1e-3)} km/s inertial at {value_span(s['insertion_altitude'], 1e-3)} km, "
        f"flight-path angle {value_span(s['insertion_fpa'], deg)} deg; orbit: perigee "
        f"{value_span(s['orbit_perigee_altitude'], 1e-3)} km, apogee {value_span(s['orbit_apogee_altitude'], 1e-3)} km "
        f"(over the equatorial radius), inclination {value_span(s['orbit_i'], deg)} deg; reached orbit (perigee above "
        f"{ORBIT_PERIGEE_MIN_M / 1e3:g} km): {int(s['orbit_reached'].sum())} of {len(s)}"
    )


def _print_campaign_summary(run) -> None:
    from taichi_launch.analysis import statistics

    s = run.summary
    counts = s["status"].value_counts().to_dict()
    print("status: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    statuses = statistics.statuses_for(run.manifest.get("flight_kind"))  # issue 26: an unguided flight lands
    excluded = s[~s["status"].isin(statuses)]
    if len(excluded):
        why = {"diverged": "the state became non-finite in the step ending at", "impact": "ground contact at"}
        parts = []
        for status, rows in excluded.groupby("status"):
            shown = ", ".join(f"{int(r.member)} ({r.t_end:.3g} s)" for r in rows.head(5).itertuples())
            more = f" and {len(rows) - 5} more" if len(rows) > 5 else ""
            parts.append(f"{len(rows)} {status} (member (t_end): {shown}{more}; {why.get(str(status), 'at')} t_end)")
        log.warning("excluded from the statistics (n counts the members used): " + "; ".join(parts))
    for c, reason in getattr(run, "rejected", []):
        log.warning("chunk %d was damaged (%s) and was run again", c, reason)
    if run.manifest.get("kind") == "sensitivity":
        _print_sensitivity(s, run.manifest.get("dispersed", []))
    else:
        table = statistics.to_display(statistics.peak_statistics(s, statuses=statuses))
        table.index = [f"{q}_max" for q in table.index]
        cols = ["unit", "n", "mean", "std", "min", "max", "P50", "P99", "P99_lo", "P99_hi"]
        print(table[cols].to_string(float_format=lambda x: f"{x:.4g}"))
        if run.manifest.get("flight_kind") == "unguided":  # issue 26: the flight products
            from taichi_launch.analysis.report import FLIGHT_TABLE

            used = s[s["status"].isin(statuses)]
            flight = statistics.flight_statistics(used, FLIGHT_TABLE).set_index("quantity")
            print(flight[["n", "mean", "std", "min", "median", "max"]].to_string(float_format=lambda x: f"{x:.4g}"))
    if "orbit_perigee_altitude" in s:  # an orbital ascent: where it ends
        print(_insertion_line(s[s["status"].isin(statistics.DEFAULT_STATUSES)]))
    from taichi_launch.analysis.report import window_edge_counts

    edges = window_edge_counts(s)
    edges = edges[edges.iloc[:, 1] > 0]
    if len(edges):
        log.warning(
            "peaks on the edge of the analysis window (where it starts or ends, not a maximum of the "
            "flight; see [window]): "
            + ", ".join(f"{r.quantity} {r.percent:.1f} % of members" for r in edges.itertuples())
        )
    _print_left_out(s, run.manifest)
    m = run.manifest
    if m.get("stopped"):
        st = m["stopped"]
        cap = st.get("members_cap")
        ran = f"{st['members']} of at most {cap} members run" if cap else f"{st['members']} members run"
        verdict = "stopping rule met, it ended the campaign" if st["met"] else "stopping rule NOT met, the cap ended it"
        print(f"{verdict} ({ran}): {st['reason']}")
    if run.already_complete:
        print(
            f"complete since an earlier run (created {m.get('created', '?')}; its chunks took "
            f"{m.get('wall_s_chunks', float('nan')):.1f} s); report rebuilt in {run.wall_s:.1f} s"
        )
    else:
        resumed = f", {run.chunks_skipped} chunk(s) found on disk" if run.chunks_skipped else ""
        print(
            f"wall time: {run.wall_s:.1f} s this run ({run.chunks_run} chunk(s) simulated{resumed}; "
            f"all chunks {m.get('wall_s_chunks', float('nan')):.1f} s)"
        )


def _print_left_out(s, manifest: dict) -> None:
    """What the statistics and envelopes left out (issue 31): members whose analysis window never
    opened (every peak n/a; all of them: the window's rule explained) and window steps outside the
    envelopes' bins (``n_outside_<axis>``), as warnings."""
    import numpy as np

    from taichi_launch.analysis.report import window_rule

    if "window_start_s" in s:
        never = ~np.isfinite(s["window_start_s"].to_numpy(dtype=float))
        if never.any():
            definition = manifest.get("definition") or {}
            rule = window_rule(
                definition.get("window", {}), definition.get("simulation", {}).get("gate_airspeed_mps"), why=False
            )
            if never.all():
                log.warning(
                    "the analysis window never opened for any of the %d members: every peak is n/a and the "
                    "statistics have n = 0; its rule: %s (set [window], or fly longer: simulation.duration_s)",
                    len(s),
                    rule,
                )
            else:
                shown = ", ".join(str(int(m)) for m in s["member"].to_numpy()[never][:5])
                log.warning(
                    "the analysis window never opened for %d of %d members (%s%s): their peaks are n/a, left out "
                    "of the statistics (window: %s)",
                    int(never.sum()),
                    len(s),
                    shown,
                    " ..." if never.sum() > 5 else "",
                    rule,
                )
    outside = []
    for axis in ("time", "altitude", "mach"):
        col = f"n_outside_{axis}"
        if col in s:
            n = s[col].to_numpy(dtype=float)
            if np.nansum(n) > 0:
                outside.append(f"{axis}: {int(np.nansum(n))} steps of {int((n > 0).sum())} members")
    if outside:
        log.warning(
            "window steps outside the envelopes' bins, left out of the envelopes (widen [envelopes]): %s",
            "; ".join(outside),
        )


def _print_sensitivity(summary, dispersed) -> None:
    """A sensitivity campaign's Tables 6.1–6.3 (one row per case), not Monte Carlo statistics."""
    from taichi_launch.analysis.report import sensitivity_tables

    params = [p for p in dispersed if p != "seed" and p in summary.columns] or ["member"]
    for p, _, shown, held in sensitivity_tables(summary, params):
        print(f"sensitivity to {p} (max |x| and RMS over the run per case{'; held: ' + held if held else ''}):")
        print(shown.to_string(index=False, float_format=lambda x: f"{x:.5g}"))


# --------------------------------------------------------------------------- weather
def _site(text: str):
    """``LAT,LON[,H]`` [deg, deg, m] -> (lat, lon, h or None)."""
    parts = text.split(",")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(v == v for v in values) or not -90.0 <= values[0] <= 90.0:
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,H] (deg, deg, m; latitude in [-90, 90]), found {text!r}")
    return values[0], values[1], (values[2] if len(values) == 3 else None)


def _add_weather(sub, common):
    w = sub.add_parser(
        "weather",
        parents=[common],
        help="real winds and air: ERA5/GFS netCDF or a radiosonde sounding to wind and atmosphere CSVs",
        description="Convert a weather file to the wind CSV and atmosphere CSV a campaign names "
        "(docs/formats.md, 'Real weather'): an ERA5 or GFS pressure-level netCDF at --site "
        "(bilinear) and --time (linear in time), or a University of Wyoming TEXT:LIST / IGRA2 "
        "sounding (at its station). --times writes one pair per time (a season) with winds.toml, the "
        "campaign lines that choose among them (dispersions.environment.wind_file). Provenance "
        "(file, sha256, site, time, interpolation) in each file's header.",
    )
    w.add_argument("file", metavar="FILE", help="ERA5/GFS netCDF (.nc), Wyoming TEXT:LIST or IGRA2 sounding text")
    w.add_argument("--site", type=_site, default=None, metavar="LAT,LON[,H]", help="site [deg, deg, m] (netCDF)")
    w.add_argument(
        "--time", default=None, metavar="ISO", help="UTC time, e.g. 2024-06-01T12:00 (default: the only one)"
    )
    w.add_argument(
        "--times",
        default=None,
        metavar="all|START/END[/STEP]",
        help="many times: every time in the file, the file's times in [START, END], or START, START+STEP, ... "
        "(netCDF; STEP as 6h, 1d)",
    )
    w.add_argument(
        "--time-rule",
        choices=["linear", "nearest"],
        default="linear",
        help="netCDF: between file times (default linear)",
    )
    w.add_argument("--frame", choices=["NED", "ENU"], default="NED", help="frame of the wind files (default NED)")
    w.add_argument(
        "--calm-above",
        type=_number(float, 0.0, True, " [m] > 0"),
        default=None,
        metavar="H",
        help="add a row of zero wind at H [m] (default: none; above the top the run holds the top wind, counted)",
    )
    w.add_argument(
        "--above",
        choices=["us76", "hold"],
        default="us76",
        help="atmosphere above the data's top: US76 rows to 1,000 km (default) or none (the run holds the top's air)",
    )
    w.add_argument("--no-atmosphere", action="store_true", help="write the wind files only")
    w.add_argument(
        "--superadiabatic",
        choices=["error", "keep", "drop"],
        default="error",
        help="a sounding's superadiabatic layer: an error (default), kept, or its upper temperature left out",
    )
    w.add_argument("--out", default=None, metavar="DIR", help="output folder (default reports/weather/<file stem>)")
    w.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    w.set_defaults(func=cmd_weather)


def cmd_weather(args) -> int:
    """taichi-launch weather: write the profiles, print one line per file written and a summary."""
    import numpy as np

    from taichi_launch.inputs.weather_import import import_weather

    out = Path(args.out) if args.out else _reports() / "weather" / Path(args.file).stem
    _writable_folder(out, args.force)
    lat, lon, h = args.site if args.site else (None, None, None)
    done = import_weather(
        args.file,
        out,
        frame=args.frame,
        calm_above_m=args.calm_above,
        above=args.above,
        atmosphere=not args.no_atmosphere,
        lat_deg=lat,
        lon_deg=lon,
        site_h_m=h,
        time=args.time,
        times=args.times,
        time_rule=args.time_rule,
        superadiabatic=args.superadiabatic,
    )
    for d in done:
        p = d.profile
        ok = np.all(np.isfinite(p.wind_N), axis=1)
        top = float(np.max(np.linalg.norm(p.wind_N[ok], axis=1))) if ok.any() else float("nan")
        when = "untimed" if np.isnat(d.time) else np.datetime_as_string(d.time, unit="m")
        for key, value in p.provenance.items():  # -v: where each profile came from
            log.debug("%s %s: %s", when, key, value)
        print(
            f"{when}: {d.wind}{'' if d.atmosphere is None else ' ' + str(d.atmosphere)} "
            f"({int(ok.sum())} wind levels {p.altitude_m[0]:.0f}-{p.altitude_m[-1]:.0f} m, max wind {top:.1f} m/s)"
        )
    print(f"{len(done)} profile(s) from {Path(args.file).name} -> {out} (campaign lines: {out / 'winds.toml'})")
    return 0


# --------------------------------------------------------------------------- report, replay, export, compare
def _add_folder_commands(sub, common):
    r = sub.add_parser(
        "report",
        parents=[common],
        help="rebuild the report of a campaign folder",
        description="Rebuild report.html and report.md of a complete campaign folder from its saved Parquet files.",
    )
    r.add_argument("out", metavar="OUT", help="campaign output folder")
    r.add_argument(
        "--single-file",
        action="store_true",
        help="also write report-single.html: one HTML file with every figure and table "
        "embedded (no external reference), to send or archive",
    )
    r.set_defaults(func=cmd_report)

    rp = sub.add_parser(
        "replay",
        parents=[common],
        help="re-run one member of a campaign alone on the numpy reference",
        description="Re-run one member alone on the numpy "
        "reference and compare it with the saved summary (bit for bit for a numpy "
        "campaign, 1e-9 relative for a kernel one; exit 1 outside). With --out, "
        "write its full history (CSV with units, Parquet), both summary rows and "
        "its trajectory figure.",
    )
    rp.add_argument("out", metavar="OUT", help="campaign output folder")
    rp.add_argument(
        "--member",
        type=NONNEG_INT,
        required=True,
        metavar="K",
        help="member index [-] (0-based, as in summary.parquet)",
    )
    rp.add_argument(
        "--out",
        dest="dest",
        default=None,
        metavar="DIR",
        help="write history.csv/.parquet, summary.csv and trajectory.png here",
    )
    rp.add_argument("--force", action="store_true", help="write into a non-empty --out folder")
    rp.set_defaults(func=cmd_replay)

    e = sub.add_parser(
        "export",
        parents=[common],
        help="export a campaign's results as CSV or netCDF",
        description="Export a complete campaign folder: --format csv writes "
        "summary.csv, history.csv (units in the headers) and provenance.json into "
        "OUT/export/; --format netcdf writes OUT/<campaign>.nc (xarray Dataset, "
        "units on every variable, provenance as global attributes; needs the "
        "'netcdf' extra: pip install 'taichi-launch[netcdf]').",
    )
    e.add_argument("out", metavar="OUT", help="campaign output folder")
    e.add_argument("--format", choices=["csv", "netcdf"], default="csv", help="csv (default) or netcdf")
    e.add_argument(
        "--dest",
        default=None,
        metavar="PATH",
        help="csv: destination folder (default OUT/export); netcdf: file (default OUT/<campaign>.nc)",
    )
    e.set_defaults(func=cmd_export)

    c = sub.add_parser(
        "compare",
        parents=[common],
        help="compare two campaign folders side by side",
        description="Peak statistics of two complete campaigns side by side with "
        "their confidence intervals, their boxplots and envelopes overlaid, as "
        "compare.html/.md (deg, kPa, kN).",
    )
    c.add_argument("out_a", metavar="OUT_A", help="first campaign folder")
    c.add_argument("out_b", metavar="OUT_B", help="second campaign folder")
    c.add_argument(
        "--out",
        dest="dest",
        default=None,
        metavar="DIR",
        help="output folder (default reports/compare-<A>-vs-<B>/; rewritten)",
    )
    c.add_argument(
        "--single-file", action="store_true", help="also write compare-single.html with every figure and table embedded"
    )
    c.set_defaults(func=cmd_compare)


def cmd_report(args) -> int:
    """Rebuild the report (and the one-file copy with --single-file)."""
    from taichi_launch.analysis import report
    from taichi_launch.batch import run as camp

    html, md = camp.make_report(Path(args.out))
    print(f"report: {html} (and {md.name})")
    if args.single_file:
        print(f"single-file report: {report.single_file_html(html)}")
    return 0


def cmd_replay(args) -> int:
    """Replay one member; with --out write its history, summaries and figure."""
    import pandas as pd

    from taichi_launch.analysis.report import read_provenance, window_rule
    from taichi_launch.batch import run as camp

    dest = _writable_folder(Path(args.dest), args.force) if args.dest else None
    intro = f"replay: member {args.member} of {args.out} alone, {{duration}} s of flight on the numpy reference"
    with camp.RunProgress(f"replay member {args.member}", intro=intro) as progress:
        r = camp.replay_member(Path(args.out), args.member, progress=progress)
    print(
        f"member {args.member}: status saved {r.saved['status']}, replayed {r.new['status']}; "
        f"largest relative difference over the summary columns {r.worst:.3g} "
        f"(campaign backend {r.backend}, tolerance {r.tolerance:g})"
    )
    definition = read_provenance(Path(args.out)).get("definition") or {}
    rule = window_rule(
        definition.get("window", {}), definition.get("simulation", {}).get("gate_airspeed_mps"), why=False
    )
    print(window_line(pd.DataFrame([r.new]), rule))
    print_peaks(r.new, f"peaks of member {args.member} (replayed; max |x| inside the window):")
    if dest is not None:
        from taichi_launch.analysis import export, plots

        export.write_parquet(r.history, dest / "history.parquet")
        export.write_csv(r.history, dest / "history.csv")
        rows = pd.DataFrame([r.saved, r.new]).reset_index(drop=True)
        rows.insert(0, "source", ["saved", "replayed"])
        export.write_csv(rows, dest / "summary.csv")
        fig = plots.trajectory_page(
            r.history,
            dest / "trajectory.png",
            title=f"replay of member {args.member} of {Path(args.out).name}\nanalysis window "
            + rule.replace("; closes", ";\ncloses"),
            summary=pd.DataFrame([r.new]),
        )
        print(
            f"written to {dest}: history.parquet/.csv (SI, units in the CSV headers), summary.csv "
            f"(saved and replayed rows), {fig.name}"
        )
    return 0 if r.worst <= r.tolerance else 1


def cmd_export(args) -> int:
    """Export a campaign folder."""
    from taichi_launch.analysis import export

    paths = export.export_campaign(Path(args.out), args.format, args.dest)
    for p in paths:
        print(f"written: {p}")
    return 0


def cmd_compare(args) -> int:
    """Compare two campaign folders; print the side-by-side table and the page's path."""
    from taichi_launch.analysis import compare, report

    a, b = Path(args.out_a), Path(args.out_b)
    dest = Path(args.dest) if args.dest else _reports() / f"compare-{a.name}-vs-{b.name}"
    res = compare.compare(a, b, dest)
    t = res.table
    fmt = {"float_format": lambda x: f"{x:.4g}", "index": False}
    print(compare.per_campaign(t, res.labels[0], res.labels[1]).to_string(**fmt))
    print(t[["quantity", *[c for c in t.columns if c.endswith(("overlap", "B/A"))]]].to_string(**fmt))
    print(f"comparison: {res.html} (and {res.markdown.name})")
    if args.single_file:
        print(f"single-file comparison: {report.single_file_html(res.html)}")
    return 0


def _add_overrides(p, help_text: str) -> None:
    """The repeatable ``--set KEY=VALUE`` campaign-key overrides (into ``args.overrides``)."""
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help_text)


# --------------------------------------------------------------------------- bench, help
def _add_bench(sub, common):
    p = sub.add_parser(
        "bench",
        parents=[common],
        help="measure member-steps/s of the kernel, numpy and a scalar loop",
        description="Benchmark: kernel vs numpy vs a "
        "one-member-at-a-time loop on the same physics; CSV to reports/bench/.",
    )
    p.add_argument(
        "--members",
        type=POSITIVE_INT,
        nargs="+",
        default=None,
        metavar="N",
        help="member counts [-] (default 100 1000 10000 100000)",
    )
    p.add_argument(
        "--steps", type=POSITIVE_INT, default=600, metavar="S", help="steps per run [-] (default 600 = 10 s at 60 Hz)"
    )
    p.add_argument(
        "--repeats",
        type=POSITIVE_INT,
        default=3,
        metavar="R",
        help="repetitions [-], the median is reported (default 3)",
    )
    p.add_argument("--quick", action="store_true", help="small sizes only (a smoke run)")
    p.add_argument(
        "--against",
        default=None,
        metavar="REV",
        help="time the kernel of git commit REV and of this checkout side by side, alternating, "
        "--repeats rounds at the first --members count (default 10000): compare.csv",
    )
    p.add_argument(
        "--math",
        action="store_true",
        help="the kernel with libm and with the polynomial transcendentals (TL_KERNEL_MATH) side by side, "
        "alternating, --repeats rounds at the first --members count (default 10000), the first round "
        "from an empty cache (the cold compile): math.csv",
    )
    p.add_argument(
        "--profile",
        action="store_true",
        help="time each part of the step (microkernels on a flight at 40 s, the first --members count, "
        "default 4096) and count its flops: profile.csv and roofline.txt",
    )
    p.add_argument(
        "--campaign",
        default=None,
        metavar="NAME|FILE",
        help="time a campaign's members (all, or the first --members count) on the kernel and on numpy: "
        "members/s and member-steps/s, campaign-<name>.csv",
    )
    p.add_argument(
        "--end-to-end",
        default=None,
        metavar="NAME|FILE",
        help="run `taichi-launch campaign NAME` (with its report) in fresh processes, on an empty "
        "Taichi offline cache and again on the filled one, --repeats rounds alternating: process wall "
        "time and the run's split, end-to-end-<name>.csv (the main job: default)",
    )
    p.add_argument(
        "--numpy-repeats",
        type=int,
        default=1,
        metavar="R",
        help="numpy runs with --campaign [-] (default 1; 0 skips numpy)",
    )
    _add_overrides(
        p,
        "with --campaign, override a campaign key (repeatable), e.g. "
        "--set 'simulation.dt_schedule=[{dt_s = 2.0, coast = true}]'",
    )
    p.add_argument(
        "--numpy-duration",
        type=float,
        default=None,
        metavar="S",
        help="with --campaign, numpy flies only the first S seconds [s] (a whole ascent takes numpy tens of minutes)",
    )
    h = p.add_argument_group("the host of --profile's roofline (each one not given is detected)")
    h.add_argument(
        "--isa",
        default=None,
        choices=["avx512", "avx2", "avx", "sse2", "neon", "scalar"],
        help="the widest float64 vector ISA (default: from the CPU flags)",
    )
    h.add_argument(
        "--fma",
        default=None,
        action=argparse.BooleanOptionalAction,
        help="fused multiply-add present (default: from the CPU flags)",
    )
    h.add_argument(
        "--clock-ghz",
        type=float,
        default=None,
        metavar="GHZ",
        help="the clock [GHz] (default: lscpu's max MHz, else the nominal MHz of /proc/cpuinfo)",
    )
    h.add_argument(
        "--cores",
        type=POSITIVE_INT,
        default=None,
        metavar="N",
        help="the cores [-] (default: the usable CPUs / threads per core)",
    )
    h.add_argument(
        "--fma-units", type=POSITIVE_INT, default=None, metavar="N", help="FMA pipes per core [-] (default 2)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="CSV folder (default reports/bench)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    """Run the benchmark (taichi_launch.tools.bench)."""
    from taichi_launch.tools import bench

    return bench.main(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``taichi-launch`` (all subcommands)."""
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("output")
    g.add_argument(
        "-q",
        "--quiet",
        dest="verbosity",
        action="store_const",
        const=-1,
        default=argparse.SUPPRESS,
        help="warnings and errors only, no progress bar",
    )
    g.add_argument(
        "-v",
        "--verbose",
        dest="verbosity",
        action="store_const",
        const=1,
        default=argparse.SUPPRESS,
        help="debug messages, Taichi's banner and log",
    )
    parser = argparse.ArgumentParser(
        prog="taichi-launch",
        parents=[common],
        description="Launcher-ascent 6-DOF simulator for Monte Carlo campaigns of "
        "aerodynamic loads (numpy reference, Taichi ensemble kernel).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub, common)
    _add_campaign(sub, common)
    _add_folder_commands(sub, common)
    _add_bench(sub, common)
    _add_weather(sub, common)
    h = sub.add_parser("help", help="show the options of a command")
    h.add_argument("topic", nargs="?", default=None, metavar="COMMAND", help="a command name")
    h.set_defaults(func=lambda a: _help(parser, sub, a.topic))
    return parser


def _help(parser, sub, topic) -> int:
    if topic is None:
        parser.print_help()
        return 0
    if topic not in sub.choices:
        raise InputError(f"a command name ({', '.join(sorted(sub.choices))})", column="help", found=topic)
    sub.choices[topic].print_help()
    return 0


class _Handler(logging.StreamHandler):
    """Messages to stderr, through tqdm.write while a progress bar is on screen."""

    def emit(self, record):
        try:
            msg = self.format(record)
            from tqdm import tqdm

            tqdm.write(msg, file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging must not raise
            self.handleError(record)


def setup_logging(verbosity: int) -> None:
    """Logging for the CLI (-1 quiet, 0 normal, 1 verbose) and Taichi's banner and log level.

    Taichi prints its banner at import and its log at ti.init; both are silenced (environment
    ENABLE_TAICHI_HEADER_PRINT and TI_LOG_LEVEL, read by Taichi) unless verbose, or unless the
    user has set those variables.
    """
    level = {-1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}[verbosity]
    root = logging.getLogger("taichi_launch")
    root.handlers[:] = []
    handler = _Handler()
    fmt = "%(levelname)s %(name)s: %(message)s" if verbosity > 0 else "%(message)s"
    handler.setFormatter(_Formatter(fmt))
    root.addHandler(handler)
    root.setLevel(level)
    root.propagate = False
    if verbosity <= 0:
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")
        os.environ.setdefault("TI_LOG_LEVEL", "warn")


class _Formatter(logging.Formatter):
    def format(self, record):
        text = super().format(record)
        if record.levelno >= logging.WARNING and "%(levelname)" not in self._fmt:
            text = f"taichi-launch: {record.levelname.lower()}: {text}"
        return text


def fail(exc: BaseException) -> int:
    """The one error exit: one line on stderr, status 2 (an OSError is worded by
    storage.io_error: the file, what happened, what to do)."""
    if isinstance(exc, OSError):
        from taichi_launch.batch import storage

        exc = storage.io_error(exc, resume=False)
    elif isinstance(exc, MemoryError):
        exc = RuntimeError(
            "out of memory: lower the member count, the chunk size, the saved histories or the duration "
            "(a campaign resumes from its saved chunks with the same command)"
        )
    msg = " ".join(str(exc).split()) or type(exc).__name__
    print(f"taichi-launch: error: {msg}", file=sys.stderr)
    return 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C (the folder's lock released, temporary files removed)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    """Entry point of the ``taichi-launch`` script; returns the exit status.

    OpenBLAS runs on one thread unless OPENBLAS_NUM_THREADS says otherwise (set here, before
    numpy is first imported): the host's BLAS calls are 3x3 products and small factorisations,
    and OpenBLAS's idle worker threads spin against the kernel's threads (~0.15 s of a default
    campaign on 2 cores, docs/performance.md)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return 0
    args = parser.parse_args(argv)
    setup_logging(getattr(args, "verbosity", 0))
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    import signal

    previous = None
    with contextlib.suppress(ValueError):  # not the main thread: leave SIGTERM alone
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    t_start = time.perf_counter()
    log.debug(
        "%s %s: %s",
        parser.prog,
        args.command,
        ", ".join(f"{k}={v!r}" for k, v in sorted(vars(args).items()) if k not in ("func", "verbosity")),
    )
    try:
        rc = args.func(args)
        log.debug("%s: done in %.2f s, exit status %s", args.command, time.perf_counter() - t_start, rc)
        return rc
    except (InputError, ValueError, OSError, MemoryError) as exc:
        return fail(exc)
    except KeyboardInterrupt as exc:
        again = "; run the same command to resume" if args.command == "campaign" else ""
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"taichi-launch: {what}{again}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
