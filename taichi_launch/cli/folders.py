"""The commands on a campaign folder: ``report``, ``replay``, ``export``, ``compare``."""

from __future__ import annotations

from pathlib import Path

from taichi_launch.cli.common import (
    NONNEG_INT,
    reports_root,
    writable_folder,
)
from taichi_launch.cli.simulate import print_peaks, window_line


def add_folder_commands(sub, common):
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

    dest = writable_folder(Path(args.dest), args.force) if args.dest else None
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
    dest = Path(args.dest) if args.dest else reports_root() / f"compare-{a.name}-vs-{b.name}"
    res = compare.compare(a, b, dest)
    t = res.table
    fmt = {"float_format": lambda x: f"{x:.4g}", "index": False}
    print(compare.per_campaign(t, res.labels[0], res.labels[1]).to_string(**fmt))
    print(t[["quantity", *[c for c in t.columns if c.endswith(("overlap", "B/A"))]]].to_string(**fmt))
    print(f"comparison: {res.html} (and {res.markdown.name})")
    if args.single_file:
        print(f"single-file comparison: {report.single_file_html(res.html)}")
    return 0
