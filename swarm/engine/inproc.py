"""A whole lockstep run in one process: the world, every robot's cycle and the supervisor's
logic stepped in turn, with no transport.

The same code as the distributed run computes each part: world.sim.WorldSim (the world
process's state and tick), agents.cycle.RobotCycle (a robot process's cycle) and the
supervisor's own roles (swarm/supervisor/: S and its versions, kills, re-plans, slot
assignment and stall swaps), which publish through a `LocalBus` straight into this
loop instead of Zenoh. What lockstep orders by messages, the loop orders by calls, tick k:

1. the scenario's events due (the world applies stop and resume itself, the supervisor the
   others, as world.World.apply_events asks it), then the stall check at the ticks the world
   asks for it, both on the truth of tick k-1, which is what the supervisor holds then;
2. the world senses; its truth of tick k goes to the supervisor (and the recording);
3. each live robot's cycle on its sensors, the S version the world names and its leader's
   newest usable broadcast up to tick k-1 (agents.cycle.newest_usable);
4. the robots' pose broadcasts go to their followers and to the supervisor's `reported`
   poses (swarm/supervisor/knowledge.py), which the events and stall check of tick k+1 plan
   from, as a distributed supervisor hears them before the world's questions;
5. the world steps on the commands (zero for dead and stopped robots).

So its truth is byte for byte a `--clock lockstep` run's with the same seed and scenario
(tests/test_inproc.py). The recording, written by the supervisor's recorder, holds the truth,
world info, S, events, control orders and robot states (and the viz channels the recorder
derives from them); not the per-tick sensors, commands and pose broadcasts, which are the
distributed run's traffic.
"""

from __future__ import annotations

import time

import numpy as np

from agents.cycle import RobotCycle, newest_usable, pose_window
from swarm import messages as m
from swarm.errors import InputError
from swarm.scenario import Scenario
from swarm.supervisor.supervisor import Supervisor
from swarm.topics import Topics
from world.sim import INFO_EVERY, WorldSim


class LocalBus:
    """The part of swarm.bus.Bus the supervisor's logic uses while a run steps: `put`."""

    def __init__(self, sink):
        self.sink = sink

    def put(self, key: str, payload: bytes, block: bool = False) -> None:
        self.sink(key, payload)


def unsupported(scenario: Scenario) -> str | None:
    """Why the inproc engine cannot play this scenario (None if it can)."""
    if scenario.clock != "lockstep":
        return ("--clock: the inproc engine steps lockstep runs only; realtime needs "
                "--engine distributed")
    return None


class InProc:
    def __init__(self, scenario: Scenario, on_failure: str | None = None, recorder=None,
                 prefix: str = "swarm"):
        why = unsupported(scenario)
        if why:
            raise InputError(why)
        self.sc = sc = scenario
        self.t = t = Topics(prefix)
        self.rec = recorder
        self.sim = WorldSim(sc)
        self.ids = self.sim.ids
        # the states (and the fixed points in them) are only built to be recorded
        self.robots = {rid: RobotCycle(rid, sc, states=recorder is not None) for rid in self.ids}
        self.poses: dict[int, dict[int, m.Pose]] = {rid: {} for rid in self.ids}
        self.window = pose_window(sc)
        self.vision = sc.sensing == "vision"
        self.form: m.FormationMsg | None = None  # the S in force, as robots decode it
        self.dead: set[int] = set()
        self.halted: set[int] = set()
        self.events: list[m.Event] = []  # every event of the run, decoded
        self.lost: list[int] = []
        self.truth: m.Truth | None = None  # the newest
        self.next_event = 0
        self.every = 0  # ticks between two stall checks (assign = auto), as the world's
        if sc.assign == "auto":
            from swarm.assign import STALL_EVERY  # only when it is used (start-up time)

            self.every = max(1, round(STALL_EVERY / sc.dt))
        self.state_key = {rid: t.state(rid) for rid in self.ids}
        self.control_of = {t.control(rid): rid for rid in self.ids}
        self.sup = Supervisor(sc, LocalBus(self._on_put), t, on_failure or sc.on_failure)
        self.started = False
        self.wall0 = 0.0  # monotonic time of the first tick

    # --- what the supervisor's logic publishes --------------------------------------------
    def _on_put(self, key: str, payload: bytes) -> None:
        if self.rec is not None:
            self.rec.write(key, payload)
        if key == self.t.formation:
            self.form = m.FormationMsg.from_wire(payload)
        elif key == self.t.event:
            ev = m.Event.from_wire(payload)
            self.events.append(ev)
            if ev.kind == "robot_lost" and ev.robot is not None and not self.sup.presence.run_over:
                self.lost.append(ev.robot)
        elif key in self.control_of:
            rid, order = self.control_of[key], m.Control.from_wire(payload).order
            if order in ("exit", "remove"):  # the process ends (and the body goes)
                self.dead.add(rid)
                if order == "remove":
                    self.sim.remove(rid)
            elif order == "stop":
                self.halted.add(rid)
            elif order == "resume":
                self.halted.discard(rid)

    def world_event(self, kind: str, robot: int | None = None, **info) -> None:
        """An event of the world's (world.World.event): at the world's time."""
        self._on_put(self.t.event, m.Event(self.sim.t, kind, robot, info).to_wire())

    def world_info(self) -> None:
        if self.rec is not None:
            self.rec.write(self.t.world_info, self.sim.info().to_wire())

    def ask(self, request: dict) -> None:
        """A lockstep request to the supervisor, as the world sends it (its reply's S is the
        one the supervisor published, which `_on_put` has taken already)."""
        self.sup.control.on_control(m.pack(request))

    # --- the run ----------------------------------------------------------------------------
    def start(self) -> None:
        """What comes before the first tick: the supervisor's first S (after its start
        assignment), every robot and the world coming up, the world's info."""
        sup = self.sup
        sup.planning.assign_start()
        sup.authority.publish("start")
        for rid in self.ids:
            sup.presence.robot_seen(rid, True, "liveliness")
        sup.presence.on_world_liveliness(self.t.alive("world", 0), True)
        self.world_info()
        self.started = True
        self.wall0 = time.monotonic()

    def apply_events(self) -> None:
        """world.World.apply_events: the scenario's events due at this tick."""
        evs, sim = self.sc.events, self.sim
        while self.next_event < len(evs) and evs[self.next_event].t <= sim.t + 1e-9:
            i, ev = self.next_event, evs[self.next_event]
            self.next_event += 1
            if ev.action in ("stop", "resume"):
                rid = getattr(ev, ev.action)
                (self.halted.add if ev.action == "stop" else self.halted.discard)(rid)
                self.world_event(ev.action, rid, source="scenario")
                continue
            self.ask({"op": "event", "index": i})
            if ev.action in ("kill", "remove"):
                rid = getattr(ev, ev.action)
                self.dead.add(rid)
                if ev.action == "remove":
                    self.sim.remove(rid)

    def tick(self, encode: bool = True) -> bytes | None:
        """One lockstep tick; its truth payload (None without `encode` and a recording:
        nobody reads it)."""
        if not self.started:
            self.start()
        sim, sc = self.sim, self.sc
        k = sim.tick
        if sc.events:
            self.apply_events()
        if self.every and k and k % self.every == 0:
            self.ask({"op": "stall", "tick": k})
        form = self.form
        ir, blobs = sim.sense(self.vision)
        robots = sim.truth_robots()
        truth = m.Truth(k, sim.t, robots, sim.obstacle_centres())
        wire = truth.to_wire() if encode or self.rec is not None else None
        if self.rec is not None:
            self.rec.write(self.t.truth, wire)
        # the supervisor's view of the truth (as swarm/supervisor/intake.py takes it), for
        # re-plans and stalls
        self.sup.truth.take(truth)
        self.truth = truth
        fver = form.version if form is not None else None
        n = len(self.ids)
        speed, omega = np.zeros(n), np.zeros(n)
        out = []
        dead, halted = self.dead, self.halted
        ir, odom = ir.tolist(), sim.odom.tolist()  # the Python floats a robot decodes
        for rid, j in sim.index.items():
            if rid in dead:
                continue
            stopped = rid in halted
            s = m.Sensors(k, sim.t, sim.dt, tuple(ir[j]), tuple(odom[j]), blobs.get(rid, ()),
                          fver, stopped)
            rc = self.robots[rid]
            team, row = rc.begin(s, form)
            p = (newest_usable(sc, row[0], rid, self.poses[row[0]], k - 1)
                 if rc.needs_leader(row, s) else None)
            pose, state, cmd = rc.finish(s, team, row, p)
            if pose is not None:
                out.append((rid, pose))
            if state is not None and self.rec is not None:
                self.rec.write(self.state_key[rid], state.to_wire())
            if not stopped:
                speed[j], omega[j] = cmd.speed, cmd.omega
        window = self.window
        for rid, pose in out:
            q = self.poses[rid]  # broadcasts of tick k are heard from tick k+1 on
            q[pose.tick] = pose
            q.pop(pose.tick - window, None)
        self.sup.known.hear_all(out)  # the supervisor's `reported` poses (a tracker: no-op)
        for rid in sim.step(speed, omega):
            self.world_event("collision", rid)
        if sim.tick % INFO_EVERY == 0:
            self.world_info()
        return wire

    def done(self) -> bool:
        d = self.sc.duration
        return d is not None and self.sim.t >= d - 1e-9

    def run(self, on_tick=None, stopping=None) -> dict:
        """Tick to the end of the duration (or until `stopping()`), then finish."""
        if not self.started:
            self.start()
        while not self.done() and not (stopping is not None and stopping()):
            self.tick(encode=False)
            if on_tick is not None:
                on_tick(self)
        return self.finish()

    def finish(self) -> dict:
        """The world's closing report, then what the end of a distributed run records: the
        world's token going, then every robot's (after the report: no re-plans)."""
        wall = time.monotonic() - self.wall0 if self.started else 0.0
        ticks = self.sim.tick
        stats = {"ticks": ticks, "wall_s": round(wall, 3), "sim_s": round(self.sim.t, 3),
                 "tick_rate": round(ticks / wall, 1) if wall > 0 else 0.0,
                 "late_ticks": 0, "overruns": 0, "bad_samples": 0, "engine": "inproc"}
        # unsealed (run_seal): nothing else publishes into this process, and the recording
        # stays the same from run to run
        self.world_event(m.RUN_END, None, **stats)
        presence = self.sup.presence
        presence.run_ended()
        presence.on_world_liveliness(self.t.alive("world", 0), False)
        for rid in self.ids:
            if rid in presence.alive:
                presence.robot_seen(rid, False, "liveliness")
        return stats
