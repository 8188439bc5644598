"""The guard against a foreign S: anyone on a plain bus can publish on the formation key.

An S heard that we did not issue is checked on the guard's own thread (zenoh's callback only
queues it): an invalid one is dropped and counted, a valid one is recorded as a
`foreign_formation` event and overridden by ours (docs/reliability.md).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable

from swarm import formation as fm
from swarm import messages as m
from swarm.decoding import Decoder
from swarm.supervisor.authority import Authority

log = logging.getLogger("swarm.supervisor")
FOREIGN_EVENTS = 20  # foreign_formation events a second at most (a flood is counted in them)


class Guard:
    def __init__(self, key: str, robots, authority: Authority, decoder: Decoder,
                 event: Callable[..., None]):
        self.key, self.robots = key, robots
        self.authority, self.decoder, self.event = authority, decoder, event
        self.foreign: collections.deque = collections.deque()  # S samples heard, to check
        self.ready = threading.Event()
        self.seen = 0  # valid S heard that we did not issue
        self.event_times: collections.deque = collections.deque()  # of foreign_formation, 1 s back

    def on_formation_sample(self, payload: bytes) -> None:
        """zenoh's callback: our own S (the very bytes we issued) pass; any other goes to
        the guard thread, which must not hold up zenoh's."""
        if payload in self.authority.own:
            return
        self.foreign.append(payload)
        self.ready.set()

    def loop(self, stopping: threading.Event) -> None:
        while not stopping.is_set():
            if not self.ready.wait(0.2):
                continue
            self.ready.clear()
            try:
                self.check_foreign()
            except Exception as e:  # noqa: BLE001 - one bad sample must not end the guard
                log.error("supervisor: checking a foreign S failed: %s: %s", type(e).__name__, e)

    def check_foreign(self) -> None:
        """Every S heard that we did not issue, drained at once: an invalid one is dropped
        and counted (no process takes it); a valid one is recorded as a foreign_formation
        event and overridden by our own S, republished above the highest version heard."""
        top = None
        while self.foreign:
            msg = self.decoder.decode(m.FormationMsg, self.key, self.foreign.popleft())
            if msg is None:
                continue
            try:
                fm.check_msg(msg, self.robots)
            except fm.FormationError as e:
                self.decoder.drop(self.key, f"invalid S version {msg.version}: {e}")
                continue
            if self.authority.ours(msg):
                continue
            self.seen += 1
            self._foreign_event(msg)
            if top is None or msg.version > top.version:
                top = msg
        if top is not None:
            self.override(top)

    def _foreign_event(self, msg: m.FormationMsg) -> None:
        now = time.monotonic()
        while self.event_times and now - self.event_times[0] > 1.0:
            self.event_times.popleft()
        if len(self.event_times) >= FOREIGN_EVENTS:
            return  # a flood: counted in `seen` of the next one recorded
        self.event_times.append(now)
        teams = "; ".join(f"lead {t['lead']}: " + ",".join(
            f"{i}->{r[0]}" for i, r in sorted(t["rows"].items())) for t in msg.teams)
        a = self.authority
        self.event("foreign_formation", None, version=msg.version,
                   epoch=-1 if msg.epoch is None else msg.epoch,
                   ours=msg.epoch == a.epoch, teams=teams[:200],
                   own_version=a.version, seen=self.seen)

    def override(self, foreign: m.FormationMsg) -> None:
        """Our S again, above the foreign one, so that whoever took it (it carried our epoch)
        or reads the highest version (a recording) comes back to ours. At the top of the
        range we start a new epoch instead: robots then follow our new token."""
        a = self.authority
        with a.lock:
            if a.msg is None:
                return
            if foreign.version >= fm.MAX_VERSION:
                if foreign.epoch == a.epoch:
                    a.rekey()
            else:
                a.version = max(a.version, foreign.version)
            a.publish(f"foreign S version {foreign.version} overridden")
