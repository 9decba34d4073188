"""Shared pytest fixtures."""
from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest

from common import ports


def stop_process(p: subprocess.Popen, sig: int = signal.SIGTERM, timeout_s: float = 10.0):
    """Send `sig` (SIGTERM), wait up to timeout_s, kill it if it is still there; (exit code, stdout, stderr)."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    return p.returncode, out, err


@pytest.fixture
def procs():
    """Processes a test starts (append them): in teardown every one still running is killed by its PID."""
    started: list[subprocess.Popen] = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
        p.wait(5)


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (chosen at run time, never hard-coded)."""
    return ports.free_port()


def build_plant_fmu_once(tmp_path_factory, version: int) -> Path:
    """RedBotPlant.fmu for one FMI version, built once per test session (shared base temp dir)."""
    from fmu.plant.build import build_plant_fmu

    d = tmp_path_factory.getbasetemp() / f"redbot_plant_fmi{version}"
    fmu = d / "RedBotPlant.fmu"
    if not fmu.is_file():
        build_plant_fmu(d, version)
    return fmu


@pytest.fixture(scope="session")
def plant_fmu_builder(tmp_path_factory):
    """version -> path of RedBotPlant.fmu, each version built once per session."""
    return lambda version: build_plant_fmu_once(tmp_path_factory, version)


@pytest.fixture(scope="session", params=[2, 3], ids=["fmi2", "fmi3"])
def plant_fmu(request, tmp_path_factory) -> tuple[int, Path]:
    """(FMI version, path) of the plant FMU, for the FMU test modules."""
    return request.param, build_plant_fmu_once(tmp_path_factory, request.param)


@pytest.fixture(scope="session")
def fmu2(plant_fmu_builder) -> Path:
    """RedBotPlant.fmu for FMI 2.0."""
    return plant_fmu_builder(2)


@pytest.fixture(scope="session")
def cpg_fmus(tmp_path_factory) -> dict[int, Path]:
    """{2: path, 3: path} of SpikingCPG.fmu built from the bundled parameters, once per test session."""
    from fmu.cpg.build import build_cpg_fmu

    return {v: build_cpg_fmu(None, v, tmp_path_factory.mktemp(f"cpg{v}")) for v in (2, 3)}
