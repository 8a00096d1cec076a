"""The ground-station link's contract: endpoints, identity, mode numbers, file paths.

The autopilot identifies as an ArduRover boat, so its numbers are ArduRover's
(docs/ardurover.md); clients (gcs_scripts, the rehearsal) read them from here.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

#: TCP server port and UDP out port of instance 0 (ArduPilot SITL's).
DEFAULT_TCP_PORT = 5760
DEFAULT_UDP_OUT_PORT = 14550
MAX_PORT = 65535  # UDP and TCP port numbers are 16-bit: every port option is checked on it
LOOPBACK = "127.0.0.1"
#: The autopilot's system id (instance N: 1 + N) and component id.
DEFAULT_SYSID = 1
AUTOPILOT_COMPID = 1
#: MAVLink FTP path of the active track file: a valid file written here is the AUTO plan.
ACTIVE_TRACK_PATH = "/tracks/active.toml"


class Mode(IntEnum):
    """ArduRover custom mode numbers (HEARTBEAT.custom_mode)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


def tcp_port_for(instance: int) -> int:
    """TCP server port of instance N (ArduPilot's -I offsets every port by 10 per instance)."""
    return DEFAULT_TCP_PORT + 10 * instance


def udp_out_port_for(instance: int) -> int:
    """UDP out port of instance N."""
    return DEFAULT_UDP_OUT_PORT + 10 * instance


def sysid_for(instance: int) -> int:
    """System id of instance N."""
    return DEFAULT_SYSID + instance


#: The largest instance number: its system id 1 + N is the largest MAVLink allows (255).
MAX_INSTANCE = 254


class Severity(IntEnum):
    """STATUSTEXT severities (MAV_SEVERITY)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: the three item lists a vehicle stores."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT: how a mission transfer or item ended."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class Cmd(IntEnum):
    """MAV_CMD numbers of the mission items and commands this vehicle runs."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_SPLINE_WAYPOINT = 82
    NAV_DELAY = 93
    CONDITION_DELAY = 112
    CONDITION_DISTANCE = 114
    CONDITION_YAW = 115
    DO_SET_MODE = 176
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_REPOSITION = 192
    DO_PAUSE_CONTINUE = 193
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_NONE = 197
    DO_SET_ROI = 201
    DO_FENCE_ENABLE = 207
    DO_MOTOR_TEST = 209
    PREFLIGHT_REBOOT_SHUTDOWN = 246
    MISSION_START = 300
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


#: COMPONENT_ARM_DISARM param2 that skips the pre-arm checks (ArduPilot's force arm).
FORCE_ARM_MAGIC = 21196


class MotorTestThrottle(IntEnum):
    """MOTOR_TEST_THROTTLE_TYPE: how DO_MOTOR_TEST param3 is read."""

    PERCENT = 0  # -100..100 % of the thruster's half-range about neutral
    PWM = 1  # pulse [us]
    PILOT = 2  # the MANUAL_CONTROL throttle (z) axis, passed through


class EkfFlag(IntFlag):
    """EKF_STATUS_REPORT.flags bits (EKF_STATUS_FLAGS)."""

    ATTITUDE = 1
    VELOCITY_HORIZ = 2
    VELOCITY_VERT = 4
    POS_HORIZ_REL = 8
    POS_HORIZ_ABS = 16
    POS_VERT_ABS = 32
    POS_VERT_AGL = 64
    CONST_POS_MODE = 128
    PRED_POS_HORIZ_REL = 256
    PRED_POS_HORIZ_ABS = 512
    UNINITIALIZED = 1024
    GPS_GLITCHING = 32768


#: What a healthy planar navigation solution on a boat reports (no vertical position).
EKF_HEALTHY = (EkfFlag.ATTITUDE | EkfFlag.VELOCITY_HORIZ | EkfFlag.POS_HORIZ_REL
               | EkfFlag.POS_HORIZ_ABS | EkfFlag.PRED_POS_HORIZ_REL
               | EkfFlag.PRED_POS_HORIZ_ABS)
