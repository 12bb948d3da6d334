"""The dt-halving study of a campaign's nominal flight (issue 27): the end state (insertion or
burnout) at dt = base / 2^j with the controller period held fixed, turbulence off, one member
without dispersions; prints and writes the errors against the finest run and their ratios.

    python scripts/dt_study.py [CAMPAIGN] [--period S] [--dts 30 60 120 240] [--backend taichi]
        [--set KEY=VALUE ...] [--out reports/bench/dt-study-<name>.csv]
    python scripts/dt_study.py whole_ascent --schedule [--halvings 3] [--reference 120]
        [--out reports/bench/dt-study-<name>-schedule.csv]

The controller period must be a whole number of every dt (default 1/30 s). Each run's wall time
and step count are written with it.

``--schedule`` (issue 27 item 4): the campaign's per-phase steps (``simulation.dt_schedule``)
at its base dt and at every step halved ``--halvings - 1`` times (base and each phase's dt_s
divided by 2^j), and the uniform grids at the base dt (today's) and at 1/``--reference`` s (the
acceptance's reference); the insertion state is the last history sample (the step that the
guidance's cut-off starts: the same time on every grid, a multiple of the controller period),
its errors against the uniform reference and against the finest schedule, with the members'
steps (``member_steps``) and the insertion orbit; for an orbital flight also the insertion
state at t_end (the located cut-off) against the uniform reference (``ins_err_*``).
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

RC, VC = ["r_x", "r_y", "r_z"], ["v_x", "v_y", "v_z"]
IC, IV = [f"insertion_r_{a}" for a in "xyz"], [f"insertion_v_{a}" for a in "xyz"]


def _vehicle_copy(path: str, period: float) -> Path:
    """A copy of the campaign's vehicle file with ``[control] period_s`` set (absolute paths)."""
    from taichi_launch.batch.config import load_campaign

    vehicle = Path(load_campaign(path).config["vehicle"]["file"])
    text = vehicle.read_text()
    text = re.sub(r"^period_s\s*=.*\n", "", text, flags=re.M)
    text = re.sub(r"^\[control\]\n", f"[control]\nperiod_s = {period!r}\n", text, count=1, flags=re.M)
    text = re.sub(r'"(\.\./[^"]+)"', lambda m: '"' + str((vehicle.parent / m.group(1)).resolve()) + '"', text)
    tmp = Path(tempfile.mkdtemp()) / vehicle.name
    tmp.write_text(text)
    return tmp


def _fly(path, sets, backend):
    """One member without dispersions, history every step: (summary row, last history row, wall s)."""
    from taichi_launch import api
    from taichi_launch.batch.config import load_campaign
    from taichi_launch.core import setup as _setup

    camp = load_campaign(path, overrides=sets)
    setup = camp.setup(_setup.make_members(1), history_members=[0])
    t0 = time.perf_counter()
    res = api.run(setup, backend=backend)
    wall = time.perf_counter() - t0
    h = res.history.dropna(subset=["r_x"])
    return res.summary.iloc[0], h.iloc[-1], wall


def _row(label, dt, s, last, wall) -> dict:
    cols = ("insertion_perigee_error", "insertion_apogee_error", "insertion_inclination_error", "member_steps_end",
            *IC, *IV)  # fmt: skip
    extra = {c: s[c] for c in cols if c in s.index}
    return dict(
        grid=label, dt=dt, t_end=s.t_end, status=s.status, wall_s=wall, t_last=last.t,
        **{c: last[c] for c in RC + VC}, **extra,
    )  # fmt: skip


def _errors(df: pd.DataFrame, ref: pd.Series, tag: str) -> None:
    """Errors against ref of the last history sample (err_r_m_, err_v_m_s_) and, for an orbital
    flight, of the insertion state at t_end (ins_err_r_m_, ins_err_v_m_s_: the located cut-off,
    the same event on every grid), with the difference of t_end (dt_end_)."""
    pairs = [(f"err_r_m_{tag}", RC), (f"err_v_m_s_{tag}", VC)]
    if IC[0] in df:
        pairs += [(f"ins_err_r_m_{tag}", IC), (f"ins_err_v_m_s_{tag}", IV)]
    for name, cols in pairs:
        df[name] = np.linalg.norm(df[cols].to_numpy(float) - ref[cols].to_numpy(float), axis=1)
    df[f"dt_last_{tag}"] = df["t_last"] - ref["t_last"]
    df[f"dt_end_{tag}"] = df["t_end"] - ref["t_end"]


def schedule_study(path: str, name: str, a) -> pd.DataFrame:
    """The --schedule study (module docstring)."""
    from taichi_launch.batch.config import load_campaign

    sim = load_campaign(path).config["simulation"]
    base, sched = float(sim["dt_s"]), list(sim["dt_schedule"])
    if not sched:
        raise SystemExit(f"{path}: simulation.dt_schedule is empty: nothing to study")
    tmp = _vehicle_copy(path, a.period) if a.period else None
    common = ['turbulence.model="off"', "outputs.decimation=1", *a.set] + ([f'vehicle.file="{tmp}"'] if tmp else [])
    runs = [("uniform", 1.0 / a.reference, []), ("uniform", base, [])]
    for j in range(a.halvings):
        runs.append((f"schedule/{2**j}", base / 2**j, [{**e, "dt_s": e["dt_s"] / 2**j} for e in sched]))
    rows = []
    for label, dt, entries in runs:
        text = "[" + ", ".join("{" + ", ".join(f"{k} = {_toml(v)}" for k, v in e.items()) + "}" for e in entries) + "]"
        s, last, wall = _fly(path, common + [f"simulation.dt_s={dt!r}", f"simulation.dt_schedule={text}"], a.backend)
        rows.append(_row(label, dt, s, last, wall))
        print(f"{label} dt = {dt:.6g} s: t_end {s.t_end:.9f} s, {s.status}, {s.member_steps_end} steps, {wall:.1f} s",
              flush=True)  # fmt: skip
    df = pd.DataFrame(rows)
    _errors(df, df.iloc[0], "uniform_ref")
    _errors(df, df.iloc[-1], "finest_schedule")
    sch = df[df.grid.str.startswith("schedule")]
    err = sch.err_r_m_finest_schedule
    df.loc[sch.index[:-1], "ratio_r"] = (err / err.shift(-1)).to_numpy()[:-1]
    df["steps_vs_uniform_base"] = df.loc[1, "member_steps_end"] / df["member_steps_end"]
    return df


def _toml(v) -> str:
    return ("true" if v else "false") if isinstance(v, bool) else repr(v)


def uniform_study(path: str, name: str, a) -> pd.DataFrame:
    """The uniform-dt study (module docstring, first form)."""
    tmp = _vehicle_copy(path, a.period)
    rows = []
    for per_s in a.dts:
        sets = [f'vehicle.file="{tmp}"', f"simulation.dt_s={1.0 / per_s!r}", 'turbulence.model="off"',
                f"outputs.decimation={per_s // min(a.dts)}", "simulation.dt_schedule=[]", *a.set]  # fmt: skip
        s, last, wall = _fly(path, sets, a.backend)
        rows.append(dict(steps_per_s=per_s, **_row("uniform", 1.0 / per_s, s, last, wall)))
        print(f"dt = 1/{per_s} s: t_end {s.t_end:.9f} s, {s.status}, {wall:.1f} s", flush=True)
    df = pd.DataFrame(rows)
    ref = df.iloc[-1]
    _errors(df, ref, "finest")
    df["ratio_r"] = df["err_r_m_finest"] / df["err_r_m_finest"].shift(-1)
    df["ratio_v"] = df["err_v_m_s_finest"] / df["err_v_m_s_finest"].shift(-1)
    if "ins_err_r_m_finest" in df:
        df["ins_ratio_r"] = df["ins_err_r_m_finest"] / df["ins_err_r_m_finest"].shift(-1)
        df["ins_ratio_v"] = df["ins_err_v_m_s_finest"] / df["ins_err_v_m_s_finest"].shift(-1)
    return df


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaign", nargs="?", default="whole_ascent")
    ap.add_argument("--period", type=float, default=None, help="controller period [s] (the vehicle's; uniform: 1/30)")
    ap.add_argument("--dts", type=int, nargs="+", default=[30, 60, 120, 240], help="steps per second")
    ap.add_argument("--schedule", action="store_true", help="study the campaign's dt_schedule (issue 27 item 4)")
    ap.add_argument("--halvings", type=int, default=3, help="--schedule: the schedule at dt / 2^j, j < this")
    ap.add_argument("--reference", type=int, default=120, help="--schedule: the uniform reference, steps per second")
    ap.add_argument("--backend", default="taichi")
    ap.add_argument("--set", action="append", default=[], help="a campaign override KEY=VALUE (repeatable)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    name = Path(a.campaign).stem
    path = a.campaign if a.campaign.endswith(".toml") else str(Path(__file__).parents[1] / "campaigns" / f"{name}.toml")
    if a.schedule:
        df = schedule_study(path, name, a)
        show = ["grid", "dt", "member_steps_end", "t_last", "err_r_m_uniform_ref", "err_v_m_s_uniform_ref",
                "err_r_m_finest_schedule", "err_v_m_s_finest_schedule", "ratio_r", "wall_s"]  # fmt: skip
        show += [c for c in ("ins_err_r_m_uniform_ref", "ins_err_v_m_s_uniform_ref", "dt_end_uniform_ref") if c in df]
    else:
        a.period = a.period or 1.0 / 30.0
        df = uniform_study(path, name, a)
        show = ["steps_per_s", "t_end", "t_last", "err_r_m_finest", "err_v_m_s_finest", "ratio_r", "ratio_v", "wall_s"]
        show += [c for c in ("ins_err_r_m_finest", "ins_err_v_m_s_finest", "ins_ratio_r", "ins_ratio_v") if c in df]
    print(df[show].to_string())
    out = Path(a.out or f"reports/bench/dt-study-{name}{'-schedule' if a.schedule else ''}.csv")
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
