"""`redbot-hil seedb`: run the seed B pipeline (controller.matsuoka.seedb) and print its figures, optionally as JSON and PNGs."""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import fields, replace
from pathlib import Path

from common.errors import UsageError
from controller.matsuoka.choices import CMAC_INPUTS, CONVENTIONS

OSC_KEYS = ("tau_s", "tau_prime_s", "beta", "w", "u0", "output")
UNFILTERED_NOTE = ("the CA-CMAC angles without the harmonic filter: the CMAC output is piecewise constant, so "
                   "differentiating it twice gives accelerations of tens of m/s^2 and a ZMP metres outside the "
                   "foot; a figure of the method, not of the gait (--harmonics N keeps N harmonics, default 10)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `seedb` subcommand."""
    from common.roleargs import KeyValue, Number, OutputDir, add_command

    p = add_command(sub, "seedb", help="seed B: sine-output Matsuoka ring, CA-CMAC and the seven-link biped ZMP",
                    description="Oscillator analysis, six-CPG ring, Huang gait plan with xed/xsd grid search, "
                                "six CA-CMACs (301 train / 301 test ring samples), and the ZMP of the planned "
                                "and the CMAC-rebuilt gait.",
                    examples=["redbot-hil seedb", "redbot-hil seedb --json --plot out/",
                              "redbot-hil seedb --osc w=2.5 --gait ds_m=0.3"], func=run_seedb)
    p.add_argument("--json", action="store_true", help="print one JSON line with every figure on stdout")
    p.add_argument("--plot", metavar="DIR", type=OutputDir(), help="write the Fig. 2/4/8/9/10/11 PNGs into DIR")
    p.add_argument("--seed", type=Number(0, 2**32 - 1, integer=True), default=0, metavar="N",
                   help="ring start-state noise and limit-cycle start, 0..4294967295 (default 0)")
    p.add_argument("--epochs", type=Number(1, 10000, integer=True), default=30, metavar="N",
                   help="CMAC training epochs, 1..10000 (default 30)")
    p.add_argument("--grid", type=Number(2, 200, integer=True), default=25, metavar="N",
                   help="xed/xsd grid N x N, 2..200 (default 25)")
    p.add_argument("--refine", type=Number(0, 200, integer=True), default=9, metavar="N",
                   help="refinement grid N x N around the coarse optimum, 0..200, 0 = none (default 9)")
    p.add_argument("--convention", choices=CONVENTIONS, default="guarded", help="support-region convention (B5)")
    p.add_argument("--inertia", action="store_true", help="include the link inertia term in the ZMP")
    p.add_argument("--cmac-input", choices=tuple(CMAC_INPUTS), default="state",
                   help="CMAC input: 'state' (u_f - u_e and its rate, default) or 'output' (y and dy/dt, the seed's)")
    p.add_argument("--harmonics", type=Number(0, integer=True), default=10, metavar="N",
                   help="harmonics of the CMAC angles kept before the learned-gait ZMP, 0 = unfiltered (default 10)")
    p.add_argument("--osc", action="append", default=[], metavar="KEY=VALUE", type=KeyValue(OSC_KEYS),
                   help=f"oscillator parameter override, repeatable; KEY in {', '.join(OSC_KEYS)}")
    p.add_argument("--gait", action="append", default=[], metavar="KEY=VALUE", type=KeyValue(),
                   help="gait parameter override (controller.matsuoka.gaitplan.GaitParams field, e.g. ds_m=0.3), repeatable")


def _pairs(items: list[str], allowed: tuple[str, ...], flag: str) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in allowed:
            raise UsageError(f"{flag} {item!r}: expected KEY=VALUE with KEY one of {', '.join(allowed)}")
        if key in ("output", "hip_max_at"):
            out[key] = value.strip()
            continue
        try:
            v = float(value)
        except ValueError:
            raise UsageError(f"{flag} {key}={value!r}: not a number") from None
        if not math.isfinite(v):
            raise UsageError(f"{flag} {key}={value!r}: must be finite")
        out[key] = v
    return out


def build_config(args: argparse.Namespace):
    """SeedBConfig from the parsed arguments; bad values raise UsageError naming the option."""
    from controller.matsuoka import oscillator as mk
    from controller.matsuoka import ring as rg
    from controller.matsuoka.gaitplan import GaitParams
    from controller.matsuoka.seedb import SeedBConfig, SeedBError
    osc = _pairs(args.osc, OSC_KEYS, "--osc")
    gait_keys = tuple(f.name for f in fields(GaitParams))
    gait_kw = _pairs(args.gait, gait_keys, "--gait")
    try:
        gait = GaitParams(**gait_kw)
    except ValueError as e:
        raise UsageError(f"--gait: {e}") from None
    ring = None
    if osc:
        try:
            ring = rg.RingParams(osc=replace(rg.RingParams().osc, **osc))
        except (mk.MatsuokaParamsError, rg.RingParamsError) as e:
            raise UsageError(f"--osc {e}") from None
    try:
        return SeedBConfig(gait=gait, ring=ring, grid_n=args.grid, grid_refine=args.refine,
                           convention=args.convention, include_inertia=args.inertia, epochs=args.epochs,
                           cmac_input=args.cmac_input, learned_harmonics=args.harmonics, seed=args.seed)
    except SeedBError as e:
        raise UsageError(str(e)) from None


def run_seedb(args: argparse.Namespace) -> int:
    from controller.matsuoka.gaitplan import InfeasiblePlan
    from controller.matsuoka.seedb import SeedBError, run
    config = build_config(args)
    try:
        result = run(config)
    except (SeedBError, InfeasiblePlan) as e:
        raise UsageError(str(e)) from None
    summary = result.summary()
    summary["notes"] = {"zmp_margin_learned_unfiltered_m": UNFILTERED_NOTE}
    if args.plot:
        summary["plots"] = [str(p) for p in write_plots(result, Path(args.plot))]
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary)
    return 0


def write_plots(result, out: Path) -> list[Path]:
    """All seed B figures into `out`."""
    from controller.matsuoka import plots as sp
    from controller.matsuoka import plots_osc as so

    out.mkdir(parents=True, exist_ok=True)
    rp = result.model.ring
    tc = result.planned.t_s
    return [
        so.fig_phase_portrait(out / "seedb_fig2_phase_portrait.png", p=rp.osc, seed=result.config.seed),
        so.fig_ring_outputs(out / "seedb_fig4_ring_outputs.png", rp=rp),
        sp.fig_trajectories(out / "seedb_fig8_trajectories.png", result.planned),
        sp.fig_stick(out / "seedb_fig9_planned_stick_zmp.png", result.planned, result.zmp_planned,
                     "Fig. 9: planned gait, ZMP and support region"),
        sp.fig_cmac_fit(out / "seedb_fig10_cmac_fit.png", tc, result.planned.angles_rad, result.ca_test_rad),
        sp.fig_stick(out / "seedb_fig11_learned_stick_zmp.png", result.learned, result.zmp_learned,
                     f"Fig. 11: gait rebuilt from the CA-CMAC angles ({result.config.learned_harmonics} harmonics)"),
        sp.fig_cmac_learning(out / "seedb_cmac_learning.png",
                             result.summary()["cacmac_train_rmse_deg_by_epoch"],
                             result.summary()["cmac_train_rmse_deg_by_epoch"], result.config.tol_deg),
    ]


def _print_table(s: dict) -> None:
    rows = [
        ("equilibrium", s["equilibrium_class"]),
        ("limit cycle period (single oscillator)", f"{s['limit_cycle_period_s']:.4f} s"),
        ("ring period", f"{s['ring_period_s']:.4f} s"),
        ("ring lags behind LH", ", ".join(f"{k} {v:.1f}" for k, v in s["ring_phase_lags_deg"].items())),
        ("xed, xsd", f"{s['xed_m']:.4f} m, {s['xsd_m']:.4f} m"),
        (f"planned ZMP margin ({s['zmp_convention']})", f"{s['zmp_margin_planned_m'] * 100:.2f} cm "
                                                         f"(raw worst {s['zmp_raw_worst_planned_m'] * 100:.2f} cm)"),
        ("CA-CMAC test RMSE", ", ".join(f"{k} {v:.2f}" for k, v in s["cmac_test_rmse_deg"].items()) + " deg"),
        ("epochs to 1 deg (CA-CMAC / CMAC)", f"{s['cacmac_epochs_to_1deg']} / {s['cmac_epochs_to_1deg']}"),
        (f"learned ZMP margin ({s['zmp_convention']})", f"{s['zmp_margin_learned_m'] * 100:.2f} cm "
                                                         f"({s['learned_harmonics']} harmonics kept)"),
        ("learned ZMP margin, unfiltered", f"{s['zmp_margin_learned_unfiltered_m']:.1f} m (see below)"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    print(f"unfiltered: {UNFILTERED_NOTE}")
    for p in s.get("plots", []):
        print(f"wrote {p}")
