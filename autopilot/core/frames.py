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


# ---- MAVLink edge: NED / FRD, geodetic (appended for the MAVLink autopilot) ----


def ned_to_enu(n: float, e: float, d: float) -> tuple[float, float, float]:
    """NED vector/position -> ENU (swap north/east, negate down)."""
    return e, n, -d


def euler312_from_quaternion_ned_frd(q: tuple[float, float, float, float]
                                     ) -> tuple[float, float, float]:
    """(phi, theta, psi) of the thesis's 3-1-2 ENU/FLU attitude from a MAVLink FRD->NED
    quaternion (w, x, y, z): the inverse of sitl.frames.quaternion_ned_frd.

    R_NB (FLU -> ENU) = P R_ned_frd F with P = ENU<->NED and F = FLU<->FRD, and
    R_NB = Rz(psi) Rx(phi) Ry(theta), so R[2,1] = sin(phi), R[2,0] = -cos(phi) sin(theta),
    R[2,2] = cos(phi) cos(theta), R[0,1] = -sin(psi) cos(phi), R[1,1] = cos(psi) cos(phi).
    psi is wrapped to [-pi, pi); callers keep it continuous with unwrap_near.
    """
    w, x, y, z = (float(v) for v in q)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not norm > 0.0:
        raise ValueError(f"attitude quaternion {q!r} has zero norm")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    # The needed entries of M = R(FRD -> NED) (rows N, E, D); R_NB = P M F takes rows
    # (E, N, -D) and columns (F, -R, -D) of M.
    m01, m11 = 2 * (x * y - w * z), 1 - 2 * (x * x + z * z)
    m20, m21, m22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    r01, r11 = -m11, -m01
    r20, r21, r22 = -m20, m21, m22
    phi = math.asin(max(-1.0, min(1.0, r21)))
    theta = math.atan2(-r20, r22)
    psi = wrap_pi(math.atan2(-r01, r11))
    return phi, theta, psi


def yaw_rate_312(phi_rad: float, theta_rad: float, p_radps: float, r_radps: float) -> float:
    """psi_dot from FLU body rates (3-1-2 kinematics, as sitl.frames.planar_truth): what
    the planar controller calls the yaw rate, not the body rate r of a heeled hull."""
    return (-math.sin(theta_rad) * p_radps + math.cos(theta_rad) * r_radps) / math.cos(phi_rad)


def planar_from_odometry(x_ned_m: float, y_ned_m: float, vx_ned_mps: float,
                         vy_ned_mps: float, q_ned_frd: tuple[float, float, float, float],
                         rates_frd_radps: tuple[float, float, float]
                         ) -> tuple[float, float, float, float, float, float]:
    """ODOMETRY (LOCAL_NED position and velocity of G, FRD rates) -> the controller's
    planar state (x, y [m] ENU, psi [rad] wrapped, vx, vy [m/s] ENU, psi_dot [rad/s]),
    the autopilot-side equivalent of sitl.frames.planar_truth."""
    phi, theta, psi = euler312_from_quaternion_ned_frd(q_ned_frd)
    p_flu, r_flu = rates_frd_radps[0], -rates_frd_radps[2]
    return (y_ned_m, x_ned_m, psi, vy_ned_mps, vx_ned_mps,
            yaw_rate_312(phi, theta, p_flu, r_flu))


def geodetic_to_local_enu(lat_deg: float, lon_deg: float, alt_m: float,
                          home: tuple[float, float, float]) -> tuple[float, float, float]:
    """WGS-84 lat/lon/alt -> local ENU metres relative to home (lat, lon, alt)."""
    import pymap3d  # local import: only mission planning needs geodesy

    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, *home)
    return float(e), float(n), float(u)


def planar_local_m(lat_deg: float, lon_deg: float,
                   origin: tuple[float, float, float]) -> tuple[float, float]:
    """lat/lon -> (x east, y north) [m] from the origin (lat, lon, alt), taken at the
    origin's altitude: the boat's plane, so a position's height never tilts it."""
    x, y, _ = geodetic_to_local_enu(lat_deg, lon_deg, origin[2], origin)
    return x, y


def local_enu_to_geodetic(x_m: float, y_m: float, z_m: float,
                          home: tuple[float, float, float]) -> tuple[float, float, float]:
    """Local ENU metres relative to home -> WGS-84 (lat deg, lon deg, alt m)."""
    import pymap3d

    lat, lon, alt = pymap3d.enu2geodetic(x_m, y_m, z_m, *home)
    return float(lat), float(lon), float(alt)
