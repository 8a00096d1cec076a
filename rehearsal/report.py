"""Figures and tables of a run, like the thesis's (chapter 8), from the run log.

Headless: matplotlib's Agg backend, PNG files. The markdown table puts a run beside
the thesis's published row so a reader sees at once how close it came.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from links.sim import THRUSTER_POSITIONS
from rehearsal.metrics import estimate_errors, tracking_errors
from rehearsal.runlog import RunLog

FIGURES = ("path.png", "e_xy.png", "heading.png", "e_psi.png", "thrusts.png",
           "disturbance.png")
#: Written too when the loop flew on its estimate (the EKF)
NAV_FIGURES = ("estimate.png",)


#: Event kinds marked on the time figures: what went wrong and what the vehicle did
#: (docs/report.md#figures).
MARKED_KINDS = ("incident", "failsafe", "thruster_failed", "fault", "capsized", "nonfinite")
#: Saturated samples closer than this are one span [s] (a span flickering at 100 Hz).
SATURATION_GAP_S = 0.25


def _flew_on_estimate(log: RunLog) -> bool:
    return bool(np.any(np.isfinite(log.col("gps_x_m"))))


def saturated_spans(t: np.ndarray, saturated: np.ndarray,
                    gap_s: float = SATURATION_GAP_S) -> list[tuple[float, float]]:
    """Time spans [s] where the allocation saturated, gaps under gap_s bridged."""
    idx = np.flatnonzero(saturated > 0.5)
    if not len(idx):
        return []
    spans = []
    start = prev = t[idx[0]]
    for ti in t[idx[1:]]:
        if ti - prev > gap_s:
            spans.append((float(start), float(prev)))
            start = ti
        prev = ti
    spans.append((float(start), float(prev)))
    return spans


def thrust_label(k: int) -> str:
    """Legend of thruster k (1..4): its number and where it sits."""
    return f"{k} {THRUSTER_POSITIONS[k - 1]}"


def shade_spans(ax, infeasible: list[tuple[float, float]] | tuple,
                saturated: list[tuple[float, float]]) -> None:
    """Grey: the reference asks for more than the envelope; orange: thrust saturated."""
    for k, (a, b) in enumerate(infeasible):
        ax.axvspan(a, b, color="0.6", alpha=0.35, lw=0, gid="infeasible",
                   label="reference infeasible" if k == 0 else None)
    for k, (a, b) in enumerate(saturated):
        ax.axvspan(a, b, color="C1", alpha=0.18, lw=0, gid="saturated",
                   label="thrust saturated" if k == 0 else None)


def _event_label(e: dict) -> str:
    kind = e.get("kind")
    if kind == "thruster_failed":
        k = int(e.get("thruster", 0))
        return f"thruster {k} failed" if 1 <= k <= 4 else "thruster failed"
    if kind == "failsafe":
        return f"failsafe {e.get('type', '')} {e.get('action', '')}".strip()
    if kind == "incident":
        return f"incident: {e.get('what', '')}".strip()
    return str(kind)


def mark_events(ax, events: list[dict]) -> None:
    """A vertical line at each incident, failsafe, fault and detected failure."""
    marked = [e for e in events if e.get("kind") in MARKED_KINDS and e.get("t_s") is not None]
    for k, e in enumerate(marked):
        ax.axvline(e["t_s"], color="C3", ls="-.", lw=1.0, gid=f"event:{e['kind']}",
                   label=_event_label(e) if k < 6 else None)


def _decorate(ax, infeasible, saturated, events, legend: bool = True) -> None:
    shade_spans(ax, infeasible, saturated)
    mark_events(ax, events)
    if legend and ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=8)


def _path_figure(ax, log: RunLog, e_xy: np.ndarray) -> None:
    """Direction of travel (arrows on the path flown), the end point, the worst point."""
    x, y = log.col("x_m"), log.col("y_m")
    n = len(x)
    for i in np.linspace(0, n - 1, 9, dtype=int)[1:-1]:
        j = min(i + 5, n - 1)
        if j > i and np.hypot(x[j] - x[i], y[j] - y[i]) > 1e-6:
            ax.annotate("", xy=(x[j], y[j]), xytext=(x[i], y[i]), gid="direction",
                        arrowprops={"arrowstyle": "-|>", "color": "C0", "lw": 1.2,
                                    "mutation_scale": 16})
    ax.plot([], [], color="C0", marker=">", ls="", label="direction of travel")
    ax.plot(x[-1], y[-1], "s", color="C3", mfc="none", ms=11, mew=2, label="end", gid="end")
    w = int(np.argmax(e_xy))
    ax.plot([x[w], log.col("xd_m")[w]], [y[w], log.col("yd_m")[w]], "-", color="m", lw=1.5)
    ax.plot(x[w], y[w], "X", color="m", ms=9, gid="worst",
            label=f"worst: {e_xy[w] * 100:.1f} cm at t = {log.col('t_s')[w]:.0f} s")


def write_figures(log: RunLog, out: Path, title: str,
                  infeasible_spans_s: tuple | list = (),
                  events: list[dict] | tuple = (), on_estimate: bool | None = None
                  ) -> list[Path]:
    """The run's figures as PNG files in `out` (build_figures)."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, fig in build_figures(log, title, infeasible_spans_s, events,
                                   on_estimate).items():
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    return written


def build_figures(log: RunLog, title: str, infeasible_spans_s: tuple | list = (),
                  events: list[dict] | tuple = (), on_estimate: bool | None = None
                  ) -> dict[str, plt.Figure]:
    """The run's figures by file name; time plots shade the infeasible and saturated
    spans and mark incidents, failsafes and failures (docs/report.md#figures). The
    caller closes them. `on_estimate`: the run flew on the EKF (metrics' `feedback`);
    None judges by the log's GPS fixes. A truth-feedback rehearsal's log can hold the
    one frame the EKF ran before AHRS_EKF_TYPE reached the vehicle."""
    t = log.col("t_s")
    e_xy, e_psi = tracking_errors(log)
    built: dict[str, plt.Figure] = {}
    infeasible = [tuple(s) for s in infeasible_spans_s]
    saturated = saturated_spans(t, log.col("saturated"))
    events = list(events)

    def save(fig, name: str) -> None:
        built[name] = fig

    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.plot(log.col("xd_m"), log.col("yd_m"), "k--", lw=1.2, label="desired")
    ax.plot(log.col("x_m"), log.col("y_m"), "C0", lw=1.0, label="actual (truth)")
    if on_estimate is None:
        on_estimate = _flew_on_estimate(log)
    if on_estimate:
        ax.plot(log.col("xe_m"), log.col("ye_m"), "C1", lw=0.8, label="estimate (EKF)")
        ax.plot(log.col("gps_x_m"), log.col("gps_y_m"), ".", color="C2", ms=2.0,
                label="GPS fixes")
    ax.plot(log.col("x_m")[0], log.col("y_m")[0], "go", label="start")
    _path_figure(ax, log, e_xy)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: path")
    save(fig, "path.png")

    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, e_xy * 100, "C0", label="position error")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("position error e_xy [cm]")
    ax.grid(True, alpha=0.3)
    _decorate(ax, infeasible, saturated, events)
    ax.set_title(f"{title}: position deviation (mean {np.mean(e_xy) * 100:.1f} cm)")
    save(fig, "e_xy.png")

    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, np.degrees(np.unwrap(log.col("psid_rad"))), "k--", lw=1.2, label="desired")
    ax.plot(t, np.degrees(np.unwrap(log.col("psi_rad"))), "C0", lw=1.0, label="actual")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("heading [deg] (unwrapped)")
    ax.grid(True, alpha=0.3)
    _decorate(ax, infeasible, saturated, events)
    ax.set_title(f"{title}: heading")
    save(fig, "heading.png")

    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, np.degrees(e_psi), "C3", label="heading error")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("heading error e_psi [deg]")
    ax.grid(True, alpha=0.3)
    _decorate(ax, infeasible, saturated, events)
    mean_psi = np.mean(np.degrees(np.abs(e_psi)))
    ax.set_title(f"{title}: heading error (mean |e_psi| {mean_psi:.2f} deg)")
    save(fig, "e_psi.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(4):
        ax.plot(t, log.col(f"f{i + 1}_n"), lw=0.9, label=thrust_label(i + 1))
    fmax, fmin = log.col("f_max_n"), log.col("f_min_n")
    if np.all(np.isfinite(fmax)):
        ax.plot(t, fmax, "k:", lw=1, label="limits")
        ax.plot(t, fmin, "k:", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("thrust [N]")
    ax.grid(True, alpha=0.3)
    shade_spans(ax, infeasible, saturated)
    mark_events(ax, events)
    ax.legend(ncol=4, fontsize=7)
    sat_pct = np.mean(log.col("saturated")) * 100
    ax.set_title(f"{title}: thruster forces (saturated {sat_pct:.1f} % of the time)")
    save(fig, "thrusts.png")

    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, log.col("fdx_n"), label="toward east (x)")
    ax.plot(t, log.col("fdy_n"), label="toward north (y)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("disturbance force [N]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"{title}: random disturbance")
    save(fig, "disturbance.png")
    if on_estimate:
        write_estimate_figure(log, t, title, save)
    return built


def write_estimate_figure(log: RunLog, t: np.ndarray, title: str, save) -> None:
    """estimate.png: |estimate - truth| and the GPS fixes' |fix - truth| over time (the
    fix against the truth when it arrived: its latency shows), and the heading error."""
    e_pos, e_psi = estimate_errors(log)
    gx = log.col("gps_x_m")
    has = np.isfinite(gx)
    gps_err = np.hypot(gx[has] - log.col("x_m")[has], log.col("gps_y_m")[has]
                       - log.col("y_m")[has])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    ax1.plot(t[has], gps_err * 100, ".", color="C2", ms=2.5, label="GPS fix - truth")
    ax1.plot(t, e_pos * 100, "C1", lw=1.0, label="estimate - truth")
    ax1.set_ylabel("position error [cm]")
    ax1.grid(True, alpha=0.3)
    ax1.legend()
    finite = e_pos[np.isfinite(e_pos)]
    mean = f"{finite.mean() * 100:.1f} cm" if finite.size else "none logged"
    ax1.set_title(f"{title}: navigation (mean estimate error {mean})")
    ax2.plot(t, np.degrees(e_psi), "C3", lw=1.0)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("heading estimate error [deg]")
    ax2.grid(True, alpha=0.3)
    save(fig, "estimate.png")


def navigation_lines(metrics: dict) -> str:
    """report.md: what the loop flew on, and how good the estimate was."""
    if metrics.get("feedback") != "ekf":
        return ("\nFeedback: truth (the simulator's state, as the thesis reproduction "
                "requires; AHRS_EKF_TYPE = 10).\n")
    e, h = metrics["estimate_error_m"], metrics["estimate_heading_error_deg"]
    g = metrics.get("gps_error_m", {})
    text = (f"\nFeedback: EKF (AHRS_EKF_TYPE = 3) on sensors `{metrics['sensors']}`. "
            f"Estimate error mean / p95 / max {e['mean']:.3f} / {e['p95']:.3f} / "
            f"{e['max']:.3f} m (GPS fixes: {g.get('mean', float('nan')):.3f} / "
            f"{g.get('p95', float('nan')):.3f} / {g.get('max', float('nan')):.3f} m; the "
            f"receiver's 95 % radius {metrics.get('gps_budget_r95_m', float('nan')):.3f} m); "
            f"heading estimate error mean {h['mean']:.2f} deg, max {h['max']:.2f} deg")
    hi = metrics.get("compass_hard_iron_heading_error_deg")
    if hi is not None:
        text += (f"; the compass's uncorrected hard-iron offset implies up to {hi:.2f} deg "
                 "of heading error")
    return text + ".\n"


def row_table(name: str, metrics: dict, thesis: dict | None) -> str:
    """Markdown: this run beside the thesis's row."""
    m = metrics
    lines = ["| run | mean e_xy [m] | max | min | RMSE | mean abs(e_psi) [deg] |",
             "|---|---|---|---|---|---|"]
    if thesis:
        lines.append(f"| thesis {name} | {thesis['mean_e_xy_m']:.3f} | {thesis['max_e_xy_m']:.3f} "
                     f"| {thesis['min_e_xy_m']:.3f} | {thesis['rmse_e_xy_m']:.3f} "
                     f"| {thesis['mean_abs_e_psi_deg']:.2f} |")
    e = m["e_xy_m"]
    lines.append(f"| this run ({m['actuators']}) | {e['mean']:.3f} | {e['max']:.3f} "
                 f"| {e['min']:.3f} | {e['rmse']:.3f} | {m['e_psi_deg']['mean']:.2f} |")
    return "\n".join(lines) + "\n"


def summary_line(name: str, metrics: dict, out: object) -> str:
    """The one line a run prints when it ends."""
    m = metrics
    return (f"{name}: mean e_xy {m['e_xy_m']['mean']:.3f} m, max {m['e_xy_m']['max']:.3f} m, "
            f"mean |e_psi| {m['e_psi_deg']['mean']:.2f} deg, "
            f"{m['realtime_factor']:.1f}x real time -> {out}")
