"""Generate the N-dimensional aero tables of issue 13 (data/aero/*, formats in docs/formats.md).

Run ``python scripts/make_aero_nd.py`` (writes the files; ``--check`` compares instead and exits 1
if a committed file differs). Deterministic: plain numpy, 6 significant digits.

1. ``reference_launcher_missile.csv``: the reference launcher's table (scripts/make_aero_table.py,
   same methods, same numbers) converted to the missile convention: C_A, C_N, C_m (pitching moment
   in the plane of incidence, about the nose tip) and C_l over (Mach, alpha_tot). For an
   axisymmetric body this is the exact form: the loads depend on the total angle and the roll of
   the flow plane phi_a only through the rotation the evaluator applies. In planar flows it equals
   the sparse table (tested); in combined alpha/beta flows it is right where the sparse table is not.
2. ``reference_launcher_damping.csv``: slender-body rate damping of the same body over Mach:
   C_mq = C_nr = -(4 / (A_ref l_ref^2)) int (x - x_ref)^2 dS/dx dx (potential flow of slender-body
   theory, Munk/Tsien; only the nose, where the cross-section grows, carries load), about the
   station x_ref = 14 m (a mid-burn centre of mass; lift-off 10.9 m, burnout 18.0 m); C_lp = 0 (a
   body of revolution has no potential roll damping; skin friction neglected).
3. ``sounding_rocket_body.csv``, ``sounding_rocket_fins.csv``, ``sounding_rocket_protuberances.csv``:
   the unguided fin-stabilised sounding rocket (data/README.md, "Sounding rocket"): body alone in
   the missile convention over (Mach, alpha_tot) with slender-body damping; the four fins as a
   missile-convention contribution over (Mach, alpha_tot) at the fins' centre of pressure with
   their own roll damping C_lp (strip theory), evaluated at the fins' own airflow (local_flow: the
   body rates give their pitch and yaw damping); launch lugs and cable ducts as a wind-axis drag
   increment over Mach.

Methods for the sounding rocket (classical engineering methods; every number is ours, rounded):
* body normal force: Jorgensen (NASA TR R-474, 1977), potential term sin(2 a) cos(a / 2) at the
  slender-body centre of pressure of the cone (2/3 of its length from the tip) plus the Allen &
  Perkins crossflow term eta C_dn (A_p / A_ref) sin^2 a at the planform centroid, eta = 0.72
  (fineness 16.7), C_dn the crossflow drag curve of make_aero_table.py; reversed flow: potential
  term 0;
* body axial force: C_A0 (M) cos^2 (a) with C_A0 = turbulent skin friction (Re = 5e7) + cone
  pressure drag + POWER-OFF base drag (Hoerner, via Niskanen 2009 §3.4); reversed flow: blunt base
  leading, as make_aero_table.py;
* fins, N = 4, trapezoidal (root chord 0.50 m, tip chord 0.25 m, span 0.30 m, leading-edge sweep
  0.25 m), normal-force slope per fin (reference A_ref) Barrowman/Niskanen subsonic
  2 pi (s^2/A_ref) / (1 + sqrt(1 + (beta s^2 / (A_fin cos G_c))^2)) up to Mach 0.8, linear
  supersonic theory (4 / beta)(1 - 1 / (2 beta AR)) A_fin / A_ref from Mach 1.5 (AR = 2 s^2 / A_fin
  of a fin pair), linear in Mach in between; N/2 fins in the plane of incidence; body
  interference K = 1 + R / (s + R) (Barrowman); C_N,fins = C_N_alpha sin a cos a + 1.2 (2 A_fin /
  A_ref) sin^2 a (flat-plate crossflow); centre of pressure at the Barrowman subsonic station
  (0.208 m aft of the root leading edge), held at all Mach numbers; fin axial force a rounded
  curve (friction + leading-edge and wave drag) 0.03 subsonic, 0.06 at Mach 1.1, 0.035 at Mach 5;
  roll damping C_lp = -(2 N a_p / (A_ref d^2)) int c(r) r^2 dr over the span (strip theory, a_p
  the per-panel slope), reference length d;
* protuberances: Delta C_D = 0.015 subsonic, 0.025 at Mach 1.1, 0.012 at Mach 5 (wind axes).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
AERO = ROOT / "data" / "aero"


def _launcher_script():
    spec = importlib.util.spec_from_file_location("make_aero_table", ROOT / "scripts" / "make_aero_table.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def _cell(x: float) -> str:
    x = 0.0 if abs(x) < 1e-12 else float(x)
    return format(x + 0.0, ".6g")


def _render(head: list[str], columns: list[str], rows: list[list[float]]) -> str:
    body = [",".join(_cell(x) for x in r) for r in rows]
    return "\n".join([f"# {h}" if h else "#" for h in head] + [",".join(columns)] + body) + "\n"


# --------------------------------------------------------------------------- reference launcher
X_REF_DAMPING_M = 14.0  # station of the slender-body damping derivatives (body x from the base)


def launcher_missile() -> str:
    m = _launcher_script()
    g = m.geometry()
    rows = []
    for mach in m.MACH_LEVELS:
        t = np.deg2rad(np.array(m.ALPHA_TOT_DEG, dtype=np.float64))
        cn, cm = m.pitch_plane(t, np.full_like(t, mach), g)
        ca = m.axial(t, mach, g)
        for deg, a, n, p in zip(m.ALPHA_TOT_DEG, ca, cn, cm):
            rows.append([mach, deg, a, n, p, 0.0])
    head = [
        "Reference launcher, missile convention (issue 13). GENERATED by scripts/make_aero_nd.py from the",
        "methods of scripts/make_aero_table.py: do not edit; see data/README.md.",
        "ca axial, cn normal force in the plane of incidence, cm pitching moment in that plane about the",
        f"nose tip (x = {m.X_MRP_M} m), cl roll; A_ref = {g['a_ref']:.6g} m^2, l_ref = {m.LENGTH_M} m.",
    ]
    return _render(head, ["mach", "alpha_tot_deg", "ca", "cn", "cm", "cl"], rows)


def slender_body_cmq(area, x_tip, nose_length, x_ref, a_ref, l_ref, n=20001):
    """C_mq = -(4 / (A_ref l^2)) int (x - x_ref)^2 dS/dxi dxi over a conical nose of base ``area``
    (S = area (xi / L_n)^2, xi from the tip at body x = x_tip), per q l / (2 V)."""
    xi = np.linspace(0.0, nose_length, n)
    ds = 2.0 * area * xi / nose_length**2
    d = (x_tip - xi) - x_ref
    f = d * d * ds
    integral = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(xi)))
    return -4.0 * integral / (a_ref * l_ref * l_ref)


def launcher_damping() -> str:
    m = _launcher_script()
    g = m.geometry()
    cmq = slender_body_cmq(g["a_base"], m.LENGTH_M, m.NOSE_LENGTH_M, X_REF_DAMPING_M, g["a_ref"], m.LENGTH_M)
    rows = [[mach, 0.0, cmq, cmq] for mach in (0.0, 10.0)]
    head = [
        "Reference launcher rate damping, slender-body theory (issue 13). GENERATED by scripts/make_aero_nd.py:",
        "do not edit; see data/README.md. Per rad of p l/(2V), q l/(2V), r l/(2V), l_ref = 30 m,",
        f"about x = {X_REF_DAMPING_M} m (a pure couple in the simulator).",
    ]
    return _render(head, ["mach", "clp", "cmq", "cnr"], rows)


# --------------------------------------------------------------------------- sounding rocket
SR = {
    "length": 6.0,  # m, base plane to nose tip
    "diameter": 0.36,  # m
    "nose": 1.2,  # m, conical nose
    "reynolds": 5.0e7,
    "eta": 0.72,
    "n_fins": 4,
    "root": 0.50,
    "tip": 0.25,
    "span": 0.30,
    "sweep": 0.25,  # leading-edge sweep distance, root LE to tip LE [m]
    "fin_le": 0.50,  # body x of the root leading edge [m] (trailing edge at the base plane)
}
SR_MACH = (0.0, 0.5, 0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
_CA_FIN = (np.array([0.0, 0.8, 1.1, 2.0, 5.0, 8.0]), np.array([0.03, 0.03, 0.06, 0.045, 0.035, 0.03]))
_CD_PROT = (np.array([0.0, 0.8, 1.1, 2.0, 5.0, 8.0]), np.array([0.015, 0.015, 0.025, 0.018, 0.012, 0.011]))


def sr_geometry() -> dict[str, float]:
    r = 0.5 * SR["diameter"]
    L, ln = SR["length"], SR["nose"]
    a_ref = np.pi * r * r
    lc = L - ln
    cone_p, cyl_p = r * ln, SR["diameter"] * lc
    planform = cone_p + cyl_p
    x_planform_from_tip = (cone_p * (2.0 / 3.0) * ln + cyl_p * (ln + 0.5 * lc)) / planform
    cr, ct, s, xt = SR["root"], SR["tip"], SR["span"], SR["sweep"]
    a_fin = 0.5 * (cr + ct) * s
    x_f = xt * (cr + 2 * ct) / (3 * (cr + ct)) + (cr + ct - cr * ct / (cr + ct)) / 6.0  # Barrowman, aft of root LE
    mid_sweep = np.arctan((xt + 0.5 * ct - 0.5 * cr) / s)
    return {
        "r": r,
        "a_ref": a_ref,
        "planform": planform,
        "x_pot": L - (2.0 / 3.0) * ln,  # body x of the cone's slender-body centre of pressure
        "x_cross": L - x_planform_from_tip,
        "wetted": np.pi * r * np.hypot(r, ln) + np.pi * SR["diameter"] * lc,
        "sin_cone": r / np.hypot(r, ln),
        "a_fin": a_fin,
        "x_fin_cp": SR["fin_le"] - x_f,
        "cos_mid": float(np.cos(mid_sweep)),
    }


def sr_axial_zero(mach):
    g = sr_geometry()
    m = np.asarray(mach, dtype=np.float64)
    cf = 1.0 / (1.50 * np.log(SR["reynolds"]) - 5.6) ** 2
    w = np.clip((m - 0.9) / 0.2, 0.0, 1.0)
    comp = (1.0 - w) * (1.0 - 0.1 * m * m) + w / (1.0 + 0.15 * m * m) ** 0.58
    friction = cf * comp * (1.0 + 1.0 / (2.0 * SR["length"] / SR["diameter"])) * g["wetted"] / g["a_ref"]
    s = g["sin_cone"]
    low, one = 0.8 * s * s, s

    def sup(x):
        return 2.1 * s * s + 0.5 * s / np.sqrt(x * x - 1.0)

    nose = np.select(
        [m <= 0.8, m <= 1.0, m < 1.3],
        [np.full_like(m, low), low + (one - low) * ((m - 0.8) / 0.2) ** 2, one + (sup(1.3) - one) * (m - 1.0) / 0.3],
        sup(np.maximum(m, 1.3)),
    )
    base = np.where(m < 1.0, 0.12 + 0.13 * m * m, 0.25 / np.maximum(m, 1.0))  # power off, full base
    return friction + nose + base


def sr_axial_reversed(mach):
    m = np.asarray(mach, dtype=np.float64)
    mm = np.maximum(m, 1.0)
    q_stag = np.where(m < 1.0, 1.0 + m**2 / 4.0 + m**4 / 40.0, 1.84 - 0.76 / mm**2 + 0.166 / mm**4 + 0.035 / mm**6)
    return 0.85 * q_stag + 0.1


def fin_cn_alpha(mach):
    """Normal-force slope [1/rad] of the fin set (N/2 fins in the plane, interference K), on A_ref."""
    g = sr_geometry()
    s, a_fin = SR["span"], g["a_fin"]

    def sub(m):
        beta = np.sqrt(1.0 - m * m)
        return 2 * np.pi * (s * s / g["a_ref"]) / (1.0 + np.sqrt(1.0 + (beta * s * s / (a_fin * g["cos_mid"])) ** 2))

    def sup(m):
        beta = np.sqrt(m * m - 1.0)
        ar = 2.0 * s * s / a_fin
        return (4.0 / beta) * (1.0 - 1.0 / (2.0 * beta * ar)) * a_fin / g["a_ref"]

    m = np.asarray(mach, dtype=np.float64)
    one = np.select(
        [m <= 0.8, m < 1.5],
        [sub(np.minimum(m, 0.8)), sub(0.8) + (sup(1.5) - sub(0.8)) * (m - 0.8) / 0.7],
        sup(np.maximum(m, 1.5)),
    )
    k = 1.0 + g["r"] / (s + g["r"])
    return 0.5 * SR["n_fins"] * one * k


def fin_clp(mach):
    """Strip-theory roll damping of the fins [per rad of p d / (2 V)], on A_ref and d."""
    g = sr_geometry()
    per_fin = fin_cn_alpha(mach) / (0.5 * SR["n_fins"] * (1.0 + g["r"] / (SR["span"] + g["r"])))
    a_p = per_fin * g["a_ref"] / g["a_fin"]  # per-panel slope on the panel area
    r = np.linspace(g["r"], g["r"] + SR["span"], 2001)
    c = SR["root"] + (SR["tip"] - SR["root"]) * (r - g["r"]) / SR["span"]
    f = c * r * r
    integral = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(r)))
    d = SR["diameter"]
    return -2.0 * SR["n_fins"] * a_p * integral / (g["a_ref"] * d * d)


def sr_body() -> str:
    g = sr_geometry()
    m = _launcher_script()
    d = SR["diameter"]
    x_tip = SR["length"]
    cmq = slender_body_cmq(g["a_ref"], x_tip, SR["nose"], 3.0, g["a_ref"], d)
    rows = []
    for mach in SR_MACH:
        t = np.deg2rad(np.array(m.ALPHA_TOT_DEG, dtype=np.float64))
        s = np.sin(t)
        pot = np.where(t <= 0.5 * np.pi, np.sin(2 * t) * np.cos(0.5 * t), 0.0)
        cdn = np.interp(mach * np.abs(s), m._MC, m._CDN)
        cross = SR["eta"] * cdn * g["planform"] / g["a_ref"] * s * np.abs(s)
        cm = (pot * (g["x_pot"] - x_tip) + cross * (g["x_cross"] - x_tip)) / d
        c2 = np.cos(t) ** 2
        ca = np.where(t <= 0.5 * np.pi, sr_axial_zero(mach) * c2, -sr_axial_reversed(mach) * c2)
        for deg, a, n, p in zip(m.ALPHA_TOT_DEG, ca, pot + cross, cm):
            rows.append([mach, deg, a, n, p, 0.0, cmq, cmq])
    head = [
        "Sounding rocket body alone, missile convention (issue 13). GENERATED by scripts/make_aero_nd.py:",
        "do not edit; see data/README.md. A_ref = pi 0.18^2 m^2, l_ref = 0.36 m, moments about the nose",
        "tip (x = 6 m); cmq, cnr slender-body damping about x = 3.0 m (a couple).",
    ]
    return _render(head, ["mach", "alpha_tot_deg", "ca", "cn", "cm", "cl", "cmq", "cnr"], rows)


def sr_fins() -> str:
    g = sr_geometry()
    m = _launcher_script()
    rows = []
    for mach in SR_MACH:
        t = np.deg2rad(np.array(m.ALPHA_TOT_DEG, dtype=np.float64))
        s = np.sin(t)
        cn = fin_cn_alpha(mach) * s * np.cos(t) + 1.2 * (2.0 * g["a_fin"] / g["a_ref"]) * s * np.abs(s)
        ca = float(np.interp(mach, *_CA_FIN)) * np.cos(t) * np.abs(np.cos(t))
        clp = fin_clp(mach)
        for deg, a, n in zip(m.ALPHA_TOT_DEG, ca, cn):
            rows.append([mach, deg, a, n, clp])
    head = [
        "Sounding rocket fins (4, trapezoidal), missile convention (issue 13). GENERATED by",
        "scripts/make_aero_nd.py: do not edit; see data/README.md. A_ref = pi 0.18^2 m^2, l_ref = 0.36 m,",
        f"forces at the fins' centre of pressure x = {g['x_fin_cp']:.4f} m; clp strip-theory roll damping.",
    ]
    return _render(head, ["mach", "alpha_tot_deg", "ca", "cn", "clp"], rows)


def sr_protuberances() -> str:
    rows = [[mach, float(np.interp(mach, *_CD_PROT))] for mach in SR_MACH]
    head = [
        "Sounding rocket launch lugs and cable ducts: drag increment, wind axes (issue 13). GENERATED",
        "by scripts/make_aero_nd.py: do not edit; see data/README.md. A_ref = pi 0.18^2 m^2.",
    ]
    return _render(head, ["mach", "cd"], rows)


FILES = {
    "reference_launcher_missile.csv": launcher_missile,
    "reference_launcher_damping.csv": launcher_damping,
    "sounding_rocket_body.csv": sr_body,
    "sounding_rocket_fins.csv": sr_fins,
    "sounding_rocket_protuberances.csv": sr_protuberances,
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="compare with the committed files")
    args = p.parse_args(argv)
    bad = 0
    for name, make in FILES.items():
        path = AERO / name
        text = make()
        if args.check:
            same = path.is_file() and path.read_text(encoding="utf-8") == text
            print(f"{path}: {'up to date' if same else 'DIFFERS from the generator'}")
            bad += not same
        else:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
