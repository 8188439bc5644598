"""`swarm scenario check FILE...`: validate scenario files without running them."""

from __future__ import annotations

import json
import math
import re
import sys
from collections import Counter

from swarm import scenario as sc
from swarm.bodies import body


def summary(s: sc.Scenario) -> dict:
    """What a run of `s` would be, in plain JSON types."""
    poses = s.initial_poses()
    teams = []
    for k, t in enumerate(s.teams, 1):
        st = t.start
        teams.append({
            "team": k, "formation": t.formation.name, "robots": list(t.robots),
            "lead": t.formation.lead, "target": list(t.target) if t.target else None,
            "start": st.layout,
            "poses": {str(i): [round(v, 3) for v in poses[i]] for i in t.robots},
        })
    n_user = len(s.obstacles) - (4 if s.arena else 0)
    user = s.obstacles[:n_user]
    return {
        "name": s.name, "duration": s.duration, "dt": s.dt,
        "dt_jitter": list(s.dt_jitter) if s.dt_jitter else None, "clock": s.clock,
        "sensing": s.sensing, "seed": s.seed, "robot": s.robot,
        "diameter": body(s.robot).diameter, "on_failure": s.on_failure, "teams": teams,
        "obstacles": {"count": len(user), "kinds": dict(Counter(o["kind"] for o in user)),
                      "moving": sum(o["velocity"] != (0.0, 0.0) for o in user)},
        "arena": ({"size": list(s.arena[0]), "center": list(s.arena[1]),
                   "thickness": s.arena[2]} if s.arena else None),
        "events": [_event(e) for e in s.events],
        "radio": {"loss": s.radio.loss, "delay": s.radio.delay, "jitter": s.radio.jitter},
        "odometry_drift": list(s.drift), "pose_source": s.poses_from,
        "params": dict(s.params),
        "terms": [{"term": t.number, "name": t.name, "params": dict(t.params),
                   "robots": list(t.robots) if t.robots is not None else None} for t in s.terms],
    }


def _event(e: sc.Event) -> dict:
    what = getattr(e, e.action)
    out = {"t": e.t, "event": e.number, "action": e.action,
           "what": list(what) if isinstance(what, tuple) else what}
    if e.action in ("formation", "target"):
        out["team"] = e.team
    return out


def _event_text(e: dict) -> str:
    what = e["what"]
    if e["action"] == "formation":
        what = what if isinstance(what, str) else f"{len(what)} rows"
    elif e["action"] == "target":
        what = f"({what[0]:g}, {what[1]:g})"
    team = f" (team {e['team']})" if "team" in e else ""
    return f"t = {e['t']:g} s {e['action']} {what}{team}"


def text(path: str, d: dict) -> str:
    run = "forever" if d["duration"] is None else f"{d['duration']:g} s"
    jit = f" (jitter {d['dt_jitter'][0]:g}-{d['dt_jitter'][1]:g} s)" if d["dt_jitter"] else ""
    lines = [f"{path}: valid",
             f"  run: {run}, dt {d['dt']:g} s{jit}, clock {d['clock']}, sensing {d['sensing']}, "
             f"seed {d['seed']}, robot {d['robot']} ({d['diameter']:g} m), "
             f"on failure {d['on_failure']}"]
    for t in d["teams"]:
        target = "none" if t["target"] is None else f"({t['target'][0]:g}, {t['target'][1]:g})"
        lines.append(f"  team {t['team']}: {t['formation']}, robots "
                     f"{', '.join(map(str, t['robots']))} (lead {t['lead']}), target {target}, "
                     f"start {t['start']}")
    o = d["obstacles"]
    kinds = ", ".join(f"{n} {k}" for k, n in sorted(o["kinds"].items()))
    obst = f"{o['count']}" + (f" ({kinds}; {o['moving']} moving)" if o["count"] else "")
    if d["arena"]:
        w, h = d["arena"]["size"]
        obst += f"; arena {w:g} x {h:g} m"
    lines.append(f"  obstacles: {obst}")
    ev = "; ".join(_event_text(e) for e in d["events"]) or "none"
    lines.append(f"  events: {len(d['events'])}" + (f": {ev}" if d["events"] else ""))
    r = d["radio"]
    if r["loss"] or r["delay"] or r["jitter"]:
        lines.append(f"  radio: loss {r['loss']:g}, delay {r['delay']:g} s, jitter "
                     f"{r['jitter']:g} s")
    if any(d["odometry_drift"]):
        scale, bias = d["odometry_drift"]
        lines.append(f"  odometry drift: scale {scale:g}, heading {bias:g} rad/m")
    if (d["pose_source"] == "tracker") != (d["sensing"] == "vision"):  # not the default
        lines.append(f"  the supervisor plans from: {d['pose_source']} poses")
    if d["params"]:
        lines.append("  params: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float | int)
                                              and math.isfinite(v) else f"{k} = {v}"
                                              for k, v in d["params"].items()))
    for t in d["terms"]:
        who = "all robots" if t["robots"] is None else "robots " + ", ".join(map(str, t["robots"]))
        opts = ", ".join(f"{k} = {v}" for k, v in t["params"].items())
        lines.append(f"  term {t['term']}: {t['name']}" + (f" ({opts})" if opts else "")
                     + f", {who}")
    return "\n".join(lines)


def about(path) -> str:
    """A shipped scenario's first comment sentence: what it shows."""
    first = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        first.append(line.lstrip("# ").strip())
    text = " ".join(first)
    # a sentence ends at ". " but not after the paper's abbreviations (Sect. 5.1, Figs. 12)
    sentence = re.split(r"(?<!Sect)(?<!Sects)(?<!Fig)(?<!Figs)(?<!eq)\. ", text)[0].rstrip(".")
    return sentence if len(sentence) <= 110 else sentence[:107].rstrip() + "..."


def list_shipped(args) -> int:
    """The worked scenarios in the package, each runnable by its name."""
    rows = []
    for path in sorted(sc.SHIPPED.glob("*.toml"), key=lambda p: p.stem):
        s = sc.load(path)
        rows.append({"name": path.stem, "robots": len(s.robots),
                     "formations": [t.formation.name for t in s.teams],
                     "duration": s.duration, "sensing": s.sensing, "robot": s.robot,
                     "about": about(path), "file": str(path)})
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['robots']:>3} robots  {r['about']}")
    print("\nrun one with `swarm up --scenario NAME`; its file: `swarm scenario list --json`")
    return 0


def main(args) -> int:
    if args.action == "list":
        return list_shipped(args)
    return check(args)


def check(args) -> int:
    """Check each file; a summary of each good one on stdout, the one-line error of each bad
    one on stderr (as `swarm up --scenario` prints it); exit 2 if any was bad."""
    changes = {k: getattr(args, k) for k in ("seed", "robot") if getattr(args, k, None) is not None}
    bad, out = 0, []
    for path in args.files:
        try:
            s = sc.load(path)
            s = sc.override(s, **changes) if changes else s
        except sc.ScenarioError as e:
            bad += 1
            print(f"swarm scenario: error: {e}", file=sys.stderr)
            continue
        d = summary(s)
        if args.json:
            out.append({"file": path, **d})
        else:
            print(text(path, d))
    if args.json and out:
        print(json.dumps(out[0] if len(args.files) == 1 else out, indent=1))
    return 2 if bad else 0
