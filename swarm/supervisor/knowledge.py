"""What the supervisor knows of where the robots are: the poses it plans from.

No deployment has the world's truth, so planning (the re-plans, the slot matching after
them and after a switch, the stall swaps: swarm/supervisor/planning.py) reads poses from a
named source, the scenario's `pose_source`:

- `reported` (the default in radio mode): the robots' own pose broadcasts, their dead
  reckoning, drift included, as the Kheperas of the paper broadcast theirs;
- `tracker` (the default in vision mode, where robots broadcast no pose): an overhead
  tracker, the world's truth of `tracker.latency` s ago with Gaussian noise on each
  coordinate and on the heading, drawn by (seed, robot, tick) as the radio's loss is, so a
  lockstep run repeats.

The world's truth (swarm/supervisor/truth.py) stays the clock both go by, its tick and time,
and what the status reply, the recording and the views show; never where a robot is for a
decision. Both sources answer as truth.py's TruthView does (`latest`, `before`), lockstep
ones by tick alone: `reported` waits (bounded) for every live robot's broadcast of the tick
the world's newest truth names, which the robot sent before its command of that tick, so a
re-plan sees the same poses whichever sample came first.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm import messages as m
from swarm.draws import normal
from swarm.scenario import Scenario
from swarm.supervisor.truth import TruthView

if TYPE_CHECKING:
    from swarm.bus import Bus
    from swarm.decoding import Decoder
    from swarm.topics import Topics

log = logging.getLogger("swarm.supervisor")
KEEP = 64  # ticks of broadcasts kept (as truth.py keeps truths)
WAIT = 5.0  # s a lockstep question waits for a live robot's broadcast of the tick
AHEAD = 64  # a broadcast further than this ahead of the world's newest truth is junk
TRACKER_KEY = 0x747261636B  # "track": keeps the tracker's draws apart from the radio's


def tracked(robots: dict[int, tuple], tick: int, seed: int, noise: float,
            heading_noise: float) -> dict[int, tuple]:
    """The tracker's reading of the true poses (x, y, phi, speed) of one tick: each
    coordinate off by N(0, noise^2), the heading by N(0, heading_noise^2), fixed by (seed,
    robot, tick)."""
    out = {}
    for rid, (x, y, phi, v) in robots.items():
        if noise:
            x += noise * normal(seed, TRACKER_KEY, rid, tick, 0)
            y += noise * normal(seed, TRACKER_KEY, rid, tick, 1)
        if heading_noise:
            phi = math.remainder(phi + heading_noise * normal(seed, TRACKER_KEY, rid, tick, 2),
                                 2 * math.pi)
        out[rid] = (x, y, phi, v)
    return out


class Tracker:
    """An overhead tracker: the truth of `latency` s before the newest, with noise."""

    name = "tracker"

    def __init__(self, scenario: Scenario, truth: TruthView):
        self.truth, self.seed = truth, scenario.seed
        self.noise, self.heading_noise = scenario.tracker_noise, scenario.tracker.heading_noise
        self.latency = scenario.tracker.latency
        shortest = scenario.dt_jitter[0] if scenario.dt_jitter else scenario.dt
        truth.keep = max(truth.keep, math.ceil(self.latency / shortest) + 2)

    def attach(self, bus: Bus, topics: Topics, subscribe: bool = True) -> None:
        """Nothing to hear beyond the truth the supervisor takes anyway."""

    def hear(self, rid: int, pose: m.Pose) -> None:
        """A robot's broadcast: no tracker listens to them."""

    def hear_all(self, poses) -> None:
        """A tick's broadcasts: neither."""

    def seen(self, tick: int | None) -> dict[int, tuple]:
        """What the tracker reports when the world's newest truth is of `tick`: the truth of
        the newest tick at least `latency` older, with its noise; nothing before it has one."""
        # a copy: zenoh's thread adds truths as we look (realtime)
        recent = sorted(list(self.truth.recent.items()), reverse=True)
        newest = next((msg for k, msg in recent if k == tick), None)
        if newest is None:
            return {}
        due = newest.t - self.latency + 1e-9
        for k, msg in recent:
            if k <= tick and msg.t <= due:
                return tracked(msg.robots, k, self.seed, self.noise, self.heading_noise)
        return {}

    def latest(self) -> tuple[float, dict[int, tuple]]:
        return self.truth.t, self.seen(self.truth.course.last)

    def before(self, tick: int, wait: float = WAIT) -> tuple[float, dict[int, tuple]] | None:
        held = self.truth.before(tick, wait)
        return None if held is None else (held[0], self.seen(tick - 1))


class Reported:
    """The robots' own pose broadcasts (`swarm/robot/{id}/pose`): dead reckoning."""

    name = "reported"

    def __init__(self, scenario: Scenario, truth: TruthView, live: Callable[[], set[int]],
                 decoder: Decoder | None = None):
        self.truth, self.live, self.decoder = truth, live, decoder
        self.ids = frozenset(scenario.robots)
        self.lockstep = scenario.clock == "lockstep"
        self.cond = threading.Condition()
        self.newest: dict[int, m.Pose] = {}
        self.by_tick: dict[int, dict[int, m.Pose]] = {}
        self.topics: Topics | None = None

    def attach(self, bus: Bus, topics: Topics, subscribe: bool = True) -> None:
        """Hear every robot's broadcasts: a subscriber of our own, or (`subscribe` False,
        when recording) `on_sample` called by the writer on each it takes (intake.py)."""
        self.topics = topics
        if subscribe:
            bus.subscribe(topics.all_pose, self.on_sample)

    def on_sample(self, key: str, payload: bytes, attachment=None) -> None:
        rid = self.topics.robot_id_of(key) if self.topics is not None else None
        p = self.decoder.decode(m.Pose, key, payload) if self.decoder is not None else \
            m.Pose.from_wire(payload)
        if p is None or rid is None:
            return
        last = self.truth.course.last
        if rid not in self.ids or p.tick < 0 or p.tick > (last or 0) + AHEAD:
            if self.decoder is not None:
                self.decoder.drop(key, f"pose broadcast of tick {p.tick} (robot {rid}, truth "
                                       f"at tick {last})")
            return
        self.hear(rid, p)

    def hear(self, rid: int, pose: m.Pose) -> None:
        """Robot rid's broadcast (zenoh's callback)."""
        self.hear_all(((rid, pose),))

    def hear_all(self, poses) -> None:
        """Broadcasts, (robot, pose) each, under one lock (the one-process engine's tick)."""
        newest, by_tick = self.newest, self.by_tick
        with self.cond:
            for rid, pose in poses:
                old = newest.get(rid)
                if old is None or pose.tick >= old.tick:
                    newest[rid] = pose
                if self.lockstep:
                    at = by_tick.get(pose.tick)
                    if at is None:
                        at = by_tick[pose.tick] = {}
                        by_tick.pop(pose.tick - KEEP, None)
                    at[rid] = pose
            self.cond.notify_all()

    def at(self, tick: int | None, wait: float = WAIT) -> dict[int, tuple]:
        """Lockstep: every live robot's broadcast of `tick`, waited for (bounded); a robot
        whose broadcast never comes is taken at its newest before it."""
        if tick is None:
            return {}
        deadline = time.monotonic() + wait
        with self.cond:
            while True:
                have = self.by_tick.get(tick, {})
                missing = (self.live() & self.ids) - set(have)
                left = deadline - time.monotonic()
                if not missing or left <= 0:
                    break
                self.cond.wait(left)
            if missing:
                log.warning("supervisor: no pose broadcast of robot(s) %s for tick %d; planning "
                            "from older ones", ", ".join(map(str, sorted(missing))), tick)
            out = {rid: _pose(p) for rid, p in have.items()}
            for rid in missing:
                older = [at[rid] for k, at in self.by_tick.items() if k < tick and rid in at]
                if older:
                    out[rid] = _pose(max(older, key=lambda p: p.tick))
        return out

    def latest(self) -> tuple[float, dict[int, tuple]]:
        if self.lockstep:
            return self.truth.t, self.at(self.truth.course.last)
        with self.cond:
            return self.truth.t, {rid: _pose(p) for rid, p in self.newest.items()}

    def before(self, tick: int, wait: float = WAIT) -> tuple[float, dict[int, tuple]] | None:
        held = self.truth.before(tick, wait)
        return None if held is None else (held[0], self.at(tick - 1, wait))


def _pose(p: m.Pose) -> tuple[float, float, float, float]:
    return (p.x, p.y, p.phi, p.speed)


def source(scenario: Scenario, truth: TruthView, live: Callable[[], set[int]],
           decoder: Decoder | None = None) -> Reported | Tracker:
    """The scenario's pose source (`Scenario.poses_from`)."""
    if scenario.poses_from == "tracker":
        return Tracker(scenario, truth)
    return Reported(scenario, truth, live, decoder)
