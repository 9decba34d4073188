"""PNG figures of seed B's gait part for `seedb --plot`: ankle and hip trajectories (seed Fig. 8), stick figure
with ZMP and support region for the planned (Fig. 9) and the CMAC-rebuilt gait (Fig. 11), CMAC fit vs plan
(Fig. 10) and the training curves. Matplotlib, Agg backend; pure apart from writing the files."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.matsuoka.gaitplan import JOINTS, Gait, foot_points  # noqa: E402
from controller.matsuoka.zmp import ZmpReport  # noqa: E402


def fig_trajectories(path: Path | str, gait: Gait) -> Path:
    """Ankle x, z and foot pitch of both feet and the hip x, z over one cycle (Fig. 8)."""
    t = gait.t_s
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    for j, (leg, style) in enumerate((("left", "-"), ("right", "--"))):
        ax[0, 0].plot(t, gait.ankle_xz[j, 0], style, label=f"{leg} ankle")
        ax[0, 1].plot(t, gait.ankle_xz[j, 1], style, label=f"{leg} ankle")
        ax[1, 0].plot(t, np.degrees(gait.foot_pitch_rad[j]), style, label=f"{leg} foot")
    ax[0, 0].plot(t, gait.hip_xz[0], "k", lw=1, label="hip")
    ax[1, 1].plot(t, gait.hip_xz[1], "k", label="hip")
    for a, lab in zip(ax.ravel(), ("x (m)", "ankle z (m)", "foot pitch (deg, + = toe down)", "hip z (m)")):
        a.set_ylabel(lab)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[1, 0].set_xlabel("t (s)")
    ax[1, 1].set_xlabel("t (s)")
    p = gait.params
    fig.suptitle(f"Planned ankle and hip trajectories (Huang splines; Ds = {p.ds_m} m, Tc = {p.tc_s} s, "
                 f"xed = {p.xed_m:.3f} m, xsd = {p.xsd_m:.3f} m)")
    fig.tight_layout()
    return _save(fig, path)


def fig_stick(path: Path | str, gait: Gait, zmp: ZmpReport, title: str, every: int = 12) -> Path:
    """Stick figure every `every` samples, and the ZMP against the support region over time (Figs. 9, 11)."""
    p = gait.params
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(11, 7), gridspec_kw={"height_ratios": [1.3, 1]})
    hx, hz = gait.hip_xz
    for i in range(0, gait.t_s.size, every):
        a0.plot([hx[i], hx[i]], [hz[i], hz[i] + p.ltr_m], color="0.3", lw=1)
        for j, color in enumerate(("tab:blue", "tab:red")):
            qh = gait.angles_rad[3 * j, i]
            kx, kz = hx[i] + p.lth_m * np.sin(qh), hz[i] - p.lth_m * np.cos(qh)
            ax_, az_ = gait.ankle_xz[j, 0, i], gait.ankle_xz[j, 1, i]
            heel_x, heel_z, toe_x, toe_z = foot_points(p, ax_, az_, gait.foot_pitch_rad[j, i])
            a0.plot([hx[i], kx, ax_], [hz[i], kz, az_], color=color, lw=0.9)
            a0.plot([heel_x, toe_x, ax_, heel_x], [heel_z, toe_z, az_, heel_z], color=color, lw=0.9)
    a0.axhline(0.0, color="k", lw=0.8)
    a0.plot(zmp.zmp_x_m, np.zeros_like(zmp.zmp_x_m), "g.", ms=2, label="ZMP")
    a0.set_aspect("equal")
    a0.set_xlabel("x (m)")
    a0.set_ylabel("z (m)")
    a0.legend(fontsize=8, loc="upper left")
    t = gait.t_s
    a1.fill_between(t, zmp.lo_m, zmp.hi_m, color="tab:orange", alpha=0.3, step="mid",
                    label=f"support region ({zmp.convention})")
    a1.plot(t, zmp.zmp_x_m, "g", label="ZMP x")
    skip = ~zmp.judged
    a1.plot(t[skip], zmp.zmp_x_m[skip], "k.", ms=3, label="not judged (contact switch guard)")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("x (m)")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=8, loc="upper left")
    a1.set_title(f"margin {zmp.margin_m * 100:.2f} cm ({zmp.convention}); raw worst {zmp.raw_worst_m * 100:.2f} cm "
                 f"at t = {zmp.raw_worst_t_s:.3f} s", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def fig_cmac_fit(path: Path | str, t_s: np.ndarray, planned_rad: np.ndarray, learned_rad: np.ndarray,
                 label: str = "CA-CMAC (test cycle)") -> Path:
    """Planned (dotted) and CMAC (solid) joint angles, six panels (Fig. 10)."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for j, a in enumerate(axes.T.ravel()):
        plan, got = np.degrees(planned_rad[j]), np.degrees(learned_rad[j])
        a.plot(t_s, plan, "k:", lw=2, label="planned")
        a.plot(t_s, got, "tab:blue", lw=1, label=label)
        err = float(np.sqrt(np.mean((plan - got) ** 2)))
        a.set_title(f"{JOINTS[j]}  (RMSE {err:.2f} deg)", fontsize=9)
        a.grid(alpha=0.3)
        a.set_ylabel("deg")
    for a in axes[1]:
        a.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("CMAC fit vs plan")
    fig.tight_layout()
    return _save(fig, path)


def fig_cmac_learning(path: Path | str, ca_rmse_deg: np.ndarray, conv_rmse_deg: np.ndarray, tol_deg: float = 1.0) -> Path:
    """Worst-joint training RMSE per epoch, CA-CMAC against conventional CMAC."""
    fig, a = plt.subplots(figsize=(6, 4))
    e = np.arange(1, len(ca_rmse_deg) + 1)
    a.semilogy(e, ca_rmse_deg, "o-", ms=3, label="CA-CMAC")
    a.semilogy(e, conv_rmse_deg, "s-", ms=3, label="conventional CMAC")
    a.axhline(tol_deg, color="k", lw=0.8, ls="--", label=f"{tol_deg:g} deg")
    a.set_xlabel("epoch")
    a.set_ylabel("training RMSE, worst joint (deg)")
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
