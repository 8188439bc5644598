"""`swarm formation show|list|set`: describe matrices without a swarm, or push one to it."""

from __future__ import annotations

import json
import math

from swarm import formation as fm


def describe(f: fm.Formation) -> dict:
    return {"name": f.name, "lead": f.lead,
            "rows": {str(i): [r.leader, r.dpsi, r.l] for i, r in f.rows.items()},
            "slots": {str(i): [round(x, 6), round(y, 6)] for i, (x, y) in f.slots().items()}}


def show(f: fm.Formation) -> str:
    lines = [f"{f.name}: lead robot {f.lead}, {len(f.rows)} robots (slots in the lead frame, m)",
             f"{'robot':>5} {'leader':>6} {'dpsi(deg)':>9} {'l(m)':>6} {'kind':>8} "
             f"{'slot x':>7} {'slot y':>7}"]
    slots = f.slots()
    for i, r in f.rows.items():
        x, y = slots[i]
        lines.append(f"{i:>5} {r.leader:>6} {math.degrees(r.dpsi):>9.1f} {r.l:>6.2f} "
                     f"{r.kind():>8} {x:>7.2f} {y:>7.2f}")
    return "\n".join(lines)


def main(args) -> int:
    if args.action == "list":
        print("presets (the paper's matrices, metres):")
        for name, (desc, rows, _) in fm.PRESETS.items():
            print(f"  {name:<9} {len(rows)} robots  {desc}")
        print("generators (any size: NAME-N, or sized by the team):")
        for g in fm.GENERATORS:
            print(f"  {g}")
        extra = fm.plugin_generators()
        if extra:
            print("generators of plugins (docs/extending.md):")
            for name, g in extra.items():
                print(f"  {name:<9} {g.about or '-'}\n  {'':<9} from {g.source}")
        return 0
    if args.action == "show":
        f = fm.load_spec(args.spec, args.n)
        print(json.dumps(describe(f)) if args.json else show(f))
        return 0
    from swarm.cli.control import formation_set
    return formation_set(args)
