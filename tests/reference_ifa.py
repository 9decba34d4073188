"""An independent reference integrator for evolved parameter files: plain forward Euler at 10 us.

Written from ../shared/docs/SEED-NOTES.md (section 1.2, the seed A neuron; section 3.4, the fitness
measurements) and the project's documented choices (docs/reproduction.md), sharing no code with
controller/spiking/ifa.py (nor with its fitness, bursts or stepper modules): a parameter file (JSON) goes in,
the figures `evolve` reports come out. Per neuron i:

    v' = sum_j w_ji s_j + a - b v + g (d - v)           (held at c for t_ref after each spike)
    g' = -g / tau,  s' = -s / tau_s
    v > v_thresh (and not refractory): spike; v <- c, g <- g + ginc, s <- s + 1
    more than t_reset since the neuron's last spike: g <- 0
    joint angle = offset + sum_k gain_k * r_k,  r_k = sum over spikes of exp(-(t - t_spike) / tau_lp) / tau_lp

Every step: inputs from the traces at the step's start, then each neuron's forward-Euler update, then spikes.
A spike's time is interpolated linearly between the two values of v around the threshold (Hansel et al.
1998, Neural Comput. 10:467), and its jumps of g and s are decayed from that time to the step's end; a neuron
whose refractory period ends inside a step integrates only the rest of the step. Without the interpolation
(a spike stamped at the step's end) forward Euler needs steps of a few microseconds before the profile MSEs
of these networks settle.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

DT_S = 1e-5
N_PROFILE = 67          # seed A: 67 samples per period
GAP_FRACTION = 0.25     # a burst ends at a silence of a quarter of the target period
KNEE_MIN_SPIKES = 3     # a knee burst has at least three spikes (docs/reproduction.md)


@numba.njit(cache=True)
def _euler(a, b, ginc, d, tau, vth, c, v0, t_reset, t_ref, tau_s, pre, post, w, n_steps, dt):
    n = a.size
    v = v0.copy()
    g = np.zeros(n)
    s = np.zeros(n)
    last = np.full(n, -1e30)
    inp = np.zeros(n)
    out_i = []
    out_t = []
    v_old = v.copy()
    for k in range(n_steps):
        t = k * dt
        t1 = t + dt
        inp[:] = 0.0
        for e in range(pre.size):
            inp[post[e]] += w[e] * s[pre[e]]
        for i in range(n):
            if t - last[i] > t_reset:
                g[i] = 0.0
            free = t1 - max(t, last[i] + t_ref)   # the part of the step after the refractory period
            v_old[i] = v[i]
            if free > 0.0:
                v[i] += free * (inp[i] + a[i] - b[i] * v[i] + g[i] * (d[i] - v[i]))
            g[i] -= dt * g[i] / tau[i]
            s[i] -= dt * s[i] / tau_s
        for i in range(n):
            if v[i] > vth[i] and t1 > last[i] + t_ref:
                start = max(t, last[i] + t_ref)
                ts = start + (t1 - start) * (vth[i] - v_old[i]) / (v[i] - v_old[i]) if v_old[i] < vth[i] else start
                v[i] = c
                g[i] += ginc[i] * np.exp(-(t1 - ts) / tau[i])
                s[i] += np.exp(-(t1 - ts) / tau_s)
                last[i] = ts
                out_i.append(i)
                out_t.append(ts)
    return np.array(out_i), np.array(out_t)


@dataclass
class Network:
    """What a parameter file says, read directly from its JSON."""

    neurons: list[str]
    arrays: dict
    pre: np.ndarray
    post: np.ndarray
    w: np.ndarray
    joints: dict            # joint name -> (offset deg, lpf tau s, [(neuron index, gain)])
    roles: dict
    t_reset: float
    t_ref: float
    tau_s: float
    target: dict
    achieved: dict


def read(path: str | Path) -> Network:
    d = json.loads(Path(path).read_text())
    topo, genes = d["topology"], d["genes"]
    assert isinstance(topo, dict), "the reference reads self-contained files (an inline topology)"
    neurons = list(topo["neurons"])
    col = {n: k for k, n in enumerate(neurons)}
    arrays = {p: np.array([genes[f"{topo['neurons'][n]['group']}.{p}"] for n in neurons], dtype=np.float64)
              for p in ("a", "b", "ginc", "d", "tau", "v_thresh")}
    # the physical constraints the project documents (controller/spiking/network.py): |b|, |ginc|, tau >= 1 ms
    arrays["b"], arrays["ginc"] = np.abs(arrays["b"]), np.abs(arrays["ginc"])
    arrays["tau"] = np.maximum(np.abs(arrays["tau"]), 1e-3)
    arrays["v_thresh"] = np.maximum(arrays["v_thresh"], 1e-3)
    arrays["v0"] = np.array([float(topo["neurons"][n].get("v0", 0.0)) for n in neurons])
    edges = topo["edges"]
    joints = {}
    for name, j in topo["joints"].items():
        joints[name] = (genes[f"offset.{j['offset']}"], j.get("lpf_tau_s", 0.05),
                        [(col[n], genes[f"gain.{gname}"]) for n, gname in j["terms"]])
    return Network(neurons, arrays, np.array([col[e[0]] for e in edges], dtype=np.int64),
                   np.array([col[e[1]] for e in edges], dtype=np.int64),
                   np.array([genes[f"w.{e[2]}"] for e in edges], dtype=np.float64), joints, topo["roles"],
                   d["t_reset_s"], d.get("t_ref_s", 0.0), d["tau_s"], d["target"], d["achieved"])


def simulate(net: Network, duration_s: float, dt_s: float = DT_S) -> list[np.ndarray]:
    """Spike trains (s) of every neuron."""
    a = net.arrays
    idx, t = _euler(a["a"], a["b"], a["ginc"], a["d"], a["tau"], a["v_thresh"], 0.0, a["v0"], net.t_reset,
                    net.t_ref, net.tau_s, net.pre, net.post, net.w, int(round(duration_s / dt_s)), dt_s)
    return [t[idx == i] for i in range(len(net.neurons))]


def bursts(train: np.ndarray, gap_s: float, t_from_s: float, t_end_s: float, min_spikes: int = 2):
    """(onsets, ends) of the complete bursts (runs of ISIs < gap) with onset >= t_from_s."""
    if train.size == 0:
        return np.zeros(0), np.zeros(0)
    cut = np.nonzero(np.diff(train) >= gap_s)[0]
    first, last = np.r_[0, cut + 1], np.r_[cut, train.size - 1]
    ok = (train[first] >= t_from_s) & (last - first + 1 >= min_spikes)
    if t_end_s - train[-1] < gap_s:
        ok[-1] = False
    return train[first][ok], train[last][ok]


def lpf(train: np.ndarray, ts: np.ndarray, tau_s: float) -> np.ndarray:
    """The unit-area exponential filter of a spike train at the times ts."""
    dtm = ts[:, None] - train[None, :]
    return np.where(dtm >= 0, np.exp(-np.maximum(dtm, 0.0) / tau_s) / tau_s, 0.0).sum(axis=1)


def reference_curve(profile: str, n: int = N_PROFILE) -> tuple[np.ndarray, np.ndarray]:
    """(hip, knee) of a gait CSV at cycle fractions k / n (periodic linear interpolation)."""
    path = Path(__file__).resolve().parents[1] / "controller" / "data" / "human_gait_sagittal.csv" \
        if profile == "human" else Path(profile)
    rows = np.genfromtxt(path, delimiter=",", names=True)
    pct = rows["gait_cycle_percent"]
    hip, knee = rows["hip_flexion_deg"], rows["knee_flexion_deg"]
    if pct[0] <= 0.0 and pct[-1] >= 100.0:
        pct, hip, knee = pct[:-1], hip[:-1], knee[:-1]
    x = np.arange(n) * 100.0 / n
    return np.interp(x, pct, hip, period=100.0), np.interp(x, pct, knee, period=100.0)


def figures(path: str | Path, dt_s: float = DT_S) -> dict:
    """frequency_hz, phase_deg and (with a profile) mse_hip_deg2, mse_knee_deg2 of a parameter file."""
    net = read(path)
    T = 1.0 / net.target["frequency_hz"]
    duration, t_from = 6.0 * T, 2.0 * T   # the scored window: 2 periods discarded, 3 scored, 1 more
    trains = simulate(net, duration, dt_s)
    col = {n: k for k, n in enumerate(net.neurons)}
    hip, knee = trains[col[net.roles["hip_left"]]], trains[col[net.roles["knee_left"]]]
    on1, _ = bursts(hip, GAP_FRACTION * T, t_from, duration)
    out = {"frequency_hz": 1.0 / np.diff(on1).mean() if on1.size > 1 else float("nan")}
    period = 1.0 / out["frequency_hz"]
    on3, _ = bursts(knee, GAP_FRACTION * T, t_from - T, duration, KNEE_MIN_SPIKES)
    lags = []
    for o in on1:
        near = on3[(on3 >= o - period / 2) & (on3 < o + period / 2)]
        lags.append(near[0] - o if near.size == 1 else np.nan)
    out["phase_deg"] = float(np.mean(lags) / period * 360.0)
    profile = net.target.get("profile")
    if profile:
        starts = on1[on1 + period <= duration][:3]
        ts = (starts[:, None] + period * np.arange(N_PROFILE)[None, :] / N_PROFILE).ravel()
        shift = int(net.target["profile_shift_samples"])
        refs = {"hip": np.array(net.target["profile_hip_deg"]), "knee": np.array(net.target["profile_knee_deg"])}
        for key, joint in (("hip", "left_hip"), ("knee", "left_knee")):
            offset, tau_lp, terms = net.joints[joint]
            angle = offset + sum(gain * lpf(trains[i], ts, tau_lp) for i, gain in terms)
            angle = angle.reshape(starts.size, N_PROFILE).mean(axis=0)
            out[f"mse_{key}_deg2"] = float(np.mean((np.roll(refs[key], -shift) - angle) ** 2))
    return out
