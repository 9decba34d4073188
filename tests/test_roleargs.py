"""The shared role flags map onto the one config model, flags winning over -o and the file."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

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


# -- the run file: bus tools find a running `redbot-hil run` ----------------------------------------


def _run_file(tmp_path, pid: int):
    from common.config import load_config, write_config
    from common.roleargs import RUN_FILE, run_file_header

    cfg = load_config(None, {"transport.zenoh.peers": {"supervisor": "tcp/127.0.0.1:7001",
                                                       "controller": "tcp/127.0.0.1:7002"}})
    write_config(cfg, tmp_path / "c.toml")
    (tmp_path / RUN_FILE).write_text(run_file_header(pid) + (tmp_path / "c.toml").read_text())


def _tool_args(argv):
    p = argparse.ArgumentParser()
    add_bus_args(p, run_file=True)
    return p.parse_args(argv)


def test_a_tool_reads_the_run_file_of_a_live_run_and_ignores_a_stale_one(tmp_path, monkeypatch):
    import subprocess
    import sys

    from common.errors import UsageError

    monkeypatch.chdir(tmp_path)
    fake_run = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "redbot-hil", "run"])
    try:
        while b"redbot" not in Path(f"/proc/{fake_run.pid}/cmdline").read_bytes():   # exec'd yet?
            time.sleep(0.01)
        _run_file(tmp_path, fake_run.pid)
        args = _tool_args([])
        cfg = config_from_args(args)
        assert cfg.transport.zenoh.peers == {"supervisor": "tcp/127.0.0.1:7001", "controller": "tcp/127.0.0.1:7002"}
        assert args.run_file.endswith(".redbot-run.toml")
        # explicit endpoints win: the run file is not read
        assert config_from_args(_tool_args(["--connect", "tcp/127.0.0.1:7447"])).transport.zenoh.peers == {}
        assert config_from_args(_tool_args(["--run-dir", str(tmp_path)])).transport.zenoh.peers  # asked for
    finally:
        fake_run.kill()
        fake_run.wait()
    assert config_from_args(_tool_args([])).transport.zenoh.peers == {}      # its run has ended: ignored
    with pytest.raises(UsageError, match="--run-dir"):
        config_from_args(_tool_args(["--run-dir", str(tmp_path)]))
