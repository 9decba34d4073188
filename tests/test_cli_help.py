"""One consistent CLI: every subcommand has a description and examples in its --help, choices look alike
(a|b), --version is the same everywhere, and README says truthfully which commands take the shared flags."""
from __future__ import annotations

import io
import re
import subprocess
import sys
from contextlib import redirect_stdout
from importlib.metadata import version
from pathlib import Path

import pytest

from redbot_hil.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _subcommands(parser=None, path=()):
    import argparse

    parser = parser or build_parser()
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield path + (name,), sub
                yield from _subcommands(sub, path + (name,))


SUBCOMMANDS = list(_subcommands())


def _help(argv) -> tuple[int, str]:
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main([*argv, "--help"])
    return rc, buf.getvalue()


@pytest.mark.parametrize("path", [p for p, _ in SUBCOMMANDS], ids=" ".join)
def test_every_subcommand_has_a_description_examples_and_one_metavar_style(path):
    rc, text = _help(list(path))
    assert rc == 0
    head = text.split("\n\n")
    assert head[0].startswith(f"usage: redbot-hil {' '.join(path)}")
    assert len(head[1].split()) >= 5, f"{path}: no description"                 # a sentence, not a word
    examples = text.split("examples:\n", 1)[1].splitlines()
    assert examples and all(e.startswith("  redbot-hil ") for e in examples if e.strip()), text
    assert "{" not in text.split("\n\n")[0], f"{path}: choices as {{a,b}} in the usage"
    assert "--set" not in text, "the -o alias is --override"


def test_version_is_the_package_version(capsys):
    want = f"redbot-hil {version('redbot-hil')}"
    assert main(["--version"]) == 0 and capsys.readouterr().out.strip() == want
    assert main(["run", "--version"]) == 0 and capsys.readouterr().out.strip() == want


@pytest.mark.integration
def test_python_m_role_version_is_the_same():
    want = f"redbot-hil {version('redbot-hil')}"
    for mod in ("plant", "supervisor", "controller", "bus"):
        r = subprocess.run([sys.executable, "-m", mod, "--version"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.strip() == want, (mod, r.stderr)


def test_an_argparse_error_is_one_line(capsys):
    assert main(["evolve", "--freq", "x"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["redbot-hil evolve: error: argument --freq: 'x': allowed: 0.5..3.5 Hz "
                                        "(see redbot-hil evolve --help)"]
    assert main([]) == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1


SHARED = ("--config", "-o", "--robot-id", "--transport", "--mode", "--listen", "--connect", "--channel")


def _readme_flag_table() -> dict[str, set[str]]:
    """README's table of which command takes which shared flag: command -> flags marked 'x'."""
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- shared-flags table -->", 1)[1].split("\n\n", 1)[0].strip().splitlines()
    cols = [c.strip().strip("`") for c in block[0].strip("|").split("|")][1:]
    table = {}
    for row in block[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        for name in re.findall(r"`([a-z][a-z ]*)`", cells[0]):
            table[name] = {f for f, c in zip(cols, cells[1:]) if c == "x"}
    return table


def test_readme_says_which_commands_take_the_shared_flags():
    table = _readme_flag_table()
    parsers = {" ".join(p): sub for p, sub in SUBCOMMANDS if " ".join(p) != "fmu"}
    assert set(table) == set(parsers), set(table) ^ set(parsers)
    for name, sub in parsers.items():
        has = {o for a in sub._actions for o in a.option_strings if o in SHARED}
        assert has == table[name], (name, has, table[name])
