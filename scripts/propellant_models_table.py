"""The reference launcher's first-stage mass properties over its burn under the three propellant
models (docs/models/mass.md, "The three models over a burn"): prints a Markdown table.

The grain's mass follows the thrust curve, m(t) = m0 - int T / (g0 Isp) dt (eq. 4.14, 4.17, at
the default 60 Hz step); the vehicle is data/vehicles/reference_launcher.toml with its tank's
``model`` set to each model in turn. The liquid and the grain get the density that fills the
tank at lift-off (88 t in pi 1.4^2 10 m^3: 1429 kg/m^3, no port), so all three start from the
same mass properties, and a grain of 1800 kg/m^3 (an HTPB/AP composite; port radius 0.64 m at
lift-off) is shown as well; the liquid's roll inertia is counted (roll_inertia = true) so
that its I_xx compares. Run: ``.venv/bin/python scripts/propellant_models_table.py``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from taichi_launch import api
from taichi_launch.core import system as S
from taichi_launch.reference import simulation as sim
from taichi_launch.reference import thrust

REPO = Path(__file__).resolve().parents[1]
VEHICLE = REPO / "data" / "vehicles" / "reference_launcher.toml"
G0 = 9.80665
TIMES = (0.0, 20.0, 40.0, 60.0, 80.0, 100.0, 110.0)


def system_with(model_lines: str, folder: Path):
    text = VEHICLE.read_text().replace('aero_table = "../aero/', f'aero_table = "{REPO}/data/aero/')
    text = text.replace("center_m = [7.0, 0.0, 0.0]\n", "center_m = [7.0, 0.0, 0.0]\n" + model_lines, 1)
    path = folder / f"v{abs(hash(model_lines))}.toml"
    path.write_text(text)
    setup = api.make_setup(path, n_members=1, duration=1.0)
    return setup, S.build_system(setup)


def main() -> None:
    fill = 88000.0 / (math.pi * 1.4**2 * 10.0)
    with tempfile.TemporaryDirectory() as tmp:
        variants = {
            "thesis": system_with("", Path(tmp)),
            "liquid": system_with(f'model = "liquid"\ndensity_kg_m3 = {fill!r}\nroll_inertia = true\n', Path(tmp)),
            "grain": system_with(f'model = "grain"\ndensity_kg_m3 = {fill!r}\n', Path(tmp)),
            "grain 1800": system_with('model = "grain"\ndensity_kg_m3 = 1800.0\n', Path(tmp)),
        }
    setup, sys = variants["thesis"]
    veh = sys.vehicle
    dt = 1.0 / 60.0
    n_steps = int(round(max(TIMES) / dt))
    m, masses = float(veh.tank_m0[0]), {}
    for k in range(n_steps + 1):
        t = k * dt
        if any(abs(t - x) < 1e-9 for x in TIMES):
            masses[round(t)] = m
        T = thrust.thrust_magnitude(np.array([t]), veh.thr_t[0], veh.thr_thrust[0], np.array([m <= 0.0]))[0]
        m = max(m - T / (G0 * veh.thr_isp[0]) * dt, 0.0)
    cols = [("x_cm", 0, 0, 1.0, "m"), ("I_yy", 1, 1, 1e6, "10^6 kg m^2"), ("I_xx", 0, 0, 1e3, "10^3 kg m^2")]
    print("| t [s] | propellant [t] |" + "".join(f" {c} {k} [{u}] |" for c, *_, u in cols for k in variants))
    print("|" + " --- |" * (2 + len(cols) * len(variants)))
    for t, mt in masses.items():
        got = {}
        for k, (s, sy) in variants.items():
            _, r_cm, I_B = sim.mass_properties(sy, s.members, np.array([[mt]]))
            got[k] = (r_cm[0], I_B[0])
        row = f"| {t:.0f} | {mt / 1000:.2f} |"
        for c, i, j, scale, _ in cols:
            for k in variants:
                r, inertia = got[k]
                row += f" {(r[0] if c == 'x_cm' else inertia[i, j]) / scale:.3f} |"
        print(row)


if __name__ == "__main__":
    main()
