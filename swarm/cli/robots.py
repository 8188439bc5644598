"""`swarm robots --ids 1-3,7`: some of a run's robot processes, on this host.

Supervised as `swarm up` supervises its children (swarm/cli/launch.py): a progress line, a line
for each robot that dies and how, Ctrl-C or SIGTERM ends them all. The run is over when the
world says so (its closing report): then the robots are stopped and the command exits 0, or
1 if a robot died on the way. A world that vanishes without that report (a crash, a cut
link) is said, and the robots are left running: a world may come back.
"""

from __future__ import annotations

import sys
import threading
import time

from swarm import scenario as sc
from swarm.bus import Bus
from swarm.cli.launch import Children, child_args, event_of, how_ended
from swarm.errors import InputError
from swarm.ids import hosts, parse_ids, per_process
from swarm.ids import ranges as _ranges
from swarm.run_seal import RunSeal
from swarm.topics import Topics


class Robots(Children):
    prog = "swarm robots"

    def __init__(self, args, ids: list[int], k: int = 1):
        super().__init__(args)
        self.ids, self.k = ids, k
        self.names: list[str] = []  # one process each: a robot, or a host of k (agents/host.py)
        self.topics = Topics(args.prefix)
        self.over = threading.Event()
        self.seal = RunSeal()  # the world whose closing report ends our robots
        self.world_seen = False
        self.world_here = False
        self.t0 = time.monotonic()

    def start(self) -> None:
        if self.args.secure_dir:
            self.use_secure_dir(self.args.secure_dir)
            self.login(f"robot-{self.ids[0]}")  # a missing file: one line, before any start
        self.names = self.spawn_robots(self.ids, self.k, child_args(self.args, self.args.connect))

    def on_event(self, key, payload, attachment):
        e = event_of(payload)
        if e is not None and self.seal.ends(e):  # another session's report ends nothing
            self.over.set()
            self.stopping.set()

    def on_world(self, key, alive):
        self.world_here = alive
        if alive and not self.world_seen:
            self.world_seen = True
        elif not alive and not self.over.is_set():
            self.say("the world left without its closing report (stopped, or the link is "
                     "cut); the robots keep running")

    def progress(self) -> str:
        # no truth here: it is the largest sample of a tick, and would cross the link
        running = [i for name, group in zip(self.names, hosts(self.ids, self.k), strict=True)
                   if self.procs[name].poll() is None for i in group]
        world = ("world: running" if self.world_here else
                 "world: gone" if self.world_seen else "waiting for the world")
        clock = f" | {time.monotonic() - self.t0:6.0f} s"
        return (f"robots {len(running)}/{len(self.ids)} running ({_ranges(running) or 'none'})"
                f" | {world}{clock}")

    def watch(self) -> int:
        died = []
        names = self.names
        # the first robot's login (under --secure) lets us listen: anyone logged in may
        with Bus(self.args.connect, **self.login(f"robot-{self.ids[0]}")) as bus:
            bus.subscribe(self.topics.world_info, lambda k, p, a: self.seal.take_info_payload(p))
            bus.subscribe(self.topics.event, self.on_event)
            bus.watch_liveliness(self.topics.alive("world", 0), self.on_world)
            while not self.stopping.wait(0.2):
                for name, p in self.newly_ended(names):
                    died.append(name)
                    self.say(f"{name} died ({how_ended(p)})")
                if len(died) == len(names):
                    self.stop_reason = "every robot died"
                    break
                if not self.args.quiet:
                    self.show(self.progress())
        if self.over.is_set():
            self.stop_reason = "done"
        if not self.args.quiet:
            self.show(self.progress(), force=True)
        if died:
            self.say(f"died during the run: {', '.join(died)}")
        return 1 if died else 0


def main(args) -> int:
    s = sc.from_args(args)
    ids = parse_ids(args.ids)
    unknown = [i for i in ids if i not in s.robots]
    if unknown:
        raise InputError(f"--ids: robot(s) {_ranges(unknown)} not in the scenario (robots "
                         f"{_ranges(list(s.robots))})")
    k = per_process(args.per_process, "--per-process")
    if k > 1 and args.secure_dir:
        raise InputError("--per-process: not with --secure-dir (each robot logs in as itself, "
                         "and a host's robots share one session)")
    r = Robots(args, ids, k)
    code = r.run(r.start, r.watch)
    if r.stop_reason == "done":
        print(f"swarm robots: the run is over; robots {_ranges(ids)} stopped",
              file=sys.stderr)
    return code

