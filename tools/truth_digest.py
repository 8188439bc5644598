"""The world's truth in a recording, as one digest: two lockstep runs of the same scenario and
seed hold the same truth byte for byte, however they were run (one `swarm up`, split over
hosts, `--engine inproc`).

    python -m tools.truth_digest RUN.mcap ... [--json]

Prints, for each file, how many `swarm/world/truth` samples it holds and the sha256 of their
payloads joined in order.
"""

from __future__ import annotations

import argparse
import hashlib
import json

from swarm.recording import check_file, samples


def digest(path: str) -> dict:
    h, n = hashlib.sha256(), 0
    for s in samples(check_file(path), ["swarm/world/truth"]):
        h.update(s.data)
        n += 1
    return {"file": str(path), "truth_samples": n, "sha256": h.hexdigest()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.truth_digest",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+", metavar="RUN.mcap")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = [digest(f) for f in a.files]
    if a.json:
        print(json.dumps(rows if len(rows) > 1 else rows[0], indent=1))
        return 0
    width = max(len(r["file"]) for r in rows)
    for r in rows:
        print(f"{r['file']:<{width}}  {r['sha256']} ({r['truth_samples']} samples)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
