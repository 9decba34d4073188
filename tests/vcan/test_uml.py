"""The vcan fixture's own guarantees: a hung guest is killed with all its host processes, and a
machine without the user-mode kernel gets a skip that names the missing Debian packages."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from . import uml

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

REPO = Path(__file__).resolve().parents[2]


def processes_mentioning(text: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text.encode() in (d / "cmdline").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def test_hung_guest_is_killed_at_the_hard_timeout_with_all_its_host_processes(tmp_path):
    if missing := uml.missing_for_uml():
        pytest.skip("user-mode kernel path needs Debian package(s): " + ", ".join(missing))
    shim, _ = uml.build_xstate_shim(tmp_path)
    hang = uml.Scenario("hang", ("sh", "-c", "sleep 600"), timeout_s=600)
    run = uml.run_uml([hang], tmp_path, cwd=REPO, shim=shim, hard_timeout_s=10)
    console = run.console.read_text(errors="replace")
    assert "scenario hang: start" in console, uml.tail(console, 40)  # the guest was up and running it
    assert run.timed_out and run.returncode is None
    assert run.results["hang"].returncode is None
    assert run.leftover_pids == []
    assert processes_mentioning(str(tmp_path / "init.sh")) == []


def test_without_vcan0_or_user_mode_kernel_the_skip_names_the_packages(monkeypatch):
    monkeypatch.setattr(uml, "native_vcan", lambda channel=uml.CHANNEL: False)
    monkeypatch.setattr(shutil, "which", lambda *a, **k: None)
    backend, why = uml.backend_or_reason()
    assert backend is None
    for package in ("user-mode-linux", "kmod", "iproute2"):
        assert package in why
