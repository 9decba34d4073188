"""CAN identifier layout shared by the codec and the transports.

11-bit identifier = (function << 4) | robot_id, robot_id 1..15, function 0..127. Lower
identifiers win CAN arbitration, so the emergency stop and servo commands get the lowest
function codes. Zenoh key expressions are derived from the function: `redbot/<id>/<topic>`.
TICK_TIMING (the controller's per-tick lateness) travels with the status frames; GAIT_SET (a
live gait change request, `redbot-hil set`) has its own topic, so only the controller and
listeners of everything receive it.
"""
from __future__ import annotations

from enum import IntEnum

ROBOT_ID_BITS = 4
MAX_ROBOT_ID = (1 << ROBOT_ID_BITS) - 1


class Function(IntEnum):
    ESTOP = 0x00            # all servos of the robot limp now
    SERVO_CMD_0 = 0x01      # servos 0-1
    SERVO_CMD_1 = 0x02      # servos 2-3
    SERVO_CMD_2 = 0x03      # servos 4-5
    FEEDBACK_0 = 0x08       # measured joints 0-1
    FEEDBACK_1 = 0x09       # measured joints 2-3
    FEEDBACK_2 = 0x0A       # measured joints 4-5
    BODY_STATE = 0x0B       # torso height/pitch, forward position, foot contacts
    STATUS_CONTROLLER = 0x10
    STATUS_PLANT = 0x11
    STATUS_SUPERVISOR = 0x12
    STATUS_BRIDGE = 0x13
    TICK_TIMING = 0x14      # lateness of 4 consecutive controller ticks
    GAIT_SET = 0x18         # request: new gait frequency and phase (live re-configuration)


TOPIC = {
    Function.ESTOP: "servo/cmd",
    Function.SERVO_CMD_0: "servo/cmd",
    Function.SERVO_CMD_1: "servo/cmd",
    Function.SERVO_CMD_2: "servo/cmd",
    Function.FEEDBACK_0: "servo/state",
    Function.FEEDBACK_1: "servo/state",
    Function.FEEDBACK_2: "servo/state",
    Function.BODY_STATE: "servo/state",
    Function.STATUS_CONTROLLER: "status",
    Function.STATUS_PLANT: "status",
    Function.STATUS_SUPERVISOR: "status",
    Function.STATUS_BRIDGE: "status",
    Function.TICK_TIMING: "status",
    Function.GAIT_SET: "gait/set",
}


OTHER_TOPIC = "other"  # identifiers whose function code this version does not know


def topic_of(can_id: int) -> str:
    """The topic a frame travels on, from its identifier's function code."""
    function, _ = split_id(can_id)
    try:
        return TOPIC.get(Function(function), OTHER_TOPIC)
    except ValueError:
        return OTHER_TOPIC


def make_id(function: Function | int, robot_id: int) -> int:
    if not 1 <= robot_id <= MAX_ROBOT_ID:
        raise ValueError(f"robot_id {robot_id} must be in 1..{MAX_ROBOT_ID}")
    return (int(function) << ROBOT_ID_BITS) | robot_id


def split_id(can_id: int) -> tuple[int, int]:
    """(function code, robot_id) of an identifier; the function may be one this version does not know."""
    return can_id >> ROBOT_ID_BITS, can_id & MAX_ROBOT_ID


def key_expr(robot_id: int, topic: str) -> str:
    """Zenoh key expression for one robot's topic, e.g. redbot/1/servo/cmd."""
    return f"redbot/{robot_id}/{topic}"
