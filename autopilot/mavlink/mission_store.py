"""Mission, fence and rally items as stored on the vehicle, with their validation.

Why a store separate from the protocol: the transfer state machine
(`mission_protocol.py`) only moves items; what a valid item is, what the vehicle holds
and when a new list replaces the old one is decided here, once, so the executor and the
protocol agree. Conventions follow ArduPilot because the vehicle identifies as
MAV_AUTOPILOT_ARDUPILOTMEGA (docs/links.md#gcs-link):

- Item 0 of the *mission* type is home. Its uploaded content is stored, but downloads
  return the current home (set by the owner with `set_home`), as ArduPilot does;
  execution starts at item 1. Fence and rally lists have no home item.
- Items are kept in MISSION_ITEM_INT form: x/y are int32 latitude/longitude in 1e-7
  degrees. A legacy float MISSION_ITEM is converted with x*1e7 (rounded) for every
  command except the few whose x/y are not coordinates (camera/gimbal; ArduPilot's
  AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT list), which pass through.
- A new list is committed only whole: `replace` validates every item and the list,
  and on any error keeps the old list untouched. A fence list must describe areas
  (a polygon's `param1` vertices in a row, circles with a radius), or it is refused with
  MAV_MISSION_ERROR, as ArduPilot's fence loader refuses it (docs/failsafes.md#fence).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.planning.fence import FenceError, areas_from_items

M = mavlink  # short alias for the constants below

MISSION = M.MAV_MISSION_TYPE_MISSION
FENCE = M.MAV_MISSION_TYPE_FENCE
RALLY = M.MAV_MISSION_TYPE_RALLY
MISSION_TYPES = (MISSION, FENCE, RALLY)

LAT_E7_LIMIT = 900_000_000  # 90 deg
LON_E7_LIMIT = 1_800_000_000  # 180 deg

GLOBAL_FRAMES = frozenset(
    {
        M.MAV_FRAME_GLOBAL,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        M.MAV_FRAME_GLOBAL_INT,
        M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
# Items without a location may also use MAV_FRAME_MISSION (QGroundControl writes DO_*
# items that way). A location may be in MAV_FRAME_MISSION too (AP_Mission takes it as an
# absolute altitude) or above terrain (the altitude is a boat's own business anyway).
NON_LOCATION_FRAMES = GLOBAL_FRAMES | {M.MAV_FRAME_MISSION}
LOCATION_FRAMES = NON_LOCATION_FRAMES | {M.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                                         M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}

# Commands the RoboBoat runs (autopilot/planning/mission_segments.py, docs/links.md#missions).
MISSION_COMMANDS = frozenset(
    {
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_SPLINE_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        M.MAV_CMD_NAV_LOITER_TIME,
        M.MAV_CMD_NAV_LOITER_TURNS,
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        M.MAV_CMD_NAV_DELAY,
        M.MAV_CMD_CONDITION_DELAY,
        M.MAV_CMD_CONDITION_DISTANCE,
        M.MAV_CMD_CONDITION_YAW,
        M.MAV_CMD_DO_JUMP,
        M.MAV_CMD_DO_CHANGE_SPEED,
        M.MAV_CMD_DO_SET_HOME,
        M.MAV_CMD_DO_SET_ROI_LOCATION,
        M.MAV_CMD_DO_SET_ROI_NONE,
        M.MAV_CMD_DO_SET_ROI,
        M.MAV_CMD_DO_FENCE_ENABLE,
    }
)
# The rest of ArduPilot's mission command table (docs/ardurover.md#mission-commands: the table
# every vehicle type shares): accepted and stored, skipped when the mission reaches them
# ("Skipping invalid cmd #<id>"), never a reason to refuse a whole mission. Only ids in
# neither set are refused (MAV_MISSION_UNSUPPORTED, naming the item and the command).
SKIPPED_COMMANDS = frozenset(
    getattr(M, "MAV_CMD_" + name) for name in (
        "NAV_LAND", "NAV_TAKEOFF", "NAV_CONTINUE_AND_CHANGE_ALT", "NAV_LOITER_TO_ALT",
        "NAV_ALTITUDE_WAIT", "NAV_VTOL_TAKEOFF", "NAV_VTOL_LAND", "NAV_GUIDED_ENABLE",
        "NAV_PAYLOAD_PLACE", "NAV_SET_YAW_SPEED", "NAV_SCRIPT_TIME", "NAV_ATTITUDE_TIME",
        "DO_SET_MODE", "DO_JUMP_TAG", "JUMP_TAG", "DO_SET_RELAY", "DO_REPEAT_RELAY",
        "DO_SET_SERVO", "DO_REPEAT_SERVO", "DO_LAND_START", "DO_GO_AROUND", "DO_SET_REVERSE",
        "DO_CONTROL_VIDEO", "DO_DIGICAM_CONFIGURE", "DO_DIGICAM_CONTROL", "DO_MOUNT_CONFIGURE",
        "DO_MOUNT_CONTROL", "DO_SET_CAM_TRIGG_DIST", "DO_SET_CAM_TRIGG_INTERVAL",
        "DO_PARACHUTE", "DO_INVERTED_FLIGHT", "DO_GRIPPER", "DO_AUTOTUNE_ENABLE",
        "DO_SET_RESUME_REPEAT_DIST", "DO_SPRAYER", "DO_SEND_SCRIPT_MESSAGE",
        "DO_AUX_FUNCTION", "DO_GUIDED_LIMITS", "DO_ENGINE_CONTROL", "DO_CHANGE_ALTITUDE",
        "DO_WINCH", "DO_VTOL_TRANSITION", "DO_GIMBAL_MANAGER_PITCHYAW",
        "DO_GIMBAL_MANAGER_CONFIGURE", "IMAGE_START_CAPTURE", "IMAGE_STOP_CAPTURE",
        "VIDEO_START_CAPTURE", "VIDEO_STOP_CAPTURE", "SET_CAMERA_ZOOM", "SET_CAMERA_FOCUS",
        "SET_CAMERA_SOURCE",
    )
)
FENCE_COMMANDS = frozenset(
    {
        M.MAV_CMD_NAV_FENCE_RETURN_POINT,
        M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
        M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS = frozenset({M.MAV_CMD_NAV_RALLY_POINT})
ACCEPTED_COMMANDS = {
    MISSION: MISSION_COMMANDS | SKIPPED_COMMANDS,
    FENCE: FENCE_COMMANDS,
    RALLY: RALLY_COMMANDS,
}
# Commands whose x/y are a location (need a global frame and valid lat/lon).
LOCATION_COMMANDS = frozenset(
    {
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_SPLINE_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        M.MAV_CMD_NAV_LOITER_TIME,
        M.MAV_CMD_NAV_LOITER_TURNS,
        M.MAV_CMD_DO_SET_ROI_LOCATION,
    }
) | FENCE_COMMANDS | RALLY_COMMANDS
# Navigation commands: the executor reports MISSION_ITEM_REACHED for these (ArduPilot).
NAV_COMMANDS = frozenset(
    {
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_SPLINE_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_TURNS,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        M.MAV_CMD_NAV_LOITER_TIME,
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        M.MAV_CMD_NAV_DELAY,
    }
)
# x/y are not coordinates for these (ArduPilot convert_MISSION_ITEM_to_MISSION_ITEM_INT).
RAW_XY_COMMANDS = frozenset(
    {
        M.MAV_CMD_DO_DIGICAM_CONTROL,
        M.MAV_CMD_DO_DIGICAM_CONFIGURE,
        M.MAV_CMD_NAV_ATTITUDE_TIME,
        M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    }
)

_PARAM_RESULTS = (
    M.MAV_MISSION_INVALID_PARAM1,
    M.MAV_MISSION_INVALID_PARAM2,
    M.MAV_MISSION_INVALID_PARAM3,
    M.MAV_MISSION_INVALID_PARAM4,
)


class MissionItemError(ValueError):
    """An item or list was refused; `result` is the MAV_MISSION_RESULT to send."""

    def __init__(self, result: int, text: str):
        super().__init__(text)
        self.result = result


_FLOAT_FIELDS = frozenset({"param1", "param2", "param3", "param4", "z"})


def _nan_key(v: float) -> Any:
    return "nan" if isinstance(v, float) and math.isnan(v) else v


@dataclass(frozen=True, slots=True, eq=False)
class MissionItem:
    """One MISSION_ITEM_INT as stored (no target ids). Equality treats NaN == NaN,
    because NaN is a meaningful value in missions (e.g. NAV_WAYPOINT yaw "unchanged")."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0  # latitude, 1e-7 deg (raw value for RAW_XY_COMMANDS)
    y: int = 0  # longitude, 1e-7 deg
    z: float = 0.0  # altitude, m (frame decides the datum)
    mission_type: int = MISSION

    def __post_init__(self) -> None:
        # Normalise numeric types once, so validation and equality never see 1 vs 1.0.
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _FLOAT_FIELDS:
                object.__setattr__(self, f.name, float(value))
            elif not float(value).is_integer():
                raise MissionItemError(M.MAV_MISSION_ERROR, f"{f.name}={value!r} not an integer")
            else:
                object.__setattr__(self, f.name, int(value))

    def _key(self) -> tuple:
        return tuple(_nan_key(getattr(self, f.name)) for f in fields(self))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7  # division is correctly rounded: shortest decimal text

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """Build from a received MISSION_ITEM_INT or legacy MISSION_ITEM.

        Raises MissionItemError(INVALID_PARAM5_X / 6_Y) when a legacy float lat/lon is
        NaN or out of range (it cannot be converted to int32 1e-7 degrees).
        """
        kind = msg.get_type()
        if kind == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        elif kind == "MISSION_ITEM":
            x, y = _float_xy_to_int(int(msg.command), float(msg.x), float(msg.y), int(msg.seq))
        else:
            raise TypeError(f"not a mission item message: {kind}")
        return cls(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=x,
            y=y,
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", MISSION)),
        )

    @classmethod
    def from_float_fields(
        cls, seq: int, frame: int, command: int, current: int, autocontinue: int,
        params: Sequence[float], lat_deg: float, lon_deg: float, z: float,
        mission_type: int = MISSION,
    ) -> MissionItem:
        """Build from degree coordinates (files, legacy messages). Raises MissionItemError."""
        x, y = _float_xy_to_int(command, lat_deg, lon_deg, seq)
        p = [float(v) for v in params]
        return cls(seq, frame, command, current, autocontinue, p[0], p[1], p[2], p[3],
                   x, y, float(z), mission_type)

    def float_xy(self) -> tuple[float, float]:
        """x, y as a legacy MISSION_ITEM carries them (degrees, or raw)."""
        if self.command in RAW_XY_COMMANDS:
            return float(self.x), float(self.y)
        return self.lat_deg, self.lon_deg

    def to_message_int(self, target_system: int, target_component: int) -> Any:
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, self.x, self.y, self.z, self.mission_type,
        )

    def to_message_float(self, target_system: int, target_component: int) -> Any:
        x, y = self.float_xy()
        return mavlink.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command,
            self.current, self.autocontinue, self.param1, self.param2, self.param3,
            self.param4, x, y, self.z, self.mission_type,
        )


def _float_xy_to_int(command: int, x: float, y: float, seq: int) -> tuple[int, int]:
    if command in RAW_XY_COMMANDS:
        if not (math.isfinite(x) and abs(x) < 2**31):
            raise MissionItemError(M.MAV_MISSION_INVALID_PARAM5_X, f"item {seq}: bad x {x}")
        if not (math.isfinite(y) and abs(y) < 2**31):
            raise MissionItemError(M.MAV_MISSION_INVALID_PARAM6_Y, f"item {seq}: bad y {y}")
        return int(x), int(y)
    if not (math.isfinite(x) and abs(x) <= 90.0):
        raise MissionItemError(M.MAV_MISSION_INVALID_PARAM5_X, f"item {seq}: latitude {x}")
    if not (math.isfinite(y) and abs(y) <= 180.0):
        raise MissionItemError(M.MAV_MISSION_INVALID_PARAM6_Y, f"item {seq}: longitude {y}")
    return round(x * 1e7), round(y * 1e7)


def _require(ok: bool, result: int, text: str) -> None:
    if not ok:
        raise MissionItemError(result, text)


def _finite(v: float) -> bool:
    return math.isfinite(v)


def command_name(command: int) -> str:
    """MAV_CMD number -> its name without the prefix (the number if unknown)."""
    entry = M.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else str(command)


def mission_result_name(result: int) -> str:
    """MAV_MISSION_RESULT number -> its name without the prefix (the number if unknown)."""
    entry = M.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name.removeprefix("MAV_MISSION_") if entry else str(result)


# Parameters that may be NaN ("unset") per command (ArduPilot's sanity_check_params);
# every other parameter must be finite, and none may be infinite.
_NAN_ALLOWED = {M.MAV_CMD_NAV_WAYPOINT: (3,), M.MAV_CMD_NAV_LAND: (3,),
                M.MAV_CMD_NAV_TAKEOFF: (3,), M.MAV_CMD_NAV_VTOL_TAKEOFF: (3,),
                M.MAV_CMD_NAV_VTOL_LAND: (2, 3)}


def _check_params(item: MissionItem) -> None:
    """Per-command parameter ranges (MAV_CMD definitions, ArduRover usage)."""
    p = (item.param1, item.param2, item.param3, item.param4)
    where = f"item {item.seq} {command_name(item.command)}"

    def need(i: int, ok: bool, what: str) -> None:
        _require(ok, _PARAM_RESULTS[i], f"{where}: param{i + 1}={p[i]:g} {what}")

    c = item.command
    nan_ok = _NAN_ALLOWED.get(c, ())
    for i in range(4):
        need(i, _finite(p[i]) or (math.isnan(p[i]) and i in nan_ok),
             "must be a finite number")
    if c in (M.MAV_CMD_NAV_SPLINE_WAYPOINT, M.MAV_CMD_NAV_LOITER_TURNS):
        need(0, p[0] >= 0, "must be >= 0 (hold s / turns)")
    elif c in (M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE):
        need(0, p[0] >= 0, "must be >= 0 (s / m)")
    elif c == M.MAV_CMD_DO_FENCE_ENABLE:
        need(0, p[0] in (0.0, 1.0, 2.0), "must be 0 (disable), 1 (enable) or 2 (floor only)")
    if c == M.MAV_CMD_NAV_WAYPOINT:
        need(0, _finite(p[0]) and p[0] >= 0, "hold time must be >= 0 s")
        need(1, _finite(p[1]) and p[1] >= 0, "acceptance radius must be >= 0 m")
        need(3, math.isnan(p[3]) or _finite(p[3]), "yaw must be finite or NaN")
    elif c == M.MAV_CMD_NAV_LOITER_TIME:
        need(0, _finite(p[0]) and p[0] >= 0, "loiter time must be >= 0 s")
    elif c == M.MAV_CMD_NAV_DELAY:
        need(0, _finite(p[0]) and p[0] >= -1, "delay must be >= -1 s")
    elif c == M.MAV_CMD_CONDITION_YAW:
        need(0, _finite(p[0]), "angle must be finite")
        need(1, _finite(p[1]) and p[1] >= 0, "rate must be >= 0 deg/s")
        need(2, p[2] in (-1.0, 0.0, 1.0), "direction must be -1, 0 or 1")
        need(3, p[3] in (0.0, 1.0), "relative flag must be 0 or 1")
    elif c == M.MAV_CMD_DO_JUMP:
        need(0, _finite(p[0]) and p[0].is_integer() and p[0] >= 1, "target must be an item >= 1")
        need(1, _finite(p[1]) and p[1].is_integer() and p[1] >= -1, "repeat must be >= -1")
    elif c == M.MAV_CMD_DO_CHANGE_SPEED:
        need(1, _finite(p[1]) and p[1] >= -2, "speed must be >= 0 m/s (-1/-2: no change)")
    elif c == M.MAV_CMD_DO_SET_HOME:
        need(0, p[0] in (0.0, 1.0), "must be 0 (given location) or 1 (current)")


def _unsupported(item: MissionItem, mission_type: int) -> str:
    kind = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}[mission_type]
    known = item.command in M.enums["MAV_CMD"]
    what = f"command {item.command} ({command_name(item.command)})" if known else (
        f"command {item.command}")
    return (f"item {item.seq}: {what} is not in ArduPilot's {kind} command table; "
            f"the whole upload is refused and the stored {kind} kept")


def validate_item(item: MissionItem, mission_type: int | None = None) -> None:
    """Refuse an item that the vehicle cannot store or execute (MissionItemError).

    Checks, in order: mission_type, command (MAV_MISSION_UNSUPPORTED), frame
    (UNSUPPORTED_FRAME), lat/lon range (INVALID_PARAM5_X / 6_Y), altitude finite
    (INVALID_PARAM7), per-command params (INVALID_PARAM1..4).
    """
    mt = item.mission_type if mission_type is None else mission_type
    _require(item.mission_type == mt, M.MAV_MISSION_INVALID,
             f"item {item.seq}: mission_type {item.mission_type}, expected {mt}")
    accepted = ACCEPTED_COMMANDS.get(mt)
    _require(accepted is not None, M.MAV_MISSION_UNSUPPORTED, f"mission_type {mt} unsupported")
    is_home = mt == MISSION and item.seq == 0
    _require(item.command in accepted or (is_home and item.command == 0),
             M.MAV_MISSION_UNSUPPORTED, _unsupported(item, mt))
    has_location = item.command in LOCATION_COMMANDS or is_home or (
        item.command == M.MAV_CMD_DO_SET_HOME and item.param1 == 0.0
    )
    frames = LOCATION_FRAMES if has_location else NON_LOCATION_FRAMES
    if item.command not in SKIPPED_COMMANDS:
        _require(item.frame in frames, M.MAV_MISSION_UNSUPPORTED_FRAME,
                 f"item {item.seq} {command_name(item.command)}: frame {item.frame} "
                 f"unsupported (expected one of {sorted(frames)})")
    if item.command not in RAW_XY_COMMANDS:
        _require(abs(item.x) <= LAT_E7_LIMIT, M.MAV_MISSION_INVALID_PARAM5_X,
                 f"item {item.seq}: latitude {item.x * 1e-7:.7f} out of range")
        _require(abs(item.y) <= LON_E7_LIMIT, M.MAV_MISSION_INVALID_PARAM6_Y,
                 f"item {item.seq}: longitude {item.y * 1e-7:.7f} out of range")
    if has_location:
        _require(_finite(item.z), M.MAV_MISSION_INVALID_PARAM7,
                 f"item {item.seq}: altitude {item.z} not finite")
    if not is_home and item.command not in SKIPPED_COMMANDS:
        _check_params(item)


def validate_list(items: Sequence[MissionItem], mission_type: int, max_items: int) -> None:
    """Whole-list checks: capacity, consecutive seq, item checks, DO_JUMP targets."""
    _require(len(items) <= max_items, M.MAV_MISSION_NO_SPACE,
             f"{len(items)} items, capacity {max_items}")
    for i, item in enumerate(items):
        _require(item.seq == i, M.MAV_MISSION_INVALID_SEQUENCE, f"item {i} has seq {item.seq}")
        validate_item(item, mission_type)
    if mission_type == FENCE:  # polygons whole, circles with a radius (AC_PolyFence_loader)
        try:
            areas_from_items(items, lambda lat, lon: (lat, lon))
        except FenceError as exc:
            raise MissionItemError(M.MAV_MISSION_ERROR, str(exc)) from None
    for item in items:
        if item.command == M.MAV_CMD_DO_JUMP:
            target = int(item.param1)
            _require(1 <= target < len(items) and target != item.seq,
                     M.MAV_MISSION_INVALID_PARAM1,
                     f"item {item.seq} DO_JUMP: target {target} not in 1..{len(items) - 1}")


MissionListener = Callable[[int], None]
CurrentListener = Callable[[int], None]


class MissionStore:
    """The vehicle's mission, fence and rally lists, home, and the current item.

    Listeners: `add_change_listener(cb)` gets the mission_type after every commit or
    clear (the executor restarts its plan); `add_current_listener(cb)` gets the new
    current seq after every change of `current_seq`, whoever made it.
    """

    def __init__(self, max_items: int = 700, max_fence_items: int = 100,
                 max_rally_items: int = 20):
        self._max = {MISSION: max_items, FENCE: max_fence_items, RALLY: max_rally_items}
        self._items: dict[int, tuple[MissionItem, ...]] = {t: () for t in MISSION_TYPES}
        self._home: MissionItem | None = None
        self._current_seq = 0
        self._change_listeners: list[MissionListener] = []
        self._current_listeners: list[CurrentListener] = []

    # --- capacity / lookup --------------------------------------------------------
    def max_items(self, mission_type: int) -> int:
        self._check_type(mission_type)
        return self._max[mission_type]

    def set_max_items(self, mission_type: int, n: int) -> None:
        """Change the capacity (e.g. from MIS_MAX_ITEMS); stored lists are kept."""
        self._check_type(mission_type)
        if n < 1:
            raise ValueError(f"capacity must be >= 1, got {n}")
        self._max[mission_type] = n

    @staticmethod
    def _check_type(mission_type: int) -> None:
        if mission_type not in MISSION_TYPES:
            raise MissionItemError(M.MAV_MISSION_UNSUPPORTED,
                                   f"mission_type {mission_type} unsupported")

    def items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """Items exactly as uploaded and committed."""
        self._check_type(mission_type)
        return self._items[mission_type]

    def download_items(self, mission_type: int = MISSION) -> tuple[MissionItem, ...]:
        """Items as a ground station downloads them: for the mission type item 0 is the
        current home (ArduPilot convention) when home is set."""
        stored = self.items(mission_type)
        if mission_type != MISSION or self._home is None:
            return stored
        return (self._home, *stored[1:])

    def count(self, mission_type: int = MISSION) -> int:
        return len(self.download_items(mission_type))

    # --- home ---------------------------------------------------------------------
    @property
    def home(self) -> MissionItem | None:
        return self._home

    def set_home(self, lat_e7: int, lon_e7: int, alt_m: float) -> MissionItem:
        """Set home (AMSL altitude); item 0 of downloads reports it."""
        home = MissionItem(seq=0, frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT,
                           x=int(lat_e7), y=int(lon_e7), z=float(alt_m))
        validate_item(home, MISSION)
        self._home = home
        return home

    # --- change -------------------------------------------------------------------
    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Atomically replace a list; raises MissionItemError and keeps the old list."""
        self._check_type(mission_type)
        new = tuple(items)
        validate_list(new, mission_type, self._max[mission_type])
        self._items[mission_type] = new
        self._after_change(mission_type)

    def clear(self, mission_type: int = MISSION) -> None:
        """Remove all items of a type (MAV_MISSION_TYPE_ALL clears all three)."""
        types = MISSION_TYPES if mission_type == M.MAV_MISSION_TYPE_ALL else (mission_type,)
        for t in types:
            self._check_type(t)
            self._items[t] = ()
            self._after_change(t)

    def _after_change(self, mission_type: int) -> None:
        if mission_type == MISSION:
            self._set_current(1 if len(self._items[MISSION]) > 1 else 0)
        for cb in list(self._change_listeners):
            cb(mission_type)

    # --- current item -------------------------------------------------------------
    @property
    def current_seq(self) -> int:
        """Mission item being (or to be) executed; 0 when there is no mission."""
        return self._current_seq

    def set_current(self, seq: int) -> bool:
        """Make `seq` the current mission item; False (unchanged) if out of range.

        seq 0 (home) maps to 1: execution starts at item 1 (ArduPilot convention).
        """
        n = len(self._items[MISSION])
        if seq == 0 and n > 1:
            seq = 1
        if not 1 <= seq < n:
            return False
        self._set_current(seq)
        return True

    def _set_current(self, seq: int) -> None:
        if seq == self._current_seq:
            return
        self._current_seq = seq
        for cb in list(self._current_listeners):
            cb(seq)

    def add_change_listener(self, cb: MissionListener) -> None:
        self._change_listeners.append(cb)

    def add_current_listener(self, cb: CurrentListener) -> None:
        self._current_listeners.append(cb)
