"""Fixtures of the parity tests."""
from __future__ import annotations

import pytest

from parity.servo_c import load_servo_lib


@pytest.fixture(scope="session")
def servo_lib():
    """plant/native/servo.c as the plant loads it, through ctypes (parity.servo_c)."""
    return load_servo_lib()
