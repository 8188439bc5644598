"""Planning S: re-plans when robots come and go (`--on-failure`, swarm/supervisor/replan.py),
slot assignment at the start and after a re-plan, and stall swaps (swarm/assign.py).

It plans from the poses of a PoseSource, the scenario's `pose_source`
(swarm/supervisor/knowledge.py): the robots' broadcasts or an overhead tracker, never the
world's truth. The start assignment plans from the scenario's start poses, which every
robot's dead reckoning starts from too. Each `assignment` event names its poses (`poses`:
the source, or "start").
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Protocol

from swarm import formation as fm
from swarm.scenario import Scenario
from swarm.supervisor.authority import Authority
from swarm.supervisor.presence import Presence


class PoseSource(Protocol):
    name: str  # "reported", "tracker" (the scenario's pose_source)

    def latest(self) -> tuple[float, dict[int, tuple]]:
        """The simulated time and every robot's (x, y, phi, speed), newest known."""

    def before(self, tick: int) -> tuple[float, dict[int, tuple]] | None:
        """Those of tick - 1 (a lockstep check names the tick it is asked at); None if
        they never came."""


class Planning:
    def __init__(self, scenario: Scenario, on_failure: str, lock: threading.RLock,
                 event: Callable[..., None], authority: Authority, presence: Presence,
                 poses: PoseSource):
        self.sc, self.on_failure, self.lock, self.event = scenario, on_failure, lock, event
        self.authority, self.presence, self.poses = authority, presence, poses
        self.stall_watch = None  # swarm.assign.StallWatch once a check runs (assign = auto)
        self.next_stall = 0.0  # realtime: sim time of the next stall check

    def replan(self, why: str) -> bool:
        """Re-plan every team for the robots alive now; publish if anything changed."""
        if self.on_failure == "keep" or self.presence.run_over:
            return False
        a = self.authority
        changed = False
        with self.lock:
            for k, design in enumerate(a.design):
                cur = a.teams[k] or design
                members = set(design.rows)
                active = self.presence.alive & members
                if active == set(cur.rows) & active and set(cur.rows) <= active:
                    continue  # nobody of this team came or went
                from swarm.supervisor import replan  # realtime: imported in the background (run())

                if active == members and self._lead_in_place(cur, design):
                    # the whole team is back (after a router restart every token goes and
                    # returns, in any order): its S as designed, not a patched one
                    new = design
                elif self.on_failure == "reassign":
                    new = replan.reassign(cur, design.slots(), active)
                else:
                    new = replan.reshape(cur, active, self.poses.latest()[1])
                new = self.assign_replanned(k, new)
                a.teams[k] = new
                changed = True
            if changed:
                a.publish(why)
        return changed

    def _lead_in_place(self, cur: fm.Formation, design: fm.Formation) -> bool:
        """Whether the design's lead robot can lead again: it leads now, or it stands within
        a row's distance of the robot leading now. A lead robot frozen for 10 s comes back
        4 m behind its team; made lead again, the whole team turned back for it (16 s to
        form again where fitting it in behind took a few)."""
        if cur.lead == design.lead:
            return True
        poses = self.poses.latest()[1]
        a, b = poses.get(design.lead), poses.get(cur.lead)
        if a is None or b is None:
            return True
        reach = max((r.l for r in design.rows.values() if r.leader != 0), default=1.0)
        return math.hypot(a[0] - b[0], a[1] - b[1]) <= reach

    def assign_start(self) -> None:
        """`assign = "auto"`: followers take the slots nearest where the scenario starts them
        (a function of the scenario, so every run of it starts alike)."""
        if self.sc.assign != "auto":
            return
        from swarm import assign

        a = self.authority
        for k, (f, got) in enumerate(assign.start_formations(self.sc)):
            if got is not None:
                a.teams[k] = a.design[k] = f
                self.event("assignment", None, **assign.event_info(k, got, "start"), poses="start")

    def _matched(self, k: int, new: fm.Formation, why: str):
        """Team k's followers matched to the slots of `new` by where they stand (recorded as
        an `assignment` event), or None: assign = "fixed", no poses, or too little gained."""
        if self.sc.assign != "auto":
            return None
        from swarm import assign

        scale = assign.length_scale(self.sc.robot)
        got = assign.assign_followers(new, self.poses.latest()[1], self.authority.targets[k],
                                      scale)
        if got is None or not got.better_by(assign.GAIN * scale):
            return None
        self.event("assignment", None, **assign.event_info(k, got, why), poses=self.poses.name)
        return got

    def assign_replanned(self, k: int, new: fm.Formation | None) -> fm.Formation | None:
        """A team planned anew (reassign, reshape): its followers matched to its slots by
        where they stand; the design is renamed alike, for the next re-plan."""
        got = None if new is None else self._matched(k, new, "re-plan")
        if got is None:
            return new
        from swarm import assign

        self.authority.design[k] = assign.rename(self.authority.design[k], got.mapping)
        return got.formation

    def assign_switched(self, k: int, new: fm.Formation) -> fm.Formation:
        """A team switched to a new shape (a formation event or command): its followers
        matched to the new slots by where they stand, as at the start. Taking the rows by id
        sends robots across the team to slots others stand beside."""
        got = self._matched(k, new, "switch")
        return new if got is None else got.formation

    def stall_check(self, tick: int | None = None) -> dict:
        """A follower held away from its slot (no progress while its team is not formed):
        the team's followers are matched again and a new S goes out. Lockstep: the world asks
        at fixed ticks and waits for the reply; the check plans from the poses of the tick
        before (the source waits for them: swarm/supervisor/knowledge.py), so the run
        repeats."""
        if self.sc.assign != "auto" or self.presence.run_over:
            return {"ok": True, "formation": None}
        from swarm import assign

        held = self.poses.before(tick) if tick is not None else None
        now, poses = held if held is not None else self.poses.latest()
        a = self.authority
        with self.lock:
            if self.stall_watch is None:
                self.stall_watch = assign.StallWatch(scale=assign.length_scale(self.sc.robot),
                                                     sight=self._sight())
            swaps = self.stall_watch.check(now, a.teams, poses, a.targets)
            for k, got in swaps:
                a.teams[k] = got.formation
                a.design[k] = assign.rename(a.design[k], got.mapping)
                self.event("assignment", None, **assign.event_info(k, got, "stalled"),
                           poses=self.poses.name, **({} if tick is None else {"tick": tick}))
            if not swaps:
                return {"ok": True, "formation": None}
            msg = a.publish("stalled follower: slots matched again")
        return {"ok": True, "version": msg.version, "formation": msg.to_dict()}

    def _sight(self) -> float:
        """The cameras' range in vision mode (a leader farther away is not seen), else inf."""
        return self.sc.camera_range if self.sc.sensing == "vision" else math.inf

    def realtime_stall_check(self) -> None:
        """Realtime: the same check on the newest poses, every STALL_EVERY of sim time."""
        now = self.poses.latest()[0]
        if self.sc.assign != "auto" or now < self.next_stall - 1e-9:
            return
        from swarm.assign import STALL_EVERY

        self.next_stall = (math.floor(now / STALL_EVERY + 1e-9) + 1) * STALL_EVERY
        self.stall_check()
