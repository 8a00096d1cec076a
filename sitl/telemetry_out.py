"""The sitl's telemetry samples (links/telemetry.py, docs/telemetry.md): built from the
runner's state at frame boundaries, outside the physics, and handed to the Zenoh
publisher. The runner calls `frame(t_us)` once per frame and `event(...)`/`fault(...)`
when something happens; nothing here changes the simulation."""

from __future__ import annotations

from typing import TYPE_CHECKING

from links import telemetry as keys
from sitl.frames import quaternion_enu_flu
from sitl.reference import THRUST_DIRECTIONS, thruster_positions
from sitl.state_index import DISTURBANCE, WATER_CURRENT, WIND, State, Supply

if TYPE_CHECKING:
    from sitl.simulator import Simulator
    from telemetry.publisher import Publisher


class SitlTelemetry:
    """Samples of one boat (boat 0 of the simulator) for one publisher."""

    def __init__(self, pub: Publisher, sim: Simulator) -> None:
        self.pub = pub
        self.sim = sim
        self._n_events = 0  # sim.events already published
        pub.answer("vessel", self.vessel)

    def vessel(self) -> dict:
        v = self.sim.vessel
        return {"name": v.name, "length_m": v.length_m, "beam_m": v.beam_m,
                "height_m": v.height_m, "g_to_waterline_m": v.g_to_waterline_m,
                "thruster_positions_m": thruster_positions(v).tolist(),
                "thruster_directions": THRUST_DIRECTIONS.tolist()}

    def frame(self, t_us: int, pwm_us, planar) -> None:
        """The state at frame time t_us (the simulator stands there), the PWM applied
        over the frame before it and the frame's planar truth (x, y, psi, vx, vy, r)."""
        pub, sim, t_s = self.pub, self.sim, t_us * 1e-6
        if len(sim.events) > self._n_events:
            for e in sim.events[self._n_events:]:
                pub.put("events", {"t_s": e.t_s, "kind": e.kind, "detail": e.detail})
            self._n_events = len(sim.events)
        if pub.due("truth", t_us):
            x = sim.X[0].tolist()
            phi, theta, psi = x[State.PHI], x[State.THETA], x[State.PSI]
            vx, vy = float(planar[3]), float(planar[4])
            pub.put("truth", {
                "t_s": t_s, "x_m": x[State.X], "y_m": x[State.Y], "z_m": x[State.Z],
                "phi_rad": phi, "theta_rad": theta, "psi_rad": psi,
                "u_mps": x[State.U], "v_mps": x[State.V], "w_mps": x[State.W],
                "p_radps": x[State.P], "q_radps": x[State.Q], "r_radps": x[State.R],
                "vx_mps": vx, "vy_mps": vy,
                "q_enu_flu": list(quaternion_enu_flu(phi, theta, psi))})
        if pub.due("environment", t_us):
            u = sim.U[0]
            (cx, cy), (wx, wy), (fx, fy) = (u[WATER_CURRENT].tolist(), u[WIND].tolist(),
                                            u[DISTURBANCE].tolist())
            pub.put("environment", {
                "t_s": t_s, "current_east_mps": cx, "current_north_mps": cy,
                "wind_east_mps": wx, "wind_north_mps": wy,
                "disturbance_east_n": fx, "disturbance_north_n": fy})
        if pub.due("esc", t_us):
            pub.put("esc", {"t_s": t_s, "pwm_us": [float(p) for p in pwm_us],
                            "thrust_n": sim.thrust_n[0].tolist(), "rpm": sim.rpm[0].tolist(),
                            "current_a": sim.current_a[0].tolist()})
        if pub.due("battery", t_us):
            s = sim.supply[0]
            pub.put("battery", {"t_s": t_s, "voltage_v": float(sim.voltage_v[0]),
                                "current_a": float(s[Supply.CURRENT_A]),
                                "consumed_ah": float(s[Supply.CONSUMED_AH]),
                                "soc": float(s[Supply.SOC])})

    def event(self, t_s: float, kind: str, detail: str) -> None:
        self.pub.put("events", {"t_s": t_s, "kind": kind, "detail": detail})

    def fault(self, t_s: float, thruster: int, mode: str, value: float | None) -> None:
        self.pub.put("faults", {"t_s": t_s, "thruster": thruster, "mode": mode,
                                "value": value})


def start(opt, sim: Simulator) -> SitlTelemetry | None:
    """Open the session and publisher for `roboboat-sitl` (None: telemetry off)."""
    from links.gcs import sysid_for
    from telemetry.publisher import Publisher
    from telemetry.session import open_session

    session = open_session(opt.telemetry, keys.SITL, opt.instance)
    if session is None:
        return None
    return SitlTelemetry(Publisher(session, sysid_for(opt.instance), keys.SITL,
                                   opt.telemetry.rates_hz), sim)
