"""AHRS_EKF_TYPE = 3: the boat's state from its IMU, compass and GPS (docs/navigation.md).

Per sensor frame (the control rate):

1. roll and pitch from the IMU (attitude.TiltFilter); the specific force levelled; the
   heading the compass implies (tilt-compensated, COMPASS_DEC, COMPASS_OFS_*);
2. the sample joins a buffer GPS_DELAY_MS long; the sample leaving it is the one the
   EKF predicts with, so the filter runs on the delayed horizon where a GPS fix arriving
   now belongs (its latency) and is fused at the time it describes; the compass sample
   of that instant is fused with it (EK3_SRC1_YAW);
3. the output predictor brings the estimate to the present (output_predictor).

EKF_STATUS_REPORT as EKF3 fills it (`status`): the flags from the filter's health and
aiding (absolute position while GPS is fused, dead reckoning when it is lost), the
variances as the square roots of the last test ratios. Pre-arm (`prearm_problem`): the
filter initialised, and its horizontal position and heading 1-sigma under NAV_ARM_POS_M
and NAV_ARM_YAW_DEG. No pymavlink, no sockets: frames in, state out.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from autopilot.core.frames import planar_local_m
from autopilot.core.messages import EstimatorStatus, GpsFix, SensorFrame
from autopilot.navigation.attitude import (
    TiltFilter,
    compass_heading,
    frd_to_flu,
    gps_heading,
    level_specific_force,
    yaw_rate_312,
)
from autopilot.navigation.ekf import BR, PSI, VX, VY, EkfNoise, PlanarEkf, X, Y
from autopilot.navigation.output_predictor import OPSI, OVX, OVY, OX, OY, OutputPredictor
from links.gcs import EkfFlag

#: EK3_SRC1_YAW values (ArduPilot's numbers).
YAW_COMPASS = 1
YAW_GPS = 2
YAW_GPS_COMPASS_FALLBACK = 3
#: No GPS fix fused for this long [s]: absolute position lost, dead reckoning (assumed:
#: five fixes at 5 Hz).
GPS_LOSS_S = 1.0
#: Low-pass of the hull acceleration the tilt filter removes from the specific force [s]
#: (assumed: smooths the output corrections, short against manoeuvres).
ACCEL_TAU_S = 0.2
#: A heading source is "recent" this long after its last sample [s] (GPS yaw fallback).
YAW_RECENT_S = 2.0

#: Columns of the estimator log (nav.csv; autopilot.vehicle.control_log).
NAV_COLUMNS: tuple[str, ...] = (
    "t_s", "x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "r_radps",
    "sd_x_m", "sd_y_m", "sd_vx_mps", "sd_vy_mps", "sd_psi_rad",
    "pos_ratio", "vel_ratio", "yaw_ratio",
    "innov_x_m", "innov_y_m", "innov_vx_mps", "innov_vy_mps", "innov_psi_rad",
    "gps_x_m", "gps_y_m", "gps_fused", "gyro_bias_radps", "accel_bias_x_mps2",
    "accel_bias_y_mps2", "phi_rad", "theta_rad", "flags",
)


@dataclass(frozen=True)
class NavConfig:
    """The estimator's settings (autopilot.vehicle.settings.nav_config: EK3_*, GPS_*,
    COMPASS_*, NAV_ARM_*)."""

    noise: EkfNoise = field(default_factory=EkfNoise)
    gps_pos_noise_m: float = 0.5  # EK3_POSNE_M_NSE: floor of the reported accuracy
    gps_vel_noise_mps: float = 0.5  # EK3_VELNE_M_NSE
    yaw_noise_rad: float = 0.05  # EK3_YAW_M_NSE
    yaw_source: int = YAW_COMPASS  # EK3_SRC1_YAW
    gps_delay_s: float = 0.12  # GPS_DELAY_MS
    tau_output_s: float = 0.25  # EK3_TAU_OUTPUT
    declination_rad: float = 0.0  # COMPASS_DEC
    compass_offsets_gauss: tuple[float, float, float] = (0.0, 0.0, 0.0)  # COMPASS_OFS_*
    loop_rate_hz: float = 100.0  # SCHED_LOOP_RATE: the IMU (frame) rate
    arm_pos_m: float = 5.0  # NAV_ARM_POS_M
    arm_yaw_rad: float = math.radians(5.0)  # NAV_ARM_YAW_DEG


class _Sample(NamedTuple):
    t_s: float
    dt: float
    h: tuple[float, float]
    p: float
    r: float
    phi: float
    theta: float
    psi_mag: float | None


class NavEstimator:
    """The EKF, its delay buffer and output predictor, fed one SensorFrame at a time."""

    def __init__(self, origin: tuple[float, float, float], config: NavConfig | None = None
                 ) -> None:
        self.origin = origin
        self.cfg = config or NavConfig()
        self.ekf = PlanarEkf(self.cfg.noise)
        self.tilt = TiltFilter()
        self.delay_samples = round(self.cfg.gps_delay_s * self.cfg.loop_rate_hz)
        self.out = OutputPredictor(self.delay_samples, self.cfg.tau_output_s)
        self._buf: deque[_Sample] = deque()
        self._t_s: float | None = None
        self._acc = (0.0, 0.0)  # inertial acceleration of the last frame [m/s^2]
        self._last_gps_t_s = -math.inf  # last 3-D fix received (present time)
        self._last_gps_yaw_t_s = -math.inf
        self.state: tuple[float, float, float, float, float, float] | None = None
        self.gps_xy: tuple[float, float] | None = None  # this frame's fix, local ENU
        self.gps_fused = False

    # ------------------------------------------------------------------ inputs
    @property
    def filter_time_s(self) -> float:
        """The delayed horizon the filter runs on."""
        return (self._t_s or 0.0) - self.delay_samples / self.cfg.loop_rate_hz

    def _r_pos(self, gps: GpsFix) -> float:
        eph = gps.eph_m if math.isfinite(gps.eph_m) else 0.0
        return max(eph, self.cfg.gps_pos_noise_m) ** 2

    def _gps_local(self, gps: GpsFix) -> tuple[float, float]:
        return planar_local_m(gps.lat_deg, gps.lon_deg, self.origin)

    def _uses_compass(self, t_s: float) -> bool:
        src = self.cfg.yaw_source
        return src == YAW_COMPASS or (src == YAW_GPS_COMPASS_FALLBACK
                                      and t_s - self._last_gps_yaw_t_s > YAW_RECENT_S)

    def update(self, frame: SensorFrame) -> tuple[float, float, float, float, float, float] | None:
        """One frame -> (x, y, psi, vx, vy, psi_dot) at the frame's time, or None before
        the filter could start (no 3-D fix or no heading yet). A re-sent frame (same
        time) changes nothing."""
        t = frame.t_s
        if self._t_s is not None and t <= self._t_s:
            return self.state
        cfg = self.cfg
        dt = t - self._t_s if self._t_s is not None else 1.0 / cfg.loop_rate_hz
        gyro = frd_to_flu(frame.gyro_frd_radps)
        f = frd_to_flu(frame.accel_frd_mps2)
        ofs = cfg.compass_offsets_gauss
        mx, my, mz = frame.mag_frd_gauss
        mag = frd_to_flu((mx + ofs[0], my + ofs[1], mz + ofs[2]))
        psi_o = self.out.now[OPSI] if self.ekf.initialised else 0.0
        c, s = math.cos(psi_o), math.sin(psi_o)
        acc_b = (c * self._acc[0] + s * self._acc[1], -s * self._acc[0] + c * self._acc[1])
        phi, theta = self.tilt.update(gyro, f, acc_b, dt)
        h = level_specific_force(f, phi, theta)
        has_mag = any(v != 0.0 for v in frame.mag_frd_gauss)
        psi_mag = compass_heading(mag, phi, theta, cfg.declination_rad) if has_mag else None
        gps = frame.gps if frame.gps is not None and frame.gps.fix_type >= 3 else None
        psi_gps = None
        if gps is not None:
            self._last_gps_t_s = t
            if math.isfinite(gps.yaw_deg) and cfg.yaw_source != YAW_COMPASS:
                psi_gps = gps_heading(gps.yaw_deg, phi, theta)
                self._last_gps_yaw_t_s = t
        self.gps_xy = self._gps_local(gps) if gps is not None else None
        self.gps_fused = False
        self._t_s = t
        sample = _Sample(t, dt, h, gyro[0], gyro[2], phi, theta, psi_mag)
        if not self.ekf.initialised:
            self._start(gps, psi_gps, psi_mag, t)
        else:
            self._step(sample, gps, psi_gps)
        if not self.ekf.initialised:
            return None
        b_r = self.ekf.x[BR]
        psi_dot = yaw_rate_312(phi, theta, gyro[0], gyro[2] - b_r)
        o = self.out.now
        self.state = (float(o[OX]), float(o[OY]), float(o[OPSI]), float(o[OVX]),
                      float(o[OVY]), psi_dot)
        return self.state

    def _start(self, gps: GpsFix | None, psi_gps: float | None, psi_mag: float | None,
               t_s: float) -> None:
        psi = psi_gps if psi_gps is not None else (
            psi_mag if self.cfg.yaw_source != YAW_GPS else None)
        if gps is None or psi is None or self.gps_xy is None:
            return
        cfg = self.cfg
        self.ekf.initialise(self.gps_xy, (gps.ve_mps, gps.vn_mps), psi, self._r_pos(gps),
                            cfg.gps_vel_noise_mps ** 2, cfg.yaw_noise_rad ** 2,
                            self.filter_time_s)
        self.out.reset(self.ekf.x[:5])
        self.gps_fused = True

    def _step(self, sample: _Sample, gps: GpsFix | None, psi_gps: float | None) -> None:
        cfg, ekf = self.cfg, self.ekf
        self._buf.append(sample)
        t_f = self.filter_time_s
        if len(self._buf) > self.delay_samples:
            s = self._buf.popleft()
            ekf.predict(s.h, s.p, s.r, s.phi, s.theta, s.dt)
            if s.psi_mag is not None and self._uses_compass(s.t_s):
                ekf.fuse_yaw(s.psi_mag, cfg.yaw_noise_rad ** 2, t_f)
        if gps is not None and self.gps_xy is not None:
            resets = ekf.resets
            ekf.fuse_gps(self.gps_xy, (gps.ve_mps, gps.vn_mps), self._r_pos(gps),
                         cfg.gps_vel_noise_mps ** 2, t_f)
            if ekf.resets != resets:
                self.out.jump(ekf.last_reset_m)
            self.gps_fused = ekf.pos.fused or ekf.resets != resets
            if psi_gps is not None:
                ekf.fuse_yaw(psi_gps, cfg.yaw_noise_rad ** 2, t_f)
        # the present: this sample through the output predictor, then the correction
        o = self.out.now
        v0 = (o[OVX], o[OVY])
        hx, hy = sample.h[0] - ekf.x[6], sample.h[1] - ekf.x[7]
        c, s_ = math.cos(o[OPSI]), math.sin(o[OPSI])
        psi_dot = yaw_rate_312(sample.phi, sample.theta, sample.p, sample.r - ekf.x[BR])
        self.out.propagate((c * hx - s_ * hy, s_ * hx + c * hy), psi_dot, sample.dt)
        self.out.correct(ekf.x, sample.dt)
        # the hull's acceleration for the tilt filter: the output velocity's derivative,
        # which the GPS corrections anchor (the IMU's own would only echo the tilt)
        o = self.out.now
        k = sample.dt / (ACCEL_TAU_S + sample.dt)
        ax, ay = (o[OVX] - v0[0]) / sample.dt, (o[OVY] - v0[1]) / sample.dt
        self._acc = (self._acc[0] + k * (ax - self._acc[0]),
                     self._acc[1] + k * (ay - self._acc[1]))

    # ------------------------------------------------------------------ reporting
    def sd(self) -> tuple[float, float]:
        """(horizontal position 1-sigma [m], heading 1-sigma [rad]) of the filter."""
        P = self.ekf.P
        return math.sqrt(max(P[X, X] + P[Y, Y], 0.0)), math.sqrt(max(P[PSI, PSI], 0.0))

    def gps_lost(self) -> bool:
        return self._t_s is not None and self._t_s - self._last_gps_t_s > GPS_LOSS_S

    def status(self) -> EstimatorStatus:
        """EKF_STATUS_REPORT's content, as EKF3's updateFilterStatus and getVariances."""
        ekf = self.ekf
        if not ekf.initialised:
            return EstimatorStatus(int(EkfFlag.UNINITIALIZED))
        t = self.filter_time_s
        n = ekf.noise
        healthy = bool(np.all(np.isfinite(ekf.x))) and not (
            ekf.pos.test_ratio > 1.0 and ekf.vel.test_ratio > 1.0)
        pos_timeout = t - ekf.pos.passed_t_s > n.retry_s
        lost = self.gps_lost()
        flags = 0
        if healthy:
            flags |= EkfFlag.ATTITUDE
            if not (pos_timeout and t - ekf.vel.passed_t_s > n.retry_s):
                flags |= EkfFlag.VELOCITY_HORIZ
            if not pos_timeout:
                flags |= EkfFlag.POS_HORIZ_REL | EkfFlag.PRED_POS_HORIZ_REL
                if not lost:
                    flags |= EkfFlag.POS_HORIZ_ABS | EkfFlag.PRED_POS_HORIZ_ABS
            if not lost and ekf.pos.test_ratio >= 1.0 and t - ekf.pos.t_s <= GPS_LOSS_S:
                flags |= EkfFlag.GPS_GLITCHING
        return EstimatorStatus(
            int(flags), velocity_variance=math.sqrt(ekf.vel.test_ratio),
            pos_horiz_variance=math.sqrt(ekf.pos.test_ratio),
            compass_variance=math.sqrt(ekf.yaw.test_ratio), gps_outage=lost)

    def prearm_problem(self) -> str | None:
        """Why the estimate is not good enough to arm (None: it is)."""
        if not self.ekf.initialised:
            return "EKF3 waiting for a 3-D GPS fix and a heading"
        if self.gps_lost():
            return f"EKF3 GPS lost: no fix for more than {GPS_LOSS_S:g} s"
        sd_pos, sd_yaw = self.sd()
        cfg = self.cfg
        if sd_pos > cfg.arm_pos_m:
            return (f"EKF3 position not converged: 1-sigma {sd_pos:.2f} m > NAV_ARM_POS_M "
                    f"{cfg.arm_pos_m:g} m")
        if sd_yaw > cfg.arm_yaw_rad:
            return (f"EKF3 heading not converged: 1-sigma {math.degrees(sd_yaw):.2f} deg > "
                    f"NAV_ARM_YAW_DEG {math.degrees(cfg.arm_yaw_rad):g} deg")
        return None

    def log_row(self, t_s: float, flags: int) -> tuple[float, ...]:
        """One nav.csv row (NAV_COLUMNS) for the frame just processed."""
        nan = math.nan
        st = self.state or (nan,) * 6
        ekf, P = self.ekf, self.ekf.P
        pi, vi, yi = ekf.pos.innovation, ekf.vel.innovation, ekf.yaw.innovation
        gx, gy = self.gps_xy if self.gps_xy is not None else (nan, nan)
        return (t_s, *st, math.sqrt(P[X, X]), math.sqrt(P[Y, Y]), math.sqrt(P[VX, VX]),
                math.sqrt(P[VY, VY]), math.sqrt(P[PSI, PSI]), ekf.pos.test_ratio,
                ekf.vel.test_ratio, ekf.yaw.test_ratio, *(pi or (nan, nan)),
                *(vi or (nan, nan)), *(yi or (nan,)), gx, gy, float(self.gps_fused),
                ekf.x[BR], ekf.x[6], ekf.x[7], self.tilt.phi, self.tilt.theta, float(flags))
