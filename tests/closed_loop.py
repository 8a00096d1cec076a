"""The vehicle (with its MAVLink services, no sockets) and the real Simulator in one
process, in lockstep as the simulator link runs them: frames with the ODOMETRY truth,
ESC telemetry at 20 Hz and a GPS fix at 5 Hz, PWM held over two 200 Hz physics steps.

Why: the operator modes are physical behaviour (hold a point in a current, arrive
within a radius, fly a turn rate); these tests measure it with the same simulator the
sitl process runs, in seconds of wall time, and send commands as decoded MAVLink."""

from __future__ import annotations

import math
import os

import numpy as np
import pymap3d

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.messages import EscSample, GpsFix, SensorFrame
from autopilot.core.params import ParamStore
from autopilot.mavlink.mission_store import MissionItem
from autopilot.mavlink.server import VehicleServer
from autopilot.mavlink.streams import StreamScheduler
from autopilot.vehicle.settings import AHRS_TRUTH
from sitl.environment import Environment
from sitl.frames import planar_truth
from sitl.simulator import Simulator
from sitl.state_index import State
from sitl.vessel import load_vessel

M = mavlink
HOME = (46.45, 6.6, 372.0)
GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
FRAME_US = 10_000


def decode(msg, sender=GCS):
    """Round-trip through the wire so the vehicle sees what a GCS client sends."""
    return sender.decode(bytearray(msg.pack(sender)))


def enu_to_latlon(x_m: float, y_m: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(x_m, y_m, 0.0, *HOME)
    return float(lat), float(lon)


class Boat:
    """One RoboBoat: VehicleServer + Simulator (sitl's thesis vessel, 13 V supply)."""

    def __init__(self, environment: Environment | None = None, seed: int = 0,
                 start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 params: dict[str, float] | None = None) -> None:
        store = ParamStore.from_table()
        store.set("AHRS_EKF_TYPE", AHRS_TRUTH)  # the frames carry truth, not sensor data
        for name, value in (params or {}).items():
            store.set(name, value)
        self.server = VehicleServer(store, StreamScheduler())
        self.v = self.server.vehicle
        self.v.sim_alive = True
        self.sim = Simulator(load_vessel(profile="thesis"), environment or Environment(),
                             seeds=seed, dt_s=0.005, fixed_voltage_v=13.0)
        X = self.sim.X
        X[0, State.X], X[0, State.Y], X[0, State.PSI] = start
        self.k = 0
        self.wall_s = 0.0
        self.consumed_mah = np.zeros(4)  # each ESC's charge counter, as the sitl's
        self.texts: list[str] = []
        self.broadcasts: list = []
        self._chunks: dict[int, list[str]] = {}
        self._vehicle_side = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.step(1)

    # --- time -------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.k * FRAME_US / 1e6

    @property
    def truth(self) -> np.ndarray:
        """x, y, psi, vx, vy, r (ENU)."""
        return planar_truth(self.sim.X)[0]

    def _frame(self) -> SensorFrame:
        tr = self.truth
        esc = None
        if self.k % 5 == 0:
            esc = EscSample(float(self.sim.voltage_v[0]), self.sim.current_a[0].copy(),
                            self.sim.rpm[0].copy(), self.consumed_mah.copy())
        gps = None
        if self.k % 20 == 0:
            lat, lon = enu_to_latlon(tr[0], tr[1])
            gps = GpsFix(lat, lon, HOME[2], 0.0, 0.0, 3)
        zero = (0.0, 0.0, 0.0)
        return SensorFrame(self.k * FRAME_US, tuple(float(c) for c in tr), zero, zero, zero,
                           esc, gps)

    def step(self, n: int = 1) -> None:
        """n frames: the vehicle answers, the simulator holds the PWM for 10 ms; the
        wall clock advances with sim time (for the joystick and setpoint timeouts)."""
        for _ in range(n):
            self.server.tick_clock(self.wall_s)
            pwm = self.v.on_frame(self._frame())
            self.sim.step(pwm if pwm is not None else None, 2)
            self.consumed_mah += self.sim.current_a[0] * (FRAME_US / 1e6) / 3.6  # A s -> mAh
            self._drain()
            self.k += 1
            self.wall_s += FRAME_US / 1e6

    def run(self, seconds: float, every=None) -> list:
        """Step for `seconds` of sim time; every(boat) is sampled each frame."""
        out = []
        for _ in range(round(seconds * 1e6 / FRAME_US)):
            self.step()
            if every is not None:
                out.append(every(self))
        return out

    def run_until(self, cond, timeout_s: float) -> float:
        """Step until cond(boat); returns the sim time it took. Raises on timeout."""
        t0 = self.t_s
        while not cond(self):
            if self.t_s - t0 > timeout_s:
                raise AssertionError(f"not within {timeout_s} s; texts: {self.texts[-8:]}")
            self.step()
        return self.t_s - t0

    def _drain(self) -> None:
        for m in self.server.take_broadcasts():
            self.broadcasts.append(m)
            if m.get_type() == "STATUSTEXT":
                self._statustext(decode(m, self._vehicle_side))

    def _statustext(self, m) -> None:
        """Join chunked texts (same id, chunk_seq 0, 1, ...) as ground stations do."""
        if m.id == 0:
            self.texts.append(m.text)
            return
        parts = self._chunks.setdefault(m.id, [])
        parts.append(m.text)
        if len(m.text) < 50:
            self.texts.append("".join(self._chunks.pop(m.id)))

    # --- ground station ---------------------------------------------------------------
    def send(self, msg) -> list:
        """One GCS message; returns the replies (their STATUSTEXTs also join `texts`)."""
        out = self.server.handle(decode(msg), self.wall_s)
        for m in out:
            if m.get_type() == "STATUSTEXT":
                self._statustext(decode(m, self._vehicle_side))
        self._drain()
        return out

    def command(self, cmd: int, *params: float, use_int: bool = False, frame: int = 0,
                x: int = 0, y: int = 0, z: float = 0.0) -> int:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        if use_int:
            msg = M.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, *p[:4], x, y, z)
        else:
            msg = M.MAVLink_command_long_message(1, 1, cmd, 0, *p)
        acks = [m for m in self.send(msg) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1
        return acks[0].result

    def mode(self, mode: int) -> int:
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def arm(self) -> None:
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED, \
            self.texts[-3:]

    def upload(self, items: list[MissionItem]) -> None:
        self.server.store.replace(M.MAV_MISSION_TYPE_MISSION, items)

    def distance_to(self, x_m: float, y_m: float) -> float:
        tr = self.truth
        return math.hypot(tr[0] - x_m, tr[1] - y_m)


def wp(seq: int, x_m: float, y_m: float, command: int = M.MAV_CMD_NAV_WAYPOINT,
       p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = math.nan,
       frame: int = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> MissionItem:
    lat, lon = enu_to_latlon(x_m, y_m)
    if command != M.MAV_CMD_NAV_WAYPOINT and math.isnan(p4):
        p4 = 0.0
    return MissionItem(seq, frame, command, param1=p1, param2=p2, param3=p3, param4=p4,
                       x=round(lat * 1e7), y=round(lon * 1e7))


def do(seq: int, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0,
       p4: float = 0.0, x: int = 0, y: int = 0) -> MissionItem:
    return MissionItem(seq, M.MAV_FRAME_MISSION, command, param1=p1, param2=p2, param3=p3,
                       param4=p4, x=x, y=y)


def home_item() -> MissionItem:
    return MissionItem(0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT,
                       x=round(HOME[0] * 1e7), y=round(HOME[1] * 1e7), z=HOME[2])
