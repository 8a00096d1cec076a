"""The autopilot side's only frame and angle helpers.

Inertial ENU / body FLU, yaw psi counter-clockwise from east. The MAVLink edge
(NED / FRD, heading clockwise from north) converts here too, so nothing else in the
autopilot converts frames.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_pi(angle_rad: float) -> float:
    """Shortest signed angle in [-pi, pi): the heading error the controller must see."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def unwrap_near(angle_rad: float, previous_rad: float) -> float:
    """Return angle + 2*pi*k closest to previous: keeps psi_d continuous across +-pi."""
    return previous_rad + wrap_pi(angle_rad - previous_rad)


def rot_z(psi_rad: float) -> np.ndarray:
    """2-D rotation body -> inertial for yaw psi (planar part of R_NB)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s], [s, c]])


def inertial_to_body(fx_n: float, fy_n: float, psi_rad: float) -> tuple[float, float]:
    """Rotate an inertial planar vector into body axes (R(psi)^T v)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * fx_n + s * fy_n, -s * fx_n + c * fy_n


def body_to_inertial(fx_n: float, fy_n: float, psi_rad: float) -> tuple[float, float]:
    """Rotate a body planar vector into inertial axes (R(psi) v)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * fx_n - s * fy_n, s * fx_n + c * fy_n


def enu_yaw_to_ned_heading(psi_rad: float) -> float:
    """ENU yaw (CCW from east) -> NED heading (CW from north), in [0, 2*pi)."""
    return (math.pi / 2.0 - psi_rad) % (2.0 * math.pi)


def ned_heading_to_enu_yaw(heading_rad: float) -> float:
    """NED heading (CW from north) -> ENU yaw (CCW from east), in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - heading_rad)
