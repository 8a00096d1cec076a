"""The processes' logs as data: the sitl's truth.csv and the autopilot's control.csv
merged on sim time into one RunLog (what the offline runner fills in-process, so metrics
and figures are computed by the same code; docs/rehearsal.md#merge), plus the event and
summary readers."""

from __future__ import annotations

import contextlib
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from rehearsal.errors import RehearsalError
from rehearsal.runlog import IDX, RunLog
from sitl.options import SitlOptions

CONTROL_HZ = SitlOptions.frame_hz  # the autopilot answers every frame: one row per frame
FRAME_US = 1_000_000 // CONTROL_HZ
# truth.csv columns copied into the RunLog (the rest comes from control.csv)
TRUTH_COLUMNS = ("x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "r_radps", "f1_n", "f2_n",
                 "f3_n", "f4_n", "fdx_n", "fdy_n", "voltage_v", "current_a")
CONTROL_COLUMNS = ("xd_m", "yd_m", "psid_rad", "f1_cmd_n", "f2_cmd_n", "f3_cmd_n", "f4_cmd_n",
                   "pwm1_us", "pwm2_us", "pwm3_us", "pwm4_us", "saturated", "f_max_n",
                   "f_min_n", "tau_x_n", "tau_y_n", "tau_n_nm")


def _read_csv(path: Path) -> tuple[dict[str, int], np.ndarray]:
    if not path.is_file():
        raise RehearsalError(f"{path}: missing (did the process write its log?)")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2) if path.stat().st_size \
        else np.zeros((0, len(header)))
    if data.size and data.shape[1] != len(header):
        raise RehearsalError(f"{path}: {data.shape[1]} columns, header has {len(header)}")
    return {c: i for i, c in enumerate(header)}, data.reshape(-1, len(header))


#: nav.csv (the autopilot's estimator log) columns -> RunLog columns
NAV_COLUMNS = {"x_m": "xe_m", "y_m": "ye_m", "psi_rad": "psie_rad", "gps_x_m": "gps_x_m",
               "gps_y_m": "gps_y_m", "flags": "ekf_flags"}


def merge_logs(truth_csv: Path, control_csv: Path, duration_s: float | None,
               nav_csv: Path | None = None) -> RunLog:
    """Join truth and control rows on t_s (whole microseconds) from the first armed
    frame; keep `duration_s` of plan time (the offline runner runs round(duration × 100)
    steps). A frame answered twice keeps the autopilot's last answer. The estimate the
    loop flew on comes from nav.csv when the EKF ran, else it is the truth."""
    t_idx, truth = _read_csv(truth_csv)
    c_idx, ctrl = _read_csv(control_csv)
    for name, idx, cols in (("truth.csv", t_idx, ("t_s", *TRUTH_COLUMNS)),
                            ("control.csv", c_idx, ("t_s", "armed", *CONTROL_COLUMNS))):
        missing = [c for c in cols if c not in idx]
        if missing:
            raise RehearsalError(f"{name}: missing columns {missing}")
    ctrl = ctrl[ctrl[:, c_idx["armed"]] > 0.5]
    if not len(ctrl):
        raise RehearsalError(f"{control_csv}: no armed frame (the vehicle never flew)")
    t_key = np.round(truth[:, t_idx["t_s"]] * 1e6).astype(np.int64)
    c_key = np.round(ctrl[:, c_idx["t_s"]] * 1e6).astype(np.int64)
    _, last = np.unique(c_key[::-1], return_index=True)  # the last answer per frame
    ctrl = ctrl[len(c_key) - 1 - last]
    c_key = np.round(ctrl[:, c_idx["t_s"]] * 1e6).astype(np.int64)
    common, ti, ci = np.intersect1d(t_key, c_key, assume_unique=False, return_indices=True)
    start_us = common[0] if len(common) else 0
    keep = common >= start_us
    if duration_s is not None:
        keep &= common < start_us + round(duration_s * CONTROL_HZ) * FRAME_US
    ti, ci, common = ti[keep], ci[keep], common[keep]
    runlog = RunLog(max(1, len(common)))
    for k in range(len(common)):
        row = runlog.row()
        row[IDX["t_s"]] = (common[k] - start_us) / 1e6
        for c in TRUTH_COLUMNS:
            row[IDX[c]] = truth[ti[k], t_idx[c]]
        for c in CONTROL_COLUMNS:
            row[IDX[c]] = ctrl[ci[k], c_idx[c]]
    n = runlog.n
    data = runlog.data
    if nav_csv is not None and nav_csv.is_file() and nav_csv.stat().st_size:
        n_idx, nav = _read_csv(nav_csv)
        n_key = np.round(nav[:, n_idx["t_s"]] * 1e6).astype(np.int64)
        _, first = np.unique(n_key, return_index=True)  # a re-sent frame: its first row
        n_key, nav = n_key[first], nav[first]
        pos = np.searchsorted(n_key, common)
        ok = (pos < len(n_key)) & (n_key[np.minimum(pos, len(n_key) - 1)] == common)
        for src, dst in NAV_COLUMNS.items():
            col = np.full(len(common), np.nan)
            col[ok] = nav[pos[ok], n_idx[src]]
            data[:n, IDX[dst]] = col[:n]
    else:  # truth feedback: the loop flew on the truth
        for src, dst in (("x_m", "xe_m"), ("y_m", "ye_m"), ("psi_rad", "psie_rad")):
            data[:n, IDX[dst]] = data[:n, IDX[src]]
    return runlog


def read_json(path: Path, missing: Any) -> Any:
    """A process's JSON file (sitl_summary.json, events.json); `missing` if absent."""
    if not path.is_file():
        return missing
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RehearsalError(f"{path}: not JSON: {exc}") from None


def read_events(path: Path) -> list[dict]:
    """The autopilot's events.jsonl (one JSON object per line); missing file: none."""
    if not path.is_file():
        return []
    out = []
    for k, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise RehearsalError(f"{path}:{k}: not a JSON object: {exc}") from None
    return out


def failed_thrusters(events: list[dict]) -> list[int]:
    """Thrusters (1..4) the autopilot declared failed: its "thruster_failed" events."""
    return sorted({int(e["thruster"]) for e in events if e.get("kind") == "thruster_failed"})


def read_statustext(path: Path) -> list[tuple[float, str]]:
    """(t_s, text) from the autopilot's statustext.csv (t_s, severity, text), for the
    report's events.json; nothing decides on this text."""
    if not path.is_file():
        return []
    out = []
    with path.open(newline="", errors="replace") as fh:
        for row in list(csv.reader(fh))[1:]:
            with contextlib.suppress(ValueError, IndexError):
                out.append((float(row[0]), row[2]))
    return out
