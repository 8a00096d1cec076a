"""`roboboat-thesis-table`: all nine thesis runs, thesis vs ideal vs real T200s.

    roboboat-thesis-table --out runs/thesis [--jobs 2] [--no-figures]

Each run's folder (metrics.json, figures, report.md, log.csv) is written under OUT, and
the summary table (markdown) is printed and saved as OUT/table.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from importlib import resources
from pathlib import Path

from autopilot.core.vehicle_model import load_vehicle_model
from rehearsal.offline import feasibility_of, planning_voltage, run_offline, write_outputs
from rehearsal.scenario import ScenarioError, load_scenario

SIMS = tuple(range(1, 10))


def default_thesis_dir() -> Path:
    """missions/thesis next to the package (a source checkout) or the working directory."""
    here = Path(str(resources.files("rehearsal"))).parent / "missions" / "thesis"
    return here if here.is_dir() else Path("missions/thesis")


def _one(job: tuple[str, str, str, bool]) -> dict:
    """kind: "ideal" (thesis thrusters and gains), "t200", or "retimed" (T200 on the
    reference slowed to fit the envelope)."""
    path, kind, out, figures = job
    scn = load_scenario(path)
    res = run_offline(scn, ideal=kind == "ideal", retime_reference=kind == "retimed")
    write_outputs(res, Path(out) / f"{scn.name}-{kind}", figures=figures)
    return {"sim": scn.name, "kind": kind, "ideal": kind == "ideal", "metrics": res.metrics,
            "thesis": scn.thesis}


def _infeasible(path: Path) -> bool:
    scn = load_scenario(path)
    model = load_vehicle_model()
    return feasibility_of(scn, model, planning_voltage(scn, model)).peak_fraction > 1.0


def format_table(rows: list[dict]) -> str:
    by = {(r["sim"], r["ideal"]): r for r in rows if r.get("kind") != "retimed"}
    retimed = {r["sim"]: r["metrics"] for r in rows if r.get("kind") == "retimed"}
    out = ["| sim | thesis mean / max e_xy [m] | thesis mean abs(e_psi) [deg] "
           "| ideal mean / max e_xy | ideal abs(e_psi) | T200 mean / max e_xy "
           "| T200 abs(e_psi) | T200 vs thesis | envelope peak | saturated "
           "| T200 on re-timed ref.: mean / max e_xy (duration) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in SIMS:
        name = f"sim{s}"
        if (name, False) not in by:
            continue
        th = by[(name, False)]["thesis"]
        ideal = by.get((name, True), {}).get("metrics")
        real = by[(name, False)]["metrics"]
        feas = real["feasibility"]["peak_envelope_fraction"]
        verdict = ("better" if real["e_xy_m"]["mean"] <= th["mean_e_xy_m"] else
                   "worse" + (" (infeasible ref.)" if feas > 1.0 else ""))
        iv = f"{_errors(ideal)} | {ideal['e_psi_deg']['mean']:.2f}" if ideal else "– | –"
        out.append(
            f"| {s} | {th['mean_e_xy_m']:.3f} / {th['max_e_xy_m']:.3f} | "
            f"{th['mean_abs_e_psi_deg']:.2f} | {iv} | {_errors(real)} | "
            f"{real['e_psi_deg']['mean']:.2f} | {verdict} | {feas * 100:.0f} % | "
            f"{real['thrust_saturated_fraction'] * 100:.1f} % | "
            f"{_retimed_cell(retimed.get(name))} |")
    return "\n".join(out) + "\n"


def _errors(m: dict) -> str:
    """mean / max e_xy [m]; a run that capsized says so, its numbers cover only the time
    before it."""
    text = f"{m['e_xy_m']['mean']:.3f} / {m['e_xy_m']['max']:.3f}"
    return text + (f" (capsized at {m['sim_time_s']:.1f} s)" if m.get("capsized") else "")


def _retimed_cell(m: dict | None) -> str:
    if m is None:
        return "–"
    r = m["retimed"]
    return (f"{m['e_xy_m']['mean']:.3f} / {m['e_xy_m']['max']:.3f} "
            f"({r['duration_s']:.1f} s, +{r['duration_increase_pct']:.1f} %)")


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 1")
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="roboboat-thesis-table",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/thesis",
                    help="folder of table.md, all_metrics.json and one report folder per "
                         "run (default runs/thesis)")
    ap.add_argument("--dir", default=None, help="folder of sim1.toml ... sim9.toml")
    ap.add_argument("--jobs", type=_positive_int, default=2,
                    help="runs at once, one process each (default 2)")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--real-only", action="store_true",
                    help="only the T200 rows (no ideal-actuator runs)")
    args = ap.parse_args(argv)
    folder = Path(args.dir) if args.dir else default_thesis_dir()
    kinds = ("t200",) if args.real_only else ("ideal", "t200")
    jobs = [(str(folder / f"sim{s}.toml"), kind, args.out, not args.no_figures)
            for s in SIMS for kind in kinds]
    try:  # every scenario read before any run starts: a bad folder fails at once
        jobs += [(str(folder / f"sim{s}.toml"), "retimed", args.out, not args.no_figures)
                 for s in SIMS if _infeasible(folder / f"sim{s}.toml")]
    except ScenarioError as exc:
        print(f"roboboat-thesis-table: {exc}", file=sys.stderr)
        return 2
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(_one, jobs))
    table = format_table(rows)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "table.md").write_text(table)
    (Path(args.out) / "all_metrics.json").write_text(json.dumps(rows, indent=1) + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
