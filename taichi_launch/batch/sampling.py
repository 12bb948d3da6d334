"""What a campaign can disperse and how its members are drawn (the sampling of
docs/campaigns.md): the dispersible vehicle, aero, site and wind paths with their units and
domains, each parameter's random stream, the draws of the designs (mc, sobol, saltelli, morris,
correlated through a Gaussian copula) and the checks of every drawn value (nothing is clamped).

Host-only; :mod:`taichi_launch.batch.config` validates the file and calls :func:`draw_members`.
"""

from __future__ import annotations

import math
import zlib
from typing import TYPE_CHECKING

import numpy as np

from taichi_launch.batch import uq
from taichi_launch.core import options as _options
from taichi_launch.core import setup as _setup

if TYPE_CHECKING:
    from taichi_launch.batch.config import _Ctx

#: Vehicle paths (issue 15): suffix after vehicle.<group>.<name>. -> (constant suffix, factor to SI,
#: domain as in SCALAR_DOMAINS). Units are the vehicle file's (deg where the file says _deg).
#: The dists drawn as before issue 15 under design "mc" without correlation (rng.normal, np.clip,
#: rng.uniform on the parameter's stream: the same members as ever); every other draw goes
#: through the unit design and the inverse CDF (docs/uq.md).
_LEGACY_DISTS = ("fixed", "list", "normal", "normal_clipped", "uniform")
_DEG = math.pi / 180.0
_Path = tuple[str, float, tuple | None]
_VEHICLE_PATHS: dict[str, dict[str, _Path]] = {
    "bodies": {
        "mass_kg": ("m", 1.0, (0.0, False)),
        **{f"com_m.{k}": (f"com_{c}", 1.0, None) for k, c in enumerate("xyz")},
        **{f"inertia_kgm2.{k}": (f"I{c}{c}", 1.0, (0.0, False)) for k, c in enumerate("xyz")},
    },
    "tanks": {
        "radius_m": ("radius", 1.0, (0.0, False)),  # > 0, as in the vehicle file
        "length_m": ("length", 1.0, (0.0, False)),
        "density_kg_m3": ("density", 1.0, (0.0, False)),  # liquid and grain tanks only (issue 14)
    },
    "thrusters": {
        "isp_s": ("isp", 1.0, (0.0, False)),
        "isp": ("isp", 1.0, (0.0, False)),
        "thrust_scale": ("scale", 1.0, (0.0, True)),
        "misalignment_pitch_deg": ("mis_pitch", _DEG, None),
        "misalignment_yaw_deg": ("mis_yaw", _DEG, None),
        **{f"position_m.{k}": (c, 1.0, None) for k, c in enumerate("xyz")},
    },
}
_VEHICLE_SCALARS: dict[str, _Path] = {
    "vehicle.control.kp": ("gnc.kp", 1.0, (0.0, True)),
    "vehicle.control.kd": ("gnc.kd", 1.0, (0.0, True)),
    "vehicle.tvc.max_angle_deg": ("gnc.max_angle", _DEG, (0.0, False, 90.0)),  # (0, 90) deg, as in the file
    "vehicle.tvc.max_rate_deg_s": ("gnc.max_rate", _DEG, (0.0, True)),
    # issue 28: the load-relief gain (a dispersion of it compiles the load relief in, the
    # vehicle file's value 0 when it has none)
    "vehicle.control.load_relief_k_alpha": ("gnc.k_alpha", 1.0, (0.0, True)),
    "vehicle.control.load_relief_q_on_pa": ("gnc.lr_q_on", 1.0, (0.0, True)),
    "vehicle.control.load_relief_q_pa": ("gnc.lr_q", 1.0, (0.0, False)),
}
#: Issue 28: the second-order actuator's parameters (a vehicle with [tvc] actuator = "second_order").
_ACTUATOR_PATHS: dict[str, _Path] = {
    "vehicle.tvc.actuator_wn_rad_s": ("gnc.act_wn", 1.0, (0.0, False)),
    "vehicle.tvc.actuator_zeta": ("gnc.act_zeta", 1.0, (0.0, True)),
    "vehicle.tvc.actuator_max_angle_deg": ("gnc.act_max_angle", _DEG, (0.0, False, 90.0)),
    "vehicle.tvc.actuator_max_rate_deg_s": ("gnc.act_max_rate", _DEG, (0.0, True)),
}
_PREFIX = {"bodies": "body", "tanks": "tank", "thrusters": "thr"}
#: The sparse aero table's reference geometry (issue 15), vehicle-file units: path -> as above.
_AERO_GEOMETRY: dict[str, _Path] = {
    "vehicle.aero.reference_area_m2": ("aero.a_ref", 1.0, (0.0, False)),
    "vehicle.aero.reference_length_m": ("aero.l_ref", 1.0, (0.0, False)),
    **{f"vehicle.aero.moment_reference_point_m.{k}": (f"aero.mrp_{c}", 1.0, None) for k, c in enumerate("xyz")},
}
#: The launch site (issue 15): campaign key -> (runtime constant, factor to SI); each member's
#: value is checked by the key's own option (latitude within [-90, 90] deg). site.h_m also sets
#: the ground (earth.h_pad) unless simulation.ground_altitude_m is given.
SITE_PATHS: dict[str, tuple[str, float]] = {
    "site.lat_deg": ("earth.lat", _DEG),
    "site.lon_deg": ("earth.lon", _DEG),
    "site.h_m": ("earth.h_site", 1.0),
    "site.azimuth_deg": ("earth.azimuth", _DEG),
    "site.rail_length_m": ("earth.rail_length", 1.0),  # issue 26: the launch rail's travel
}
#: The per-member choice among several wind profiles (issue 15): the dispersed key and its
#: runtime constant (each member's profile index).
WIND_CHOICE = "environment.wind_file"
WIND_CONSTANT = "wind.profile"
#: Allowed values of each member scalar as (lower bound, bound is inclusive); None = any finite.
#: Every drawn value is checked (nothing is clamped): e.g. a ``normal`` k_sigma that goes negative
#: is an error; use ``normal_clipped`` with ``min >= 0``.
SCALAR_DOMAINS = {
    "k_sigma": (0.0, True),
    "k_n": None,
    "k_e": None,
    "k_d": None,
    "thrust_scale": (0.0, True),
    "isp_scale": (0.0, False),
    "cx_scale": (0.0, True),
    "cn_scale": (0.0, True),
    "body_mass_scale": (0.0, False),
    "kp_scale": (0.0, True),
    "kd_scale": (0.0, True),
}


def stream(seed: int, name: str) -> np.random.Generator:
    """Host-only. The Generator of one dispersed parameter (or ``"seed"``) of a campaign.

    ``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name),)))``:
    a child stream keyed by the parameter's name, independent of which other parameters
    are dispersed and of the order of the file.
    """
    key = zlib.crc32(name.encode("ascii"))
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


def draw(spec: dict, n: int, rng: np.random.Generator) -> np.ndarray:
    """Host-only. (n,) float64 values of one dispersion spec (all n drawn in one call).

    fixed: ``value``; list: ``values`` (member i takes values[i]); normal: N(mean, std^2);
    normal_clipped: ``np.clip(normal(mean, std), min, max)`` - CLIPPING (values beyond a bound
    are set to it, so the bounds carry probability mass), not truncation; uniform: [min, max).
    """
    d = spec["dist"]
    if d == "fixed":
        return np.full(n, spec["value"], dtype=np.float64)
    if d == "list":
        return np.asarray(spec["values"], dtype=np.float64)
    if d == "uniform":
        return rng.uniform(spec["min"], spec["max"], size=n)
    x = rng.normal(spec["mean"], spec["std"], size=n)
    return np.clip(x, spec["min"], spec["max"]) if d == "normal_clipped" else x


def vehicle_paths(vehicle) -> dict[str, _Path]:
    """Host-only. The dispersible vehicle paths of a loaded vehicle (issue 15): campaign path ->
    (system runtime-constant name, factor from the path's unit to SI, domain as SCALAR_DOMAINS).

    ``vehicle.bodies.<name>.mass_kg | com_m.<k> | inertia_kgm2.<k>`` (principal moments),
    ``vehicle.tanks.<name>.radius_m | length_m | density_kg_m3`` (density: liquid and grain
    tanks, issue 14), ``vehicle.thrusters.<name>.isp_s (or isp) |
    thrust_scale | misalignment_pitch_deg | misalignment_yaw_deg | position_m.<k>``,
    ``vehicle.control.kp | kd | load_relief_k_alpha | load_relief_q_on_pa | load_relief_q_pa``
    (issue 28), ``vehicle.tvc.max_angle_deg |
    max_rate_deg_s`` and, for a second-order actuator (issue 28), ``vehicle.tvc.actuator_wn_rad_s |
    actuator_zeta | actuator_max_angle_deg | actuator_max_rate_deg_s``; <name> is the
    body's, tank's or thruster's name in the vehicle file; and the factors of the N-dimensional
    aero model (issue 13), ``vehicle.aero.<contribution>.scale | scale_<coef> | band<b>_<coef>``
    (dimensionless, >= 0; runtime constants ``aero.<contribution>.*``); for a vehicle with the
    sparse (thesis) aero table, its reference geometry ``vehicle.aero.reference_area_m2 |
    reference_length_m | moment_reference_point_m.<k>`` (``aero.a_ref``, ``aero.l_ref``,
    ``aero.mrp_<x|y|z>``; area and length > 0)."""
    out = dict(_VEHICLE_SCALARS)
    if getattr(vehicle.tvc, "actuator", "ideal") == "second_order":
        out.update(_ACTUATOR_PATHS)
    table = getattr(vehicle, "aero", None)
    if table is not None and bool(np.any(table.angle_kind >= 0)):  # the sparse table is evaluated
        out.update(_AERO_GEOMETRY)
    for group, entries in _VEHICLE_PATHS.items():
        for j, part in enumerate(getattr(vehicle, group)):
            for suffix, (const, factor, dom) in entries.items():
                if suffix == "density_kg_m3" and getattr(part, "model", "thesis") == "thesis":
                    continue  # the thesis cylinder has no density of its own (its mean one follows m0)
                out[f"vehicle.{group}.{part.name}.{suffix}"] = (f"{_PREFIX[group]}{j}.{const}", factor, dom)
    out.update(stage_paths(vehicle))
    contributions = getattr(vehicle, "aero_contributions", ())
    if contributions:
        from taichi_launch.reference import aero as _aero

        for k in _aero.build_model(contributions).constants:
            if k.rsplit(".", 1)[1].startswith(("scale", "band")):
                out["vehicle." + k] = (k, 1.0, (0.0, True))
    return out


#: A separation's or jettison's value key (reference.staging.EVENT_VALUE_KEYS) -> its domain (as SCALAR_DOMAINS).
_SEPARATION_DOMAINS = {"t_s": (0.0, True), "m": None, "pa": (0.0, False)}


def _event_kind_key(at: str) -> tuple[int, str]:
    """The kind (index in reference.staging.EVENT_KINDS) and the value key (EVENT_VALUE_KEYS) of
    a separation or jettison event ``at``, one of the kinds with a value (not "burnout")."""
    from taichi_launch.reference.staging import EVENT_KINDS, event_value_key

    kind = EVENT_KINDS.index(at)
    key = event_value_key(kind)
    assert key is not None, at  # every kind but "burnout" has a value key
    return kind, key


def stage_paths(vehicle) -> dict[str, _Path]:
    """Host-only. The dispersible paths of a staged vehicle's stages (issue 14), <name> the
    stage's name: ``vehicle.stages.<name>.ignition_delay_s`` (stages 2..S, ``stage<k>.delay``,
    >= 0), ``vehicle.stages.<name>.separation.<t_s | m | pa>`` (the value key of its separation
    event, not "burnout": ``stage<k>.sep_<t_s | m | pa>``; t_s >= 0, pa > 0) and, where the sparse table
    is evaluated, the reference geometry a stage gives itself: ``reference_area_m2``
    (``stage<k>.a_ref``, > 0; with its reference_radius_m), ``reference_length_m``
    (``stage<k>.l_ref``, > 0), ``moment_reference_point_m.<j>`` (``stage<k>.mrp_<x|y|z>``); a
    tracked stage's ``drag_area_m2`` (``stage<k>.drag_area``, >= 0); and for a body with a
    ``jettison`` event (a fairing), ``vehicle.bodies.<name>.jettison.<t_s | m | pa>``
    (``jettison<j>.<t_s | m | pa>``, domains as for a separation)."""
    from taichi_launch.reference.staging import jettison_constant, separation_constant

    stages = getattr(vehicle, "stages", ())
    out: dict[str, _Path] = {}
    jets = [b for b in getattr(vehicle, "bodies", ()) if getattr(b, "jettison", None) is not None]
    for j, b in enumerate(jets):  # the order of system.Vehicle.jet_body
        kind, key = _event_kind_key(b.jettison.at)  # a jettison is never at "burnout"
        out[f"vehicle.bodies.{b.name}.jettison.{key}"] = (jettison_constant(j, kind), 1.0, _SEPARATION_DOMAINS[key])
    if len(stages) < 2:
        return out
    table = getattr(vehicle, "aero", None)
    sparse = table is not None and bool(np.any(table.angle_kind >= 0))
    sparse = sparse or any(getattr(s, "aero", None) is not None for s in stages)
    for k, st in enumerate(stages, start=1):
        p = f"vehicle.stages.{st.name}."
        if k >= 2:
            out[p + "ignition_delay_s"] = (f"stage{k}.delay", 1.0, (0.0, True))
        if getattr(st, "track_after_separation", False):
            out[p + "drag_area_m2"] = (f"stage{k}.drag_area", 1.0, (0.0, True))
        if st.separation is not None and st.separation.at != "burnout":
            kind, key = _event_kind_key(st.separation.at)
            out[p + f"separation.{key}"] = (separation_constant(k, kind), 1.0, _SEPARATION_DOMAINS[key])
        if sparse and k >= 2:
            if getattr(st, "radius_ref_m", None) is not None:
                out[p + "reference_area_m2"] = (f"stage{k}.a_ref", 1.0, (0.0, False))
            if getattr(st, "l_ref_m", None) is not None:
                out[p + "reference_length_m"] = (f"stage{k}.l_ref", 1.0, (0.0, False))
            if getattr(st, "mrp_B", None) is not None:
                for j, c in enumerate("xyz"):
                    out[p + f"moment_reference_point_m.{j}"] = (f"stage{k}.mrp_{c}", 1.0, None)
    return out


def _check_stage_order(members: _setup.Members, vehicle, paths: dict, ctx: _Ctx) -> None:
    """Every member's dispersed stage events in an order the simulation handles (issue 14,
    system.check_stage_times): an InputError naming the dispersion of the constant at fault."""
    from taichi_launch.core import system as _system

    consts = members.constants
    if not any(k.startswith("stage") for k in consts):
        return
    import types

    try:
        _system.check_stage_times(types.SimpleNamespace(**_system.stage_fields(vehicle)), members)
    except ValueError as exc:
        const = str(exc).split(":")[0].rsplit(" ", 1)[-1]
        names = [k for k, c in paths.items() if c[0] == const] or [const]
        raise ctx.error(f"dispersions.{names[0]}", str(exc).split(": ", 1)[1]) from None


#: The largest magnitude of a dispersed vehicle value (as of a vehicle file's numbers,
#: inputs.vehicle_toml.VALUE_MAX) and of a dispersed member scalar (a scale factor).
VEHICLE_VALUE_MAX = 1e15
SCALAR_MAX = 1e6


def _check_domain(name: str, v: np.ndarray, dom, ctx: _Ctx, cap: float = VEHICLE_VALUE_MAX) -> None:
    """Every member's value of dispersion ``name`` finite, of magnitude <= ``cap`` and inside
    ``dom`` = (lower bound, inclusive[, upper bound, exclusive]) (None: any), by the same rule as
    the value in its file: an InputError naming the dispersion and the first member outside."""
    big = np.flatnonzero(~np.isfinite(v) | (np.abs(v) > cap))
    if big.size:
        raise ctx.error(
            f"dispersions.{name}",
            f"finite values of magnitude <= {cap:g} for every member",
            f"{v[big[0]]!r} for member {int(big[0])}",
        )
    if dom is None:
        return
    lo, inclusive = dom[0], dom[1]
    hi = dom[2] if len(dom) > 2 else None
    bad = np.flatnonzero((v < lo if inclusive else v <= lo) | (False if hi is None else v >= hi))
    if bad.size:
        within = f"{'>=' if inclusive else '>'} {lo}" + ("" if hi is None else f" and < {hi}")
        raise ctx.error(
            f"dispersions.{name}",
            f"values {within} for every member, as in the vehicle or campaign file (nothing is "
            f"clamped; bound the draw, e.g. normal_clipped or truncated_normal with min and max)",
            f"{v[bad[0]]!r} for member {int(bad[0])}",
        )


def _random_names(dispersions: dict) -> list[str]:
    """The dispersions that take part in a unit design (not fixed, not list), sorted."""
    return sorted(k for k, s in dispersions.items() if s["dist"] not in ("fixed", "list"))


def design_inputs(cfg: dict) -> list[str]:
    """The inputs of a campaign's design in column order (sorted names; ``"seed"`` included for
    saltelli / morris designs with per-member turbulence seeds): the inputs whose Sobol indices
    or elementary effects are reported."""
    names = _random_names(cfg["dispersions"])
    if cfg["campaign"]["design"] in ("saltelli", "morris") and cfg["turbulence"]["seed"] == "per_member":
        names = sorted([*names, "seed"])
    return names


def _unit_values(cfg: dict, n: int, ctx: _Ctx) -> dict[str, np.ndarray]:
    """{input: (n,) unit coordinates} of the non-legacy draws (docs/uq.md), copula applied."""
    design, seed = cfg["campaign"]["design"], cfg["campaign"]["seed"]
    disp, corr = cfg["dispersions"], cfg.get("correlations")
    cnames = list(corr["names"]) if corr else []
    if design in ("saltelli", "morris"):
        names = design_inputs(cfg)
        d = len(names)
        if d == 0:
            raise ctx.error("campaign.design", f"dispersions to analyse for design {design!r}", "none dispersed")
        per = d + 2 if design == "saltelli" else d + 1
        if n % per:
            raise ctx.error(
                "campaign.members",
                f"a multiple of {per} for design {design!r} with {d} inputs {names} "
                f"(e.g. {max(n // per, 1) * per} or {(n // per + 1) * per})",
                n,
            )
        if design == "saltelli":
            u = uq.saltelli_design(n // per, d, seed)
        else:
            u = uq.morris_design(n // per, d, seed)[0]
        return {nm: u[:, j] for j, nm in enumerate(names)}
    if design == "mc":
        names = [k for k in _random_names(disp) if k in cnames or disp[k]["dist"] not in _LEGACY_DISTS]
    else:
        names = _random_names(disp)
    u = uq.unit_design(design, n, names, seed)
    if corr:
        idx = [names.index(c) for c in cnames]
        u[:, idx] = uq.gaussian_copula(u[:, idx], np.asarray(corr["matrix"], dtype=np.float64))
    return {nm: u[:, j] for j, nm in enumerate(names)}


def draw_members(cfg: dict, dispersions: dict, n: int, ctx: _Ctx, vehicle=None) -> _setup.Members:
    seed = cfg["campaign"]["seed"]
    tseed = cfg["turbulence"]["seed"]
    units = _unit_values(cfg, n, ctx)
    if "seed" in units:  # the turbulence realisation as one input of a sensitivity design
        seeds = np.floor(units["seed"] * 2.0**53).astype(np.uint64)
    elif tseed == "per_member":
        seeds = stream(seed, "seed").integers(0, 2**64, size=n, dtype=np.uint64)
    else:
        seeds = np.full(n, tseed, dtype=np.uint64)
    paths = vehicle_paths(vehicle) if vehicle is not None else {}
    scalars, initial, constants = {}, {}, {}
    for name, spec in dispersions.items():
        if name == WIND_CHOICE:  # the profile index of each member (issue 15)
            files = wind_choices(spec)
            if name in units:  # discrete: the weighted choice through the design's coordinate
                index = uq.Distribution("discrete", {"values": list(range(len(files))), "weights": spec["weights"]})
                constants[WIND_CONSTANT] = index.ppf(units[name])
            else:  # a list: member i flies values[i]
                constants[WIND_CONSTANT] = np.array([files.index(f) for f in spec["values"]], dtype=np.float64)
            continue
        if name in units:
            v = uq.Distribution(spec["dist"], {k: x for k, x in spec.items() if k != "dist"}).ppf(units[name])
        else:
            v = draw(spec, n, stream(seed, name))
        _check_domain(name, v, None, ctx, cap=SCALAR_MAX if name in SCALAR_DOMAINS else VEHICLE_VALUE_MAX)
        if name in _setup.INITIAL_DISPERSIBLE:
            o = _options.by_key(name.rsplit(".", 1)[0] if name[-1].isdigit() else name)
            if not o.n:  # a scalar option: every member's value passes its check (pitch in [-90, 90])
                for x in v:
                    o.check(float(x), f"dispersions.{name}", ctx)
            initial[name] = v
            continue
        if name in SITE_PATHS:
            o = _options.by_key(name)
            for x in v:  # every member's value passes the key's own check (latitude in [-90, 90])
                o.check(float(x), f"dispersions.{name}", ctx)
            const, factor = SITE_PATHS[name]
            constants[const] = v * factor
            if name == "site.h_m" and cfg["simulation"]["ground_altitude_m"] is None:
                constants["earth.h_pad"] = v.copy()  # the ground follows the pad
            continue
        if name.startswith("vehicle."):
            if name not in paths:
                raise ctx.error(
                    f"dispersions.{name}", f"a dispersible path of this vehicle, one of {sorted(paths)}", name
                )
            const, factor, dom = paths[name]
            _check_domain(name, v, dom, ctx)
            if const in constants:
                raise ctx.error(f"dispersions.{name}", f"one dispersion of {const} (another path names it)", name)
            constants[const] = v * factor
            continue
        _check_domain(name, v, SCALAR_DOMAINS[name], ctx, cap=SCALAR_MAX)
        scalars[name] = v
    members = _setup.make_members(n, seed=seeds, initial=initial, constants=constants, **scalars)
    if vehicle is not None:
        _check_stage_order(members, vehicle, paths, ctx)
    return members


def wind_choices(spec: dict) -> list[str]:
    """The distinct wind files of a validated environment.wind_file dispersion, in the order
    of its values (the profile index of each file; a list's repeats count once)."""
    return list(dict.fromkeys(spec["values"]))
