"""Fixtures of the parity tests."""
from __future__ import annotations

import pytest

from parity.servo_c import load_servo_lib


@pytest.fixture(scope="session")
def servo_lib(tmp_path_factory):
    """fmu/plant/servo.c compiled alone through ctypes (parity.servo_c), once per session."""
    return load_servo_lib(tmp_path_factory.mktemp("servo"))
