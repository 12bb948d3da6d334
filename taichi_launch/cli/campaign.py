"""``taichi-launch campaign``: a campaign file run in chunks into its folder (``--list``: the
shipped campaigns), and what is printed of it."""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

from taichi_launch.cli.common import (
    ARCHS,
    POSITIVE_INT,
    add_overrides,
    init_taichi,
    log,
    reports_root,
)
from taichi_launch.errors import InputError


def add_campaign(sub, common):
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
    add_overrides(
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
        out = reports_root() / c.name
    else:
        out, note = camp.default_out_dir(c, reports_root(), args.backend, args.arch)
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
        init_taichi(args.arch)  # before any folder is made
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
