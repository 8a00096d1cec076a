"""The simulator side's only frame conversions (docs/simulator.md, frames).

Inside: inertial N = ENU, body B = FLU about G, W = horizontal frame yawed with the
hull, Euler 3-1-2: R_NB = Rz(psi) Rx(phi) Ry(theta) (positive pitch = bow down,
positive roll = port up). At the MAVLink edge: NED / FRD with aerospace Z-Y-X
roll-pitch-yaw. Nothing else in `sitl` converts frames.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from sitl.state_index import State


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


def quaternion_enu_flu(phi: float, theta: float, psi: float) -> tuple[float, float, float,
                                                                     float]:
    """Unit quaternion (w, x, y, z) of R_NB: qz(psi) * qx(phi) * qy(theta), written out
    (a few us, no matrices: the telemetry samples it at 50 Hz of sim time)."""
    cz, sz = math.cos(psi / 2), math.sin(psi / 2)
    cx, sx = math.cos(phi / 2), math.sin(phi / 2)
    cy, sy = math.cos(theta / 2), math.sin(theta / 2)
    # qz * qx = (cz cx, cz sx, sz sx, sz cx); then * qy = (cy, 0, sy, 0)
    w, x, y, z = cz * cx, cz * sx, sz * sx, sz * cx
    return (w * cy - y * sy, x * cy - z * sy, w * sy + y * cy, z * cy + x * sy)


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
    """Rows of state X (n, N_STATE) -> (n, 6): x, y [m], psi [rad], vx, vy [m/s] ENU of G
    and psi_dot [rad/s] (3-1-2 kinematics), what a planar controller and the metrics use."""
    phi, theta, psi = X[:, State.PHI], X[:, State.THETA], X[:, State.PSI]
    u, v, w = X[:, State.U], X[:, State.V], X[:, State.W]
    p, r = X[:, State.P], X[:, State.R]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    v1 = ct * u + st * w
    v2 = sf * st * u + cf * v - sf * ct * w
    cp, sp = np.cos(psi), np.sin(psi)
    out = np.empty((X.shape[0], 6))
    out[:, 0], out[:, 1], out[:, 2] = X[:, State.X], X[:, State.Y], psi
    out[:, 3] = cp * v1 - sp * v2
    out[:, 4] = sp * v1 + cp * v2
    out[:, 5] = (-st * p + ct * r) / cf
    return out


def body_velocity_for(vx_mps: float, vy_mps: float, psi_rad: float) -> tuple[float, float]:
    """Body (u, v) of a level hull at heading psi moving with ENU velocity (vx, vy)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return c * vx_mps + s * vy_mps, -s * vx_mps + c * vy_mps


# ---- geodesy at the MAVLink edge: local ENU about home <-> WGS-84 ----------------------
# The sitl reports positions relative to home (the local ENU origin); HIL_GPS and
# HIL_STATE_QUATERNION carry WGS-84 latitude/longitude. pymap3d is the reference; its
# exact conversion costs ~100-250 us a call, so the per-frame path uses a quadratic
# Taylor map fitted to pymap3d around home (error < 1e-9 deg ~ 0.1 mm within 1 km,
# checked by tests/test_sitl_process.py), far below the 1e-7 deg quantisation of HIL_GPS.


def enu_to_geodetic(e_m: float, n_m: float, u_m: float,
                    home: tuple[float, float, float]) -> tuple[float, float, float]:
    """Local ENU [m] about home (lat deg, lon deg, alt m) -> (lat deg, lon deg, alt m), exact."""
    import pymap3d

    lat, lon, alt = pymap3d.enu2geodetic(e_m, n_m, u_m, home[0], home[1], home[2], deg=True)
    return float(lat), float(lon), float(alt)


def geodetic_to_enu(lat_deg: float, lon_deg: float, alt_m: float,
                    home: tuple[float, float, float]) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m) -> local ENU [m] about home, exact (pymap3d)."""
    import pymap3d

    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, home[0], home[1], home[2], deg=True)
    return float(e), float(n), float(u)


def _quadratic_basis(e: float, n: float, u: float) -> tuple[float, ...]:
    return (1.0, e, n, u, e * e, n * n, u * u, e * n, e * u, n * u)


def geodetic_quadratic_map(home: tuple[float, float, float],
                           span_m: float = 500.0) -> np.ndarray:
    """(3, 10) coefficients of lat, lon, alt as quadratics in local (e, n, u) [m].

    Least-squares fit to pymap3d on a 5 x 5 x 3 grid spanning +-span_m horizontally and
    +-10 m vertically; the fitted map stays accurate to ~1e-9 deg well beyond the span.
    Latitude and longitude are fitted as offsets from home to keep the fit well scaled.
    """
    es = np.linspace(-span_m, span_m, 5)
    us = np.array([-10.0, 0.0, 10.0])
    rows, vals = [], []
    for e in es:
        for n in es:
            for u in us:
                lat, lon, alt = enu_to_geodetic(e, n, u, home)
                rows.append(_quadratic_basis(e, n, u))
                vals.append((lat - home[0], lon - home[1], alt - home[2]))
    coef, *_ = np.linalg.lstsq(np.array(rows), np.array(vals), rcond=None)
    out = coef.T.copy()
    out[0, 0] += home[0]
    out[1, 0] += home[1]
    out[2, 0] += home[2]
    return out


def enu_to_geodetic_quadratic(coef: np.ndarray, e_m: float, n_m: float,
                              u_m: float) -> tuple[float, float, float]:
    """Evaluate a `geodetic_quadratic_map` at local ENU (e, n, u) [m] -> (lat, lon, alt)."""
    b = _quadratic_basis(e_m, n_m, u_m)
    c0, c1, c2 = coef.tolist()
    return (sum(c * x for c, x in zip(c0, b, strict=True)),
            sum(c * x for c, x in zip(c1, b, strict=True)),
            sum(c * x for c, x in zip(c2, b, strict=True)))


def quaternion_of_rotation(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method).

    Same result as `quaternion_ned_frd` for R = R_ned_frd(...) (scipy's from_matrix), at
    ~2 us instead of ~100 us, which matters at thousands of frames per second.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    tr = m00 + m11 + m22
    if tr >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        norm = -norm
    return w / norm, x / norm, y / norm, z / norm
