"""PNG figures in the spirit of seed A: Fig. 3 (frequency), Fig. 5 (phase at 1 Hz), Fig. 6 (45 deg across
frequencies), Fig. 7b (human vs pre- vs post-evolution hip and knee). Matplotlib, Agg backend."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.spiking import fitness as fit  # noqa: E402
from controller.spiking import stages  # noqa: E402


def fig_frequency(rows: list[dict], path: Path) -> None:
    f = np.array([r["target_hz"] for r in rows])
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(f, f, "k-", lw=1, label="ideal")
    ax.plot(f, [r["frequency_paper_hz"] for r in rows], "o", mfc="none", label="seed A formula 1/(pw1+pw2)")
    ax.plot(f, [r["frequency_hz"] for r in rows], "x", label="measured (CPG1 onset interval)")
    ax.set(xlabel="desired frequency (Hz)", ylabel="actual frequency (Hz)", title="Fig. 3: frequency stage")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_phase(rows: list[dict], path: Path, freq_hz: float) -> None:
    p = np.array([r["target_deg"] for r in rows])
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(p, p, "k-", lw=1, label="desired phase")
    ax.plot(p, [r["phase_deg"] for r in rows], "o", mfc="none", label="actual phase")
    ax.set(xlabel="desired hip-to-knee phase (deg)", ylabel="actual phase (deg)",
           title=f"Fig. 5: gait stage at {freq_hz:g} Hz")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_phase_across_frequencies(rows: list[dict], path: Path, phase_deg: float) -> None:
    f = np.array([r["target_hz"] for r in rows])
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.axhline(phase_deg, color="k", lw=1, label="desired phase")
    ax.plot(f, [r["phase_deg"] for r in rows], "o", mfc="none", label="actual phase")
    ax.set(xlabel="frequency (Hz)", ylabel="hip-to-knee phase (deg)", ylim=(phase_deg - 2, phase_deg + 2),
           title=f"Fig. 6: {phase_deg:g} deg at every frequency")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def profiles(res, profile, topology: str = "redbot") -> dict:
    """One period of human, pre- and post-evolution hip and knee (deg), aligned at the evolved shift."""
    from controller.spiking.network import Network, load_topology

    net = Network(load_topology(topology))
    t = res.params.target
    ev = stages.StagedEvolution(net, t["frequency_hz"], t["phase_deg"])
    shift = res.profile["shift"]
    hip_ref, knee_ref = profile.resample(fit.N_PROFILE)
    out = {"time_s": np.arange(fit.N_PROFILE) / fit.N_PROFILE * ev.period_s,
           "human_hip": np.roll(hip_ref, -shift), "human_knee": np.roll(knee_ref, -shift)}
    for joint, ref, key in (("left_hip", hip_ref, "hip"), ("left_knee", knee_ref, "knee")):
        post, _ = ev.joint_profile(res.params.genes, joint)
        rates, _ = ev.joint_terms(res.profile["pre_genes"], joint)
        mse, coefs = fit.fit_gains(rates[0], ref, shifts=[shift])   # pre-evolution network, its best gains
        out[f"post_{key}"] = post[0]
        out[f"pre_{key}"] = coefs[0, -1] + coefs[0, :-1] @ np.nan_to_num(rates[0])
    return out


def fig_profiles(prof: dict, path: Path, freq_hz: float) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    for ax, key, name in ((axes[0], "hip", "hip flexion (deg)"), (axes[1], "knee", "knee flexion (deg)")):
        t = prof["time_s"]
        human, pre, post = prof[f"human_{key}"], prof[f"pre_{key}"], prof[f"post_{key}"]
        ax.plot(t, human, "k-", lw=2, label="human (Fukuchi et al. 2018)")
        ax.plot(t, pre, "r--", label=f"pre-evolution (MSE {np.mean((pre - human) ** 2):.1f})")
        ax.plot(t, post, "b-", label=f"post-evolution (MSE {np.mean((post - human) ** 2):.1f})")
        ax.set(xlabel="time in period (s)", ylabel=name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 7b: joint profiles at {freq_hz:g} Hz (MSE in deg$^2$, n = {fit.N_PROFILE})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_all(out_dir: Path, res, profile, seed: int = 0, topology: str = "redbot", phase_deg: float = 45.0,
              progress: bool = False, period_term: bool = False) -> dict:
    """Run the sweeps, write the PNGs and sweeps.json into out_dir; return {figure: path}."""
    out_dir = Path(out_dir)
    if progress:
        import sys

        print("running the frequency sweep (13 targets) and the 1 Hz phase sweep for the figures...",
              file=sys.stderr)
    freq_rows = stages.sweep_frequencies(phase_deg=phase_deg, seed=seed, topology=topology, period_term=period_term)
    phase_rows = stages.sweep_phases(1.0, seed=seed, topology=topology, period_term=period_term)
    written = {}
    for name, fn in (("fig3_frequency.png", lambda p: fig_frequency(freq_rows, p)),
                     ("fig5_phase_1hz.png", lambda p: fig_phase(phase_rows, p, 1.0)),
                     ("fig6_phase_across_freq.png", lambda p: fig_phase_across_frequencies(freq_rows, p, phase_deg))):
        fn(out_dir / name)
        written[name.split("_")[0]] = str(out_dir / name)
    sweeps = {"frequency_sweep": freq_rows, "phase_sweep_1hz": phase_rows}
    if profile is not None and res.profile is not None:
        prof = profiles(res, profile, topology)
        fig_profiles(prof, out_dir / "fig7b_profiles.png", res.params.target["frequency_hz"])
        written["fig7b"] = str(out_dir / "fig7b_profiles.png")
        sweeps["profile"] = {k: np.asarray(v).tolist() for k, v in prof.items()}
    (out_dir / "sweeps.json").write_text(json.dumps(sweeps, indent=1))
    written["data"] = str(out_dir / "sweeps.json")
    return written
