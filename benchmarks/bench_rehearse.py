"""Benchmark (not a test): the whole stack in lockstep, 200 Hz physics / 100 Hz control.

- cold start: launching roboboat-sitl + roboboat-autopilot to the first HEARTBEAT on
  the autopilot's TCP server (what a ground station waits for);
- lockstep speed: simulated seconds per wall second over the lemniscate (thesis sim 3),
  measured by the sitl itself (sitl_summary.json: lockstep frames / lockstep wall time)
  and end to end (plan time / wall time from arming to the end).

    python benchmarks/bench_rehearse.py [--duration S]   (default 30 s of sim 3)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rehearsal.processes import ProcessGroup
from rehearsal.rehearse import rehearse
from rehearsal.stack import connect_gcs, start_stack

REPO = Path(__file__).resolve().parents[1]
FRAME_S = 0.01


def cold_start_s(workdir: Path) -> float:
    with ProcessGroup() as group:
        t0 = time.perf_counter()
        stack = start_stack(group, workdir, [], realtime=False, speed=1.0)
        link = connect_gcs(stack)
        dt = time.perf_counter() - t0
        link.close()
    return dt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="sim seconds of sim 3")
    ap.add_argument("--repeats", type=int, default=3, help="cold starts to time")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        starts = [cold_start_s(Path(tmp) / f"cold{k}") for k in range(args.repeats)]
        out = Path(tmp) / "sim3"
        res = rehearse(REPO / "missions" / "thesis" / "sim3.toml", out,
                       duration_s=args.duration, figures=False)
        summary = json.loads((out / "logs" / "sitl" / "sitl_summary.json").read_text())
    fps = summary.get("lockstep_frames_per_s") or 0.0
    print(f"cold start to first HEARTBEAT: median {statistics.median(starts):.2f} s "
          f"(min {min(starts):.2f}, max {max(starts):.2f}, n={len(starts)})")
    print(f"lockstep, sim 3 lemniscate, {args.duration:g} s: sitl {fps * FRAME_S:.1f} sim s "
          f"per wall s ({fps:.0f} frames/s); end to end from arming "
          f"{res.metrics['realtime_factor']:.1f}x real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
