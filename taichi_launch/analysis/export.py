"""Units of the result columns, CSV/Parquet writers that carry them, and campaign exports.

Convention (docs/formats.md): values are SI (angles in rad). Every CSV written by
taichi-launch (``simulate``, ``replay``, ``export --format csv``) names the unit of each
column in its header, ``name[unit]``: ``alpha[rad]``, ``q_dyn[Pa]``, ``t[s]``; ``[-]`` marks a
dimensionless number, a count, an identifier or a text column (``status[-]``). Parquet files
keep the bare column names (code reads them) and store the units as JSON under the schema
metadata key ``taichi_launch.units``. netCDF files (``export --format netcdf``, through
xarray) give each variable ``units`` (UDUNITS spelling, ``"1"`` for dimensionless) and
``long_name`` attributes, and the campaign's provenance as global attributes.

    >>> from taichi_launch.analysis import export
    >>> export.column_unit("alpha_max"), export.column_unit("alpha_t_max")
    ('rad', 's')
    >>> export.unit_header("q_dyn")
    'q_dyn[Pa]'
"""

from __future__ import annotations

import json
import logging
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from taichi_launch.core import finalize as F
from taichi_launch.core import system as S
from taichi_launch.core.setup import INITIAL_DISPERSIBLE, MEMBER_SCALARS
from taichi_launch.core.system import ENVELOPE_AXES
from taichi_launch.errors import InputError
from taichi_launch.results import FINAL_COLUMNS, FLAG_COUNTERS, QUANTITIES, QUANTITY_UNITS

__all__ = [
    "FORMATS",
    "UNITS_KEY",
    "column_unit",
    "unit_header",
    "split_header",
    "with_units",
    "write_csv",
    "read_csv",
    "write_parquet",
    "parquet_units",
    "campaign_dataset",
    "export_campaign",
]

log = logging.getLogger("taichi_launch.export")

FORMATS = ("csv", "netcdf")
#: Parquet schema-metadata key holding {column: unit} as JSON.
UNITS_KEY = b"taichi_launch.units"

#: Units and descriptions of the history columns: the declarations (system.HISTORY, the
#: geodetic and the host-derived columns), each description with its frame.
HISTORY_UNITS = {
    "member": ("-", "member index in the run"),
    **{c.name: (c.unit, S.describe(c)) for c in (*S.HISTORY, *S.HISTORY_GEODETIC, *S.HISTORY_DERIVED)},
}

_FINAL = {c.name: (c.unit, S.describe(c)) for c in S.FINAL}


def _summary_units() -> dict[str, tuple[str, str]]:
    out = {
        "member": ("-", "member index in the campaign"),
        "seed": ("-", "turbulence seed"),
        "status": ("-", "ok | burnout | impact | diverged"),
        "source": ("-", "saved (the campaign's row) or replayed (replay's row)"),
        "n_steps": ("-", "steps accumulated in the peaks and RMS (airspeed >= gate)"),
    }
    out.update({k: ("-", f"member parameter {k} (scale factor)") for k in MEMBER_SCALARS})
    for q in QUANTITIES:
        u = QUANTITY_UNITS[q]
        out[f"{q}_max"] = (u, f"max |{q}| over the run")
        out[f"{q}_t_max"] = ("s", f"time of max |{q}|")
        out[f"{q}_h_max"] = ("m", f"altitude at max |{q}|")
        out[f"{q}_mach_max"] = ("-", f"Mach number at max |{q}|")
        out[f"{q}_rms"] = (u, f"RMS of {q} over the run")
        out[f"{q}_on_edge"] = ("-", f"max |{q}| on the first or last step of the analysis window")
        out[f"{q}_min"] = (u, f"binned envelope: min of {q} (signed) in the bin")
    for axis, _unit, _ in ENVELOPE_AXES:
        out[f"n_outside_{axis}"] = ("-", f"window steps outside the envelopes' {axis} range")
    out.update(
        {
            "axis": ("-", "binned envelope axis: time | altitude | mach"),
            "bin": ("-", "bin index along the axis"),
            "lo": ("s | m | -", "lower bin edge, in the axis' unit"),
            "hi": ("s | m | -", "upper bin edge, in the axis' unit"),
        }
    )
    out["wind.profile"] = ("-", "index of the wind profile the member flew (issue 15)")
    out["wind.profile_name"] = ("-", "the wind profile the member flew: its file name")
    for k in INITIAL_DISPERSIBLE:
        unit = "deg/s" if "rates" in k else ("m/s" if "velocity" in k else "deg")
        out[k] = (unit, f"dispersed initial state: {k}")
    out.update({k: ("-", f"steps flagged: {k[2:].replace('_', ' ')}") for k in FLAG_COUNTERS})
    for k in FLAG_COUNTERS:
        what = k[2:].replace("_", " ")
        out[f"{k[2:]}_t_first"] = ("s", f"time of the first step flagged: {what} (NaN: never)")
        out[f"{k[2:]}_h_first"] = ("m", f"altitude at the first step flagged: {what}")
        out[f"{k[2:]}_mach_first"] = ("-", f"Mach number at the first step flagged: {what}")
    out.update({k: _FINAL[k] for k in FINAL_COLUMNS if k in _FINAL})
    out.update({f"{v.name}_end": (v.unit, v.doc) for v in S.STATE_VARS if v.summary})  # e.g. member_steps_end
    out.update({c.name: (c.unit, S.describe(c)) for c in F.FLIGHT})
    out.update(_INSERTION)
    return out


#: The insertion state and orbit of an orbital ascent (finalize.insertion_columns; SI, rad).
_INSERTION = {
    "insertion_cutoff": ("-", "the end state is the final cut-off (status burnout of the last stage)"),
    **{f"insertion_r_{a}": ("m", f"insertion position, ECI {a}") for a in "xyz"},
    **{f"insertion_v_{a}": ("m/s", f"insertion velocity (inertial), ECI {a}") for a in "xyz"},
    "insertion_altitude": ("m", "insertion |r| minus the equatorial radius earth.radius"),
    "insertion_speed": ("m/s", "insertion inertial speed |v_I|"),
    "insertion_fpa": ("rad", "insertion inertial flight-path angle above the local horizontal"),
    "orbit_a": ("m", "osculating semi-major axis (negative: hyperbola)"),
    "orbit_e": ("-", "osculating eccentricity"),
    "orbit_i": ("rad", "inclination to the ECI equator"),
    "orbit_raan": ("rad", "right ascension of the ascending node (0 for an equatorial orbit)"),
    "orbit_argp": ("rad", "argument of perigee (0 for a circular orbit)"),
    "orbit_nu": ("rad", "true anomaly at insertion"),
    "orbit_perigee_altitude": ("m", "perigee radius minus the equatorial radius earth.radius"),
    "orbit_apogee_altitude": ("m", "apogee radius minus the equatorial radius earth.radius (inf: e >= 1)"),
    "orbit_reached": ("-", "e < 1 and perigee altitude above system.ORBIT_PERIGEE_MIN_M (150 km)"),
    # issue 27: the target orbit of closed-loop guidance and the errors against it (NaN without one)
    "target_perigee_altitude": ("m", "target orbit's perigee radius minus the equatorial radius"),
    "target_apogee_altitude": ("m", "target orbit's apogee radius minus the equatorial radius"),
    "target_inclination": ("rad", "target orbit's inclination"),
    "insertion_perigee_error": ("m", "orbit_perigee_altitude minus target_perigee_altitude"),
    "insertion_apogee_error": ("m", "orbit_apogee_altitude minus target_apogee_altitude"),
    "insertion_inclination_error": ("rad", "orbit_i minus target_inclination"),
}


SUMMARY_UNITS = _summary_units()
_ALL = {**HISTORY_UNITS, **SUMMARY_UNITS}


def _schema_unit(name: str) -> str | None:
    """The unit the simulation's own column declarations give (taichi_launch.core.system, when that
    module declares them), else None."""
    try:
        from taichi_launch.core import system
    except ImportError:
        return None
    for table in ("HISTORY_UNITS", "FINAL_UNITS", "FLIGHT_UNITS"):
        units = getattr(system, table, None)
        if isinstance(units, dict) and name in units:
            return units[name]
    return None


def column_unit(name: str, warn: bool = True) -> str:
    """The unit of a summary or history column ("-" dimensionless, counts, text).

    Looked up in this module's tables, then in the simulation's column declarations, then
    derived from the quantity names (``{q}``, ``{q}_max``/``_rms`` in the quantity's unit,
    ``_t_max`` s, ``_h_max`` m, ``_mach_max`` -). Unknown columns give "?" and a logged
    warning (a column added to the results without a unit; ``warn=False``: no warning)."""
    if name in _ALL:
        return _ALL[name][0]
    unit = _schema_unit(name)
    if unit is not None:
        return unit
    for q, u in QUANTITY_UNITS.items():
        derived = {q: u, f"{q}_max": u, f"{q}_rms": u, f"{q}_t_max": "s", f"{q}_h_max": "m", f"{q}_mach_max": "-"}
        if name in derived:
            return derived[name]
    from taichi_launch.core.finalize import event_unit, running_load_unit, stage_load_unit  # 15, 28
    from taichi_launch.core.system import constant_unit  # 14

    unit = event_unit(name)
    if unit is None:
        unit = stage_load_unit(name)
    if unit is None:
        unit = running_load_unit(name)
    if unit is None:
        unit = constant_unit(name)
    if unit is not None:
        return unit
    if warn:
        log.warning("no unit known for column %r (taichi_launch.analysis.export); written as [?]", name)
    return "?"


def column_description(name: str) -> str:
    """A one-line description of a summary or history column (the name when unknown)."""
    return _ALL.get(name, ("?", name))[1]


def unit_header(name: str) -> str:
    """``name[unit]``, the CSV header of a column."""
    return f"{name}[{column_unit(name)}]"


_HEADER = re.compile(r"^(?P<name>.*)\[(?P<unit>[^\[\]]*)\]$")


def split_header(header: str) -> tuple[str, str]:
    """``"alpha[rad]"`` -> ``("alpha", "rad")``; raises ValueError for a header without a unit."""
    m = _HEADER.match(header)
    if not m:
        raise ValueError(f"CSV header {header!r} has no [unit]")
    return m["name"], m["unit"]


def with_units(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` with every column renamed ``name[unit]``."""
    return df.rename(columns={c: unit_header(c) for c in df.columns})


def write_csv(df: pd.DataFrame, path) -> Path:
    """Write ``df`` as CSV with ``name[unit]`` headers (values as they are: SI, rad)."""
    path = Path(path)
    with_units(df).to_csv(path, index=False)
    return path


def read_csv(path) -> tuple[pd.DataFrame, dict[str, str]]:
    """Read a CSV written by :func:`write_csv`: (DataFrame with bare names, {name: unit})."""
    df = pd.read_csv(path)
    units = dict(split_header(c) for c in df.columns)
    return df.rename(columns={c: split_header(c)[0] for c in df.columns}), units


#: Schema-metadata key of the provenance a campaign writes into its Parquet files.
PROVENANCE_KEY = b"taichi_launch.provenance"


def parquet_table(df: pd.DataFrame, provenance: dict | None = None):
    """The pyarrow Table that :func:`write_parquet` writes: bare column names, {column: unit} in
    the schema metadata and, when given, the provenance dict (JSON) under
    ``taichi_launch.provenance``. The Table holds its own copy of the data."""
    import pyarrow as pa

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[UNITS_KEY] = json.dumps({c: column_unit(c) for c in df.columns}).encode()
    if provenance is not None:
        meta[PROVENANCE_KEY] = json.dumps(provenance, sort_keys=True).encode()
    return table.replace_schema_metadata(meta)


def write_parquet(df: pd.DataFrame, path, provenance: dict | None = None) -> Path:
    """Write ``df`` as Parquet with bare column names, {column: unit} in the schema metadata and,
    when given, the provenance dict (JSON) under ``taichi_launch.provenance``
    (:func:`parquet_table`)."""
    import pyarrow.parquet as pq

    path = Path(path)
    pq.write_table(parquet_table(df, provenance), path)
    return path


def parquet_provenance(path) -> dict:
    """The provenance stored by :func:`write_parquet` ({} for other Parquet files)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[PROVENANCE_KEY]) if PROVENANCE_KEY in meta else {}


def parquet_units(path) -> dict[str, str]:
    """The {column: unit} stored by :func:`write_parquet` ({} for other Parquet files)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[UNITS_KEY]) if UNITS_KEY in meta else {}


def _cf_unit(unit: str) -> str:
    return "1" if unit == "-" else unit


def _history_arrays(history: pd.DataFrame, decimals: int = 9):
    """Long-format history -> (member ids (H,), times (S,), {column: (H, S) array}); NaN where a
    member has no sample (it stopped)."""
    if history is None or len(history) == 0:
        return np.zeros(0, np.int64), np.zeros(0), {}
    t = history["t"].round(decimals).to_numpy()
    members, mi = np.unique(history["member"].to_numpy(), return_inverse=True)
    times, ti = np.unique(t, return_inverse=True)
    arrays = {}
    for col in history.columns:
        if col in ("member", "t"):
            continue
        a = np.full((members.size, times.size), np.nan)
        a[mi, ti] = history[col].to_numpy(dtype=np.float64)
        arrays[col] = a
    return members.astype(np.int64), times, arrays


def campaign_dataset(summary: pd.DataFrame, history: pd.DataFrame, manifest: dict, campaign_toml: str = ""):
    """An xarray Dataset of a campaign: summary variables over ``member``, histories over
    (``history_member``, ``time``), ``units`` and ``long_name`` on every variable, provenance
    (campaign, backend, arch, versions, fingerprint, source, overrides, campaign file as run)
    as global attributes."""
    import xarray as xr

    from taichi_launch import __version__

    data: dict[str, tuple] = {}
    for col in summary.columns:
        if col == "member":
            continue
        values = summary[col].to_numpy()
        if values.dtype == object:
            values = values.astype(str)
        data[col] = ("member", values, {"units": _cf_unit(column_unit(col)), "long_name": column_description(col)})
    h_members, times, arrays = _history_arrays(history)
    for col, arr in arrays.items():
        name = col if col not in data else f"history_{col}"
        data[name] = (
            ("history_member", "time"),
            arr,
            {"units": _cf_unit(column_unit(col)), "long_name": column_description(col)},
        )
    coords = {
        "member": (
            "member",
            summary["member"].to_numpy(np.int64),
            {"units": "1", "long_name": "member index in the campaign"},
        ),
        "history_member": (
            "history_member",
            h_members,
            {"units": "1", "long_name": "members whose time histories were recorded"},
        ),
        "time": ("time", times, {"units": "s", "long_name": "time of the history samples"}),
    }
    ident = manifest.get("identity", {})
    attrs = {
        "title": f"taichi-launch campaign {manifest.get('campaign', '')}",
        "source": f"taichi-launch {__version__}",
        "campaign": manifest.get("campaign", ""),
        "kind": manifest.get("kind", ""),
        "backend": ident.get("backend", ""),
        "arch": ident.get("arch", ""),
        "n_members": int(ident.get("n_members", len(summary))),
        "chunk_size": int(ident.get("chunk_size", 0)),
        "fingerprint": ident.get("fingerprint", ""),
        "created": manifest.get("created", ""),
        "campaign_file": manifest.get("source", ""),
        "overrides": json.dumps(manifest.get("overrides", [])),
        "dispersed": json.dumps(manifest.get("dispersed", [])),
        "versions": json.dumps(manifest.get("versions", {})),
        "campaign_toml": campaign_toml,
        # the structured definition as run (issue 26; campaign_config.campaign_from_definition)
        "campaign_definition": json.dumps(manifest.get("definition", {})),
        "units_note": "SI; angles in rad; '1' = dimensionless",
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def export_campaign(out_dir, fmt: str, dest=None) -> list[Path]:
    """Export a complete campaign folder.

    fmt "csv": ``summary.csv`` and ``history.csv`` (``name[unit]`` headers) and
    ``provenance.json`` (the manifest) in ``dest`` (default ``out_dir/export``). fmt "netcdf":
    one file ``dest`` (default ``out_dir/<campaign>.nc``), see :func:`campaign_dataset`.
    Returns the written paths. Raises InputError for an unknown format, a folder that is not a
    complete campaign, or a missing netCDF backend.
    """
    from taichi_launch.batch import run as camp

    out_dir = Path(out_dir)
    if fmt not in FORMATS:
        raise InputError(f"an export format in {FORMATS}", column="--format", found=fmt)
    manifest = camp.read_manifest(out_dir, complete=True)
    camp.check_verified(out_dir, manifest)
    summary = pd.read_parquet(out_dir / "summary.parquet")
    history = pd.read_parquet(out_dir / "history.parquet")
    log.debug(
        "export %s as %s: %d summary rows x %d columns, %d history rows x %d columns",
        out_dir, fmt, *summary.shape, *history.shape,
    )  # fmt: skip
    if fmt == "csv":
        dest = Path(dest) if dest else out_dir / "export"
        dest.mkdir(parents=True, exist_ok=True)
        (dest / "provenance.json").write_text(json.dumps(manifest, indent=2))
        return [
            write_csv(summary, dest / "summary.csv"),
            write_csv(history, dest / "history.csv"),
            dest / "provenance.json",
        ]
    if not dest:  # the campaign's name as a file name inside the folder (issue 31: never a path)
        from taichi_launch.core.options import campaign_name_problem

        name = manifest.get("campaign")
        if not isinstance(name, str) or campaign_name_problem(name) is not None:
            raise InputError(
                "a campaign name that is a file name (the manifest's 'campaign' is a path); pass --dest FILE",
                file=out_dir / camp.MANIFEST,
                column="campaign",
                found=name,
            )
        dest = out_dir / f"{name}.nc"
        if Path(os.path.realpath(dest)).parent != Path(os.path.realpath(out_dir)):
            raise InputError("an export inside the campaign folder; pass --dest FILE", file=dest)
    dest = Path(dest)
    try:
        import netCDF4  # noqa: F401
        import xarray  # noqa: F401
    except ImportError as exc:
        raise InputError(
            "xarray and netCDF4 installed for --format netcdf (pip install 'taichi-launch[netcdf]')", found=str(exc)
        ) from None
    dest.parent.mkdir(parents=True, exist_ok=True)
    toml = (out_dir / "campaign.toml").read_text() if (out_dir / "campaign.toml").exists() else ""
    ds = campaign_dataset(summary, history, manifest, toml)
    ds.to_netcdf(dest, engine="netcdf4", format="NETCDF4")
    return [dest]
