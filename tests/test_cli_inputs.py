"""Every subcommand against a table of bad inputs: exit code 2, one line on stderr naming the option and the
value, no traceback.

The table is generated from the parsers: every option that takes a value has a type of common.roleargs (or
choices), and each kind of type has its bad inputs (negative, zero, NaN and inf for numbers; binary,
non-UTF-8, missing and directory for text files; an existing file for a directory; malformed hosts and ports
for endpoints, ...). They run in-process through redbot_hil.cli.main and fail while parsing, before any
process or transport starts. Values only a handler can judge (registry names, config keys, file contents)
are a second, explicit table, also in-process; a few cases go through real processes (integration).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from common import roleargs as ra
from controller.cli import GaitTarget
from redbot_hil.cli import build_parser, main

# The smallest argv each command needs besides the option under test (REPLAY_LOG: a valid log, made below).
REQUIRED = {
    ("evolve",): ["--freq", "1.5", "--phase", "45"],
    ("set",): ["--freq", "2", "--phase", "45"],
    ("record",): ["x.log"],
    ("replay",): ["REPLAY_LOG"],
    ("certs",): ["--out", "certs"],
    ("health",): ["--role", "plant"],
}
# Options whose value only the handler can judge (checked in the explicit table below).
FREE_TEXT = {"--plant": "a registry name (plant.plants.PLANTS)", "--channel": "a CAN channel (the preflight)",
             "--refer-dir": "a path inside a container, not on this host"}


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(command path, its parser) of every subcommand, nested ones (fmu build) included."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from commands(sub, path + (name,))
            return
    yield path, parser


def value_options(parser: argparse.ArgumentParser):
    for a in parser._actions:
        if a.nargs == 0 or isinstance(a, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)):
            continue
        yield a


ALL = list(commands(build_parser()))


def test_every_subcommand_is_listed():
    names = {p[0] for p, _ in ALL}
    assert names == {"evolve", "controller", "set", "seedb", "bridge", "record", "replay", "dump", "plant",
                     "supervisor", "run", "fmu", "router", "certs", "health"}


@pytest.mark.parametrize("path, parser", ALL, ids=lambda v: " ".join(v) if isinstance(v, tuple) else "")
def test_every_value_option_has_a_checking_type(path, parser):
    for a in value_options(parser):
        name = a.option_strings[-1] if a.option_strings else a.dest
        if a.choices is not None or name in FREE_TEXT:
            continue
        kind = getattr(a.type, "kind", None)
        assert kind is not None, f"{' '.join(path)} {name}: type {a.type!r} does not check its value"


@pytest.fixture
def files(tmp_path, monkeypatch):
    """Bad files in a scratch working directory (so nothing lands in the repository)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "binary.bin").write_bytes(bytes(range(256)))
    (tmp_path / "latin1.txt").write_bytes("café = 1\n".encode("latin-1"))
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "a_file").write_text("x\n")
    (tmp_path / "good.log").write_text("(1.000000) vcan0 011#0102\n")
    return tmp_path


def bad_values(a: argparse.Action, d: Path) -> list[str]:
    """Bad inputs for one option, by the kind of its type."""
    t = a.type
    if a.choices is not None:
        return ["no-such-choice"]
    kind = getattr(t, "kind", None)
    if isinstance(t, GaitTarget):
        return ["x", "nan", "inf", "-1", "0", "1000"]
    if kind == "number":
        out = ["x", "nan", "inf", "-inf"]
        if t.lo is not None:
            out += [repr(t.lo)] if t.above else [repr(t.lo - 1)]
        if t.hi is not None:
            out.append(repr(t.hi + 1))
        if t.integer:
            out.append("1.5")
        return out
    if kind == "text_file":
        return [str(d / "binary.bin"), str(d / "latin1.txt"), str(d / "missing.txt"), str(d / "a_dir")]
    if kind == "input_file":
        return [str(d / "missing.log"), str(d / "a_dir")]
    if kind == "output_dir":
        return [str(d / "a_file"), str(d / "a_file" / "sub")]
    if kind == "input_dir":
        return [str(d / "a_file"), str(d / "missing_dir")]
    if kind == "output_file":
        suffixes = t.suffixes
        unwritable = d / ("a_file" if getattr(t, "create_parent", False) else "missing_dir")   # no such directory
        return [str(d / "a_dir"), str(unwritable / f"x{(suffixes or ('.out',))[0]}")] + \
            ([str(d / "x.wrong")] if suffixes else [])
    if kind == "endpoint":
        return ["tcp/999.1.1.1:7447", "tcp/127.0.0.1:99999", "tcp/127.0.0.1:0", "tcp/bad host!:7447", "7447",
                "tcp/127.0.0.1", "carrier/127.0.0.1:7447"]
    if kind == "host":
        return ["bad host!", "999.1.1.1", "-leading.dash"]
    if kind == "key_value":
        return ["novalue", "=1"] + (["nokey=1"] if getattr(t, "keys", None) else [])
    if kind == "spec":
        return list(t.bad)
    if kind == "ports":
        return ["1,2", "0,1,2", "a,b,c", "70000,1,2"]
    return []


def cases():
    for path, parser in ALL:
        for a in value_options(parser):
            name = a.option_strings[-1] if a.option_strings else a.dest
            if name in FREE_TEXT:
                continue
            yield path, a, name


def _argv(path, a, name, value, d: Path) -> list[str]:
    req = [str(d / "good.log") if r == "REPLAY_LOG" else r for r in REQUIRED.get(path, [])]
    if not a.option_strings:          # the positional file: the bad value takes its place
        return [*path, value, *req[1:]]
    if value.startswith("-") and not value[1:2].isdigit():   # argparse would read -inf as an option
        return [*path, *req, f"{a.option_strings[-1]}={value}"]
    return [*path, *req, a.option_strings[-1], value]


@pytest.fixture
def keep_signals():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def _check(argv, capsys, *needles, parser=None):
    rc = main(argv) if parser is None else ra.parse(parser, argv)   # parse(): argparse's exit code, or the args
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2, (argv, rc, err)
    assert len(lines) == 1, (argv, err)
    assert "Traceback" not in err and out == "", (argv, out)
    for n in needles:
        assert n in lines[0], (argv, n, lines[0])
    return lines[0]


def test_bad_values_of_every_option_are_one_line_and_exit_2(files, capsys, keep_signals):
    n, parser = 0, build_parser()   # one parser for all: each case fails while parsing, as main() would
    for path, a, name in cases():
        for value in bad_values(a, files):
            line = _check(_argv(path, a, name, value, files), capsys, parser=parser)
            shown = "/".join(a.option_strings) if a.option_strings else a.dest
            assert f"argument {shown}" in line, line
            assert repr(value) in line or value in line, (value, line)
            n += 1
    assert n > 300


@pytest.fixture
def nan_params(tmp_path) -> Path:
    from controller.spiking.params import bundled_params_path

    d = json.loads(bundled_params_path().read_text())
    d["tau_s"] = float("nan")
    p = tmp_path / "nan.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("argv, needles", [
    (["controller", "-o", "controller.tick_hz=-5"], ["controller.tick_hz", "-5"]),
    (["controller", "-o", 'transport.zenoh.connect=["tcp/999.1.1.1:1"]'], ["transport.zenoh.connect", "999.1.1.1"]),
    (["supervisor", "-o", 'transport.zenoh.listen=["tcp/127.0.0.1:70000"]'], ["transport.zenoh.listen", "70000"]),
    (["dump", "-o", "robot_id=99"], ["robot_id", "99"]),
    (["controller", "-o", "controller.params=missing.json"], ["controller.params", "no such file"]),
    (["run", "-o", "controller.params=binary.bin"], ["controller.params", "not UTF-8"]),
    (["plant", "--plant", "bullet"], ["--plant", "bullet", "mujoco"]),
    (["run", "--plant", "gazebo"], ["--plant", "gazebo"]),
    (["run", "--plant", "fmu:/nonexistent/robot.fmu"], ["fmu", "does not exist"]),
    (["run", "--plant", "fmu:/tmp"], ["fmu", "is a directory"]),
    (["run", "-o", "plant.watchdog_periods=0"], ["plant.watchdog_periods"]),
    (["evolve", "--freq", "1.5", "--phase", "45", "--topology", "nonesuch"], ["unknown topology"]),
    (["seedb", "--osc", "w=abc"], ["--osc", "abc"]),
    (["seedb", "--gait", "ds_m=nan"], ["--gait", "nan"]),
    (["set", "--freq", "2", "--phase", "45", "--run-dir", "."], ["--run-dir", ".redbot-run.toml"]),
    (["dump", "--run-dir", "."], ["--run-dir"]),
    (["health", "--role", "plant", "--run-dir", "."], ["--run-dir"]),
    (["health", "--role", "plant", "--zenoh-mode", "client"], ["--zenoh-mode client", "--connect"]),
])
def test_values_a_handler_judges_are_one_line_and_exit_2(argv, needles, files, capsys, keep_signals):
    _check(argv, capsys, *needles)


@pytest.mark.parametrize("command", [["controller"], ["run"], ["fmu", "build"]])
def test_a_parameter_file_with_nan_is_refused_by_name(command, nan_params, files, capsys):
    _check([*command, "--params", str(nan_params)], capsys, "argument --params", "tau_s", "finite")


def test_a_damaged_or_foreign_log_is_one_line(files, capsys, keep_signals):
    (files / "corrupt.blf").write_bytes(b"garbage\x00\x01\x02" * 10)
    _check(["replay", str(files / "corrupt.blf"), "--wait-s", "0"], capsys, "corrupt.blf", "damaged")
    (files / "a.pcap").write_bytes(b"\xd4\xc3\xb2\xa1")
    _check(["replay", str(files / "a.pcap")], capsys, "unknown extension '.pcap'")


def test_the_guard_turns_any_escaping_exception_into_one_line(capsys, monkeypatch):
    def boom():
        raise RuntimeError("disk on fire\nsecond line")

    monkeypatch.delenv(ra.DEBUG_ENV, raising=False)
    assert ra.guard("redbot-hil x", boom) == 1
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f"redbot-hil x: internal error: RuntimeError: disk on fire; second line "
                                        f"({ra.DEBUG_ENV}=1 shows the traceback)"]
    monkeypatch.setenv(ra.DEBUG_ENV, "1")
    assert ra.guard("redbot-hil x", boom) == 1
    assert "Traceback" in capsys.readouterr().err
    assert ra.guard("redbot-hil x", lambda: (_ for _ in ()).throw(ra.UsageError("bad"))) == 2


# -- through real processes: nothing reaches the user as a traceback ------------------------------------


@pytest.mark.integration
@pytest.mark.parametrize("argv, needle", [
    (["-m", "redbot_hil", "evolve", "--freq", "1.5", "--phase", "45", "--seed", "-3"], "--seed"),
    (["-m", "redbot_hil", "run", "--params", "binary.bin"], "--params"),
    (["-m", "controller", "--config", "latin1.txt"], "--config"),
    (["-m", "plant", "--connect", "tcp/999.1.1.1:7447"], "--connect"),
    (["-m", "supervisor", "--listen", "tcp/127.0.0.1:99999"], "--listen"),
    (["-m", "bus", "replay", "corrupt.blf", "--wait-s", "0"], "corrupt.blf"),
    (["-m", "redbot_hil", "seedb", "--plot", "a_file"], "--plot"),
    (["-m", "redbot_hil", "plant", "--plant", "fmu:binary.bin", "--seconds", "1"], "fmu"),
    (["-m", "redbot_hil", "certs", "--out", "c", "--days", "-5"], "--days"),
])
def test_real_processes_answer_bad_input_with_one_line(argv, needle, files):
    (files / "corrupt.blf").write_bytes(b"garbage\x00\x01\x02" * 10)
    r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120, cwd=files,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert r.returncode == 2, (argv, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr, r.stderr
