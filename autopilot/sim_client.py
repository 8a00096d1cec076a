"""The autopilot's end of the simulator link (PX4 simulator MAVLink API;
docs/links.md#simulator-link).

One UDP socket, bound to an ephemeral loopback port, sending to the simulator
(127.0.0.1:4560 by default); the simulator learns our address from the first packet,
which is why a HEARTBEAT goes out at 1 Hz wall clock from the start. Never blocks:
`receive()` drains what is queued and returns the frames completed by it.

A frame is the set of messages the simulator sends for one control period. It is
complete when both HIL_SENSOR and ODOMETRY with the same time_usec have arrived;
HIL_GPS / ESC_TELEMETRY_1_TO_4 received before that completion belong to it (so, for a
deterministic lockstep run, the simulator sends them before the later of the pair, or
in the same datagram). HIL_STATE_QUATERNION (ground truth for display) is not used by
the loop. Re-sent frames (lockstep waiting at t = 0) complete again with the same
time; the vehicle decides whether to answer (only once per time).

SIM_* parameters (links.sim_params): `send_param_set` / `request_param_list` go to the
simulator; its PARAM_VALUE answers collect in `param_values` (autopilot.sim_params
relays them into the parameter store; docs/injection.md#parameters).
"""

from __future__ import annotations

import os
import socket

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.frames import (
    planar_from_odometry,
    unwrap_near,
)
from autopilot.core.messages import EscSample, GpsFix, SensorFrame
from links import sim as sim_link

M = mavlink
HEARTBEAT_PERIOD_S = 1.0
_RECV_BYTES = 65535


def actuator_message(time_usec: int, pwm_us: np.ndarray | None, armed: bool
                     ) -> mavlink.MAVLink_hil_actuator_controls_message:
    """HIL_ACTUATOR_CONTROLS answering frame time_usec (links.sim: thruster controls in
    -1..1, 0 when the outputs are not live; the outputs-live flag in mode, set while
    armed or during a motor test (Vehicle.outputs_live); the lockstep flag)."""
    controls = [0.0] * 16
    if armed and pwm_us is not None:
        for k in range(sim_link.N_THRUSTERS):
            controls[k] = sim_link.pwm_to_control(pwm_us[k])
    mode = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (sim_link.ARMED_FLAG if armed else 0)
    return M.MAVLink_hil_actuator_controls_message(int(time_usec), controls, mode,
                                                   sim_link.LOCKSTEP_FLAG)


class SimClient:
    """Non-blocking simulator link: `receive()` frames, `send_actuators()`, `tick()`."""

    def __init__(self, sim_host: str = "127.0.0.1", sim_port: int = sim_link.DEFAULT_PORT,
                 sysid: int = 1, compid: int = 1):
        self.sim_addr = (sim_host, sim_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._sensor: dict[int, mavlink.MAVLink_hil_sensor_message] = {}
        self._odom: dict[int, mavlink.MAVLink_odometry_message] = {}
        self._esc: EscSample | None = None
        self._gps: GpsFix | None = None
        self._psi_prev: float | None = None
        self._next_heartbeat_s = 0.0
        self.last_rx_wall_s: float | None = None
        self.bad_packets = 0
        self.frames_received = 0
        #: (name, value) of the simulator's PARAM_VALUE answers, oldest first
        self.param_values: list[tuple[str, float]] = []

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    # --- send -----------------------------------------------------------------------
    def _send(self, msg) -> None:
        try:
            self.sock.sendto(msg.pack(self.mav), self.sim_addr)
        except OSError:
            pass  # no simulator (yet): the link is datagram, nothing to tear down

    def send_actuators(self, time_usec: int, pwm_us: np.ndarray | None, armed: bool) -> None:
        self._send(actuator_message(time_usec, pwm_us, armed))

    def send_param_set(self, name: str, value: float, is_int: bool) -> None:
        """Forward a SIM_* PARAM_SET to the simulator (integers C-cast)."""
        self._send(M.MAVLink_param_set_message(
            sim_link.SITL_SYSID, sim_link.SITL_COMPID, name.encode("ascii"), float(value),
            M.MAV_PARAM_TYPE_INT32 if is_int else M.MAV_PARAM_TYPE_REAL32))

    def request_param_list(self) -> None:
        """Ask the simulator for every SIM_* value it applies."""
        self._send(M.MAVLink_param_request_list_message(sim_link.SITL_SYSID,
                                                        sim_link.SITL_COMPID))

    def tick(self, now_s: float) -> None:
        """HEARTBEAT at 1 Hz wall clock (also how the simulator learns our address)."""
        if now_s >= self._next_heartbeat_s:
            self._send(M.MAVLink_heartbeat_message(
                M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, M.MAV_STATE_ACTIVE, 3))
            self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S

    def alive(self, now_s: float, timeout_s: float = 1.5) -> bool:
        """A frame arrived within timeout_s of wall time (lockstep waits re-send at 10 Hz)."""
        return self.last_rx_wall_s is not None and now_s - self.last_rx_wall_s <= timeout_s

    # --- receive --------------------------------------------------------------------
    def receive(self, now_s: float) -> list[SensorFrame]:
        """Drain the socket; return the frames completed, in arrival order."""
        frames: list[SensorFrame] = []
        while True:
            try:
                data = self.sock.recv(_RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # e.g. ICMP port unreachable before the simulator is up
            try:
                msgs = self._parser.parse_buffer(data) or []
            except mavlink.MAVError:
                self.bad_packets += 1
                continue
            for msg in msgs:
                frame = self._on_message(msg)
                if frame is not None:
                    frames.append(frame)
        if frames:
            self.last_rx_wall_s = now_s
            self.frames_received += len(frames)
        return frames

    def _on_message(self, msg) -> SensorFrame | None:
        kind = msg.get_type()
        if kind == "HIL_SENSOR":
            self._sensor[msg.time_usec] = msg
            return self._complete(msg.time_usec)
        if kind == "ODOMETRY":
            self._odom[msg.time_usec] = msg
            return self._complete(msg.time_usec)
        if kind == "ESC_TELEMETRY_1_TO_4":
            self._esc = EscSample(float(np.mean(msg.voltage)) * 0.01,
                                  np.asarray(msg.current, dtype=float) * 0.01,
                                  np.asarray(msg.rpm, dtype=float),
                                  np.asarray(msg.totalcurrent, dtype=float),
                                  np.asarray(msg.temperature, dtype=float), int(msg.count[0]))
        elif kind == "HIL_GPS":
            yaw = getattr(msg, "yaw", 0)  # cdeg, 0 = none, 36000 = north
            self._gps = GpsFix(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
                               msg.vn * 0.01, msg.ve * 0.01, int(msg.fix_type),
                               msg.eph * 0.01 if msg.eph != 0xFFFF else float("nan"),
                               (yaw % 36000) * 0.01 if yaw else float("nan"))
        elif kind == "PARAM_VALUE":
            pid = msg.param_id
            if isinstance(pid, bytes):
                pid = pid.decode("ascii", errors="replace")
            self.param_values.append((str(pid).split("\x00", 1)[0], float(msg.param_value)))
        elif kind == "BAD_DATA":
            self.bad_packets += 1
        return None

    def _complete(self, time_usec: int) -> SensorFrame | None:
        if time_usec not in self._sensor or time_usec not in self._odom:
            return None
        s, o = self._sensor.pop(time_usec), self._odom.pop(time_usec)
        for stale in [t for t in self._sensor if t < time_usec]:
            del self._sensor[stale]
        for stale in [t for t in self._odom if t < time_usec]:
            del self._odom[stale]
        q = tuple(o.q)
        rates = (o.rollspeed, o.pitchspeed, o.yawspeed)
        x, y, psi, vx, vy, r = planar_from_odometry(o.x, o.y, o.vx, o.vy, q, rates)
        if self._psi_prev is not None:
            psi = unwrap_near(psi, self._psi_prev)
        self._psi_prev = psi
        frame = SensorFrame(time_usec, (x, y, psi, vx, vy, r),
                            (s.xgyro, s.ygyro, s.zgyro), (s.xacc, s.yacc, s.zacc),
                            (s.xmag, s.ymag, s.zmag), self._esc, self._gps,
                            (o.x, o.y, o.z), (o.vx, o.vy, o.vz), q, rates)
        self._esc = self._gps = None
        return frame
