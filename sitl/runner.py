"""The sitl process's work: one simulated boat scheduled against the simulator link.

Physics is `sitl.simulator.Simulator`; this module only decides when it steps, with
which PWM, and what goes out on the link (`sitl.sim_link`) and into the truth log
(docs/simulator.md describes the two clocks):

- Lockstep: the t = 0 frame is re-sent at 10 Hz wall clock until the first
  HIL_ACTUATOR_CONTROLS answers it, so ground-station uploads and arming happen at sim
  time 0; then each actuator message answering the current frame holds its PWM for one
  frame (`Simulator.step(pwm, physics_hz // frame_hz)`, as rehearsal/offline.py steps)
  and the next frame goes out at once. Nothing depends on the wall clock, so runs repeat
  exactly. No actuator message for `peer_timeout_s` wall seconds means the peer is gone:
  PWM goes neutral at once and the sitl free-runs in real time until the peer answers.
- Real time: each physics step is paced to the wall clock x `speed`; the latest PWM
  applies at every physics step; a PWM not refreshed for `esc_timeout_s` sim seconds
  goes neutral, like a real ESC losing its pulse. Step lateness is recorded (p99 in the
  status line and the summary).
- start / prespin / faults follow rehearsal/offline.py, so the two paths can be compared
  row by row: the start pose is written into the state; with prespin the ESC lag states
  start at the steady thrust of the first actuator command; a fault applies at the first
  frame (lockstep) or physics step (real time) whose time is >= its time.
- moored: the hull is held at its start pose, at rest, until the first actuator message
  that says armed, while sim time, environment and ESCs run on. In real time this keeps
  the boat where the mission starts while a ground station uploads it (lockstep needs no
  mooring: its clock waits for the autopilot).
SIGINT/SIGTERM stop cleanly: truth.csv flushed, events.json and sitl_summary.json
written, drop counts reported.
"""

from __future__ import annotations

import logging
import math
import signal
import sys
import time
from array import array
from pathlib import Path

import numpy as np

from links.sim import N_THRUSTERS, NEUTRAL_PWM_US
from links.sim_params import SIM_PARAM_NAMES, SIM_PARAMS
from sitl.conditions import run_conditions
from sitl.esc import charge_mah
from sitl.options import SitlOptions
from sitl.sensor_faults import GpsFaultSchedule
from sitl.sensors import SensorSuite, sample_truth
from sitl.sim_link import EscSample, Frame, ParamRequest, SimLink
from sitl.sim_params import SimParams
from sitl.simulator import Simulator
from sitl.state_index import DISTURBANCE, WATER_CURRENT, WIND, State, Supply
from sitl.telemetry_out import SitlTelemetry
from sitl.telemetry_out import start as start_telemetry
from sitl.thrust_curve import load_t200_table
from sitl.truth_log import TruthLog
from sitl.vessel import VesselFileError, load_vessel

log = logging.getLogger("roboboat.sitl")

#: Re-send period of the t = 0 frame before the first actuator message (lockstep) [s wall].
RESEND_PERIOD_S = 0.1
#: Lateness beyond which real-time pacing re-anchors instead of racing to catch up [s].
REANCHOR_LATENESS_S = 0.5
_WAIT_SLICE_S = 0.05  # longest blocking wait, so signals and status are never late


class _Decimator:
    """Due every period_us of sim time from t = 0; integer microseconds, so a rate stays
    exact over any run length and two runs decimate identically."""

    def __init__(self, rate_hz: float) -> None:
        self.period_us = max(1, round(1e6 / rate_hz))
        self.next_us = 0

    def due(self, t_us: int) -> bool:
        if t_us >= self.next_us:
            self.next_us = (t_us // self.period_us + 1) * self.period_us
            return True
        return False


class SitlRunner:
    """One simulated boat behind one simulator link: owns the clock, the PWM in force and
    everything that must be identical between two lockstep runs."""

    def __init__(self, opt: SitlOptions, link: SimLink, truth_log: TruthLog | None) -> None:
        self.opt = opt
        #: Zenoh telemetry (sitl.telemetry_out), set by run(); None: off.
        self.telemetry: SitlTelemetry | None = None
        self.link = link
        self.tlog = truth_log
        self.sim = Simulator(load_vessel(opt.vessel, profile=opt.profile), opt.environment,
                             seeds=opt.seed, dt_s=1.0 / opt.physics_hz,
                             fixed_voltage_v=opt.supply_v)
        _compile_step(self.sim, opt)
        if opt.start is not None:  # as rehearsal/offline.py's initial pose
            x0, y0, psi0, u0, v0, r0 = opt.start
            X = self.sim.X
            X[0, State.X], X[0, State.Y], X[0, State.PSI] = x0, y0, psi0
            X[0, State.U], X[0, State.V], X[0, State.R] = u0, v0, r0
        self.sensors = SensorSuite(opt.noise, opt.home, opt.seed)
        self.gps_faults = GpsFaultSchedule(opt.gps_faults)
        self.params = SimParams(self.sim, self.sensors, opt.seed)
        self.nsub = opt.physics_hz // opt.frame_hz
        self.frame_us = 1_000_000 // opt.frame_hz
        self.frame_dt_s = self.frame_us * 1e-6
        self.k = 0  # frame index: the state in the current frame is at k * frame_us
        self.neutral = np.full(N_THRUSTERS, NEUTRAL_PWM_US)
        self.pwm = self.neutral.copy()  # applied to the ESCs
        self.frame_pwm = self.pwm.copy()  # last applied over the frame being stepped
        self._gps = _Decimator(opt.gps_hz)
        self._state = _Decimator(opt.state_hz)
        self._esc = _Decimator(opt.esc_hz)
        self.esc_mah = np.zeros(N_THRUSTERS)
        self.esc_count = 0
        self._faults = sorted(opt.faults, key=lambda f: f.at_s)
        self._prespin_pending = opt.prespin
        self._moored = opt.moored
        self.first_actuator_t_s: float | None = None
        self.stop_reason: str | None = None
        self.mode = "waiting" if opt.lockstep else "realtime"
        self.lateness_ms = array("d")
        #: real time: how far sim time had run past each answered frame [ms sim]
        self.answer_lag_ms = array("d")
        self._status_mark = 0
        self.last_refresh_t_s = -math.inf
        self._esc_timed_out = False
        self.peer_gone_count = 0
        self.wall0 = time.perf_counter()
        self.lockstep_frames = 0
        self.lockstep_wall_s = 0.0
        self._next_status = self.wall0 + opt.status_interval_s
        self._planar = np.zeros(6)
        self._frame_msgs: list = []
        self._table = load_t200_table()
        self._build_frame()

    # ---- frames ------------------------------------------------------------------
    @property
    def t_us(self) -> int:
        """Time of the current frame [us], from the frame index: never an accumulated float."""
        return self.k * self.frame_us

    def _build_frame(self) -> None:
        t_us = self.t_us
        for change, fault in self.gps_faults.apply(self.sensors, t_us * 1e-6):
            what = ("no fix" if fault.offset_ne_m is None
                    else f"offset {fault.offset_ne_m[0]:g} m N, {fault.offset_ne_m[1]:g} m E")
            self._event(f"{fault.kind}_{change}", f"{what} for {fault.duration_s:g} s")
        if not self.params.gps_enabled:  # SIM_GPS1_ENABLE 0 wins over the schedule
            self.sensors.set_gps_outage(True)
        truth = sample_truth(self.sim, t_us)
        f = Frame(truth, self.sensors.imu(truth))
        if self._gps.due(t_us):
            f.gps = self.sensors.gps(truth)
        if self._state.due(t_us):
            f.state = True
            f.geodetic = self.sensors.geodetic(truth.pos_ned_m)
        if self._esc.due(t_us):
            self.esc_count += 1
            f.esc = EscSample(np.full(N_THRUSTERS, float(self.sim.voltage_v[0])),
                              self.sim.current_a[0].copy(), self.esc_mah.copy(),
                              self.sim.rpm[0].copy(), self.esc_count)
        self._planar = truth.planar
        self._frame_msgs = self.link.encode_frame(f)

    def _send_frame(self) -> None:
        self.link.send(self._frame_msgs)

    # ---- stepping ----------------------------------------------------------------
    def _apply_due_faults(self, t_s: float) -> None:
        while self._faults and t_s >= self._faults[0].at_s - 1e-9:
            fs = self._faults.pop(0)
            self.params.fault(fs.thruster, fs.mode, fs.value)
            detail = f"thruster {fs.thruster} {fs.mode}" + (
                f" {fs.value:g}" if fs.value is not None else "")
            log.info("t=%.3f s: fault: %s", t_s, detail)
            if self.telemetry is not None:
                self.telemetry.fault(t_s, fs.thruster, fs.mode, fs.value)
            if self.tlog:
                self.tlog.event(t_s, "fault", detail, thruster=fs.thruster, mode=fs.mode,
                                value=fs.value)

    # ---- SIM_* parameters (docs/injection.md#parameters) ---------------------------
    def serve_params(self) -> None:
        """Answer the SIM_* messages queued by the link: a set is applied now (at a frame
        boundary) and answered with the value in force, the old one when refused."""
        if not self.link.param_requests:  # every frame: nothing asked, nothing to build
            return
        requests, self.link.param_requests = self.link.param_requests, []
        out = []
        for req in requests:
            if req.kind == "list":
                out += [self._param_value(n) for n in SIM_PARAM_NAMES]
                continue
            name = self._param_name(req)
            if name is None:
                continue  # not ours: no answer, as ArduPilot stays silent on unknown ids
            if req.kind == "set":
                old = self.params.values[name]
                why = self.params.set(name, req.value)
                if why is not None:
                    self._event("sim_param_refused", why, name=name, value=req.value)
                elif self.params.values[name] != old:
                    self._event("sim_param", f"{name} = {self.params.values[name]:g} "
                                f"(was {old:g})", name=name, value=self.params.values[name],
                                old=old)
            out.append(self._param_value(name))
        if out:
            self.link.send(out)

    def _param_name(self, req: ParamRequest) -> str | None:
        if req.kind == "read" and req.index >= 0:
            return SIM_PARAM_NAMES[req.index] if req.index < len(SIM_PARAM_NAMES) else None
        return req.name if req.name in SIM_PARAMS else None

    def _param_value(self, name: str):
        return self.link.encode_param_value(name, self.params.values[name],
                                            SIM_PARAM_NAMES.index(name), len(SIM_PARAM_NAMES),
                                            SIM_PARAMS[name].type == "int")

    def _on_first_command(self, pwm: np.ndarray) -> None:
        t = self.sim.t_s
        self.first_actuator_t_s = t
        if self.telemetry is not None:  # the frame the run starts from (sim time 0)
            self.telemetry.frame(self.t_us, self.frame_pwm, self._planar)
        if self._prespin_pending:  # offline: sim.thrust_n[0] = forces of the first command
            v = float(self.sim.voltage_v[0])
            self.sim.thrust_n[0] = [self._table.thrust_at(p, v) for p in pwm]
            self._prespin_pending = False
        if self.tlog:
            self.tlog.event(t, "first_actuator", f"pwm {_pwm_text(pwm)}",
                            prespin_n=self.sim.thrust_n[0].tolist() if self.opt.prespin else None)

    def _finish_frame(self) -> None:
        """Log the row of the frame just stepped, then build and send the next frame."""
        sim = self.sim
        if self.tlog:
            self.tlog.append(self.t_us * 1e-6, self._planar, sim.thrust_n[0],
                             sim.U[0, DISTURBANCE], float(sim.voltage_v[0]),
                             float(sim.supply[0, Supply.CURRENT_A]), self.frame_pwm,
                             np.concatenate((sim.U[0, WIND], sim.U[0, WATER_CURRENT])))
        self.esc_mah += charge_mah(sim.current_a[0], self.frame_dt_s)
        self.k += 1
        self.serve_params()  # applied from this frame on: the next truth row shows it
        self._build_frame()
        self._send_frame()
        if self.telemetry is not None:
            self.telemetry.frame(self.t_us, self.frame_pwm, self._planar)
        if self.opt.duration_s is not None and self.t_us * 1e-6 >= self.opt.duration_s - 1e-9:
            self.stop_reason = self.stop_reason or "duration"

    def step_frame(self, pwm: np.ndarray, armed: bool = True) -> None:
        """Lockstep: hold pwm over one frame, exactly as rehearsal/offline.py steps."""
        self._cast_off(armed)
        self._apply_due_faults(self.t_us * 1e-6)
        if self.first_actuator_t_s is None:
            self._on_first_command(pwm)
        self.pwm = pwm
        self.frame_pwm = pwm
        self._step(pwm, self.nsub)
        self._finish_frame()

    def _step(self, pwm: np.ndarray, n_substeps: int) -> None:
        """sim.step, except that a moored hull keeps its pose and stays at rest."""
        if not self._moored:
            self.sim.step(pwm, n_substeps)
            return
        hull = self.sim.X.copy()
        self.sim.step(pwm, n_substeps)
        self.sim.X[:] = hull

    def _cast_off(self, armed: bool) -> None:
        if self._moored and armed:
            self._moored = False
            self._event("cast_off", "armed: the hull is released from its mooring")

    # ---- status --------------------------------------------------------------------
    def status_line(self) -> str:
        c = self.link.counters
        wall = time.perf_counter() - self.wall0
        recent = self.lateness_ms[self._status_mark:]  # since the last status line
        self._status_mark = len(self.lateness_ms)
        p99 = f" late_p99={np.percentile(recent, 99):.2f}ms" if len(recent) else ""
        return (f"STATUS t={self.sim.t_s:.3f}s mode={self.mode} frames={self.k} "
                f"wall={wall:.1f}s pwm={_pwm_text(self.pwm)} actuator={c.actuator} "
                f"heartbeat={c.heartbeat} malformed={c.malformed} unexpected={c.unexpected} "
                f"stale={c.stale} sent={c.sent}{p99} peer={_peer_text(self.link.peer)}")

    def _maybe_status(self, now: float) -> None:
        if self.opt.status_interval_s > 0 and now >= self._next_status:
            self._next_status = now + self.opt.status_interval_s
            log.info("%s", self.status_line())

    def _event(self, kind: str, detail: str, **extra: object) -> None:
        log.warning("STATUS %s at t=%.3f s: %s", kind.replace("_", " "), self.sim.t_s, detail)
        if self.telemetry is not None:
            self.telemetry.event(self.sim.t_s, kind, detail)
        if self.tlog:
            self.tlog.event(self.sim.t_s, kind, detail, wall_s=round(
                time.perf_counter() - self.wall0, 3), **extra)

    # ---- loops ---------------------------------------------------------------------
    def run(self) -> None:
        if self.opt.lockstep:
            self._run_lockstep()
        else:
            self._run_paced(free_run=False)

    def _run_lockstep(self) -> None:
        link, opt = self.link, self.opt
        next_resend = time.perf_counter()
        # waiting: sim time 0, the t = 0 frame re-sent at 10 Hz wall clock
        while self.stop_reason is None and self.first_actuator_t_s is None:
            now = time.perf_counter()
            if now >= next_resend:
                self._build_frame_zero_resend()
                next_resend = now + RESEND_PERIOD_S
            self._maybe_status(now)
            if link.wait(min(_WAIT_SLICE_S, next_resend - now)):
                msgs = link.poll()
                if self.first_actuator_t_s is None:
                    self.serve_params()  # at t = 0: before the first step, deterministic
                for m in msgs:
                    if self.first_actuator_t_s is None and m.time_usec == self.t_us:
                        self.mode = "lockstep"
                        self.step_frame(m.pwm_us, m.armed)
                    else:
                        link.counters.stale += 1
        t_lock = time.perf_counter()
        frames_lock = self.k
        last_act = t_lock
        while self.stop_reason is None:
            now = time.perf_counter()
            self._maybe_status(now)
            if now - last_act >= opt.peer_timeout_s:
                self.lockstep_frames += self.k - frames_lock
                self.lockstep_wall_s += now - t_lock
                self._peer_gone(now - last_act)
                self._run_paced(free_run=True)
                if self.stop_reason is not None:
                    return
                self.mode = "lockstep"
                self._event("peer_back", "actuator messages again: resuming lockstep")
                t_lock = last_act = time.perf_counter()
                frames_lock = self.k
                continue
            if not link.wait(min(_WAIT_SLICE_S, opt.peer_timeout_s - (now - last_act))):
                continue
            for m in link.poll():
                if m.time_usec == self.t_us:
                    self.step_frame(m.pwm_us, m.armed)
                    last_act = time.perf_counter()
                    if self.stop_reason is not None:
                        break
                else:
                    link.counters.stale += 1
        self.lockstep_frames += self.k - frames_lock
        self.lockstep_wall_s += time.perf_counter() - t_lock

    def _build_frame_zero_resend(self) -> None:
        """Re-send the t = 0 frame (same samples: the noise drawn once, re-packed with new
        sequence numbers), so the number of re-sends never changes the run."""
        self._send_frame()

    def _peer_gone(self, silent_s: float) -> None:
        self.peer_gone_count += 1
        self.mode = "free-run"
        self.pwm = self.neutral.copy()
        self._event("peer_gone", f"no HIL_ACTUATOR_CONTROLS for {silent_s:.2f} s wall: "
                    "PWM neutral, free-running in real time", silent_wall_s=round(silent_s, 3))

    def _run_paced(self, free_run: bool) -> None:
        """Real time x speed, one physics step at a time. free_run: the lockstep peer is
        gone (PWM neutral); return at the first frame boundary after it answers again."""
        sim, link, opt = self.sim, self.link, self.opt
        dt_wall = sim.dt_s / opt.speed
        anchor_wall = time.perf_counter()
        anchor_step = 0
        n = 0  # physics steps since the anchor
        sub = 0  # physics steps into the current frame
        peer_back = False
        if not free_run:
            self._send_frame()  # t = 0 (or the current frame)
        while self.stop_reason is None:
            due = anchor_wall + (n - anchor_step) * dt_wall
            while True:
                now = time.perf_counter()
                if now >= due or self.stop_reason is not None:
                    break
                self._maybe_status(now)
                if link.wait(min(_WAIT_SLICE_S, due - now)):
                    peer_back |= self._take_commands(link.poll(), free_run)
            if self.stop_reason is not None:
                return
            late = now - due
            if late > REANCHOR_LATENESS_S:  # suspended or overloaded: do not race
                anchor_wall, anchor_step = now, n
            self.lateness_ms.append(late * 1e3)
            peer_back |= self._take_commands(link.poll(), free_run)
            t = sim.t_s
            self._apply_due_faults(t)
            if not free_run and not self._esc_timed_out and \
                    t - self.last_refresh_t_s >= opt.esc_timeout_s - 1e-9 and \
                    self.first_actuator_t_s is not None:
                self._esc_timed_out = True
                self.pwm = self.neutral.copy()
                self._event("esc_timeout", f"PWM not refreshed for {opt.esc_timeout_s:g} s "
                            "sim time: ESCs neutral")
            self._step(self.pwm, 1)
            self.frame_pwm = self.pwm
            n += 1
            sub += 1
            if sub == self.nsub:
                sub = 0
                self._finish_frame()
                if free_run and peer_back:
                    return

    def _take_commands(self, msgs: list, free_run: bool) -> bool:
        """Real time: the latest PWM wins. Free-run: only note that the peer answers."""
        if not msgs:
            return False
        if free_run:
            return True
        m = msgs[-1]
        if self.first_actuator_t_s is not None:  # the first answer waits on start-up
            self._record_answer_lag(msgs)
        self._cast_off(any(x.armed for x in msgs))
        if self.first_actuator_t_s is None:
            self._on_first_command(m.pwm_us)
        self.pwm = m.pwm_us
        self.last_refresh_t_s = self.sim.t_s
        if self._esc_timed_out:
            self._esc_timed_out = False
            self._event("esc_refreshed", f"PWM refreshed: {_pwm_text(self.pwm)}")
        return True

    def _record_answer_lag(self, msgs: list) -> None:
        """How far sim time has run past the frame each answer is for [ms sim]: every
        answer of a batch (after a stall the backlog arrives together and the oldest is
        the news). An answer for a frame not sent yet is not ours: counted stale."""
        t_s = self.sim.t_s
        for m in msgs:
            lag_s = t_s - m.time_usec * 1e-6
            if lag_s < -1e-9:
                self.link.counters.stale += 1
            else:
                self.answer_lag_ms.append(max(lag_s, 0.0) * 1e3)

    # ---- summary -------------------------------------------------------------------
    def summary(self) -> dict:
        """sitl_summary.json: what the rehearsal reads back, including the vessel profile
        actually run (it may differ from what the caller assumed)."""
        wall = time.perf_counter() - self.wall0
        lock_fps = self.lockstep_frames / self.lockstep_wall_s if self.lockstep_wall_s else None
        return {
            "mode": "lockstep" if self.opt.lockstep else "realtime",
            "vessel_profile": self.sim.vessel.profile,
            "stop_reason": self.stop_reason, "frames": self.k, "sim_time_s": self.sim.t_s,
            "wall_time_s": wall, "lockstep_frames": self.lockstep_frames,
            "lockstep_wall_s": self.lockstep_wall_s, "lockstep_frames_per_s": lock_fps,
            "peer_gone_count": self.peer_gone_count, "link": self.link.counters.as_dict(),
            "step_lateness": _spread(self.lateness_ms),
            "answer_lag": _spread(self.answer_lag_ms), "final_pwm_us": self.pwm.tolist(),
            "fit_box_excursions": int(self.sim.fit_excursions[0]),
            "capsized": bool(self.sim.capsized[0]),
            "conditions": run_conditions(
                self.opt.environment, supply_v=self.opt.supply_v,
                vessel_profile=self.sim.vessel.profile, sensors=self.opt.sensors,
                seed=self.opt.seed,
                faults=[(f.thruster, f.mode, f.value, f.at_s) for f in self.opt.faults]),
        }


def _compile_step(sim: Simulator, opt: SitlOptions) -> None:
    """Step a scratch copy of the boat once before any frame goes out: on a cold numba
    cache (a fresh install) the first step compiles for ~3.5 s, which mid-run looks like
    a dead simulator to the autopilot (its sim link failsafe) and stalls real time."""
    scratch = Simulator(sim.vessel, opt.environment, seeds=opt.seed, dt_s=sim.dt_s,
                        fixed_voltage_v=opt.supply_v)
    scratch.step(np.full(N_THRUSTERS, NEUTRAL_PWM_US), opt.physics_hz // opt.frame_hz)


def _spread(samples_ms: array) -> dict:
    """count, p50/p99/max [ms] of a real-time series (count 0 when there is none)."""
    x = np.asarray(samples_ms)
    if not len(x):
        return {"count": 0}
    return {"count": len(x), "p50_ms": float(np.percentile(x, 50)),
            "p99_ms": float(np.percentile(x, 99)), "max_ms": float(x.max())}


def _pwm_text(pwm: np.ndarray) -> str:
    return "/".join(f"{p:.0f}" for p in pwm)


def _peer_text(peer: tuple[str, int] | None) -> str:
    return f"{peer[0]}:{peer[1]}" if peer else "none"


def run(opt: SitlOptions) -> int:
    """Run the sitl process with validated options until stopped; the exit status.

    Whatever stops the run (duration, signal, error), the truth log, events and summary
    are written and the SUMMARY line is logged: the rehearsal reads all three.
    """
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    tlog = None
    if opt.log_dir is not None:
        try:
            tlog = TruthLog(opt.log_dir)
        except OSError as exc:
            print(f"roboboat-sitl: {exc}", file=sys.stderr)
            return 2
        handlers.append(logging.FileHandler(Path(opt.log_dir) / "sitl.log", mode="w"))
    logging.basicConfig(level=logging.INFO, handlers=handlers,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        link = SimLink(opt.sim_host, opt.sim_port)
    except OSError as exc:
        print(f"roboboat-sitl: {exc}", file=sys.stderr)
        return 2
    try:
        runner = SitlRunner(opt, link, tlog)
    except (VesselFileError, ValueError) as exc:
        print(f"roboboat-sitl: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum: int, _frame: object) -> None:
        runner.stop_reason = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    runner.telemetry = start_telemetry(opt, runner.sim)
    host, port = link.address
    log.info("roboboat-sitl: %s, sim link udp %s:%d, physics %d Hz, frames %d Hz%s", runner.mode
             if opt.lockstep else f"real time x{opt.speed:g}", host, port, opt.physics_hz,
             opt.frame_hz, f", log {opt.log_dir}" if opt.log_dir else "")
    try:
        runner.run()
    finally:
        _finish(runner, link, tlog)
    return 0


def _finish(runner: SitlRunner, link: SimLink, tlog: TruthLog | None) -> None:
    """Write the truth log, events and summary, close the link, log the SUMMARY line."""
    summary = runner.summary()
    if runner.telemetry is not None:
        runner.telemetry.pub.close()
    if tlog is not None:
        for e in runner.sim.events:
            tlog.event(e.t_s, e.kind, e.detail)
        tlog.event(runner.sim.t_s, "stop", str(runner.stop_reason))
        tlog.close(summary)
    link.close()
    c = link.counters
    lat = summary["step_lateness"]
    log.info("SUMMARY stop=%s t=%.3fs frames=%d wall=%.2fs datagrams=%d actuator=%d "
             "heartbeat=%d malformed=%d unexpected=%d stale=%d sent=%d send_errors=%d%s",
             runner.stop_reason, runner.sim.t_s, runner.k, summary["wall_time_s"],
             c.datagrams, c.actuator, c.heartbeat, c.malformed, c.unexpected, c.stale,
             c.sent, c.send_errors,
             f" late_p99={lat['p99_ms']:.3f}ms" if lat["count"] else "")
