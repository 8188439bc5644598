"""The report of a `swarm chaos` run: every fault with its time, when the swarm detected it
and when the formation held again; the formation error over the run; what the recording
lost and when. Written as OUT/chaos.json, OUT/chaos.md and OUT/chaos.png (a timeline).

Rules, so that the numbers mean one thing (times are run seconds: the sim time of the
realtime run, as the launcher's clock gives it from the first tick):
- *Detected* is the first sign, after the fault, that the swarm noticed it: `robot_lost` of
  every robot hit (kill, host-kill, freeze, link-cut), `robot_up` of the robot resumed, the
  launcher seeing the supervisor's or the router's process end, a robot whose leader's
  broadcasts stopped (`lost` mode; radio-burst), the supervisor's `bad_samples` event
  (junk), its `foreign_formation` event (foreign-s).
- *Recovered* is the first time, once the fault is over (detected; for a fault that lasts,
  its end; for the supervisor, the new one's `taken over` S; for the router, its restart),
  from which every team of the S the robots follow is formed (swarm.formation's team_good
  and shape_good, the rule of `swarm report`) for HOLD (1 s); the time from the fault.
- *Lost* are the world's truth ticks missing from the recording (its segments read as one
  run): each stretch with its sim times and the fault it follows, if one explains it (a
  supervisor killed loses up to about a second before the kill and the time until the next
  one records; a router down, the time it is down). A stretch no fault explains is a
  failure of the recording.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from swarm.recording import load
from tools.report import formed_at

SIGNS = {"kill": "robot_lost", "host-kill": "robot_lost", "freeze": "robot_lost",
         "link-cut": "robot_lost", "resume": "robot_up", "supervisor": "supervisor_exit",
         "radio-burst": "leader_lost", "junk": "bad_samples", "foreign-s": "foreign_formation"}
EXPLAINS = {"supervisor": (2.0, 15.0), "router": (1.0, 10.0)}  # s before / after the fault


def _first(heard: list[dict], kind: str, after: float, robot=None) -> float | None:
    for h in heard:
        if h["kind"] == kind and h["at"] >= after - 1e-6 and (robot is None or h["robot"] == robot):
            return h["at"]
    return None


def detected(f: dict, heard: list[dict]) -> float | None:
    k, at = f["kind"], f["at"]
    if k == "router":
        return f.get("killed_at")  # the launcher saw its exit (it waits on the process)
    sign = SIGNS[k]
    if k in ("kill", "host-kill", "freeze", "link-cut", "resume"):
        times = [_first(heard, sign, at, rid) for rid in f.get("robots", [])]
        return None if not times or None in times else max(times)
    return _first(heard, sign, at)


def ready(f: dict, det: float | None, heard: list[dict]) -> float | None:
    """From when the formation may count as held again."""
    if det is None:
        return None
    k = f["kind"]
    if k == "supervisor":
        for h in heard:
            if h["kind"] == "formation" and h.get("why") == "taken over" and h["at"] >= det:
                return h["at"]
        return None
    if k == "router":
        return f.get("back_at")
    return max(det, f.get("until", det))


def held_at(t: np.ndarray, ok: np.ndarray, start: float) -> float | None:
    """First time >= start from which ok holds for HOLD: `swarm report`'s forming rule."""
    return formed_at(t, ok, start, math.inf)


def lost_windows(record: str, faults: list[dict]) -> dict:
    """The truth ticks missing from the recording, in stretches, each with the fault that
    explains it (None if none does)."""
    run = load(record, with_states=False)
    ticks = sorted({tr.tick for tr in run.truth})
    t_of = {tr.tick: tr.t for tr in run.truth}
    dt = (run.truth[1].t - run.truth[0].t) / max(1, run.truth[1].tick - run.truth[0].tick) \
        if len(run.truth) > 1 else 0.02
    out = []
    for a, b in zip(ticks, ticks[1:], strict=False):
        if b - a > 1:
            t0, t1 = t_of[a] + dt, t_of[b] - dt
            # the latest fault that can explain it (the stretch starts near or after it)
            cause = next((f for f in reversed(faults) if f["kind"] in EXPLAINS
                          and f["at"] - EXPLAINS[f["kind"]][0] <= t0 <= f["at"] + EXPLAINS[f["kind"]][1]),
                         None)
            out.append({"from": round(t0, 3), "to": round(t1, 3), "ticks": b - a - 1,
                        "cause": None if cause is None else f"{cause['kind']} at {cause['at']:.1f} s"})
    return {"segments": [{"file": Path(p).name, "complete": e.complete} for p, e in run.segment_ends],
            "truth_recorded": len(ticks), "first_tick": ticks[0] if ticks else None,
            "last_tick": ticks[-1] if ticks else None,
            "missing": sum(w["ticks"] for w in out), "windows": out,
            "unexplained": [w for w in out if w["cause"] is None]}


def pct(xs: list[float], q: float) -> float | None:
    return round(float(np.percentile(xs, q)), 3) if xs else None


def build(log: dict, record: str) -> dict:
    heard = sorted(log["heard"], key=lambda h: h["at"])
    tl = log["timeline"]
    t = np.array([x[0] for x in tl]) if tl else np.zeros(0)
    ok = np.array([x[3] for x in tl], dtype=bool) if tl else np.zeros(0, bool)
    err = np.array([x[2] for x in tl], dtype=float) if tl else np.zeros(0)
    faults = []
    for f in log["faults"]:
        row = {k: f[k] for k in ("at", "kind") if k in f}
        row.update({k: f[k] for k in ("target", "robots", "until", "skipped") if k in f})
        if "skipped" not in f:
            det = detected(f, heard)
            rdy = ready(f, det, heard)
            rec = held_at(t, ok, rdy) if rdy is not None else None
            row["detected_at"] = det
            row["detection_s"] = None if det is None else round(det - f["at"], 3)
            row["recovered_at"] = rec
            row["recovery_s"] = None if rec is None else round(rec - f["at"], 3)
        faults.append(row)
    applied = [f for f in faults if "skipped" not in f]
    kinds = {}
    for k in dict.fromkeys(f["kind"] for f in faults):
        fs = [f for f in applied if f["kind"] == k]
        det = [f["detection_s"] for f in fs if f["detection_s"] is not None]
        rec = [f["recovery_s"] for f in fs if f["recovery_s"] is not None]
        kinds[k] = {"faults": len(fs), "skipped": sum(f["kind"] == k and "skipped" in f for f in faults),
                    "detected": len(det), "recovered": len(rec),
                    "detection_p50_s": pct(det, 50), "detection_max_s": pct(det, 100),
                    "recovery_p50_s": pct(rec, 50), "recovery_p99_s": pct(rec, 99),
                    "recovery_max_s": pct(rec, 100)}
    rec_all = [f["recovery_s"] for f in applied if f["recovery_s"] is not None]
    lost = lost_windows(record, applied)
    finite = err[np.isfinite(err)] if len(err) else err
    rep = {
        "command": log.get("command"),
        "scenario": log["scenario"], "robots": len(log["robots"]), "duration_s": log["duration"],
        "seed": log["seed"], "every": log["every"], "schedule": log["schedule"],
        "skipped_kinds": log["skipped"], "wall_s": log["wall_s"],
        "supervisor_restarts": log["restarts"],
        "faults_applied": len(applied), "faults_skipped": len(faults) - len(applied),
        "detected": sum(f["detected_at"] is not None for f in applied),
        "recovered": len(rec_all),
        "recovery_p50_s": pct(rec_all, 50), "recovery_p99_s": pct(rec_all, 99),
        "recovery_max_s": pct(rec_all, 100),
        "kinds": kinds,
        "formation_error": {"samples": len(err), "mean_m": _r(finite.mean()) if len(finite) else None,
                            "p50_m": _r(np.median(finite)) if len(finite) else None,
                            "max_m": _r(finite.max()) if len(finite) else None,
                            "formed_fraction": _r(ok.mean()) if len(ok) else None},
        "recording": lost,
        "leftover_processes": log["leftovers"],
        "world_stats": log["world_stats"],
        "faults": faults,
        "timeline": [[round(a, 2), _r(e), bool(o)] for a, _, e, o, _n in tl],
    }
    rep["ok"] = bool(applied and rep["detected"] == len(applied) and rep["recovered"] == len(applied)
                     and not lost["unexplained"] and not log["leftovers"])
    return rep


def _r(x) -> float | None:
    x = float(x)
    return round(x, 4) if math.isfinite(x) else None


def summary(rep: dict) -> str:
    lines = [f"swarm chaos: {rep['faults_applied']} faults ({rep['faults_skipped']} skipped), "
             f"{rep['detected']} detected, {rep['recovered']} recovered; recovery p50 "
             f"{_s(rep['recovery_p50_s'])}, p99 {_s(rep['recovery_p99_s'])}, max "
             f"{_s(rep['recovery_max_s'])}; recording missing {rep['recording']['missing']} truth "
             f"ticks in {len(rep['recording']['windows'])} windows "
             f"({len(rep['recording']['unexplained'])} unexplained); "
             f"{len(rep['leftover_processes'])} processes left"]
    return "\n".join(lines)


def _s(x) -> str:
    return "-" if x is None else f"{x:.2f} s"


def table(rep: dict) -> list[str]:
    """Per kind: faults, detected, detection and recovery times; then all of them. The rows
    docs/reliability.md quotes (tests/test_chaos_docs.py checks them against the JSON)."""
    out = ["| kind | faults | detected | detection p50 | detection max | recovered | "
           "recovery p50 | recovery p99 | recovery max |", "|---|---|---|---|---|---|---|---|---|"]
    for k, v in rep["kinds"].items():
        out.append(f"| {k} | {v['faults']} | {v['detected']} | {_s(v['detection_p50_s'])} | "
                   f"{_s(v['detection_max_s'])} | {v['recovered']} | {_s(v['recovery_p50_s'])} | "
                   f"{_s(v['recovery_p99_s'])} | {_s(v['recovery_max_s'])} |")
    out.append(f"| all | {rep['faults_applied']} | {rep['detected']} | | | {rep['recovered']} | "
               f"{_s(rep['recovery_p50_s'])} | {_s(rep['recovery_p99_s'])} | "
               f"{_s(rep['recovery_max_s'])} |")
    return out


def docs_block(rep: dict) -> list[str]:
    """What docs/reliability.md quotes of a soak: the command, the figures, the table."""
    kinds = rep["kinds"]
    rec = rep["recording"]
    lines = [f"`{rep['command']}`: {rep['faults_applied']} faults in {rep['duration_s']:g} s "
             f"(each kind {min(v['faults'] for v in kinds.values())}-"
             f"{max(v['faults'] for v in kinds.values())} times), {rep['detected']} detected, "
             f"{rep['recovered']} recovered (the formation held again): recovery p50 "
             f"{_s(rep['recovery_p50_s'])}, p99 {_s(rep['recovery_p99_s'])}, max "
             f"{_s(rep['recovery_max_s'])}; {rep['supervisor_restarts']} supervisor restarts, "
             f"{len(rec['segments'])} recording segments; the recording lacks "
             f"{rec['missing']} of {rec['truth_recorded'] + rec['missing']} truth ticks in "
             f"{len(rec['windows'])} windows, {len(rec['unexplained'])} of them unexplained by a "
             f"fault; {len(rep['leftover_processes'])} processes left behind.", ""]
    return lines + table(rep)


def slim(rep: dict) -> dict:
    """The report without its 0.1 s timeline: what docs/chaos/ keeps."""
    return {k: v for k, v in rep.items() if k != "timeline"}


def markdown(rep: dict) -> str:
    out = [f"# Chaos run: {rep['scenario']}, {rep['robots']} robots, {rep['duration_s']:g} s", "",
           summary(rep).removeprefix("swarm chaos: ").capitalize() + ".", ""]
    if rep["skipped_kinds"]:
        out += ["Kinds left out on this machine: " + "; ".join(
            f"{k} ({why})" for k, why in rep["skipped_kinds"].items()), ""]
    out += table(rep)
    fe = rep["formation_error"]
    out += ["", f"Formation error over the run ({fe['samples']} samples, one every 0.1 s): mean "
            f"{fe['mean_m']} m, median {fe['p50_m']} m, max {fe['max_m']} m; formed "
            f"{(fe['formed_fraction'] or 0) * 100:.1f} % of the time.", ""]
    rec = rep["recording"]
    out += [f"Recording: {len(rec['segments'])} segments, {rec['truth_recorded']} truth ticks "
            f"recorded ({rec['first_tick']}-{rec['last_tick']}), {rec['missing']} missing:"]
    out += [f"- {w['from']:.2f}-{w['to']:.2f} s: {w['ticks']} ticks, "
            f"{w['cause'] or 'NOT EXPLAINED by a fault'}" for w in rec["windows"]] or ["- none"]
    out += ["", "| t (s) | kind | target | detected after | recovered after |", "|---|---|---|---|---|"]
    for f in rep["faults"]:
        if "skipped" in f:
            out.append(f"| {f['at']:.1f} | {f['kind']} | skipped: {f['skipped']} | | |")
        else:
            out.append(f"| {f['at']:.1f} | {f['kind']} | {f.get('target', '')} | "
                       f"{_s(f['detection_s'])} | {_s(f['recovery_s'])} |")
    return "\n".join(out) + "\n"


COLORS = {"kill": "tab:red", "host-kill": "darkred", "freeze": "tab:blue", "resume": "tab:cyan",
          "supervisor": "tab:purple", "router": "black", "radio-burst": "tab:orange",
          "link-cut": "tab:brown", "junk": "tab:gray", "foreign-s": "tab:green"}


def figure(rep: dict, path: Path) -> None:
    """The formation error over the run with each fault (a line, shaded until the formation
    held again) and the recording's lost stretches (black at the top); below, the first
    120 s of faults closer up (a long run's lines crowd together)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl = rep["timeline"]
    applied = [f for f in rep["faults"] if "skipped" not in f]
    start = applied[0]["at"] - 5 if applied else 0.0
    spans = [(None, None), (start, start + 120)] if tl and tl[-1][0] > start + 200 else [(None, None)]
    fig, axes = plt.subplots(len(spans), 1, figsize=(14, 4.2 * len(spans)), squeeze=False)
    for ax, (a, b) in zip(axes[:, 0], spans, strict=True):
        pts = [x for x in tl if (a is None or a <= x[0] <= b)]
        e = [math.nan if x[1] is None else x[1] for x in pts]
        ax.plot([x[0] for x in pts], e, lw=0.7, color="tab:blue", label="formation error (36)")
        top = max([v for v in e if math.isfinite(v)] or [1.0])
        seen = set()
        for f in applied:
            if a is not None and not a <= f["at"] <= b:
                continue
            c = COLORS.get(f["kind"], "tab:gray")
            ax.axvline(f["at"], color=c, lw=0.6 if a is None else 1.0, alpha=0.7,
                       label=None if f["kind"] in seen else f["kind"])
            seen.add(f["kind"])
            if f.get("recovered_at") is not None:
                ax.axvspan(f["at"], f["recovered_at"], color=c, alpha=0.08)
        for w in rep["recording"]["windows"]:
            if a is None or a <= w["from"] <= b:
                ax.axvspan(w["from"], w["to"], ymin=0.95, ymax=1.0, color="k")
        ax.set_ylim(0, top * 1.05)
        if a is not None:
            ax.set_xlim(a, b)
        ax.set_xlabel("run time (s)")
        ax.set_ylabel("formation error (m)")
        ax.legend(loc="upper right", fontsize=7, ncol=6)
    axes[0, 0].set_title("Faults (lines; shaded until the formation held again) against the "
                         "formation error; black at the top: truth the recording lost")
    if len(spans) > 1:
        axes[1, 0].set_title("The first 120 s of faults")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(rep: dict, out: Path) -> None:
    out = Path(out)
    (out / "chaos.json").write_text(json.dumps(rep, indent=1, allow_nan=False))
    (out / "chaos.md").write_text(markdown(rep))
    figure(rep, out / "chaos.png")


def main(argv: list[str] | None = None) -> int:
    """python -m tools.chaos_report OUT DOCS.json FIGURE.png [COMMAND]: a `swarm chaos` run's
    report made again from OUT/chaos-log.json and its recording, for the docs (COMMAND: the
    command line it was run with, if the log does not name it)."""
    import sys

    args = argv if argv is not None else sys.argv[1:]
    out, docs_json, fig = args[:3]
    log = json.loads((Path(out) / "chaos-log.json").read_text())
    if len(args) > 3:
        log["command"] = log.get("command") or args[3]
    rep = build(log, str(Path(out) / "run.mcap"))
    write(rep, Path(out))
    Path(docs_json).write_text(json.dumps(slim(rep), indent=1) + "\n")
    figure(rep, Path(fig))
    print("\n".join(docs_block(rep)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
