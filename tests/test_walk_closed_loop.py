"""Acceptance walk: the bundled gait (evolved 1.5 Hz human profile) drives the MuJoCo RedBot on the boom for
20 s of real time, controller, plant and supervisor in separate processes over Zenoh; the supervisor's
report says it stayed up and walked at least 1 m."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them


def test_bundled_gait_walks_20_s_on_the_boom():
    p = subprocess.run([sys.executable, "-m", "redbot_hil", "run", "--seconds", "20", "--root", "boom", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    print(f"boom: distance {r['distance_m']:.2f} m in {r['duration_s']:.1f} s, fell {r['fell']}, "
          f"min height {r['min_height_m']:.3f} m, missed ticks {r['missed_ticks']}/{r['ticks']}, "
          f"watchdog events {r['watchdog_events']}")
    assert r["run"]["root"] == "boom"
    assert r["fell"] is False
    assert r["distance_m"] >= 1.0
    assert r["roles"]["controller"]["report"]["duration_s"] >= 20.0   # the whole 20 s were driven
    assert r["streams"]["BODY_STATE"]["received"] > 0.5 * 20 * r["config"]["command_hz"]
