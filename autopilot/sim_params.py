"""The autopilot's side of the SIM_* parameters (docs/injection.md#parameters): they sit
in the vehicle's parameter store (so every ground station lists, reads and sets them
like any other), a change a ground station makes is forwarded to the simulator, and
what the simulator answers it applies is written back, so a parameter read returns the
simulator's value. The table is links/sim_params.py's, shared with the sitl.
"""

from __future__ import annotations

from collections.abc import Callable

from autopilot.core.params import ParamRangeError, ParamSpec, ParamStore, ParamValue, float32
from autopilot.sim_client import SimClient
from links.gcs import Severity
from links.sim_params import SIM_PARAMS, SimParam

#: Until the simulator has answered, the list request and unanswered sets are re-sent
#: this often [s wall] (the link is datagram; the simulator may start later).
RESEND_PERIOD_S = 1.0


def sim_param_specs() -> list[ParamSpec]:
    """The SIM_* table as autopilot parameter specs."""
    return [_spec(p) for p in SIM_PARAMS.values()]


def _spec(p: SimParam) -> ParamSpec:
    cast = int if p.type == "int" else float
    return ParamSpec(p.name, p.type, cast(p.default), cast(p.min), cast(p.max), p.unit,
                     p.description, p.source, refused_between=p.refused_between)


class SimParamRelay:
    """Forward SIM_* sets to the simulator and keep the store at what it applies."""

    def __init__(self, store: ParamStore, sim: SimClient,
                 say: Callable[[int, str], None]) -> None:
        self.store, self.sim, self.say = store, sim, say
        self.synced = False  # the simulator has announced its values
        self._pending: dict[str, ParamValue] = {}
        self._writing_back = False
        self._next_resend_s = 0.0
        store.add_listener(self._on_change)

    def _on_change(self, name: str, _old: ParamValue, new: ParamValue) -> None:
        if name in SIM_PARAMS and not self._writing_back:
            self._pending[name] = new
            self.sim.send_param_set(name, float(new), SIM_PARAMS[name].type == "int")

    def tick(self, now_s: float) -> None:
        """Take the simulator's answers; re-ask while it has not answered."""
        values, self.sim.param_values = self.sim.param_values, []
        for name, value in values:
            self._write_back(name, value)
        if now_s < self._next_resend_s:
            return
        self._next_resend_s = now_s + RESEND_PERIOD_S
        if not self.synced:
            self.sim.request_param_list()
        for name, value in self._pending.items():
            self.sim.send_param_set(name, float(value), SIM_PARAMS[name].type == "int")

    def _write_back(self, name: str, value: float) -> None:
        if name not in SIM_PARAMS or name not in self.store:
            return
        self.synced = True
        asked = self._pending.pop(name, None)
        self._writing_back = True
        try:
            self.store.set(name, value)
        except ParamRangeError:  # the simulator runs another table: say so, keep ours
            self.say(Severity.WARNING, f"{name}: simulator value {value:g} outside "
                                       f"{self.store.spec(name).range_text()}")
        finally:
            self._writing_back = False
        if asked is not None and float32(asked) != float32(value):
            self.say(Severity.WARNING, f"{name} {float(asked):g} refused by the sim, "
                                       f"kept {value:g}")
