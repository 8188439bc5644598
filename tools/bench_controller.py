"""Micro-benchmark (not a test): the cost of one controller step for one robot.

    python -m tools.bench_controller
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from agents.controller import Controller, Inputs
from swarm.bodies import body
from swarm.params import for_platform

CASES = {
    "oblique, open space": Inputs(0.1, (0.6,) * 9, 0.02, (1, 0.7, 1.5), leader=(1.7, 0.3),
                                  v_ref=0.3),
    "oblique, 3 sensors see": Inputs(0.1, (0.6, 0.6, 0.3, 0.25, 0.5, 0.6, 0.6, 0.6, 0.6), 0.02,
                                     (1, 0.7, 1.5), leader=(1.7, 0.3), v_ref=0.3),
    "lead robot to target": Inputs(0.1, (0.6,) * 9, 0.02, (0, 0.0, 1.5), target=(8.0, 0.2)),
}


def per_step_us(inputs: Inputs, fixed_points: bool, n: int = 3000, repeats: int = 5) -> float:
    c = Controller(for_platform("paper-sim", 0.02), body("paper-sim"), np.random.default_rng(0))
    for _ in range(200):
        c.step(inputs, fixed_points)
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            c.step(inputs, fixed_points)
        runs.append((time.perf_counter() - t) / n * 1e6)
    return statistics.median(runs)


def main() -> None:
    print(f"{'case':<26} {'step (us)':>10} {'+ fixed points (us)':>20}")
    for name, inputs in CASES.items():
        print(f"{name:<26} {per_step_us(inputs, False):>10.1f} {per_step_us(inputs, True):>20.1f}")


if __name__ == "__main__":
    main()
