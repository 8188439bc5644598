"""The control queries (`swarm/q/control`: kill, stop, resume, formation, status, and the
lockstep world's event and stall requests) and the scenario's events, which play through the
same orders.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm import formation as fm
from swarm import messages as m
from swarm.scenario import Scenario
from swarm.supervisor.authority import Authority
from swarm.supervisor.planning import Planning, PoseSource
from swarm.supervisor.presence import Presence
from swarm.topics import Topics

if TYPE_CHECKING:
    from swarm.bus import Bus


class Control:
    def __init__(self, scenario: Scenario, bus: Bus, topics: Topics, lock: threading.RLock,
                 event: Callable[..., None], authority: Authority, presence: Presence,
                 planning: Planning, poses: PoseSource):
        self.sc, self.bus, self.t, self.lock, self.event = scenario, bus, topics, lock, event
        self.authority, self.presence, self.planning = authority, presence, planning
        self.poses = poses
        self.next_event = 0  # realtime: the scenario's next event to play

    def on_control(self, payload: bytes) -> bytes:
        try:
            match m.decode_request(payload):  # strict: an id of true, 2.9 or "3" is refused
                case m.RunEvent(index=i):
                    if i >= len(self.sc.events):
                        raise m.DecodeError(f"request.index: no scenario event {i}")
                    reply = self.apply_event(i)
                case m.SetFormation(spec=spec, team=team):
                    rows = spec if isinstance(spec, str) else [list(r) for r in spec]
                    reply = self.authority.set_formation(rows, team, "command",
                                                         self.presence.alive,
                                                         self.planning.assign_switched)
                case m.Kill(id=rid, remove=remove):
                    reply = self.kill(rid, remove=remove)
                case m.Stop(id=rid):
                    reply = self.order(rid, "stop")
                case m.Resume(id=rid):
                    reply = self.order(rid, "resume")
                case m.Status():
                    reply = self.status()
                case m.StallCheck(tick=tick):
                    reply = self.planning.stall_check(tick)
                case other:  # a request type added to messages and not served here
                    raise m.DecodeError(f"request: {type(other).__name__} is not served")
        except (fm.FormationError, m.DecodeError, KeyError, ValueError, TypeError) as e:
            reply = {"ok": False, "error": str(e)}
        return m.pack(reply)

    def kill(self, rid: int, source: str = "cli", remove: bool = False) -> dict:
        """The robot's process ends as in a crash; with `remove` the world also takes its
        body out of the arena (it hears the order on the robot's control key)."""
        if self.authority.team_index(rid) is None:
            raise fm.FormationError(f"ID: robot {rid} is not in the swarm")
        self.presence.mark_killed(rid)
        if remove:
            self.bus.put(self.t.control(rid), m.Control("remove").to_wire(), block=True)
        self.bus.put(self.t.control(rid), m.Control("exit").to_wire(), block=True)
        self.event("kill", rid, source=source, **({"removed": True} if remove else {}))
        # the process ends at once; do not wait for its token to vanish to re-plan
        self.presence.robot_seen(rid, False, source)
        msg = self.authority.msg
        return {"ok": True, "version": msg.version if msg else 0,
                "formation": msg.to_dict() if msg else None, "did": f"killed robot {rid}"}

    def order(self, rid: int, order: str, source: str = "cli") -> dict:
        if self.authority.team_index(rid) is None:
            raise fm.FormationError(f"ID: robot {rid} is not in the swarm")
        self.bus.put(self.t.control(rid), m.Control(order).to_wire(), block=True)
        self.event(order, rid, source=source)
        return {"ok": True, "did": f"robot {rid}: {order}"}

    def status(self) -> dict:
        a = self.authority
        t, poses = self.poses.latest()
        with self.lock:
            robots = {}
            for k, design in enumerate(a.design):
                cur = a.teams[k]
                for rid in design.rows:
                    row = cur.rows.get(rid) if cur else None
                    d_err = b_err = None
                    if row and row.leader and rid in poses and row.leader in poses:
                        x, y, phi, _ = poses[rid]
                        lx, ly = poses[row.leader][:2]
                        d_err = math.hypot(lx - x, ly - y) - row.l
                        psi = math.atan2(ly - y, lx - x)
                        b_err = math.remainder((phi - psi) - row.dpsi, 2 * math.pi)
                    robots[str(rid)] = {
                        "team": k + 1, "alive": rid in self.presence.alive,
                        "leader": row.leader if row else None,
                        "row": [row.leader, row.dpsi, row.l] if row else None,
                        "distance_error": d_err, "bearing_error": b_err}
            return {"version": a.version, "t": t, "robots": robots,
                    "formation_error": [fm.formation_error(f, poses) if f else None
                                        for f in a.teams]}

    def run_due_events(self) -> None:
        """Realtime: the scenario's events due by the simulated time of the newest truth."""
        evs = self.sc.events
        while (self.next_event < len(evs)
               and evs[self.next_event].t <= self.poses.latest()[0] + 1e-9):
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
                self.authority.targets[ev.team - 1] = ev.target
                msg = self.authority.publish(f"scenario event {i}: target")
            return {"ok": True, "version": msg.version, "formation": msg.to_dict()}
        return self.authority.set_formation(ev.formation, ev.team, f"scenario event {i}",
                                            self.presence.alive, self.planning.assign_switched)
