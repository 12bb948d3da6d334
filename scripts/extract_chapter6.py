"""Extract chapter-6 summary CSVs from reports/<name>[-milspec]/ into reports/chapter6/ (docs/chapter6.md).

Run after the campaigns of docs/chapter6.md: python scripts/extract_chapter6.py

The `thesis` variant of a study is reports/<name>/ (campaigns/<name>.toml), its `milspec` twin
reports/<name>-milspec/ (campaigns/<name>_milspec.toml, or for the files without a twin the
thesis file with the overrides of docs/chapter6.md), and the default campaign reports/default/.
"""

import json
import os

import numpy as np
import pandas as pd

from taichi_launch.analysis import statistics as st

R = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "reports")
OUT = f"{R}/chapter6"
VARIANTS = {"thesis": "", "milspec": "-milspec"}
DEG = 180 / np.pi
SENS = {
    "k_sigma": ("sensitivity_k_sigma", ["alpha", "q_dyn"]),
    "k_e": ("sensitivity_wind_east", ["beta", "f_y", "q_dyn"]),
    "k_n": ("sensitivity_wind_north", ["beta", "f_y", "q_dyn"]),
}
MC = ["mc_seed", "mc_seed_k_sigma", "mc_large"]
SCALE = {"alpha": DEG, "beta": DEG, "q_dyn": 1.0, "f_y": 1.0}
UNIT = {"alpha": "deg", "beta": "deg", "q_dyn": "Pa", "f_y": "N"}
HCOL = {"alpha": "alpha", "beta": "beta", "q_dyn": "q_dyn", "f_y": "fa_y"}
V_GATE2 = 50.0  # supplementary gate: peaks after the lift-off transient (airspeed >= 50 m/s)


def folder(name, v):
    return f"{R}/{name}{VARIANTS[v]}"


def runs(name):
    """(variant, folder) of each run of a study; the default campaign is one milspec run."""
    if name == "default":
        return [("milspec", f"{R}/default")]
    return [(v, folder(name, v)) for v in VARIANTS]


def sensitivity():
    for par, (name, qs) in SENS.items():
        rows = []
        for v in VARIANTS:
            d = folder(name, v)
            if not os.path.exists(f"{d}/summary.parquet"):
                continue
            s = pd.read_parquet(f"{d}/summary.parquet")
            h = pd.read_parquet(f"{d}/history.parquet")
            for _, r in s.sort_values(par).iterrows():
                row = {"variant": v, par: r[par], "member": int(r["member"]), "status": r["status"]}
                for q in qs:
                    u = UNIT[q]
                    row[f"{q}_max_{u}"] = r[f"{q}_max"] * SCALE[q]
                    row[f"{q}_rms_{u}"] = r[f"{q}_rms"] * SCALE[q]
                    row[f"{q}_t_max_s"] = r[f"{q}_t_max"]
                    row[f"{q}_on_edge"] = bool(r[f"{q}_on_edge"])
                hm = h[(h.member == r["member"]) & (h.airspeed >= V_GATE2)]
                for q in qs:
                    x = hm[HCOL[q]].abs() * SCALE[q]
                    row[f"{q}_max_v50_{UNIT[q]}"] = x.max()
                    row[f"{q}_rms_v50_{UNIT[q]}"] = float(np.sqrt((x**2).mean()))
                row["window_start_s"] = r["window_start_s"]
                row["window_end_s"] = r["window_end_s"]
                row["t_end_s"] = r["t_end"]
                row["altitude_end_m"] = r["altitude_end"]
                rows.append(row)
        pd.DataFrame(rows).to_csv(f"{OUT}/{name}.csv", index=False, float_format="%.10g")


def mc():
    rows = []
    for name in MC:
        for v in VARIANTS:
            d = folder(name, v)
            if not os.path.exists(f"{d}/summary.parquet"):
                continue
            s = pd.read_parquet(f"{d}/summary.parquet")
            stats = st.peak_statistics(s)
            for q, r in stats.iterrows():
                row = {"campaign": name, "variant": v, "quantity": q, "unit": UNIT[q]}
                for c in stats.columns:
                    if c in ("unit", "note"):
                        continue
                    val = r[c]
                    if c not in ("n", "n_status_excluded", "n_nonfinite"):
                        val = val * SCALE[q]
                    row[c] = val
                row["t_max_median_s"] = s[f"{q}_t_max"].median()
                x = s[f"{q}_max"].to_numpy()[st.member_filter(s, st.DEFAULT_STATUSES)[0]] * SCALE[q]
                q1, q3 = np.percentile(x, [25, 75])
                row["n_outliers_hi"] = int((x > q3 + 1.5 * (q3 - q1)).sum())
                row["n_outliers_lo"] = int((x < q1 - 1.5 * (q3 - q1)).sum())
                for p in ("P50", "P90", "P99", "P99.9"):
                    row[f"{p}_ci_width"] = row[f"{p}_hi"] - row[f"{p}_lo"]
                row["sem"] = row["std"] / np.sqrt(row["n"])
                row["n_on_edge"] = int(s[f"{q}_on_edge"].astype(bool).sum())
                row["note"] = r["note"]
                rows.append(row)
    pd.DataFrame(rows).to_csv(f"{OUT}/mc_peak_statistics.csv", index=False, float_format="%.10g")


def k_sigma_effect():
    """Least-squares line peak = a + b k_sigma over the members; R^2 and residual std."""
    rows = []
    for name in ("mc_seed_k_sigma", "mc_large", "default"):
        for v, d in runs(name):
            if not os.path.exists(f"{d}/summary.parquet"):
                continue
            s = pd.read_parquet(f"{d}/summary.parquet")
            k = s["k_sigma"].to_numpy()
            for q in SCALE:
                y = s[f"{q}_max"].to_numpy() * SCALE[q]
                b, a = np.polyfit(k, y, 1)
                res = y - (a + b * k)
                rows.append(
                    {
                        "campaign": name,
                        "variant": v,
                        "quantity": q,
                        "unit": UNIT[q],
                        "n": len(y),
                        "slope_per_unit_k_sigma": b,
                        "intercept": a,
                        "r2": 1 - res.var() / y.var(),
                        "std_total": y.std(ddof=1),
                        "std_residual": res.std(ddof=2),
                        "k_sigma_mean": k.mean(),
                        "k_sigma_std": k.std(ddof=1),
                        "frac_at_0.7": float((k == 0.7).mean()),
                        "frac_at_1.3": float((k == 1.3).mean()),
                    }
                )
    pd.DataFrame(rows).to_csv(f"{OUT}/mc_k_sigma_effect.csv", index=False, float_format="%.8g")


def walls():
    rows = []
    for name in [v[0] for v in SENS.values()] + MC + ["default"]:
        for v, d in runs(name):
            if os.path.exists(f"{d}/manifest.json"):
                m = json.load(open(f"{d}/manifest.json"))
                ch = m["chunks"]
                fw = [c["first_window"] for c in ch.values()]
                rows.append(
                    {
                        "campaign": name,
                        "variant": v,
                        "members": m["identity"]["n_members"],
                        "chunks": len(ch),
                        "wall_s_chunks": m["wall_s_chunks"],
                        "wall_s_this_invocation": m.get("wall_s_this_invocation"),
                        "chunk0_first_window_s": fw[0],
                        "chunk0_compiled": ch["0"].get("compiled"),
                        "later_first_window_median_s": float(np.median(fw[1:])) if len(fw) > 1 else np.nan,
                        "build_s_total": sum(c["build"] for c in ch.values()),
                        "run_s_total": sum(c["run"] for c in ch.values()),
                        "created": m["created"],
                        "git_commit": m.get("git_commit"),
                        "cpus": m["versions"]["cpus"],
                    }
                )
    pd.DataFrame(rows).to_csv(f"{OUT}/wall_times.csv", index=False, float_format="%.6g")


DEFAULT_Q = ["alpha", "beta", "alpha_tot", "q_dyn", "f_y", "f_z", "q_alpha_tot"]
SCALE_ALL = {**SCALE, "alpha_tot": DEG, "f_z": 1.0, "q_alpha_tot": DEG}
UNIT_ALL = {**UNIT, "alpha_tot": "deg", "f_z": "N", "q_alpha_tot": "Pa deg"}


def default_campaign():
    """The default campaign: peak statistics of every quantity with its window-edge counts
    (<q>_on_edge), the analysis window, and a copy of its report's envelope_peaks.csv."""
    d = f"{R}/default"
    if not os.path.exists(f"{d}/summary.parquet"):
        return
    s = pd.read_parquet(f"{d}/summary.parquet")
    stats = st.peak_statistics(s, quantities=DEFAULT_Q)
    used = st.member_filter(s, st.DEFAULT_STATUSES)[0]
    rows = []
    for q, r in stats.iterrows():
        row = {"quantity": q, "unit": UNIT_ALL[q], "members": len(s)}
        for c in stats.columns:
            if c in ("unit", "note"):
                continue
            val = r[c]
            if c not in ("n", "n_status_excluded", "n_nonfinite"):
                val = val * SCALE_ALL[q]
            row[c] = val
        row["t_max_median_s"] = s.loc[used, f"{q}_t_max"].median()
        row["t_max_min_s"] = s.loc[used, f"{q}_t_max"].min()
        row["t_max_max_s"] = s.loc[used, f"{q}_t_max"].max()
        edge = s[f"{q}_on_edge"].astype(bool)
        row["n_on_edge"] = int(edge.sum())
        row["frac_on_edge"] = float(edge.mean())
        row["n_on_edge_start"] = int((edge & (s[f"{q}_t_max"] == s["window_start_s"])).sum())
        row["n_on_edge_end"] = int((edge & (s[f"{q}_t_max"] == s["window_end_s"])).sum())
        row["note"] = r["note"]
        rows.append(row)
    pd.DataFrame(rows).to_csv(f"{OUT}/default_peak_statistics.csv", index=False, float_format="%.10g")
    w = {"members": len(s)}
    for k, v in s["status"].value_counts().items():
        w[f"status_{k}"] = int(v)
    for c in ("window_start_s", "window_end_s", "t_end"):
        x = s[c].to_numpy(dtype=float)
        w.update({f"{c}_min": x.min(), f"{c}_median": float(np.median(x)), f"{c}_max": x.max()})
    pd.DataFrame([w]).to_csv(f"{OUT}/default_window.csv", index=False, float_format="%.10g")
    e = pd.read_csv(f"{d}/tables/envelope_peaks.csv")
    e.to_csv(f"{OUT}/default_envelope_peaks.csv", index=False)


if __name__ == "__main__":
    sensitivity()
    mc()
    k_sigma_effect()
    walls()
    default_campaign()
