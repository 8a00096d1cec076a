"""Sims 3-8 through MAVLink on truth feedback and on the EKF with each sensor profile:
the README's navigation table (docs/navigation.md#results), and its checks.

    python scripts/navigation_table.py [--out runs/navigation] [--duration S]
                                       [--profiles rtk gnss] [sim3 sim4 ...]

Checks (exit status 1 if one fails):
- rtk: mean e_xy within max(2 x, + 2 cm) of the truth-feedback run's; mean |e_psi| < 1 deg;
- gnss: mean e_xy within the receiver's 95 % radius (2.45 sigma per axis, the profile's
  budget); the estimate's p95 position error within 1.5 x the raw fixes' p95.
Takes minutes (full tracks, lockstep).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rehearsal.rehearse import rehearse

REPO = Path(__file__).resolve().parents[1]
SIMS = [f"sim{k}" for k in range(3, 9)]


def check(profile: str, m: dict, truth: dict) -> tuple[bool, str]:
    """The issue's criteria for one run; (ok, why)."""
    e, t = m["e_xy_m"]["mean"], truth["e_xy_m"]["mean"]
    if profile == "rtk":
        limit = max(2.0 * t, t + 0.02)
        ok = e <= limit and m["e_psi_deg"]["mean"] < 1.0
        return ok, f"e_xy <= {limit:.3f}, |e_psi| < 1"
    if profile == "gnss":
        budget = m["gps_budget_r95_m"]
        ratio = m["estimate_error_m"]["p95"] / m["gps_error_m"]["p95"]
        return e <= budget and ratio <= 1.5, f"e_xy <= {budget:.2f}, p95 ratio {ratio:.2f}"
    return True, ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sims", nargs="*", default=SIMS)
    ap.add_argument("--out", default=str(REPO / "runs" / "navigation"))
    ap.add_argument("--duration", type=float, default=None, help="shorten every run [s]")
    ap.add_argument("--profiles", nargs="+", default=["rtk", "gnss"])
    args = ap.parse_args(argv)
    out = Path(args.out)
    truth: dict[str, dict] = {}
    results: dict[str, dict[str, dict]] = {p: {} for p in args.profiles}
    for sim in args.sims:
        path = REPO / "missions" / "thesis" / f"{sim}.toml"
        truth[sim] = rehearse(path, out / "truth" / sim, duration_s=args.duration,
                              figures=False).metrics
        for prof in args.profiles:
            results[prof][sim] = rehearse(path, out / prof / sim, duration_s=args.duration,
                                          sensors=prof, figures=sim == "sim4").metrics
    all_ok = True
    for prof in args.profiles:
        print(f"\n{prof}: `python scripts/navigation_table.py` (lockstep, MAVLink, seed = sim)\n")
        print("| sim | truth feedback: mean e_xy [m] / mean abs(e_psi) [deg] | EKF: mean / max "
              "e_xy [m] | EKF: mean abs(e_psi) [deg] | estimate error mean / p95 / max [m] "
              "| GPS fixes' error mean / p95 [m] | heading estimate error mean [deg] | check |")
        print("|---|---|---|---|---|---|---|---|")
        for sim in args.sims:
            m, t = results[prof][sim], truth[sim]
            ok, why = check(prof, m, t)
            all_ok &= ok
            e, g = m["estimate_error_m"], m["gps_error_m"]
            print(f"| {sim} | {t['e_xy_m']['mean']:.4f} / {t['e_psi_deg']['mean']:.2f} "
                  f"| {m['e_xy_m']['mean']:.4f} / {m['e_xy_m']['max']:.3f} "
                  f"| {m['e_psi_deg']['mean']:.2f} "
                  f"| {e['mean']:.3f} / {e['p95']:.3f} / {e['max']:.3f} "
                  f"| {g['mean']:.3f} / {g['p95']:.3f} "
                  f"| {m['estimate_heading_error_deg']['mean']:.2f} "
                  f"| {'ok' if ok else 'FAIL'} ({why}) |", flush=True)
    (out / "summary.json").write_text(json.dumps({"truth": truth, **results}, indent=1))
    return 0 if all_ok else 1


if __name__ == "__main__":
    sys.exit(main())
