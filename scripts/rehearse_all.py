"""Run the nine thesis scenarios through roboboat-rehearse (MAVLink, lockstep) and the
offline reference, and print the MAVLink-vs-offline comparison table
(docs/rehearsal.md#tolerances): mean and max e_xy within 5 % (or 5 mm) and mean |e_psi|
within 5 % (or 0.05 deg).

    python scripts/rehearse_all.py [--out runs/rehearse] [--duration S] [sim1 sim3 ...]

Exit status 1 if any scenario is outside the tolerance. Takes minutes (full tracks).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rehearsal.offline import run_offline
from rehearsal.rehearse import rehearse
from rehearsal.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]


def close(a: float, b: float, rel: float, floor: float) -> bool:
    return abs(a - b) <= max(rel * abs(b), floor)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sims", nargs="*", default=[f"sim{k}" for k in range(1, 10)])
    ap.add_argument("--out", default=str(REPO / "runs" / "rehearse"))
    ap.add_argument("--duration", type=float, default=None, help="shorten every run [s]")
    args = ap.parse_args(argv)
    print("| run | e_xy mean MAVLink / offline [m] | e_xy max [m] | mean abs e_psi [deg] "
          "| x real time | ok |")
    print("|---|---|---|---|---|---|")
    all_ok = True
    for sim in args.sims:
        path = REPO / "missions" / "thesis" / f"{sim}.toml"
        m = rehearse(path, Path(args.out) / sim, duration_s=args.duration).metrics
        ref = run_offline(load_scenario(path), duration_s=args.duration).metrics
        ok = (close(m["e_xy_m"]["mean"], ref["e_xy_m"]["mean"], 0.05, 0.005)
              and close(m["e_xy_m"]["max"], ref["e_xy_m"]["max"], 0.05, 0.005)
              and close(m["e_psi_deg"]["mean"], ref["e_psi_deg"]["mean"], 0.05, 0.05))
        all_ok &= ok
        print(f"| {sim} | {m['e_xy_m']['mean']:.4f} / {ref['e_xy_m']['mean']:.4f} "
              f"| {m['e_xy_m']['max']:.4f} / {ref['e_xy_m']['max']:.4f} "
              f"| {m['e_psi_deg']['mean']:.3f} / {ref['e_psi_deg']['mean']:.3f} "
              f"| {m['realtime_factor']:.1f} | {'yes' if ok else 'NO'} |", flush=True)
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
