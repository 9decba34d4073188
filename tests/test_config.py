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
        ("plant.physics_dt_s=0.5", "plant.physics_dt_s"),
        ('transport.zenoh.connect=["127.0.0.1:7447"]', "transport.zenoh.connect"),
        ("controller.bogus=1", "controller.bogus"),
    ],
)
def test_bad_value_names_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert f"'{key}" in str(e.value)


@pytest.mark.parametrize("override, registry", [('transport.kind="serial"', "bus.transports:TRANSPORTS"),
                                                ('plant.kind="bullet"', "plant.plants:PLANTS"),
                                                ('controller.cpg="hopf"', "controller.cpgs:CPGS")])
def test_a_name_no_registry_has_is_refused_naming_the_key_and_the_names(override, registry):
    """The registries own the names of transports, plants and CPGs: an unknown one is a ConfigError there."""
    from common.registry import resolve

    reg = resolve(registry)
    cfg = load_config(None, [override])
    name = override.split("=")[1].strip('"')
    with pytest.raises(ConfigError) as e:
        reg.entry(name)
    assert f"'{reg.key}' = '{name}'" in str(e.value) and all(n in str(e.value) for n in reg.names())
    assert getattr(cfg.transport if reg.kind == "transport" else cfg.plant if reg.kind == "plant" else cfg.controller,
                   reg.key.rsplit(".", 1)[1]) == name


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
