"""Write docs/figures/dryden_psd.png and vonkarman_psd.png: Welch PSDs of the turbulence variants.

One altitude and airspeed (default h = 1000 m, V = 250 m/s, dt = 1/60 s), three axes.
Each variant is driven by the project's own noise (Philox normals of 1000 members, the
numpy reference `dryden_step`); the PSD is the Welch estimate averaged over members.
Curves: the analytic MIL-F-8785C spectra 2 pi |H(j 2 pi f)|^2, the milspec variant, the
thesis variant (eqs. 5.39-5.48) and the exact spectrum of the printed filters driven by
unit-variance samples (from its impulse response), which shows the ~dt scale-down.
The second figure: the vonkarman variant against the exact MIL-F-8785C von Karman spectra,
the same spectra aliased at the sample rate (sum_n S(f + n / dt), what an exactly sampled
von Karman process has) and the rational approximation the variant discretises.

Usage: python scripts/plot_dryden_psd.py [--h 1000] [--V 250] [--members 1000]
       [--steps 4096] [--which both|dryden|vonkarman] [--out docs/figures/dryden_psd.png]
       [--out-vk docs/figures/vonkarman_psd.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

from taichi_launch.reference import turbulence as rt  # noqa: E402
from taichi_launch.reference.rng import turbulence_normals  # noqa: E402
from taichi_launch.reference.turbulence import STATE_SIZE, dryden_params, dryden_step  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
AXES = ("u", "v", "w")


def mil_psd(f, L, sigma, V, axis):
    """One-sided MIL-F-8785C Dryden PSD, (m/s)^2/Hz, with x = 2 pi f L / V:
    u: sigma^2 (4 L / V) / (1 + x^2); v, w: sigma^2 (2 L / V) (1 + 3 x^2) / (1 + x^2)^2."""
    x2 = (2.0 * np.pi * f * L / V) ** 2
    if axis == 0:
        return sigma**2 * 4.0 * L / V / (1.0 + x2)
    return sigma**2 * 2.0 * L / V * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2


def impulse_psd(variant, h, V, dt, n):
    """Exact one-sided PSD of a variant's filters driven by unit-variance samples:
    2 dt |DFT of the impulse response|^2 (impulse response from dryden_step, n steps)."""
    state = np.zeros((1, STATE_SIZE))
    resp = np.empty((n, 3))
    for k in range(n):
        eta = np.ones((1, 3)) if k == 0 else np.zeros((1, 3))
        state, gust, _ = dryden_step(state, eta, np.array([h]), np.array([V]), 1.0, dt, variant)
        resp[k] = gust[0]
    return np.fft.rfftfreq(n, dt), 2.0 * dt * np.abs(np.fft.rfft(resp, axis=0)) ** 2


def vk_psd(f, L, sigma, V, axis):
    """One-sided exact von Karman PSD (MIL-F-8785C), (m/s)^2/Hz, k2 = (1.339 2 pi f L / V)^2:
    u: sigma^2 (4 L / V) / (1 + k2)^(5/6); v, w: sigma^2 (2 L / V) (1 + 8/3 k2) / (1 + k2)^(11/6)."""
    k2 = (1.339 * 2.0 * np.pi * f * L / V) ** 2
    if axis == 0:
        return sigma**2 * 4.0 * L / V / (1.0 + k2) ** (5.0 / 6.0)
    return sigma**2 * 2.0 * L / V * (1.0 + 8.0 / 3.0 * k2) / (1.0 + k2) ** (11.0 / 6.0)


def vk_rational_psd(f, L, sigma, V, axis):
    """The rational approximation of the vonkarman variant (zeros/poles of the reference)."""
    zeros, poles = (rt.VK_U_ZEROS, rt.VK_U_POLES) if axis == 0 else (rt.VK_VW_ZEROS, rt.VK_VW_POLES)
    x = 2.0 * np.pi * f * L / V
    out = vk_psd(0.0 * f, L, sigma, V, axis)
    for z in zeros:
        out = out * (1.0 + (x / z) ** 2)
    for q in poles:
        out = out / (1.0 + (x / q) ** 2)
    return out


def simulate(h, V, dt, members, steps, burn, variants=("thesis", "milspec")):
    """Gusts (variant -> (3, members, steps)) of the variants on the same Philox normals."""
    seeds = np.arange(1, members + 1, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    hh, VV = np.full(members, h), np.full(members, V)
    state = {v: np.zeros((members, STATE_SIZE)) for v in variants}
    out = {v: np.empty((3, members, steps), dtype=np.float32) for v in state}
    for k in range(burn + steps):
        eta = turbulence_normals(seeds, k)
        for v in state:
            state[v], gust, _ = dryden_step(state[v], eta, hh, VV, 1.0, dt, v)
            if k >= burn:
                out[v][:, :, k - burn] = gust.T
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, default=1000.0, help="altitude, m")
    ap.add_argument("--V", type=float, default=250.0, help="forward airspeed, m/s")
    ap.add_argument("--dt", type=float, default=1.0 / 60.0, help="time step, s")
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=4096)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "figures" / "dryden_psd.png")
    ap.add_argument("--out-vk", type=Path, default=REPO / "docs" / "figures" / "vonkarman_psd.png")
    ap.add_argument("--which", choices=("both", "dryden", "vonkarman"), default="both")
    args = ap.parse_args(argv)

    p = [float(q[0]) for q in dryden_params(np.array([args.h]))[:6]]
    burn = int(10.0 * p[0] / args.V / args.dt) + 1
    if args.which in ("both", "vonkarman"):
        plot_vonkarman(args, p, burn)
    if args.which == "vonkarman":
        return
    gusts = simulate(args.h, args.V, args.dt, args.members, args.steps, burn)
    f_imp, psd_imp = impulse_psd("thesis", args.h, args.V, args.dt, 8 * burn + 4096)
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6), sharey=True)
    lims = []
    for axis, ax in enumerate(axs):
        L, sigma = p[axis], p[3 + axis]
        est = {}
        for v, g in gusts.items():
            f, P = scipy.signal.welch(g[axis], fs=1.0 / args.dt, nperseg=1024, detrend=False, axis=-1)
            est[v] = (P.mean(axis=0, dtype=np.float64), g[axis].std(dtype=np.float64) / sigma)
        f = f[1:]
        ax.loglog(f, mil_psd(f, L, sigma, args.V, axis), "k-", lw=2.0, label="MIL-F-8785C analytic")
        ax.loglog(
            f, est["milspec"][0][1:], "C0-", lw=1.0, label=f"milspec, Welch (std = {est['milspec'][1]:.3f} $\\sigma$)"
        )
        ax.loglog(
            f,
            est["thesis"][0][1:],
            "C3-",
            lw=1.0,
            label=f"thesis 5.39-5.48, Welch (std = {est['thesis'][1]:.3f} $\\sigma$)",
        )
        sel = (f_imp >= f[0]) & (f_imp <= f[-1])
        ax.loglog(f_imp[sel], psd_imp[sel, axis], "C3--", lw=1.0, label="printed filters, exact (impulse response)")
        ax.set_xlim(f[0], f[-1])
        q = np.searchsorted(f, 0.125 / args.dt)
        lims.append((1e-2 * est["thesis"][0][1:][q], 3.0 * mil_psd(0.0, L, sigma, args.V, axis)))
        ax.axvline(0.125 / args.dt, color="0.6", ls=":", lw=1.0)
        ax.set_title(f"{AXES[axis]}_g:  L = {L:.0f} m, $\\sigma$ = {sigma:.2f} m/s")
        ax.set_xlabel("frequency, Hz")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    axs[0].set_ylim(min(lo for lo, _ in lims), max(hi for _, hi in lims))
    axs[0].set_ylabel("one-sided PSD, (m/s)$^2$/Hz")
    fig.suptitle(
        f"Dryden gust PSDs at h = {args.h:.0f} m, V = {args.V:.0f} m/s, "
        f"dt = {args.dt:.4g} s ({args.members} members x {args.steps} steps; "
        f"dotted: a quarter of Nyquist)"
    )
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


def plot_vonkarman(args, p, burn):
    g = simulate(args.h, args.V, args.dt, args.members, args.steps, burn, ("vonkarman",))["vonkarman"]
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6), sharey=True)
    fs = 1.0 / args.dt
    n = np.arange(1, 4001)[:, None]
    for axis, ax in enumerate(axs):
        L, sigma = p[axis], p[3 + axis]
        f, P = scipy.signal.welch(g[axis], fs=fs, nperseg=1024, detrend=False, axis=-1)
        f, P = f[1:], P.mean(axis=0, dtype=np.float64)[1:]
        std = g[axis].std(dtype=np.float64) / sigma
        aliased = (
            vk_psd(f, L, sigma, args.V, axis)
            + vk_psd(n * fs + f, L, sigma, args.V, axis).sum(0)
            + vk_psd(n * fs - f, L, sigma, args.V, axis).sum(0)
        )
        ax.loglog(f, vk_psd(f, L, sigma, args.V, axis), "k-", lw=2.0, label="von Karman, exact (MIL-F-8785C)")
        ax.loglog(f, aliased, "k--", lw=1.0, label="exact, aliased at 1/dt")
        ax.loglog(
            f,
            vk_rational_psd(f, L, sigma, args.V, axis),
            "C1:",
            lw=1.5,
            label="rational approximation (3 zeros, 4 poles)",
        )
        ax.loglog(f, P, "C2-", lw=1.0, label=f"vonkarman, Welch (std = {std:.3f} $\\sigma$)")
        ax.axvline(0.125 / args.dt, color="0.6", ls=":", lw=1.0)
        ax.set_xlim(f[0], f[-1])
        ax.set_title(f"{AXES[axis]}_g:  L = {L:.0f} m, $\\sigma$ = {sigma:.2f} m/s")
        ax.set_xlabel("frequency, Hz")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    axs[0].set_ylabel("one-sided PSD, (m/s)$^2$/Hz")
    fig.suptitle(
        f"von Karman gust PSDs at h = {args.h:.0f} m, V = {args.V:.0f} m/s, "
        f"dt = {args.dt:.4g} s ({args.members} members x {args.steps} steps; "
        f"dotted: a quarter of Nyquist)"
    )
    fig.tight_layout()
    args.out_vk.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out_vk, dpi=110)
    print(f"wrote {args.out_vk}")


if __name__ == "__main__":
    main()
