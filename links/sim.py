"""The simulator link's contract (PX4 simulator API over UDP; docs/links.md).

Per frame the sitl sends ODOMETRY (truth), optionally HIL_GPS, HIL_STATE_QUATERNION and
ESC_TELEMETRY_1_TO_4, then HIL_SENSOR last, which closes the frame. The autopilot
answers each frame with one HIL_ACTUATOR_CONTROLS stamped with the frame's time_usec.
"""

from __future__ import annotations

import math

#: UDP port the sitl listens on (instance 0).
DEFAULT_PORT = 4560
#: The sitl's MAVLink identity on the link.
SITL_SYSID = 1
SITL_COMPID = 51
#: Neutral ESC pulse [us]: no thrust.
NEUTRAL_PWM_US = 1500.0
#: Pulse half-range [us] that maps to controls -1..1 (1100..1900 us).
PWM_HALF_RANGE_US = 400.0
PWM_MIN_US = NEUTRAL_PWM_US - PWM_HALF_RANGE_US
PWM_MAX_US = NEUTRAL_PWM_US + PWM_HALF_RANGE_US
#: Standard gravity [m/s²]: the g of the wire's milli-g (RAW_IMU) and of datasheets' µg, mg.
STANDARD_GRAVITY_MPS2 = 9.80665
#: Number of thrusters; controls[0..3] are thrusters 1..4 (thesis order).
N_THRUSTERS = 4
#: Where thruster 1..4 sits on the hull (docs/model.md#thrusters): what reports and
#: figures call them.
THRUSTER_POSITIONS = ("fore-starboard", "fore-port", "aft-starboard", "aft-port")
#: HIL_ACTUATOR_CONTROLS.mode bit that says the outputs are live (MAV_MODE_FLAG_SAFETY_ARMED):
#: the autopilot is armed, or a DO_MOTOR_TEST is spinning a thruster while it is disarmed
#: (the ESCs take pulses either way; without the bit the sitl holds every thruster at
#: neutral). A motor test therefore also casts off a moored hull (docs/links.md#actuators).
ARMED_FLAG = 128
#: HIL_ACTUATOR_CONTROLS.flags bit 0: the autopilot runs in lockstep.
LOCKSTEP_FLAG = 1
#: The messages of one frame, in the order the sitl sends them (HIL_SENSOR closes it).
FRAME_MESSAGES = ("ODOMETRY", "HIL_GPS", "HIL_STATE_QUATERNION", "ESC_TELEMETRY_1_TO_4",
                  "HIL_SENSOR")
#: The message that closes a frame.
FRAME_CLOSER = "HIL_SENSOR"


def pwm_to_control(pwm_us: float) -> float:
    """ESC pulse [us] -> HIL_ACTUATOR_CONTROLS control value in -1..1."""
    return (float(pwm_us) - NEUTRAL_PWM_US) / PWM_HALF_RANGE_US


def control_to_pwm(control: float) -> float:
    """HIL_ACTUATOR_CONTROLS control value -> ESC pulse [us]; not finite -> neutral."""
    c = float(control)
    return NEUTRAL_PWM_US + c * PWM_HALF_RANGE_US if math.isfinite(c) else NEUTRAL_PWM_US


def port_for(instance: int) -> int:
    """The sim link port of instance N (ArduPilot's -I: 10 ports per instance)."""
    return DEFAULT_PORT + 10 * instance
