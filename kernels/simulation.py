"""The Taichi wiring of all models and the ensemble kernel (twin of reference.simulation).

One :class:`Ensemble` holds the per-member state, parameters and accumulators in fields, the
shared read-only tables, and the ONE kernel that advances time: ``advance(k0, n, ...)`` runs the
members in parallel (outer loop) over a window of n steps (serial inner loop), in the order of
design.md "One time step" - the same order as :mod:`taichi_launch.reference.simulation`, whose
docstrings are the specification. Fields, records and the history layout come from the
declarations of :mod:`taichi_launch.core.system` (state variables, outputs, quantities, history
columns, runtime constants); compile-time options (the System's static fields: turbulence
variant, altitude model, attitude scheme, guidance mode, switches) are ``ti.static``.
"""

import numpy as np
import taichi as ti

from taichi_launch.core import system as S
from taichi_launch.core.setup import MEMBER_SCALARS
from taichi_launch.core.system import BURNOUT, DIVERGED, IMPACT, LIFTOFF_MARGIN_M, RUNNING
from taichi_launch.kernels import (
    actuator,
    aero,
    airflow,
    atmosphere,
    attitude,
    debris,
    dynamics,
    frames,
    gravity,
    guidance,
    integrator,
    loads,
    mass,
    pad,
    polymath,
    quaternion,
    rail,
    rng,
    runtime,
    staging,
    table,
    thrust,
    turbulence,
    wind,
)
from taichi_launch.reference.mass import TANK_MODELS
from taichi_launch.reference.staging import (
    ALTITUDE_EVENT,
    QDYN_EVENT,
    TIME_EVENT,
    jettison_constant,
    separation_constant,
)

vec3 = ti.math.vec3
mat3 = ti.math.mat3
P = {name: i for i, name in enumerate(MEMBER_SCALARS)}
LIQUID, GRAIN = TANK_MODELS.index("liquid"), TANK_MODELS.index("grain")


def _ti_dtype(dtype: str):
    return ti.f64 if dtype == "f64" else ti.i32


def record_type(fields, sys):
    """Host-only. A Taichi struct type of declared (name, size, dtype[, unit]) record fields."""
    members = {}
    for f in fields:
        name, size, dtype = f[0], f[1], f[2]
        dt = _ti_dtype(dtype)
        if isinstance(size, tuple):
            members[name] = ti.types.matrix(size[0], size[1], dt)
        else:
            k = S.var_size(f, sys)
            members[name] = dt if k == 0 else ti.types.vector(k, dt)
    return ti.types.struct(**members)


def tables(sys) -> dict[str, tuple[np.ndarray, int]]:
    """Host-only. The shared read-only tables: name -> (array, vector width or 0)."""
    veh, g = sys.vehicle, sys.gnc
    thr_t, thr_thrust, thr_n = veh.thr_t, veh.thr_thrust, veh.thr_n.astype(np.int32)
    if thr_n.size == 0:  # an unpowered vehicle: one unused row (fields need a positive size)
        thr_t, thr_thrust, thr_n = np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1, dtype=np.int32)
    out = {
        "atm_rho": (sys.atm.rho, 0),
        "atm_a": (sys.atm.a, 0),
        "wind_alt": (sys.wind.alt, 0),
        "wind_tab": (sys.wind.tab, 3),
        "thr_t": (thr_t, 0),
        "thr_thrust": (thr_thrust, 0),
        "thr_n": (thr_n, 0),
        "pitch_t": (g.pitch_t, 0),
        "pitch_rad": (g.pitch_rad, 0),
        "guid_burn_end": (g.burn_end, 0),
        "tank_center": (veh.tank_center, 3),
    }
    if sys.wind.n_profiles > 1:  # issue 15: the stacked profiles, each member reads its own row
        out["wind_p_alt"] = (sys.wind.p_alt, 0)
        out["wind_p_tab"] = (sys.wind.p_tab, 3)
        out["wind_p_n"] = (sys.wind.p_n.astype(np.int32), 0)
    for j, a in enumerate(sys.aero.arrays()):
        out[f"aero{j}"] = (a, 0)
    out["aero_axes"] = (sys.aero.axes_tab, 0)  # issue 13: the N-D tables' axis grids and values
    for j, v in enumerate(sys.aero.model.values):
        out[f"aero_nd{j}"] = (v, v.shape[-1])
    ld = sys.loads
    if ld.on:  # issue 28: the station model
        names = ("x_b", "mid", "body_frac", "body_long", "body_L2", "aero_frac", "aero_x", "aero_X", "axial_frac")
        for name in names:
            out[f"lds_{name}"] = (np.ascontiguousarray(getattr(ld, name), dtype=np.float64), 0)
    return out


@ti.func
def _flat_index(I, off: ti.template(), strides: ti.template()):
    """The position in a packed buffer of field index I (transfer_layout's offset and strides)."""
    k = off
    for d in ti.static(range(len(strides))):
        k += I[d] * strides[d]
    return k


@ti.func
def _move_all(
    f: ti.template(),
    I,
    comps: ti.template(),
    is_int: ti.template(),
    f64: ti.template(),
    i32: ti.template(),
    k,
    put: ti.template(),
):
    """Every component of f[I] from the packed buffer at k, k + 1, ... (put) or into it."""
    for c in ti.static(range(max(len(comps), 1))):
        if ti.static(is_int):
            _move(f, I, comps, c, i32, k + c, put)
        else:
            _move(f, I, comps, c, f64, k + c, put)


@ti.func
def _move(f: ti.template(), I, comps: ti.template(), c: ti.template(), buf: ti.template(), k, put: ti.template()):
    """One element of a packed transfer: component c (comps[c]; a scalar field when comps is
    empty) of f[I] from buf[k] (put) or into it."""
    if ti.static(put):
        if ti.static(len(comps) == 0):
            f[I] = buf[k]
        else:
            f[I][comps[c]] = buf[k]
    else:
        if ti.static(len(comps) == 0):
            buf[k] = f[I]
        else:
            buf[k] = f[I][comps[c]]


def _elem(f) -> tuple[int, ...]:
    """Host-only. The element shape of a Taichi field: () scalar, (k,) vector, (r, c) matrix."""
    return () if not hasattr(f, "n") else ((f.n,) if f.ndim == 1 else (f.n, f.m))


@ti.func
def _is_init(x, init):
    """1 where x equals init (NaN matching NaN), else 0 (i32)."""
    same = 0
    if x == init or (not (x == x) and not (init == init)):
        same = 1
    return same


def _all_init(arr: np.ndarray, init: float) -> bool:
    """Host-only. Whether every element of arr equals init (NaN matching NaN); a broadcast of
    one value (all strides 0, e.g. a big variable Ensemble.store_state left at init) by that one."""
    if arr.size and not any(arr.strides):
        arr = np.asarray(arr[(0,) * arr.ndim]).reshape(1)
    return bool(np.isnan(arr).all()) if np.isnan(init) else bool((arr == init).all())


def capacity_for(n: int, minimum: int = 64) -> int:
    """Host-only. Field capacity for n members: a power of two >= max(n, minimum), so runs of
    similar size share one compiled kernel (and Taichi's offline cache across processes)."""
    return max(minimum, 1 << max(int(n) - 1, 0).bit_length())


def _field(dtype, k, shape):
    return runtime.field(dtype, shape, k)


#: Fields of more elements a member than this keep transfers of their own (the binned envelopes,
#: 2 x 170 x 7 a member: filled on the device or downloaded alone), so that the packed buffers of
#: :func:`transfer_layout` stay small (~2 kB a member).
PACK_LIMIT = 512


def transfer_layout(fields: dict, per_member=()) -> tuple[tuple, dict, tuple[int, int]]:
    """Host-only. The layout of fields (name -> float64 or int32 Taichi field) in two flat
    buffers, float64 and int32, that one kernel copies in or out (``Ensemble._copy``):
    Taichi compiles a kernel of its own for every field's from_numpy / to_numpy (0.06 s each,
    120 of them were half of a cold compile), these are two.

    per_member: the names of fields whose first axis is the member (the copy kernel moves them
    in one loop over the members, see ``Ensemble._copy``); the others are shared tables.
    Returns spec ((field, is_int, offset, strides, comps, member), ...) for the kernels:
    strides per field index [buffer elements], comps the element indices in C order (() for a
    scalar field, (0,), (1,), ... of a vector, (0, 0), (0, 1), ... of a matrix), member True for
    a per-member field; where {name: (is_int, offset, shape)} with shape the field's to_numpy()
    shape (C order in the buffer); sizes (float64 elements, int32 elements) with at least one
    each.
    """
    spec, where, used = [], {}, [0, 0]
    for name, f in fields.items():
        is_int = f.dtype == ti.i32
        if not is_int and f.dtype != ti.f64:
            raise TypeError(f"field {name}: only float64 and int32 fields are packed, not {f.dtype}")
        elem = _elem(f)
        shape = tuple(f.shape) + elem
        strides = tuple(int(np.prod(shape[d + 1 :])) for d in range(len(f.shape)))
        k = int(is_int)
        comps = tuple(np.ndindex(*elem)) if elem else ()
        spec.append((f, bool(is_int), used[k], strides, comps, name in per_member))
        where[name] = (bool(is_int), used[k], shape)
        used[k] += int(np.prod(shape))
    return tuple(spec), where, (max(used[0], 1), max(used[1], 1))


def pack(where: dict, sizes: tuple[int, int], values: dict) -> tuple[np.ndarray, np.ndarray]:
    """Host-only. The flat float64 and int32 buffers of :func:`transfer_layout` holding values
    {name: array of the field's to_numpy() shape}, every name of ``where``."""
    bufs = (np.empty(sizes[0], dtype=np.float64), np.empty(sizes[1], dtype=np.int32))
    for name, (is_int, off, shape) in where.items():
        a = np.asarray(values[name])
        if a.shape != shape:
            raise ValueError(f"{name}: shape {a.shape}, the field's is {shape}")
        bufs[is_int][off : off + a.size] = a.ravel()
    return bufs


def unpack(where: dict, bufs: tuple[np.ndarray, np.ndarray]) -> dict[str, np.ndarray]:
    """Host-only. {name: array of the field's to_numpy() shape} from the buffers of :func:`pack`."""
    return {n: bufs[i][off : off + int(np.prod(shape))].reshape(shape) for n, (i, off, shape) in where.items()}


@ti.data_oriented
class Ensemble:
    """Fields and kernel for one System structure (built on the host after runtime.init).

    sys: the host System (taichi_launch.core.system); capacity: members; history_capacity:
    recorded members; window_samples: history samples per window.
    """

    def __init__(self, sys, capacity: int, history_capacity: int, window_samples: int):
        n = int(capacity)
        self.n = n
        self.sys = sys
        self.key = S.structure_key(sys)
        veh = sys.vehicle
        self.n_tanks = veh.tank_m0.size
        self.n_bodies = veh.body_m.size
        self.n_thrusters = veh.thr_isp.size
        self.thr_tank = list(veh.thr_tank)
        # compile-time switches (the System's static fields)
        self.opt = {
            "turbulence": sys.wind.turbulence,
            "altitude_model": sys.earth.altitude_model,
            "scheme": sys.num.attitude_scheme,
            "atm_interp": sys.atm.interpolate,
            "guidance": sys.gnc.mode,
            "load_relief": sys.gnc.load_relief,  # issue 28
            "actuator": sys.gnc.actuator,
            "gravity_turn": sys.gnc.gravity_turn,
            "closed_loop": sys.gnc.closed_loop_stage,
            "aero": sys.aero.on,
            "aero_legacy": sys.aero.legacy,
            "aero_nd": sys.aero.nd,
            "thrust": veh.thrust_on,
            "stop_at_burnout": sys.num.stop_at_burnout,
            "hold_down": sys.num.hold_down,
            "rail": sys.num.rail,
            "wind_profiles": sys.wind.n_profiles,
            "staged": veh.staged,
            "loads": sys.loads.on,  # issue 28: the running loads
        }
        # the running loads' station model (issue 28, compile-time layout)
        self.n_seg = int(sys.loads.mid.size)
        self.lds_parts, self.lds_thr = sys.loads.stage_parts, sys.loads.stage_thruster
        # stages (issue 14, compile-time): S, each item's stage, separation and jettison kinds
        self.n_stages = veh.n_stages
        self.body_stage, self.tank_stage, self.thr_stage = veh.body_stage, veh.tank_stage, veh.thr_stage
        self.sep_kind, self.jet_body, self.jet_kind = veh.sep_kind, veh.jet_body, veh.jet_kind
        # per-stage aero configurations (issue 14, compile-time): (row base, A_ref, l_ref, MRP
        # constant names) per configuration and each stage's configuration index
        self.aero_conf = sys.aero.conf
        self.n_conf = sys.aero.n_conf
        self.stage_conf = sys.aero.stage_conf or (0,) * veh.n_stages
        self.state_vars = S.STATE_VARS
        self.integrals = tuple(v for v in S.STATE_VARS if v.integral_of is not None)
        self.history = S.HISTORY
        # the declarations as tuples of plain constants (what ti.static takes); component -1: scalar
        self.h_spec = tuple((c.record, c.source, -1 if c.component is None else c.component) for c in self.history)
        self.q_spec = tuple((q.source, -1 if q.component is None else q.component) for q in S.QUANTITY_DECL)
        self.n_q = len(self.q_spec)
        self.i_spec = tuple((v.name, v.integral_of) for v in self.integrals)
        self.Env = record_type(S.ENV_FIELDS, sys)
        self.Eval = record_type(S.OUTPUTS, sys)
        # runtime scalars (uploaded per setup, so setups of one structure share a kernel)
        self.K = {name: j for j, name in enumerate(S.runtime_constants(sys))}
        self.c = ti.field(ti.f64, shape=len(self.K))
        K = self.K
        # positions in c of the per-tank / per-thruster constants, read with mck (per member
        # where dispersed)
        self.k_tank = [
            (K[f"tank{j}.radius"], K[f"tank{j}.length"], K[f"tank{j}.density"], K[f"tank{j}.roll"])
            for j in range(self.n_tanks)
        ]
        self.tank_model = tuple(veh.tank_model)  # compile-time, per tank (reference.mass.TANK_MODELS)
        # positions in c of the stage constants (issue 14): separation thresholds of stages
        # 1..S-1, coast delays of stages 2..S, jettison thresholds
        self.k_sep = [K[separation_constant(k, veh.sep_kind[k - 1])] for k in range(1, veh.n_stages)]
        self.k_delay = [K[f"stage{k}.delay"] for k in range(2, veh.n_stages + 1)]
        self.k_jet = [K[jettison_constant(j, veh.jet_kind[j])] for j in range(len(veh.jet_body))]
        # the separations and jettisons located inside the step (issue 27: altitude and q_dyn
        # thresholds; time ones are known times), compile-time
        located = (ALTITUDE_EVENT, QDYN_EVENT)
        self.located_sep = tuple(
            (k, veh.sep_kind[k - 1]) for k in range(1, veh.n_stages) if veh.sep_kind[k - 1] in located
        )
        self.located_jet = tuple(j for j in range(len(veh.jet_body)) if veh.jet_kind[j] in located)
        self.has_qdyn = veh.staged and (QDYN_EVENT in tuple(veh.sep_kind) or QDYN_EVENT in tuple(veh.jet_kind))
        # tracked separated stages (compile-time stage numbers) and their C_D A positions in c
        self.track_stage = tuple(veh.track_stage)
        self.k_cda = [K[f"stage{k}.drag_area"] for k in self.track_stage]
        names = ("x", "y", "z", "isp", "scale", "mis_pitch", "mis_yaw")
        self.k_thr = [[K[f"thr{j}.{c}"] for c in names] for j in range(self.n_thrusters)]
        # shared read-only tables
        self.tab = {}
        for name, (arr, width) in tables(sys).items():
            dt = ti.i32 if arr.dtype.kind == "i" else ti.f64
            shape = arr.shape[:-1] if width else arr.shape
            self.tab[name] = _field(dt, width, shape)
        self.aero_tables = [self.tab[f"aero{j}"] for j in range(len(sys.aero.arrays()))]
        # the N-dimensional aero model (issue 13): its layout with constant positions, value fields
        self.aero_spec = S.aero_model(sys)[0]
        self.aero_nd = tuple(self.tab[f"aero_nd{j}"] for j in range(len(sys.aero.model.values)))
        # per-member parameters and the mass-property workspace
        self.seed = ti.field(ti.u64, shape=n)
        # the sparse table's brackets of each member's last evaluation: the next one tries them
        # first (aero.coefficients_hinted; not state: the results never depend on them)
        self.brackets = runtime.field(ti.i32, n, 18)
        self.par = ti.Vector.field(len(MEMBER_SCALARS), ti.f64, shape=n)
        # per-member runtime constants (issue 15): the System's compile-time list of names
        self.KD = {name: j for j, name in enumerate(sys.disp.names)}
        self.KDk = {self.K[name]: j for name, j in self.KD.items()}  # by position in c
        self.mc = ti.field(ti.f64, shape=(n, max(len(self.KD), 1)))
        nb = self.n_bodies + self.n_tanks
        self.m_bodies = ti.field(ti.f64, shape=(n, nb))
        self.p_B = ti.Vector.field(3, ti.f64, shape=(n, nb))
        self.I_bodies = ti.Matrix.field(3, 3, ti.f64, shape=(n, nb))
        # declared state: one field per variable, under the variable's name
        for v in self.state_vars:
            shape = S.var_shape(v, sys)
            if len(shape) == 2:  # a 2-D array per member: a scalar field (N, a, b)
                setattr(self, v.name, runtime.field(_ti_dtype(v.dtype), (n, *shape)))
            else:
                setattr(self, v.name, _field(_ti_dtype(v.dtype), S.var_size(v, sys), n))
        self.bin_spec = sys.bins.spec()
        # decimated histories of the selected members, one window at a time
        self.n_hist = max(int(history_capacity), 1)
        self.window_samples = max(int(window_samples), 1)
        self.hslot = runtime.field(ti.i32, n)
        # issue 27 item 4: the per-phase steps (static) and the reduction over the live members
        # that scheduled_step() carries: [min phase ticks, earliest ignition to come [s], live,
        # debris flying, the step's start tick, run over (1), the step's end tick]
        self.schedule_spec = tuple(sys.num.schedule)
        self.sched = ti.field(ti.f64, shape=7)
        self.hist = ti.field(ti.f64, shape=(self.n_hist, self.window_samples, len(self.history)))
        # packed host transfers (transfer_layout): in, the tables and runtime scalars with the
        # members' inputs and small state (one copy kernel to compile, not two); out, the small
        # state
        small = [v.name for v in self.state_vars if S.var_size(v, sys) <= PACK_LIMIT]
        self.big_vars = [v for v in self.state_vars if v.name not in small]
        shared = {"c": self.c, **self.tab}
        inputs = {k: getattr(self, k) for k in ("par", "mc", "m_bodies", "p_B", "I_bodies", "hslot", *small)}
        if shared.keys() & inputs.keys():
            raise ValueError(f"table and member field names clash: {sorted(shared.keys() & inputs.keys())}")
        self._layout = {
            "inputs": transfer_layout({**shared, **inputs}, per_member=inputs),
            "state": transfer_layout({k: getattr(self, k) for k in small}, per_member=small),
        }
        self._spec = {k: v[0] for k, v in self._layout.items()}

    # ---- host side: upload and download -------------------------------------------------

    def load(self, sys, members, state0, history_members) -> int:
        """Host-only. Upload the System's tables and runtime scalars with a batch of <= capacity
        members (parameters, masses, state, history slots), in one packed copy; returns the
        active member count. Slots beyond it are marked stopped."""
        m = members.n
        if m > self.n or np.asarray(history_members).size > self.n_hist:
            raise ValueError("batch larger than the Ensemble's capacity")
        values = self.table_values(sys)

        def pad(arr, fill=0):
            out = np.full((self.n,) + arr.shape[1:], fill, dtype=arr.dtype)
            out[:m] = arr
            return out

        veh = sys.vehicle
        self.seed.from_numpy(pad(members.seed.astype(np.uint64)))
        values["par"] = pad(np.stack([getattr(members, k) for k in MEMBER_SCALARS], axis=1), 1.0)
        shared = S.runtime_constants(sys)  # per-member runtime constants (padded slots: the shared values)
        mc = [pad(np.asarray(members.constants[k], dtype=np.float64), shared[k]) for k in self.KD]
        values["mc"] = np.stack(mc, axis=1) if mc else np.zeros((self.n, 1))
        body_m, body_p, body_I = S.member_bodies(sys, members)
        m_b = np.concatenate([body_m, np.broadcast_to(veh.tank_m0, (m, self.n_tanks))], axis=1)
        p_b = np.concatenate([body_p, np.broadcast_to(veh.tank_center, (m, self.n_tanks, 3))], axis=1)
        I_b = np.zeros((m, self.n_bodies + self.n_tanks, 3, 3))
        I_b[:, : self.n_bodies] = body_I
        values.update(m_bodies=pad(m_b, 1.0), p_B=pad(p_b), I_bodies=pad(I_b))
        slot = np.full(self.n, -1, dtype=np.int32)
        hm = np.asarray(history_members, dtype=np.int64)
        slot[hm] = np.arange(hm.size, dtype=np.int32)
        values["hslot"] = slot
        values.update(self.state_values(state0, pad))
        self._put("inputs", *pack(*self._layout["inputs"][1:], values))
        return m

    def table_values(self, sys) -> dict[str, np.ndarray]:
        """Host-only. The shared tables and runtime scalars of a System, for the packed upload
        of :meth:`load` (the System's structure must be the compiled Ensemble's)."""
        if S.structure_key(sys) != self.key:
            raise ValueError("System structure differs from the compiled Ensemble's")
        self.sys = sys
        values = {name: arr for name, (arr, _) in tables(sys).items()}
        values["c"] = np.fromiter(S.runtime_constants(sys).values(), dtype=np.float64)
        return values

    def state_values(self, s, pad) -> dict[str, np.ndarray]:
        """Host-only. The padded arrays of a State's small variables (padded slots: stopped,
        identity attitude), for the packed upload; the big ones (``big_vars``: the binned
        envelopes) are copied here, or filled in place where the State leaves them out (a partial
        State, system.empty_state) or they are still at their declared initial value (73 kB a
        member not uploaded for the default envelopes)."""
        m = s.q.shape[0]
        out = {}
        for v in self.state_vars:
            arr = getattr(s, v.name, None)
            if v in self.big_vars and (arr is None or _all_init(arr, v.init)):
                getattr(self, v.name).fill(v.init)  # left out of a partial State, or at its init value
                continue
            arr = arr.astype(np.float64 if v.dtype == "f64" else np.int32, copy=False)
            out[v.name] = pad(arr, BURNOUT) if v.name == "status" else pad(arr)
            if v.name == "q":
                out[v.name][m:, 0] = 1.0
            out[v.name] = out[v.name].reshape(getattr(self, v.name).shape + _elem(getattr(self, v.name)))
            if v in self.big_vars:
                getattr(self, v.name).from_numpy(np.ascontiguousarray(out.pop(v.name)))
        return out

    def store_state(self, s) -> None:
        """Host-only. Copy the fields of the active members back into a State."""
        m = s.q.shape[0]
        where, sizes = self._layout["state"][1:]
        bufs = (np.empty(sizes[0], dtype=np.float64), np.empty(sizes[1], dtype=np.int32))
        self._get("state", *bufs)
        arrays = unpack(where, bufs)
        # the big variables (the binned envelopes) still at their init value on every active
        # member (no window opened): read-only broadcasts of it, no download
        untouched = bool(self.big_vars) and self._untouched(m) == m
        for v in self.state_vars:
            shape = (m, *S.var_shape(v, self.sys))
            f = getattr(self, v.name)
            if v.name not in arrays and v.dtype == "f64" and _elem(f) == () and f.shape[1:] == shape[1:]:
                # a big variable: the active rows, in place (the slots beyond m are not stepped)
                if untouched:
                    setattr(s, v.name, np.broadcast_to(np.float64(v.init), shape))
                    continue
                arr = np.empty(shape)
                self._rows(f, arr)
                setattr(s, v.name, arr)
                continue
            arr = arrays[v.name] if v.name in arrays else f.to_numpy()
            setattr(s, v.name, arr[:m].reshape(shape).astype(np.float64 if v.dtype == "f64" else np.int64))

    @ti.kernel
    def _untouched(self, m: ti.i32) -> ti.i32:
        """How many of the first m members hold every big scalar variable's declared init value
        in all its elements (NaN matching NaN): one kernel for all of them (one compile an
        Ensemble, 0.09 s). A member's scan stops at its first element off init, so a run whose
        window opened does not read every row twice (here, then in the download)."""
        count = 0
        for i in range(m):
            same = 1
            for j in ti.static(range(len(self.big_vars))):
                f, init = ti.static(getattr(self, self.big_vars[j].name), float(self.big_vars[j].init))
                if ti.static(_elem(f) == () and len(f.shape) in (2, 3)):  # vector fields: never broadcast
                    for a in range(f.shape[1]):
                        if ti.static(len(f.shape) == 2):
                            same &= _is_init(f[i, a], init)
                        else:
                            for b in range(f.shape[2]):
                                same &= _is_init(f[i, a, b], init)
                                if same == 0:
                                    break
                        if same == 0:
                            break
            count += same
        return count

    @ti.kernel
    def _rows(self, f: ti.template(), out: ti.types.ndarray(dtype=ti.f64)):
        """The first out.shape[0] members' rows of the f64 field f into the ndarray out (shape
        (m, *f.shape[1:])): a big state variable's download (the binned envelopes, 19 kB a
        member) without the capacity's padding rows or a second copy."""
        for I in ti.grouped(out):
            out[I] = f[I]

    @ti.kernel
    def _copy(
        self,
        which: ti.template(),
        put: ti.template(),
        f64: ti.types.ndarray(dtype=ti.f64, ndim=1),
        i32: ti.types.ndarray(dtype=ti.i32, ndim=1),
    ):
        """put True: the flat buffers of :func:`pack` into the fields of layout ``which``;
        False: those fields into the buffers (for :func:`unpack`).

        The shared tables in one serial task, a loop per table; the per-member fields in one
        loop over the members, each member's elements moved one after another (straight-line
        code; a field of more than one axis per member keeps a loop over them). A loop per
        field (~200 in the two layouts of the default vehicle, in one function) took 16-17 s
        of a cold compile, more than the step kernel; this form takes 7-9.5 s (the 2-core host,
        docs/performance.md): Taichi's IR passes grow faster than linearly with the loops of one
        function. The copy itself (a few MB) takes milliseconds."""
        spec = ti.static(self._spec[which])
        for _ in range(1):
            for j in ti.static(range(len(spec))):
                f, is_int, off, strides, comps, member = ti.static(spec[j])
                if ti.static(not member):
                    for I in ti.grouped(ti.ndrange(*f.shape)):
                        _move_all(f, I, comps, is_int, f64, i32, _flat_index(I, off, strides), put)
        for m in range(self.n):
            for j in ti.static(range(len(spec))):
                f, is_int, off, strides, comps, member = ti.static(spec[j])
                if ti.static(member and len(f.shape) == 1):
                    _move_all(f, m, comps, is_int, f64, i32, off + m * strides[0], put)
                elif ti.static(member and len(f.shape) == 2):
                    for a in range(f.shape[1]):
                        I = ti.Vector([m, a])
                        _move_all(f, I, comps, is_int, f64, i32, _flat_index(I, off, strides), put)
                elif ti.static(member):
                    for a, b in ti.ndrange(f.shape[1], f.shape[2]):
                        I = ti.Vector([m, a, b])
                        _move_all(f, I, comps, is_int, f64, i32, _flat_index(I, off, strides), put)

    def _put(self, which: str, f64: np.ndarray, i32: np.ndarray) -> None:
        if not runtime.spirv():
            self._copy(which, True, f64, i32)
            return
        spec, where, _ = self._layout[which]
        for (f, *_), arr in zip(spec, unpack(where, (f64, i32)).values()):
            f.from_numpy(np.ascontiguousarray(arr))

    def _get(self, which: str, f64: np.ndarray, i32: np.ndarray) -> None:
        """On SPIR-V backends (vulkan, metal, opengl) each field by Taichi's own copy: the
        packed copy kernel reads and writes only the buffers' first ~65,500 elements there
        (found on lavapipe: every table past that offset arrived as zeros)."""
        if not runtime.spirv():
            self._copy(which, False, f64, i32)
            return
        spec, where, sizes = self._layout[which]
        got = pack(where, sizes, {name: f.to_numpy() for name, (f, *_) in zip(where, spec)})
        f64[:], i32[:] = got

    # ---- physics wiring (twins of reference.simulation) -----------------------------------

    @ti.func
    def cst(self, name: ti.template()):
        """The runtime constant ``name`` (a key of system.runtime_constants)."""
        return self.c[self.K[name]]

    @ti.func
    def mcst(self, i, name: ti.template()):
        """Runtime constant ``name`` for member i: its own value when the System disperses it
        (``sys.disp.names``, resolved at compile time), else the shared constant."""
        return self.mck(i, self.K[name])

    @ti.func
    def mck(self, i, k: ti.template()):
        """Runtime constant at position k of ``c`` for member i (mcst by position)."""
        x = 0.0
        if ti.static(k in self.KDk):
            x = self.mc[i, self.KDk[k]]
        else:
            x = self.c[k]
        return x

    @ti.func
    def era(self, t):
        return self.cst("earth.theta0") + self.cst("earth.omega_e") * t

    @ti.func
    def rotations(self, t):
        """Twin of reference rotations: [cos, sin] of the Earth rotation angle at t, t + dt/2
        and t + dt (one cos and one sin, then angle addition)."""
        theta = self.era(t)
        cs0 = ti.math.vec2(polymath.cos(theta), polymath.sin(theta))
        cs_half = frames.rotation_advance(cs0[0], cs0[1], self.cst("earth.cos_half"), self.cst("earth.sin_half"))
        cs_step = frames.rotation_advance(cs0[0], cs0[1], self.cst("earth.cos_step"), self.cst("earth.sin_step"))
        return cs0, cs_half, cs_step

    @ti.func
    def environment(self, i, t, r_I, v_I, q, cs):
        """Twin of reference environment; cs: [cos, sin] of the Earth rotation angle at t."""
        theta = self.era(t)
        R_IE_T = frames.r_theta_cs(cs[0], cs[1])
        r_E = R_IE_T @ r_I
        h, R_NE = frames.altitude_ned(r_E, self.opt["altitude_model"], self.cst("earth.radius"))
        rho, a, atm_flag = atmosphere.lookup(
            self.tab["atm_rho"], self.tab["atm_a"], h, self.cst("atm.dh"), ti.static(self.opt["atm_interp"]),
            self.cst("atm.n_fine"), self.cst("atm.dh_coarse"), self.cst("atm.hold_top"),
        )  # fmt: skip
        p = self.par[i]
        k_wind = vec3(p[P["k_n"]], p[P["k_e"]], p[P["k_d"]])
        wind_N = vec3(0.0)
        wind_flag = 0
        if ti.static(self.opt["wind_profiles"] > 1):  # issue 15: the member's own profile
            prof = ti.cast(self.mcst(i, "wind.profile"), ti.i32)
            wind_N, wind_flag = wind.wind_ned_profiles(
                self.tab["wind_p_alt"], self.tab["wind_p_tab"], self.tab["wind_p_n"], prof, h, k_wind
            )
        else:
            wind_N, wind_flag = wind.wind_ned(self.tab["wind_alt"], self.tab["wind_tab"], h, k_wind)
        R_EI = R_IE_T.transpose()
        wind_B = wind.wind_to_body(wind_N, R_NE, R_EI, q)
        v_air_B = airflow.relative_airflow(v_I, r_I, wind_B, vec3(0.0), q, self.cst("earth.omega_e"))
        return self.Env(
            theta=theta,
            h=h,
            R_NE=R_NE,
            R_EI=R_EI,
            rho=rho,
            a=a,
            wind_N=wind_N,
            wind_B=wind_B,
            v_air_B=v_air_B,
            atm_flag=atm_flag,
            wind_flag=wind_flag,
        )

    @ti.func
    def mass_properties(self, i, m_tank):
        """Twin of reference.simulation.mass_properties: each tank's propellant by its model
        (compile-time per tank: thesis cylinder, liquid column moving aft, port-burning grain);
        a staged vehicle's detached bodies with mass and inertia 0 (issue 14); m_tank: the tank
        masses [kg] (an RK4 stage's own, issue 27)."""
        if ti.static(self.opt["staged"]):
            for b in ti.static(range(self.n_bodies)):
                if self.attached[i][b] == 0:
                    self.m_bodies[i, b] = 0.0
                    self.I_bodies[i, b] = mat3(0.0)
        for j in ti.static(range(self.n_tanks)):
            mt = m_tank[j]
            kt = ti.static(self.k_tank[j])
            radius, length, density = self.mck(i, kt[0]), self.mck(i, kt[1]), self.mck(i, kt[2])
            self.m_bodies[i, self.n_bodies + j] = mt
            if ti.static(self.tank_model[j] == LIQUID):
                dx, I_t = mass.liquid_column(mt, radius, length, density, self.mck(i, kt[3]))
                self.p_B[i, self.n_bodies + j] = self.tab["tank_center"][j] + vec3(dx, 0.0, 0.0)
                self.I_bodies[i, self.n_bodies + j] = I_t
            elif ti.static(self.tank_model[j] == GRAIN):
                self.I_bodies[i, self.n_bodies + j] = mass.grain_inertia(mt, radius, length, density)
            else:
                self.I_bodies[i, self.n_bodies + j] = mass.cylinder_inertia(mt, radius, length)
        return mass.composite(self.m_bodies, self.p_B, self.I_bodies, i)

    @ti.func
    def thrust_directions(self, i, gimbal):
        """Unit thrust direction of every thruster in body axes, (max(n_thrusters, 1), 3): the
        gimbal plus the thruster's misalignment (issue 15; 0 unless dispersed). Computed once a
        step (the gimbal is held over the RK4 stages), twin of reference thrust_directions."""
        dirs = ti.Matrix.zero(ti.f64, max(self.n_thrusters, 1), 3)
        for j in ti.static(range(self.n_thrusters)):
            d_B = thrust.thrust_direction(
                gimbal[0] + self.mck(i, self.k_thr[j][5]), gimbal[1] + self.mck(i, self.k_thr[j][6])
            )
            for c in ti.static(range(3)):
                dirs[j, c] = d_B[c]
        return dirs

    @ti.func
    def thrust_state(self, i, t, m_tank, dirs, r_cm_B, t_piece):
        """Thrust force/moment (body, about r_cm_B), total thrust and mass flow per tank at t;
        dirs: thrust_directions of the step; t_piece [s]: the time that picks each curve's piece
        and whether its stage is lit (twin of reference thrust_state; t itself for the plain
        lookup)."""
        F = vec3(0.0)
        M = vec3(0.0)
        total = 0.0
        mdot = ti.Vector([0.0 for _ in range(self.n_tanks)], dt=ti.f64)
        if ti.static(self.opt["thrust"]):
            p = self.par[i]
            for j in ti.static(range(self.n_thrusters)):
                tank = ti.static(self.thr_tank[j])
                empty = 0
                if m_tank[tank] <= 0.0:
                    empty = 1
                t_j, t_p = t, t_piece
                if ti.static(self.opt["staged"]):  # issue 14: the current stage's burn clock
                    tau, _lit = staging.burn_clock(t, self.t_stage_start[i])
                    tau_p, lit = staging.burn_clock(t_piece, self.t_stage_start[i])
                    t_j, t_p = tau, tau_p
                    if lit == 0 or self.stage[i] != ti.static(self.thr_stage[j]):
                        empty = 1
                    if ti.static(self.opt["closed_loop"] > 0):  # issue 27: the guidance's cut-off
                        if self.cutoff[i] == 1:
                            empty = 1
                T = thrust.thrust_magnitude(
                    t_j, self.tab["thr_t"], self.tab["thr_thrust"], empty, t_p, self.tab["thr_n"][j], j
                )
                # constants by position, inline: a list assigned in a ti.func becomes a vector
                # of runtime values, and mck needs its k at compile time
                T = T * p[P["thrust_scale"]] * self.mck(i, self.k_thr[j][4])
                d_B = vec3(dirs[j, 0], dirs[j, 1], dirs[j, 2])
                pos = vec3(self.mck(i, self.k_thr[j][0]), self.mck(i, self.k_thr[j][1]), self.mck(i, self.k_thr[j][2]))
                Fj, Mj = thrust.thrust_loads(T, d_B, pos, r_cm_B)
                F, M, total = F + Fj, M + Mj, total + T
                mdot[tank] += thrust.mass_flow(T, self.mck(i, self.k_thr[j][3]) * p[P["isp_scale"]])
        return F, M, total, mdot

    @ti.func
    def evaluate(self, i, t, r_I, v_I, w_I, q_stage, m_tank, gust_B, dirs, m, r_cm_B, I_B, env, t_piece):
        dq = ti.math.vec4(0.0)
        q = q_stage
        if ti.static(self.opt["scheme"] == "rk4"):  # q is integrated: its rate; rotations with q/|q|
            dq = attitude.quaternion_rate(q_stage, w_I)
            q = quaternion.quat_normalize(q_stage)
        v_rel_B = env.v_air_B - gust_B
        V, alpha, beta, alpha_tot = aero.aero_angles(v_rel_B)
        mach, q_dyn = aero.mach_qdyn(V, env.rho, env.a)
        F_aero_B = vec3(0.0)
        M_aero_B = vec3(0.0)
        aero_flag = 0
        stage = 1  # the current stage selects the aero configuration and contributions (issue 14)
        if ti.static(self.opt["staged"]):
            stage = self.stage[i]
        if ti.static(self.opt["aero"] and self.opt["aero_legacy"]):  # the sparse table (§5.3.4)
            C, aero_flag, a_ref, l_ref, mrp = self.stage_coefficients(i, stage, mach, alpha, beta, alpha_tot)
            p = self.par[i]
            C[0] *= p[P["cx_scale"]]
            for j in ti.static(range(1, 6)):
                C[j] *= p[P["cn_scale"]]
            F_aero_B, M_aero_B = aero.aero_loads(C, q_dyn, a_ref, l_ref, mrp, r_cm_B)
        if ti.static(self.opt["aero_nd"]):  # N-dimensional contributions (issue 13), air-relative rates
            w_air_B = quaternion.rotate_i2b(q, w_I - vec3(0.0, 0.0, self.cst("earth.omega_e")))
            p = self.par[i]
            F_nd, M_nd, clamped = aero.model_loads(
                self.aero_spec, self.tab["aero_axes"], self.aero_nd, self, v_rel_B, w_air_B, env.a, env.rho, env.h,
                r_cm_B, p[P["cx_scale"]], p[P["cn_scale"]], stage, i,
            )  # fmt: skip
            F_aero_B, M_aero_B = F_aero_B + F_nd, M_aero_B + M_nd
            if clamped != 0:
                aero_flag = 1
        F_T_B, M_T_B, T_total, mdot = self.thrust_state(i, t, m_tank, dirs, r_cm_B, t_piece)
        F_I = quaternion.rotate_b2i(q, F_aero_B + F_T_B)
        M_I = quaternion.rotate_b2i(q, M_aero_B + M_T_B)
        a_I, dw_I = dynamics.rigid_body_derivatives(F_I, M_I, m, I_B, q, w_I)
        a_I = a_I + gravity.gravity_accel(r_I, self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius"))
        mrp = vec3(self.mcst(i, "aero.mrp_x"), self.mcst(i, "aero.mrp_y"), self.mcst(i, "aero.mrp_z"))
        F_n, M_mrp_B, M_n, n_B, n_lat = dynamics.load_indicators(F_aero_B, M_aero_B, F_T_B, m, r_cm_B, mrp)
        return self.Eval(
            dv=a_I,
            dw=dw_I,
            dq=dq,
            V=V,
            alpha=alpha,
            beta=beta,
            alpha_tot=alpha_tot,
            mach=mach,
            q_dyn=q_dyn,
            q_alpha_tot=q_dyn * alpha_tot,
            F_aero_B=F_aero_B,
            M_aero_B=M_aero_B,
            F_n=F_n,
            M_mrp_B=M_mrp_B,
            M_n=M_n,
            n_B=n_B,
            n_lat=n_lat,
            aero_flag=aero_flag,
            thrust=T_total,
            mdot=mdot,
            mass=m,
            V_base=ti.math.vec2(ti.math.nan),  # issue 28: set by running_loads_update where computed
            M_base=ti.math.vec2(ti.math.nan),
        )

    @ti.func
    def stage_coefficients(self, i, stage, mach, alpha, beta, alpha_tot):
        """Twin of reference stage_coefficients for member i flying stage ``stage`` (1-based):
        the row base and geometry constants of the stage's configuration (compile-time per
        stage, picked by the runtime stage), then ONE coefficients call at that base, hinted
        with the brackets of the member's previous evaluation, which it then updates (the
        results never depend on the hint). Returns C vec6, flag i32, a_ref [m^2], l_ref [m],
        mrp vec3 [m]."""
        c0 = ti.static(self.aero_conf[0])
        base = 0
        a_ref = self.mcst(i, c0[1])
        l_ref = self.mcst(i, c0[2])
        mrp = vec3(self.mcst(i, c0[3][0]), self.mcst(i, c0[3][1]), self.mcst(i, c0[3][2]))
        for k in ti.static(range(1, self.n_stages)):  # stages 2..S
            c = ti.static(self.aero_conf[self.stage_conf[k]])
            if ti.static(self.stage_conf[k] != 0):
                if stage == k + 1:
                    base = c[0]
                    a_ref = self.mcst(i, c[1])
                    l_ref = self.mcst(i, c[2])
                    mrp = vec3(self.mcst(i, c[3][0]), self.mcst(i, c[3][1]), self.mcst(i, c[3][2]))
        hint = self.brackets[i]  # the member's previous brackets (whole vectors: see docs/performance.md)
        C, flag, brackets = aero.coefficients_hinted(*self.aero_tables, mach, alpha, beta, alpha_tot, base, hint)
        self.brackets[i] = brackets
        return C, flag, a_ref, l_ref, mrp

    @ti.func
    def guidance_command(self, i, t, r_I, v_I, w_I, q, gimbal_prev, env, m, r_cm_B):
        gimbal = ti.math.vec2(0.0)
        saturated = 0
        if ti.static(self.opt["guidance"] != "off"):
            t_g = pad.flight_time(t, self.held[i], self.t_liftoff[i])  # the clock starts at lift-off
            pitch = guidance.pitch_command(t_g, self.tab["pitch_t"], self.tab["pitch_rad"])
            azimuth = self.mcst(i, "earth.azimuth")  # per member where dispersed (issue 15)
            if ti.static(self.opt["guidance"] == "gravity_turn" and self.opt["gravity_turn"]):
                if t_g >= self.cst("gnc.gravity_turn_start"):
                    v_E = env.R_EI.transpose() @ (v_I - frames.corotation_velocity(r_I, self.cst("earth.omega_e")))
                    pitch = guidance.velocity_pitch(v_E, env.R_NE, azimuth)
            q_cmd = guidance.ned_attitude(pitch, azimuth, env.R_NE, env.R_EI)
            limited = 0
            if ti.static(self.opt["closed_loop"] > 0):  # issue 27: the upper stages to the target orbit
                q_cmd, limited = self.closed_loop_command(i, t, r_I, v_I, q, gimbal_prev, env, m, r_cm_B, q_cmd)
            e_B = guidance.attitude_error_body(q, q_cmd)
            w_B = quaternion.rotate_i2b(q, w_I)
            p = self.par[i]
            relief = ti.math.vec2(0.0)
            if ti.static(self.opt["load_relief"] != "off"):  # issue 28: angle-of-attack feedback
                v_rel = env.v_air_B - self.gust_B[i]
                ref = vec3(1.0, 0.0, 0.0)  # "total": from body x
                if ti.static(self.opt["load_relief"] == "wind"):  # from the Earth-relative velocity
                    ref = env.v_air_B + env.wind_B
                k_alpha = self.mcst(i, "gnc.k_alpha")
                relief = guidance.load_relief(
                    v_rel, ref, env.rho, k_alpha, self.mcst(i, "gnc.lr_q_on"), self.mcst(i, "gnc.lr_q")
                )
            gimbal, saturated = guidance.tvc_command(
                e_B,
                w_B,
                self.gimbal_cmd[i],
                self.mcst(i, "gnc.kp") * p[P["kp_scale"]],
                self.mcst(i, "gnc.kd") * p[P["kd_scale"]],
                self.mcst(i, "gnc.max_angle"),
                self.mcst(i, "gnc.max_rate"),
                self.cst("gnc.period"),
                relief,
            )
            saturated = saturated | limited
        return gimbal, saturated

    @ti.func
    def actuator_update(self, i, dt):
        """Twin of reference actuator_update for member i: the gimbal held over the step from
        t_k (the command, or the second-order actuator's angle at t_k) and the actuator's
        advance over dt [s]. Returns the limit-hit flag (i32)."""
        hit = 0
        if ti.static(self.opt["actuator"]):
            a = self.act[i]
            self.gimbal[i] = ti.math.vec2(a[0], a[1])
            delta, rate, hit = actuator.second_order_step(
                ti.math.vec2(a[0], a[1]),
                ti.math.vec2(a[2], a[3]),
                self.gimbal_cmd[i],
                self.mcst(i, "gnc.act_wn"),
                self.mcst(i, "gnc.act_zeta"),
                self.mcst(i, "gnc.act_max_angle"),
                self.mcst(i, "gnc.act_max_rate"),
                dt,
            )
            self.act[i] = ti.Vector([delta[0], delta[1], rate[0], rate[1]], dt=ti.f64)
        else:
            self.gimbal[i] = self.gimbal_cmd[i]
        return hit

    @ti.func
    def closed_loop_command(self, i, t, r_I, v_I, q, gimbal_prev, env, m, r_cm_B, q_open):
        """Twin of reference closed_loop_command for member i (m [kg], r_cm_B [m]: the step's
        mass properties; q_open the pitch program's command). Returns (q_cmd, limited)."""
        q_cmd = q_open
        limited = 0
        stage = self.stage[i]
        if stage >= ti.static(self.opt["closed_loop"]):
            q_cmd = q  # not thrusting: its own attitude
            _, _, T, mdot = self.thrust_state(
                i, t, self.m_tank[i], self.thrust_directions(i, gimbal_prev), r_cm_B, t + ti.static(S.EVENT_TOL_S)
            )  # fmt: skip
            flow = 0.0
            for j in ti.static(range(self.n_tanks)):
                flow -= mdot[j]  # the propellant flow [kg/s] > 0 (mdot is the tanks' dm/dt)
            if T > 0.0 and self.held[i] == 0:
                a_T, ve = T / m, T / flow
                mu = self.cst("earth.mu")
                n_T, v_n = guidance.inclination_velocity(r_I, v_I, self.cst("gnc.target_incl"))
                r = r_I.norm()
                r_hat = r_I / r
                rdot = r_hat.dot(v_I)
                h = r * n_T.cross(r_hat).dot(v_I)
                G = self.guid[i]
                fresh = G[5] != stage
                left = G[3] - (t - G[2])
                r_T = self.cst("gnc.target_rp")
                solve = 0
                new = ti.Vector(
                    [0.0, 0.0, t, 0.0, 0.0, ti.cast(stage, ti.f64), guidance.gravity_term(r, h, a_T, mu)], dt=ti.f64
                )
                lim = 0
                if stage == ti.static(self.n_stages):  # the insertion law
                    if fresh or left > self.cst("gnc.freeze_time"):
                        solve = 1
                        a_tgt = 0.5 * (r_T + self.cst("gnc.target_ra"))
                        h_T = r_T * ti.sqrt(mu * (2.0 / r_T - 1.0 / a_tgt))
                        T0 = left
                        if fresh:
                            T0 = ti.math.nan
                        A, B, Tn, fn, lim = guidance.insertion_steering(
                            T0, r, rdot, h, v_n, m / flow, ve, a_T, mu, r_T, h_T
                        )
                        new[0] = A
                        new[1] = B
                        new[3] = Tn
                        new[4] = fn
                else:  # the apogee law (a solid stage before the last)
                    T_b = self.tab["guid_burn_end"][stage - 1] - (t - self.t_stage_start[i])
                    if fresh or T_b > self.cst("gnc.apogee_freeze_time"):
                        solve = 1
                        m_prop = 0.0
                        for j in ti.static(range(self.n_tanks)):
                            if stage == ti.static(self.tank_stage[j]):
                                m_prop += self.m_tank[i][j]
                        dv_left = ve * polymath.log(m / (m - m_prop))
                        tau_a = T_b / (1.0 - polymath.exp(-dv_left / ve))
                        A0 = G[0]
                        if fresh:
                            A0 = ti.math.nan
                        A, fn, lim = guidance.apogee_steering(
                            A0, r, rdot, h, v_n, T_b, tau_a, ve, a_T, mu, self.cst("gnc.coast_apogee")
                        )
                        new[0] = A
                        new[3] = T_b
                        new[4] = fn
                valid = 1  # outside the law's domain: the last solution held
                for c in ti.static(range(7)):
                    finite = 0
                    if new[c] == new[c]:
                        if ti.abs(new[c]) < ti.math.inf:
                            finite = 1
                    if finite == 0:
                        valid = 0
                if solve == 1 and valid == 1:
                    G = new
                    self.guid[i] = G
                f_r = G[0] + G[1] * (t - G[2]) + G[6]  # C of the last solution (held when frozen)
                q_s, lim_s = guidance.steering_attitude(r_I, n_T, f_r, G[4], env.R_NE, env.R_EI)
                q_cmd = q_open
                limited = 0
                if G[5] == stage:  # a solution of this stage exists (else the open-loop command)
                    q_cmd = q_s
                    limited = lim_s
                if solve == 1 and valid == 0:
                    limited = 1
                limited = limited | (solve & lim)
                if stage == ti.static(self.n_stages):
                    if guidance.cutoff_due(r_I, v_I, mu, self.target_energy()) == 1:
                        self.cutoff[i] = 1
        return q_cmd, limited

    @ti.func
    def end_altitude(self, t, r_I, cs):
        """Twin of reference end_altitude; cs: [cos, sin] of the Earth rotation angle at t."""
        r_E = frames.r_theta_cs(cs[0], cs[1]) @ r_I
        h, _ = frames.altitude_ned(r_E, self.opt["altitude_model"], self.cst("earth.radius"))
        return h

    @ti.func
    def record(self, i, k, k0_sample, decimation, t, env, out):
        """The HISTORY sample of member i at step k: state fields (still at t_k, with the
        step's gusts and gimbal), environment and outputs of the first stage."""
        slot = self.hslot[i]
        if slot >= 0 and k % decimation == 0:
            s = k // decimation - k0_sample
            for c in ti.static(range(len(self.h_spec))):
                rec, src, comp = ti.static(self.h_spec[c])
                x = 0.0
                if ti.static(rec == "time"):
                    x = t
                elif ti.static(rec == "state"):
                    if ti.static(comp < 0):
                        x = getattr(self, src)[i]
                    else:
                        # the whole vector, then its component: Taichi 1.7.4's loop-invariant
                        # load caching (cache_loop_invariant_global_vars) misses that a store of
                        # the whole vector (gust_B, gimbal, written earlier in the stage loop)
                        # aliases a load of one component, and would record the stale value
                        vec = getattr(self, src)[i]
                        x = vec[comp]
                elif ti.static(rec == "env"):
                    if ti.static(comp < 0):
                        x = getattr(env, src)
                    else:
                        x = getattr(env, src)[comp]
                else:
                    if ti.static(comp < 0):
                        x = getattr(out, src)
                    else:
                        x = getattr(out, src)[comp]
                self.hist[slot, s, c] = x

    @ti.func
    def record_base(self, i, k, k0_sample, decimation, V0, M0):
        """The history's V_base, M_base columns of member i at step k (issue 28: computed after
        the sample of record, from the running loads of the step)."""
        slot = self.hslot[i]
        if slot >= 0 and k % decimation == 0:
            s = k // decimation - k0_sample
            for c in ti.static(range(len(self.h_spec))):
                rec, src, comp = ti.static(self.h_spec[c])
                if ti.static(rec == "out" and src == "V_base"):
                    self.hist[slot, s, c] = V0[comp]
                elif ti.static(rec == "out" and src == "M_base"):
                    self.hist[slot, s, c] = M0[comp]

    @ti.func
    def stage_settling(self, i, t):
        """Twin of reference stage_settling for member i at time t: 1 within win.stage_settle
        after the separation that started its current stage or after that stage's ignition."""
        settling = 0
        if ti.static(self.opt["staged"]):
            settle = self.cst("win.stage_settle")
            stage = self.stage[i]
            for k in ti.static(range(2, self.n_stages + 1)):
                if stage == k:
                    t0 = self.t_stage_start[i]
                    if t - self.t_separation[i][k - 2] < settle or (t >= t0 and t - t0 < settle):
                        settling = 1
        return settling

    @ti.func
    def window_update(self, i, t, env, out):
        """The analysis window at the outputs of time t; returns 1 when the step is accumulated."""
        win = self.win[i]
        if (
            win == 0
            and t >= self.cst("win.start_time")
            and out.q_dyn >= self.cst("win.start_q_dyn")
            and out.mach >= self.cst("win.start_mach")
            and env.h - self.mcst(i, "earth.h_pad") >= self.cst("win.start_height")
            and out.V >= self.cst("num.gate_airspeed")
            and self.held[i] == 0
        ):
            win = 1
        if win == 1 and (
            t > self.cst("win.end_time")
            or out.mach > self.cst("win.end_mach")
            or env.h > self.cst("win.end_altitude")
            or out.q_dyn < self.cst("win.end_q_dyn")
        ):
            win = 2
        self.win[i] = win
        acc = 0
        if win == 1 and out.V >= self.cst("num.gate_airspeed") and self.stage_settling(i, t) == 0:
            acc = 1
            if not (self.t_win_first[i] == self.t_win_first[i]):  # NaN: the first accumulated step
                self.t_win_first[i] = t
            self.t_win_last[i] = t
        return acc

    @ti.func
    def quantity(self, out, j: ti.template()):
        """The signed value of QUANTITY j in an Eval record."""
        src, comp = ti.static(self.q_spec[j])
        x = 0.0
        if ti.static(comp < 0):
            x = getattr(out, src)
        else:
            x = getattr(out, src)[comp]
        return x

    @ti.func
    def quantities(self, out):
        """The signed values of all QUANTITIES of an Eval record, as one f64 vector (Q,)."""
        return ti.Vector([self.quantity(out, j) for j in ti.static(range(len(self.q_spec)))], dt=ti.f64)

    @ti.func
    def envelope_update(self, i, t, env, out, vals):
        """The binned envelopes (system.Bins, twin of reference envelope_update): per axis, the
        signed max/min of every QUANTITY (vals, the quantities() vector) in the bin of t, h or
        Mach; outside counted. The loop over quantities is a runtime loop: one inlined body per
        axis instead of one per axis and quantity (compile time; the same operations)."""
        for a in ti.static(range(3)):
            lo, inv, nb, off = ti.static(self.bin_spec[a])
            x = t
            if ti.static(a == 1):
                x = env.h
            elif ti.static(a == 2):
                x = out.mach
            u = (x - self.cst(lo)) * self.cst(inv)
            if u >= 0.0 and u <= nb:  # the last bin is closed (system.Bins)
                b = off + ti.min(ti.cast(u, ti.i32), nb - 1)
                for j in range(self.n_q):
                    v = vals[j]
                    hi = self.env_max[i, b, j]
                    if not (hi == hi) or v > hi:  # NaN: the bin's first value
                        self.env_max[i, b, j] = v
                    lo_ = self.env_min[i, b, j]
                    if not (lo_ == lo_) or v < lo_:
                        self.env_min[i, b, j] = v
            else:
                self.env_out[i][a] += 1

    @ti.func
    def accumulate(self, i, t, env, out, dt):
        """The §6.2 peaks/RMS and binned envelopes of the declared QUANTITIES and the declared
        integrals (quantities in a runtime loop, as in envelope_update); the RMS sums weighted
        by the step in base steps, w = dt / Numerics.dt (twin of reference _accumulate). Returns 1
        when the step is accumulated (window_update)."""
        acc = self.window_update(i, t, env, out)
        if acc == 1:
            w = dt / self.cst("num.dt")
            vals = self.quantities(out)
            self.envelope_update(i, t, env, out, vals)
            if ti.abs(vals[ti.static(S.F_N_INDEX)]) > self.peak[i][ti.static(S.F_N_INDEX)]:  # its clock angle
                self.clock_f_n[i] = polymath.atan2(out.F_aero_B[1], out.F_aero_B[2])
            for j in range(self.n_q):
                x = ti.abs(vals[j])
                if x > self.peak[i][j]:
                    self.peak[i][j] = x
                    self.t_peak[i][j] = t
                    self.h_peak[i][j] = env.h
                    self.mach_peak[i][j] = out.mach
                self.sumsq[i][j] += x * x * w
            self.count[i] += 1
            self.w_acc[i] += w
            if ti.static(self.opt["staged"]):  # issue 14: the same per stage (the current one)
                self.stage_accumulate(i, t, env, out, vals, w)
        for j in ti.static(range(len(self.i_spec))):
            name, src = ti.static(self.i_spec[j])
            getattr(self, name)[i] += dt * getattr(out, src)
        return acc

    @ti.func
    def running_loads_update(self, i, t, env, out, acc, m_tank, dirs, r_cm_B):
        """Twin of reference running_loads_update (issue 28): the section loads of member i at t
        from the step's first evaluation ``out``, station by station from the nose (the pieces of
        reference.loads.running_loads in the same order), into the per-station accumulators;
        returns (V_base, M_base) vec2 [N, N m] at the base station (NaN where not computed)."""
        V0 = ti.math.vec2(ti.math.nan)
        M0 = ti.math.vec2(ti.math.nan)
        held = 0
        if ti.static(self.opt["hold_down"]):
            held = self.held[i]
        if ti.static(self.opt["rail"]):
            held = held + self.on_rail[i]
        if acc == 1 and held == 0:
            F_T, M_T, _T, _md = self.thrust_state(i, t, m_tank, dirs, r_cm_B, t + ti.static(S.EVENT_TOL_S))
            stage = 1
            if ti.static(self.opt["staged"]):
                stage = self.stage[i]
            x_T = 0.0
            for k in ti.static(range(len(self.lds_thr))):
                if ti.static(self.lds_thr[k] >= 0):
                    if stage == k + 1:
                        x_T = self.mck(i, self.k_thr[self.lds_thr[k]][0])
            q = self.q[i]
            g_I = gravity.gravity_accel(
                self.r_I[i], self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius")
            )
            g_B = quaternion.rotate_i2b(q, g_I)
            a_B = quaternion.rotate_i2b(q, out.dv)
            w_B = quaternion.rotate_i2b(q, self.w_I[i])
            dw_B = quaternion.rotate_i2b(q, out.dw)
            F1, F2 = vec3(0.0), vec3(0.0)
            p1, p2 = 0, 0
            for k in ti.static(range(len(self.lds_parts))):
                if stage == k + 1:
                    pa, pb = ti.static(self.lds_parts[k])
                    F1, F2 = loads.aero_split(
                        out.F_aero_B, out.M_aero_B, r_cm_B, self.tab["lds_aero_X"][pa], self.tab["lds_aero_X"][pb]
                    )
                    p1, p2 = pa, pb
            c_T = M_T - (vec3(x_T, 0.0, 0.0) - r_cm_B).cross(F_T)
            P = mat3([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            S_ = ti.static(self.n_seg)
            F_sec, M_sec = vec3(0.0), vec3(0.0)
            self.loads_accumulate(i, S_, F_sec, M_sec, t, env.h, out.mach)
            for jj in range(S_):
                j = S_ - 1 - jj
                lo, hi = self.tab["lds_x_b"][j], self.tab["lds_x_b"][j + 1]
                mid = self.tab["lds_mid"][j]
                F_seg, C_seg = vec3(0.0), vec3(0.0)
                # a piece of zero mass or load adds exactly 0 (numpy adds it): skipped here
                for b in ti.static(range(self.n_bodies)):  # each body's share, at the segment's middle
                    frac, mb = self.tab["lds_body_frac"][b, j], self.m_bodies[i, b]
                    if frac * mb != 0.0:
                        Jb = self.I_bodies[i, b] - (mb * self.tab["lds_body_L2"][b]) * P
                        J = frac * Jb + (mb * self.tab["lds_body_long"][b, j]) * P
                        f, c = loads.piece_loads(mb * frac, mid, J, r_cm_B, a_B, g_B, w_B, dw_B)
                        F_seg += f
                        C_seg += loads.transfer(f, c, mid - lo)
                for tk in ti.static(range(self.n_tanks)):  # the propellant, by the tank's model
                    kt = ti.static(self.k_tank[tk])
                    radius, length, density = self.mck(i, kt[0]), self.mck(i, kt[1]), self.mck(i, kt[2])
                    cx = self.tab["tank_center"][tk][0]
                    mass_, xp, j_long, k_rot, k_ax = loads.tank_piece(
                        m_tank[tk], cx, length, radius, density, ti.static(self.tank_model[tk]), lo, hi
                    )
                    if mass_ != 0.0:
                        if ti.static(self.tank_model[tk] == LIQUID):
                            k_ax = k_ax * self.mck(i, kt[3])
                        jt = mass_ * k_rot + j_long
                        J = mat3([[mass_ * k_ax, 0.0, 0.0], [0.0, jt, 0.0], [0.0, 0.0, jt]])
                        f, c = loads.piece_loads(mass_, xp, J, r_cm_B, a_B, g_B, w_B, dw_B)
                        F_seg += f
                        C_seg += loads.transfer(f, c, xp - lo)
                for pp in ti.static(range(2)):  # the stage's two aero parts (L4)
                    p = p1
                    Fp = F1
                    if ti.static(pp == 1):
                        p, Fp = p2, F2
                    fr = self.tab["lds_aero_frac"][p, j]
                    if fr != 0.0:
                        f = fr * Fp
                        F_seg += f
                        C_seg += loads.transfer(f, vec3(0.0), self.tab["lds_aero_x"][p, j] - lo)
                f_ax = vec3(out.F_aero_B[0] * self.tab["lds_axial_frac"][j], 0.0, 0.0)
                F_seg += f_ax
                C_seg += loads.transfer(f_ax, vec3(0.0), mid - lo)
                if (x_T >= lo or j == 0) and (x_T < hi or j == S_ - 1):  # the thrust point (L5)
                    F_seg += F_T
                    C_seg += loads.transfer(F_T, c_T, x_T - lo)
                M_new = loads.transfer(F_sec, M_sec, hi - lo) + C_seg
                F_sec = F_sec + F_seg
                M_sec = M_new
                if j > 0:  # the base is a free end: its load is 0 (the computed one, V0 and M0, the residual)
                    self.loads_accumulate(i, j, F_sec, M_sec, t, env.h, out.mach)
            self.loads_accumulate(i, 0, vec3(0.0), vec3(0.0), t, env.h, out.mach)
            V0 = ti.math.vec2(F_sec[1], F_sec[2])
            M0 = ti.math.vec2(M_sec[1], M_sec[2])
        return V0, M0

    @ti.func
    def loads_accumulate(self, i, j, F, M, t, h, mach):
        """Twin of reference loads_accumulate for member i at station j: the peaks of |M| and |V|
        with their time, altitude and Mach, the signed min/max of N, V_y, V_z, M_y, M_z."""
        x = ti.math.vec2(ti.sqrt(M[1] * M[1] + M[2] * M[2]), ti.sqrt(F[1] * F[1] + F[2] * F[2]))
        for c in ti.static(range(2)):
            if x[c] > self.lds_peak[i, j, c]:
                self.lds_peak[i, j, c] = x[c]
                self.lds_t[i, j, c] = t
                self.lds_h[i, j, c] = h
                self.lds_mach[i, j, c] = mach
        v = ti.Vector([F[0], F[1], F[2], M[1], M[2]], dt=ti.f64)
        for c in ti.static(range(5)):
            hi = self.lds_max[i, j, c]
            if not (hi == hi) or v[c] > hi:
                self.lds_max[i, j, c] = v[c]
            lo = self.lds_min[i, j, c]
            if not (lo == lo) or v[c] < lo:
                self.lds_min[i, j, c] = v[c]

    @ti.func
    def stage_accumulate(self, i, t, env, out, vals, w):
        """The per-stage peaks/RMS (twin of reference stage_accumulate): row ``stage - 1``."""
        s = self.stage[i] - 1
        for j in range(self.n_q):
            x = ti.abs(vals[j])
            if x > self.peak_stage[i, s, j]:
                self.peak_stage[i, s, j] = x
                self.t_peak_stage[i, s, j] = t
                self.h_peak_stage[i, s, j] = env.h
                self.mach_peak_stage[i, s, j] = out.mach
            self.sumsq_stage[i, s, j] += x * x * w
        self.count_stage[i][s] += 1
        self.w_acc_stage[i][s] += w

    @ti.func
    def step(self, i, k, tick, mult, k0_sample, decimation, n_total):
        """One time step of member i (design.md "One time step"), twin of reference step and
        integrate_step. ONE inlined copy of the environment and the evaluation serves every
        derivative evaluation of the step, in a runtime loop: the first (at t_k: turbulence, TVC
        command, history, accumulators, flags), then the RK4 stages of each segment attempt
        (a segment from s0 to the next known time or the step's end; when a state event is due at
        its end, its length bisected down to EVENT_TOL_S), each later segment with its own first
        stage at s0. The step starts at tick ``tick`` (t = tick Numerics.dt; issue 27 item 4) and
        lasts ``mult`` base steps; k is its index (the history sample counter). The step at
        tick n_total (t = duration) only evaluates and records."""
        dt0 = self.cst("num.dt")
        t = tick * dt0
        dt = mult * dt0
        t_stop = t + dt
        tol = ti.static(S.EVENT_TOL_S)
        full = ti.static(self.opt["scheme"] == "rk4")
        nt = ti.static(max(self.n_tanks, 1))
        dirs = ti.Matrix.zero(ti.f64, max(self.n_thrusters, 1), 3)  # thrust directions, held
        cs0, _ch, _cf = self.rotations(t)
        # the segment: its start s0 (the state fields hold the state there), cos/sin of the Earth
        # rotation there, its attempt's length tau and stage derivatives k1..k3, the last one k
        s0 = t
        cs_s0 = cs0
        cs_half, cs_end = cs0, cs0
        tau = dt
        H = dt
        k1r, k1v, k1w, k1q = vec3(0.0), vec3(0.0), vec3(0.0), ti.math.vec4(0.0)
        k1m = ti.Vector([0.0 for _ in range(nt)], dt=ti.f64)
        k2r, k2v, k2w, k2q, k2m = k1r, k1v, k1w, k1q, k1m
        k3r, k3v, k3w, k3q, k3m = k1r, k1v, k1w, k1q, k1m
        kr, kv, kw, kq, km = k1r, k1v, k1w, k1q, k1m
        # bisection: 0 searching (the attempt runs to H), 1 bisecting [lo, hi]; the state at hi
        bisect, lo, hi = 0, 0.0, 0.0
        xr, xv, xw, xq, xm = k1r, k1v, k1w, k1q, k1m
        xs, xsd, xcs = 0.0, 0.0, cs0
        thrust1, qdyn1 = 0.0, 0.0
        stage_i = 0  # the stage of the attempt that the next evaluation computes (0: k1 at s0)
        first = 1
        attempts = 0
        done = 0
        while done == 0:
            # the stage's time, state and Earth rotation
            h = 0.0
            cs = cs_s0
            if stage_i == 1 or stage_i == 2:
                h, cs = tau / 2, cs_half
            elif stage_i == 3:
                h, cs = tau, cs_end
            r0, v0, w0, q0, m0 = self.r_I[i], self.v_I[i], self.w_I[i], self.q[i], self.m_tank[i]
            rs, vs, ws, ms = r0 + h * kr, v0 + h * kv, w0 + h * kw, m0 + h * km
            qs = q0
            if ti.static(full):
                qs = q0 + h * kq
            q_rot = qs  # the attitude the rotations use: q itself at s0, q/|q| at the stages
            if ti.static(full):
                if stage_i > 0:
                    q_rot = quaternion.quat_normalize(qs)
            env = self.environment(i, s0 + h, rs, vs, q_rot, cs)
            mp_m, mp_r, mp_I = self.mass_properties(i, ti.max(ms, 0.0))
            saturated = 0
            act_hit = 0
            if first == 1:
                # 1. turbulence (once per step, held over the stages)
                if ti.static(self.opt["turbulence"] != "off"):
                    eta = rng.turbulence_normals(self.seed[i], tick)
                    turb, gust, _ = turbulence.dryden_step(
                        self.turb[i], eta, env.h, ti.abs(env.v_air_B[0]), self.par[i][P["k_sigma"]], dt,
                        self.opt["turbulence"],
                    )  # fmt: skip
                    self.turb[i] = turb
                    self.gust_B[i] = gust
                # 2. guidance and control, sampled every control_every steps (held between samples)
                if tick % ti.cast(self.cst("num.control_every"), ti.i32) == 0:
                    gimbal, saturated = self.guidance_command(
                        i, t, r0, v0, w0, q0, self.gimbal[i], env, mp_m, mp_r
                    )  # fmt: skip
                    self.gimbal_cmd[i] = gimbal
                act_hit = self.actuator_update(i, dt)  # issue 28: the gimbal held over the step
                dirs = self.thrust_directions(i, self.gimbal[i])
            o = self.evaluate(i, s0 + h, rs, vs, ws, qs, m0, self.gust_B[i], dirs, mp_m, mp_r, mp_I, env, s0 + tol)
            kr, kv, kw, kq = vs, o.dv, o.dw, o.dq
            for j in ti.static(range(self.n_tanks)):
                km[j] = o.mdot[j]
            if ti.static(self.opt["rail"]):  # issue 26: on the launch rail, along it only
                kv, kw = self.rail_derivatives(i, o, rs, vs, env, kv, kw)
            if first == 1:
                first = 0
                thrust1, qdyn1 = o.thrust, o.q_dyn
                # 6. history (state fields still at t_k), accumulators, running loads (issue 28), flags
                self.record(i, k, k0_sample, decimation, t, env, o)
                acc = self.accumulate(i, t, env, o, dt)
                if ti.static(self.opt["loads"]):
                    V0, M0 = self.running_loads_update(i, t, env, o, acc, m0, dirs, mp_r)
                    self.record_base(i, k, k0_sample, decimation, V0, M0)
                self.flight_accumulate(i, t, env, o)
                fl = ti.Vector([env.atm_flag, env.wind_flag, o.aero_flag, saturated, act_hit], dt=ti.i32)
                self.flags[i] += fl
                for j in ti.static(range(len(S.FLAG_COUNTERS))):  # where each flag first acts
                    if fl[j] != 0 and not (self.t_flag[i][j] == self.t_flag[i][j]):
                        self.t_flag[i][j] = t
                        self.h_flag[i][j] = env.h
                        self.mach_flag[i][j] = o.mach
                if tick >= n_total:
                    done = 1
                else:
                    self.member_steps[i] += 1
                    self.step_start(i, t, o)
                    H = self.segment_length(self.next_breakpoint(i, s0), s0, t_stop)
                    tau = H
            if done == 0:
                if stage_i == 0:
                    k1r, k1v, k1w, k1q, k1m = kr, kv, kw, kq, km
                    cs_half, cs_end = self.segment_rotations(tau, dt0, cs_s0)
                    stage_i = 1
                elif stage_i == 1:
                    k2r, k2v, k2w, k2q, k2m = kr, kv, kw, kq, km
                    stage_i = 2
                elif stage_i == 2:
                    k3r, k3v, k3w, k3q, k3m = kr, kv, kw, kq, km
                    stage_i = 3
                else:  # the attempt's end: the RK4 combination, constraints, events
                    attempts += 1
                    yr, yv, yw, yq, ym, ys, ysd = self.combine(
                        i, s0, tau, cs_end, k1r, k1v, k1w, k1q, k1m, k2r, k2v, k2w, k2q, k2m, k3r, k3v, k3w, k3q, k3m,
                        kr, kv, kw, kq, km,
                    )  # fmt: skip
                    finite = 1
                    for j in ti.static(range(3)):
                        if not (
                            ti.abs(yr[j]) < ti.math.inf and ti.abs(yv[j]) < ti.math.inf and ti.abs(yw[j]) < ti.math.inf
                        ):
                            finite = 0
                    for j in ti.static(range(4)):
                        if not (ti.abs(yq[j]) < ti.math.inf):
                            finite = 0
                    for j in ti.static(range(self.n_tanks)):
                        if not (ti.abs(ym[j]) < ti.math.inf):
                            finite = 0
                    if finite == 0 or attempts > ti.static(S.MAX_SEGMENTS):
                        self.status[i] = DIVERGED
                        self.t_end[i] = s0 + tau  # the end of the segment that diverged
                        done = 1
                    else:
                        due = self.events_due(i, s0 + tau, yr, yv, yq, ym, ys, cs_end, dirs, s0)
                        commit = 0
                        s_new = s0
                        if bisect == 0:
                            if due == 1:  # an event in the segment: bisect it
                                bisect, lo, hi = 1, 0.0, tau
                                xr, xv, xw, xq, xm, xs, xsd, xcs = yr, yv, yw, yq, ym, ys, ysd, cs_end
                            else:  # the segment ends at its known time
                                commit, s_new = 1, s0 + tau
                                xr, xv, xw, xq, xm, xs, xsd, xcs = yr, yv, yw, yq, ym, ys, ysd, cs_end
                        else:
                            if due == 1:
                                hi = tau
                                xr, xv, xw, xq, xm, xs, xsd, xcs = yr, yv, yw, yq, ym, ys, ysd, cs_end
                            else:
                                lo = tau
                        if bisect == 1 and hi - lo <= tol:
                            commit, s_new, bisect = 1, s0 + hi, 0
                        if commit == 1:
                            s0 = s_new
                            cs_s0 = xcs
                            self.segment_end(i, s0, xr, xv, xw, xq, xm, xs, xsd, cs_s0, thrust1, qdyn1, dirs, t_stop)
                            if self.status[i] != RUNNING or s0 >= t_stop - tol:
                                done = 1
                            else:
                                H = self.segment_length(self.next_breakpoint(i, s0), s0, t_stop)
                                tau = H
                                stage_i = 0
                        else:
                            tau = 0.5 * (lo + hi)
                            cs_half, cs_end = self.segment_rotations(tau, dt0, cs_s0)
                            kr, kv, kw, kq, km = k1r, k1v, k1w, k1q, k1m
                            stage_i = 1

    @ti.func
    def step_start(self, i, t, o):
        """Twin of the start of reference integrate_step's caller (step): the release at t_k of a
        held member whose thrust already exceeds its weight, and the burning flag."""
        if ti.static(self.opt["hold_down"]):
            if self.held[i] == 1:
                g = gravity.gravity_accel(
                    self.r_I[i], self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius")
                )
                if pad.released(o.thrust, o.mass, g) == 1:
                    self.t_liftoff[i] = t
                    self.held[i] = 0
        if o.thrust > 0.0:
            self.burning[i] = 1

    @ti.func
    def segment_length(self, nxt, s0, t_stop):
        """Twin of reference segment_length: to the next breakpoint or the step's end [s]."""
        end = t_stop
        if nxt <= t_stop + ti.static(S.EVENT_TOL_S):
            end = nxt
        return end - s0

    @ti.func
    def segment_rotations(self, tau, dt, cs0):
        """Twin of reference segment_rotations: [cos, sin] at s0 + tau/2 and s0 + tau from cs0 at s0."""
        a = self.cst("earth.omega_e") * tau
        ch, sh = polymath.cos(a / 2), polymath.sin(a / 2)
        cf, sf = polymath.cos(a), polymath.sin(a)
        if tau == dt:
            ch, sh = self.cst("earth.cos_half"), self.cst("earth.sin_half")
            cf, sf = self.cst("earth.cos_step"), self.cst("earth.sin_step")
        return frames.rotation_advance(cs0[0], cs0[1], ch, sh), frames.rotation_advance(cs0[0], cs0[1], cf, sf)

    @ti.func
    def combine(self, i, s0, tau, cs_end, k1r, k1v, k1w, k1q, k1m, k2r, k2v, k2w, k2q, k2m, k3r, k3v, k3w, k3q, k3m,
                k4r, k4v, k4w, k4q, k4m):  # fmt: skip
        """Twin of the end of reference propagate for member i: the RK4 combination (4.9) over tau
        [s] from the state fields (at s0), the attitude, then the pad and rail constraints.
        Returns (r, v, w, q, m, s_rail, sd_rail) at s0 + tau."""
        r0, v0, w0, q0, m0 = self.r_I[i], self.v_I[i], self.w_I[i], self.q[i], self.m_tank[i]
        r = integrator.rk4_combine(r0, k1r, k2r, k3r, k4r, tau)
        v = integrator.rk4_combine(v0, k1v, k2v, k3v, k4v, tau)
        w = integrator.rk4_combine(w0, k1w, k2w, k3w, k4w, tau)
        m = integrator.rk4_combine(m0, k1m, k2m, k3m, k4m, tau)
        q = q0
        if ti.static(self.opt["scheme"] == "rk4"):
            q = quaternion.quat_normalize(integrator.rk4_combine(q0, k1q, k2q, k3q, k4q, tau))
        elif ti.static(self.opt["scheme"] == "improved"):
            q = attitude.attitude_improved(q0, w0, k1w, tau)
        else:
            q = attitude.attitude_previous(q0, w0, tau)
        s1, sd1 = 0.0, 0.0
        if ti.static(self.opt["hold_down"] or self.opt["rail"]):
            omega = self.cst("earth.omega_e")
            r_f, v_f, w_f, q_f = pad.earth_fixed_step(r0, v0, w0, q0, omega, tau)
            if ti.static(self.opt["hold_down"]):  # the pad: held members follow the Earth
                if self.held[i] == 1:
                    r, v, w, q = r_f, v_f, w_f, q_f
            if ti.static(self.opt["rail"]):  # issue 26: the members on the launch rail stay on it
                if self.on_rail[i] == 1 and self.held[i] == 0:
                    R_IE = frames.r_theta_cs(cs_end[0], cs_end[1])
                    r_p, v_p, s1_, sd1_ = rail.rail_project(r, v, self.pad_E[i], self.rail_E[i], R_IE, omega)
                    r, v, w, q, s1, sd1 = r_p, v_p, w_f, q_f, s1_, sd1_
        return r, v, w, q, m, s1, sd1

    @ti.func
    def total_mass(self, i, m_tank):
        """Twin of reference _total_mass: the bodies attached and the tank masses m_tank [kg]."""
        m = 0.0
        for b in ti.static(range(self.n_bodies)):
            mb = self.m_bodies[i, b]
            if ti.static(self.opt["staged"]):
                if self.attached[i][b] == 0:
                    mb = 0.0
            m += mb
        for j in ti.static(range(self.n_tanks)):
            m += m_tank[j]
        return m

    @ti.func
    def events_due(self, i, s, r, v, q, m, s_rail, cs, dirs, s0):
        """Twin of reference events_due for member i: 1 when a state event happened between the
        segment's start (the state fields) and the trial state (r, v, q, m, rail travel s_rail)
        at s [s] (cs: the Earth rotation there), the guidance's cut-off included."""
        due = 0
        for j in ti.static(range(self.n_tanks)):
            if self.m_tank[i][j] > 0.0 and m[j] <= 0.0:
                due = 1
        if ti.static(self.opt["hold_down"]):
            if self.held[i] == 1:
                _F, _M, T, _md = self.thrust_state(i, s, self.m_tank[i], dirs, vec3(0.0), s0 + ti.static(S.EVENT_TOL_S))
                g = gravity.gravity_accel(r, self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius"))
                if pad.released(T, self.total_mass(i, ti.max(m, 0.0)), g) == 1:
                    due = 1
        if ti.static(self.opt["rail"]):
            if self.on_rail[i] == 1 and self.held[i] == 0 and s_rail >= self.mcst(i, "earth.rail_length"):
                due = 1
        h_abs = self.end_altitude(s, r, cs)
        h = h_abs - self.mcst(i, "earth.h_pad")
        if not (self.t_tower[i] == self.t_tower[i]) and h >= ti.max(self.cst("earth.tower_height"), LIFTOFF_MARGIN_M):
            due = 1
        if h < 0.0 and (self.lifted[i] == 1 or h < -LIFTOFF_MARGIN_M):
            due = 1
        if ti.static(self.opt["staged"] and self.opt["closed_loop"] > 0):  # the located cut-off (issue 27)
            if self.cutoff_armed(i) == 1:
                mu, e_T = self.cst("earth.mu"), self.target_energy()
                if guidance.cutoff_due(self.r_I[i], self.v_I[i], mu, e_T) == 0:
                    if guidance.cutoff_due(r, v, mu, e_T) == 1:
                        due = 1
        if ti.static(self.opt["staged"] and (len(self.located_sep) > 0 or len(self.located_jet) > 0)):
            q_dyn = 0.0
            if ti.static(self.has_qdyn):
                q_dyn = self.q_dyn_at(i, s, r, v, q, cs)
            for c in ti.static(range(len(self.located_sep))):
                k, kind = ti.static(self.located_sep[c])
                if self.stage[i] == k:
                    armed = 0
                    if self.t_burnout[i][k - 1] == self.t_burnout[i][k - 1]:  # not NaN: burnt out
                        armed = 1
                    if staging.event_due(kind, self.mck(i, ti.static(self.k_sep[k - 1])), s, h_abs, q_dyn,
                                         self.q_dyn_max[i], armed) == 1:  # fmt: skip
                        due = 1
            for c in ti.static(range(len(self.located_jet))):
                j = ti.static(self.located_jet[c])
                b = ti.static(self.jet_body[j])
                if self.attached[i][b] == 1:
                    if staging.event_due(ti.static(self.jet_kind[j]), self.mck(i, ti.static(self.k_jet[j])), s, h_abs,
                                         q_dyn, self.q_dyn_max[i], 1) == 1:  # fmt: skip
                        due = 1
        return due

    @ti.func
    def target_energy(self):
        """Twin of reference target_energy: -mu / (r_p + r_a) [J/kg]."""
        return -self.cst("earth.mu") / (self.cst("gnc.target_rp") + self.cst("gnc.target_ra"))

    @ti.func
    def cutoff_armed(self, i):
        """Twin of reference cutoff_armed for member i: 1 where the guided last stage burns and
        is not cut off yet."""
        armed = 0
        st = self.stage[i]
        if st == ti.static(self.n_stages) and st >= ti.static(self.opt["closed_loop"]):
            if self.burning[i] == 1 and self.cutoff[i] == 0 and self.held[i] == 0:
                armed = 1
        return armed

    @ti.func
    def q_dyn_at(self, i, s, r, v, q, cs):
        """Twin of reference q_dyn_at: the dynamic pressure [Pa] of member i's state at s."""
        env = self.environment(i, s, r, v, q, cs)
        _mach, q_dyn = aero.mach_qdyn((env.v_air_B - self.gust_B[i]).norm(), env.rho, env.a)
        return q_dyn

    @ti.func
    def next_breakpoint(self, i, s0):
        """Twin of reference next_breakpoint for member i: the first known time after s0 [s] (by
        more than EVENT_TOL_S) where the derivatives jump, +inf where none is."""
        tol = ti.static(S.EVENT_TOL_S)
        nxt = ti.math.inf
        if ti.static(self.opt["thrust"]):
            for j in ti.static(range(self.n_thrusters)):
                tank = ti.static(self.thr_tank[j])
                live = 0
                if self.m_tank[i][tank] > 0.0:
                    live = 1
                t0 = 0.0
                if ti.static(self.opt["staged"]):
                    t0 = self.t_stage_start[i]
                    if self.stage[i] != ti.static(self.thr_stage[j]):
                        live = 0
                if live == 1:
                    node = t0 + table.next_point(self.tab["thr_t"], self.tab["thr_n"][j], s0 - t0 + tol, j)
                    if node < nxt:
                        nxt = node
        if ti.static(self.opt["staged"]):
            ign = self.t_stage_start[i]
            if ign > s0 + tol and ign < nxt:
                nxt = ign
            for k in ti.static(range(1, self.n_stages)):
                if ti.static(self.sep_kind[k - 1] == TIME_EVENT):
                    v = self.mck(i, ti.static(self.k_sep[k - 1]))
                    if self.stage[i] == k and v > s0 + tol and v < nxt:
                        nxt = v
            for j in ti.static(range(len(self.jet_body))):
                if ti.static(self.jet_kind[j] == TIME_EVENT):
                    v = self.mck(i, ti.static(self.k_jet[j]))
                    if self.attached[i][ti.static(self.jet_body[j])] == 1 and v > s0 + tol and v < nxt:
                        nxt = v
        return nxt

    @ti.func
    def segment_end(self, i, s, r, v, w, q, m, s_rail, sd_rail, cs, thrust1, qdyn1, dirs, t_stop):
        """Twin of reference segment_end for member i at the end s [s] of a segment: the state
        written (a tank at or below 0 set to 0), the cut-off, release, rail exit, t_end, lift-off,
        tower, ground contact, then staging_events or the burnout."""
        mm = m
        for j in ti.static(range(self.n_tanks)):
            if mm[j] <= 0.0:
                mm[j] = 0.0
        self.r_I[i], self.v_I[i], self.w_I[i], self.q[i], self.m_tank[i] = r, v, w, q, mm
        if ti.static(self.opt["staged"] and self.opt["closed_loop"] > 0):  # the located cut-off
            if self.cutoff_armed(i) == 1 and guidance.cutoff_due(r, v, self.cst("earth.mu"), self.target_energy()) == 1:
                self.cutoff[i] = 1
        T = 0.0
        if ti.static(self.opt["thrust"]):
            _F, _M, T_, _md = self.thrust_state(i, s, mm, dirs, vec3(0.0), s - ti.static(S.EVENT_TOL_S))
            T = T_
        if ti.static(self.opt["hold_down"]):
            if self.held[i] == 1:
                g = gravity.gravity_accel(r, self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius"))
                if pad.released(T, self.total_mass(i, mm), g) == 1:
                    self.t_liftoff[i] = s
                    self.held[i] = 0
        if ti.static(self.opt["rail"]):
            if self.on_rail[i] == 1:
                self.s_rail[i] = s_rail
                self.sd_rail[i] = sd_rail
                if s_rail >= self.mcst(i, "earth.rail_length"):
                    self.t_rail_exit[i] = s
                    self.v_rail_exit[i] = sd_rail
                    self.on_rail[i] = 0
        if T > 0.0:
            self.burning[i] = 1
        self.t_end[i] = s
        h_pad = self.mcst(i, "earth.h_pad")
        h = self.end_altitude(s, r, cs) - h_pad
        if h > LIFTOFF_MARGIN_M:
            self.lifted[i] = 1
        if not (self.t_tower[i] == self.t_tower[i]) and h >= ti.max(self.cst("earth.tower_height"), LIFTOFF_MARGIN_M):
            self.t_tower[i] = s
            r_E = frames.r_theta_cs(cs[0], cs[1]) @ r
            self.tower_drift[i] = pad.horizontal_drift(r_E, self.pad_E[i], self.up_E[i])
        if h < 0.0 and (self.lifted[i] == 1 or h < -LIFTOFF_MARGIN_M):
            self.status[i] = IMPACT
            self.t_ground[i] = s
            self.r_ground[i] = r
        elif ti.static(self.opt["staged"]):  # issue 14: burnouts, separations, ignitions, jettisons
            q_now = qdyn1
            if ti.static(self.has_qdyn):
                q_now = self.q_dyn_at(i, s, r, v, q, cs)
            self.staging_events(i, s, h + h_pad, thrust1, qdyn1, q_now, dirs, t_stop)
        elif ti.static(self.opt["stop_at_burnout"] and self.opt["thrust"]):
            if self.burning[i] == 1:  # the thrust just after s (a curve's end is a node)
                t_after = s + ti.static(S.EVENT_TOL_S)
                _F, _M, T_after, _md = self.thrust_state(i, t_after, mm, dirs, vec3(0.0), t_after)
                if T_after <= 0.0:
                    self.status[i] = BURNOUT

    @ti.func
    def flight_accumulate(self, i, t, env, out):
        """Twin of reference flight_accumulate: apogee (altitude, time, ECI position at t),
        max Mach and max axial load factor (and its time) of member i, every running step."""
        if not (env.h <= self.h_apogee[i]):  # NaN (nothing yet) compares False
            self.h_apogee[i] = env.h
            self.t_apogee[i] = t
            self.r_apogee[i] = self.r_I[i]
        if not (out.mach <= self.max_mach[i]):
            self.max_mach[i] = out.mach
        if not (out.n_B[0] <= self.max_n_x[i]):
            self.max_n_x[i] = out.n_B[0]
            self.t_max_n_x[i] = t

    @ti.func
    def rail_derivatives(self, i, o, r_I, v_I, env, kv, kw):
        """Twin of reference rail_derivatives for member i at one RK4 stage: (dv, dw), the
        rail-constrained acceleration and 0 while on the rail, else the stage's kv, kw."""
        dv, dw = kv, kw
        if self.on_rail[i] == 1:
            u_I = env.R_EI @ self.rail_E[i]
            dv = rail.rail_acceleration(o.dv, r_I, v_I, u_I, self.cst("earth.omega_e"))
            dw = vec3(0.0)
        return dv, dw

    @ti.func
    def staging_events(self, i, t_next, h_next, thrust1, qdyn1, q_now, dirs, t_stop):
        """Twin of reference.simulation.staging_events for member i (a finite step without
        ground contact; state at t_next, masses updated): phase, max q_dyn, the current
        stage's burnout, its separation, the next ignition, the jettisons; BURNOUT at the last
        stage's burnout (stop_at_burnout)."""
        phase = 0
        if thrust1 > 0.0:
            phase = 1
        self.phase[i] = phase
        self.q_dyn_max[i] = ti.max(self.q_dyn_max[i], qdyn1)
        cur = self.stage[i]
        T_next = 0.0
        if ti.static(self.opt["thrust"]):
            t_after = t_next + ti.static(S.EVENT_TOL_S)  # the thrust just after the event
            _F, _M, T_next, _md = self.thrust_state(i, t_after, self.m_tank[i], dirs, vec3(0.0), t_after)
        out = staging.burnt_out(self.burning[i], T_next)
        for k in ti.static(range(1, self.n_stages + 1)):
            if out == 1 and cur == k and not (self.t_burnout[i][k - 1] == self.t_burnout[i][k - 1]):
                self.t_burnout[i][k - 1] = t_next
        for k in ti.static(range(1, self.n_stages)):  # the separation of stage k
            if cur == k:
                armed = 0
                if self.t_burnout[i][k - 1] == self.t_burnout[i][k - 1]:  # not NaN: burnt out
                    armed = 1
                due = staging.event_due(
                    ti.static(self.sep_kind[k - 1]), self.mck(i, ti.static(self.k_sep[k - 1])), t_next, h_next,
                    q_now, self.q_dyn_max[i], armed,
                )  # fmt: skip
                if due == 1:
                    self.t_separation[i][k - 1] = t_next
                    self.stage[i] = k + 1
                    self.burning[i] = 0
                    self.t_stage_start[i] = t_next + self.mck(i, ti.static(self.k_delay[k - 1]))
                    if ti.static(k in self.track_stage):  # the stage flies on as a point mass
                        self.debris_release(i, ti.static(self.track_stage.index(k)), k, h_next)
                        if t_stop > t_next:  # released inside the step: on to its end
                            self.debris_advance(i, ti.static(self.track_stage.index(k)), t_next, t_stop - t_next)
                    for j in ti.static(range(self.n_tanks)):
                        if ti.static(self.tank_stage[j] == k):
                            self.m_tank[i][j] = 0.0
                    for b in ti.static(range(self.n_bodies)):
                        if ti.static(self.body_stage[b] == k):
                            self.attached[i][b] = 0
        _tau, lit = staging.burn_clock(t_next, self.t_stage_start[i])
        for k in ti.static(range(2, self.n_stages + 1)):  # the ignition, once the clock has started
            if self.stage[i] == k and lit == 1 and not (self.t_ignition[i][k - 1] == self.t_ignition[i][k - 1]):
                self.t_ignition[i][k - 1] = self.t_stage_start[i]
        for j in ti.static(range(len(self.jet_body))):  # jettisons (a fairing)
            b = ti.static(self.jet_body[j])
            if self.attached[i][b] == 1:
                due = staging.event_due(
                    ti.static(self.jet_kind[j]), self.mck(i, ti.static(self.k_jet[j])), t_next, h_next, q_now,
                    self.q_dyn_max[i], 1,
                )  # fmt: skip
                if due == 1:
                    self.attached[i][b] = 0
                    self.t_jettison[i][j] = t_next
        if ti.static(self.opt["stop_at_burnout"] and self.opt["thrust"]):
            if out == 1 and cur == self.n_stages:
                self.status[i] = BURNOUT

    @ti.func
    def debris_release(self, i, d: ti.template(), k: ti.template(), h_next):
        """Twin of reference debris_release: tracked stage k (index d) leaves member i at t_next."""
        m = 0.0
        for b in ti.static(range(self.n_bodies)):
            if ti.static(self.body_stage[b] == k):
                m = m + self.m_bodies[i, b] * ti.cast(self.attached[i][b], ti.f64)
        for j in ti.static(range(self.n_tanks)):
            if ti.static(self.tank_stage[j] == k):
                m = m + self.m_tank[i][j]
        for c in ti.static(range(3)):
            self.deb_r[i, d, c] = self.r_I[i][c]
            self.deb_v[i, d, c] = self.v_I[i][c]
        self.deb_m[i][d] = m
        self.deb_h[i][d] = h_next - self.mcst(i, "earth.h_pad")
        self.deb_flying[i][d] = 1

    @ti.func
    def debris_accel(self, r_I, v_I, m, cda):
        """Twin of reference debris_accel (the density at the altitude of r_I itself)."""
        h, _R = frames.altitude_ned(r_I, self.opt["altitude_model"], self.cst("earth.radius"))
        rho, _a, _flag = atmosphere.lookup(
            self.tab["atm_rho"], self.tab["atm_a"], h, self.cst("atm.dh"), ti.static(self.opt["atm_interp"]),
            self.cst("atm.n_fine"), self.cst("atm.dh_coarse"), self.cst("atm.hold_top"),
        )  # fmt: skip
        return debris.acceleration(
            r_I, v_I, rho, m, cda, self.cst("earth.mu"), self.cst("earth.j2"), self.cst("earth.radius"),
            self.cst("earth.omega_e"),
        )  # fmt: skip

    @ti.func
    def debris_step(self, i, tick, mult):
        """Twin of reference debris_step for member i: the flying tracked stages over the step
        from tick ``tick`` of ``mult`` base steps."""
        dt0 = self.cst("num.dt")
        for d in ti.static(range(len(self.track_stage))):
            if self.deb_flying[i][d] == 1:
                self.debris_advance(i, d, tick * dt0, mult * dt0)

    @ti.func
    def debris_advance(self, i, d_sel, t0, h):
        """Twin of reference debris_advance: tracked stage d_sel (its index in track_stage) of
        member i by one RK4 step of h [s] from t0 [s]; the impact interpolated linearly in the
        height over the step. (The stages are unrolled: each tracked stage's fields and C_D A
        constant are compile-time.)"""
        h_pad = self.mcst(i, "earth.h_pad")
        for d in ti.static(range(len(self.track_stage))):
            if d == d_sel:
                m, cda = self.deb_m[i][d], self.mck(i, ti.static(self.k_cda[d]))
                r0 = vec3(self.deb_r[i, d, 0], self.deb_r[i, d, 1], self.deb_r[i, d, 2])
                v0 = vec3(self.deb_v[i, d, 0], self.deb_v[i, d, 1], self.deb_v[i, d, 2])
                a1 = self.debris_accel(r0, v0, m, cda)
                r2, v2 = r0 + h / 2 * v0, v0 + h / 2 * a1
                a2 = self.debris_accel(r2, v2, m, cda)
                r3, v3 = r0 + h / 2 * v2, v0 + h / 2 * a2
                a3 = self.debris_accel(r3, v3, m, cda)
                r4, v4 = r0 + h * v3, v0 + h * a3
                a4 = self.debris_accel(r4, v4, m, cda)
                r1 = integrator.rk4_combine(r0, v0, v2, v3, v4, h)
                v1 = integrator.rk4_combine(v0, a1, a2, a3, a4, h)
                h1, _R = frames.altitude_ned(r1, self.opt["altitude_model"], self.cst("earth.radius"))
                h1 = h1 - h_pad
                if h1 < 0.0:
                    f = debris.impact_fraction(self.deb_h[i][d], h1)
                    self.t_impact[i][d] = t0 + f * h
                    r_hit = r0 + f * (r1 - r0)
                    for c in ti.static(range(3)):
                        self.r_impact[i, d, c] = r_hit[c]
                    self.deb_flying[i][d] = 0
                for c in ti.static(range(3)):
                    self.deb_r[i, d, c] = r1[c]
                    self.deb_v[i, d, c] = v1[c]
                self.deb_h[i][d] = h1

    @ti.func
    def member_step(self, i, k, tick, mult, k0_sample, decimation, n_total):
        """Member i's step k from tick ``tick`` over ``mult`` base steps: its separated stages fly
        on (issue 14), then its own step when it is running; the step at tick n_total (t =
        duration) only evaluates and records the outputs."""
        if ti.static(len(self.track_stage) > 0):  # issue 14: the separated stages fly on
            if tick < n_total:
                self.debris_step(i, tick, mult)
        if self.status[i] == RUNNING:
            self.step(i, k, tick, mult, k0_sample, decimation, n_total)

    @ti.kernel
    def advance(
        self, k0: ti.i32, n_steps: ti.i32, k0_sample: ti.i32, decimation: ti.i32, n_active: ti.i32, n_total: ti.i32
    ):
        """Advance every running member over steps k0 .. k0 + n_steps - 1 of the uniform grid
        (step k from tick k over one base step; parallel over members).

        Only the first n_active slots hold members (the rest is capacity padding); looping over
        them alone keeps the threads' shares of real work equal."""
        for i in range(n_active):
            for j in range(n_steps):
                self.member_step(i, k0 + j, k0 + j, 1, k0_sample, decimation, n_total)

    @ti.kernel
    def scheduled_step(self, k: ti.i32, k0_sample: ti.i32, decimation: ti.i32, n_active: ti.i32, n_total: ti.i32):
        """Issue 27 item 4: step k of the per-phase grid in one launch, twin of reference run's
        loop with schedule_tick. ``sched`` carries the grid between launches: [0:4] the
        reduction over the members running at the step's start tick sched[4] (min phase ticks,
        earliest ignition to come [s], running count, members with a tracked stage flying), then
        the step's end tick sched[6] (system.next_tick of system.ignition_tick), every member's
        step, and sched[4] = sched[6]; sched[5] = 1 once the run is over (nothing running or
        flying, or the step at tick n_total done), after which a launch does nothing. The host
        sets sched to 0 before the first step and reads it every window."""
        self.sched[0] = 2.0**62
        self.sched[1] = ti.math.inf
        self.sched[2] = 0.0
        self.sched[3] = 0.0
        for i in range(n_active):
            if self.sched[5] == 0.0:
                self.schedule_member(i, ti.cast(self.sched[4], ti.i32))
        self.next_scheduled_tick(n_total)
        for i in range(n_active):
            if self.sched[5] == 0.0:
                tick = ti.cast(self.sched[4], ti.i32)
                self.member_step(i, k, tick, ti.cast(self.sched[6], ti.i32) - tick, k0_sample, decimation, n_total)
        if self.sched[5] == 0.0:
            self.sched[4] = self.sched[6]
            if self.sched[6] > n_total:
                self.sched[5] = 1.0

    @ti.func
    def member_phase(self, i, t):
        """Twin of reference member_phase for member i at t [s]: (stage, coast (1: not
        thrusting), altitude [m], the next ignition still to come [s] or inf)."""
        stage = 1
        coast = 0
        ign = ti.math.inf
        if ti.static(self.opt["staged"]):
            stage = self.stage[i]
            unlit = t < self.t_stage_start[i]
            tb = self.t_burnout[i][stage - 1]
            if unlit or tb == tb or self.cutoff[i] == 1:  # tb == tb: a burnout recorded
                coast = 1
            if unlit:
                ign = self.t_stage_start[i]
        else:
            coast = 1
            if ti.static(self.opt["thrust"]):
                for j in ti.static(range(self.n_tanks)):
                    if self.m_tank[i][j] > 0.0:
                        coast = 0
        h = self.end_altitude(t, self.r_I[i], self.rotations(t)[0])
        return stage, coast, h, ign

    @ti.func
    def phase_ticks(self, stage, coast, h):
        """Twin of system.phase_ticks for one member: the largest ticks of the schedule entries
        (static) whose conditions hold for its stage, coast (1/0) and altitude h [m], else 1."""
        m = 1
        for e in ti.static(range(len(self.schedule_spec))):
            st, co, above, n = ti.static(self.schedule_spec[e])
            hold = 1
            if ti.static(st != 0):
                if stage != st:
                    hold = 0
            if ti.static(co >= 0):
                if coast != co:
                    hold = 0
            if ti.static(np.isfinite(above)):
                if not h > above:
                    hold = 0
            if hold == 1:
                m = ti.max(m, n)
        return m

    @ti.func
    def schedule_member(self, i, tick):
        """Member i's share of the reduction over the members in ``sched`` at tick ``tick``
        (twin of reference schedule_tick's): its phase ticks and next ignition when running, its
        tracked stages flying."""
        if self.status[i] == RUNNING:
            stage, coast, h, ign = self.member_phase(i, tick * self.cst("num.dt"))
            m = self.phase_ticks(stage, coast, h)
            ti.atomic_min(self.sched[0], ti.cast(m, ti.f64))
            ti.atomic_min(self.sched[1], ign)
            ti.atomic_add(self.sched[2], 1.0)
        if ti.static(len(self.track_stage) > 0):
            for d in ti.static(range(len(self.track_stage))):
                if self.deb_flying[i][d] == 1:
                    ti.atomic_add(self.sched[3], 1.0)

    @ti.func
    def next_scheduled_tick(self, n_total):
        """Twin of the host's end tick of a scheduled step (reference schedule_tick):
        sched[6] = system.next_tick(tick, m, system.ignition_tick(t_ign, dt), n_total) from the
        reduction in sched[0:4] at tick sched[4] when a member runs, tick + 1 otherwise (only
        separated stages flying, or the last step at n_total); sched[5] = 1 when nothing runs
        or flies. Serial (one thread)."""
        if self.sched[5] == 0.0:
            tick = ti.cast(self.sched[4], ti.i32)
            nxt = tick + 1
            if self.sched[2] == 0.0 and self.sched[3] == 0.0:
                self.sched[5] = 1.0
            elif tick < n_total and self.sched[2] > 0.0:
                m = ti.cast(self.sched[0], ti.i32)
                n_ign = ti.cast(n_total, ti.f64)
                t_ign = self.sched[1]
                if ti.abs(t_ign) < ti.math.inf:
                    n_ign = ti.min(ti.ceil(t_ign / self.cst("num.dt") - 1e-9), n_ign)
                nxt = ti.max(tick + 1, ti.min((tick // m + 1) * m, ti.cast(n_ign, ti.i32), n_total))
            self.sched[6] = ti.cast(nxt, ti.f64)


__all__ = ["Ensemble"]
