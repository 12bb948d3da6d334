"""Campaign files (TOML): load, validate, apply ``--set`` overrides, draw the members
(the draws: :mod:`taichi_launch.batch.sampling`).

A campaign file describes one batch of simulations (thesis ch. 6): the vehicle, the
environment, the numerics and which per-member parameters are dispersed and how. The format,
every key's unit, default and constraint, and the sampling scheme are documented in
``docs/campaigns.md``. In short::

    campaign = load_campaign("campaigns/mc_seed.toml", overrides=["campaign.members=100"])
    members = campaign.members()                  # all members, drawn on the host
    for chunk in campaign.chunks():               # slices of the global member axis
        setup = campaign.chunk_setup(chunk)       # == setup(members.take(chunk), local histories)

Everything is checked in :func:`load_campaign` (keys, types, distributions, the vehicle and
wind files are loaded, the members drawn and a one-member Setup built), so a bad campaign
fails with an :class:`~taichi_launch.errors.InputError` naming the file and the key before
any simulation starts.

Sampling (order-independent): stream ``name`` (``"seed"`` for the turbulence seeds, else a
``setup.MEMBER_SCALARS`` name) is the Generator
``np.random.default_rng(np.random.SeedSequence(campaign.seed, spawn_key=(zlib.crc32(name.encode("ascii")),)))``
and draws all N values of that parameter in one call; member i takes element i. A chunk is a
slice of these arrays, so any chunking, and any set of other dispersed parameters, gives the
same values.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from taichi_launch import api, resources
from taichi_launch.batch import uq
from taichi_launch.batch.sampling import (
    SCALAR_DOMAINS,
    SITE_PATHS,
    WIND_CHOICE,
    WIND_CONSTANT,
    design_inputs,
    draw,
    draw_members,
    stream,
    vehicle_paths,
    wind_choices,
)
from taichi_launch.core import setup as _setup
from taichi_launch.errors import InputError
from taichi_launch.inputs import files as _files

__all__ = [
    "DISTRIBUTIONS",
    "KINDS",
    "SCALAR_DOMAINS",
    "Campaign",
    "load_campaign",
    "campaign_from_definition",
    "stream",
    "draw",
]

KINDS = ("montecarlo", "sensitivity")
#: dist name -> its parameters (required, then optional; uq.DISTRIBUTIONS plus the list sweep).
DISTRIBUTIONS = {"list": ("values",), **{k: req + opt for k, (req, opt) in uq.DISTRIBUTIONS.items()}}
_PATH_KEYS = ("vehicle.file", "environment.wind_file", "environment.atmosphere_file")
_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_TOML_LINE_RE = re.compile(r"at line (\d+)")


# --------------------------------------------------------------------------- value checkers
# A checker takes (value, key path, context) and returns the normalised value or raises.


class _Ctx:
    """Where a value came from: the campaign file and the keys set by --set."""

    def __init__(self, path: Path, overridden: dict[str, str]):
        self.path = path
        self.overridden = overridden

    def error(self, key: str, expected: str, found: object = None) -> InputError:
        for okey, text in self.overridden.items():
            if key == okey or key.startswith(okey + ".") or okey.startswith(key + "."):
                expected = f"{expected} (value from --set {text})"
                break
        return InputError(expected, file=self.path, column=key, found=found)


from taichi_launch.core import options as _options  # noqa: E402
from taichi_launch.core.options import (  # noqa: F401,E402
    SCHEMA,
    _boolean,
    _choice,
    _confidence,
    _epoch,
    _history_members,
    _integer,
    _is_number,
    _levels,
    _number,
    _path_or_none,
    _string,
    _turbulence_seed,
    _vector3,
)

SECTIONS = (*SCHEMA, "dispersions", "correlations", "stopping")


# --------------------------------------------------------------------------- reading
def _read_toml(path: Path) -> dict:
    """The parsed campaign file (inputs.files.load_toml: a symlink loop or a folder named as
    such, size, nesting depth and digit counts bounded before tomllib parses it)."""
    from taichi_launch.inputs.files import load_toml

    return load_toml(path, "campaign file (TOML)")


def _parse_value(text: str):
    """A --set value: a TOML value if it parses as one, else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def _apply_overrides(raw: dict, overrides, path: Path) -> dict[str, str]:
    """Apply KEY=VALUE strings to the parsed file in place; returns {key: original text}."""
    done: dict[str, str] = {}
    for text in overrides:
        key, sep, value = str(text).partition("=")
        key = key.strip()
        if not sep or not _KEY_RE.match(key) or "." not in key:
            raise InputError(
                "--set KEY=VALUE with KEY a dotted path such as turbulence.model", file=path, column="--set", found=text
            )
        parts = key.split(".")
        node = raw
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise InputError(
                    f"a table at '{'.'.join(parts[: i + 1])}' to set '{key}' in (--set {text})",
                    file=path,
                    column=key,
                    found=node,
                )
        try:
            _files._scan(f"v = {value}", path)  # nesting depth and digits, before tomllib
        except InputError as exc:
            raise InputError(exc.expected, file=path, column="--set", found=_files.shown(text)) from None
        v = _parse_value(value)
        if (
            key in _PATH_KEYS
            and isinstance(v, str)
            and v.strip().lower() != "none"
            and not v.startswith(resources.SHIPPED_PREFIX)
        ):
            v = str(_files.resolve(v))  # --set paths are relative to the working folder
        node[parts[-1]] = v
        done[key] = text
    return done


def _validate_sections(raw: dict, ctx: _Ctx) -> dict:
    """Every key checked and every default filled in (dispersions checked separately)."""
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ctx.error(unknown[0], _options.unknown_section(unknown[0], SECTIONS), unknown[0])
    cfg = {}
    for section, keys in SCHEMA.items():
        given = raw.get(section, {})
        if not isinstance(given, dict):
            raise ctx.error(section, "a table [" + section + "]", given)
        extra = sorted(set(given) - set(keys))
        if extra:
            raise ctx.error(f"{section}.{extra[0]}", _options.unknown_key(section, extra[0]), extra[0])
        cfg[section] = {
            k: (check(given[k], f"{section}.{k}", ctx) if k in given else default)
            for k, (default, check) in keys.items()
        }
    return cfg


def _flatten_dispersions(disp: dict, prefix: str = "") -> dict:
    """{dotted name: spec}: nested tables such as [dispersions.initial] flattened, a spec being a
    table with a ``dist`` key (``initial.rates_deg_s.0`` is component 0 of the rates)."""
    out = {}
    for k, v in disp.items():
        name = f"{prefix}{k}"
        group = isinstance(v, dict) and v and "dist" not in v and all(isinstance(x, dict) for x in v.values())
        if group and (name in _GROUPS or prefix.startswith(tuple(g + "." for g in _GROUPS))):
            out.update(_flatten_dispersions(v, name + "."))
        else:
            out[name] = v
    return out


#: Dispersion groups that may be nested sub-tables ([dispersions.initial], [dispersions.site], ...).
_GROUPS = ("initial", "vehicle", "site", "environment")


def _validate_dispersion(name: str, spec, ctx: _Ctx) -> dict:
    key = f"dispersions.{name}"
    known = (*_setup.MEMBER_SCALARS, *_setup.INITIAL_DISPERSIBLE, *SITE_PATHS, WIND_CHOICE)
    if name not in known and not name.startswith("vehicle."):
        raise ctx.error(
            key,
            f"a dispersible parameter, one of {list(_setup.MEMBER_SCALARS)}, the initial state "
            f"{list(_setup.INITIAL_DISPERSIBLE)}, the site {list(SITE_PATHS)}, the wind profile "
            f"{WIND_CHOICE} or a vehicle path such as "
            f"vehicle.thrusters.<name>.isp_s (turbulence seeds are set by turbulence.seed)",
            name,
        )
    if not isinstance(spec, dict):
        raise ctx.error(key, 'a table such as { dist = "normal", mean = 1.0, std = 0.1 }', spec)
    if name == WIND_CHOICE:
        return _validate_wind_choice(spec, ctx)
    dist = spec.get("dist")
    if not isinstance(dist, str) or dist not in DISTRIBUTIONS:
        raise ctx.error(f"{key}.dist", f"one of {list(DISTRIBUTIONS)}", dist)
    if dist != "list":  # every distribution is checked by uq (issue 15)
        try:
            d = uq.make_distribution(spec)
        except uq.SpecError as exc:
            raise ctx.error(f"{key}.{exc.param}" if exc.param else key, exc.expected, exc.found) from None
        return {"dist": dist, **d.params}
    params = DISTRIBUTIONS[dist]
    extra = sorted(set(spec) - {"dist", *params})
    if extra:
        raise ctx.error(f"{key}.{extra[0]}", f"a parameter of dist {dist!r}: {list(params)}", extra[0])
    out: dict[str, Any] = {"dist": dist}
    for p in params:
        if p not in spec:
            raise ctx.error(f"{key}.{p}", f"the parameter '{p}' (required by dist {dist!r})")
        v = spec[p]
        if p == "values":
            if not isinstance(v, list) or not v or not all(_is_number(x) and math.isfinite(x) for x in v):
                raise ctx.error(f"{key}.values", "a non-empty array of finite numbers", v)
            out[p] = [float(x) for x in v]
        else:
            lo = 0.0 if p == "std" else None
            out[p] = _number(lo)(v, f"{key}.{p}", ctx)
    if "min" in out and out["min"] > out["max"]:
        raise ctx.error(f"{key}.min", f"min <= max (max = {out['max']})", out["min"])
    return out


def _validate_wind_choice(spec: dict, ctx: _Ctx) -> dict:
    """dispersions.environment.wind_file: ``{ dist = "discrete", values = ["a.csv", "b.csv"],
    weights = [...] }`` (one profile per member, drawn with the weights; default equal) or
    ``{ dist = "list", values = [...] }`` (member i flies values[i]; design mc). Values are wind
    CSV paths relative to the campaign file (or absolute, or "none" for calm), resolved here to
    absolute paths; the profiles are loaded with the vehicle (_load_data)."""
    key = f"dispersions.{WIND_CHOICE}"
    dist = spec["dist"]
    if dist not in ("discrete", "list"):
        raise ctx.error(f"{key}.dist", '"discrete" (a weighted choice) or "list" (one file per member)', dist)
    allowed = {"dist", "values", *(("weights",) if dist == "discrete" else ())}
    extra = sorted(set(spec) - allowed)
    if extra:
        raise ctx.error(f"{key}.{extra[0]}", f"a parameter of dist {dist!r}: {sorted(allowed - {'dist'})}", extra[0])
    v = spec.get("values")
    if not isinstance(v, list) or not v or not all(isinstance(x, str) and x.strip() for x in v):
        raise ctx.error(f"{key}.values", 'a non-empty array of wind CSV paths (or "none" for calm)', v)
    base = ctx.path.parent
    files = [
        "none" if x.strip().lower() == "none" else str(_resolve_path(x, None, base)) for x in v
    ]  # fmt: skip
    if dist == "list":
        return {"dist": "list", "values": files}
    if len(set(files)) != len(files):
        raise ctx.error(f"{key}.values", "distinct wind files (one per choice; weights set their shares)", v)
    try:
        d = uq.make_distribution({"dist": "discrete", "values": list(range(len(files))), **(
            {"weights": spec["weights"]} if "weights" in spec else {}
        )})  # fmt: skip
    except uq.SpecError as exc:
        raise ctx.error(f"{key}.{exc.param}" if exc.param else key, exc.expected, exc.found) from None
    return {"dist": "discrete", "values": files, "weights": d.params["weights"]}


def _member_count(cfg: dict, dispersions: dict, ctx: _Ctx) -> int:
    """campaign.members, or the common length of the list dispersions (which must agree)."""
    given = cfg["campaign"]["members"]
    n = given
    for name, spec in dispersions.items():
        if spec["dist"] != "list":
            continue
        length = len(spec["values"])
        if n is None:
            n = length
        elif length != n:
            other = "campaign.members" if given is not None else "the other list dispersions"
            raise ctx.error(
                f"dispersions.{name}.values", f"{n} values (one per member, as {other})", f"{length} values"
            )
    return 1 if n is None else n


def _resolve_path(value, default: Path | None, base: Path) -> Path | None:
    """A data path of a campaign file: relative to its folder, absolute, "none", or a shipped
    file named ``shipped:<folder>/<file>`` (resources.shipped_path)."""
    if value is None:
        return default
    if value.strip().lower() == "none":
        return None
    shipped = resources.shipped_path(value)
    if shipped is not None:
        return shipped
    p = Path(value).expanduser()
    return _files.resolve(p if p.is_absolute() else base / p)  # a symlink loop is named later


def _validate_correlations(raw: dict, cfg: dict, ctx: _Ctx) -> None:
    """[correlations] names = [...], matrix = [[...]]: a Gaussian copula over those dispersions."""
    given = raw.get("correlations")
    if given is None:
        return
    if not isinstance(given, dict):
        raise ctx.error("correlations", "a table [correlations] with names and matrix", given)
    extra = sorted(set(given) - {"names", "matrix"})
    if extra:
        raise ctx.error(f"correlations.{extra[0]}", "one of the keys ['names', 'matrix']", extra[0])
    for k in ("names", "matrix"):
        if k not in given:
            raise ctx.error(f"correlations.{k}", f"the key '{k}' of [correlations]")
    names = given["names"]
    if not isinstance(names, list) or len(names) < 2 or not all(isinstance(x, str) for x in names):
        raise ctx.error("correlations.names", "an array of at least two dispersion names", names)
    if len(set(names)) != len(names):
        raise ctx.error("correlations.names", "distinct names", names)
    disp = cfg["dispersions"]
    for nm in names:
        if nm not in disp or disp[nm]["dist"] in ("fixed", "list"):
            raise ctx.error("correlations.names", "names of random dispersions (not fixed or list)", nm)
        if nm == WIND_CHOICE:
            raise ctx.error("correlations.names", "numeric dispersions (a wind profile is a category)", nm)
    if cfg["campaign"]["design"] in ("saltelli", "morris"):
        raise ctx.error(
            "correlations", "independent inputs for design saltelli / morris (Sobol indices and elementary effects)"
        )
    try:
        matrix = uq.check_correlation(given["matrix"], names)
    except uq.SpecError as exc:
        raise ctx.error("correlations.matrix", exc.expected, exc.found) from None
    cfg["correlations"] = {"names": list(names), "matrix": matrix.tolist()}


_STOPPING = {"quantity": None, "quantile": None, "confidence": 0.95, "width": None, "relative_width": None}


def _validate_stopping(raw: dict, cfg: dict, ctx: _Ctx) -> None:
    """[stopping]: run until the CI of a quantile of a summary column is narrow enough."""
    given = raw.get("stopping")
    if given is None:
        return
    if not isinstance(given, dict):
        raise ctx.error("stopping", "a table [stopping]", given)
    keys = [*_STOPPING, "min_members"]
    extra = sorted(set(given) - set(keys))
    if extra:
        raise ctx.error(f"stopping.{extra[0]}", f"one of the keys {keys}", extra[0])
    q = given.get("quantity")
    if not isinstance(q, str) or not q:
        raise ctx.error("stopping.quantity", "a summary column such as q_alpha_tot_max", q)
    out: dict[str, Any] = {"quantity": q}
    out["quantile"] = _number(0.0, 1.0, lo_open=True)(given.get("quantile"), "stopping.quantile", ctx)
    if out["quantile"] >= 1.0:
        raise ctx.error("stopping.quantile", "a number > 0 and < 1", out["quantile"])
    out["confidence"] = _number(0.0, 1.0, lo_open=True)(given.get("confidence", 0.95), "stopping.confidence", ctx)
    widths = [k for k in ("width", "relative_width") if k in given]
    if len(widths) != 1:
        raise ctx.error("stopping.width", "exactly one of width (the column's SI unit) or relative_width")
    out[widths[0]] = _number(0.0, lo_open=True)(given[widths[0]], f"stopping.{widths[0]}", ctx)
    out["min_members"] = _integer(1)(given.get("min_members", 100), "stopping.min_members", ctx)
    if cfg["campaign"]["design"] not in ("mc", "sobol"):
        raise ctx.error(
            "stopping",
            "design mc or sobol (prefix-stable designs: adding chunks keeps the members run; "
            f"design {cfg['campaign']['design']!r} is drawn whole for campaign.members)",
        )
    cfg["stopping"] = out


# --------------------------------------------------------------------------- TOML writer
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _to_toml(cfg: dict) -> str:
    lines = []
    for section, table in cfg.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items() if v is not None]
        lines.append("")
    return "\n".join(lines)


#: Keys a resolved config holds as defaults but a campaign file may not give together with
#: another key (campaign_config._check_initial): left out of the campaign as written so that it
#: loads again (their values are the defaults the loader fills in once more).
_UNUSED_WITH = {
    ("initial", "position_m"): ("site", ("lat_deg", "lon_deg", "h_m")),
    ("initial", "quaternion"): ("initial", ("yaw_deg", "roll_deg", "elevation_deg")),
}


def _loadable(cfg: dict, keep_none: bool = False) -> dict:
    """A copy of a resolved config that loads again: the keys of _UNUSED_WITH dropped where the
    key that excludes them is set, and (unless ``keep_none``) the None values (a TOML file
    cannot hold them; the loader fills the same defaults in)."""
    out = {s: dict(t) for s, t in cfg.items()}
    for (section, key), (other, names) in _UNUSED_WITH.items():
        if out.get(section, {}).get(key) is not None and other in out:
            for n in names:
                out[other].pop(n, None)
    if keep_none:
        return out
    return {s: {k: v for k, v in t.items() if v is not None} for s, t in out.items()}


def _sha256_file(path: Path | None) -> str | None:
    return None if path is None else hashlib.sha256(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- the campaign
@dataclass(frozen=True)
class Campaign:
    """A validated campaign: the resolved config and what was loaded from it.

    config: section -> key -> value, every key present (defaults filled in, paths absolute,
    ``guidance`` / ``wind_frame`` resolved from the vehicle / wind file); ``dispersions`` holds
    the validated specs. name, kind ("montecarlo" | "sensitivity"), n_members, chunk_size:
    from [campaign]; source_path: the campaign file; overrides: the --set strings applied.
    vehicle, wind: the loaded Vehicle and WindProfile (calm when wind_file = "none"); winds: the
    profiles of a dispersed ``environment.wind_file`` (issue 15), in profile-index order (wind is
    then winds[0]); () otherwise.
    """

    config: dict
    name: str
    kind: str
    n_members: int
    chunk_size: int
    source_path: Path
    overrides: tuple[str, ...] = ()
    vehicle: Any = field(default=None, repr=False, compare=False)
    wind: Any = field(default=None, repr=False, compare=False)
    _members: Any = field(default=None, repr=False, compare=False)
    winds: tuple = field(default=(), repr=False, compare=False)

    def members(self) -> _setup.Members:
        """All members (drawn once at load; a chunk is ``members().take(slice)``). Do not modify."""
        return self._members

    def dispersed(self) -> list[str]:
        """Names of the parameters that take more than one value over the members.

        "seed" when the turbulence seeds differ and turbulence is on; then the MEMBER_SCALARS
        whose drawn values are not all equal (setup.MEMBER_SCALARS order), the initial state and
        the per-member constants (a wind profile choice as ``wind.profile``; ``earth.h_pad`` left
        out where it only follows a dispersed ``site.h_m``).
        """
        m = self._members
        names = []
        if self.config["turbulence"]["model"] != "off" and np.unique(m.seed).size > 1:
            names.append("seed")
        names += [s for s in _setup.MEMBER_SCALARS if np.ptp(getattr(m, s)) > 0]
        names += [k for k, v in m.initial.items() if np.ptp(v) > 0]
        c = m.constants
        # the ground that follows a dispersed pad height is the same input, not another one
        derived = "earth.h_pad" in c and "earth.h_site" in c and np.array_equal(c["earth.h_pad"], c["earth.h_site"])
        return names + [k for k, v in c.items() if np.ptp(v) > 0 and not (derived and k == "earth.h_pad")]

    def design_inputs(self) -> list[str]:
        """The design's inputs in its column order, as member / summary column names (a vehicle
        path becomes its runtime-constant name, e.g. ``thr0.isp``; ``"seed"`` the turbulence
        realisation of a saltelli / morris design): what Sobol indices are reported over."""
        paths = {
            **{k: c[0] for k, c in vehicle_paths(self.vehicle).items()},
            **{k: c[0] for k, c in SITE_PATHS.items()},
            WIND_CHOICE: WIND_CONSTANT,
        }
        return [paths.get(k, k) for k in design_inputs(self.config)]

    def stopping_rule(self) -> uq.StoppingRule | None:
        """The [stopping] rule (None when the campaign has none): the runner checks
        ``uq.stopping_check(summary[rule.quantity], rule)`` after each chunk."""
        s = self.config.get("stopping")
        if not s:
            return None
        return uq.StoppingRule(
            quantity=s["quantity"],
            quantile=s["quantile"],
            width=s.get("width"),
            relative_width=s.get("relative_width"),
            confidence=s["confidence"],
            min_members=s["min_members"],
        )

    def history_members(self) -> np.ndarray:
        """(H,) int64 global indices of the members whose histories are saved."""
        hm = self.config["outputs"]["history_members"]
        if isinstance(hm, int):
            return np.arange(min(hm, self.n_members), dtype=np.int64)
        return np.asarray(hm, dtype=np.int64)

    def setup(self, members: _setup.Members | None = None, history_members=None) -> _setup.Setup:
        """A Setup (api.make_setup) for ``members`` (default: all of them).

        history_members: indices INTO ``members`` (local to a chunk) whose histories are
        recorded; default: the campaign's history_members() when ``members`` is None, else none.
        """
        if members is None:
            members = self._members
            if history_members is None:
                history_members = self.history_members()
        if history_members is None:
            history_members = np.arange(0, dtype=np.int64)
        return api.make_setup(
            self.vehicle,
            list(self.winds) if len(self.winds) > 1 else self.wind,
            members=members,
            history_members=history_members,
            **_options.setup_keywords(self.config),
        )

    def chunks(self) -> list[slice]:
        """Slices of the global member axis, chunk_size members each (the last may be shorter)."""
        n, k = self.n_members, self.chunk_size
        return [slice(a, min(a + k, n)) for a in range(0, n, k)]

    def chunk_setup(self, chunk: slice) -> _setup.Setup:
        """The Setup of one chunk: its members and its share of history_members (made local)."""
        start, stop, _ = chunk.indices(self.n_members)
        hm = self.history_members()
        local = hm[(hm >= start) & (hm < stop)] - start
        return self.setup(self._members.take(slice(start, stop)), local)

    def data_files(self) -> dict[str, Path | None]:
        """The data files the campaign reads: vehicle, aero (from the vehicle), wind (None = calm)."""
        wind = self.config["environment"]["wind_file"]
        atm = self.config["environment"]["atmosphere_file"]
        return {
            "vehicle": Path(self.config["vehicle"]["file"]),
            "aero": _aero_path(self.vehicle),
            "wind": None if wind == "none" else Path(wind),
            "atmosphere": None if atm is None else Path(atm),
            # issue 13: each N-dimensional aero contribution's table (none for older vehicles)
            **{f"aero.{c.name}": Path(c.table.path) for c in getattr(self.vehicle, "aero_contributions", ())},
            # issue 15: each profile of a dispersed wind file (none when it is not dispersed)
            **{f"wind.{j}": (None if f == "none" else Path(f)) for j, f in enumerate(self._wind_files())},
        }

    def _wind_files(self) -> list[str]:
        """The wind files of a dispersed environment.wind_file, in profile-index order ([] if none)."""
        spec = self.config["dispersions"].get(WIND_CHOICE)
        return [] if spec is None else wind_choices(spec)

    def resolved_toml(self) -> str:
        """The campaign as run (overrides applied, defaults explicit, paths absolute), as TOML.

        Loading this text (from any folder) gives the same campaign and the same fingerprint.
        """
        head = [f"# resolved from {self.source_path}"]
        head += [f"# --set {o}" for o in self.overrides]
        return "\n".join(head) + "\n" + _to_toml(_loadable(self.config))

    def definition(self) -> dict:
        """The structured campaign definition as run, as plain data (JSON- and TOML-able):
        section -> key -> value, the fully resolved config (overrides applied, every default
        filled in, paths absolute, ``guidance`` / ``wind_frame`` resolved, each dispersion with
        all its parameters, ``correlations`` and ``stopping`` when the campaign has them), the
        same content as :meth:`resolved_toml`. Written to manifest.json ("definition") and the
        report (tables/campaign_definition.json); :func:`campaign_from_definition` rebuilds the
        same campaign, with the same fingerprint, from it (on a machine where the data files
        are at the same paths with the same contents). Angles in deg, other values SI, as in a
        campaign file (each key's unit: docs/options.md); null: no value (the key's default
        none, e.g. a window that never closes on time)."""
        return json.loads(json.dumps(_loadable(self.config, keep_none=True)))

    def fingerprint(self) -> str:
        """sha256 (hex) of the resolved config and the contents of the data files.

        Paths are replaced by the sha256 of the files' contents (a moved but unchanged
        campaign keeps its fingerprint); campaign.description is left out; the package
        version is included. Whitespace and comments of the campaign file do not count.
        """
        from taichi_launch import __version__

        cfg = json.loads(json.dumps(self.config))
        cfg["campaign"].pop("description")
        cfg.pop("statistics", None)  # report settings: a resumed folder may change them
        cfg["vehicle"]["file"] = "<vehicle>"
        cfg["environment"]["wind_file"] = "<wind>"
        if WIND_CHOICE in cfg["dispersions"]:  # the files' contents count, not where they are
            spec = cfg["dispersions"][WIND_CHOICE]
            choices = wind_choices(spec)
            spec["values"] = [f"<wind.{choices.index(f)}>" for f in spec["values"]]
        if cfg["environment"]["atmosphere_file"] is not None:
            cfg["environment"]["atmosphere_file"] = "<atmosphere>"
        files = {role: _sha256_file(p) for role, p in self.data_files().items()}
        payload = {"config": cfg, "files": files, "version": __version__}
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _aero_path(vehicle) -> Path | None:
    """The aero table file a loaded vehicle read (None if it names none)."""
    p = getattr(vehicle, "aero_path", None)
    return None if p is None else _files.resolve(p)


def _check_limits(cfg: dict, n: int, ctx: _Ctx) -> None:
    """The time step against what the models resolve and the memory the campaign needs
    (taichi_launch.batch.limits), before anything is drawn or allocated."""
    from taichi_launch.batch import limits

    sim = cfg["simulation"]
    limits.check_dt(sim["dt_s"], sim["allow_coarse_dt"], lambda exp, found: ctx.error("simulation.dt_s", exp, found))
    hm = cfg["outputs"]["history_members"]
    chunk = min(int(cfg["campaign"]["chunk_size"]), n)
    n_hist = min(hm, n) if isinstance(hm, int) else len(hm)
    n_steps = max(1, int(round(sim["duration_s"] / sim["dt_s"])))
    n_samples = n_steps // int(cfg["outputs"]["decimation"]) + 1
    hist = limits.memory_estimate(0, 0, n_hist, min(n_hist, chunk), n_samples)
    limits.check_memory(
        n,
        chunk,
        n_hist,
        min(n_hist, chunk),
        n_samples,
        file=ctx.path,
        column="simulation.duration_s" if 2 * hist > limits.memory_estimate(n, chunk, 0, 0, 0) else "campaign.members",
        advice="lower campaign.members, campaign.chunk_size, outputs.history_members or simulation.duration_s, "
        "or raise outputs.decimation",
    )


def load_campaign(path: str | Path, overrides=()) -> Campaign:
    """Host-only. Read, validate and resolve a campaign file; load its vehicle and wind.

    path: the campaign TOML; relative paths inside it are relative to its folder.
    overrides: "KEY=VALUE" strings (the CLI's --set), KEY a dotted path such as
    "dispersions.k_sigma.std", VALUE a TOML value or else a bare string; a path given by
    --set is relative to the working folder.
    Raises InputError(file=, column=<key path>, expected=, found=) for an unknown section,
    key or parameter, a wrong type or value, an impossible distribution (std < 0, min > max,
    empty or non-numeric list, lists of different lengths or disagreeing with
    campaign.members, unknown dist), a drawn value outside its parameter's domain, a missing
    data file; the vehicle and wind loaders raise their own InputErrors for bad data files.
    """
    path = _files.resolve(path)
    return _load_raw(_read_toml(path), path, overrides)


def campaign_from_definition(definition: dict, source: str | Path | None = None) -> Campaign:
    """Host-only. The Campaign of a structured definition (:meth:`Campaign.definition`, as in
    manifest.json's "definition" or the report's tables/campaign_definition.json): validated,
    its data files loaded and its members drawn exactly as :func:`load_campaign` does with a
    file of the same content, so it has the same fingerprint as the campaign it came from.

    definition: section -> key -> value (JSON nulls are defaults, as a missing key);
    source: where it was read from (named in error messages and as the campaign's source_path;
    a relative data path in it is relative to its folder; default: the working folder).
    Raises InputError as load_campaign does."""
    if not isinstance(definition, dict) or not all(isinstance(v, dict) for v in definition.values()):
        raise InputError("a campaign definition: an object of sections, each an object of keys", file=source)
    path = _files.resolve(source if source is not None else "campaign-definition.json")
    raw = {s: {k: v for k, v in t.items() if v is not None} for s, t in json.loads(json.dumps(definition)).items()}
    return _load_raw(raw, path, ())


def _load_raw(raw: dict, path: Path, overrides=()) -> Campaign:
    """load_campaign of a parsed campaign file ``raw`` (read from ``path``)."""
    overrides = tuple(str(o) for o in overrides)
    ctx = _Ctx(path, _apply_overrides(raw, overrides, path))
    cfg = _validate_sections(raw, ctx)
    disp = raw.get("dispersions", {})
    if not isinstance(disp, dict):
        raise ctx.error("dispersions", "a table [dispersions]", disp)
    cfg["dispersions"] = {
        name: _validate_dispersion(name, spec, ctx) for name, spec in _flatten_dispersions(disp).items()
    }
    n = _member_count(cfg, cfg["dispersions"], ctx)
    cfg["campaign"]["members"] = n
    if cfg["campaign"]["design"] != "mc":
        lists = [k for k, s in cfg["dispersions"].items() if s["dist"] == "list"]
        if lists:
            raise ctx.error(
                f"dispersions.{lists[0]}.dist", f"a distribution (design {cfg['campaign']['design']!r})", "list"
            )
    _validate_correlations(raw, cfg, ctx)
    _validate_stopping(raw, cfg, ctx)
    if cfg["campaign"]["name"] is None:
        why = _options.campaign_name_problem(path.stem)
        if why is not None:
            raise ctx.error("campaign.name", f"a campaign.name: the file name {path.stem!r} is not one ({why})")
        cfg["campaign"]["name"] = path.stem
    if cfg["outputs"]["history_members"] is None:
        cfg["outputs"]["history_members"] = min(n, 16)
    hm = cfg["outputs"]["history_members"]
    if isinstance(hm, list) and hm and max(hm) >= n:
        raise ctx.error("outputs.history_members", f"member indices < {n} (campaign.members)", max(hm))
    sim = cfg["simulation"]
    if not sim["duration_s"] / sim["dt_s"] <= 1e12:  # also inf: a step of 1e-320 s
        raise ctx.error(
            "simulation.duration_s",
            f"at most 1e12 steps of dt_s = {sim['dt_s']:g} s",
            sim["duration_s"],
        )
    if int(round(sim["duration_s"] / sim["dt_s"])) < 1:
        raise ctx.error(
            "simulation.duration_s",
            f"a duration of at least one step, >= dt_s / 2 = {sim['dt_s'] / 2} s",
            sim["duration_s"],
        )
    _check_limits(cfg, n, ctx)
    _check_initial(raw, cfg, ctx)
    vehicle, wind, winds = _load_data(cfg, path, ctx, raw)
    members = draw_members(cfg, cfg["dispersions"], n, ctx, vehicle)
    camp = Campaign(
        config=cfg,
        name=cfg["campaign"]["name"],
        kind=cfg["campaign"]["kind"],
        n_members=n,
        chunk_size=cfg["campaign"]["chunk_size"],
        source_path=path,
        overrides=overrides,
        vehicle=vehicle,
        wind=wind,
        _members=members,
        winds=winds,
    )
    _check_members(camp, ctx)
    _check_first_steps(camp, ctx)
    return camp


def _check_first_steps(camp: Campaign, ctx: _Ctx) -> None:
    """The first steps of the members on the numpy reference (:func:`_first_step`): a member whose
    state becomes non-finite in them (an input that overflows what the step computes from it: a
    3 km reference radius) is refused naming the files and dispersions, before any folder is made; and
    stopping.quantity must be a numeric column of its summary (the summary's columns depend on the
    vehicle: stages, flight kind)."""
    summary = _first_step(camp)
    diverged = summary["status"].astype(str).eq("diverged").to_numpy()
    if diverged.any():
        k = int(summary["member"].to_numpy()[diverged][0])
        keys = _dispersions_of(camp.config, camp.vehicle, ("body", "tank", "thr", "gnc", "aero", "stage"))
        keys += [f"dispersions.{k_}" for k_ in camp.config["dispersions"] if k_ in _setup.MEMBER_SCALARS]
        named = f" and the dispersions {', '.join(keys)}" if keys else ""
        raise InputError(
            f"members whose state stays finite on their first steps: {int(diverged.sum())} of {len(summary)} "
            f"checked (member {k} first) become non-finite by t = {float(summary['t_end'].max()):.3g} s; "
            "the values of the vehicle file "
            f"{camp.config['vehicle']['file']}, its tables{named} overflow what the step computes from them",
            file=ctx.path,
        )
    rule = camp.config.get("stopping")
    if not rule:
        return
    numeric = [c for c in summary.columns if summary[c].dtype.kind in "fiu" and c not in ("member", "seed")]
    if rule["quantity"] not in numeric:
        peaks = [c for c in numeric if c.endswith("_max")]
        raise ctx.error(
            "stopping.quantity",
            f"a numeric column of the summary, e.g. {', '.join(peaks[:6])} (all: docs/formats.md)",
            rule["quantity"],
        )


#: At most this many members take the first step of the validation (the first ones; a divergence on
#: the first step is systematic, from the files, or from a dispersion the per-member rules check).
FIRST_STEP_MEMBERS = 1_000
#: The steps of that run (0.1 s at the default 60 Hz): a state that overflows from its inputs does
#: so within them.
FIRST_STEPS = 6


def _first_step(camp: Campaign):
    """The summary of a run of the campaign's first FIRST_STEPS steps (at most its duration) by its
    first FIRST_STEP_MEMBERS members on the numpy reference, without histories."""
    kw = _options.setup_keywords(camp.config)
    sim = camp.config["simulation"]
    kw["duration"] = min(sim["duration_s"], FIRST_STEPS * sim["dt_s"])
    n = min(camp.n_members, FIRST_STEP_MEMBERS)
    setup = api.make_setup(
        camp.vehicle,
        list(camp.winds) if len(camp.winds) > 1 else camp.wind,
        members=camp.members().take(slice(0, n)),
        history_members=np.arange(0),
        **kw,
    )
    return api.run(setup, backend="numpy").summary


def _dispersions_of(cfg: dict, vehicle, const_prefixes=(), scalars=()) -> list[str]:
    """The dispersion keys that set runtime constants starting with ``const_prefixes`` or the
    member scalars ``scalars``: the keys an error about those values names."""
    paths = vehicle_paths(vehicle) if vehicle is not None else {}
    out = []
    for name in cfg["dispersions"]:
        const = paths.get(name, (None,))[0]
        if name in scalars or (const is not None and const.startswith(tuple(const_prefixes))):
            out.append(f"dispersions.{name}")
    return out


def _check_members(camp: Campaign, ctx: _Ctx) -> None:
    """Every member as the simulation will build it, checked before anything is written (issue
    31): the backends' checks of the setup of all members (make_setup), each member's bodies
    (masses and inertias finite, each inertia a physical tensor: principal moments >= 0 and each
    <= the sum of the others, as inputs.vehicle_toml checks the file's), each liquid or grain
    tank's propellant inside it, and the initial state finite; numpy's floating-point warnings
    (overflow, invalid, division by zero; an underflow to 0 is no error) are the errors they
    announce. An InputError names the dispersions involved and the member."""
    import warnings

    from taichi_launch.core import system as S

    cfg, members, path = camp.config, camp.members(), ctx.path
    where: str | None = None
    try:
        with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"), warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            where = "the setup of the members"
            setup = camp.setup(members, history_members=[])
            sys_ = S.build_system(setup)
            where = "the bodies' masses and inertias"
            m, _, inertia = S.member_bodies(sys_, members)
            if not (np.all(np.isfinite(m)) and np.all(np.isfinite(inertia))):
                raise FloatingPointError("non-finite mass or inertia")
            _check_member_inertias(camp, sys_, inertia, ctx)
            _check_member_tanks(camp, sys_, ctx)
            where = "the initial state"
            state = S.initial_state(setup, sys_, S.INITIAL_STATE_VARS)  # O(N) memory: no envelope bins
            for k in ("r_I", "v_I", "q", "w_I"):
                if not np.all(np.isfinite(getattr(state, k))):
                    bad = int(np.flatnonzero(~np.all(np.isfinite(getattr(state, k)).reshape(members.n, -1), axis=1))[0])
                    raise FloatingPointError(f"a non-finite initial {k} for member {bad}")
    except InputError:
        raise
    except (ValueError, ArithmeticError, RuntimeWarning) as exc:
        keys = _dispersions_of(cfg, camp.vehicle, ("body", "tank", "thr", "earth", "gnc"), tuple(_setup.MEMBER_SCALARS))
        named = f" (dispersed: {', '.join(keys)})" if keys else ""
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(
            f"a campaign whose members the simulation accepts: {where} fail{named}: {text}", file=path
        ) from None


def _check_member_inertias(camp: Campaign, sys_, inertia: np.ndarray, ctx: _Ctx) -> None:
    """Each member's body inertias physical (the vehicle file's rule, per member)."""
    if inertia.size == 0:
        return
    eig = np.linalg.eigvalsh(0.5 * (inertia + np.swapaxes(inertia, -1, -2)))  # (N, B, 3), ascending
    scale = np.maximum(np.max(np.abs(inertia), axis=(-1, -2)), 1e-300)
    tol = 1e-9 * scale
    bad = (eig[..., 0] < -tol) | (eig[..., 2] > eig[..., 0] + eig[..., 1] + tol)
    if np.any(bad):
        i, j = (int(x) for x in np.argwhere(bad)[0])
        body = camp.vehicle.bodies[j].name
        keys = _dispersions_of(camp.config, camp.vehicle, (f"body{j}.I",), ("body_mass_scale",))
        key = keys[0] if keys else f"vehicle.bodies.{body}.inertia_kgm2"
        raise ctx.error(
            key,
            f"an inertia of body {body!r} that is physical for every member (principal moments >= 0, each "
            "<= the sum of the others, as the vehicle file requires)",
            f"principal moments {eig[i, j].tolist()} for member {i}",
        )


def _check_member_tanks(camp: Campaign, sys_, ctx: _Ctx) -> None:
    """Each member's liquid or grain propellant inside its tank (m0 <= rho pi R^2 L, the vehicle
    file's rule) with the dispersed radius, length and density."""
    from taichi_launch.reference import mass as _mass

    veh, members = sys_.vehicle, camp.members()
    mc = _member_constant_or
    for j, model in enumerate(veh.tank_model):
        if _mass.TANK_MODELS[model] not in ("liquid", "grain"):
            continue
        radius = mc(members, f"tank{j}.radius", veh.tank_radius[j])
        length = mc(members, f"tank{j}.length", veh.tank_length[j])
        density = mc(members, f"tank{j}.density", veh.tank_density[j])
        volume = np.pi * radius * radius * length * density
        bad = np.flatnonzero(veh.tank_m0[j] > volume * (1.0 + 1e-9))
        if bad.size:
            k = int(bad[0])
            tank = camp.vehicle.tanks[j].name
            keys = _dispersions_of(camp.config, camp.vehicle, (f"tank{j}.",))
            raise ctx.error(
                keys[0] if keys else f"vehicle.tanks.{tank}",
                f"the propellant of tank {tank!r} ({veh.tank_m0[j]:g} kg) inside it for every member "
                "(m0 <= density pi radius^2 length, as the vehicle file requires)",
                f"room for {float(volume[k]):.6g} kg for member {k}",
            )


def _member_constant_or(members, name: str, default) -> np.ndarray:
    """(N,) a member constant where it is dispersed, else ``default`` for every member."""
    c = members.constants
    return np.asarray(c[name], dtype=np.float64) if name in c else np.full(members.n, float(default))


def _check_initial(raw: dict, cfg: dict, ctx: _Ctx) -> None:
    """Cross-checks of [initial] and [site]: rates need their axes, a Cartesian position its
    frame and no site coordinates, a quaternion no Euler angles."""
    given_init, given_site = raw.get("initial", {}), raw.get("site", {})
    init = cfg["initial"]
    dispersed = _flatten_dispersions(raw.get("dispersions", {}))
    rates_dispersed = any(k.startswith("initial.rates_deg_s") for k in dispersed)
    if (any(x != 0.0 for x in init["rates_deg_s"]) or rates_dispersed) and init["rates_frame"] is None:
        raise ctx.error(
            "initial.rates_frame", 'the axes of initial.rates_deg_s: "body" or "inertial" (rates without a frame)'
        )
    if init["position_m"] is not None:
        if init["position_frame"] is None:
            raise ctx.error("initial.position_frame", 'the axes of initial.position_m: "ecef" or "eci"')
        site = [k for k in ("site.lat_deg", "site.lon_deg", "site.h_m") if k in dispersed]
        if site:
            raise ctx.error(f"dispersions.{site[0]}", "a site to disperse (the initial position is initial.position_m)")
        both = [k for k in ("lat_deg", "lon_deg", "h_m") if k in given_site]
        if both:
            raise ctx.error(
                f"site.{both[0]}",
                "either a site (lat_deg, lon_deg, h_m) or a Cartesian initial.position_m, not both",
                given_site[both[0]],
            )
    elif init["position_frame"] is not None:
        raise ctx.error("initial.position_m", "a Cartesian position [x, y, z] m with initial.position_frame")
    angles = [k for k in ("yaw_deg", "roll_deg", "elevation_deg") if k in given_init]
    if init["quaternion"] is not None and angles:
        raise ctx.error(
            f"initial.{angles[0]}", "either initial.quaternion or Euler angles, not both", given_init[angles[0]]
        )


def _load_data(cfg: dict, path: Path, ctx: _Ctx, raw: dict | None = None):
    """Resolve and load the vehicle and wind files; fill in guidance and wind_frame. Returns
    (vehicle, wind, winds): winds the profiles of a dispersed environment.wind_file (wind is
    then the first of them and environment.wind_file names it), else ()."""
    base = path.parent
    choice = cfg["dispersions"].get(WIND_CHOICE)
    if choice is not None:
        files = wind_choices(choice)
        given = (raw or {}).get("environment", {}).get("wind_file")
        if given is not None:
            g = _resolve_path(given, None, base)
            if ("none" if g is None else str(g)) not in files:
                raise ctx.error(
                    "environment.wind_file",
                    f"one of the choices of dispersions.{WIND_CHOICE} (or no environment.wind_file)",
                    given,
                )
        winds = []
        for f in files:
            if f != "none" and _files.file_problem(f):
                why = _files.file_problem(f)
                raise ctx.error(
                    f"dispersions.{WIND_CHOICE}.values", f'existing wind files (CSV) or "none"; {f} is {why}'
                )
            winds.append(api.calm_wind() if f == "none" else api.load_wind(f, cfg["environment"]["wind_frame"]))
        cfg["environment"]["wind_file"] = files[0]  # the resolved campaign names profile 0
    veh_path = _resolve_path(cfg["vehicle"]["file"], api.DEFAULT_VEHICLE, base)
    if veh_path is None or _files.file_problem(veh_path):
        why = "not a file" if veh_path is None else _files.file_problem(veh_path)
        raise ctx.error(
            "vehicle.file",
            f"an existing vehicle file (TOML); {cfg['vehicle']['file'] if veh_path is None else veh_path} is {why}",
        )
    wind_path = _resolve_path(cfg["environment"]["wind_file"], api.DEFAULT_WIND, base)
    if wind_path is not None and _files.file_problem(wind_path):
        why = _files.file_problem(wind_path)
        raise ctx.error("environment.wind_file", f'an existing wind file (CSV) or "none"; {wind_path} is {why}')
    vehicle = api.load_vehicle(veh_path)
    wind = api.calm_wind() if wind_path is None else api.load_wind(wind_path, cfg["environment"]["wind_frame"])
    cfg["vehicle"]["file"] = str(veh_path)
    cfg["vehicle"]["guidance"] = cfg["vehicle"]["guidance"] or vehicle.guidance.mode
    cfg["environment"]["wind_file"] = "none" if wind_path is None else str(wind_path)
    atm = cfg["environment"]["atmosphere_file"]
    if atm is not None and atm.strip().lower() == "none":
        atm = None
    if atm is not None:
        atm_path = _resolve_path(atm, None, base)
        if atm_path is None or _files.file_problem(atm_path):
            why = "not a file" if atm_path is None else _files.file_problem(atm_path)
            raise ctx.error("environment.atmosphere_file", f"an existing atmosphere file (CSV); {atm_path} is {why}")
        from taichi_launch.inputs.atmosphere_csv import load_atmosphere_csv

        load_atmosphere_csv(atm_path)  # validated now, before anything runs
        atm = str(atm_path)
    cfg["environment"]["atmosphere_file"] = atm
    if choice is not None:  # each file keeps its own frame (wind_frame stays as given)
        return vehicle, winds[0], tuple(winds)
    if wind_path is not None:
        cfg["environment"]["wind_frame"] = wind.frame_in
    return vehicle, wind, ()
