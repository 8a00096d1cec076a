"""Benchmark (not a test): lockstep throughput with telemetry off, on (nobody listening)
and on with the rehearsal's recorder (roboboat-view --save), in one run, interleaved,
median of several (docs/telemetry.md#cost). Goal: on <= 10 % slower than off.

Throughput is the sitl's own lockstep frames per wall second (sitl_summary.json: the
sitl <-> autopilot ping-pong, where both publishers sit), over thesis sim 3; on a
loaded machine wall time is noisy, so the CPU time of the children (sitl + autopilot
[+ recorder], start-up included, so an upper bound) per frame is reported too.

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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
