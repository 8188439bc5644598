"""A peer to measure the in-process engine against: Robotarium's Python simulator
(robotarium-python-simulator on PyPI, not a dependency of ours) stepping a formation of N
robots (six by default), no figure, no real-time pacing, no barrier QP, timed as a whole command.

The wheel on PyPI ships no examples, so the loop is written here after Robotarium's formation
example: a distance-based formation controller on single integrators (a regular polygon of
0.6 m edges, all pairs' distances: at N = 6 a hexagon with its diagonals), mapped to unicycles
by the simulator's own si -> uni dynamics.
The wheel is pure Python; it is installed on first use into a cache folder with pip
(`--no-deps`: it needs only numpy and matplotlib, which we have), and nothing is measured if
that fails.

    python -m tools.bench_peer [--steps 3000] [--n 6]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "swarm" / "robotarium"
PACKAGE = "robotarium-python-simulator"

LOOP = """
import sys
import numpy as np
from rps.robotarium import Robotarium
from rps.utilities.transformations import create_si_to_uni_dynamics

steps, n = int(sys.argv[1]), int(sys.argv[2])
ang = np.arange(n) * 2 * np.pi / n
slots = 0.3 / np.sin(np.pi / n) * np.stack([np.cos(ang), np.sin(ang)])  # 0.6 m edges
d = np.linalg.norm(slots[:, :, None] - slots[:, None, :], axis=0)  # desired distances
rng = np.random.default_rng(1)
box = 1.2 * np.sqrt(n / 6)  # as crowded at every n
start = np.vstack([rng.uniform(-box, box, (2, n)), rng.uniform(-np.pi, np.pi, (1, n))])
r = Robotarium(number_of_robots=n, show_figure=False, sim_in_real_time=False,
               initial_conditions=start)
si_to_uni = create_si_to_uni_dynamics()
gain = 10.0
for _ in range(steps):
    x = r.get_poses()
    p = x[:2]
    diff = p[:, None, :] - p[:, :, None]  # diff[:, i, j] = p_j - p_i
    dist2 = np.sum(diff ** 2, axis=0)
    w = gain * (dist2 - d ** 2)
    dxi = np.sum(w[None] * diff, axis=2)
    norms = np.linalg.norm(dxi, axis=0)
    big = norms > 0.15
    dxi[:, big] *= 0.15 / norms[big]
    r.set_velocities(np.arange(n), si_to_uni(dxi, x))
    r.step()
p = r.get_poses()[:2]
err = np.abs(np.linalg.norm(p[:, :, None] - p[:, None, :], axis=0) - d).max()
print(f"{err:.4f}")
"""


def rps_path() -> Path | None:
    """Where rps can be imported from: None if it is installed already, else the cache
    (installed there now if need be); raises RuntimeError if it cannot be had."""
    import importlib.util

    if importlib.util.find_spec("rps") is not None:
        return None
    if not (CACHE / "rps" / "robotarium.py").exists():
        out = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                              "--target", str(CACHE), PACKAGE],
                             capture_output=True, text=True, timeout=300)
        if out.returncode != 0 or not (CACHE / "rps" / "robotarium.py").exists():
            raise RuntimeError(f"pip could not install {PACKAGE}: "
                               f"{(out.stderr or out.stdout).strip().splitlines()[-1:]}")
    return CACHE


def run(steps: int = 3000, n: int = 6) -> dict:
    """Steps per second of the whole command with n robots (interpreter start-up included)."""
    where = rps_path()
    env = dict(os.environ)
    if where is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(where), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    # once untimed, as ours are warmed: its modules compile where bytecode is cached
    timed([sys.executable, "-c", LOOP, "2", str(n)], env)
    out, wall, cpu = timed([sys.executable, "-c", LOOP, str(steps), str(n)], env)
    if out.returncode != 0:
        raise RuntimeError(f"the Robotarium loop failed: {out.stderr.strip().splitlines()[-1:]}")
    return {"steps": steps, "n": n, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "steps_per_s": round(steps / wall, 1), "steps_per_cpu_s": round(steps / cpu, 1),
            "final_distance_error_m": float(out.stdout.strip().splitlines()[-1])}


def timed(cmd: list[str], env: dict | None = None) -> tuple[subprocess.CompletedProcess, float, float]:
    """A whole command: its wall time and the CPU time it and its children used (on a
    shared machine the CPU time is the steadier of the two)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return out, wall, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--n", type=int, default=6, help="robots (the simulator holds at most 50)")
    args = ap.parse_args()
    try:
        r = run(args.steps, args.n)
    except (RuntimeError, subprocess.TimeoutExpired) as e:
        print(f"bench_peer: {e}", file=sys.stderr)
        return 1
    print(f"Robotarium formation loop, {r['n']} robots: {r['steps']} steps in {r['wall_s']} s: "
          f"{r['steps_per_s']} steps/s, {r['steps_per_cpu_s']} per CPU second (largest "
          f"distance error at the end "
          f"{r['final_distance_error_m']} m)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
