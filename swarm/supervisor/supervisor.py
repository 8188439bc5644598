"""The supervisor process: owns S, watches robots, re-plans, records everything.

It validates and publishes S (versioned), answers queries for the S in force and control
queries from the CLI (`formation set`, `kill`, `stop`, `status`), notices robots dying
(liveliness token gone), freezing (lease run out) and coming back (also by a periodic
re-check, since a liveliness subscriber can miss a return after a partition heals),
re-plans on failure as `--on-failure` says, and records every sample on `swarm/**` to MCAP.
"""

from __future__ import annotations

import collections
import logging
import math
import secrets
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING

from swarm import formation as fm
from swarm import messages as m
from swarm import scenario as sc
from swarm.decoding import Decoder
from swarm.scenario import Scenario
from swarm.tick_course import TickCourse
from swarm.topics import Topics

if TYPE_CHECKING:  # the bus and the recorder are imported where used: the one-process
    # engine (swarm/engine/inproc.py) runs this class with neither
    from swarm.bus import Bus
    from swarm.supervisor.recorder import Recorder

log = logging.getLogger("swarm.supervisor")
RECHECK = 1.0  # s between two presence re-checks
WORLD_GRACE = 1.0  # s a lost world token waits for the world's closing report
FOREIGN_EVENTS = 20  # foreign_formation events a second at most (a flood is counted in them)


class Supervisor:
    def __init__(self, scenario: Scenario, bus: Bus, topics: Topics, on_failure: str,
                 recorder: Recorder | None = None):
        self.sc, self.bus, self.t = scenario, bus, topics
        self.on_failure = on_failure
        self.rec = recorder
        self.lock = threading.RLock()
        self.decoder = Decoder("supervisor")
        self.teams = [t.formation for t in scenario.teams]
        self.design = [t.formation for t in scenario.teams]  # the shapes asked for, for re-plans
        self.targets = [t.target for t in scenario.teams]
        self.version = 0
        self.alive: set[int] = set()
        self.world_alive = False
        self.world_lost_at: float | None = None  # a loss waiting for WORLD_GRACE
        self.ever_alive: set[int] = set()
        self.lost_at: dict[int, float] = {}
        self.killed: set[int] = set()  # killed by us, and no new token seen since
        self.poses: dict[int, tuple] = {}
        self.robot_ids = frozenset(scenario.robots)
        self.truth_course = TickCourse(scenario.clock == "lockstep")  # .last: the last taken
        self.sim_t = 0.0
        self.next_event = 0
        self.stopping = threading.Event()
        self.msg: m.FormationMsg | None = None
        # this supervisor's start id, on every S it issues and in its liveliness token:
        # robots and the world follow the live supervisor's epoch (swarm/formation_intake.py)
        self.epoch = new_epoch()
        self.token = None
        self.issued: collections.OrderedDict[int, bytes] = collections.OrderedDict()
        self.own: frozenset[bytes] = frozenset()
        self.foreign: collections.deque = collections.deque()  # S samples heard, to check
        self.foreign_ready = threading.Event()
        self.foreign_seen = 0  # valid S heard that we did not issue
        self.foreign_events: collections.deque = collections.deque()  # their times, 1 s back
        self.run_over = False
        # every sample, with the time it came, for the writer thread (see on_sample)
        self.inbox: collections.deque = collections.deque()
        self.inbox_ready = threading.Event()
        self.writer: threading.Thread | None = None
        self.stall_watch = None  # swarm.assign.StallWatch once a check runs (assign = auto)
        self.recent: dict[int, m.Truth] = {}  # the last truths by tick, for the stall check
        self.next_stall = 0.0  # realtime: sim time of the next stall check

    # --- S -----------------------------------------------------------------------------------
    def publish(self, why: str) -> m.FormationMsg:
        with self.lock:
            self.version += 1
            teams = tuple({"lead": f.lead, "target": self.targets[k], "rows": f.to_wire_rows(),
                           "name": f.name} for k, f in enumerate(self.teams) if f is not None)
            self.msg = m.FormationMsg(self.version, teams, self.epoch)
            wire = self.msg.to_wire()
            self.issued[self.version] = wire
            while len(self.issued) > 64:
                self.issued.popitem(last=False)
            self.own = frozenset(self.issued.values())  # one assignment: read without the lock
            self.bus.put(self.t.formation, wire, block=True)
            self.event("formation", None, version=self.version, why=why,
                       leads=",".join(str(f.lead) for f in self.teams if f is not None),
                       epoch=self.epoch)
            return self.msg

    # --- foreign S: anyone on a plain bus can publish on the formation key ---------------
    def on_formation_sample(self, payload: bytes) -> None:
        """zenoh's callback: our own S (the very bytes we issued) pass; any other goes to
        the guard thread, which must not hold up zenoh's."""
        if payload in self.own:
            return
        self.foreign.append(payload)
        self.foreign_ready.set()

    def _guard_loop(self) -> None:
        while not self.stopping.is_set():
            if not self.foreign_ready.wait(0.2):
                continue
            self.foreign_ready.clear()
            try:
                self.check_foreign()
            except Exception as e:  # noqa: BLE001 - one bad sample must not end the guard
                log.error("supervisor: checking a foreign S failed: %s: %s", type(e).__name__, e)

    def check_foreign(self) -> None:
        """Every S heard that we did not issue, drained at once: an invalid one is dropped
        and counted (no process takes it); a valid one is recorded as a foreign_formation
        event and overridden by our own S, republished above the highest version heard."""
        key = self.t.formation
        top = None
        while self.foreign:
            msg = self.decoder.decode(m.FormationMsg, key, self.foreign.popleft())
            if msg is None:
                continue
            try:
                fm.check_msg(msg, self.sc.robots)
            except fm.FormationError as e:
                self.decoder.drop(key, f"invalid S version {msg.version}: {e}")
                continue
            with self.lock:
                if msg.epoch == self.epoch and self.issued.get(msg.version) == msg.to_wire():
                    continue  # ours after all (re-encoded the same)
            self.foreign_seen += 1
            self._foreign_event(msg)
            if top is None or msg.version > top.version:
                top = msg
        if top is not None:
            self.override(top)

    def _foreign_event(self, msg: m.FormationMsg) -> None:
        now = time.monotonic()
        while self.foreign_events and now - self.foreign_events[0] > 1.0:
            self.foreign_events.popleft()
        if len(self.foreign_events) >= FOREIGN_EVENTS:
            return  # a flood: counted in `seen` of the next one recorded
        self.foreign_events.append(now)
        teams = "; ".join(f"lead {t['lead']}: " + ",".join(
            f"{i}->{r[0]}" for i, r in sorted(t["rows"].items())) for t in msg.teams)
        self.event("foreign_formation", None, version=msg.version,
                   epoch=-1 if msg.epoch is None else msg.epoch,
                   ours=msg.epoch == self.epoch, teams=teams[:200],
                   own_version=self.version, seen=self.foreign_seen)

    def override(self, foreign: m.FormationMsg) -> None:
        """Our S again, above the foreign one, so that whoever took it (it carried our epoch)
        or reads the highest version (a recording) comes back to ours. At the top of the
        range we start a new epoch instead: robots then follow our new token."""
        with self.lock:
            if self.msg is None:
                return
            if foreign.version >= fm.MAX_VERSION:
                if foreign.epoch == self.epoch:
                    self.rekey()
            else:
                self.version = max(self.version, foreign.version)
            self.publish(f"foreign S version {foreign.version} overridden")

    def rekey(self) -> None:
        """A new epoch and token: an S of ours at the top version can be overridden no more."""
        self.epoch = new_epoch()
        log.warning("supervisor: foreign S at the top version in our epoch; new epoch %d",
                    self.epoch)
        if self.token is not None:
            self.token.undeclare()
        self.token = self.bus.token(self.t.alive("supervisor", self.epoch))

    def event(self, kind: str, robot: int | None = None, **info) -> None:
        self.bus.put(self.t.event, m.Event(self.sim_t, kind, robot, info).to_wire(), block=True)

    def team_index(self, rid: int) -> int | None:
        for k, f in enumerate(self.design):
            if rid in f.rows:
                return k
        return None

    def replan(self, why: str) -> bool:
        """Re-plan every team for the robots alive now; publish if anything changed."""
        if self.on_failure == "keep" or self.run_over:
            return False
        changed = False
        with self.lock:
            for k, design in enumerate(self.design):
                cur = self.teams[k] or design
                members = set(design.rows)
                active = self.alive & members
                if active == set(cur.rows) & active and set(cur.rows) <= active:
                    continue  # nobody of this team came or went
                from swarm.supervisor import replan  # realtime: imported in the background (run())

                if active == members:
                    # the whole team is back (after a router restart every token goes and
                    # returns, in any order): its S as designed, not a patched one
                    new = design
                elif self.on_failure == "reassign":
                    new = replan.reassign(cur, design.slots(), active)
                else:
                    new = replan.reshape(cur, active, self.poses)
                new = self.assign_replanned(k, new)
                self.teams[k] = new
                changed = True
            if changed:
                self.publish(why)
        return changed

    # --- robots coming and going -------------------------------------------------------------
    def on_liveliness(self, key: str, alive: bool) -> None:
        rid = self.t.robot_id_of(key)
        if rid is None:
            return
        if alive:  # a new token: the process was started again
            with self.lock:
                self.killed.discard(rid)
        self.robot_seen(rid, alive, "liveliness")

    def on_world_liveliness(self, key: str, alive: bool) -> None:
        """The world's token: its loss means no more ticks (robots stop on their own). A
        world that ends its run drops its token right after its closing report, and the two
        can come in either order (a declaration may overtake data on a busy link): a loss
        stands if no closing report comes within WORLD_GRACE, or if the token returns."""
        with self.lock:
            if alive == self.world_alive:
                return
            self.world_alive = alive
            if not alive:
                self.world_lost_at = self.sim_t
                timer = threading.Timer(WORLD_GRACE, self.world_gone)
                timer.daemon = True
                timer.start()
                return
            self.world_gone()  # a loss still pending was a real one: it is recorded first
            self.event("world_up", None, how="liveliness")

    def world_gone(self) -> None:
        with self.lock:
            since, self.world_lost_at = self.world_lost_at, None
            if since is not None and not self.run_over:
                self.event("world_lost", None, how="liveliness", since=since)

    def robot_seen(self, rid: int, alive: bool, how: str) -> None:
        with self.lock:
            if alive == (rid in self.alive):
                return
            if alive:
                self.alive.add(rid)
                back = rid in self.ever_alive
                self.ever_alive.add(rid)
                self.event("robot_up", rid, how=how, back=back)
                if back and self.team_index(rid) is not None:
                    self.replan(f"robot {rid} is back")
            else:
                self.alive.discard(rid)
                self.lost_at[rid] = time.monotonic()
                self.event("robot_lost", rid, how=how)
                if self.team_index(rid) is not None:
                    self.replan(f"robot {rid} lost")

    def recheck(self) -> None:
        """Presence by query: catches a return that the liveliness subscriber missed."""
        from swarm.bus import BusError

        asked = time.monotonic()
        try:
            keys = self.bus.alive_now(self.t.alive_role("robot"), timeout=0.5)
        except BusError:
            return
        # only returns: a reply can be partial under load, and losses come reliably from the
        # liveliness subscriber (token gone, or lease run out). A robot lost (or killed)
        # while the query was out may still be in its reply, and a killed robot's token
        # lingers until its process is gone: neither is a return, and taking it for one
        # would publish an S with the dead robot in it
        now = {self.t.robot_id_of(k) for k in keys} - {None}
        with self.lock:
            back = {rid for rid in now - self.alive - self.killed
                    if self.lost_at.get(rid, -math.inf) < asked}
        for rid in back:
            self.robot_seen(rid, True, "recheck")

    # --- truth, events, recording ------------------------------------------------------------
    def on_sample(self, key: str, payload: bytes, attachment) -> None:
        """zenoh's callback only queues the sample, with the time it came: the writer thread
        records it. Recording on this thread made zenoh wait whenever the recorder fell
        behind, and with BLOCK traffic that back-pressure reached the router, whose link
        tasks then waited on us, sometimes past a lease (a link dropped: a robot went
        silent, or we heard nothing more). Nothing is dropped: the queue is drained whole."""
        self.inbox.append((time.time_ns(), key, payload))
        self.inbox_ready.set()
        if key == self.t.formation:
            self.on_formation_sample(payload)
        elif key == self.t.truth:
            # the poses a re-plan starts from, taken here and not by the writer: a lockstep
            # event's query follows the truth of the tick before it on the same link, so its
            # re-plan always sees that truth and the run repeats exactly (the writer could lag
            # a tick). No lock: one assignment, and a re-plan holding the lock may be
            # publishing, which must not wait on this thread
            msg = self.decoder.decode(m.Truth, key, payload)
            if msg is not None and self.truth_fits(msg):
                self.poses, self.sim_t = msg.robots, msg.t
                self.truth_course.take(msg.tick)
                self.note_truth(msg)
            elif msg is not None and self.truth_course.last is not None:  # not the first one
                self.decoder.drop(key, f"truth of tick {msg.tick} after tick "
                                       f"{self.truth_course.last}")
        elif key == self.t.event:
            e = self.decoder.decode(m.Event, key, payload)
            if e is not None and e.ends_run():
                self.run_over = True  # robots are being shut down, not failing: no re-plans

    def truth_fits(self, msg: m.Truth) -> bool:
        """Whether a truth sample can be the world's: robots of the scenario, and a tick a
        little after the last one. Junk with a far-future time would run the scenario's
        events at once, and shut out the world's. The first tick, or one off that course
        (we joined a running world, or a new one started at 0), is taken once the next
        sample follows it; in lockstep a first tick near 0 at once (a kill at the start
        re-plans from it)."""
        return set(msg.robots) <= self.robot_ids and self.truth_course.fits(msg.tick)

    def _handle(self, now_ns: int, key: str, payload: bytes) -> None:
        if self.rec is not None:
            self.rec.write(key, payload, log_time_ns=now_ns)
        if key == self.t.truth and self.sc.clock == "realtime":
            self.run_due_events()
            self.realtime_stall_check()

    def drain(self) -> None:
        """Handle every queued sample, in the order they came."""
        while self.inbox:
            self._handle(*self.inbox.popleft())

    def _write_loop(self) -> None:
        while not self.stopping.is_set():
            self.inbox_ready.wait(0.2)
            self.inbox_ready.clear()
            try:
                self.drain()
            except Exception as e:  # noqa: BLE001 - keep recording whatever one sample does
                log.error("supervisor: handling a sample failed: %s: %s", type(e).__name__, e)

    def finish(self) -> None:
        """After the bus is closed (no more samples): the writer's backlog, all of it."""
        self.stopping.set()
        self.inbox_ready.set()  # the writer may be in its 0.2 s wait: end it now
        if self.writer is not None:
            self.writer.join(10.0)
        self.drain()

    def run_due_events(self) -> None:
        evs = self.sc.events
        while self.next_event < len(evs) and evs[self.next_event].t <= self.sim_t + 1e-9:
            i = self.next_event
            self.next_event += 1
            self.apply_event(i)

    def apply_event(self, i: int) -> dict:
        ev = self.sc.events[i]
        if ev.action in ("kill", "remove"):
            return self.kill(getattr(ev, ev.action), source="scenario",
                             remove=ev.action == "remove")
        if ev.action in ("stop", "resume"):
            return self.order(getattr(ev, ev.action), ev.action, source="scenario")
        if ev.action == "target":
            with self.lock:
                self.targets[ev.team - 1] = ev.target
                msg = self.publish(f"scenario event {i}: target")
            return {"ok": True, "version": msg.version, "formation": msg.to_dict()}
        return self.set_formation(ev.formation, ev.team, f"scenario event {i}")

    # --- commands ----------------------------------------------------------------------------
    def set_formation(self, spec, team: int, why: str) -> dict:
        k = team - 1
        if not 0 <= k < len(self.design):
            raise fm.FormationError(f"--team: there are {len(self.design)} teams, got {team}")
        team_ids = sorted(self.design[k].rows)
        alive = sorted(self.alive & set(team_ids)) or team_ids
        if isinstance(spec, str) and spec in fm.PRESETS:
            f = fm.preset(spec)
            if not set(f.rows) <= set(team_ids):  # a preset for other ids: take the team's
                if len(f.rows) > len(alive):
                    raise fm.FormationError(f"formation: {spec!r} needs {len(f.rows)} robots, "
                                            f"team {team} has {len(alive)} alive")
                f = f.renumbered(alive[:len(f.rows)])
        elif isinstance(spec, str) and fm.is_generator(spec.partition("-")[0]):
            f = fm.resolve(spec, None if "-" in spec else alive)
            if "-" in spec:
                f = f.renumbered(alive[:len(f.rows)]) if len(f.rows) <= len(alive) else f
        elif isinstance(spec, str):
            f = fm.load_spec(spec)
        else:
            f = fm.from_rows(spec)
        others = {r for j, d in enumerate(self.design) if j != k for r in d.rows}
        if set(f.rows) & others:
            raise fm.FormationError(f"rows: robot {min(set(f.rows) & others)} is in another team")
        unknown = set(f.rows) - set(team_ids)
        if unknown:
            raise fm.FormationError(f"rows: robot {min(unknown)} is not in team {team}")
        with self.lock:
            self.teams[k] = f
            self.design[k] = f
            msg = self.publish(why)
        return {"ok": True, "version": msg.version, "formation": msg.to_dict(),
                "did": f"team {team} now in {f.name} (S version {msg.version})"}

    def kill(self, rid: int, source: str = "cli", remove: bool = False) -> dict:
        """The robot's process ends as in a crash; with `remove` the world also takes its
        body out of the arena (it hears the order on the robot's control key)."""
        if self.team_index(rid) is None:
            raise fm.FormationError(f"ID: robot {rid} is not in the swarm")
        with self.lock:
            self.killed.add(rid)
        if remove:
            self.bus.put(self.t.control(rid), m.Control("remove").to_wire(), block=True)
        self.bus.put(self.t.control(rid), m.Control("exit").to_wire(), block=True)
        self.event("kill", rid, source=source, **({"removed": True} if remove else {}))
        # the process ends at once; do not wait for its token to vanish to re-plan
        self.robot_seen(rid, False, source)
        msg = self.msg
        return {"ok": True, "version": msg.version if msg else 0,
                "formation": msg.to_dict() if msg else None, "did": f"killed robot {rid}"}

    def order(self, rid: int, order: str, source: str = "cli") -> dict:
        if self.team_index(rid) is None:
            raise fm.FormationError(f"ID: robot {rid} is not in the swarm")
        self.bus.put(self.t.control(rid), m.Control(order).to_wire(), block=True)
        self.event(order, rid, source=source)
        return {"ok": True, "did": f"robot {rid}: {order}"}

    def status(self) -> dict:
        with self.lock:
            robots = {}
            for k, design in enumerate(self.design):
                cur = self.teams[k]
                for rid in design.rows:
                    row = cur.rows.get(rid) if cur else None
                    d_err = b_err = None
                    if row and row.leader and rid in self.poses and row.leader in self.poses:
                        x, y, phi, _ = self.poses[rid]
                        lx, ly = self.poses[row.leader][:2]
                        d_err = math.hypot(lx - x, ly - y) - row.l
                        psi = math.atan2(ly - y, lx - x)
                        b_err = math.remainder((phi - psi) - row.dpsi, 2 * math.pi)
                    robots[str(rid)] = {
                        "team": k + 1, "alive": rid in self.alive,
                        "leader": row.leader if row else None,
                        "row": [row.leader, row.dpsi, row.l] if row else None,
                        "distance_error": d_err, "bearing_error": b_err}
            return {"version": self.version, "t": self.sim_t, "robots": robots,
                    "formation_error": [fm.formation_error(f, self.poses) if f else None
                                        for f in self.teams]}

    def on_control(self, payload: bytes) -> bytes:
        try:
            match m.decode_request(payload):  # strict: an id of true, 2.9 or "3" is refused
                case m.RunEvent(index=i):
                    if i >= len(self.sc.events):
                        raise m.DecodeError(f"request.index: no scenario event {i}")
                    reply = self.apply_event(i)
                case m.SetFormation(spec=spec, team=team):
                    rows = spec if isinstance(spec, str) else [list(r) for r in spec]
                    reply = self.set_formation(rows, team, "command")
                case m.Kill(id=rid, remove=remove):
                    reply = self.kill(rid, remove=remove)
                case m.Stop(id=rid):
                    reply = self.order(rid, "stop")
                case m.Resume(id=rid):
                    reply = self.order(rid, "resume")
                case m.Status():
                    reply = self.status()
                case m.StallCheck(tick=tick):
                    reply = self.stall_check(tick)
                case other:  # a request type added to messages and not served here
                    raise m.DecodeError(f"request: {type(other).__name__} is not served")
        except (fm.FormationError, m.DecodeError, KeyError, ValueError, TypeError) as e:
            reply = {"ok": False, "error": str(e)}
        return m.pack(reply)

    # --- slot assignment (swarm/assign.py) ---------------------------------------------------
    def assign_start(self) -> None:
        """`assign = "auto"`: followers take the slots nearest where the scenario starts them
        (a function of the scenario, so every run of it starts alike)."""
        if self.sc.assign != "auto":
            return
        from swarm import assign

        for k, (f, a) in enumerate(assign.start_formations(self.sc)):
            if a is not None:
                self.teams[k] = self.design[k] = f
                self.event("assignment", None, **assign.event_info(k, a, "start"))

    def assign_replanned(self, k: int, new: fm.Formation | None) -> fm.Formation | None:
        """A team planned anew (reassign, reshape): its followers matched to its slots by
        where they stand; the design is renamed alike, for the next re-plan."""
        if new is None or self.sc.assign != "auto":
            return new
        from swarm import assign

        a = assign.assign_followers(new, self.poses, self.targets[k])
        if a is None or not a.better_by(assign.GAIN):
            return new
        self.design[k] = assign.rename(self.design[k], a.mapping)
        self.event("assignment", None, **assign.event_info(k, a, "re-plan"))
        return a.formation

    def note_truth(self, msg: m.Truth) -> None:
        """Keep the last few truths by tick (zenoh's callback thread; one assignment each)."""
        self.recent[msg.tick] = msg
        self.recent.pop(msg.tick - 64, None)

    def truth_before(self, tick: int, wait: float = 5.0) -> m.Truth | None:
        """The truth of tick - 1, which the world published before asking: its callback may
        run on another of zenoh's threads than the query's, so wait for it (bounded)."""
        deadline = time.monotonic() + wait
        while (got := self.recent.get(tick - 1)) is None and time.monotonic() < deadline:
            time.sleep(0.0005)
        if got is None:
            log.warning("supervisor: no truth of tick %d for the stall check", tick - 1)
        return got

    def stall_check(self, tick: int | None = None) -> dict:
        """A follower held away from its slot (no progress while its team is not formed):
        the team's followers are matched again and a new S goes out. Lockstep: the world asks
        at fixed ticks and waits for the reply, which comes after the truth of the tick
        before on the same link, so the check sees that truth and the run repeats."""
        if self.sc.assign != "auto" or self.run_over:
            return {"ok": True, "formation": None}
        from swarm import assign

        truth = self.truth_before(tick) if tick is not None else None
        now, poses = (truth.t, truth.robots) if truth is not None else (self.sim_t, self.poses)
        with self.lock:
            if self.stall_watch is None:
                self.stall_watch = assign.StallWatch()
            swaps = self.stall_watch.check(now, self.teams, poses, self.targets)
            for k, a in swaps:
                self.teams[k] = a.formation
                self.design[k] = assign.rename(self.design[k], a.mapping)
                self.event("assignment", None, **assign.event_info(k, a, "stalled"),
                           **({} if tick is None else {"tick": tick}))
            if not swaps:
                return {"ok": True, "formation": None}
            msg = self.publish("stalled follower: slots matched again")
        return {"ok": True, "version": msg.version, "formation": msg.to_dict()}

    def realtime_stall_check(self) -> None:
        """Realtime: the same check on the truth, every STALL_EVERY of sim time."""
        if self.sc.assign != "auto" or self.sim_t < self.next_stall - 1e-9:
            return
        from swarm.assign import STALL_EVERY

        self.next_stall = (math.floor(self.sim_t / STALL_EVERY + 1e-9) + 1) * STALL_EVERY
        self.stall_check()

    def on_query_formation(self, payload: bytes) -> bytes:
        with self.lock:
            return self.msg.to_wire() if self.msg else b""

    def version_in_force(self) -> int:
        """0 on a fresh run; for a supervisor started into a running swarm (the last one
        died), the S version the world names in its sensors: robots take only newer ones."""
        if not self.bus.alive_now(self.t.alive_role("world"), timeout=1.0):
            return 0
        rx = self.bus.subscribe_queue(self.t.sensors("*"), maxsize=64)
        try:
            # a ticking world sends sensors every dt; one still waiting for its first S
            # (a fresh run where it started first) sends none: then this is a fresh run
            deadline = time.monotonic() + 0.5
            while (left := deadline - time.monotonic()) > 0:
                msg = rx.recv(timeout=left)
                if msg is None:
                    break
                try:
                    fver = m.Sensors.from_wire(msg.payload).fver
                except m.DecodeError:
                    continue
                if fver is not None:
                    log.warning("supervisor: joining a running swarm at S version %d", fver)
                    return fver
            return 0
        finally:
            rx.undeclare()

    def run(self) -> int:
        t, bus = self.t, self.bus
        self.writer = threading.Thread(target=self._write_loop, name="writer", daemon=True)
        self.writer.start()
        # first: a liveliness query right after a liveliness subscriber is declared on the
        # same keys answers empty (zenoh 1.10, measured)
        self.version = self.version_in_force()
        # without a recording it needs only the truth (poses, sim time) and the events:
        # hearing every sample of every robot only to drop it cost a realtime run at N = 24
        # a sixth of a core here, and the router as much again to send them
        for key in ([t.everything] if self.rec is not None else [t.truth, t.event, t.formation]):
            bus.subscribe(key, self.on_sample)
        threading.Thread(target=self._guard_loop, name="guard", daemon=True).start()
        bus.queryable(t.query_formation, self.on_query_formation)
        bus.queryable(t.query_control, self.on_control)
        bus.watch_liveliness(t.alive_role("robot"), self.on_liveliness)
        bus.watch_liveliness(t.alive_role("world"), self.on_world_liveliness)
        # the token first: robots and the world take our S once they know our epoch
        self.token = bus.token(t.alive("supervisor", self.epoch))
        self.assign_start()
        self.publish("start")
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
            self.recheck()
        return 0


def new_epoch() -> int:
    return secrets.randbits(63) or 1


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
                                         "robot": scenario.robot, "dt": scenario.dt})
        with Bus(args.connect, extra=session_extra(scenario.clock)) as bus:
            sup = Supervisor(scenario, bus, Topics(args.prefix), on_failure, rec)
            signal.signal(signal.SIGTERM, lambda *_: sup.stopping.set())
            signal.signal(signal.SIGINT, lambda *_: sup.stopping.set())
            code = sup.run()
        sup.finish()  # the bus is closed: record what is still queued
        if sup.decoder.bad or sup.foreign_seen:
            log.warning("supervisor: dropped %d bad samples (%s); overrode %d foreign S",
                        sup.decoder.total_bad, ", ".join(
                            f"{k}: {n}" for k, n in sorted(sup.decoder.bad.items())),
                        sup.foreign_seen)
        return code
    except BusError as e:
        print(f"swarm supervisor: {e}", file=sys.stderr)
        return 1
    finally:
        if rec is not None:
            rec.close()
