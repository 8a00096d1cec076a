"""The telemetry key space, written once (docs/telemetry.md): what `roboboat-sitl` and
`roboboat-autopilot` publish over Zenoh, what `roboboat-view` reads, what the tests
check and what the docs table lists.

MAVLink stays the control interface; this is the data bus. Every sample is one JSON
object under `roboboat/<sysid>/<program>/<topic>`; field names end in their SI unit
(`_m`, `_rad`, `_mps`, `_n`, `_v`, `_a`, ...), arrays are per thruster (1..4, thesis
numbering), and every sample carries `t_s`, the simulation time of the frame it
describes. Periodic topics are decimated on simulation time (rate_hz > 0, a grid from
t = 0 in whole microseconds, like the simulator's MAVLink streams), event topics
(rate_hz == 0) are published when something happens. Frames are ENU / body FLU
(docs/simulator.md), as in the truth log.

No Zenoh here (links/ is pure data, both programs and the tools import it).
"""

from __future__ import annotations

from dataclasses import dataclass

#: Root of every key.
ROOT = "roboboat"
#: Zenoh port of instance 0; instance N uses DEFAULT_PORT + 10 N (as the MAVLink ports).
DEFAULT_PORT = 7447
PORT_STEP = 10
LOOPBACK = "127.0.0.1"
#: The programs that publish (the <program> part of a key).
SITL, AUTOPILOT = "sitl", "autopilot"


def port_for(instance: int) -> int:
    """Zenoh TCP port of instance N on this machine."""
    return DEFAULT_PORT + PORT_STEP * instance


def endpoint_for(instance: int) -> str:
    """The Zenoh locator the sitl of instance N listens on (everyone else connects)."""
    return f"tcp/{LOOPBACK}:{port_for(instance)}"


def key(sysid: int, program: str, topic: str) -> str:
    """roboboat/<sysid>/<program>/<topic>."""
    return f"{ROOT}/{sysid}/{program}/{topic}"


def parse_key(k: str) -> tuple[int, str, str] | None:
    """(sysid, program, topic) of a key in this space, else None."""
    parts = k.split("/")
    if len(parts) != 4 or parts[0] != ROOT or not parts[1].isdigit():
        return None
    return int(parts[1]), parts[2], parts[3]


@dataclass(frozen=True)
class Topic:
    """One key's contract: its fields (name -> meaning, the unit in the name) and its
    default rate [Hz of simulation time]; 0: published on event; None: a query
    (a Zenoh queryable answering `get`, for static data)."""

    program: str
    name: str
    rate_hz: float | None
    fields: dict[str, str]
    doc: str

    @property
    def periodic(self) -> bool:
        return bool(self.rate_hz)


_T = "simulation time of the sample [s]"

TOPICS: tuple[Topic, ...] = (
    # ---- roboboat-sitl -------------------------------------------------------------
    Topic(SITL, "truth", 25.0, {
        "t_s": _T,
        "x_m": "east of G [m]", "y_m": "north of G [m]", "z_m": "heave, up [m]",
        "phi_rad": "roll [rad]", "theta_rad": "pitch, bow down [rad]",
        "psi_rad": "yaw, CCW from east [rad]",
        "u_mps": "surge [m/s]", "v_mps": "sway [m/s]", "w_mps": "heave rate [m/s]",
        "p_radps": "roll rate [rad/s]", "q_radps": "pitch rate [rad/s]",
        "r_radps": "yaw rate [rad/s]",
        "vx_mps": "east velocity [m/s]", "vy_mps": "north velocity [m/s]",
        "q_enu_flu": "attitude quaternion (w, x, y, z), body FLU to ENU",
    }, "the simulated boat's true pose eta and body velocities nu"),
    Topic(SITL, "environment", 10.0, {
        "t_s": _T,
        "current_east_mps": "water current toward east [m/s]",
        "current_north_mps": "water current toward north [m/s]",
        "wind_east_mps": "wind toward east [m/s]", "wind_north_mps": "wind toward north [m/s]",
        "disturbance_east_n": "disturbance force, east [N]",
        "disturbance_north_n": "disturbance force, north [N]",
    }, "current, wind and the seeded disturbance force acting on the hull"),
    Topic(SITL, "esc", 10.0, {
        "t_s": _T,
        "pwm_us": "PWM applied, thrusters 1..4 [us]",
        "thrust_n": "thrust delivered, 1..4 [N]",
        "rpm": "rotor speed, 1..4 [rev/min]",
        "current_a": "ESC current, 1..4 [A]",
    }, "the four T200 ESCs"),
    Topic(SITL, "battery", 10.0, {
        "t_s": _T,
        "voltage_v": "terminal voltage [V]", "current_a": "total current [A]",
        "consumed_ah": "charge drawn [A*h]", "soc": "state of charge, 0..1",
    }, "the 4S pack (or the fixed supply)"),
    Topic(SITL, "faults", 0.0, {
        "t_s": _T, "thruster": "thesis number 1..4", "mode": "ok, dead, stuck, derated",
        "value": "stuck PWM [us] or derate factor, or null",
    }, "a thruster fault applied"),
    Topic(SITL, "events", 0.0, {
        "t_s": _T, "kind": "fit_box_exit, fit_box_return, capsize, cast_off, peer_gone, "
        "gps_outage_start, ...", "detail": "text for a person",
    }, "simulator events (fitted box, capsize, mooring, link)"),
    Topic(SITL, "vessel", None, {
        "name": "vessel name", "length_m": "hull length [m]", "beam_m": "beam [m]",
        "height_m": "height [m]", "g_to_waterline_m": "G above the waterline [m]",
        "thruster_positions_m": "4 x (x, y, z) body FLU, relative to G [m]",
        "thruster_directions": "4 x unit vector body FLU (positive thrust)",
    }, "static hull geometry, answered to a Zenoh get (the viewer draws the hull)"),
    # ---- roboboat-autopilot --------------------------------------------------------
    Topic(AUTOPILOT, "estimate", 25.0, {
        "t_s": _T, "x_m": "east [m]", "y_m": "north [m]", "psi_rad": "yaw [rad]",
        "vx_mps": "east velocity [m/s]", "vy_mps": "north velocity [m/s]",
        "r_radps": "yaw rate [rad/s]",
    }, "the state the controller believes (truth, complementary filter or EKF)"),
    Topic(AUTOPILOT, "control", 25.0, {
        "t_s": _T, "xd_m": "reference east [m]", "yd_m": "reference north [m]",
        "psid_rad": "reference heading [rad]", "vxd_mps": "reference east velocity [m/s]",
        "vyd_mps": "reference north velocity [m/s]",
        "los_x_m": "LOS look-ahead point east [m] (null without LOS)",
        "los_y_m": "LOS look-ahead point north [m] (null without LOS)",
        "e_x_m": "xd - x [m]", "e_y_m": "yd - y [m]",
        "e_xy_m": "planar distance to the reference [m]",
        "e_psi_rad": "shortest psi_d - psi [rad]",
        "tau_pid_x_n": "PID force X [N]", "tau_pid_y_n": "PID force Y [N]",
        "tau_pid_n_nm": "PID yaw moment [N*m]",
        "tau_ff_x_n": "feedforward + observer X [N]", "tau_ff_y_n": "feedforward Y [N]",
        "tau_ff_n_nm": "feedforward yaw moment [N*m]",
        "tau_x_n": "commanded X [N]", "tau_y_n": "commanded Y [N]",
        "tau_n_nm": "commanded yaw moment [N*m]",
        "thrust_cmd_n": "allocated thrusts 1..4 [N]",
        "pwm_us": "PWM commanded 1..4 [us]", "saturated": "allocation saturated",
        "f_max_n": "forward thrust limit [N]", "f_min_n": "reverse thrust limit [N]",
    }, "one control step, while a reference mode flies: the reference eta_d and the LOS "
       "point, the errors, tau from PID and feedforward and their sum (docs/control.md), "
       "the allocated thrusts, saturation and the limits met"),
    Topic(AUTOPILOT, "status", 5.0, {
        "t_s": _T, "mode": "ArduRover mode name", "mode_number": "custom_mode",
        "armed": "armed", "mode_reason": "why the mode last changed (GCS_COMMAND, "
        "MISSION_END, FAILSAFE, ...)", "sim_alive": "simulator frames arriving",
        "mission_seq": "current mission item", "mission_count":
        "items in the mission", "mission_active": "AUTO flying a plan",
        "failed_thrusters": "thrusters excluded from allocation (1..4)",
        "battery_voltage_v": "measured pack voltage [V]",
        "battery_current_a": "measured pack current [A]",
    }, "mode, arming, mission progress, failsafe causes and inputs"),
    Topic(AUTOPILOT, "statustext", 0.0, {
        "t_s": _T, "severity": "MAV_SEVERITY", "text": "the text",
    }, "every STATUSTEXT the vehicle sends"),
    Topic(AUTOPILOT, "events", 0.0, {
        "t_s": _T, "kind": "state_changed, item_reached, plan_progressed, home_set, "
        "thruster_failed, ...", "data": "the event's fields",
    }, "vehicle events as data (autopilot/vehicle/events.py)"),
    Topic(AUTOPILOT, "fence", 0.0, {
        "t_s": _T, "polygons": "list of {inclusion, xy_m: [[x, y], ...]} [m] ENU",
        "circles": "list of {inclusion, x_m, y_m, radius_m} [m] ENU",
    }, "the geofence, when the origin is known and each time the fence list changes"),
    Topic(AUTOPILOT, "info", None, {"sysid": "the vehicle's MAVLink system id"},
          "answered to a Zenoh get (a sink knows the autopilot is reachable)"),
    Topic(AUTOPILOT, "plan", 0.0, {
        "t_s": _T, "x_m": "reference track east, sampled [m]",
        "y_m": "reference track north, sampled [m]", "name": "trajectory name",
    }, "the reference track, each time a new one starts"),
)

BY_KEY: dict[tuple[str, str], Topic] = {(t.program, t.name): t for t in TOPICS}


def topic(program: str, name: str) -> Topic:
    """The contract of one topic; KeyError names it."""
    try:
        return BY_KEY[(program, name)]
    except KeyError:
        raise KeyError(f"no telemetry topic {program}/{name} (links/telemetry.py)") from None


def topics_of(program: str) -> tuple[Topic, ...]:
    return tuple(t for t in TOPICS if t.program == program)
