"""The supervisor process: owns S, watches robots, re-plans, records everything.

It validates and publishes S (versioned), answers queries for the S in force and control
queries from the CLI (`formation set`, `kill`, `stop`, `status`), notices robots dying
(liveliness token gone), freezing (lease run out) and coming back (also by a periodic
re-check, since a liveliness subscriber can miss a return after a partition heals),
re-plans on failure as `--on-failure` says, and records every sample on `swarm/**` to MCAP.

Each role is its own class, and this one composes them and runs the process:

  truth.py      TruthView   the world's truth as we hold it: the clock (ticks, sim time), status
  knowledge.py  Reported,   the poses planning reads (pose_source): the robots' broadcasts,
                Tracker     or an overhead tracker's reading of the truth
  authority.py  Authority   S: teams, design, targets, versions, epoch, token
  guard.py      Guard       foreign S: checked, recorded, overridden
  presence.py   Presence    robots and the world alive, killed, the run's end
  planning.py   Planning    re-plans, slot assignment, stall swaps (from knowledge.py's poses)
  control.py    Control     the control queries and the scenario's events
  intake.py     Intake      every sample heard: queued, taken, recorded
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from swarm import messages as m
from swarm import scenario as sc
from swarm import stop_signals
from swarm.decoding import Decoder
from swarm.scenario import Scenario
from swarm.supervisor import takeover
from swarm.supervisor.authority import Authority
from swarm.supervisor.control import Control
from swarm.supervisor.guard import Guard
from swarm.supervisor.intake import Intake
from swarm.supervisor.knowledge import source
from swarm.supervisor.planning import Planning
from swarm.supervisor.presence import Presence
from swarm.supervisor.truth import TruthView
from swarm.topics import Topics

if TYPE_CHECKING:  # the bus and the recorder are imported where used: the one-process
    # engine (swarm/engine/inproc.py) runs this class with neither
    from swarm.bus import Bus
    from swarm.supervisor.recorder import Recorder

log = logging.getLogger("swarm.supervisor")
RECHECK = 1.0  # s between two presence re-checks


class Supervisor:
    def __init__(self, scenario: Scenario, bus: Bus, topics: Topics, on_failure: str,
                 recorder: Recorder | None = None, state: Path | None = None):
        self.sc, self.bus, self.t = scenario, bus, topics
        self.rec = recorder
        # one lock for every role: a re-plan, say, holds it from the loss it follows to
        # the S it publishes
        lock = threading.RLock()
        self.stopping = threading.Event()
        self.decoder = Decoder("supervisor")
        self.truth = TruthView(scenario)
        event = self.event
        self.authority = Authority(scenario, bus, topics, lock, event)
        self.authority.state_path = state
        self.held = takeover.load(state, len(scenario.teams)) if state is not None else None
        self.bad_seen = 0  # bad samples dropped so far, reported once a RECHECK
        self.guard = Guard(topics.formation, scenario.robots, self.authority, self.decoder, event)
        self.presence = Presence(bus, topics, lock, event, self.authority,
                                 # planning reads presence: bound once both exist
                                 replan=lambda why: self.planning.replan(why),
                                 clock=lambda: self.truth.t)
        # what planning knows of the poses: never the truth (swarm/supervisor/knowledge.py)
        self.known = source(scenario, self.truth, lambda: self.presence.alive.copy(),
                            self.decoder)
        self.planning = Planning(scenario, on_failure, lock, event, self.authority,
                                 self.presence, self.known)
        self.control = Control(scenario, bus, topics, lock, event, self.authority,
                               self.presence, self.planning, self.truth)
        self.intake = Intake(topics, self.decoder, self.truth, recorder, self.stopping,
                             seal=self.presence.seal,
                             on_formation=self.guard.on_formation_sample,
                             on_run_end=self.presence.run_ended,
                             on_truth=self.realtime_truth if scenario.clock == "realtime" else None)

    def event(self, kind: str, robot: int | None = None, **info) -> None:
        """An event of ours, at the simulated time of the newest truth."""
        try:
            self.bus.put(self.t.event, m.Event(self.truth.t, kind, robot, info).to_wire(),
                         block=True)
        except RuntimeError as e:
            from swarm.bus import BusError  # a bus in use: imported already

            # a timer's event (the world's grace after its token went) due after we closed:
            # nobody is left to tell; a closed bus at any other time is a real fault
            if not (isinstance(e, BusError) and self.stopping.is_set()):
                raise

    def realtime_truth(self) -> None:
        """Realtime, on each truth the writer handles: what goes by simulated time."""
        self.control.run_due_events()
        self.planning.realtime_stall_check()

    def run(self) -> int:
        t, bus = self.t, self.bus
        self.intake.start()
        # first: a liveliness query right after a liveliness subscriber is declared on the
        # same keys answers empty (zenoh 1.10, measured)
        self.authority.version = self.authority.version_in_force()
        if self.held is not None:
            self.authority.take_over(self.held)
            # who is alive now, before the liveliness subscriber reports them one by one: a
            # re-plan on the first of them would drop the others from S
            try:
                now = bus.alive_now(t.alive_role("robot"), timeout=1.0)
            except Exception:  # noqa: BLE001 - BusError: found by the subscriber instead
                now = set()
            self.presence.alive = {r for r in map(t.robot_id_of, now) if r is not None}
            self.presence.ever_alive = set(self.sc.robots)  # a token coming is a return
        # without a recording it needs only the truth (poses, sim time), the events and the
        # world's info (the seal its closing report opens: without it the run's end was
        # refused as another session's, swarm/run_seal.py): hearing every sample of every
        # robot only to drop it cost a realtime run at N = 24 a sixth of a core here, and the
        # router as much again to send them. Recording, every sample goes to the writer
        # through a zenoh FIFO, no callback per sample (swarm/supervisor/intake.py), and the
        # robots' broadcasts a `reported` pose source needs are handed to it by the writer
        # (no subscriber of its own, N callbacks a tick); else it subscribes to them
        from_writer = self.rec is not None and self.known.name == "reported"
        self.known.attach(bus, t, subscribe=not from_writer)
        if from_writer:
            self.intake.on_pose = self.known.on_sample
        self.intake.listen(bus)
        threading.Thread(target=self.guard.loop, args=(self.stopping,), name="guard",
                         daemon=True).start()
        bus.queryable(t.query_formation, self.authority.on_query_formation)
        bus.queryable(t.query_control, self.control.on_control)
        bus.watch_liveliness(t.alive_role("robot"), self.presence.on_liveliness)
        bus.watch_liveliness(t.alive_role("world"), self.presence.on_world_liveliness)
        # the token first: robots and the world take our S once they know our epoch
        self.authority.declare()
        if self.held is None:
            self.planning.assign_start()
            self.authority.publish("start")
        else:
            log.warning("supervisor: taking the swarm over at S version %d, epoch %d",
                        self.authority.version, self.authority.epoch)
            self.authority.publish("taken over")
            # robots that died while no supervisor ran never come up again: planned out now
            self.planning.replan("taken over: robots gone while no supervisor ran")
        # swarm.supervisor.replan imports scipy (half a second): not on the way to the first tick, but
        # in realtime ready before a robot fails (a re-plan must follow a loss within 100 ms).
        # Lockstep imports it at the first re-plan: the world waits for that answer, so a late
        # import changes no tick, and a run without a loss (the README's) saves the half second
        # of CPU that the robots and the world would otherwise lose to it in the first ticks
        # (a scenario that kills a robot has it ready all the same)
        if self.sc.clock == "realtime" or any(ev.action in ("kill", "remove")
                                              for ev in self.sc.events):
            threading.Thread(target=_import_replan, name="import-replan", daemon=True).start()
        while not self.stopping.wait(RECHECK):
            self.presence.recheck()
            self.report_bad()
        return 0

    def report_bad(self) -> None:
        """Bad samples dropped since the last check, as one event (at most one a RECHECK):
        junk on the bus is seen by the swarm, not only counted in the last log line."""
        total = self.decoder.total_bad
        if total > self.bad_seen:
            keys = sorted(self.decoder.bad, key=self.decoder.bad.get, reverse=True)[:3]
            self.event("bad_samples", None, n=total - self.bad_seen, total=total,
                       keys=",".join(keys))
            self.bad_seen = total

    def finish(self) -> None:
        """After the bus is closed (no more samples): the writer's backlog, all of it."""
        self.stopping.set()
        self.intake.finish()


def _import_replan() -> None:
    time.sleep(1.0)
    import swarm.supervisor.replan  # noqa: F401


def main(args) -> int:
    from swarm.bus import Bus, BusError, session_extra
    from swarm.supervisor.recorder import Recorder

    scenario = sc.from_args(args)
    on_failure = args.on_failure or scenario.on_failure
    rec = sup = None
    try:
        if args.record:
            rec = Recorder(args.record, {"scenario": scenario.name, "seed": scenario.seed,
                                         "clock": scenario.clock, "sensing": scenario.sensing,
                                         "robot": scenario.robot, "dt": scenario.dt,
                                         "pose_source": scenario.poses_from,
                                         "odometry_drift": list(scenario.drift)})
        with Bus(args.connect, extra=session_extra(scenario.clock)) as bus:
            state = Path(args.state) if getattr(args, "state", None) else None
            sup = Supervisor(scenario, bus, Topics(args.prefix), on_failure, rec, state)
            stop_signals.on_stop(sup.stopping.set)
            code = sup.run()
        sup.finish()  # the bus is closed: record what is still queued
        if sup.decoder.bad or sup.guard.seen:
            log.warning("supervisor: dropped %d bad samples (%s); overrode %d foreign S",
                        sup.decoder.total_bad, ", ".join(
                            f"{k}: {n}" for k, n in sorted(sup.decoder.bad.items())),
                        sup.guard.seen)
        return code
    except BusError as e:
        print(f"swarm supervisor: {e}", file=sys.stderr)
        return 1
    finally:
        if rec is not None:
            rec.close()
