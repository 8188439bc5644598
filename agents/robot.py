"""The robot process: one robot, seeing only what a real robot would see.

It hears its sensors from the world, its leader's pose broadcast (radio mode) or its
leader's distance and bearing (vision mode, from the world's simulated camera), and the
formation matrix from the supervisor. It never reads truth. Each sensor message is one
cycle: dead reckoning, the controller, then the command, its own pose broadcast and its
behaviour variables.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import threading
import time
from collections import deque

import numpy as np

from agents.controller import Controller, Inputs
from agents.params import for_platform
from swarm import messages as m
from swarm import scenario as sc
from swarm.bodies import body
from swarm.bus import Bus, BusError
from swarm.decoding import Decoder
from swarm.topics import Topics

log = logging.getLogger("swarm.robot")
LEADER_WAIT = 0.5  # s, lockstep: longest wait for the leader's broadcast of the last tick
FIXED_POINTS_EVERY = 5  # cycles between two fixed-point searches (10 Hz at 20 ms)


class DeadReckoning:
    """Pose from odometry alone, from the known start pose (Sect. 5.2)."""

    def __init__(self, x: float, y: float, phi: float):
        self.x, self.y, self.phi = x, y, phi

    def update(self, ds: float, dphi: float) -> None:
        mid = self.phi + dphi / 2
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.phi = math.pi - (math.pi - (self.phi + dphi)) % (2 * math.pi)


class Robot:
    def __init__(self, rid: int, scenario: sc.Scenario, bus: Bus, topics: Topics):
        self.id, self.sc, self.bus, self.t = rid, scenario, bus, topics
        self.body = body(scenario.robot)
        self.lockstep = scenario.clock == "lockstep"
        self.vision = scenario.sensing == "vision"
        self.ctl = Controller(self._params(scenario.dt), self.body,
                              np.random.default_rng([scenario.seed, rid]))
        x, y, phi = scenario.initial_poses()[rid]
        self.dr = DeadReckoning(x, y, phi)
        self.decoder = Decoder(f"robot {rid}")
        self.cond = threading.Condition()
        self.formations: dict[int, m.FormationMsg] = {}
        self.leader_poses: dict[int, deque] = {}
        self.leader_alive: dict[int, bool] = {}
        self.sensors: deque = deque()
        self.stopping = threading.Event()
        self.fp_count = 0
        self.ctl_dt = scenario.dt
        self.heard: int | None = None  # realtime: the robot whose broadcast we subscribe to
        self.heard_sub = None

    def _params(self, dt: float):
        return for_platform(self.sc.robot, round(dt, 6), **self.sc.params)

    # --- zenoh callbacks (zenoh's threads) -------------------------------------------------
    def on_sensors(self, key, payload, attachment):
        msg = self.decoder.decode(m.Sensors, key, payload)
        if msg is not None:
            with self.cond:
                self.sensors.append(msg)
                self.cond.notify_all()

    def on_pose(self, key, payload, attachment):
        """Keep the raw broadcast; it is decoded only if it is used (most never are)."""
        rid = self.t.robot_id_of(key)
        if rid is not None and rid != self.id:
            with self.cond:
                q = self.leader_poses.get(rid)
                if q is None:
                    q = self.leader_poses[rid] = deque(maxlen=8)
                q.append(bytes(payload))
                self.cond.notify_all()

    def on_formation(self, key, payload, attachment):
        msg = self.decoder.decode(m.FormationMsg, key, payload)
        if msg is not None:
            with self.cond:
                if not self.formations or msg.version > max(self.formations):
                    self.formations[msg.version] = msg
                    for v in sorted(self.formations)[:-16]:
                        del self.formations[v]
                self.cond.notify_all()

    def on_control(self, key, payload, attachment):
        msg = self.decoder.decode(m.Control, key, payload)
        if msg is not None and msg.order == "exit":
            # `swarm kill`: fail as a crashed process does, without any goodbye
            os.kill(os.getpid(), signal.SIGKILL)

    def on_liveliness(self, key, alive):
        rid = self.t.robot_id_of(key)
        if rid is not None:
            with self.cond:
                self.leader_alive[rid] = alive
                self.cond.notify_all()

    # --- the cycle -------------------------------------------------------------------------
    def formation_for(self, fver: int | None) -> m.FormationMsg | None:
        """The S in force: in lockstep the version the world names, waited for if need be."""
        if not self.formations:
            return None
        if fver is None:
            return self.formations[max(self.formations)]
        ok = [v for v in self.formations if v <= fver]
        return self.formations[max(ok)] if ok else None

    def _heard(self, leader: int, raw: bytes) -> m.Pose | None:
        """Decode a broadcast, applying the radio model: a lost one was never heard."""
        p = self.decoder.decode(m.Pose, self.t.pose(leader), raw)
        if p is None or (self.sc.radio.loss > 0 and
                         _u01(self.sc.seed, leader, self.id, p.tick) < self.sc.radio.loss):
            return None
        return p

    def _latest(self, leader: int, newest_tick: int | None) -> m.Pose | None:
        for raw in reversed(self.leader_poses.get(leader, ())):
            p = self._heard(leader, raw)
            if p is not None and (newest_tick is None or p.tick <= newest_tick):
                return p
        return None

    def leader_estimate(self, leader: int, tick: int) -> m.Pose | None:
        """The leader's broadcast to use at this tick (called with the lock held)."""
        if not self.lockstep:
            return self._latest(leader, None)
        # a follower at tick k uses its leader's broadcast of tick k-1 (DESIGN.md); wait for
        # it, unless the leader is gone, so that a run repeats exactly
        deadline = time.monotonic() + LEADER_WAIT
        while tick > 0 and self.leader_alive.get(leader, True) and not self.stopping.is_set():
            q = self.leader_poses.get(leader, ())
            if any(_tick_of(raw) == tick - 1 for raw in q):
                break
            left = deadline - time.monotonic()
            if left <= 0:
                break
            self.cond.wait(left)
        return self._latest(leader, tick - 1)

    def cycle(self, s: m.Sensors) -> None:
        with self.cond:
            form = self.formation_for(s.fver)
            while form is None and s.fver is not None and not self.stopping.is_set():
                if not self.cond.wait(2.0):
                    break
                form = self.formation_for(s.fver)
        if abs(s.dt - self.ctl_dt) > 1e-9:  # a jittering cycle: rates follow dt (App. B)
            self.ctl.params, self.ctl_dt = self._params(s.dt), s.dt
        # encoders are always integrated, but in vision mode only a lead robot heading for a
        # target uses the result: followers there have no dead reckoning (Sect. 5.3)
        self.dr.update(*s.odom)
        row = target = leader = v_ref = None
        team = None
        if form is not None:
            found = form.row_of(self.id)
            if found:
                team, row = found
        self._listen_to(row[0] if row else None)
        phi = 0.0 if self.vision else self.dr.phi
        if row is not None and not s.halt:
            if row[0] == 0:
                if team["target"] is not None:
                    tx, ty = team["target"]
                    target = (math.hypot(tx - self.dr.x, ty - self.dr.y),
                              math.atan2(ty - self.dr.y, tx - self.dr.x))
                    phi = self.dr.phi
            elif self.vision:
                if s.vision is not None:
                    leader = (s.vision[0], s.vision[1])  # own frame: phi = 0, psi = bearing
            else:
                with self.cond:
                    p = self.leader_estimate(row[0], s.tick)
                age = s.t - p.t if p is not None else math.inf
                if age <= self.ctl.params.leader_timeout + 1e-9:
                    # extrapolate the leader's broadcast to now along its heading
                    px = p.x + p.speed * age * math.cos(p.phi)
                    py = p.y + p.speed * age * math.sin(p.phi)
                    leader = (math.hypot(px - self.dr.x, py - self.dr.y),
                              math.atan2(py - self.dr.y, px - self.dr.x))
                    v_ref = p.speed
        self.fp_count += 1
        out = self.ctl.step(Inputs(phi, s.ir, s.dt, None if s.halt else row, leader, v_ref, target),
                            fixed_points=self.fp_count % FIXED_POINTS_EVERY == 1)
        if not self.vision:
            self.pub_pose.put(m.Pose(s.tick, s.t, self.dr.x, self.dr.y, self.dr.phi,
                                     out.speed).to_wire())
        self.pub_state.put(m.State(
            s.tick, s.t, phi, out.speed, out.omega, "stopped" if s.halt else out.mode,
            row[0] if row else -1, out.obstacle, out.u_obs, out.v_des, out.attractors,
            out.repellers, out.psi, out.l).to_wire())
        # last: the world steps once it has every command, and by then the pose is out
        self.pub_cmd.put(m.Cmd(s.tick, out.speed, out.omega).to_wire())

    def run(self) -> int:
        t, bus = self.t, self.bus
        block = self.lockstep
        self.pub_cmd = bus.publisher(t.cmd(self.id), block=block, express=True)
        self.pub_pose = bus.publisher(t.pose(self.id), block=block, express=True)
        self.pub_state = bus.publisher(t.state(self.id), block=block)
        bus.subscribe(t.formation, self.on_formation)
        bus.subscribe(t.control(self.id), self.on_control)
        self._follow_leaders()
        bus.subscribe(t.sensors(self.id), self.on_sensors)
        self._fetch_formation()
        bus.token(t.alive("robot", self.id))
        while not self.stopping.is_set():
            with self.cond:
                if not self.sensors:
                    self.cond.wait(0.5)
                if not self.sensors:
                    continue
                s = self.sensors.popleft()
                if not self.lockstep:  # realtime: act on the newest reading only
                    while self.sensors:
                        s = self.sensors.popleft()
            self.cycle(s)
        return 0

    def _follow_leaders(self) -> None:
        """Radio mode: hear only the broadcast of the robot we follow. In lockstep we listen
        to our whole team (keeping only our leader's samples) because a new leader named by
        a new S broadcast its pose of the last tick before we could subscribe to it; in
        realtime we subscribe to the leader alone and move when S names another."""
        if self.vision:
            return
        self.bus.watch_liveliness(self.t.alive_role("robot"), self.on_liveliness)
        if self.lockstep:
            team = set(self.sc.teams[self.sc.team_of(self.id)].robots) - {self.id}
            for rid in sorted(team):
                self.bus.subscribe(self.t.pose(rid), self.on_pose)

    def _listen_to(self, leader: int | None) -> None:
        """Realtime: move the pose subscription to the current leader (main thread)."""
        if self.vision or self.lockstep or leader == self.heard:
            return
        if self.heard_sub is not None:
            self.heard_sub.undeclare()
            self.heard_sub = None
        if leader:
            self.heard_sub = self.bus.subscribe(self.t.pose(leader), self.on_pose)
        self.heard = leader

    def _fetch_formation(self) -> None:
        """Late starters ask the supervisor for the S in force instead of waiting for the next."""
        try:
            for reply in self.bus.query(self.t.query_formation, timeout=2.0):
                self.on_formation(self.t.formation, reply, None)
        except BusError:
            pass  # no supervisor yet: the first S arrives by subscription


def _tick_of(raw: bytes) -> int | None:
    try:
        d = m.unpack(raw)
        return d.get("tick") if isinstance(d, dict) else None
    except m.DecodeError:
        return None


def _u01(*keys: int) -> float:
    """A uniform number in [0, 1) fixed by the keys (splitmix64): the radio's loss of one
    broadcast on one link depends on nothing else, so a lossy lockstep run repeats."""
    x = 0x9E3779B97F4A7C15
    for k in keys:
        x = (x ^ (k & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 31
        x = (x * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 29
    return (x >> 11) / float(1 << 53)


def main(args) -> int:
    from swarm.launch import scenario_from_args

    scenario = scenario_from_args(args)
    if args.id not in scenario.robots:
        raise sc.ScenarioError(f"--id: robot {args.id} is not in the scenario (robots: "
                               f"{', '.join(map(str, scenario.robots))})")
    topics = Topics(args.prefix)
    try:
        with Bus(args.connect) as bus:
            robot = Robot(args.id, scenario, bus, topics)

            def stop(*_):
                robot.stopping.set()

            signal.signal(signal.SIGTERM, stop)
            signal.signal(signal.SIGINT, stop)
            return robot.run()
    except BusError as e:
        print(f"swarm robot {args.id}: {e}", file=sys.stderr)
        return 1
