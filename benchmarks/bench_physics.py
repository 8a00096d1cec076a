"""Physics throughput benchmark. Not a test: prints medians.

    python benchmarks/bench_physics.py [--repeats 5]

Measures RK4 at 200 Hz (dt = 5 ms): steps/s for one boat and boat-steps/s for a batch
of 1000, for the bare hull kernel (thrust as input) and for the whole plant (ESC lag
and curve, battery, environment, events) through `sitl.simulator.Simulator`, plus the
plain numpy reference for scale. Compilation is excluded (warm-up call first).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from sitl import kernel, reference
from sitl.environment import Environment
from sitl.params import pack_params
from sitl.simulator import Simulator
from sitl.state_index import (
    DISTURBANCE,
    N_INPUT,
    N_STATE,
    THRUST,
    WATER_CURRENT,
    WIND,
    State,
)
from sitl.vessel import load_vessel

DT = 0.005


def _median_rate(fn, work: int, repeats: int) -> float:
    fn()  # warm-up / compile
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - t0))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    r = args.repeats
    v = load_vessel()
    p = pack_params(v)
    u = np.zeros(N_INPUT)
    u[THRUST] = [-10.0, 5.0, 20.0, 15.0]
    u[WATER_CURRENT] = [0.15, 0.15]
    u[WIND] = [2.25, 1.5]
    u[DISTURBANCE] = [5.0, -3.0]

    def x0() -> np.ndarray:
        x = np.zeros(N_STATE)
        x[State.Z] = 0.01
        return x

    n1 = 200_000
    one = _median_rate(lambda: kernel.step_one(x0(), u, p, DT, n1), n1, r)

    def one_by_one() -> None:
        x = x0()
        for _ in range(20_000):
            kernel.step_one(x, u, p, DT, 1)
    one_call = _median_rate(one_by_one, 20_000, r)

    nb, ns = 1000, 200
    X = np.tile(x0(), (nb, 1))
    U = np.tile(u, (nb, 1))
    P = np.tile(p, (nb, 1))
    st = np.zeros(nb, np.int64)

    def batch() -> None:
        kernel.step_batch(X, U, P, DT, ns, st)
    batch_rate = _median_rate(batch, nb * ns, r)

    env = Environment.thesis()
    cmd = np.array([1400.0, 1450.0, 1650.0, 1700.0])
    sim1 = Simulator(vessel=v, environment=env)

    def plant_one() -> None:
        for _ in range(5000):
            sim1.step(cmd, 2)
    plant1 = _median_rate(plant_one, 10_000, r)

    simb = Simulator(vessel=v, environment=env, n_boats=nb, seeds=np.arange(nb))

    def plant_batch() -> None:
        for _ in range(20):
            simb.step(cmd, 10)
    plantb = _median_rate(plant_batch, nb * 200, r)

    def ref() -> None:
        x = x0()
        for _ in range(1000):
            x = reference.rk4_step(x, u, v, DT)
    ref_rate = _median_rate(ref, 1000, max(1, r // 2))

    from numba import get_num_threads
    print(f"RoboBoat physics benchmark: RK4 at 200 Hz, median of {r}, "
          f"{os.cpu_count()} cores, numba threads {get_num_threads()}")
    print(f"  hull kernel, one boat, 200k steps per call : {one / 1e3:10.0f} k steps/s")
    print(f"  hull kernel, one boat, one step per call   : {one_call / 1e3:10.0f} k steps/s")
    print(f"  hull kernel, batch of 1000                 : {batch_rate / 1e6:10.2f} M boat-steps/s")
    print(f"  full plant (ESC+battery+env), one boat,    : {plant1 / 1e3:10.0f} k steps/s "
          f"(2 substeps per control call)")
    print(f"  full plant, batch of 1000                  : {plantb / 1e6:10.2f} M boat-steps/s "
          f"(10 substeps per call)")
    print(f"  plain numpy reference, one boat            : {ref_rate / 1e3:10.1f} k steps/s")
    print(f"  speed-up kernel vs reference               : {one / ref_rate:10.0f} x")


if __name__ == "__main__":
    main()
