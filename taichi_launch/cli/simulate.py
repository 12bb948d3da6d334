"""``taichi-launch simulate``: one trajectory (or a few seeds), its history, summary and figure;
the peak and window lines printed for a run."""

from __future__ import annotations

from pathlib import Path

from taichi_launch.cli.common import (
    ARCHS,
    FLOAT,
    NONNEG_FLOAT,
    SEED,
    fresh_folder,
    init_taichi,
    log,
    reports_root,
    writable_folder,
)
from taichi_launch.errors import InputError


def add_simulate(sub, common):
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
    given_duration = "duration" in kw
    vehicle = api.load_vehicle(args.vehicle or api.DEFAULT_VEHICLE)  # read once: both calls take it
    kw, note = unguided_defaults(vehicle, kw)
    to_impact = not given_duration and "duration" in kw  # an upper bound: it ends at ground impact
    wind = api.DEFAULT_WIND if args.wind is None else (None if args.wind.lower() == "none" else args.wind)
    duration = kw.get("duration", options.default("duration"))
    dt = kw.get("dt", options.default("dt"))
    limits.check_dt(dt, args.allow_coarse_dt, lambda exp, found: InputError(exp, column="--dt", found=found))
    decimation = kw.get("decimation", options.default("decimation"))
    if dt > 0 and duration > 0 and decimation >= 1:  # otherwise make_setup says what is wrong
        n_samples = max(1, int(round(duration / dt))) // int(decimation) + 1
        n = len(args.seed)
        advice = (
            "give a shorter --duration or raise --decimation" if to_impact else "lower --duration or raise --decimation"
        )
        limits.check_memory(n, n, n, n, n_samples, column="--duration", advice=advice)
    if args.backend == "taichi":
        init_taichi(args.arch)
    out = writable_folder(Path(args.out), args.force, create=False) if args.out else None
    log.debug("simulate: %d member(s) x %g s on %s", len(args.seed), duration, args.backend)
    if args.backend == "taichi":
        from taichi_launch.batch.run import compile_message

        log.info(compile_message())
    from taichi_launch.batch.run import RunProgress

    where = "the numpy reference" if args.backend == "numpy" else f"the Taichi kernel ({args.arch})"
    setup = api.make_setup(  # checked before anything is said (a bad input: its one error line)
        vehicle,
        wind,
        seed=np.array(args.seed, dtype=np.uint64),
        k_sigma=args.k_sigma,
        k_n=args.k_north,
        k_e=args.k_east,
        **kw,
    )
    if note:
        log.info(note)
    at_most = "at most " if to_impact else ""
    intro = f"simulate: {len(args.seed)} member(s) x {at_most}{{duration}} s of flight on {where}"
    progress = RunProgress("simulate", setup.n_steps * setup.dt, intro, bound=to_impact)
    progress.start()
    with progress:
        res = api.run(setup, backend=args.backend, arch=args.arch, progress=progress)
    turbulence = kw.get("turbulence", options.default("turbulence"))
    if out is None:
        out = fresh_folder(reports_root() / "simulate")
    writable_folder(out, True)  # created only now that the run succeeded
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
    from taichi_launch.core import system

    if system.flight_kind(system.build_system(setup)) == "unguided":  # its products (issue 26)
        for line in flight_lines(res.summary):
            print(line)
    print(
        f"written to {out}: history.parquet/.csv, summary.parquet/.csv (SI, angles in rad, "
        f"units in the CSV headers), {fig.name}"
    )
    return 0


#: simulate's flight time for an unguided vehicle when --duration is not given [s]: to ground
#: impact (a member that lands stops there; the sounding rocket lands at about 305 s, 320 s at
#: most over its campaign's 500 members; a ballistic flight of 900 s reaches about 1,000 km).
UNGUIDED_DURATION_S = 900.0


def unguided_defaults(vehicle, kw: dict) -> tuple[dict, str]:
    """simulate's defaults by the kind of flight: an unguided vehicle (guidance "off", from its
    file or --guidance: system.flight_kind "unguided", whose products are the apogee and the
    ground impact) flies past burnout (stop_at_burnout false) unless --stop-at-burnout says
    otherwise, and then for UNGUIDED_DURATION_S unless --duration is given. vehicle: a path or
    Vehicle; kw: the make_setup keywords of the command line. Returns (keywords, a one-line
    note of what was chosen; "" when nothing was). A guided vehicle keeps the schema's defaults
    (stopped at burnout, 120 s)."""
    from taichi_launch import api

    mode = kw.get("guidance") or api.load_vehicle(vehicle).guidance.mode
    if mode != "off" or kw.get("stop_at_burnout", False):
        return kw, ""
    chosen: dict[str, bool | float] = {} if "stop_at_burnout" in kw else {"stop_at_burnout": False}
    if "duration" not in kw:
        chosen["duration"] = UNGUIDED_DURATION_S
    if not chosen:
        return kw, ""
    how = "flown past burnout" if "stop_at_burnout" in chosen else "flown"
    if "duration" in chosen:
        how += f" to its ground impact, where a member stops, for at most {UNGUIDED_DURATION_S:g} s"
    hints = [h for k, h in (("duration", "--duration S"), ("stop_at_burnout", "--stop-at-burnout true")) if k in chosen]
    how += f" ({' or '.join(hints)} to change)"
    if not kw.get("rail_length_m"):  # a fin-stabilised rocket leaves a rail at speed; from the pad it weathercocks
        how += "; from the pad without a launch rail (--rail M to give one)"
    return {**kw, **chosen}, f"simulate: an unguided vehicle (guidance off): {how}"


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


def flight_lines(summary) -> list[str]:
    """The flight products of an unguided flight (issue 26's columns), one line per member that
    has any: "member 0: rail exit at 0.63 s, 38.2 m/s; apogee 102.3 km at 155.4 s; impact at
    305.7 s, 12.1 km from the pad (downrange 11.9 km, crossrange 1.8 km)". A product the member
    did not reach is left out (a flight that ends while climbing says so). simulate prints them
    for an unguided flight (system.flight_kind), whose products they are."""
    import math

    def val(row, col):
        v = row.get(col, float("nan"))
        return float(v) if v is not None and math.isfinite(float(v)) else None

    lines = []
    for _, row in summary.iterrows():
        parts = []
        if (t := val(row, "t_rail_exit")) is not None:
            v = val(row, "v_rail_exit")
            parts.append(f"rail exit at {t:.2f} s" + (f", {v:.1f} m/s" if v is not None else ""))
        t_impact = val(row, "t_impact")
        if (h := val(row, "altitude_apogee")) is not None and (t := val(row, "t_apogee")) is not None:
            v_down = val(row, "v_down_end")  # Earth-relative, NED [m/s]; unknown: not called an apogee
            if t_impact is not None or (v_down is not None and v_down >= 0.0):
                parts.append(f"apogee {h / 1e3:.4g} km at {t:.1f} s")
            elif v_down is None:
                parts.append(f"highest {h / 1e3:.4g} km at {t:.1f} s (no apogee known: no vertical speed at the end)")
            else:  # still climbing
                parts.append(f"no apogee: still climbing at the end ({h / 1e3:.4g} km at {t:.1f} s)")
        if t_impact is not None:
            r, d, c = (val(row, k) for k in ("range_impact", "downrange_impact", "crossrange_impact"))
            where = f", {r / 1e3:.1f} km from the pad" if r is not None else ""
            if d is not None and c is not None:
                where += f" (downrange {d / 1e3:.1f} km, crossrange {c / 1e3:.1f} km)"
            parts.append(f"impact at {t_impact:.1f} s{where}")
        if parts:
            lines.append(f"member {int(row['member'])}: " + "; ".join(parts))
    return lines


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
