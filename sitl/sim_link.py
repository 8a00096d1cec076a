"""The simulator side of the simulator link: the only `sitl` module that knows MAVLink.

PX4 simulator API over UDP; the wire contract (port, ids, PWM mapping, flags, the frame's
messages) is `links.sim`, shared with the autopilot (docs/links.md). One *frame* per
control period:

    ODOMETRY            every frame  truth: NED position/velocity of G, q FRD->NED, FRD rates
    HIL_GPS             5 Hz         (sim time; noisy)
    HIL_STATE_QUATERNION 25 Hz       truth
    ESC_TELEMETRY_1_TO_4 20 Hz       truth current / rpm / voltage per ESC
    HIL_SENSOR          every frame  IMU, mag, baro; time_usec drives the autopilot clock

HIL_SENSOR is sent LAST: it closes the frame, so an autopilot that runs its loop on
HIL_SENSOR has already received everything else stamped with the same time_usec. One
MAVLink message per datagram (what mavutil and every ground station expect).

In: HIL_ACTUATOR_CONTROLS (controls[0..3] -> PWM by `links.sim.control_to_pwm`, the
mode's armed bit, the lockstep flag); HEARTBEAT (liveness, peer address); PARAM_SET,
PARAM_REQUEST_READ and PARAM_REQUEST_LIST for the SIM_* parameters (`links.sim_params`),
queued in `param_requests` for the runner, answered with `encode_param_value`. Anything else,
or anything that does not decode (bad prefix, CRC, truncated), is dropped and counted; a
datagram never leaves parser state behind for the next one.

The peer's address is learned from its packets (the latest valid one wins, so a
restarted autopilot on a new port is found again).
"""

from __future__ import annotations

import math
import os
import select
import socket
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from links.sim import (
    ARMED_FLAG,
    DEFAULT_PORT,
    LOCKSTEP_FLAG,
    N_THRUSTERS,
    NEUTRAL_PWM_US,
    SITL_COMPID,
    SITL_SYSID,
    STANDARD_GRAVITY_MPS2,
    control_to_pwm,
    pwm_to_control,
)
from sitl.sensors import GpsSample, ImuSample, Truth

#: HIL_SENSOR fields_updated: accel (0-2), gyro (3-5), mag (6-8), abs pressure (9),
#: pressure altitude (11), temperature (12); no differential pressure on a boat.
HIL_SENSOR_FIELDS = 0x1BFF
#: ESC temperature reported [degC] (assumed: the simulator has no thermal model).
ESC_TEMPERATURE_DEGC = 25

_MSG_ACTUATORS = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
_MSG_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_MSG_BAD = mavlink.MAVLINK_MSG_ID_BAD_DATA
_MSG_PARAMS = {mavlink.MAVLINK_MSG_ID_PARAM_SET: "set",
               mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: "read",
               mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: "list"}
_NAN_COV = [math.nan] + [0.0] * 20  # covariance unknown (MAVLink: first element NaN)


@dataclass(frozen=True, slots=True)
class ActuatorMessage:
    """One decoded HIL_ACTUATOR_CONTROLS: the PWM it asks for and which frame it answers."""

    time_usec: int
    pwm_us: np.ndarray  # (4,) [us]; neutral when disarmed or the control is not finite
    armed: bool
    lockstep: bool


@dataclass(frozen=True, slots=True)
class ParamRequest:
    """A SIM_* parameter message from the autopilot: kind "set" | "read" | "list"."""

    kind: str
    name: str = ""
    value: float = math.nan
    index: int = -1


@dataclass(slots=True)
class EscSample:
    """ESC telemetry of the four thrusters (thesis order 1..4), truth."""

    voltage_v: np.ndarray
    current_a: np.ndarray
    consumed_mah: np.ndarray
    rpm: np.ndarray
    count: int


@dataclass(slots=True)
class Frame:
    """Everything sent for one frame; optional parts are None when not due."""

    truth: Truth
    imu: ImuSample
    gps: GpsSample | None = None
    state: bool = False  # HIL_STATE_QUATERNION due
    geodetic: tuple[float, float, float] | None = None  # truth lat, lon, alt (for STATE)
    esc: EscSample | None = None


@dataclass
class LinkCounters:
    """What arrived and what was dropped; reported in the status line and at exit."""

    datagrams: int = 0
    actuator: int = 0
    heartbeat: int = 0
    param: int = 0
    malformed: int = 0  # did not decode: bad prefix, CRC, length, truncated
    unexpected: int = 0  # decoded but not a message the sim link takes
    stale: int = 0  # actuator message not answering the awaited frame (counted by caller)
    sent: int = 0
    send_errors: int = 0
    unexpected_types: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("datagrams", "actuator", "heartbeat", "param",
                                              "malformed", "unexpected", "stale", "sent",
                                              "send_errors")} | {
            "unexpected_types": dict(self.unexpected_types)}


def controls_to_pwm(controls: list[float] | tuple[float, ...], armed: bool) -> np.ndarray:
    """HIL_ACTUATOR_CONTROLS controls[0..3] -> the four ESC PWMs [us].

    Disarmed or non-finite: neutral (an ESC without a valid pulse stops). Out of range
    saturates at the ends, as the ESC does (the mapping alone would not).
    """
    pwm = np.full(N_THRUSTERS, NEUTRAL_PWM_US)
    if not armed:
        return pwm
    for k in range(N_THRUSTERS):
        c = controls[k]
        if math.isfinite(c):  # checked first: min/max would turn NaN into -1
            pwm[k] = control_to_pwm(min(1.0, max(-1.0, c)))
    return pwm


def pwm_to_controls(pwm_us: np.ndarray | list[float]) -> list[float]:
    """ESC PWM [us] (4) -> the 16 HIL_ACTUATOR_CONTROLS controls (autopilot side, tests)."""
    c = [pwm_to_control(p) for p in pwm_us]
    return c + [0.0] * (16 - len(c))


class SimLink:
    """UDP socket + MAVLink codec of the sitl's end of the simulator link."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 sysid: int = SITL_SYSID, compid: int = SITL_COMPID) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
            try:
                self._sock.setsockopt(socket.SOL_SOCKET, opt, 1 << 20)
            except OSError:
                pass
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            raise OSError(f"sim link: cannot bind UDP {host}:{port}: {exc}") from exc
        self._sock.setblocking(False)
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True
        self._rx = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.peer_changes = 0
        #: SIM_* parameter messages received, oldest first; the runner takes them
        self.param_requests: list[ParamRequest] = []
        self.counters = LinkCounters()

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def close(self) -> None:
        self._sock.close()

    # ---- receive --------------------------------------------------------------------
    def wait(self, timeout_s: float) -> bool:
        """Block until a datagram is readable or timeout_s [s] passes; True if readable."""
        r, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        return bool(r)

    def poll(self, max_datagrams: int = 1_000_000) -> list[ActuatorMessage]:
        """Read the datagrams waiting now (no blocking), in order; return their actuator
        messages. Heartbeats only refresh the peer address; the rest is counted."""
        out: list[ActuatorMessage] = []
        sock = self._sock
        for _ in range(max_datagrams):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable echoed back on Linux
                continue
            self._handle(data, addr, out)
        return out

    def _reset_parser(self) -> None:
        rx = self._rx
        rx.buf = bytearray()
        rx.buf_index = 0
        rx.expected_length = mavlink.HEADER_LEN_V1 + 2

    def _handle(self, data: bytes, addr: tuple[str, int], out: list[ActuatorMessage]) -> None:
        c = self.counters
        c.datagrams += 1
        try:
            msgs = self._rx.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on hostile bytes
            msgs = None
        if msgs is None or self._rx.buf_len() > 0:  # undecodable or truncated datagram
            c.malformed += 1
            self._reset_parser()
            if not msgs:
                return
        for m in msgs:
            mid = m.get_msgId()
            if mid == _MSG_BAD:
                c.malformed += 1
                continue
            if mid == _MSG_ACTUATORS:
                c.actuator += 1
                armed = bool(m.mode & ARMED_FLAG)
                out.append(ActuatorMessage(int(m.time_usec), controls_to_pwm(m.controls, armed),
                                           armed, bool(m.flags & LOCKSTEP_FLAG)))
            elif mid == _MSG_HEARTBEAT:
                c.heartbeat += 1
            elif mid in _MSG_PARAMS:
                c.param += 1
                kind = _MSG_PARAMS[mid]
                name = "" if kind == "list" else _param_id(m.param_id)
                self.param_requests.append(ParamRequest(
                    kind, name, float(m.param_value) if kind == "set" else math.nan,
                    int(m.param_index) if kind == "read" else -1))
            else:
                c.unexpected += 1
                name = m.get_type()
                c.unexpected_types[name] = c.unexpected_types.get(name, 0) + 1
                continue
            if addr != self.peer:
                self.peer = addr
                self.peer_changes += 1

    # ---- send -----------------------------------------------------------------------
    def encode_frame(self, f: Frame) -> list[mavlink.MAVLink_message]:
        """The frame's MAVLink messages, HIL_SENSOR last (see the module docstring)."""
        mav = self._mav
        tr, t = f.truth, f.truth.t_usec
        msgs = []
        n, e, d = tr.pos_ned_m.tolist()
        vn, ve, vd = tr.vel_ned_mps.tolist()
        p, q, r = tr.rates_frd_radps.tolist()
        msgs.append(mav.odometry_encode(
            t, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, n, e, d,
            list(tr.q_ned_frd), vn, ve, vd, p, q, r, _NAN_COV, _NAN_COV, 0,
            mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100))
        if f.gps is not None:
            g = f.gps
            gvn, gve, gvd = g.vel_ned_mps.tolist()
            speed = math.hypot(gvn, gve)
            cog = round(math.degrees(math.atan2(gve, gvn)) % 360.0 * 100.0) % 36000
            # yaw: cdeg clockwise from north, 0 = none, 36000 = north (HIL_GPS.yaw)
            yaw = 0 if math.isnan(g.yaw_deg) else (round(g.yaw_deg * 100.0) % 36000 or 36000)
            fixed = g.fix_type >= 3
            msgs.append(mav.hil_gps_encode(
                t, g.fix_type, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
                round(g.alt_m * 1000.0), _u16(g.eph_m * 100.0) if fixed else 0xFFFF,
                _u16(g.epv_m * 100.0) if fixed else 0xFFFF, _u16(speed * 100.0),
                _i16(gvn * 100.0), _i16(gve * 100.0), _i16(gvd * 100.0), cog,
                12 if fixed else 0, 0, yaw))
        if f.state and f.geodetic is not None:
            lat, lon, alt = f.geodetic
            ax, ay, az = (tr.specific_force_frd_mps2 * (1000.0 / STANDARD_GRAVITY_MPS2)).tolist()
            msgs.append(mav.hil_state_quaternion_encode(
                t, list(tr.q_ned_frd), p, q, r, round(lat * 1e7), round(lon * 1e7),
                round(alt * 1000.0), _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),
                0, 0, _i16(ax), _i16(ay), _i16(az)))
        if f.esc is not None:
            s = f.esc
            cnt = s.count & 0xFFFF
            msgs.append(mav.esc_telemetry_1_to_4_encode(
                [ESC_TEMPERATURE_DEGC] * 4, [_u16(v * 100.0) for v in s.voltage_v.tolist()],
                [_u16(i * 100.0) for i in s.current_a.tolist()],
                [_u16(q) for q in s.consumed_mah.tolist()], [_u16(w) for w in s.rpm.tolist()],
                [cnt] * 4))
        imu = f.imu
        ax, ay, az = imu.accel_frd_mps2.tolist()
        gx, gy, gz = imu.gyro_frd_radps.tolist()
        mx, my, mz = imu.mag_frd_gauss.tolist()
        msgs.append(mav.hil_sensor_encode(
            t, ax, ay, az, gx, gy, gz, mx, my, mz, imu.abs_pressure_hpa, 0.0,
            imu.pressure_alt_m, imu.temperature_degc, HIL_SENSOR_FIELDS, 0))
        return msgs

    def encode_param_value(self, name: str, value: float, index: int, count: int,
                           is_int: bool) -> mavlink.MAVLink_param_value_message:
        """PARAM_VALUE of a SIM_* parameter (integers C-cast, as the autopilot's own)."""
        return self._mav.param_value_encode(
            name.encode("ascii"), float(value),
            mavlink.MAV_PARAM_TYPE_INT32 if is_int else mavlink.MAV_PARAM_TYPE_REAL32,
            count, index)

    def send(self, msgs: list[mavlink.MAVLink_message]) -> bool:
        """Send messages to the peer (one datagram each); False if no peer is known yet."""
        if self.peer is None:
            return False
        mav, sock, peer = self._mav, self._sock, self.peer
        for m in msgs:
            buf = m.pack(mav)
            mav.seq = (mav.seq + 1) & 0xFF
            try:
                sock.sendto(buf, peer)
                self.counters.sent += 1
            except OSError:  # peer socket gone (ICMP) or buffer full: telemetry may drop
                self.counters.send_errors += 1
        return True


def _param_id(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _u16(x: float) -> int:
    return min(0xFFFF, max(0, round(x)))


def _i16(x: float) -> int:
    return min(32767, max(-32768, round(x)))
