"""Scenario drivers run on vcan0 (natively or inside the user-mode guest), one JSON result each.

`python scenarios.py NAME --channel CH --out FILE.json --workdir DIR`: starts the scenario's
processes (tests/vcan/roles.py, can-utils, the bridge), waits for them, ends every one it
started, and writes what each observed; the host-side test decides pass or fail from that.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROLES = str(Path(__file__).with_name("roles.py"))
PY = sys.executable


class Procs:
    """Processes of one scenario; every one is killed and reaped on exit."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, argv: list[str], **kw) -> subprocess.Popen:
        p = subprocess.Popen(argv, **kw)
        self.procs.append(p)
        return p

    def __enter__(self) -> "Procs":
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait()


def wait_ready(p: subprocess.Popen, timeout_note: str) -> None:
    """Block until the role prints READY (it has bound its socket); raise if it exits first."""
    assert p.stdout is not None
    for line in p.stdout:
        if line.strip() == "READY":
            return
    raise RuntimeError(f"{timeout_note} exited with {p.wait()} before READY")


def load(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def exchange(a: argparse.Namespace) -> dict:
    """A sender process and a receiver process: N command frames over the channel."""
    w = Path(a.workdir)
    rx_out, tx_out = w / "rx.json", w / "tx.json"
    with Procs() as ps:
        rx = ps.start([PY, ROLES, "receive", "--channel", a.channel, "--count", str(a.count), "--out", str(rx_out)],
                      stdout=subprocess.PIPE, text=True)
        wait_ready(rx, "receiver")
        tx = ps.start([PY, ROLES, "send", "--channel", a.channel, "--count", str(a.count), "--out", str(tx_out)])
        tx_rc = tx.wait()
        rx_rc = rx.wait()
    return {"count": a.count, "tx_rc": tx_rc, "rx_rc": rx_rc, **load(tx_out), **load(rx_out)}


SCENARIOS = {"exchange": exchange}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("name", choices=sorted(SCENARIOS))
    p.add_argument("--channel", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--workdir", required=True)
    p.add_argument("--count", type=int, default=1000)
    a = p.parse_args(argv)
    Path(a.workdir).mkdir(parents=True, exist_ok=True)
    result = SCENARIOS[a.name](a)
    Path(a.out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
