"""The shared role flags map onto the one config model, flags winning over -o and the file."""
from __future__ import annotations

import argparse

import pytest

from bus.args import add_bus_args
from common.config import ConfigError
from common.roleargs import config_from_args


def _parse(argv):
    p = argparse.ArgumentParser()
    add_bus_args(p)
    return config_from_args(p.parse_args(argv))


def test_flags_override_file_and_dash_o(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("robot_id = 2\nmode = 'lockstep'\n")
    cfg = _parse(["--config", str(f), "-o", "robot_id=3", "--robot-id", "4",
                  "--listen", "tcp/127.0.0.1:7001", "--connect", "tcp/127.0.0.1:7002", "--connect", "tcp/127.0.0.1:7003"])
    assert cfg.robot_id == 4
    assert cfg.mode == "lockstep"
    assert cfg.transport.zenoh.listen == ("tcp/127.0.0.1:7001",)
    assert cfg.transport.zenoh.connect == ("tcp/127.0.0.1:7002", "tcp/127.0.0.1:7003")


def test_defaults_without_flags():
    cfg = _parse([])
    assert cfg.transport.kind == "zenoh" and cfg.transport.zenoh.listen == ()


def test_bad_override_is_a_config_error_and_a_bad_flag_an_argparse_error(capsys):
    with pytest.raises(ConfigError, match="robot_id"):
        _parse(["-o", "robot_id=0"])
    with pytest.raises(SystemExit) as e:
        _parse(["--robot-id", "0"])
    assert e.value.code == 2 and "argument --robot-id: '0': allowed: an integer 1..15" in capsys.readouterr().err
