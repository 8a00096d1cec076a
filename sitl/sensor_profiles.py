"""Sensor profiles: what a real board and receiver would report, from their datasheets.

`sitl/data/sensors.toml` holds the board (IMU, compass) and the profiles (`ideal`,
`gnss`, `rtk`), every number with its source (docs/simulator.md#sensor-profiles). A
profile becomes the `SensorNoise` the sensor models draw from: noise densities are
turned into the sigma of one frame's sample (density * sqrt(frame rate): the IMU
averages its samples over the frame), CEP figures were already converted to a 1-sigma
per axis in the file. Loaded once, validated (units exactly as written, ranges), errors
name the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from datafile import DataFileError, Table
from links.sim import STANDARD_GRAVITY_MPS2
from sitl.sensors import SensorNoise

DATA_FILE = Path(__file__).with_name("data") / "sensors.toml"

_PROFILE_KEYS = ("description", "gps_pos_m", "gps_tau_s", "gps_vel_mps", "gps_alt_m",
                 "gps_latency_s", "gps_rate_hz", "gps_yaw_deg", "imu", "compass")


class SensorProfileError(DataFileError):
    """The sensor file or a profile name is invalid; the message names file and field."""


@dataclass(frozen=True)
class SensorProfile:
    """One named profile: the noise model, the GPS rate, and where each number came from."""

    name: str
    description: str
    noise: SensorNoise
    gps_rate_hz: float
    sources: dict[str, str] = field(default_factory=dict)

    def with_hard_iron(self, offset_frd_gauss: tuple[float, float, float]) -> SensorProfile:
        """The same profile with another compass hard-iron offset (what-if runs)."""
        return replace(self, noise=replace(self.noise, mag_hard_iron_gauss=tuple(
            float(v) for v in offset_frd_gauss)))


def profile_names(path: Path | str = DATA_FILE) -> tuple[str, ...]:
    return tuple(Table.read(path, SensorProfileError).table("profile"))


def load_sensor_profile(name: str, frame_hz: float = 100.0,
                        path: Path | str = DATA_FILE) -> SensorProfile:
    """Profile `name` for frames at frame_hz [Hz]."""
    doc = Table.read(path, SensorProfileError)
    doc.check_keys(("imu", "compass", "profile"), required=("imu", "compass", "profile"))
    profiles = doc.table("profile")
    if name not in profiles:
        raise profiles.error(None, f"unknown sensor profile {name!r} (known: "
                             f"{', '.join(profiles)})")
    p = profiles.table(name)
    p.check_keys(_PROFILE_KEYS, required=_PROFILE_KEYS)
    sources: dict[str, str] = {}

    def q(table: Table, key: str, unit: str, lo: float = 0.0, hi: float = math.inf) -> float:
        value, source = table.quantity(key, unit=unit, lo=lo, hi=hi)
        sources[key] = source
        return value

    root_hz = math.sqrt(frame_hz)
    imu, compass = doc.table("imu"), doc.table("compass")
    imu.check_keys(("gyro_density_dps_rthz", "accel_density_ug_rthz", "gyro_bias_dps",
                    "gyro_bias_drift_dps", "accel_bias_mg", "accel_bias_drift_mg",
                    "bias_tau_s"))
    compass.check_keys(("noise_mgauss", "hard_iron_mgauss"))
    board = {}
    if p.boolean("imu"):
        g = STANDARD_GRAVITY_MPS2
        board |= dict(
            gyro_radps=math.radians(q(imu, "gyro_density_dps_rthz", "deg/s/sqrt(Hz)", hi=1.0))
            * root_hz,
            accel_mps2=q(imu, "accel_density_ug_rthz", "ug/sqrt(Hz)", hi=1e4) * 1e-6 * g
            * root_hz,
            gyro_bias_radps=math.radians(q(imu, "gyro_bias_dps", "deg/s", hi=10.0)),
            gyro_drift_radps=math.radians(q(imu, "gyro_bias_drift_dps", "deg/s", hi=10.0)),
            accel_bias_mps2=q(imu, "accel_bias_mg", "mg", hi=1000.0) * 1e-3 * g,
            accel_drift_mps2=q(imu, "accel_bias_drift_mg", "mg", hi=1000.0) * 1e-3 * g,
            bias_tau_s=q(imu, "bias_tau_s", "s", lo=1.0, hi=1e6))
    else:
        board |= dict(gyro_radps=0.0, accel_mps2=0.0)
    if p.boolean("compass"):
        board["mag_gauss"] = q(compass, "noise_mgauss", "mGauss", hi=100.0) * 1e-3
        entry = compass.table("hard_iron_mgauss")
        entry.check_keys(("value", "unit", "source"), required=("value", "unit", "source"))
        if entry.text("unit") != "mGauss":
            raise entry.error("unit", f"expected 'mGauss', got {entry.text('unit')!r}")
        hx, hy, hz = entry.numbers("value", length=3)
        sources["hard_iron_mgauss"] = entry.text("source", nonempty=True)
        board["mag_hard_iron_gauss"] = (hx * 1e-3, hy * 1e-3, hz * 1e-3)
    else:
        board["mag_gauss"] = 0.0
    noise = SensorNoise(
        baro_hpa=0.0 if not p.boolean("imu") else SensorNoise().baro_hpa,
        gps_pos_m=q(p, "gps_pos_m", "m", hi=100.0),
        gps_alt_m=q(p, "gps_alt_m", "m", hi=100.0),
        gps_vel_mps=q(p, "gps_vel_mps", "m/s", hi=10.0),
        gps_tau_s=q(p, "gps_tau_s", "s", hi=1e5),
        gps_latency_s=q(p, "gps_latency_s", "s", hi=1.0),
        gps_yaw_deg=q(p, "gps_yaw_deg", "deg", hi=45.0), **board)
    return SensorProfile(name, p.text("description", nonempty=True), noise,
                         q(p, "gps_rate_hz", "Hz", lo=0.1, hi=50.0), sources)
