"""The sitl's truth log: DIR/truth.csv (one row per frame) and DIR/events.json.

Row semantics copy rehearsal/offline.py so the rehearsal can merge truth.csv with the
autopilot's control.csv on t_s into a `rehearsal.runlog.RunLog`: the row at t holds the
planar truth of the state sent in the frame stamped t (x, y, psi, vx, vy, r), then what
happened over the step from t: thrust after it (f1..f4), the disturbance force applied
over it, supply voltage and total ESC current after it, the PWM applied over it, and
the wind and water current (ENU velocity, gust included) applied over it.
t_s is written with 6 decimals (exactly the frame's time_usec); the rest with 9
significant digits, like RunLog.save_csv.

Rows are buffered in a preallocated block and written in chunks, so logging costs
microseconds per frame and the file is complete after `close()` (clean shutdown).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

COLUMNS: tuple[str, ...] = (
    "t_s", "x_m", "y_m", "psi_rad", "vx_mps", "vy_mps", "r_radps",
    "f1_n", "f2_n", "f3_n", "f4_n", "fdx_n", "fdy_n", "voltage_v", "current_a",
    "pwm1_us", "pwm2_us", "pwm3_us", "pwm4_us",
    "wind_vx_mps", "wind_vy_mps", "current_vx_mps", "current_vy_mps",
)
IDX = {c: i for i, c in enumerate(COLUMNS)}
_FMT = ",".join(["%.6f"] + ["%.9g"] * (len(COLUMNS) - 1))


class TruthLog:
    """Chunked CSV writer for truth rows plus an event list written as JSON at close."""

    def __init__(self, log_dir: str | Path, chunk_rows: int = 1000) -> None:
        self.dir = Path(log_dir)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._f = open(self.dir / "truth.csv", "w", encoding="ascii")
        except OSError as exc:
            raise OSError(f"--log-dir {log_dir}: cannot create truth.csv: {exc}") from exc
        self._f.write(",".join(COLUMNS) + "\n")
        self._buf = np.empty((chunk_rows, len(COLUMNS)))
        self._n = 0
        self.rows = 0
        self.events: list[dict] = []
        self._closed = False

    def append(self, t_s: float, planar: np.ndarray, thrust_n: np.ndarray,
               disturbance_n: np.ndarray, voltage_v: float, current_a: float,
               pwm_us: np.ndarray, flows: np.ndarray | None = None) -> None:
        r = self._buf[self._n]
        r[0] = t_s
        r[1:7] = planar
        r[7:11] = thrust_n
        r[11:13] = disturbance_n
        r[13] = voltage_v
        r[14] = current_a
        r[15:19] = pwm_us
        r[19:23] = 0.0 if flows is None else flows
        self._n += 1
        self.rows += 1
        if self._n == self._buf.shape[0]:
            self.flush()

    def event(self, t_s: float, kind: str, detail: str = "", **extra: object) -> None:
        self.events.append({"t_s": round(float(t_s), 6), "kind": kind, "detail": detail,
                            **extra})

    def flush(self) -> None:
        if self._n:
            np.savetxt(self._f, self._buf[: self._n], delimiter=",", fmt=_FMT)
            self._n = 0
        self._f.flush()

    def close(self, summary: dict | None = None) -> None:
        """Flush the rows, write events.json (and sitl_summary.json if given)."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self._f.close()
        (self.dir / "events.json").write_text(json.dumps(self.events, indent=1) + "\n")
        if summary is not None:
            (self.dir / "sitl_summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def load_truth_csv(path: str | Path) -> dict[str, np.ndarray]:
    """truth.csv -> {column: array}; checks the header is exactly COLUMNS."""
    path = Path(path)
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
    if tuple(header) != COLUMNS:
        raise ValueError(f"{path}: header {header} is not the truth-log columns {COLUMNS}")
    arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {c: arr[:, i] for i, c in enumerate(COLUMNS)}
