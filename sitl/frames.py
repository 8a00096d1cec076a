"""The simulator side's only frame conversions (model.md, 'Frames and conventions').

Inside: inertial N = ENU, body B = FLU about G, W = horizontal frame yawed with the
hull, Euler 3-1-2: R_NB = Rz(psi) Rx(phi) Ry(theta) (positive pitch = bow down,
positive roll = port up). At the MAVLink edge: NED / FRD with aerospace Z-Y-X
roll-pitch-yaw. Nothing else in `sitl` converts frames.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def Rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def Ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_NB(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body FLU -> inertial ENU rotation for the thesis's 3-1-2 sequence."""
    return Rz(psi) @ Rx(phi) @ Ry(theta)


def R_WB(phi: float, theta: float) -> np.ndarray:
    """Body -> W (horizontal, yawed) rotation: the hull's heel and trim only."""
    return Rx(phi) @ Ry(theta)


def T_euler312(phi: float, theta: float) -> np.ndarray:
    """Body rates (p, q, r) -> Euler rates (phi_dot, theta_dot, psi_dot), 3-1-2.

    From omega_B = Ry^T [Rx^T (0, 0, psi_dot) + (phi_dot, 0, 0)] + (0, theta_dot, 0);
    singular at phi = +-90 deg (capsized), which the simulator reports before reaching.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([
        [ct, 0.0, st],
        [st * sf / cf, 1.0, -ct * sf / cf],
        [-st / cf, 0.0, ct / cf],
    ])


def skew(a: np.ndarray) -> np.ndarray:
    """Fossen's S(a): S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


# ---- MAVLink edge: NED / FRD, Z-Y-X -------------------------------------------------

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """Vector (or position) ENU -> NED (swap x/y, negate z)."""
    return _ENU_TO_NED @ np.asarray(v_enu, dtype=float)


def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD (negate y and z)."""
    return _FLU_TO_FRD @ np.asarray(v_flu, dtype=float)


def R_ned_frd(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation FRD body -> NED for the thesis attitude (phi, theta, psi)."""
    return _ENU_TO_NED @ R_NB(phi, theta, psi) @ _FLU_TO_FRD


def euler312_to_mavlink_rpy(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """Thesis 3-1-2 attitude -> aerospace Z-Y-X (roll, pitch, yaw) in NED/FRD [rad].

    MAVLink yaw is clockwise from north in [-pi, pi); pitch positive nose up.
    """
    yaw, pitch, roll = Rotation.from_matrix(R_ned_frd(phi, theta, psi)).as_euler("ZYX")
    return float(roll), float(pitch), float(yaw)


def quaternion_ned_frd(phi: float, theta: float, psi: float) -> np.ndarray:
    """Attitude quaternion (w, x, y, z), FRD body -> NED, as MAVLink's HIL messages carry."""
    x, y, z, w = Rotation.from_matrix(R_ned_frd(phi, theta, psi)).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0.0 else -q


def planar_truth(X: np.ndarray) -> np.ndarray:
    """Rows of state X (n, 12) -> (n, 6): x, y [m], psi [rad], vx, vy [m/s] ENU of G and
    psi_dot [rad/s] (3-1-2 kinematics), what a planar controller and the metrics use."""
    phi, theta, psi = X[:, 3], X[:, 4], X[:, 5]
    u, v, w, p, r = X[:, 6], X[:, 7], X[:, 8], X[:, 9], X[:, 11]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    v1 = ct * u + st * w
    v2 = sf * st * u + cf * v - sf * ct * w
    cp, sp = np.cos(psi), np.sin(psi)
    out = np.empty((X.shape[0], 6))
    out[:, 0], out[:, 1], out[:, 2] = X[:, 0], X[:, 1], psi
    out[:, 3] = cp * v1 - sp * v2
    out[:, 4] = sp * v1 + cp * v2
    out[:, 5] = (-st * p + ct * r) / cf
    return out


def body_velocity_for(vx_mps: float, vy_mps: float, psi_rad: float) -> tuple[float, float]:
    """Body (u, v) of a level hull at heading psi moving with ENU velocity (vx, vy)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * vx_mps + s * vy_mps, -s * vx_mps + c * vy_mps
