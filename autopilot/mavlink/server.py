"""The vehicle as ground stations see it: MAVLink services around one `Vehicle`.

`handle(msg, now, streams)` takes one GCS message and returns the replies for its
sender; `streams` is the sending link's StreamScheduler (each link keeps its own rates,
docs/links.md#streams). What goes to every ground station (STATUSTEXT, the extra
HEARTBEAT after arming or a mode change, MISSION_ITEM_REACHED, ...) collects in
`take_broadcasts()`, encoded from the vehicle's events. `stream_message(msg_id)` builds
telemetry for the wall-clock streams, `new_link_streams(serial)` a new link's rates.
No sockets: the process loop (autopilot.cli) moves the bytes.
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.core.params import ParamStore
from autopilot.mavlink import guided
from autopilot.mavlink.commands import CommandHandler, ack
from autopilot.mavlink.ftp_server import FtpServer
from autopilot.mavlink.mission_protocol import MissionProtocol
from autopilot.mavlink.mission_store import MISSION, MissionStore
from autopilot.mavlink.param_protocol import ParamProtocol
from autopilot.mavlink.statustext import statustext_msgs
from autopilot.mavlink.streams import StreamScheduler, group_rates
from autopilot.mavlink.telemetry import Telemetry
from autopilot.vehicle import events as ev
from autopilot.vehicle.control_log import ControlLog
from autopilot.vehicle.vehicle import Vehicle
from links.gcs import ACTIVE_TRACK_PATH

M = mavlink


#: AUTOPILOT_VERSION capability bits that depend on a SET_*_TARGET message being acted on.
_TARGET_CAPABILITIES = {
    "SET_POSITION_TARGET_GLOBAL_INT": M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
    "SET_POSITION_TARGET_LOCAL_NED": M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
    "SET_ATTITUDE_TARGET": M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
}
#: What every VehicleServer serves: mission protocol (mission, fence and rally lists, int
#: and float items), COMMAND_INT, C-cast float parameters, MAVLink 2.
_BASE_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)


class VehicleServer:
    """Parameter, mission, FTP and command services, telemetry and events of a vehicle."""

    #: The SET_*_TARGET messages handle() acts on (GUIDED: autopilot.mavlink.guided); each
    #: adds its capability bit to AUTOPILOT_VERSION (docs/ardurover.md#capabilities).
    TARGET_MESSAGES: frozenset[str] = frozenset({"SET_POSITION_TARGET_LOCAL_NED",
                                                 "SET_POSITION_TARGET_GLOBAL_INT"})

    def __init__(self, params: ParamStore, streams: StreamScheduler | None = None, *,
                 sysid: int = 1,
                 compid: int = 1, log: ControlLog | None = None,
                 ftp_root: Path | None = None, vehicle: Vehicle | None = None) -> None:
        self.params = params
        self.sysid, self.compid = sysid, compid
        self.store = MissionStore(max_items=int(params["MIS_MAX_ITEMS"]))
        self.vehicle = vehicle or Vehicle(params, log=log, mission=self.store)
        self.mission = MissionProtocol(self.store, sysid=sysid, compid=compid)
        self.param_proto = ParamProtocol(params, sysid=sysid, compid=compid)
        self.ftp: FtpServer | None = None
        if ftp_root is not None:
            Path(ftp_root).mkdir(parents=True, exist_ok=True)
            self.ftp = FtpServer(Path(ftp_root), self._on_file_written, sysid=sysid,
                                 compid=compid)
        self.comm_errors = 0  # set by the owner from the GCS link
        #: called with each batch of vehicle events before they become MAVLink (the
        #: process's telemetry edge listens here)
        self.event_hooks: list = []
        self.telemetry = Telemetry(self.vehicle, sysid=sysid,
                                   mission_current_msg=self.mission.mission_current_msg,
                                   capabilities=self.capabilities,
                                   comm_errors=lambda: self.comm_errors)
        #: the rates of a link that is not told apart (callers without a GcsLink)
        self.streams = streams or self.new_link_streams(0)
        #: the rates of the link the message being handled came from
        self.link_streams = self.streams
        self.commands = CommandHandler(self)
        self._now_wall_s = 0.0
        self.store.add_change_listener(self._on_mission_changed)
        self.store.add_current_listener(lambda _seq: self.vehicle.on_mission_current_changed())
        self.mission.add_reset_listener(self.vehicle.restart_mission)
        params.add_listener(self._on_param)

    # ------------------------------------------------------------------ identity
    def capabilities(self) -> int:
        """AUTOPILOT_VERSION.capabilities: one bit for every service this server runs."""
        caps = _BASE_CAPABILITIES
        if self.ftp is not None:
            caps |= M.MAV_PROTOCOL_CAPABILITY_FTP
        for kind in self.TARGET_MESSAGES:
            caps |= _TARGET_CAPABILITIES[kind]
        return caps

    def new_link_streams(self, serial: int) -> StreamScheduler:
        """A new link's rates: its SRn_ parameters, every message this vehicle builds."""
        return StreamScheduler(group_rates(self.params, serial), self.telemetry.served)

    # ------------------------------------------------------------------ wiring
    def _on_mission_changed(self, mission_type: int) -> None:
        if mission_type == MISSION:
            self.vehicle.on_mission_changed()

    def _on_param(self, name: str, _old: object, _new: object) -> None:
        if name == "MIS_MAX_ITEMS":
            self.store.set_max_items(MISSION, int(self.params[name]))

    def _on_file_written(self, path: str, data: bytes) -> tuple[bool, str]:
        """FTP callback: the active track file becomes the AUTO plan if it is valid; on
        refusal the FTP server says why and keeps the old file (the old plan stays)."""
        if path.lstrip("/") != ACTIVE_TRACK_PATH.lstrip("/"):
            return True, ""
        why = self.vehicle.load_track_file(data)
        return why is None, why or ""

    # ------------------------------------------------------------------ events
    def take_broadcasts(self) -> list:
        """The vehicle's events as MAVLink messages for every ground station."""
        out: list = []
        events = self.vehicle.take_events()
        for hook in self.event_hooks:
            hook(events)
        for e in events:
            if isinstance(e, ev.StatusText):
                out += statustext_msgs(e.severity, e.text)
            elif isinstance(e, ev.StateChanged):
                out.append(self.telemetry.heartbeat())
            elif isinstance(e, ev.ItemReached):
                out.append(M.MAVLink_mission_item_reached_message(e.seq))
            elif isinstance(e, ev.PlanProgressed):
                out.append(self.telemetry.mission_current())
            elif isinstance(e, ev.FailsafeChanged) and e.type == "fence":
                status = self.telemetry.fence_status()  # at once, as AC_Fence on a breach
                if status is not None:
                    out.append(status)
            elif isinstance(e, ev.HomeSet):
                home = self.telemetry.home_position()
                if home is not None:
                    out.append(home)
        return out

    # ------------------------------------------------------------------ GCS messages
    def _for_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def handle(self, msg, now_s: float, streams: StreamScheduler | None = None) -> list:
        """One GCS message -> replies for its sender; `streams`: the sending link's."""
        self.tick_clock(now_s)
        self.link_streams = streams or self.streams
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self.commands.handle(msg) if self._for_us(msg) else []
        if kind == "SET_MODE":
            if msg.target_system != self.sysid:
                return []
            why = self.vehicle.set_mode(int(msg.custom_mode))
            return [ack(M.MAVLINK_MSG_ID_SET_MODE,
                        M.MAV_RESULT_ACCEPTED if why is None else M.MAV_RESULT_DENIED, msg)]
        # --- the operator's vehicle: GCS liveness, sticks, GUIDED targets (guided.py)
        if kind == "HEARTBEAT":
            if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
                self.vehicle.gcs_seen(now_s)
            return []
        if kind == "MANUAL_CONTROL":
            # ArduRover's handle_manual_control: only the owning GCS, only for us
            if msg.target == self.sysid and msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
                self.vehicle.gcs_seen(now_s)
                self.vehicle.manual_control(msg.y, msg.z, msg.r, now_s)
            return []
        if kind in self.TARGET_MESSAGES:
            if self._for_us(msg):
                guided.position_target(self.vehicle, msg)
            return []
        if kind in ("MISSION_ITEM", "MISSION_ITEM_INT") and int(msg.current) in (2, 3):
            return guided.mission_item_target(self.vehicle, msg) if self._for_us(msg) else []
        if kind == "REQUEST_DATA_STREAM":
            if self._for_us(msg):
                self.link_streams.set_data_stream(int(msg.req_stream_id),
                                                  float(msg.req_message_rate),
                                                  bool(msg.start_stop))
            return []
        if kind == "TIMESYNC":  # a request (tc1 = 0) is answered, as ArduPilot does
            return [self.telemetry.timesync_reply(int(msg.ts1))] if msg.tc1 == 0 else []
        if kind == "SYSTEM_TIME":  # a ground station's clock sets the vehicle's RTC
            self.telemetry.clock.set_unix_time(int(msg.time_unix_usec))
            return []
        if kind in ParamProtocol.MESSAGE_TYPES:  # a list goes to the asking link only
            return self.param_proto.handle(msg, now_s, self.link_streams)
        if kind in MissionProtocol.MESSAGE_TYPES:
            return self.mission.handle(msg, now_s)
        if kind == "FILE_TRANSFER_PROTOCOL" and self.ftp is not None:
            return self.ftp.handle(msg, now_s)
        return []

    def take_param_echoes(self) -> list:
        """PARAM_VALUE of the PARAM_SET just handled, if accepted, for every ground
        station but its sender (ParamProtocol.take_echoes)."""
        return self.param_proto.take_echoes()

    def tick_clock(self, now_s: float) -> None:
        self._now_wall_s = now_s
        self.vehicle.tick(now_s)

    def tick(self, now_s: float) -> list:
        """Protocol timers (wall clock); returns messages for all GCS."""
        self.tick_clock(now_s)
        out = self.param_proto.tick(now_s) + self.mission.tick(now_s)
        if self.ftp is not None:
            out += self.ftp.tick(now_s)
        return out

    def link_messages(self, now_s: float) -> dict[StreamScheduler, list]:
        """What is due for one link only, keyed by that link's StreamScheduler: the next
        chunk of a parameter list it asked for."""
        return self.param_proto.link_chunks(now_s)

    def request_message(self, msg_id: int) -> tuple[int, list]:
        """MAV_CMD_REQUEST_MESSAGE: (MAV_RESULT, [the message])."""
        if msg_id in self.telemetry.served:
            m = self.stream_message(msg_id, self._now_wall_s)
            return (M.MAV_RESULT_ACCEPTED, [m]) if m is not None else (M.MAV_RESULT_FAILED, [])
        return M.MAV_RESULT_UNSUPPORTED, []

    def stream_message(self, msg_id: int, now_s: float):
        """Build one telemetry message (None when there is nothing to report yet)."""
        self.tick_clock(now_s)
        return self.telemetry.build(msg_id)
