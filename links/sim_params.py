"""The simulator's SIM_* parameters: the one table (`data/sim_params.toml`) both ends of
the simulator link read, and the one conversion of ArduPilot's flow directions
(docs/injection.md#parameters).

A ground station sets SIM_* on the autopilot (PARAM_SET); the autopilot forwards it on
the simulator link (PARAM_SET, autopilot -> sitl); the sitl applies it at its next frame
and answers PARAM_VALUE with what it applied (the old value when it refuses), and the
autopilot's parameter reads return that. The sitl answers PARAM_REQUEST_LIST on the
simulator link with all its values (the autopilot asks when it connects).
No pymavlink here: both ends encode the messages themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from datafile import DataFileError, Table

TABLE_PATH = Path(__file__).resolve().parent / "data" / "sim_params.toml"
_KEYS = ("type", "default", "min", "max", "unit", "description", "source", "ardupilot")
_OPTIONAL_KEYS = ("refused_between",)


class SimParamError(DataFileError):
    """The SIM_* table is malformed; the message names the file and the field."""


@dataclass(frozen=True, slots=True)
class SimParam:
    """One row of the SIM_* table."""

    name: str
    type: str  # "float" | "int"
    default: float
    min: float
    max: float
    unit: str
    description: str
    source: str
    ardupilot: str
    #: values strictly between these two are refused (SIM_BATT_VOLTAGE: 0 < V < 10)
    refused_between: tuple[float, float] | None = None

    def range_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        text = f"{self.min:g}..{self.max:g}{unit}"
        if self.refused_between is not None:
            lo, hi = self.refused_between
            text += f", not between {lo:g} and {hi:g}"
        return text

    def refusal(self, value: float) -> str | None:
        """Why `value` is refused (with the range), or None when it is allowed."""
        if not isinstance(value, int | float) or not math.isfinite(value):
            return f"{self.name} {value!r} refused: not a number (range {self.range_text()})"
        gap = self.refused_between
        if not self.min <= value <= self.max or (
                self.type == "int" and not float(value).is_integer()) or (
                gap is not None and gap[0] < value < gap[1]):
            return f"{self.name} {value:g} refused: range {self.range_text()}"
        return None


def load_sim_params(path: Path | str = TABLE_PATH) -> dict[str, SimParam]:
    """The table by name (sorted); SimParamError names the file and the field."""
    table = Table.read(path, SimParamError)
    out: dict[str, SimParam] = {}
    for name in sorted(table):
        row = table.table(name)
        row.check_keys(_KEYS + _OPTIONAL_KEYS, required=_KEYS)
        kind = row.text("type", choices=("float", "int"), what="type")
        read = row.integer if kind == "int" else row.number
        lo, hi = read("min"), read("max")
        default = read("default", lo=lo, hi=hi)
        gap = None
        if "refused_between" in row:
            a, b = row.numbers("refused_between", length=2)
            if not lo <= a < b <= hi:
                raise row.error("refused_between", f"needs {lo:g} <= lo < hi <= {hi:g}")
            gap = (a, b)
        out[name] = SimParam(name, kind, float(default), float(lo), float(hi), row.text("unit"),
                             row.text("description", nonempty=True),
                             row.text("source", nonempty=True),
                             row.text("ardupilot", nonempty=True), gap)
    return out


#: The table, read once per process.
SIM_PARAMS: dict[str, SimParam] = load_sim_params()
SIM_PARAM_NAMES: tuple[str, ...] = tuple(SIM_PARAMS)


def is_sim_param(name: str) -> bool:
    return name in SIM_PARAMS


def toward_ccw_east_deg(from_cw_north_deg: float) -> float:
    """ArduPilot's direction a flow comes FROM (deg clockwise from north) -> the
    simulator's direction it flows TOWARD (deg counter-clockwise from east, ENU;
    docs/model.md#environment). Wind from the north (0) blows toward 270 (south)."""
    return (270.0 - from_cw_north_deg) % 360.0


def from_cw_north_deg(toward_ccw_east_deg_: float) -> float:
    """The inverse of toward_ccw_east_deg."""
    return (270.0 - toward_ccw_east_deg_) % 360.0
