"""A robot: one robot, seeing only what a real robot would see.

It hears its sensors from the world, its leader's pose broadcast (radio mode) or its
leader's distance and bearing (vision mode, from the world's simulated camera), and the
formation matrix from the supervisor. It never reads truth. Each sensor message is one
cycle (agents/cycle.py): dead reckoning, the controller, then its own pose broadcast, its
behaviour variables and the command.

The cycle runs on its host's one cycle thread (agents/host.py: one robot a process by
default, or several in one process and session), which reads the sensors straight from
zenoh (a channel: no Python hand-off between zenoh's receive thread and the cycle) and then
drains the ring of its leader's broadcasts (no thread woken per broadcast). The robot
hears only the robot it follows: in lockstep its pose publisher keeps its last broadcasts,
so that a follower that a new S points at it gets, on subscribing, the broadcast of the
last tick it needs.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time

from agents.cycle import RobotCycle, heard, latency, newest_usable, pose_window
from swarm import messages as m
from swarm import scenario as sc
from swarm.bus import Bus, BusError, session_extra
from swarm.decoding import Decoder
from swarm.formation_intake import FormationIntake
from swarm.topics import Topics

log = logging.getLogger("swarm.robot")
# s, lockstep: longest wait for the leader's broadcast of the last tick (or the S the world
# names). It exists once the leader has answered that tick, so only a dead or frozen leader
# (whose token goes within the lease, 1 s) ends the wait early. Long, because a wait that
# runs out breaks the exact repeat of the run, and a loaded machine (CI starting a hundred
# processes beside us) can stall a process for seconds; below the world's own wait for us.
LEADER_WAIT = 8.0
# s, realtime: no sensor message for this long (the world is dead or cut off) and the robot
# commands a stop, as a real robot must with no idea where it is going
SENSOR_TIMEOUT = 0.4  # checked every 50 ms: stopped within 0.45 s
START_WAIT = 20.0  # s, lockstep: longest wait for a first S before declaring our token


def bus_options(scenario: sc.Scenario) -> dict:
    """How a robot opens its session (tools/bench_floor measures the same). A lockstep
    robot's broadcasts are cached for late subscribers, which needs timestamps."""
    return {"timestamping": scenario.clock == "lockstep", "extra": session_extra(scenario.clock)}


TICKS_AHEAD = 5000  # a sensor tick this far past the last one is no world's
FOLLOWS = 50  # realtime: ticks within which a sample confirms an unexpected tick before it
POSE_AHEAD = 250  # ticks a leader's broadcast may be ahead of our own sensors (a lagging follower)


def sensors_fault(s: m.Sensors, body, scenario: sc.Scenario) -> str | None:
    """Why a sensor message cannot be the world's (None if it can): rays of another body,
    another dt, odometry beyond what the wheels can do in dt."""
    if len(s.ir) != len(body.sensor_angles):
        return f"{len(s.ir)} IR ranges, the body has {len(body.sensor_angles)}"
    if any(not 0.0 <= r <= 2 * body.range_max for r in s.ir):
        return "an IR range outside the sensor's"
    lo, hi = scenario.dt_jitter or (scenario.dt, scenario.dt)
    if not 0.5 * lo <= s.dt <= 2.0 * hi:
        return f"dt {s.dt:g} s, the run's is {scenario.dt:g} s"
    ds, dphi = s.odom
    # wheels saturate at max_speed; contacts and odometry noise stay well inside the margin
    if abs(ds) > 3 * body.max_speed * s.dt + 0.05:
        return f"odometry {ds:g} m in one tick"
    if abs(dphi) > 6 * body.max_speed / body.wheel_base * s.dt + 0.05:
        return f"odometry {dphi:g} rad in one tick"
    return None


class Robot:
    def __init__(self, rid: int, scenario: sc.Scenario, bus: Bus, topics: Topics):
        self.id, self.sc, self.bus, self.t = rid, scenario, bus, topics
        self.lockstep = scenario.clock == "lockstep"
        self.vision = scenario.sensing == "vision"
        self.rc = RobotCycle(rid, scenario)
        self.decoder = Decoder(f"robot {rid}")
        self.cond = threading.Condition()
        # the S it follows: only the live supervisor's, valid for this scenario
        self.intake = FormationIntake(self.decoder, scenario.robots)
        self.asked_s = 0.0  # when we last asked a live supervisor for its S
        # robot -> tick -> its broadcast (cycle thread); realtime also keeps arrival times
        self.poses: dict[int, dict[int, m.Pose]] = {}
        self.arrived: dict[tuple[int, int], float] = {}
        self.window = pose_window(scenario)  # broadcasts searched; twice that kept
        self.leader_alive: dict[int, bool] = {}
        # set when this robot ends: its host stops, or `swarm kill` retires it from a host
        self.stopping = threading.Event()
        self.handles: list = []  # what it declared on the (perhaps shared) bus, token first
        self.rx = None  # the ring its sensors come in
        # `swarm kill`: as a crash, the whole process; a host replaces it (agents/host.py)
        self.on_exit = lambda robot: os.kill(os.getpid(), signal.SIGKILL)
        self.leader: int | None = None  # the robot whose broadcast we subscribe to
        self.leader_rx = None  # the ring the leader's broadcasts come in
        self.failure: BaseException | None = None
        self.last_sensors: tuple[float, int] | None = None  # (monotonic time, tick) of the newest
        self.sensor_tick: int | None = None  # the newest tick taken (acted on or integrated)
        self.enc: tuple[float, float] | None = None  # the encoder counts of that tick
        self.tick_candidate: int | None = None  # realtime: an unexpected tick, if the next follows
        self.halted = False  # the watchdog has stopped us; the next sensor message resumes
        self.world_over = False  # the world has said the run is over: silence is expected

    # --- zenoh callbacks (zenoh's threads) -------------------------------------------------
    def on_formation(self, key, payload, attachment):
        with self.cond:
            if self.intake.offer(key, payload) is not None:
                self.cond.notify_all()

    def on_supervisor(self, key, alive):
        with self.cond:
            if self.intake.token(key, alive) is not None:
                self.cond.notify_all()

    def on_control(self, key, payload, attachment):
        msg = self.decoder.decode(m.Control, key, payload)
        if msg is not None and msg.order not in m.CONTROL_ORDERS:
            self.decoder.drop(key, f"unknown order {msg.order!r}")
        elif msg is not None and msg.order == "exit":
            # `swarm kill`: fail as a crashed process does, without any goodbye
            self.on_exit(self)

    def on_event(self, key, payload, attachment):
        e = self.decoder.decode(m.Event, key, payload)
        if e is not None and e.ends_run():
            self.world_over = True

    def on_liveliness(self, key, alive):
        rid = self.t.robot_id_of(key)
        if rid is not None:
            with self.cond:
                self.leader_alive[rid] = alive
                self.cond.notify_all()

    # --- the cycle -------------------------------------------------------------------------
    def formation_for(self, fver: int | None) -> m.FormationMsg | None:
        """The S in force: in lockstep the version the world names, waited for if need be."""
        if fver is None:
            return self.intake.newest()
        return self.intake.at_most(fver)

    def _latest(self, leader: int, newest_tick: int | None) -> m.Pose | None:
        """The newest broadcast of the leader that the radio let through: in lockstep by
        ticks alone (agents.cycle.newest_usable), so that a run repeats; in realtime among the
        last that came, once it has been here as long as the radio's delay of it."""
        q = self.poses.get(leader, {})
        if newest_tick is not None:
            return newest_usable(self.sc, leader, self.id, q, newest_tick)
        now = time.monotonic()
        delayed = self.sc.radio.delay or self.sc.radio.jitter
        for k in sorted(q, reverse=True)[:self.window]:
            if not heard(self.sc, leader, self.id, k):
                continue
            if delayed and now - self.arrived.get((leader, k), now) < latency(
                    self.sc, leader, self.id, k):
                continue
            return q[k]
        return None

    def _take_poses(self) -> None:
        """Drain the leader's ring: each broadcast decoded (strictly) and kept by tick, so
        that a bad sample never reaches the cycle and cannot push a good one out."""
        rx = self.leader_rx
        now_tick = self.last_sensors[1] if self.last_sensors is not None else 0
        while rx is not None and (msg := rx.try_recv()) is not None:
            rid = self.t.robot_id_of(msg.key)
            p = self.decoder.decode(m.Pose, msg.key, msg.payload) if rid != self.id else None
            if p is None or rid is None:
                continue
            if not 0 <= p.tick <= now_tick + POSE_AHEAD:
                # no leader is that far ahead of us: kept, it would push the real ones out
                self.decoder.drop(msg.key, f"broadcast of tick {p.tick} at our tick {now_tick}")
                continue
            q = self.poses.setdefault(rid, {})
            q[p.tick] = p
            if not self.lockstep:
                self.arrived[(rid, p.tick)] = time.monotonic()
            keep = 2 * self.window
            if len(q) > keep:
                newest = max(q)
                for tick in [k for k in q if k <= newest - keep]:
                    del q[tick]
                    self.arrived.pop((rid, tick), None)

    def leader_estimate(self, leader: int, tick: int) -> m.Pose | None:
        """The leader's broadcast to use at this tick."""
        self._take_poses()
        if not self.lockstep:
            return self._latest(leader, None)
        # a follower at tick k uses its leader's broadcast of tick k-1; wait for
        # it, unless the leader is gone, so that a run repeats exactly. It is nearly always
        # here already (the router passes it on before the world's sensors of tick k, on the
        # same link); else poll the ring, which wakes no thread per sample
        deadline = time.monotonic() + LEADER_WAIT
        pause = 1e-4
        while (tick > 0 and tick - 1 not in self.poses.get(leader, ())
               and self.leader_alive.get(leader, True) and not self.stopping.is_set()):
            if time.monotonic() > deadline:
                log.warning("robot %d: no broadcast of robot %d for tick %d after %.1f s; "
                            "using an older one", self.id, leader, tick - 1, LEADER_WAIT)
                break
            time.sleep(pause)
            pause = min(2 * pause, 2e-3)
            self._take_poses()
        return self._latest(leader, tick - 1)

    def cycle(self, s: m.Sensors) -> None:
        self.last_sensors = (time.monotonic(), s.tick)
        if self.halted:
            self.halted = False
            log.warning("robot %d: sensors again at tick %d; moving on", self.id, s.tick)
        with self.cond:
            fver = s.fver if self.lockstep else None  # realtime: the newest S we hold
            # lockstep: the very version the world names, not an older one we happen to
            # hold, else the run would depend on which of the two came first
            deadline = time.monotonic() + LEADER_WAIT
            while (fver is not None and (self.intake.newest_version() or 0) < fver
                   and not self.stopping.is_set()):
                left = deadline - time.monotonic()
                if left <= 0:
                    log.warning("robot %d: no S version %d after %.1f s; using the newest we "
                                "hold", self.id, fver, LEADER_WAIT)
                    break
                self.cond.wait(left)
            form = self.formation_for(fver)
        # a state (and the fixed-point search it carries) only for someone listening: no
        # command depends on it (swarm up --engine inproc leaves it out, same truth)
        self.rc.states = self.pub_state.matched
        team, row = self.rc.begin(s, form)
        self._follow(row[0] if row else None, history=self.lockstep)
        p = self.leader_estimate(row[0], s.tick) if self.rc.needs_leader(row, s) else None
        pose, state, cmd = self.rc.finish(s, team, row, p)
        # pose and state go out batched with the command, which is express and sent last:
        # the world steps once it has every command, and by then the pose is out
        if pose is not None:
            self.pub_pose.put(pose.to_wire())
        if state is not None:
            self.pub_state.put(state.to_wire())
        self.pub_cmd.put(cmd.to_wire())

    def watchdog(self) -> None:
        """Realtime: stop (zero command) once the sensors have been silent SENSOR_TIMEOUT s.
        Lockstep has no such clock: there the world's pause is time standing still."""
        last = self.last_sensors
        if self.lockstep or last is None or self.halted:
            return
        silent = time.monotonic() - last[0]
        if silent >= SENSOR_TIMEOUT:
            self.halted = True
            self.pub_cmd.put(m.Cmd(last[1], 0.0, 0.0).to_wire())
            if not self.world_over:
                log.warning("robot %d: no sensors for %.2f s; stopped", self.id, silent)

    def _follow(self, leader: int | None, history: bool) -> None:
        """Radio mode: subscribe to the broadcast of the robot we follow now, and to no other
        (a new S moves the subscription). With `history` (lockstep, once the run may have
        begun) the new subscription also asks for the leader's cached broadcasts, among them
        the one of the last tick, sent before we subscribed. Only then: zenoh holds back
        live samples until that query is answered, which a busy router can make slow."""
        if self.vision or leader == self.leader:
            return
        if self.leader_rx is not None:
            self.leader_rx.undeclare()
            self.leader_rx = None
        if leader:
            # a ring, drained by the cycle: large, so that a flood of bad samples on the
            # leader's key cannot push out a good broadcast within one tick
            self.leader_rx = self.bus.channel(self.t.pose(leader), keep="newest", size=1024,
                                              history=self.window if history else 0)
        self.leader = leader

    def _sensors(self, msg) -> m.Sensors | None:
        """A sensor sample decoded and plausible for this body and run, else None (counted):
        anyone on a plain bus can publish on our key, and one absurd odometry increment
        would be in our dead reckoning for good, one far-future tick would shut out the
        world's (its command would be refused, and our broadcast with it)."""
        s = self.decoder.decode(m.Sensors, msg.key, msg.payload)
        if s is None:
            return None
        first = self.sensor_tick is None
        why = sensors_fault(s, self.rc.body, self.sc) or self._tick_fault(s.tick)
        if why is not None:
            if not (first and self.tick_candidate == s.tick):  # the first waits for the next
                self.decoder.drop(msg.key, f"implausible sensors: {why}")
            return None
        if s.enc is not None:
            if self.enc is not None and not first and s.tick > self.sensor_tick + 1:
                self.lost_samples(s)
            self.enc = s.enc
        self.sensor_tick = s.tick
        return s

    def lost_samples(self, s: m.Sensors) -> None:
        """Realtime: sensor samples that never came (a link cut, a router restarted, one the
        router dropped). Their encoder increments would be lost from dead reckoning for
        good, and a heading off by a degree puts the robot metres off after a few hundred;
        the encoder counts tell how far it went and turned meanwhile (one arc)."""
        ds = s.enc[0] - self.enc[0] - s.odom[0]
        dphi = s.enc[1] - self.enc[1] - s.odom[1]
        self.rc.dr.update(ds, dphi)

    def _tick_fault(self, tick: int) -> str | None:
        """Why this tick cannot be the world's next. Ticks go up, a little at a time. In
        lockstep the world waits for us from its first tick, so the first we see is near 0;
        in realtime (we may join a running world, or a new one may start at 0) a tick off
        that course is taken once the next sample follows it: junk repeating one tick, or
        scattering them, never does."""
        last = self.sensor_tick
        if last is not None and last < tick <= last + TICKS_AHEAD:
            return None
        if self.lockstep:
            if last is None and 0 <= tick <= TICKS_AHEAD:
                return None
            return f"tick {tick} after tick {last}"
        c, self.tick_candidate = self.tick_candidate, tick
        if c is not None and c < tick <= c + FOLLOWS:
            return None
        return f"tick {tick} after tick {last} (taken if the next follows it)"

    def take(self, msg) -> None:
        """One sample off our sensors ring: a cycle in lockstep; in realtime a cycle on the
        newest reading queued, the encoders of every one integrated (odometry comes as
        increments, and one skipped is drift for good)."""
        s = self._sensors(msg)
        if not self.lockstep:
            while (newer := self.rx.try_recv()) is not None:
                s_new = self._sensors(newer)
                if s_new is not None:
                    if s is not None:
                        self.rc.dr.update(*s.odom)
                    s = s_new
        if s is not None and not self.stopping.is_set():
            self.cycle(s)

    def declare(self) -> None:
        """Publishers, subscriptions, the first S, whom we follow, then our token: after it
        the world may count on us. Everything declared is kept in `handles`."""
        t, bus, own = self.t, self.bus, self.handles.append
        block = self.lockstep
        self.pub_cmd = bus.publisher(t.cmd(self.id), block=block, express=True)
        own(self.pub_cmd)
        if not self.vision:
            self.pub_pose = bus.publisher(t.pose(self.id), block=block,
                                          cache=self.window if self.lockstep else 0)
            own(self.pub_pose)
        self.pub_state = bus.publisher(t.state(self.id), block=block)
        own(self.pub_state)
        # the supervisor's token names its epoch: first, so that its S is taken on arrival
        own(bus.watch_liveliness(t.alive_role("supervisor"), self.on_supervisor))
        own(bus.subscribe(t.formation, self.on_formation))
        own(bus.subscribe(t.control(self.id), self.on_control))
        if not self.lockstep:
            own(bus.subscribe(t.event, self.on_event))
        if not self.vision:
            own(bus.watch_liveliness(t.alive_role("robot"), self.on_liveliness))
        # a ring, never a FIFO: anyone can flood our sensors key, and a full FIFO stalls
        # zenoh's receive task, keep-alives included, until our lease runs out (measured
        # under the fuzz test while a BLOCK put waited). A lockstep tick's one sample is
        # never among the oldest 4096.
        # realtime: deep enough to hold a stall of seconds (their odometry is integrated)
        self.rx = bus.channel(t.sensors(self.id), keep="newest",
                              size=4096 if self.lockstep else 256)
        own(self.rx)
        self._fetch_formation()
        if self.lockstep:  # the world waits for our token: first know whom we follow
            deadline = time.monotonic() + START_WAIT
            self.asked_s = time.monotonic()
            while not self.stopping.is_set() and time.monotonic() < deadline:
                with self.cond:
                    if self.intake.newest() is not None:
                        break
                    self.cond.wait(0.1)
                self._ask_new_supervisor()
        with self.cond:
            form = self.formation_for(None)
        found = form.row_of(self.id) if form is not None else None
        # subscribe now, before the world starts ticking: nothing to fetch from a cache
        self._follow(found[1][0] if found else None, history=False)
        self.handles.insert(0, bus.token(t.alive("robot", self.id)))

    def retire(self) -> None:
        """End this robot alone, as a crash looks from outside: its token first, then
        everything else it declared; the session and the host's other robots go on."""
        self.stopping.set()
        with self.cond:
            self.cond.notify_all()
        handles, self.handles = self.handles, []
        if self.leader_rx is not None:
            handles.append(self.leader_rx)
            self.leader_rx = None
        for h in handles:
            h.undeclare()

    def _ask_new_supervisor(self) -> None:
        """A live supervisor we hold no S of (its S went out before we heard its token, or
        was pushed out by junk): ask it, once a second at most."""
        now = time.monotonic()
        with self.cond:
            ask = self.intake.wants_query() and now - self.asked_s >= 1.0
        if ask:
            self.asked_s = now
            self._fetch_formation()

    def closing_stats(self) -> None:
        """What was dropped, on stderr (the launcher's terminal), if anything was."""
        bad = self.decoder.bad
        if bad:
            log.warning("robot %d: dropped %d bad samples: %s", self.id, sum(bad.values()),
                        ", ".join(f"{k}: {n}" for k, n in sorted(bad.items())))

    def _fetch_formation(self) -> None:
        """Late starters ask the supervisor for the S in force instead of waiting for the next."""
        try:
            for reply in self.bus.query(self.t.query_formation, timeout=2.0):
                if reply:  # empty: the supervisor has no S yet (it comes by subscription)
                    self.on_formation(self.t.formation, reply, None)
        except BusError:
            pass  # no supervisor yet: the first S arrives by subscription


