"""The autopilot's telemetry samples (links/telemetry.py, docs/telemetry.md), read from
the vehicle after each answered frame and from its events, at the process's edge: the
control code below (core ... vehicle) never sees Zenoh. Nothing here changes the
vehicle; a sample is a copy of what the loop computed."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from autopilot.control.los import LosGuidance, heading_error
from autopilot.core.trajectory import look_ahead_sample
from autopilot.planning.fence import FenceError, areas_from_items
from autopilot.vehicle import events as ev
from autopilot.vehicle.modes import ModeReason
from links import telemetry as keys
from links.gcs import MissionType, Mode

if TYPE_CHECKING:
    from autopilot.vehicle.vehicle import Vehicle
    from telemetry.options import TelemetryOptions
    from telemetry.publisher import Publisher

#: Points the reference track is sampled at when a new one starts (the `plan` topic).
PLAN_POINTS = 400
def fence_shapes(items, local_m: Callable[[float, float], tuple[float, float]]) -> dict:
    """The fence list as local ENU shapes (autopilot.planning.fence reads it, as the
    fence check does): polygons and circles, each inclusion or exclusion."""
    try:
        areas = areas_from_items(items, local_m)
    except FenceError:  # refused at upload (mission_store); never stop the loop for it
        return {"polygons": [], "circles": []}
    return {"polygons": [{"inclusion": p.inclusion, "xy_m": [list(v) for v in p.vertices]}
                         for p in areas.polygons],
            "circles": [{"inclusion": c.inclusion, "x_m": c.centre[0], "y_m": c.centre[1],
                         "radius_m": c.radius_m} for c in areas.circles]}


def _mode_name(mode: int) -> str:
    try:
        return Mode(mode).name
    except ValueError:
        return str(mode)


class AutopilotTelemetry:
    """Samples of one vehicle for one publisher."""

    def __init__(self, pub: Publisher, vehicle: Vehicle) -> None:
        self.pub = pub
        self.vehicle = vehicle
        self._follower: object | None = None
        self._fence_changed = True  # published once the origin is known, then on change
        pub.answer("info", lambda: {"sysid": pub.sysid})
        if hasattr(vehicle.mission, "add_change_listener"):
            vehicle.mission.add_change_listener(self._on_list_changed)

    def _on_list_changed(self, mission_type: int) -> None:
        if mission_type == MissionType.FENCE:
            self._fence_changed = True

    def frame(self, time_usec: int) -> None:
        """After Vehicle.on_frame answered the frame at time_usec."""
        pub, v, t_s = self.pub, self.vehicle, time_usec * 1e-6
        st = v.state
        if st is not None and pub.due("estimate", time_usec):
            x, y, psi, vx, vy, r = (float(a) for a in st)
            pub.put("estimate", {"t_s": t_s, "x_m": x, "y_m": y, "psi_rad": psi,
                                 "vx_mps": vx, "vy_mps": vy, "r_radps": r})
        if self._fence_changed and v.origin is not None and hasattr(v.mission, "items"):
            self._fence_changed = False
            pub.put("fence", {"t_s": t_s, **fence_shapes(v.mission.items(MissionType.FENCE),
                                                         v.local_m)})
        out = v.last_output
        fol = v.follower
        if fol is not None and fol is not self._follower:
            self._plan(t_s, fol)
        self._follower = fol
        if out is not None and st is not None:
            self._control(time_usec, t_s, out, st, fol)
        if pub.due("status", time_usec):
            failed = sorted(i + 1 for i in v.failed_thrusters())
            cur = v.current_a
            pub.put("status", {
                "t_s": t_s, "mode": _mode_name(v.mode), "mode_number": int(v.mode),
                "armed": bool(v.armed), "mode_reason": _reason_name(v.modes.reason),
                "sim_alive": bool(v.sim_alive), "mission_seq": int(getattr(v.mission, "current_seq",
                                                                   0) or 0),
                "mission_count": int(v.mission.count()) if hasattr(v.mission, "count") else 0,
                "mission_active": bool(v.mission_active()), "failed_thrusters": failed,
                "battery_voltage_v": v.voltage_v,
                "battery_current_a": None if cur is None else float(np.sum(cur))})

    def _control(self, time_usec: int, t_s: float, out, st, fol) -> None:
        if not self.pub.due("control", time_usec):
            return
        ref, p, f, c = out.ref, out.tau_pid, out.tau_ff, out.tau_cmd
        los_x = los_y = None
        if fol is not None and isinstance(fol.guidance, LosGuidance):
            la = look_ahead_sample(fol.trajectory.path, fol.plan_time(t_s) + fol.guidance.t_lat_s)
            los_x, los_y = la.x_m, la.y_m
        ex, ey = ref.x_m - float(st[0]), ref.y_m - float(st[1])
        pwm = out.pwm_us if out.pwm_us is not None else self.vehicle.last_pwm
        self.pub.put("control", {
            "t_s": t_s, "xd_m": ref.x_m, "yd_m": ref.y_m, "psid_rad": ref.psi_rad,
            "vxd_mps": ref.vx_mps, "vyd_mps": ref.vy_mps, "los_x_m": los_x, "los_y_m": los_y,
            "e_x_m": ex, "e_y_m": ey, "e_xy_m": math.hypot(ex, ey),
            "e_psi_rad": heading_error(ref.psi_rad, float(st[2])),
            "tau_pid_x_n": p.X_n, "tau_pid_y_n": p.Y_n, "tau_pid_n_nm": p.N_nm,
            "tau_ff_x_n": f.X_n, "tau_ff_y_n": f.Y_n, "tau_ff_n_nm": f.N_nm,
            "tau_x_n": c.X_n, "tau_y_n": c.Y_n, "tau_n_nm": c.N_nm,
            "thrust_cmd_n": [float(x) for x in out.forces.f_n],
            "pwm_us": [float(x) for x in pwm], "saturated": bool(out.forces.saturated),
            "f_max_n": float(out.f_limits_n[0]), "f_min_n": float(out.f_limits_n[1])})

    def _plan(self, t_s: float, fol) -> None:
        traj = fol.trajectory
        ts = np.linspace(0.0, traj.duration_s, PLAN_POINTS)
        pts = [traj.path.evaluate(float(t)) for t in ts]
        self.pub.put("plan", {"t_s": t_s, "x_m": [p.x_m for p in pts],
                              "y_m": [p.y_m for p in pts], "name": traj.name})

    def events(self, events: list) -> None:
        """The vehicle's events of this loop turn (VehicleServer.take_broadcasts)."""
        for e in events:
            if isinstance(e, ev.StatusText):
                self.pub.put("statustext", {"t_s": e.t_s, "severity": e.severity,
                                            "text": e.text})
            else:
                data = dataclasses.asdict(e)
                t = data.pop("t_s")
                kind = _snake(type(e).__name__)
                self.pub.put("events", {"t_s": t, "kind": kind, "data": data})


def _reason_name(reason: int) -> str:
    try:
        return ModeReason(reason).name
    except ValueError:
        return str(reason)


def _snake(name: str) -> str:
    return "".join("_" + c.lower() if c.isupper() else c for c in name).lstrip("_")


def start(opt: TelemetryOptions, vehicle: Vehicle, sysid: int,
          instance: int) -> AutopilotTelemetry | None:
    """Open the session and publisher for `roboboat-autopilot` (None: telemetry off)."""
    from telemetry.publisher import Publisher
    from telemetry.session import open_session

    session = open_session(opt, keys.AUTOPILOT, instance)
    if session is None:
        return None
    return AutopilotTelemetry(Publisher(session, sysid, keys.AUTOPILOT, opt.rates_hz), vehicle)
