"""Fixtures of the vcan0 tests: one run of every scenario per session, native or in a UML guest.

`vcan_run` chooses (tests/vcan/uml.py, docs/vcan.md): the host's own vcan0 if it exists, else one
boot of the user-mode kernel that runs all scenarios, else a skip naming the missing package.
Each test then judges one scenario's result, so each scenario passes or fails on its own.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from . import uml

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def scenario(name: str, timeout_s: float = 90.0, *extra: str) -> uml.Scenario:
    return uml.Scenario(name, (sys.executable, str(HERE / "scenarios.py"), name, *extra), timeout_s)


CAN_UTILS = ("candump", "cansend")
NEEDS_CAN_UTILS = ("candump_cantools", "cansend_inject")
HAVE_CAN_UTILS = all(shutil.which(t, path=uml.PATH) for t in CAN_UTILS)
SCENARIOS = [scenario("exchange"), scenario("bridge_zenoh"), scenario("walk_can", 2400.0)] + ([scenario(n) for n in NEEDS_CAN_UTILS] if HAVE_CAN_UTILS else [])


@pytest.fixture(scope="session")
def vcan_run(tmp_path_factory: pytest.TempPathFactory) -> uml.GuestRun:
    backend, why = uml.backend_or_reason()
    if backend is None:
        pytest.skip(why)
    workdir = tmp_path_factory.mktemp("vcan")
    if backend == "native":
        return uml.run_native(SCENARIOS, workdir, cwd=REPO)
    shim, why_no_shim = uml.build_xstate_shim(workdir)
    run = uml.run_uml(SCENARIOS, workdir, cwd=REPO, shim=shim)
    if shim is None and run.init_failure and uml.FP_REGS_FAILURE in run.init_failure:
        pytest.skip("the user-mode kernel cannot restore this CPU's FPU state without tests/vcan/xstate_shim.c, "
                    f"which could not be built: {why_no_shim}")
    return run


@pytest.fixture
def scenario_result(vcan_run: uml.GuestRun):
    """`scenario_result(name)`: the JSON of a scenario that ran to a clean exit, else a failure that explains."""

    def get(name: str) -> dict:
        if name in NEEDS_CAN_UTILS and not HAVE_CAN_UTILS:
            pytest.skip("Debian package can-utils (candump, cansend) is not installed")
        r = vcan_run.results[name]
        if vcan_run.init_failure:
            pytest.fail(f"guest init failed: {vcan_run.init_failure}\n{r.explain()}")
        if r.returncode != 0 or r.result is None:
            pytest.fail(r.explain())
        return r.result

    return get
