"""The world process: plays kinematics and sensors for every robot, over Zenoh.

Lockstep: publish tick k (truth, then each robot's sensors), wait for every live robot's
command for tick k, step. Scenario events fall on exact ticks: the world applies stop and
resume itself and asks the supervisor to carry out kills and formation changes before it
goes on, so that a run with a seed repeats exactly. Realtime: tick on the wall clock with
each robot's latest command; a robot whose commands stop is stopped by a watchdog.
"""

from __future__ import annotations

import logging
import math
import sys
import threading
import time
from collections import deque

import msgspec
import numpy as np

from swarm import messages as m
from swarm import run_seal, stop_signals
from swarm import scenario as sc
from swarm.bus import Bus, BusError, session_extra
from swarm.decoding import Decoder
from swarm.formation_intake import FormationIntake
from swarm.scenario import Scenario
from swarm.topics import Topics
from world.sim import INFO_EVERY, WorldSim

log = logging.getLogger("swarm.world")
# s a lockstep tick waits for a live robot before counting it failed; a dead or frozen one
# is let go within the lease (1 s), so this bounds only a live process that is stalled
# (a loaded machine) or hung: long, since giving up breaks the exact repeat of the run
LOCKSTEP_WAIT = 10.0
START_WAIT = 30.0  # s to wait for the supervisor and every robot before the first tick
WATCHDOG = 0.25  # s, realtime: a command older than this stops the robot


class World:
    def __init__(self, scenario: Scenario, bus: Bus, topics: Topics, duration: float | None):
        self.sc, self.bus, self.t = scenario, bus, topics
        self.sim = WorldSim(scenario)
        self.key, self.seal = run_seal.new_key()  # only our closing report carries the key
        self.duration = duration if duration is not None else scenario.duration
        self.lockstep = scenario.clock == "lockstep"
        self.cond = threading.Condition()
        self.decoder = Decoder("world")
        n = len(self.sim.ids)
        self.cmd = np.zeros((n, 2))
        self.cmd_tick = np.full(n, -1)
        self.cmd_time = np.zeros(n)
        self.alive: set[int] = set()
        self.dead: set[int] = set()  # killed: stays in the world, where it stopped, an obstacle
        self.silent: set[int] = set()  # lockstep: failed to answer a tick; not waited for
        self.halted: set[int] = set()  # `swarm stop`: motors failed, process alive
        # the S in force: only the live supervisor's, valid for this scenario (the same rule
        # as the robots', so that the version named in the sensors is one they hold)
        self.intake = FormationIntake(self.decoder, scenario.robots)
        self.asked_s = 0.0
        self.supervisor_up = threading.Event()
        self.stopping = threading.Event()
        # sensor -> command latency of every command (the newest, bounded), and when each
        # recent tick's sensors went out
        self.latencies: deque[float] = deque(maxlen=200_000)
        self.sent_at: dict[int, float] = {}
        self.late = 0  # ticks stepped without some live robot's command for them, or overrun
        self.overruns = 0  # realtime: ticks the world itself could not start on time
        self.answered: set[int] = set()  # robots that have sent at least one command
        self.got = 0  # lockstep: robots whose command for this tick has come
        self.expect = 0  # ... and how many the tick waits for (wake the loop only then)
        self.next_event = 0
        self.token = None  # our liveliness token, declared by declare_token

    # --- callbacks ---------------------------------------------------------------------------
    def on_cmd(self, key, payload, attachment):
        rid = self.t.robot_id_of(key)
        k = self.sim.index.get(rid) if rid is not None else None
        msg = self.decoder.decode(m.Cmd, key, payload)
        if msg is None or k is None:
            return
        if not 0 <= msg.tick <= self.sim.tick:
            # no robot answers a tick not yet sent: kept, it would shut out its real commands
            self.decoder.drop(key, f"command for tick {msg.tick} at tick {self.sim.tick}")
            return
        now = time.monotonic()
        with self.cond:
            if msg.tick >= self.cmd_tick[k]:
                if msg.tick == self.sim.tick and self.cmd_tick[k] < msg.tick:
                    self.got += 1
                self.cmd[k] = (msg.speed, msg.omega)
                self.cmd_tick[k] = msg.tick
                self.cmd_time[k] = now
                sent = self.sent_at.get(msg.tick)
                if sent is not None:
                    self.latencies.append(now - sent)
                self.answered.add(rid)
                if rid in self.silent:  # it answers again: wait for it from now on
                    self.silent.discard(rid)
                    self.cond.notify_all()
                elif self.got >= self.expect:
                    self.cond.notify_all()

    def on_formation(self, key, payload, attachment):
        with self.cond:
            if self.intake.offer(key, payload) is not None:
                self.cond.notify_all()

    def on_control(self, key, payload, attachment):
        rid = self.t.robot_id_of(key)
        msg = self.decoder.decode(m.Control, key, payload)
        if msg is None or rid not in self.sim.index:
            return
        if msg.order not in m.CONTROL_ORDERS:
            self.decoder.drop(key, f"unknown order {msg.order!r}")
            return
        with self.cond:
            if msg.order == "stop":
                self.halted.add(rid)
            elif msg.order == "resume":
                self.halted.discard(rid)
            elif msg.order == "remove":  # `swarm kill --remove`; a scenario's remove event
                # also takes the body out in apply_events, at its tick, so that a run repeats
                self.dead.add(rid)
                self.sim.remove(rid)

    def on_robot_liveliness(self, key, alive):
        rid = self.t.robot_id_of(key)
        if rid in self.sim.index:
            with self.cond:
                (self.alive.add if alive else self.alive.discard)(rid)
                self.cond.notify_all()

    def on_supervisor(self, key, alive):
        with self.cond:
            self.intake.token(key, alive)
            up = bool(self.intake.live)
            self.cond.notify_all()
        if up:
            self.supervisor_up.set()
        else:
            self.supervisor_up.clear()

    # --- helpers -----------------------------------------------------------------------------
    def formation(self) -> m.FormationMsg | None:
        return self.intake.newest()

    def waiting_for(self) -> set[int]:
        return (self.alive - self.dead - self.silent) & set(self.sim.index)

    def event(self, kind: str, robot: int | None = None, **info) -> None:
        self.bus.put(self.t.event, m.Event(self.sim.t, kind, robot, info).to_wire(), block=True)

    def publish_info(self) -> None:
        info = msgspec.structs.replace(self.sim.info(), seal=self.seal)
        self.bus.put(self.t.world_info, info.to_wire(), block=True)

    def wait_start(self) -> None:
        """Lockstep: start only when the supervisor (and its recorder), S and every robot are
        there, so that the run is whole and repeats; realtime waits for S alone."""
        deadline = time.monotonic() + START_WAIT
        asked = -1.0
        while not self.stopping.is_set() and time.monotonic() < deadline:
            if self.supervisor_up.is_set():
                self.declare_token()
            with self.cond:
                ready = self.intake.newest() is not None and self.supervisor_up.is_set()
                if ready and (not self.lockstep or self.alive >= set(self.sim.index)):
                    return
                have_s = self.intake.newest() is not None
                if have_s or not self.supervisor_up.is_set() or time.monotonic() - asked < 0.5:
                    self.cond.wait(0.1)
                    continue
            # the supervisor is up but its S went out before we subscribed: ask for it
            asked = time.monotonic()
            self.fetch_formation()
        self.declare_token()
        if not self.stopping.is_set():
            missing = sorted(set(self.sim.index) - self.alive)
            log.warning("world: starting without robots %s after %.0f s", missing, START_WAIT)

    def declare_token(self) -> None:
        """Our liveliness token, once (before the first tick). Not before a supervisor is
        there: a supervisor that starts beside a world's token looks for that world's sensors
        for half a second, in case it joins a running swarm, and a world still waiting for
        its first S sends none, so a token declared at once cost most starts that half
        second (the world is often up before the supervisor)."""
        if self.token is None:
            self.token = self.bus.token(self.t.alive("world", 0))

    def ask_new_supervisor(self) -> None:
        """A live supervisor we hold no S of (its S came before its token, or junk pushed
        it out): ask it, once a second at most, on a thread of its own (a realtime tick
        does not wait for a query)."""
        now = time.monotonic()
        with self.cond:
            ask = self.intake.wants_query() and now - self.asked_s >= 1.0
        if ask:
            self.asked_s = now
            threading.Thread(target=self.fetch_formation, name="ask-s", daemon=True).start()

    def fetch_formation(self) -> None:
        try:
            for reply in self.bus.query(self.t.query_formation, timeout=1.0):
                if reply:
                    self.on_formation(self.t.formation, reply, None)
        except BusError:
            pass  # not answering yet: the next ask, or the subscription, brings it

    def apply_events(self) -> None:
        """Scenario events due at this tick (lockstep only; in realtime the supervisor runs
        them by the clock)."""
        evs = self.sc.events
        while self.next_event < len(evs) and evs[self.next_event].t <= self.sim.t + 1e-9:
            i, ev = self.next_event, evs[self.next_event]
            self.next_event += 1
            if ev.action in ("stop", "resume"):
                rid = getattr(ev, ev.action)
                (self.halted.add if ev.action == "stop" else self.halted.discard)(rid)
                self.event(ev.action, rid, source="scenario")
                continue
            if not self.ask_supervisor({"op": "event", "index": i}, f"event {i} ({ev.action})"):
                continue
            if ev.action in ("kill", "remove"):
                rid = getattr(ev, ev.action)
                with self.cond:
                    self.dead.add(rid)
                    if ev.action == "remove":  # at this tick, so that the run repeats
                        self.sim.remove(rid)

    def stall_check(self) -> None:
        """Lockstep, `assign = "auto"`: every STALL_EVERY of sim time, ask the supervisor
        whether a stalled follower calls for matching the slots again, and wait for its
        answer (a new S or none), as for a scenario event: a check at a wall-clock moment
        would not repeat."""
        from swarm.assign import STALL_EVERY

        every = max(1, round(STALL_EVERY / self.sc.dt))
        if self.sc.assign != "auto" or self.sim.tick == 0 or self.sim.tick % every:
            return
        if not self.supervisor_up.is_set():  # gone: no one to ask (the robots keep their S)
            return
        self.ask_supervisor({"op": "stall", "tick": self.sim.tick}, f"stall check at tick {self.sim.tick}")

    def ask_supervisor(self, request: dict, what: str) -> bool:
        """A lockstep request to the supervisor, waited for; the S its reply carries is taken
        at once (by the same rule as the formation key), so this tick's sensors name it."""
        try:
            replies = self.bus.query(self.t.query_control, m.pack(request), timeout=10.0)
            reply = m.unpack(replies[0])
        except (BusError, m.DecodeError, IndexError) as e:
            log.error("world: the supervisor did not answer the %s: %s", what, e)
            return False
        if isinstance(reply, dict) and reply.get("formation") is not None:
            try:
                f = m.FormationMsg.from_dict(reply["formation"])
                with self.cond:
                    self.intake.offer_msg(self.t.query_control, f)
            except m.DecodeError as e:
                log.error("world: bad formation in the supervisor's reply: %s", e)
        return True

    def publish_tick(self, pubs) -> None:
        sim = self.sim
        form = self.formation()
        ir, blobs = sim.sense(self.sc.sensing == "vision")
        self.bus.put(self.t.truth, m.Truth(sim.tick, sim.t, sim.truth_robots(),
                                           sim.obstacle_centres()).to_wire(), block=self.lockstep)
        # the S in force: lockstep robots act on it; in realtime it informs (a supervisor
        # started into a running swarm goes on from it)
        fver = form.version if form is not None else None
        with self.cond:
            self.got = int(np.count_nonzero(self.cmd_tick >= sim.tick))
            self.expect = len(self.waiting_for())
        self.sent_at[sim.tick] = time.monotonic()
        self.sent_at.pop(sim.tick - 64, None)
        for rid, k in sim.index.items():
            if rid in self.dead:
                continue
            # realtime samples can be lost on the way: the encoder counts go with each
            enc = None if self.lockstep else (float(sim.enc[k, 0]), float(sim.enc[k, 1]))
            pubs[rid].put(m.Sensors(sim.tick, sim.t, sim.dt, tuple(ir[k].tolist()),
                                    (float(sim.odom[k, 0]), float(sim.odom[k, 1])),
                                    blobs.get(rid, ()), fver, rid in self.halted, enc).to_wire())

    def missed(self) -> bool:
        """Realtime: whether a live robot that has been answering has no command for this
        tick yet, at the moment the world steps."""
        with self.cond:
            tick = self.sim.tick
            return any(self.cmd_tick[self.sim.index[r]] < tick
                       for r in self.waiting_for() & self.answered)

    def commands(self) -> tuple[np.ndarray, np.ndarray]:
        cmd = self.cmd.copy()
        stale = np.zeros(len(cmd), bool)
        if not self.lockstep:
            stale = time.monotonic() - self.cmd_time > WATCHDOG
        for rid, k in self.sim.index.items():
            if rid in self.dead or rid in self.halted or stale[k] or rid not in self.alive:
                cmd[k] = 0.0
        return cmd[:, 0], cmd[:, 1]

    def step(self) -> None:
        hit = self.sim.step(*self.commands())
        for rid in hit:
            self.event("collision", rid)

    def done(self) -> bool:
        return self.duration is not None and self.sim.t >= self.duration - 1e-9

    def run(self) -> int:
        t, bus = self.t, self.bus
        bus.subscribe(t.all_cmd, self.on_cmd)
        bus.subscribe(t.formation, self.on_formation)
        bus.subscribe(f"{t.prefix}/robot/*/control", self.on_control)
        bus.watch_liveliness(t.alive_role("robot"), self.on_robot_liveliness)
        bus.watch_liveliness(t.alive_role("supervisor"), self.on_supervisor)
        # not express: a tick's sensor messages leave batched (docs/performance.md)
        pubs = {rid: bus.publisher(t.sensors(rid), block=self.lockstep)
                for rid in self.sim.ids}
        self.wait_start()
        self.declare_token()
        self.publish_info()
        wall0 = time.monotonic()
        next_wall = wall0
        while not self.stopping.is_set() and not self.done():
            if self.lockstep:
                self.apply_events()
                self.stall_check()
            self.publish_tick(pubs)
            if self.lockstep:
                self.wait_commands()
            else:
                next_wall += self.sim.dt
                delay = next_wall - time.monotonic()
                overrun = delay <= 0
                if not overrun:
                    self.stopping.wait(delay)
                else:
                    self.overruns += 1
                    if delay < -1.0:  # far behind: do not try to catch up in a burst
                        next_wall = time.monotonic()
                if overrun or self.missed():
                    self.late += 1
            self.step()
            if self.sim.tick % INFO_EVERY == 0:
                self.publish_info()
            if self.sim.tick % 50 == 0:
                self.ask_new_supervisor()
        wall = time.monotonic() - wall0
        self.finish(wall)
        return 0

    def wait_commands(self) -> None:
        tick = self.sim.tick
        deadline = time.monotonic() + LOCKSTEP_WAIT
        with self.cond:
            while not self.stopping.is_set():
                missing = [r for r in self.waiting_for() if self.cmd_tick[self.sim.index[r]] < tick]
                if not missing:
                    return
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.cond.wait(left)
            else:
                return
            self.silent.update(missing)
        for rid in missing:
            log.warning("world: robot %d did not answer tick %d; not waiting for it", rid, tick)
            self.event("robot_silent", rid, tick=tick)

    def finish(self, wall: float) -> None:
        ticks = self.sim.tick
        lat = np.array(self.latencies) * 1e3 if self.latencies else np.array([math.nan])
        stats = {"ticks": ticks, "wall_s": round(wall, 3), "sim_s": round(self.sim.t, 3),
                 "tick_rate": round(ticks / wall, 1) if wall > 0 else 0.0,
                 "late_ticks": self.late, "overruns": self.overruns,
                 "latency_p50_ms": round(float(np.percentile(lat, 50)), 3),
                 "latency_p99_ms": round(float(np.percentile(lat, 99)), 3),
                 "bad_samples": self.decoder.total_bad}
        try:
            self.event(m.RUN_END, None, **stats, **{run_seal.KEY: self.key})
        except BusError:
            pass
        print("world: " + " ".join(f"{k}={v}" for k, v in stats.items()), flush=True)


def main(args) -> int:
    scenario = sc.from_args(args)
    try:
        with Bus(args.connect, extra=session_extra(scenario.clock)) as bus:
            world = World(scenario, bus, Topics(args.prefix), args.duration)

            def stop(*_):
                world.stopping.set()
                with world.cond:
                    world.cond.notify_all()

            stop_signals.on_stop(stop)
            return world.run()
    except BusError as e:
        print(f"swarm world: {e}", file=sys.stderr)
        return 1
