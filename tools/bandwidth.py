"""Bytes a robot sends and receives, counted from a recording's samples (payloads only).

    python -m tools.bandwidth RUN.mcap [--json]

A robot receives its sensors, its leader's pose (radio sensing), S and its control orders
(and, in realtime, the events); it sends its cmd, pose and state. Per tick and per
simulated second (a realtime run's rate on the wire; a lockstep run goes as fast as it can,
so multiply the per-tick figure by its tick rate). Payloads only: docs/multi-host.md has the
wire figures (Zenoh framing, TCP/IP, keep-alives) measured on network namespaces.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict

from swarm import messages as m
from swarm.recording import check_file, samples


def count(path: str) -> dict:
    sizes: dict[str, list[int]] = defaultdict(lambda: [0, 0])  # key -> [samples, bytes]
    ticks, dt = 0, None
    for s in samples(check_file(path)):
        if s.key.startswith("/viz/"):
            continue
        c = sizes[s.key]
        c[0] += 1
        c[1] += len(s.data)
        if s.key.endswith("/world/truth"):
            ticks += 1
        elif s.key.endswith("/world/info") and dt is None:
            try:
                dt = m.WorldInfo.from_wire(s.data).dt
            except m.DecodeError:
                pass
    if not ticks:
        raise SystemExit(f"{path}: no truth samples (not a run's recording?)")
    dt = dt or 0.02
    robots = sorted({int(k.split("/")[2]) for k in sizes if k.split("/")[1:2] == ["robot"]
                     and k.split("/")[2].isdigit()})
    prefix = next(iter(sizes)).split("/")[0]

    def per_tick(key: str) -> float:
        return sizes[key][1] / ticks if key in sizes else 0.0

    shared = per_tick(f"{prefix}/formation") + per_tick(f"{prefix}/event")
    rows = {}
    for i in robots:
        base = f"{prefix}/robot/{i}"
        out = sum(per_tick(f"{base}/{k}") for k in ("cmd", "pose", "state"))
        # everyone but the lead follows one leader's pose: the mean pose stream
        poses = [per_tick(f"{prefix}/robot/{j}/pose") for j in robots]
        inn = (per_tick(f"{base}/sensors") + per_tick(f"{base}/control") + shared
               + (sum(poses) / len(poses) if poses else 0.0))
        rows[i] = {"in_per_tick": round(inn, 1), "out_per_tick": round(out, 1),
                   "in_per_s": round(inn / dt), "out_per_s": round(out / dt)}
    mean = {k: round(sum(r[k] for r in rows.values()) / len(rows), 1) for k in next(iter(
        rows.values()))} if rows else {}
    return {"file": str(path), "ticks": ticks, "dt": dt, "robots": len(robots),
            "per_key_bytes_per_tick": {k: round(v[1] / ticks, 1) for k, v in sorted(sizes.items())},
            "truth_per_tick": round(per_tick(f"{prefix}/world/truth"), 1),
            "per_robot": rows, "mean_robot": mean}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bandwidth", description=__doc__.split("\n")[0])
    ap.add_argument("file", metavar="RUN.mcap")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    r = count(a.file)
    if a.json:
        print(json.dumps(r, indent=1))
        return 0
    mr = r["mean_robot"]
    print(f"{r['file']}: {r['robots']} robots, {r['ticks']} ticks of {r['dt']} s")
    print(f"per robot (payloads): in {mr['in_per_tick']:.0f} B/tick = {mr['in_per_s']:.0f} B/s, "
          f"out {mr['out_per_tick']:.0f} B/tick = {mr['out_per_s']:.0f} B/s (per simulated s)")
    print(f"truth: {r['truth_per_tick']:.0f} B/tick")
    for k, v in r["per_key_bytes_per_tick"].items():
        print(f"  {k:32s} {v:8.1f} B/tick")
    return 0


if __name__ == "__main__":
    sys.exit(main())
