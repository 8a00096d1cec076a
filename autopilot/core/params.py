"""Autopilot parameters: the table and the store (the MAVLink protocol is
autopilot.mavlink.param_protocol).

`load_param_table` reads `data/params.toml` once and validates every field, so nothing
downstream re-checks names, types or ranges. `ParamStore` owns the values: constant
count, stable indices (position in the name-sorted table, so identical across restarts),
a `set` that refuses out-of-range values with the range instead of clamping, persistence
to a file, and change listeners so the loop reacts to a new gain without polling.
Integers are exact up to 2**24, as ArduPilot's C-cast float encoding needs.
"""

from __future__ import annotations

import math
import os
import re
import struct
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from datafile import DataFileError, Table, unknown_key_hint

DEFAULT_TABLE_PATH = Path(__file__).resolve().parents[1] / "data" / "params.toml"

PARAM_ID_MAX_LEN = 16  # MAVLink param_id is char[16], not necessarily null-terminated
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_C_CAST_EXACT_INT = 2**24  # float32 holds every integer up to this magnitude exactly
_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")
_REQUIRED_KEYS = ("type", "default", "min", "max", "unit", "description")
_OPTIONAL_KEYS = ("source", "values")

ParamValue = float | int
ChangeListener = Callable[[str, ParamValue, ParamValue], None]


class ParamTableError(DataFileError):
    """The parameter table file is malformed; the message names file, parameter, field."""


class ParamFileError(DataFileError):
    """The persisted-values file is malformed; the message names the file and entry."""


class ParamRangeError(ValueError):
    """A set was refused; the old value is kept. The message states the allowed range."""


class UnknownParamError(KeyError):
    """No parameter with that name or index."""


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One row of the parameter table (validated)."""

    name: str
    type: str  # "float" or "int"
    default: ParamValue
    min: ParamValue
    max: ParamValue
    unit: str
    description: str
    source: str = ""
    #: int parameters with named values accept only these (ArduPilot's @Values)
    values: tuple[tuple[int, str], ...] = ()
    #: values strictly between these two are refused (a SIM_* table row may say so)
    refused_between: tuple[float, float] | None = None

    def range_text(self) -> str:
        """Human-readable allowed values with unit, e.g. '0..60 N' or '0 (off), 1 (on)'."""
        if self.values:
            return ", ".join(f"{v} ({label})" for v, label in self.values)
        unit = f" {self.unit}" if self.unit else ""
        text = f"{self.min:g}..{self.max:g}{unit}"
        if self.refused_between is not None:
            text += f", not between {self.refused_between[0]:g} and {self.refused_between[1]:g}"
        return text

    def allows(self, value: ParamValue) -> bool:
        """Within min..max, outside a refused gap, and one of the named values when there
        are any."""
        gap = self.refused_between
        return self.min <= value <= self.max and (
            gap is None or not gap[0] < value < gap[1]) and (
            not self.values or any(value == v for v, _ in self.values))


def float32(value: float) -> float:
    """Round to the nearest IEEE single, the precision PARAM_VALUE carries."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _number(row: Table, key: str, kind: str) -> ParamValue:
    if kind == "float":
        return row.number(key)
    value = row.integer(key)
    if not -_C_CAST_EXACT_INT <= value <= _C_CAST_EXACT_INT:
        raise row.error(key, f"{value} is outside +-2**24, not exact as a C-cast float")
    return value


def _parse_spec(table: Table, name: str) -> ParamSpec:
    if len(name) > PARAM_ID_MAX_LEN:
        raise table.error(name, f"name has {len(name)} characters, max {PARAM_ID_MAX_LEN}")
    if not _NAME_RE.match(name):
        raise table.error(name, "name must be upper-case letters, digits, underscore")
    row = table.table(name)
    row.check_keys(_REQUIRED_KEYS + _OPTIONAL_KEYS, required=_REQUIRED_KEYS)
    kind = row.text("type", choices=("float", "int"), what="type")
    default = _number(row, "default", kind)
    lo = _number(row, "min", kind)
    hi = _number(row, "max", kind)
    if lo > hi:
        raise row.error("min", f"{lo} is greater than max {hi}")
    unit = row.text("unit")
    if not lo <= default <= hi:
        raise row.error("default", f"{default} is outside {lo}..{hi}")
    description = row.text("description", nonempty=True)
    values = _named_values(row, kind, lo, hi, default)
    return ParamSpec(
        name=name,
        type=kind,
        default=default,
        min=lo,
        max=hi,
        unit=unit,
        description=description,
        source=row.text("source", ""),
        values=values,
    )


def _named_values(row: Table, kind: str, lo: ParamValue, hi: ParamValue,
                  default: ParamValue) -> tuple[tuple[int, str], ...]:
    if "values" not in row:
        return ()
    if kind != "int":
        raise row.error("values", "only int parameters can have named values")
    named = row.table("values")
    out = []
    for key in named:
        if not key.lstrip("-").isdigit():
            raise named.error(key, "a value must be an integer")
        value = int(key)
        if not lo <= value <= hi:
            raise named.error(key, f"{value} is outside {lo}..{hi}")
        out.append((value, named.text(key, nonempty=True)))
    if default not in [v for v, _ in out]:
        raise row.error("default", f"{default} is not one of the named values")
    return tuple(sorted(out))


def load_param_table(path: Path | str = DEFAULT_TABLE_PATH) -> list[ParamSpec]:
    """Read and validate a parameter table TOML file; returns specs sorted by name.

    Raises ParamTableError naming the file, the parameter and the field at fault.
    """
    table = Table.read(path, ParamTableError)
    if not len(table):
        raise table.error(None, "no parameters defined")
    specs = [_parse_spec(table, name) for name in table]
    return sorted(specs, key=lambda s: s.name)


class ParamStore:
    """Current parameter values with range-checked set, persistence and listeners.

    Persistence: only values that differ from the table default are written (as
    ArduPilot does), as a flat TOML file `NAME = value`, replaced atomically (temp file
    + fsync + rename) on every change so a crash never leaves a half-written file.
    On start, a persisted name that is no longer in the table, or a value now outside
    the table's range, is skipped and listed in `load_warnings` (the vehicle must still
    boot after a table change); a file that does not parse raises ParamFileError.
    """

    def __init__(self, specs: list[ParamSpec], persist_path: Path | str | None = None):
        if not specs:
            raise ValueError("ParamStore needs at least one parameter spec")
        ordered = sorted(specs, key=lambda s: s.name)
        names = [s.name for s in ordered]
        if len(set(names)) != len(names):
            raise ValueError("duplicate parameter names in specs")
        self._specs: dict[str, ParamSpec] = {s.name: s for s in ordered}
        self._names: tuple[str, ...] = tuple(names)
        self._index: dict[str, int] = {n: i for i, n in enumerate(names)}
        self._values: dict[str, ParamValue] = {s.name: s.default for s in ordered}
        self._listeners: list[ChangeListener] = []
        self.persist_path = Path(persist_path) if persist_path is not None else None
        self.load_warnings: list[str] = []
        if self.persist_path is not None and self.persist_path.exists():
            self._load_persisted(self.persist_path)

    @classmethod
    def from_table(
        cls, table_path: Path | str = DEFAULT_TABLE_PATH, persist_path: Path | str | None = None,
        defaults: dict[str, ParamValue] | None = None,
        extra_specs: list[ParamSpec] | None = None,
    ) -> ParamStore:
        """Load the table file and the persisted values (if the file exists).

        `extra_specs` join the table (the simulator's SIM_* parameters, autopilot.sim_params).

        `defaults` replaces table defaults for this store (e.g. SYSID_THISMAV of instance
        N); a persisted value still wins. A name or value the table refuses raises
        ParamRangeError / UnknownParamError."""
        specs = load_param_table(table_path) + list(extra_specs or [])
        if defaults:
            by_name = {s.name: s for s in specs}
            for name, value in defaults.items():
                spec = by_name.get(name)
                if spec is None:
                    raise UnknownParamError(name)
                if not spec.allows(value):
                    raise ParamRangeError(f"{name}: default {value!r} outside range "
                                          f"{spec.range_text()}")
                by_name[name] = replace(spec, default=value)
            specs = list(by_name.values())
        return cls(specs, persist_path)

    # --- lookup -------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of parameters (constant for the store's lifetime)."""
        return len(self._names)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in index order."""
        return self._names

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise UnknownParamError(name) from None

    def index_of(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise UnknownParamError(name) from None

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise UnknownParamError(f"index {index} (count {len(self._names)})")
        return self._names[index]

    def get(self, name: str) -> ParamValue:
        self.spec(name)
        return self._values[name]

    def __getitem__(self, name: str) -> ParamValue:
        return self.get(name)

    def values(self) -> dict[str, ParamValue]:
        """A copy of all current values."""
        return dict(self._values)

    # --- change -------------------------------------------------------------------
    def coerce(self, name: str, value: float) -> ParamValue:
        """Check `value` against the spec and return it as stored; raise if refused.

        Float bounds are compared at float32 precision: a client that echoes the
        PARAM_VALUE it received for the maximum (float32-rounded) must not be refused.
        """
        spec = self.spec(name)
        if isinstance(value, bool) or not isinstance(value, int | float) or math.isnan(value):
            raise ParamRangeError(f"{name}: {value!r} is not a number; range {spec.range_text()}")
        if spec.type == "int":
            if not float(value).is_integer():
                raise ParamRangeError(
                    f"{name}: {value:g} is not an integer; range {spec.range_text()}"
                )
            stored: ParamValue = int(value)
        else:
            stored = float(value)
            if float32(stored) == float32(spec.min):
                stored = spec.min
            elif float32(stored) == float32(spec.max):
                stored = spec.max
        if not spec.allows(stored):
            raise ParamRangeError(f"{name}: {value:g} outside range {spec.range_text()}")
        return stored

    def set(self, name: str, value: float) -> ParamValue:
        """Set a parameter; returns the stored value.

        Refusal (ParamRangeError) leaves the old value in place. A real change is
        persisted before listeners run, so a listener may read the file.
        """
        stored = self.coerce(name, value)
        old = self._values[name]
        if stored == old and type(stored) is type(old):
            return old
        self._values[name] = stored
        if self.persist_path is not None:
            self.save(self.persist_path)
        for listener in list(self._listeners):
            listener(name, old, stored)
        return stored

    def add_listener(self, listener: ChangeListener) -> None:
        """Call `listener(name, old_value, new_value)` after every change."""
        self._listeners.append(listener)

    def remove_listener(self, listener: ChangeListener) -> None:
        self._listeners.remove(listener)

    # --- persistence --------------------------------------------------------------
    def save(self, path: Path | str) -> None:
        """Atomically write the non-default values to `path` (TOML)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        lines = ["# RoboBoat autopilot parameters that differ from the table default\n"]
        for name in self._names:
            value = self._values[name]
            if value != self._specs[name].default:
                lines.append(f"{name} = {value!r}\n")
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.writelines(lines)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def _load_persisted(self, path: Path) -> None:
        values = Table.read(path, ParamFileError)
        for name in values:
            if name not in self._specs:
                hint = unknown_key_hint(name, self._names)
                self.load_warnings.append(
                    f"{path}: {name}: not in the parameter table, ignored ({hint})")
                continue
            # a non-finite number is a value out of range (a warning), not a broken file
            value = values.number(name, finite=False)
            try:
                self._values[name] = self.coerce(name, value)
            except ParamRangeError as exc:
                self.load_warnings.append(f"{path}: {exc}; default kept")
