"""Commands that act on a running swarm through the supervisor's control queryable:
`swarm kill|stop ID`, `swarm status [--json]`, `swarm formation set NAME|FILE [--team T]`.
They work from any host on the same router."""

from __future__ import annotations

import json
import math
import sys
import time

from swarm import formation as fm
from swarm import messages as m
from swarm.bus import Bus, BusError
from swarm.errors import InputError
from swarm.topics import Topics

MODE_LISTEN = 0.5  # s of robot states heard for `swarm status`: each robot sends 10 a second


def request(args, req: m.Request, timeout: float = 5.0, modes: dict | None = None) -> dict:
    """One control request; InputError (exit 2) if the supervisor refuses it. With `modes`,
    also each robot's mode as its own states say ("lost": it neither hears nor sees its
    leader), heard for MODE_LISTEN: the supervisor does not follow the robots' states."""
    try:
        with Bus(args.connect, connect_timeout=3.0) as bus:
            t = Topics(args.prefix)
            if modes is not None:
                def on_state(key, payload, attachment):
                    try:
                        modes[int(key.split("/")[-2])] = m.State.from_wire(payload).mode
                    except (m.DecodeError, ValueError):
                        pass  # a bad sample names no mode
                bus.subscribe(t.state("*"), on_state)
                time.sleep(MODE_LISTEN)
            replies = bus.query(t.query_control, req.to_wire(), timeout=timeout)
    except BusError as e:
        raise SystemExit(_fail(f"{e} (is a swarm running? see swarm up)")) from None
    if not replies:
        raise SystemExit(_fail("no supervisor answered"))
    reply = m.unpack(replies[0])
    if not isinstance(reply, dict):
        raise SystemExit(_fail("the supervisor's reply is not a map"))
    if reply.get("ok") is False:
        raise InputError(reply.get("error", "refused"))
    return reply


def _fail(msg: str) -> int:
    print(f"swarm: {msg}", file=sys.stderr)
    return 1


def formation_set(args) -> int:
    spec = args.spec
    if spec.endswith(".toml"):
        f = fm.load_spec(spec)  # validated here, before anything is published
        spec = [[r.leader, r.dpsi, r.l] for r in f.rows.values()]
        if list(f.rows) != list(range(1, len(f.rows) + 1)):
            raise InputError(f"{args.spec}: give robots in the file only as 1..n for now")
    reply = request(args, m.SetFormation(spec, args.team))
    print(reply.get("did", "done"))
    return 0


def main(args) -> int:
    if args.command == "status":
        modes: dict[int, str] = {}
        st = request(args, m.Status(), modes=modes)
        for rid, r in st["robots"].items():
            r["mode"] = modes.get(int(rid))
        if args.json:
            print(json.dumps(st))
            return 0
        print(f"S version {st['version']}, t = {st['t']:.1f} s, formation error "
              + ", ".join("-" if e is None or math.isnan(e) else f"{e:.3f} m"
                          for e in st["formation_error"]))
        print(f"{'robot':>5} {'team':>4} {'alive':>5} {'leader':>6} {'dpsi(deg)':>9} {'l(m)':>6} "
              f"{'dist err(m)':>11} {'bearing err(deg)':>16}  mode")
        for rid, r in st["robots"].items():
            row = r["row"] or [None, math.nan, math.nan]
            de = "-" if r["distance_error"] is None else f"{r['distance_error']:+.3f}"
            be = "-" if r["bearing_error"] is None else f"{math.degrees(r['bearing_error']):+.1f}"
            print(f"{rid:>5} {r['team']:>4} {'yes' if r['alive'] else 'no':>5} "
                  f"{'-' if row[0] is None else row[0]:>6} {math.degrees(row[1]):>9.1f} "
                  f"{row[2]:>6.2f} {de:>11} {be:>16}  {r['mode'] or '-'}")
        return 0
    if args.command == "kill":
        req = m.Kill(args.id, remove=bool(getattr(args, "remove", False)))
    else:
        req = {"stop": m.Stop, "resume": m.Resume}[args.command](args.id)
    reply = request(args, req)
    print(reply.get("did", "done"))
    return 0
