"""The sitl's SIM_* values: the one owner of the weather, the thruster faults, the GPS
switch and noise, and the supply while a run goes (docs/injection.md#parameters).

The command line (--wind, --current, --disturbance, --supply, --fault) and a SIM_*
PARAM_SET from the simulator link both end here: `initial_values` turns the options
into SIM_* values, `set` validates one value against the table (links/sim_params.py)
and applies it to the simulator and the sensors, `fault` applies a --fault schedule
entry and keeps SIM_ENGINE_FAIL / SIM_ENGINE_STUCK saying what is in force. Nothing
here knows MAVLink (sitl.sim_link encodes the answers).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from links.sim import N_THRUSTERS
from links.sim_params import SIM_PARAMS, from_cw_north_deg, toward_ccw_east_deg
from sitl.environment import Disturbance, Environment, Flow
from sitl.esc import EscFault
from sitl.sensors import SensorSuite
from sitl.simulator import Simulator
from sitl.state_index import Supply

#: Gust knots of SIM_WIND_TURB are held this long [s] (the disturbance's default hold).
TURBULENCE_HOLD_S = 2.0
#: Seed offset of the gust profile, so it never repeats the disturbance force's.
TURBULENCE_SEED_OFFSET = 7919


def initial_values(env: Environment, supply_v: float | None, capacity_ah: float,
                   gps_noise_m: float) -> dict[str, float]:
    """The SIM_* values the sitl's options give (the table's defaults for the rest)."""
    v = {name: p.default for name, p in SIM_PARAMS.items()}
    v["SIM_WIND_SPD"] = env.wind.speed_mps
    v["SIM_WIND_DIR"] = from_cw_north_deg(env.wind.direction_deg)
    v["SIM_TIDE_SPEED"] = env.current.speed_mps
    v["SIM_TIDE_DIR"] = from_cw_north_deg(env.current.direction_deg)
    v["SIM_DIST_FORCE"] = env.disturbance_magnitude_n
    v["SIM_BATT_VOLTAGE"] = supply_v if supply_v is not None else 0.0
    v["SIM_BATT_CAP_AH"] = capacity_ah
    v["SIM_GPS_NOISE"] = gps_noise_m
    return v


class SimParams:
    """SIM_* values of one simulated boat (boat 0), applied to its simulator and sensors."""

    def __init__(self, sim: Simulator, sensors: SensorSuite, seed: int) -> None:
        self.sim, self.sensors, self.seed = sim, sensors, int(seed)
        self.values = initial_values(sim.environment, _fixed_supply(sim),
                                     sim.capacity_ah, sensors.noise.gps_pos_m)
        self._initial_soc = float(sim.supply[0, Supply.SOC])
        self._capacity0_ah = sim.capacity_ah
        self._gust: Disturbance | None = None
        #: the flows the run started with: their slow variation outlives any new mean
        self._wind0, self._current0 = sim.environment.wind, sim.environment.current

    # ---- reading ---------------------------------------------------------------------
    @property
    def gps_enabled(self) -> bool:
        return self.values["SIM_GPS1_ENABLE"] >= 0.5

    def wind_gust(self, t_s: float) -> np.ndarray:
        """SIM_WIND_TURB's gust (vx, vy) [m/s] ENU at t (zero without turbulence)."""
        if self._gust is None:
            return np.zeros(2)
        return self._gust.force(t_s)[0]

    # ---- writing ---------------------------------------------------------------------
    def set(self, name: str, value: float) -> str | None:
        """Apply SIM_* `name` = value now; returns why it was refused (the range), else None.

        Unknown names are refused too (the caller answers with no PARAM_VALUE)."""
        spec = SIM_PARAMS.get(name)
        if spec is None:
            return f"{name}: not a simulator parameter"
        why = spec.refusal(value)
        if why is not None:
            return why
        value = float(int(value)) if spec.type == "int" else float(value)
        self.values[name] = value
        self._apply(name)
        return None

    def fault(self, thruster: int, mode: str, value: float | None) -> None:
        """A --fault schedule entry (thesis thruster 1..4), kept consistent with the masks."""
        self.sim.set_fault(thruster - 1, mode, value)
        bit = 1 << (thruster - 1)
        for name, on in (("SIM_ENGINE_FAIL", mode in ("dead", "derated")),
                         ("SIM_ENGINE_STUCK", mode == "stuck")):
            mask = int(self.values[name])
            self.values[name] = float(mask | bit if on else mask & ~bit)

    def _apply(self, name: str) -> None:
        sim, v = self.sim, self.values
        env = sim.environment
        if name in ("SIM_WIND_SPD", "SIM_WIND_DIR"):
            sim.environment = dataclasses.replace(env, wind=_mean_moved(
                self._wind0, v["SIM_WIND_SPD"], toward_ccw_east_deg(v["SIM_WIND_DIR"])))
        elif name in ("SIM_TIDE_SPEED", "SIM_TIDE_DIR"):
            sim.environment = dataclasses.replace(env, current=_mean_moved(
                self._current0, v["SIM_TIDE_SPEED"], toward_ccw_east_deg(v["SIM_TIDE_DIR"])))
        elif name == "SIM_WIND_TURB":
            turb = v[name]
            self._gust = None if turb == 0.0 else Disturbance(
                turb, TURBULENCE_HOLD_S, self.seed + TURBULENCE_SEED_OFFSET)
            sim.wind_gust = self.wind_gust if self._gust is not None else None
        elif name == "SIM_DIST_FORCE":
            sim.environment = dataclasses.replace(env, disturbance_magnitude_n=v[name])
            sim.disturbance.magnitude_n = v[name]  # same seeded profile, new bound
        elif name in ("SIM_ENGINE_FAIL", "SIM_ENGINE_MUL", "SIM_ENGINE_STUCK"):
            self._apply_engines()
        elif name == "SIM_GPS1_ENABLE":
            self.sensors.set_gps_outage(not self.gps_enabled)
        elif name == "SIM_GPS_NOISE":
            self.sensors.noise = dataclasses.replace(self.sensors.noise, gps_pos_m=v[name])
        elif name == "SIM_BATT_VOLTAGE":
            fixed = v[name]
            sim.supply[:, Supply.FIXED_VOLTAGE_V] = fixed
            if fixed > 0.0:
                sim.supply[:, Supply.VOLTAGE_V] = fixed
        elif name == "SIM_BATT_CAP_AH":
            cap = v[name] if v[name] > 0.0 else self._capacity0_ah
            used = sim.supply[:, Supply.CONSUMED_AH]
            sim.supply[:, Supply.SOC] = np.clip(self._initial_soc - used / cap, 0.0, 1.0)
            sim.capacity_ah = cap

    def _apply_engines(self) -> None:
        """SIM_ENGINE_FAIL x SIM_ENGINE_MUL (ArduPilot: thrust of the masked outputs scaled),
        SIM_ENGINE_STUCK: the ESC keeps the pulse it has now; failing wins over stuck."""
        v, sim = self.values, self.sim
        fail, stuck, mul = int(v["SIM_ENGINE_FAIL"]), int(v["SIM_ENGINE_STUCK"]), \
            v["SIM_ENGINE_MUL"]
        for k in range(N_THRUSTERS):
            bit = 1 << k
            if fail & bit:
                sim.set_fault(k, "dead" if mul == 0.0 else "derated",
                              None if mul == 0.0 else mul)
            elif stuck & bit:
                if sim.fault_mode[0, k] != EscFault.STUCK:  # already stuck: keep its pulse
                    sim.set_fault(k, "stuck", float(sim.cmd[0, k]))
            else:
                sim.set_fault(k, "ok")


def _mean_moved(flow0: Flow, speed_mps: float, direction_deg: float) -> Flow:
    """The run's starting flow with a new mean speed [m/s] and direction [deg CCW from
    east, toward]: its slow variation (amplitudes, period) is kept, the speed swing capped
    at the new mean so the speed never goes negative (a later, larger mean gets the whole
    swing back). roboboat-sitl's --wind/--current give constant flows; a varying one comes
    from an Environment built in process (tests, scripts)."""
    return dataclasses.replace(flow0, speed_mps=speed_mps, direction_deg=direction_deg,
                               speed_amplitude_mps=min(flow0.speed_amplitude_mps, speed_mps))


def _fixed_supply(sim: Simulator) -> float | None:
    fixed = float(sim.supply[0, Supply.FIXED_VOLTAGE_V])
    return fixed if fixed > 0.0 else None
