"""`swarm chaos`: a realtime swarm (`swarm up`'s launcher) living through a fault schedule.

The launcher runs the swarm as `swarm up --restart-supervisor --record OUT/run.mcap` does,
its robots laid out so that every kind of fault has a target: most robots alone in their
process, the last two in one host process (host-kill), one in a network namespace of its own
(link-cut, where the machine allows it). A thread applies the schedule (tools/chaos_plan.py)
at its times from the first tick on; killed robots come back as new processes RESPAWN_S
later, told where they stand (`swarm robot --at`). The launcher's own session logs what the
swarm says (events, robots that lost their leader) and samples the formation every 0.1 s;
at the end tools/chaos_report.py turns the log and the recording into OUT/chaos.json,
OUT/chaos.md and OUT/chaos.png.
"""

from __future__ import annotations

import json
import math
import os
import random
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from swarm import formation as fm
from swarm import messages as m
from swarm import scenario as sc
from swarm.cli.launch import (
    PY,
    Launcher,
    _die_with_parent,
    _port_free,
    _readline,
    error_now,
    event_of,
)
from swarm.errors import InputError
from tools import chaos_plan as plan
from tools import chaos_report

SAMPLE_EVERY = 0.1  # s between two samples of the formation


class ChaosLauncher(Launcher):
    prog = "swarm chaos"

    def __init__(self, args, scenario: sc.Scenario, faults: list[plan.Fault], link):
        super().__init__(args, scenario)
        self.faults, self.link = faults, link
        self.rng = random.Random(args.seed if args.seed is not None else 1)
        self.lock = threading.Lock()
        self.wall0: float | None = None  # monotonic of sim time 0 (from the first truth)
        self.log: list[dict] = []  # the faults as applied
        self.heard: list[dict] = []  # events and lost leaders, with run time
        self.timeline: list[tuple[float, float, float, bool, int]] = []  # (run s, sim t,
        # formation error, formed, robots in S)
        self.argv: dict[str, tuple[list[str], str | None, list[str]]] = {}
        self.spawned: list[subprocess.Popen] = []
        self.frozen: list[str] = []
        self.down: dict[str, float] = {}  # process name -> run time it is started again
        self.singles: list[str] = []
        self.host: str | None = None
        self.netns_robot: str | None = None
        self.last_sample = 0.0
        self.modes: dict[int | None, str] = {}  # each robot's last mode heard
        self.chaos_thread: threading.Thread | None = None

    # --- processes -----------------------------------------------------------------------
    def spawn(self, name, argv, stdout=subprocess.DEVNULL, user=None, prefix=()):
        p = subprocess.Popen([*prefix, PY, "-m", *argv], stdout=stdout, stdin=subprocess.DEVNULL,
                             start_new_session=True, preexec_fn=_die_with_parent)
        self.procs[name] = p
        self.spawned.append(p)
        self.argv.setdefault(name, (list(argv), user, list(prefix)))
        return p

    def spawn_robots(self, ids, k, common):
        """Robots alone, but the last two in one host and one in the namespace (if any)."""
        ids = list(ids)
        names = []
        host = ids[-2:] if "host-kill" in self.kinds() and len(ids) >= 4 else []
        rest = [i for i in ids if i not in host]
        ns = rest[-1] if self.link is not None and len(rest) >= 3 else None
        for rid in rest:
            name = f"robot {rid}"
            if rid == ns:
                ns_common = list(common)
                ns_common[ns_common.index("--connect") + 1] = self.link_endpoint
                self.spawn(name, ["swarm.cli", "robot", "--id", str(rid), *ns_common],
                           prefix=self.link.prefix())
                self.netns_robot = name
            else:
                self.spawn(name, ["swarm.cli", "robot", "--id", str(rid), *common])
                self.singles.append(name)
            names.append(name)
        if host:
            name = f"robots {host[0]},{host[1]}"
            self.spawn(name, ["swarm.cli", "robot", "--ids", f"{host[0]},{host[1]}", *common])
            self.host = name
            names.append(name)
        return names

    def kinds(self) -> set[str]:
        return {f.kind for f in self.faults}

    def respawn(self, name: str) -> None:
        """A new process for the robots of `name`, each starting from where its body stands."""
        argv, user, prefix = self.argv[name]
        tr = self.truth
        ids = [int(x) for x in name.split(" ", 1)[1].split(",")]
        at = []
        for rid in ids:
            if tr is not None and rid in tr.robots:
                x, y, phi = tr.robots[rid][:3]
                at += ["--at", f"{rid}={x!r},{y!r},{phi!r}"]
        self.ended.discard(name)
        self.spawn(name, [*argv, *at], user=user, prefix=prefix)

    # --- what the swarm says ---------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic() - self.wall0 if self.wall0 is not None else math.nan

    def open_monitor(self):
        first = self.monitor is None
        bus = super().open_monitor()
        if first:
            bus.subscribe(self.topics.state("*"), self.on_state)
        return bus

    def on_event(self, key, payload, attachment):
        super().on_event(key, payload, attachment)
        e = event_of(payload)  # junk on the event key is the recorder's to keep, not ours
        if e is None or self.wall0 is None:
            return
        with self.lock:
            self.heard.append({"at": self.now(), "kind": e.kind, "robot": e.robot,
                               "why": e.info.get("why"), "how": e.info.get("how")})

    def on_state(self, key, payload, attachment):
        if self.wall0 is None:
            return
        try:
            st = m.State.from_wire(payload)
        except m.DecodeError:
            return
        rid = self.topics.robot_id_of(key)
        was, self.modes[rid] = self.modes.get(rid), st.mode
        if st.mode == "lost" and was != "lost":  # a follower that lost its leader's broadcasts
            with self.lock:
                self.heard.append({"at": self.now(), "kind": "leader_lost",
                                   "robot": self.topics.robot_id_of(key)})

    def sample(self) -> None:
        """The formation now, against the S the robots follow (one sample a SAMPLE_EVERY)."""
        tr = self.latest_truth()
        if tr is None:
            return
        if self.wall0 is None:
            self.wall0 = time.monotonic() - tr.t
            self.chaos_thread = threading.Thread(target=self.chaos, name="chaos", daemon=True)
            self.chaos_thread.start()
        now = self.now()
        if now - self.last_sample < SAMPLE_EVERY:
            return
        self.last_sample = now
        with self.s_lock:
            form = self.formation
        if form is None:
            return
        formed, members = True, 0
        for team in form.teams:
            try:
                f = fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()})
            except fm.FormationError:
                continue
            members += len(f.rows)
            formed &= fm.team_good(f, tr.robots) and fm.shape_good(f, tr.robots)
        fresh = self.truth_age() < 0.5  # no truth (the router down) is not formed
        with self.lock:
            self.timeline.append((now, tr.t, error_now(form, tr.robots), formed and fresh,
                                  members))

    def truth_age(self) -> float:
        seen = self.first_seen
        if seen is None or self.truth is None:
            return math.inf
        # the truth ticks in real time: its age is how far the run time is past its sim time
        return self.now() - self.truth.t

    def tend(self) -> None:
        self.sample()

    def supervisor_died(self, sup) -> None:
        with self.lock:
            self.heard.append({"at": self.now(), "kind": "supervisor_exit", "robot": None})
        super().supervisor_died(sup)

    # --- the faults ------------------------------------------------------------------------
    def chaos(self) -> None:
        pending = list(self.faults)
        while not self.stopping.wait(0.02):
            now = self.now()
            for name, when in list(self.down.items()):
                if now >= when:
                    del self.down[name]
                    self.respawn(name)
            while pending and now >= pending[0].at:
                f = pending.pop(0)
                try:
                    entry = self.apply(f)
                except Exception as e:  # noqa: BLE001 - a fault that fails is reported, not fatal
                    entry = {"skipped": f"{type(e).__name__}: {e}"}
                with self.lock:
                    self.log.append({"at": round(now, 3), "planned": f.at, "kind": f.kind, **entry})

    def pick(self, names: list[str]) -> str | None:
        up = [n for n in names if n not in self.down and n not in self.frozen
              and self.procs[n].poll() is None]
        return self.rng.choice(up) if up else None

    def ids_of(self, name: str) -> list[int]:
        return [int(x) for x in name.split(" ", 1)[1].split(",")]

    def apply(self, f: plan.Fault) -> dict:
        k = f.kind
        if k in ("kill", "host-kill"):
            name = self.pick(self.singles if k == "kill" else [self.host] if self.host else [])
            if name is None:
                return {"skipped": "no live target"}
            os.kill(self.procs[name].pid, signal.SIGKILL)
            self.down[name] = self.now() + plan.RESPAWN_S
            return {"target": name, "robots": self.ids_of(name)}
        if k == "freeze":
            name = self.pick(self.singles)
            if name is None:
                return {"skipped": "no live target"}
            os.kill(self.procs[name].pid, signal.SIGSTOP)
            self.frozen.append(name)
            return {"target": name, "robots": self.ids_of(name)}
        if k == "resume":
            if not self.frozen:
                return {"skipped": "no frozen robot"}
            name = self.frozen.pop()
            os.kill(self.procs[name].pid, signal.SIGCONT)
            return {"target": name, "robots": self.ids_of(name)}
        if k == "supervisor":
            sup = self.procs["supervisor"]
            os.kill(sup.pid, signal.SIGKILL)
            return {"target": "supervisor"}
        if k == "router":
            return self.restart_router()
        if k == "radio-burst":
            a, b = f.window()
            return {"target": "radio", "until": b}  # the robots hold it from their start
        if k == "link-cut":
            self.link.set(False)
            time.sleep(plan.LINK_S)
            self.link.set(True)
            return {"target": self.netns_robot, "robots": self.ids_of(self.netns_robot),
                    "until": f.at + plan.LINK_S}
        if k == "junk":
            from swarm.bus import Bus

            with Bus(self.endpoint) as bus:
                n = chaos_faults().junk(bus, self.topics, list(self.sc.robots), plan.JUNK_S,
                                        self.rng.randrange(1 << 30))
            return {"target": "bus", "sent": n, "until": f.at + plan.JUNK_S}
        if k == "foreign-s":
            from swarm.bus import Bus

            with self.s_lock:
                held = self.formation
            if held is None:
                return {"skipped": "no S held"}
            with Bus(self.endpoint) as bus:
                bus.put(self.topics.formation, chaos_faults().foreign_s(held).to_wire(),
                        block=True)
            return {"target": "formation"}
        return {"skipped": f"unknown kind {k}"}

    def restart_router(self) -> dict:
        self.restarting.add("router")
        try:
            router = self.procs["router"]
            router.kill()
            router.wait(10)
            killed = self.now()
            time.sleep(plan.ROUTER_DOWN_S)
            deadline = time.monotonic() + 10
            while not _port_free(self.args.listen) and time.monotonic() < deadline:
                time.sleep(0.05)
            p = self.spawn("router", self.router_argv, subprocess.PIPE)
            line = _readline(p, 15.0)
            return {"target": "router", "killed_at": round(killed, 3),
                    "back_at": round(self.now(), 3), "listening": "listening" in line}
        finally:
            self.restarting.discard("router")

    def shutdown(self) -> None:
        for name in self.frozen:  # a stopped process takes no SIGTERM
            p = self.procs.get(name)
            if p is not None and p.poll() is None:
                os.kill(p.pid, signal.SIGCONT)
        self.frozen.clear()
        self.stopping.set()
        if self.chaos_thread is not None:
            self.chaos_thread.join(timeout=plan.LINK_S + 15)
        super().shutdown()
        for p in self.spawned:  # every process ever started, respawned ones too
            if p.poll() is None:
                p.kill()
                p.wait(5)

    def leftovers(self) -> list[int]:
        left = [p.pid for p in self.spawned if p.poll() is None]
        return left + (self.link.leftovers() if self.link is not None else [])


def chaos_faults():
    from tools import chaos_faults as cf

    return cf


def main(args) -> int:
    if args.clock == "lockstep":
        raise InputError("--clock: swarm chaos runs in realtime (faults land at wall-clock times)")
    args.clock = "realtime"
    if not args.duration or not args.duration > 0:
        raise InputError("--duration: give the run's length in seconds (> 0)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} is not a folder")
    kinds = plan.parse_kinds(args.faults)
    if args.schedule:
        faults = plan.read(args.schedule, args.duration)
    else:
        faults = plan.draw(args.seed if args.seed is not None else 1, plan.parse_every(args.every),
                           args.duration, kinds)
    s = sc.from_args(args)
    skipped: dict[str, str] = {}
    if "host-kill" in {f.kind for f in faults} and len(s.robots) < 4:
        skipped["host-kill"] = "needs at least 4 robots (a two-robot host beside the lead)"
    link = None
    if "link-cut" in {f.kind for f in faults}:
        if len(s.robots) - (2 if "host-kill" not in skipped else 0) < 3:
            skipped["link-cut"] = "needs at least 3 robots outside the host"
        else:
            link, why = chaos_faults().Link.make()
            if link is None:
                skipped["link-cut"] = why
    for kind, why in skipped.items():
        print(f"swarm chaos: {kind}: skipped ({why})", file=sys.stderr, flush=True)
    faults = [f for f in faults if f.kind not in skipped]
    out.mkdir(parents=True, exist_ok=True)
    args.record = str(out / "run.mcap")
    for old in out.glob("run*.mcap"):  # an earlier run's segments would be read as this one's
        old.unlink()
    args.restart_supervisor = True
    args.radio_outages = plan.radio_outages(faults)
    args.connect = None
    if not _port_free(args.listen):
        raise InputError(f"--listen: {args.listen} is in use (another swarm running?)")
    launcher = ChaosLauncher(args, s, faults, link)
    if link is not None:
        port = args.listen.rpartition(":")[2]
        launcher.extra_listen = [f"tcp/{link.gw}:{port}"]
        launcher.link_endpoint = f"tcp/{link.gw}:{port}"
    t0 = time.monotonic()
    try:
        code = launcher.run(launcher.start, launcher.watch)
    finally:
        left = launcher.leftovers()
        if link is not None:
            link.remove()
    with launcher.lock:
        log = {"command": "swarm " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
               "scenario": s.name, "robots": list(s.robots), "duration": args.duration,
               "seed": args.seed, "every": args.every if not args.schedule else None,
               "schedule": args.schedule, "skipped": skipped, "faults": launcher.log,
               "heard": launcher.heard, "timeline": launcher.timeline,
               "restarts": launcher.restarts, "leftovers": left,
               "wall_s": round(time.monotonic() - t0, 1), "stop_reason": launcher.stop_reason,
               "world_stats": launcher.stats}
    (out / "chaos-log.json").write_text(json.dumps(log))
    rep = chaos_report.build(log, args.record)
    chaos_report.write(rep, out)
    print(chaos_report.summary(rep), file=sys.stderr)
    print(f"swarm chaos: report in {out}/chaos.md, chaos.json, chaos.png", file=sys.stderr)
    return code if code else (0 if rep["ok"] else 1)

