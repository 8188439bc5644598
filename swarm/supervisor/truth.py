"""The world's truth as the supervisor holds it: the newest poses and simulated time, the last
truths by tick, and which ticks can be the world's.

It is the supervisor's clock (the tick and simulated time of the newest truth) and what the
status reply shows; planning reads the poses of the scenario's `pose_source` instead
(swarm/supervisor/knowledge.py), which go by this clock: the overhead tracker reads these
truths late and with noise, the robots' broadcasts are matched to its ticks.
"""

from __future__ import annotations

import logging
import time

from swarm import messages as m
from swarm.scenario import Scenario
from swarm.tick_course import TickCourse

log = logging.getLogger("swarm.supervisor")
KEEP = 64  # truths kept by tick, for a stall check that names the tick it was asked at


class TruthView:
    def __init__(self, scenario: Scenario):
        self.robot_ids = frozenset(scenario.robots)
        self.course = TickCourse(scenario.clock == "lockstep")  # .last: the last taken
        self.poses: dict[int, tuple] = {}
        self.t = 0.0
        self.recent: dict[int, m.Truth] = {}
        self.keep = KEEP  # truths kept; a tracker with a latency may ask for more

    def fits(self, msg: m.Truth) -> bool:
        """Whether a truth sample can be the world's: robots of the scenario, and a tick a
        little after the last one. Junk with a far-future time would run the scenario's
        events at once, and shut out the world's. The first tick, or one off that course
        (we joined a running world, or a new one started at 0), is taken once the next
        sample follows it; in lockstep a first tick near 0 at once (a kill at the start
        re-plans from it)."""
        return set(msg.robots) <= self.robot_ids and self.course.fits(msg.tick)

    def take(self, msg: m.Truth) -> None:
        """The world's truth of a tick. No lock (zenoh's callback thread): one assignment
        each, and a re-plan holding the lock may be publishing, which must not wait on it."""
        self.poses, self.t = msg.robots, msg.t
        self.course.take(msg.tick)
        self.recent[msg.tick] = msg
        self.recent.pop(msg.tick - self.keep, None)

    def latest(self) -> tuple[float, dict[int, tuple]]:
        return self.t, self.poses

    def before(self, tick: int, wait: float = 5.0) -> tuple[float, dict[int, tuple]] | None:
        """The time and poses of tick - 1, which the world published before asking: its
        callback may run on another of zenoh's threads than the query's, so wait for it
        (bounded)."""
        deadline = time.monotonic() + wait
        while (got := self.recent.get(tick - 1)) is None and time.monotonic() < deadline:
            time.sleep(0.0005)
        if got is None:
            log.warning("supervisor: no truth of tick %d for the stall check", tick - 1)
            return None
        return got.t, got.robots
