"""`--cpg matsuoka`: seed B's ring + CA-CMACs as the controller's source, six servos, the seven-link RedBot on the bus."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from common.config import ConfigError, ServoCalibration, load_config
from common.robot import BOOM_PITCH_DEG, SEVEN_LINK_SERVOS
from controller.cpgs import CPGS
from controller.matsuoka import seedb as sb
from controller.matsuoka.gaitplan import JOINTS
from controller.matsuoka.source import MatsuokaSource, servo_map, six_servos, train_source
from controller.runtime.core import ServoMapper

DT_S = 1e-3


@pytest.fixture(scope="module")
def source() -> MatsuokaSource:
    return train_source(DT_S)


def test_source_ticks_the_ring_through_the_trained_cmacs(source):
    model = source.model
    src = MatsuokaSource(model, DT_S)
    ref = sb.CmacGaitStepper(model)
    n = int(round(model.ring_period_s / DT_S)) + 200          # a full cycle and a bit
    got = np.stack([src.step() for _ in range(n)])
    assert got.shape == (n, 6) and src.joint_names == list(JOINTS) and src.ticks == n
    # the same ring integration and the same CMAC outputs as the seed B stepper, read from the level table
    assert np.array_equal(got, np.stack([ref.step(DT_S) for _ in range(n)]))
    # and the recorded cycle at the same times: equal apart from the ticks where a CMAC input sits on the other
    # side of a quantisation level than the interpolated recording (a level with an untrained cell jumps degrees)
    t = np.arange(1, n + 1) * DT_S
    rec = np.stack([model.cmac_angles_at(ti) for ti in t])
    err_deg = np.degrees(np.abs(got - rec))
    print(f"\nvs cmac_angles_at: rms {np.sqrt((err_deg ** 2).mean(axis=0)).round(3)} deg, "
          f"ticks > 0.5 deg {np.mean(err_deg.max(axis=1) > 0.5):.1%}, max {err_deg.max():.2f} deg")
    assert np.sqrt((err_deg ** 2).mean(axis=0)).max() < 0.5
    assert np.mean(err_deg.max(axis=1) > 0.5) < 0.02
    assert np.ptp(got, axis=0).min() > math.radians(10)          # every joint moves


def test_untrained_cells_are_counted_as_the_cmac_itself_counts_them(source):
    model = source.model
    src, ref = MatsuokaSource(model, DT_S), sb.CmacGaitStepper(model)
    hits = 0
    for _ in range(1000):
        src.step()
        ref.step(DT_S)
        inp = sb.cmac_inputs(ref.x[None], model.ring, model.cmac_input)[:, 0]
        hits += sum(c.predict(inp[j:j + 1])[1].untrained_cell_hits for j, c in enumerate(model.cmacs))
    rep = src.report()
    print(f"\nuntrained cell hits in 1000 ticks: {rep['untrained_cell_hits']} ({rep['ticks_with_untrained']} ticks)")
    assert rep["untrained_cell_hits"] == hits
    assert rep["out_of_range_ticks"] == 0 and rep["ticks"] == 1000


def test_pulses_go_through_the_servo_calibration_in_codec_order_and_are_clamped(source):
    servos = six_servos(load_config().servos)
    assert [s.name for s in servos] == list(SEVEN_LINK_SERVOS)
    smap = servo_map("boom")
    mapper = ServoMapper(JOINTS, smap, servos)
    src = MatsuokaSource(source.model, DT_S)
    angles = np.stack([src.step() for _ in range(2000)])
    pulses = np.stack([mapper.pulses_us(mapper.angles_deg(a)) for a in angles])
    lo, hi = np.array([s.min_us for s in servos]), np.array([s.max_us for s in servos])
    assert np.all((pulses >= lo) & (pulses <= hi))
    deg = np.degrees(angles)
    k = {n: i for i, n in enumerate(JOINTS)}
    # codec group order is the servo order; hip + boom pitch, knee as is, ankle sign flipped (plantar -> dorsi)
    assert pulses[:, 0] == pytest.approx(np.rint(1500 + 10 * (deg[:, k["left_hip"]] + BOOM_PITCH_DEG)))
    assert pulses[:, 3] == pytest.approx(np.rint(1500 + 10 * deg[:, k["right_knee"]]))
    assert pulses[:, 4] == pytest.approx(np.rint(1500 - 10 * deg[:, k["left_ankle"]]))
    # a narrow ankle calibration clamps the pulses, and the start-up limits report says how often
    narrow = [s if "ankle" not in s.name else ServoCalibration(name=s.name, min_us=1300.0, max_us=1650.0)
              for s in servos]
    nm = ServoMapper(JOINTS, smap, narrow)
    p = np.stack([nm.pulses_us(nm.angles_deg(a)) for a in angles])
    assert p[:, 4:].max() == 1650.0 and p[:, 4:].min() < 1650.0      # dorsiflexion 5..30 deg = 1550..1800 us
    lim = source.limits(smap, narrow)
    assert lim["left_ankle"]["clamped_samples"] > 0 and lim["left_hip"]["clamped_samples"] == 0
    assert all(v["outside_joint_range_samples"] == 0 for v in source.limits(smap, servos).values())


def test_mapping_follows_the_root_and_the_plant_servo_order():
    """(The robot constants themselves are checked against the MJCF in tests/test_robot.py.)"""
    from plant.mujoco_plant import MujocoPlant

    assert servo_map("boom")["left_hip"].offset_deg == BOOM_PITCH_DEG
    assert servo_map("planar")["left_hip"].offset_deg == 0.0
    # the controller's six servos are the plant's, in the plant's order, for a config naming some of them
    cfg = load_config(overrides={"servos": [{"name": "right_knee", "centre_us": 1450.0}, {"name": "left_hip"}]})
    plant = MujocoPlant(ankles_driven=True, calibrations=cfg.servos)
    try:
        assert tuple(s.name for s in six_servos(cfg.servos)) == plant.servo_names
        assert six_servos(cfg.servos)[0].centre_us == 1450.0
    finally:
        plant.close()


@pytest.mark.integration
def test_cpg_config_key_and_bad_flags_are_refused():
    assert load_config().controller.cpg == "ifa"
    assert load_config(overrides={"controller.cpg": "matsuoka"}).controller.cpg == "matsuoka"
    with pytest.raises(ConfigError, match="controller.cpg"):      # the CPG registry owns the names
        CPGS.entry(load_config(overrides={"controller.cpg": "hopf"}).controller.cpg)
    for argv in (["controller", "--cpg", "matsuoka", "--params", "x.json"], ["run", "--cpg", "hopf"],
                 ["run", "--cpg", "matsuoka", "--params", "pyproject.toml"]):
        p = subprocess.run([sys.executable, "-m", "redbot_hil", *argv], capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, (argv, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and ("--params" in p.stderr or "--cpg" in p.stderr)


@pytest.mark.integration
def test_lockstep_run_drives_the_seven_link_redbot_over_zenoh(source, tmp_path):
    traj = tmp_path / "traj.npz"
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "run", "--cpg", "matsuoka", "--mode", "lockstep",
                        "--seconds", "5", "--json", "--trajectory", str(traj)],
                       capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    ctl, plant = r["roles"]["controller"]["report"], r["roles"]["plant"]["report"]
    print(f"\nseven-link on the boom, 5 s lock step: distance {r['distance_m']} m, fell {r['fell']}, "
          f"CMAC training {ctl['cpg']['train_s']} s")
    assert r["run"]["cpg"] == "matsuoka" and ctl["cpg"]["cpg"] == "matsuoka"
    assert r["frames_lost"] == 0 and r["watchdog_events"] == 0
    assert plant["commands"] == plant["applied"] == 250 and plant["rejected"] == 0
    assert {"SERVO_CMD_0", "SERVO_CMD_1", "SERVO_CMD_2"} <= set(r["streams"])   # six servos: three groups
    # it walks on the boom (lock step is deterministic): ~8 cm per step, as the seed's angles predict
    assert r["fell"] is False and r["distance_m"] > 0.15
    # the plant's ankles follow the commanded ankle angles (command k's pulses, inverted through the calibration)
    d = np.load(traj)
    seq, qpos = d["seq"], d["qpos"]
    servos = six_servos(load_config().servos)
    mapper = ServoMapper(JOINTS, servo_map("boom"), servos)
    src = MatsuokaSource(source.model, DT_S)
    cmd_deg = []
    for _ in range(int(seq.max()) + 1):
        for _ in range(20):                                       # 1 kHz ticks, 50 Hz commands
            a = src.step()
        cmd_deg.append((mapper.pulses_us(mapper.angles_deg(a)) - 1500.0) / 10.0)
    cmd_deg = np.array(cmd_deg)[seq]
    import mujoco

    from plant.model import Variant, load_model

    m = load_model(Variant(ankles_driven=True))
    for k, name in ((4, "left_ankle"), (5, "right_ankle")):
        col = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]
        actual = np.degrees(qpos[1:, col])[50:]                    # one command of servo lag; after the first second
        want = cmd_deg[:-1, k][50:]
        err = actual - want
        print(f"{name}: rms {np.sqrt(np.mean(err ** 2)):.2f} deg, max {np.abs(err).max():.2f} deg, "
              f"commanded {want.min():.1f}..{want.max():.1f} deg")
        assert np.ptp(want) > 15.0
        assert np.sqrt(np.mean(err ** 2)) < 2.0 and np.abs(err).max() < 5.0
