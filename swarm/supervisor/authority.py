"""The supervisor's authority over S: the teams in force and as designed, their targets, the
versions it issued and its epoch (its liveliness token says which one robots follow).

Everything that changes S goes through `publish`, under the supervisor's one lock: a
re-plan, a stall swap, a command, a scenario event, the override of a foreign S.
"""

from __future__ import annotations

import collections
import logging
import secrets
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm import formation as fm
from swarm import messages as m
from swarm.scenario import Scenario
from swarm.topics import Topics

if TYPE_CHECKING:
    from swarm.bus import Bus

log = logging.getLogger("swarm.supervisor")
ISSUED = 64  # S payloads kept, to tell our own from a foreign one


def new_epoch() -> int:
    return secrets.randbits(63) or 1


class Authority:
    def __init__(self, scenario: Scenario, bus: Bus, topics: Topics, lock: threading.RLock,
                 event: Callable[..., None]):
        self.bus, self.t, self.lock, self.event = bus, topics, lock, event
        self.teams = [t.formation for t in scenario.teams]
        self.design = [t.formation for t in scenario.teams]  # the shapes asked for, for re-plans
        self.targets = [t.target for t in scenario.teams]
        self.version = 0
        self.msg: m.FormationMsg | None = None
        # this supervisor's start id, on every S it issues and in its liveliness token:
        # robots and the world follow the live supervisor's epoch (swarm/formation_intake.py)
        self.epoch = new_epoch()
        self.token = None
        self.issued: collections.OrderedDict[int, bytes] = collections.OrderedDict()
        self.own: frozenset[bytes] = frozenset()
        self.state_path = None  # --state FILE: what the next supervisor takes over (takeover.py)

    def take_over(self, held) -> None:
        """Go on from a dead supervisor's state (takeover.Held): its epoch, its S, its
        version or the one the world names, whichever is higher."""
        self.epoch = held.epoch
        self.version = max(self.version, held.version)
        self.teams, self.design, self.targets = list(held.teams), list(held.design), list(held.targets)

    def publish(self, why: str) -> m.FormationMsg:
        with self.lock:
            self.version += 1
            teams = tuple({"lead": f.lead, "target": self.targets[k], "rows": f.to_wire_rows(),
                           "name": f.name} for k, f in enumerate(self.teams) if f is not None)
            self.msg = m.FormationMsg(self.version, teams, self.epoch)
            wire = self.msg.to_wire()
            if self.state_path is not None:  # before it goes out: a kill in between loses no S
                from swarm.supervisor import takeover

                takeover.save(self.state_path, self.epoch, self.version, self.teams,
                              self.design, self.targets)
            self.issued[self.version] = wire
            while len(self.issued) > ISSUED:
                self.issued.popitem(last=False)
            self.own = frozenset(self.issued.values())  # one assignment: read without the lock
            self.bus.put(self.t.formation, wire, block=True)
            self.event("formation", None, version=self.version, why=why,
                       leads=",".join(str(f.lead) for f in self.teams if f is not None),
                       epoch=self.epoch)
            return self.msg

    def ours(self, msg: m.FormationMsg) -> bool:
        """Whether an S we heard is one we issued (re-encoded the same)."""
        with self.lock:
            return msg.epoch == self.epoch and self.issued.get(msg.version) == msg.to_wire()

    def declare(self) -> None:
        """Our liveliness token, which names our epoch: robots take our S once they know it."""
        self.token = self.bus.token(self.t.alive("supervisor", self.epoch))

    def rekey(self) -> None:
        """A new epoch and token: an S of ours at the top version can be overridden no more."""
        self.epoch = new_epoch()
        log.warning("supervisor: foreign S at the top version in our epoch; new epoch %d",
                    self.epoch)
        if self.token is not None:
            self.token.undeclare()
        self.declare()

    def team_index(self, rid: int) -> int | None:
        for k, f in enumerate(self.design):
            if rid in f.rows:
                return k
        return None

    def set_formation(self, spec, team: int, why: str, alive: set[int], fit=None) -> dict:
        """A new S for `team` from a spec (a preset, a generator, a formation file's
        contents, or rows), fitted to the team's robots `alive` now; validated, then issued.
        `fit(k, f)`, if given, may hand the rows to other robots (slot assignment)."""
        k = team - 1
        if not 0 <= k < len(self.design):
            raise fm.FormationError(f"--team: there are {len(self.design)} teams, got {team}")
        team_ids = sorted(self.design[k].rows)
        alive = sorted(alive & set(team_ids)) or team_ids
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
            if fit is not None:
                f = fit(k, f)
            self.teams[k] = f
            self.design[k] = f
            msg = self.publish(why)
        return {"ok": True, "version": msg.version, "formation": msg.to_dict(),
                "did": f"team {team} now in {f.name} (S version {msg.version})"}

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
