"""Order of accuracy of the three attitude schemes (docs/models/attitude.md figure).

A torque-free asymmetric brick (tests/data/brick.toml, inertias 1 : 3.3 : 3.8) tumbling at
(10, 20, -15) deg/s is flown 10 s on the numpy reference with dt = 1/30 ... 1/480 s under each
attitude scheme; the error is the largest body-rate difference from scipy's solve_ivp (DOP853,
rtol 1e-12) of Euler's equations and quaternion kinematics. Writes
docs/figures/attitude_convergence.png and prints the errors and the ratios per halving.

    python scripts/plot_attitude_convergence.py
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from taichi_launch import api  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BRICK = REPO / "tests" / "data" / "brick.toml"
I_B = np.array([3.0, 9.9, 11.4])
W0 = np.array([10.0, 20.0, -15.0])


def rate_error(scheme: str, dt: float, duration: float = 10.0) -> float:
    setup = api.make_setup(
        BRICK,
        None,
        n_members=1,
        duration=duration,
        dt=dt,
        decimation=1,
        turbulence="off",
        aero=False,
        omega_e=0.0,
        j2=0.0,
        h_m=300e3,
        ground_m=0.0,
        w0_deg_s=W0,
        w0_frame="body",
        earth_relative=False,
        attitude_scheme=scheme,
        history_members=[0],
    )
    h = api.run(setup, backend="numpy").history
    q = h[["q_w", "q_x", "q_y", "q_z"]].to_numpy()
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    w_B = np.einsum("nji,nj->ni", R, h[["w_x", "w_y", "w_z"]].to_numpy())
    t = h["t"].to_numpy()
    sol = solve_ivp(
        lambda _, w: -np.cross(w, I_B * w) / I_B,
        (0, t[-1]),
        np.radians(W0),
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t,
    )
    return float(np.max(np.abs(w_B - sol.y.T)))


def main() -> None:
    dts = [1 / 30, 1 / 60, 1 / 120, 1 / 240, 1 / 480]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for scheme, style in (("rk4", "o-"), ("improved", "s-"), ("previous", "^-")):
        err = [rate_error(scheme, dt) for dt in dts]
        ratios = [a / b for a, b in zip(err, err[1:])]
        print(scheme, " ".join(f"{e:.3g}" for e in err), "ratios", " ".join(f"{r:.1f}" for r in ratios))
        ax.loglog(dts, err, style, label=f"{scheme} (ratio per halving {ratios[1]:.1f})")
    ref = np.array(dts)
    ax.loglog(ref, 1e-4 * (ref / ref[0]), "k:", lw=0.8, label="slope 1")
    ax.loglog(ref, 1e-9 * (ref / ref[0]) ** 4, "k--", lw=0.8, label="slope 4")
    ax.set_xlabel("time step dt [s]")
    ax.set_ylabel("max body-rate error over 10 s [rad/s]")
    ax.set_title("Torque-free tumbling brick vs solve_ivp")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    out = REPO / "docs" / "figures" / "attitude_convergence.png"
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print("written", out)


if __name__ == "__main__":
    main()
