"""PNG figures of seed B's oscillator part for `seedb --plot`: the phase portrait (seed Fig. 2) and the six ring
outputs (Fig. 4). Matplotlib, Agg backend; pure apart from writing the file.

Public API:
    fig_phase_portrait(path, p=None, n_starts=4, seed=0, duration_s=None) -> Path
    fig_ring_outputs(path, t_s=None, y=None, rp=None, periods=3.0) -> Path   (simulates when t_s/y are not given)
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from controller.matsuoka import oscillator as mk  # noqa: E402
from controller.matsuoka import ring as rg  # noqa: E402
from controller.matsuoka import stability as st  # noqa: E402


def fig_phase_portrait(path: Path | str, p: mk.MatsuokaParams | None = None, n_starts: int = 4, seed: int = 0,
                       duration_s: float | None = None) -> Path:
    """Trajectories from a start next to the equilibrium (spirals out of the unstable focus) and from seeded starts
    (settle onto the cycle) in the (x1, x2) = (u_f, v_f) plane and in the anti-phase plane (x1 - x3, x2 - x4), where
    the unstable focus lives; the limit cycle in bold."""
    p = mk.MatsuokaParams() if p is None else p
    path = Path(path)
    a = st.analyse(p)
    lc = st.find_limit_cycle(p)
    duration_s = 4.0 * lc.period_s if duration_s is None else duration_s
    starts = np.vstack([a.x_star + np.array([1e-2, 0.0, -1e-2, 0.0]),
                        mk.random_states(n_starts, seed, scale=2.0)])
    dt = st.default_dt_s(p)
    _, xs = mk.simulate(p, starts, duration_s, dt)
    _, cyc = mk.simulate(p, lc.x_section, lc.period_s, dt)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
    anti = lambda z: np.stack([z[..., 0] - z[..., 2], z[..., 1] - z[..., 3]], axis=-1)  # noqa: E731
    planes = ((lambda z: z[..., :2], "$x_1 = u_f$", "$x_2 = v_f$"),
              (anti, "$x_1 - x_3 = u_f - u_e$", "$x_2 - x_4 = v_f - v_e$"))
    colours = ["C3"] + list(plt.cm.viridis(np.linspace(0.1, 0.9, starts.shape[0] - 1)))
    for ax, (proj, xl, yl) in zip(axes, planes):
        pts, s0, c0, e0 = proj(xs), proj(starts), proj(cyc), proj(a.x_star)
        ax.plot(c0[:, 0], c0[:, 1], "k-", lw=3.0, label=f"limit cycle, T = {lc.period_s:.3f} s")
        for k in range(starts.shape[0]):
            label = "start near equilibrium" if k == 0 else ("seeded random starts" if k == 1 else None)
            ax.plot(pts[:, k, 0], pts[:, k, 1], lw=0.8, color=colours[k], label=label)
            ax.plot(s0[k, 0], s0[k, 1], "o", ms=3, color=colours[k])
        ax.plot(e0[0], e0[1], "r*", ms=10, label=f"equilibrium: {a.kind}")
        ax.set(xlabel=xl, ylabel=yl)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    mu = np.abs(lc.floquet_multipliers[0])
    fig.suptitle(f"Fig. 2: phase portrait, f = {p.output}, w = {p.w:g}, beta = {p.beta:g}, u0 = {p.u0:g}; "
                 f"largest non-trivial Floquet |mu| = {mu:.3g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_ring_outputs(path: Path | str, t_s: np.ndarray | None = None, y: np.ndarray | None = None,
                     rp: rg.RingParams | None = None, periods: float = 3.0) -> Path:
    """The six joint outputs (rows in JOINTS order) stacked, with the measured lags behind LH in the labels."""
    path = Path(path)
    if (t_s is None) != (y is None):
        raise ValueError("t_s and y: give both or neither")
    if t_s is None:
        rp = rg.RingParams() if rp is None else rp
        dt = st.default_dt_s(rp.osc)
        t_s, y, _ = rg.ring_outputs(rp, periods * mk.DEFAULT_PERIOD_S * rp.osc.time_scale / rg.RING_TIME_SCALE,
                                    dt)
    y = np.asarray(y)
    if y.shape[0] != len(rg.JOINTS) or y.shape[1] != len(t_s):
        raise ValueError(f"y: shape {y.shape} must be ({len(rg.JOINTS)}, {len(t_s)})")
    lags, periods_s = rg.phase_lags_deg(t_s, y, ref=rg.JOINTS.index("LH"))
    fig, axes = plt.subplots(len(rg.JOINTS), 1, figsize=(8, 8), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, rg.JOINTS)):
        ax.plot(t_s, y[k], lw=1.2, color="C0" if name.startswith("L") else "C3")
        ax.set_ylabel(f"$y_{{{name}}}$")
        ax.text(1.01, 0.5, f"{lags[k]:.1f} deg", transform=ax.transAxes, fontsize=8, va="center")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time after the transient (s)")
    fig.suptitle(f"Fig. 4: six-CPG ring outputs (period {np.mean(periods_s):.3f} s; lag behind LH at right)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
