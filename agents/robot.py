"""The robot process: one robot, seeing only what a real robot would see.

It hears its sensors from the world, its leader's pose broadcast (radio mode) or its
leader's distance and bearing (vision mode, from the world's simulated camera), and the
formation matrix from the supervisor. It never reads truth. Each sensor message is one
cycle: dead reckoning, the controller, then the command, its own pose broadcast and its
behaviour variables.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from collections import deque

from agents.cycle import POSE_WINDOW, RobotCycle, heard
from swarm import messages as m
from swarm import scenario as sc
from swarm.bus import Bus, BusError
from swarm.decoding import Decoder
from swarm.topics import Topics

log = logging.getLogger("swarm.robot")
BUS_OPTIONS: dict = {}  # how a robot opens its session (tools/bench_floor measures the same)
LEADER_WAIT = 0.5  # s, lockstep: longest wait for the leader's broadcast of the last tick


class Robot:
    def __init__(self, rid: int, scenario: sc.Scenario, bus: Bus, topics: Topics):
        self.id, self.sc, self.bus, self.t = rid, scenario, bus, topics
        self.lockstep = scenario.clock == "lockstep"
        self.vision = scenario.sensing == "vision"
        self.rc = RobotCycle(rid, scenario)
        self.decoder = Decoder(f"robot {rid}")
        self.cond = threading.Condition()
        self.formations: dict[int, m.FormationMsg] = {}
        self.leader_poses: dict[int, deque] = {}
        self.leader_alive: dict[int, bool] = {}
        self.sensors: deque = deque()
        self.stopping = threading.Event()
        self.heard: int | None = None  # realtime: the robot whose broadcast we subscribe to
        self.heard_sub = None

    # --- zenoh callbacks (zenoh's threads) -------------------------------------------------
    def on_sensors(self, key, payload, attachment):
        msg = self.decoder.decode(m.Sensors, key, payload)
        if msg is not None:
            with self.cond:
                self.sensors.append(msg)
                self.cond.notify_all()

    def on_pose(self, key, payload, attachment):
        """A broadcast, decoded (strictly) as it comes: a bad sample is dropped and counted,
        and never pushes a good one out of the window."""
        rid = self.t.robot_id_of(key)
        if rid is None or rid == self.id:
            return
        p = self.decoder.decode(m.Pose, key, payload)
        if p is None:
            return
        with self.cond:
            q = self.leader_poses.get(rid)
            if q is None:
                q = self.leader_poses[rid] = deque(maxlen=POSE_WINDOW)
            q.append(p)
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

    def _latest(self, leader: int, newest_tick: int | None) -> m.Pose | None:
        for p in reversed(self.leader_poses.get(leader, ())):
            if (newest_tick is None or p.tick <= newest_tick) and heard(self.sc, leader, self.id,
                                                                         p.tick):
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
            if any(p.tick == tick - 1 for p in q):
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
        team, row = self.rc.begin(s, form)
        self._listen_to(row[0] if row else None)
        p = None
        if self.rc.needs_leader(row, s):
            with self.cond:
                p = self.leader_estimate(row[0], s.tick)
        pose, state, cmd = self.rc.finish(s, team, row, p)
        if pose is not None:
            self.pub_pose.put(pose.to_wire())
        self.pub_state.put(state.to_wire())
        # last: the world steps once it has every command, and by then the pose is out
        self.pub_cmd.put(cmd.to_wire())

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


def main(args) -> int:
    from swarm.launch import scenario_from_args

    scenario = scenario_from_args(args)
    if args.id not in scenario.robots:
        raise sc.ScenarioError(f"--id: robot {args.id} is not in the scenario (robots: "
                               f"{', '.join(map(str, scenario.robots))})")
    topics = Topics(args.prefix)
    try:
        with Bus(args.connect, **BUS_OPTIONS) as bus:
            robot = Robot(args.id, scenario, bus, topics)

            def stop(*_):
                robot.stopping.set()

            signal.signal(signal.SIGTERM, stop)
            signal.signal(signal.SIGINT, stop)
            return robot.run()
    except BusError as e:
        print(f"swarm robot {args.id}: {e}", file=sys.stderr)
        return 1
