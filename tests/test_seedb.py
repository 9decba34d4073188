"""Seed B pipeline (B6 on the ring, B7) and `redbot-hil seedb` (--json keys, --plot files, bad input exit 2)."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from common.config import ServoCalibration
from controller.matsuoka import cmac as cm
from controller.matsuoka.gaitplan import JOINTS
from controller.matsuoka.seedb import N_CYCLE, CmacGaitStepper, SeedBConfig, SeedBError, run
from redbot_hil.cli import main

JSON_KEYS = ("equilibrium_class", "limit_cycle_period_s", "ring_phase_lags_deg", "zmp_margin_planned_m",
             "zmp_raw_worst_planned_m", "cmac_test_rmse_deg", "cacmac_epochs_to_1deg", "cmac_epochs_to_1deg",
             "zmp_margin_learned_m", "cmac_untrained")


@pytest.fixture(scope="module")
def result():
    return run(SeedBConfig())


def test_b6_cacmac_maps_ring_to_plan(result):
    s = result.summary()
    print("\nCA-CMAC test RMSE (deg):", {k: round(v, 3) for k, v in s["cmac_test_rmse_deg"].items()},
          f"epochs to 1 deg CA {s['cacmac_epochs_to_1deg']} vs CMAC {s['cmac_epochs_to_1deg']}")
    for j in JOINTS:
        assert s["cmac_test_rmse_deg"][j] < 1.0 or s["cmac_test_rmse_pct_of_range"][j] < 2.0
        assert s["cmac_untrained"][j]["samples_all_untrained"] == 0
    assert s["cacmac_epochs_to_1deg"] is not None and s["cmac_epochs_to_1deg"] is not None
    assert s["cacmac_epochs_to_1deg"] < s["cmac_epochs_to_1deg"]
    # the targets are the planned cycle and the test inputs are the ring's second cycle
    assert result.ca_test_rad.shape == (6, N_CYCLE) and result.model.ring_inputs.shape == (6, 2 * N_CYCLE, 2)
    rmse = [math.degrees(cm.rmse(result.ca_test_rad[j], result.planned.angles_rad[j])) for j in range(6)]
    assert rmse == pytest.approx(list(s["cmac_test_rmse_deg"].values()))


def test_seed_literal_input_is_reported_and_worse(result):
    s = result.summary()
    other = s["with_cmac_input_output"]
    print("\n(y, dy/dt) input test RMSE (deg):", {k: round(v, 2) for k, v in other["cmac_test_rmse_deg"].items()})
    assert max(other["cmac_test_rmse_deg"].values()) > max(s["cmac_test_rmse_deg"].values())


def test_b7_rebuilt_gait_keeps_zmp_inside(result):
    s = result.summary()
    print(f"\nlearned ZMP margin {s['zmp_margin_learned_m'] * 100:.2f} cm ({s['zmp_convention']}), "
          f"raw worst {s['zmp_raw_worst_learned_m'] * 100:.2f} cm, unfiltered {s['zmp_margin_learned_unfiltered_m']:.2f} m")
    assert s["zmp_margin_planned_m"] >= 0.0
    assert s["zmp_margin_learned_m"] >= 0.0
    # the rebuilt gait is the CMAC's: its feet follow the plan to within 2 cm, not exactly
    d = np.abs(result.learned.ankle_xz - result.planned.ankle_xz).max()
    assert 1e-6 < d < 0.02


def test_per_tick_api_follows_the_recorded_cycle_and_plan(result):
    model = result.model
    stepper = CmacGaitStepper(model)
    dt = model.ring_period_s / N_CYCLE
    got = np.stack([stepper.step(dt) for _ in range(N_CYCLE)], axis=1)      # angles at t = dt .. T
    t = np.arange(1, N_CYCLE + 1) * dt
    rec = np.stack([model.cmac_angles_at(ti) for ti in t], axis=1)
    assert np.degrees(np.abs(got - rec)).max() < 0.5
    plan = np.stack([model.planned_angles_at(ti) for ti in t * model.gait.cycle_s / model.ring_period_s], axis=1)
    assert np.degrees(np.sqrt(np.mean((got - plan) ** 2, axis=1))).max() < 1.0
    cals = [ServoCalibration(name=n, us_per_deg=10.0) for n in JOINTS]
    pulses = model.planned_pulses(0.5, cals)
    assert pulses == pytest.approx(1500.0 + 10.0 * np.degrees(model.planned_angles_at(0.5)))
    with pytest.raises(SeedBError, match="6 servo calibrations"):
        model.cmac_pulses(0.5, cals[:4])


@pytest.mark.integration   # the whole pipeline and its figure sweeps, end to end
def test_plots_written(result, tmp_path):
    from controller.matsuoka.cli import write_plots

    paths = write_plots(result, tmp_path)
    names = {p.name for p in paths}
    assert {"seedb_fig2_phase_portrait.png", "seedb_fig4_ring_outputs.png", "seedb_fig8_trajectories.png",
            "seedb_fig9_planned_stick_zmp.png", "seedb_fig10_cmac_fit.png",
            "seedb_fig11_learned_stick_zmp.png"} <= names
    assert all(p.stat().st_size > 10_000 for p in paths)


@pytest.mark.integration
def test_cli_json(capsys):
    rc = main(["seedb", "--json", "--grid", "3", "--refine", "3", "--epochs", "8"])
    text = capsys.readouterr().out
    assert rc == 0 and len(text.splitlines()) == 1                   # --json: one line, as everywhere
    out = json.loads(text)
    assert "metres outside" in out["notes"]["zmp_margin_learned_unfiltered_m"]
    for k in JSON_KEYS:
        assert k in out, k
    assert set(out["cmac_test_rmse_deg"]) == set(JOINTS)
    assert out["equilibrium_class"] == "unstable focus"
    assert abs(out["ring_phase_lags_deg"]["right_hip"] - 180.0) < 10.0
    assert out["epochs"] == 8 and len(out["cacmac_train_rmse_deg_by_epoch"]) == 8


@pytest.mark.integration
@pytest.mark.parametrize("argv, words", [
    (["--osc", "w=3.6"], ["saddle", "does not oscillate"]),
    (["--osc", "w=1.0"], ["stable focus", "dies out"]),
    (["--osc", "gamma=1"], ["--osc", "unknown key 'gamma'", "tau_s"]),
    (["--gait", "hhmin_m=0.95", "--gait", "hhmax_m=0.97", "--grid", "3", "--refine", "0"], ["knee", "t = "]),
    (["--epochs", "0"], ["epochs"]),
    (["--seed", "-1"], ["seed"]),
])
def test_cli_bad_input_exit_2(capsys, argv, words):
    assert main(["seedb", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    for w in words:
        assert w in err


@pytest.mark.integration
def test_cli_entry_point_bad_input_is_one_line():
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "seedb", "--osc", "w=abc"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == ["redbot-hil seedb: error: --osc w='abc': not a number"]
