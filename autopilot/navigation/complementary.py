"""AHRS_EKF_TYPE = 0: the boat's own planar estimate from the IMU, compass and GPS.

A complementary filter, simple by design: heading is the gyro's yaw rate integrated and
pulled toward the compass heading (level hull, declination 0); position and velocity are
integrated between fixes and pulled toward each GPS fix.
"""

from __future__ import annotations

import math

from autopilot.core.frames import ned_heading_to_enu_yaw, planar_local_m, wrap_pi
from autopilot.core.messages import SensorFrame


class ComplementaryEstimator:
    """AHRS_EKF_TYPE = 0: the boat's own planar estimate from HIL_SENSOR and HIL_GPS.

    Heading: gyro yaw rate integrated, pulled toward the compass heading (level-hull
    approximation, magnetic declination assumed 0) with gain k_psi per frame. Position
    and velocity: velocity integrated between fixes, pulled toward each GPS fix (k_pos,
    k_vel). Simple by design (contract: truth is what reproduction runs use).
    """

    def __init__(self, home: tuple[float, float, float], k_psi: float = 0.02,
                 k_pos: float = 0.3, k_vel: float = 0.5):
        self.home = home
        self.k_psi, self.k_pos, self.k_vel = k_psi, k_pos, k_vel
        self.state: list[float] | None = None  # x, y, psi, vx, vy, r
        self._t_s: float | None = None

    def update(self, frame: SensorFrame) -> tuple[float, float, float, float, float, float]:
        mx, my, _ = frame.mag_frd_gauss
        psi_mag = ned_heading_to_enu_yaw(math.atan2(-my, mx))
        r = -frame.gyro_frd_radps[2]  # FRD z is down: ENU yaw rate is its negative
        if self.state is None:
            x = y = 0.0
            if frame.gps is not None:
                x, y = planar_local_m(frame.gps.lat_deg, frame.gps.lon_deg, self.home)
            self.state = [x, y, psi_mag, 0.0, 0.0, r]
            self._t_s = frame.t_s
            return tuple(self.state)  # type: ignore[return-value]
        dt = max(frame.t_s - (self._t_s or frame.t_s), 0.0)
        self._t_s = frame.t_s
        st = self.state
        st[0] += st[3] * dt
        st[1] += st[4] * dt
        st[2] += r * dt
        st[2] += self.k_psi * wrap_pi(psi_mag - st[2])
        st[5] = r
        if frame.gps is not None and frame.gps.fix_type >= 3:
            gx, gy = planar_local_m(frame.gps.lat_deg, frame.gps.lon_deg, self.home)
            st[0] += self.k_pos * (gx - st[0])
            st[1] += self.k_pos * (gy - st[1])
            st[3] += self.k_vel * (frame.gps.ve_mps - st[3])
            st[4] += self.k_vel * (frame.gps.vn_mps - st[4])
        return tuple(st)  # type: ignore[return-value]
