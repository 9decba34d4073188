"""README and docs/ tell the truth: the Debian packages README installs are .ci/run's, and every command block
marked to run is run.

Markers, an HTML comment on the line before a fenced block:
    <!-- test: run -->          each command of the block runs (bash, `set -e`) and exits 0
    <!-- test: beside-run -->   the same, while `redbot-hil run` runs in the same directory (the block talks to it)
    <!-- test: python -->       the block is a Python script and runs
Blocks of one file run in order in one scratch directory, with the venv's bin first on PATH (`redbot-hil`
and `.venv/bin/redbot-hil` are this checkout's) and short durations (`--seconds N` -> 2).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.roleargs import RUN_FILE

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BIN = Path(sys.executable).parent
BLOCK = re.compile(r"^<!-- test: ([a-z-]+) -->\n```[a-z]*\n(.*?)^```", re.S | re.M)
SHORT_S = 2


def _apt(text: str, where: str) -> set[str]:
    m = re.search(r"apt-get install -y (?:-qq )?--no-install-recommends ([a-z0-9. +-]+?)(?: >| &&|$)", text, re.M)
    assert m, f"no apt-get install line in {where}"
    return set(m.group(1).split())


def test_readme_installs_the_debian_packages_ci_installs():
    readme = _apt((ROOT / "README.md").read_text(), "README.md")
    ci = _apt((ROOT / ".ci" / "run").read_text(), ".ci/run")
    assert readme == ci, readme ^ ci
    for pkg in ci:   # and README says what each is for
        assert f"`{pkg}`" in (ROOT / "README.md").read_text(), pkg


def _blocks():
    for path in DOCS:
        for m in BLOCK.finditer(path.read_text()):
            yield path, m.group(1), m.group(2)


def test_every_marker_is_a_known_kind():
    kinds = {k for _, k, _ in _blocks()}
    assert kinds <= {"run", "beside-run", "python"} and "run" in kinds and "beside-run" in kinds


def _short(script: str) -> str:
    script = re.sub(r"--seconds\s+(\d+(?:\.\d+)?)", lambda m: f"--seconds {min(float(m.group(1)), SHORT_S):g}",
                    script)
    return script.replace(".venv/bin/", f"{BIN}/")


def _env() -> dict:
    return {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}


def _bash(script: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", "set -euo pipefail\n" + _short(script)], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.integration
@pytest.mark.parametrize("doc", sorted({p for p, _, _ in _blocks()}), ids=lambda p: p.name)
def test_the_commands_marked_to_run_run(doc, tmp_path):
    for path, kind, body in _blocks():
        if path != doc:
            continue
        if kind == "python":
            r = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, env=_env(), capture_output=True,
                               text=True, timeout=600)
        elif kind == "run":
            r = _bash(body, tmp_path)
        else:
            r = _beside_run(body, tmp_path)
        assert r.returncode == 0, f"{doc.name} [{kind}]:\n{body}\nstdout: {r.stdout[-2000:]}\nstderr: {r.stderr[-2000:]}"


def _beside_run(body: str, cwd: Path) -> subprocess.CompletedProcess:
    run = subprocess.Popen([str(BIN / "redbot-hil"), "run", "--seconds", "300"], cwd=cwd, env=_env(),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (cwd / RUN_FILE).exists():
            assert run.poll() is None and time.monotonic() < deadline, run.communicate()
            time.sleep(0.2)
        r = _bash(body, cwd)
    finally:
        run.send_signal(signal.SIGINT)
        try:
            out, err = run.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            run.kill()
            out, err = run.communicate()
    assert run.returncode == 130 and out.startswith("interrupted after"), (out, err)
    return r
