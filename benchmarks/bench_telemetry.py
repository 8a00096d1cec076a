"""Benchmark (not a test): lockstep throughput with telemetry off, on (nobody listening)
and on with the rehearsal's recorder (roboboat-view --save), in one run, interleaved,
median of several (docs/telemetry.md#cost). Goal: on <= 10 % slower than off.

Throughput is the sitl's own lockstep frames per wall second (sitl_summary.json: the
sitl <-> autopilot ping-pong, where both publishers sit), over thesis sim 3; on a
loaded machine wall time is noisy, so the CPU time of the children (sitl + autopilot
[+ recorder], start-up included, so an upper bound) per frame is reported too.

Because wall time on a shared machine is noisy, the publishers' own cost is also
measured in-process, where load matters less: the sitl's edge stepped frame by frame
beside the simulator, the autopilot's beside the offline runner's vehicle (sim 3),
each into a real Zenoh session, as a fraction of one lockstep frame.

    python benchmarks/bench_telemetry.py [--duration S] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import tempfile
from pathlib import Path

from rehearsal.rehearse import rehearse

REPO = Path(__file__).resolve().parents[1]
FRAME_S = 0.01
CONFIGS = {"off": {"telemetry": False}, "on": {"telemetry": True, "record": False},
           "on + recorder": {"telemetry": True, "record": True}}


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def frames_per_s(out: Path, duration_s: float, **kw: bool) -> tuple[float, float]:
    """(lockstep frames per wall second, children's CPU time per frame [us])."""
    cpu0 = _children_cpu_s()
    rehearse(REPO / "missions" / "thesis" / "sim3.toml", out, duration_s=duration_s,
             figures=False, **kw)
    summary = json.loads((out / "logs" / "sitl" / "sitl_summary.json").read_text())
    cpu_us = (_children_cpu_s() - cpu0) / summary["frames"] * 1e6
    return float(summary["lockstep_frames_per_s"]), cpu_us


def edge_cost_us() -> tuple[float, float]:
    """(sitl, autopilot) telemetry work per 100 Hz frame [us], in-process."""
    import time

    import numpy as np

    import autopilot.vehicle.vehicle as vehicle_module
    from autopilot.telemetry_out import AutopilotTelemetry
    from rehearsal.offline import run_offline
    from rehearsal.scenario import load_scenario
    from sitl.sensors import sample_truth
    from sitl.simulator import Simulator
    from sitl.telemetry_out import SitlTelemetry
    from telemetry.options import TelemetryOptions
    from telemetry.publisher import Publisher
    from telemetry.session import open_session

    session = open_session(TelemetryOptions(listen=("tcp/127.0.0.1:0",)), "sitl", 0)
    sim = Simulator()
    sitl = SitlTelemetry(Publisher(session, 1, "sitl"), sim)
    pwm = np.full(4, 1600.0)
    spent, n = 0.0, 4000
    for k in range(n):
        sim.step(pwm, 2)
        planar = sample_truth(sim, k * 10_000).planar
        t0 = time.perf_counter()
        sitl.frame(k * 10_000, pwm, planar)
        spent += time.perf_counter() - t0
    sitl_us = spent / n * 1e6
    pub = Publisher(session, 1, "autopilot")
    acc = [0.0, 0]
    edges: dict[int, AutopilotTelemetry] = {}
    on_frame = vehicle_module.Vehicle.on_frame

    def timed(self, frame):
        pwm_out = on_frame(self, frame)
        if pwm_out is not None:
            edge = edges.setdefault(id(self), AutopilotTelemetry(pub, self))
            t0 = time.perf_counter()
            edge.frame(frame.time_usec)
            acc[0] += time.perf_counter() - t0
        acc[1] += 1
        return pwm_out

    vehicle_module.Vehicle.on_frame = timed
    try:
        run_offline(load_scenario(REPO / "missions" / "thesis" / "sim3.toml"))
    finally:
        vehicle_module.Vehicle.on_frame = on_frame
        pub.close()
        sitl.pub.close()
    return sitl_us, acc[0] / acc[1] * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="sim seconds of sim 3")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    fps: dict[str, list[float]] = {k: [] for k in CONFIGS}
    cpu: dict[str, list[float]] = {k: [] for k in CONFIGS}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name, kw in CONFIGS.items():
                out = Path(tmp) / f"{name.replace(' + ', '_')}{r}"
                f, c = frames_per_s(out, args.duration, **kw)
                fps[name].append(f)
                cpu[name].append(c)
    off, off_best = statistics.median(fps["off"]), max(fps["off"])
    off_cpu = statistics.median(cpu["off"])
    print(f"lockstep, sim 3, {args.duration:g} s sim, {args.repeats} runs each, interleaved")
    for name, vals in fps.items():
        med, best, c = statistics.median(vals), max(vals), statistics.median(cpu[name])
        print(f"telemetry {name:14s}: median {med:5.0f} frames/s ({(med / off - 1) * 100:+5.1f} %)"
              f", best {best:5.0f} ({(best / off_best - 1) * 100:+5.1f} %), CPU {c:5.0f} us/frame "
              f"({(c / off_cpu - 1) * 100:+5.1f} %); runs " + ", ".join(f"{v:.0f}" for v in vals))
    sitl_us, ap_us = edge_cost_us()
    frame_us = 1e6 / off_best
    print(f"in-process publishers: sitl {sitl_us:.1f} us + autopilot {ap_us:.1f} us per frame "
          f"= {(sitl_us + ap_us) / frame_us * 100:.1f} % of a lockstep frame "
          f"({frame_us:.0f} us at the best 'off' run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
