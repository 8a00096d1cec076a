"""Samples of the key space (links/telemetry.py) -> Rerun entities (viewer.entities),
all on the simulation timeline. One `RerunSink` for any number of boats: the boat is
the key's sysid. Thread-safe (Zenoh calls back from its own threads)."""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from links import telemetry as keys
from viewer.entities import SERIES, TIMELINE, paths

#: Thruster arrow length per newton [m/N] (40 N: 0.4 m, about half the beam).
ARROW_M_PER_N = 0.01
#: Travelled path: one point per PATH_PERIOD_S, re-logged every PATH_LOG_PERIOD_S [s sim].
PATH_PERIOD_S = 0.2
PATH_LOG_PERIOD_S = 1.0


@dataclass
class _Boat:
    sysid: int
    p: dict[str, str]
    vessel: dict | None = None
    path: list[tuple[float, float, float]] = field(default_factory=list)
    next_point_s: float = 0.0
    next_log_s: float = 0.0
    samples: int = 0


class RerunSink:
    """`sample(key, payload)` for every Zenoh sample; `vessel(sysid, data)` when the
    sitl's geometry arrives; `flush()` now and then (the owner's loop): time series are
    sent in columns, a few hundred rows per call instead of one log per value, which is
    what keeps the recorder's CPU small beside a lockstep run."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._boats: dict[int, _Boat] = {}
        self._series: dict[str, tuple[list[float], list]] = {}
        self._lock = threading.Lock()
        self.received = 0
        self.last_t_s: dict[int, float] = {}
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def _scalar(self, entity: str, t_s: float, value) -> None:
        ts, vals = self._series.setdefault(entity, ([], []))
        ts.append(t_s)
        vals.append(value)

    def flush(self) -> None:
        """Send the buffered time series (one send_columns per entity)."""
        with self._lock:
            series, self._series = self._series, {}
        for entity, (ts, vals) in series.items():
            arr = np.asarray(vals, dtype=float)
            cols = rr.Scalars.columns(scalars=arr.ravel())
            if arr.ndim == 2:
                cols = cols.partition([arr.shape[1]] * arr.shape[0])
            self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=ts)],
                                  columns=cols)

    def boats(self) -> list[int]:
        with self._lock:
            return sorted(self._boats)

    def _boat(self, sysid: int) -> _Boat:
        b = self._boats.get(sysid)
        if b is None:
            b = self._boats[sysid] = _Boat(sysid, paths(sysid))
            self._static_series(b)
        return b

    def _static_series(self, b: _Boat) -> None:
        log, p = self.rec.log, b.p
        thrust_colors = [[31, 119, 180], [44, 160, 44], [148, 103, 189], [140, 86, 75],
                         [200, 60, 60], [200, 60, 60]]
        log(p["thrust"], rr.SeriesLines(names=SERIES["thrust"], colors=thrust_colors),
            static=True)
        for name in ("attitude", "disturbance"):
            log(p[name], rr.SeriesLines(names=SERIES[name]), static=True)
        log(p["psid"], rr.SeriesLines(colors=[230, 160, 40], names="psi_d"), static=True)
        log(p["psi"], rr.SeriesLines(colors=[60, 130, 230], names="psi"), static=True)

    def vessel(self, sysid: int, v: dict) -> None:
        """The hull box (real dimensions) and the thrusters' places, static."""
        with self._lock:
            b = self._boat(sysid)
            b.vessel = v
            half = [v["length_m"] / 2, v["beam_m"] / 2, v["height_m"] / 2]
            self.rec.log(b.p["hull"], rr.Boxes3D(half_sizes=[half], colors=[[180, 180, 190]],
                                                  labels=[f"{v['name']} {sysid}"]),
                         static=True)

    def sample(self, key: str, payload: bytes) -> None:
        parsed = keys.parse_key(key)
        if parsed is None:
            return
        sysid, program, topic = parsed
        try:
            s = json.loads(payload)
        except ValueError:
            return
        t = s.get("t_s")
        if not isinstance(t, int | float):
            return
        with self._lock:
            b = self._boat(sysid)
            b.samples += 1
            self.received += 1
            self.last_t_s[sysid] = max(t, self.last_t_s.get(sysid, t))
            self.rec.set_time(TIMELINE, duration=float(t))
            handler = _HANDLERS.get((program, topic))
            if handler is not None:
                handler(self, b, s)

    # ---- sitl ----------------------------------------------------------------------
    def _truth(self, b: _Boat, s: dict) -> None:
        log, p = self.rec.log, b.p
        w, x, y, z = s["q_enu_flu"]
        pos = [s["x_m"], s["y_m"], s["z_m"]]
        log(p["body"], rr.Transform3D(translation=pos, quaternion=rr.Quaternion(
            xyzw=[x, y, z, w])))
        t = s["t_s"]
        self._scalar(p["psi"], t, s["psi_rad"])
        self._scalar(p["attitude"], t, [s["phi_rad"], s["theta_rad"]])
        self._scalar(p["heave"], t, s["z_m"])
        if t >= b.next_point_s:
            b.next_point_s = t + PATH_PERIOD_S
            b.path.append((s["x_m"], s["y_m"], 0.0))
        if t >= b.next_log_s and len(b.path) >= 2:
            b.next_log_s = t + PATH_LOG_PERIOD_S
            log(p["path"], rr.LineStrips3D([b.path], colors=[[40, 200, 80]], radii=0.02))

    def _esc(self, b: _Boat, s: dict) -> None:
        if b.vessel is None:
            return
        f = np.asarray(s["thrust_n"], dtype=float)
        origins = np.asarray(b.vessel["thruster_positions_m"], dtype=float)
        vectors = np.asarray(b.vessel["thruster_directions"], dtype=float) * (
            f[:, None] * ARROW_M_PER_N)
        self.rec.log(b.p["thrusters"], rr.Arrows3D(
            origins=origins, vectors=vectors, colors=[[230, 120, 30]],
            labels=[f"{i + 1}: {x:+.1f} N" for i, x in enumerate(f)]))

    def _environment(self, b: _Boat, s: dict) -> None:
        self._scalar(b.p["disturbance"], s["t_s"], [s["disturbance_east_n"],
                                                    s["disturbance_north_n"]])

    def _battery(self, b: _Boat, s: dict) -> None:
        self._scalar(b.p["voltage"], s["t_s"], s["voltage_v"])
        self._scalar(b.p["current"], s["t_s"], s["current_a"])

    def _text(self, b: _Boat, s: dict, level: str, text: str) -> None:
        self.rec.log(b.p["log"], rr.TextLog(text, level=level))

    # ---- autopilot -----------------------------------------------------------------
    def _control(self, b: _Boat, s: dict) -> None:
        log, p = self.rec.log, b.p
        t = s["t_s"]
        self._scalar(p["e_xy"], t, s["e_xy_m"])
        self._scalar(p["thrust"], t, [*s["thrust_cmd_n"], s["f_max_n"], s["f_min_n"]])
        self._scalar(p["psid"], t, s["psid_rad"])
        log(p["reference_point"], rr.Points3D([[s["xd_m"], s["yd_m"], 0.0]],
                                              colors=[[230, 160, 40]], radii=0.06))
        if s.get("los_x_m") is not None:
            log(p["los_point"], rr.Points3D([[s["los_x_m"], s["los_y_m"], 0.0]],
                                            colors=[[220, 50, 200]], radii=0.05))

    def _fence(self, b: _Boat, s: dict) -> None:
        strips, colors = [], []
        for poly in s["polygons"]:
            pts = [[x, y, 0.0] for x, y in poly["xy_m"]]
            strips.append(pts + pts[:1])
            colors.append([60, 200, 60] if poly["inclusion"] else [220, 40, 40])
        a = np.linspace(0.0, 2 * np.pi, 65)
        for c in s["circles"]:
            r = c["radius_m"]
            strips.append(np.column_stack([c["x_m"] + r * np.cos(a), c["y_m"] + r * np.sin(a),
                                           np.zeros_like(a)]))
            colors.append([60, 200, 60] if c["inclusion"] else [220, 40, 40])
        self.rec.log(b.p["fence"], rr.LineStrips3D(strips, colors=colors, radii=0.03)
                     if strips else rr.Clear(recursive=False))

    def _plan(self, b: _Boat, s: dict) -> None:
        pts = np.column_stack([s["x_m"], s["y_m"], np.zeros(len(s["x_m"]))])
        self.rec.log(b.p["track"], rr.LineStrips3D([pts], colors=[[230, 160, 40]],
                                                   radii=0.015, labels=[s.get("name", "")]))


def _statustext(sink: RerunSink, b: _Boat, s: dict) -> None:
    level = "ERROR" if s["severity"] <= 3 else "WARN" if s["severity"] <= 4 else "INFO"
    sink._text(b, s, level, s["text"])


def _event(program: str):
    def handle(sink: RerunSink, b: _Boat, s: dict) -> None:
        detail = s.get("detail") if "detail" in s else json.dumps(s.get("data", {}))
        sink._text(b, s, "DEBUG", f"{program}: {s['kind']} {detail}")
    return handle


def _fault(sink: RerunSink, b: _Boat, s: dict) -> None:
    sink._text(b, s, "WARN", f"sitl: thruster {s['thruster']} {s['mode']}"
               + (f" {s['value']:g}" if s.get("value") is not None else ""))


_HANDLERS = {
    (keys.SITL, "truth"): RerunSink._truth, (keys.SITL, "esc"): RerunSink._esc,
    (keys.SITL, "environment"): RerunSink._environment,
    (keys.SITL, "battery"): RerunSink._battery,
    (keys.SITL, "events"): _event(keys.SITL), (keys.SITL, "faults"): _fault,
    (keys.AUTOPILOT, "control"): RerunSink._control,
    (keys.AUTOPILOT, "plan"): RerunSink._plan,
    (keys.AUTOPILOT, "fence"): RerunSink._fence,
    (keys.AUTOPILOT, "statustext"): _statustext,
    (keys.AUTOPILOT, "events"): _event(keys.AUTOPILOT),
}
