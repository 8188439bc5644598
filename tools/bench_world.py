"""Micro-benchmark of the world's per-tick maths: `python -m tools.bench_world`.

For N robots on a jittered grid 1 m apart among 20 rect obstacles (seeded), prints the median
wall time of one `ir_readings`, one `unicycle_step` and one `resolve_contacts` call, and of
the three together, as a world tick spends them.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from swarm.bodies import body
from world.kinematics import resolve_contacts, unicycle_step
from world.obstacles import Obstacle, disc_clearance, geometry
from world.sensors import ir_readings


def scene(n: int, n_obstacles: int, rng: np.random.Generator):
    """Robots on a grid 1 m apart, rect obstacles in the gaps, nothing overlapping at start."""
    side = math.ceil(math.sqrt(n))
    ij = np.array([(i % side, i // side) for i in range(n)], float)
    poses = np.column_stack([ij + rng.uniform(-0.1, 0.1, ij.shape),
                             rng.uniform(-np.pi, np.pi, n)])
    span = max(side, 3)
    obstacles, tries = [], 0
    while len(obstacles) < n_obstacles and tries < 10000:
        tries += 1
        o = Obstacle("rect", center=tuple(rng.uniform(-1.0, span, 2)),
                     size=tuple(rng.uniform(0.1, 0.4, 2)), angle=float(rng.uniform(0, np.pi)))
        segs, circ = geometry([o], 0.0)
        if disc_clearance(poses[:, :2], 0.2, segs, circ).min() > 0:
            obstacles.append(o)
    return poses, obstacles


def median_us(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(times))


def bench(n: int, b, n_obstacles: int, runs: int, rng, noise) -> tuple[float, ...]:
    poses, obstacles = scene(n, n_obstacles, rng)
    segs, circ = geometry(obstacles, 0.0)
    speed, omega, dt = np.full(n, 0.3), rng.uniform(-1, 1, n), 0.02
    new = unicycle_step(poses, speed, omega, dt)

    def tick():
        ir_readings(poses, b, segs, circ, rng=noise)
        stepped = unicycle_step(poses, speed, omega, dt)
        resolve_contacts(poses, stepped, b.radius, segs, circ)

    return (
        median_us(lambda: ir_readings(poses, b, segs, circ, rng=noise), runs),
        median_us(lambda: unicycle_step(poses, speed, omega, dt), runs),
        median_us(lambda: resolve_contacts(poses, new, b.radius, segs, circ), runs),
        median_us(tick, runs),
        median_us(lambda: geometry(obstacles, 1.0), runs),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=500)
    ap.add_argument("--obstacles", type=int, default=20)
    ap.add_argument("--robot", default="paper-sim")
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 24, 100])
    args = ap.parse_args(argv)
    b = body(args.robot)
    rng = np.random.default_rng(1)
    noise = np.random.default_rng(2)
    print(f"{args.robot}: {len(b.sensor_angles)} IR sensors x 3 rays, {args.obstacles} rects, "
          f"median of {args.runs} runs, microseconds per call")
    print(f"{'N':>5} {'ir_readings':>12} {'unicycle':>9} {'contacts':>9} {'tick':>8} "
          f"{'geometry':>9}")
    for n in args.sizes:
        ir, uni, con, tick, geo = bench(n, b, args.obstacles, args.runs, rng, noise)
        print(f"{n:>5} {ir:>12.0f} {uni:>9.0f} {con:>9.0f} {tick:>8.0f} {geo:>9.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
