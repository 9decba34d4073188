"""The shared config model: defaults are valid, bad values name key, value and what is allowed."""
from __future__ import annotations

import pytest

from common.config import ConfigError, load_config, parse_override


def test_defaults_are_embedded_loopback_peer_and_mujoco():
    cfg = load_config()
    assert cfg.transport.kind == "zenoh"
    assert cfg.transport.zenoh.mode == "peer"
    assert cfg.transport.zenoh.multicast_scouting is False
    assert cfg.plant.kind == "mujoco"
    assert [s.name for s in cfg.servos] == ["left_hip", "right_hip", "left_knee", "right_knee"]


def test_toml_file_and_overrides(tmp_path):
    p = tmp_path / "robot.toml"
    p.write_text('robot_id = 3\n[controller]\ntick_hz = 500.0\ncommand_hz = 50.0\n')
    cfg = load_config(p, ["controller.command_hz=100", 'transport.kind="can"'])
    assert cfg.robot_id == 3
    assert cfg.controller.tick_hz == 500.0
    assert cfg.controller.command_hz == 100.0
    assert cfg.transport.kind == "can"


@pytest.mark.parametrize(
    "override, key",
    [
        ("robot_id=99", "robot_id"),
        ("controller.tick_hz=-1", "controller.tick_hz"),
        ('transport.kind="serial"', "transport.kind"),
        ("plant.physics_dt_s=0.5", "plant.physics_dt_s"),
        ('transport.zenoh.connect=["127.0.0.1:7447"]', "transport.zenoh.connect"),
        ("controller.bogus=1", "controller.bogus"),
    ],
)
def test_bad_value_names_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert f"'{key}" in str(e.value)


def test_tick_must_be_multiple_of_command_rate():
    with pytest.raises(ConfigError, match="whole multiple"):
        load_config(None, ["controller.tick_hz=1000", "controller.command_hz=300"])


def test_servo_limits_checked():
    with pytest.raises(ConfigError, match="min_us"):
        load_config(None, {"servos": [{"name": "h", "min_us": 2000, "max_us": 1000}]})


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("robot_id = = 2")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_override_syntax():
    assert parse_override("a.b=2.5") == ("a.b", 2.5)
    assert parse_override("a=word") == ("a", "word")
    with pytest.raises(ConfigError):
        parse_override("novalue")
    with pytest.raises(ConfigError, match="finite"):
        parse_override("x=nan")
