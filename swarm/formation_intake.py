"""Which S a process takes from the bus: the one rule shared by robots, the world, the
launcher and the view (docs/reliability.md, "Only the swarm's own S").

Every S is first held to `formation.check_msg` (an invalid one is dropped and counted). Then
the issuer: each supervisor picks a random epoch at start, stamps it on every S and names it
in its liveliness token (`prefix/alive/supervisor/<epoch>`). A process follows one epoch, and
compares versions only within it, so a foreign S (no epoch, or an epoch no live supervisor
holds) is never taken, whatever its version. It moves to another epoch only when that
epoch's supervisor is alive and its own one is not: a restarted supervisor takes over, and a
second token (or a forged one on a plain bus) cannot take the swarm from a live supervisor.
An S that comes before its supervisor's token waits (the newest per epoch, for a few epochs)
and is taken when the token comes. Not thread-safe: callers hold their own lock.
"""

from __future__ import annotations

from collections import OrderedDict

from swarm import formation as fm
from swarm import messages as m
from swarm.decoding import Decoder

PENDING = 4  # epochs whose S waits for their token; junk with random epochs pushes out old ones
KEEP = 16  # S kept of the epoch followed (lockstep looks up the one the world names)


def epoch_of_token(key: str) -> int | None:
    """The epoch in a supervisor's token key `.../alive/supervisor/<epoch>`."""
    last = key.rsplit("/", 1)[-1]
    return int(last) if last.isdigit() and len(last) <= 19 else None


class FormationIntake:
    def __init__(self, decoder: Decoder, robots=None):
        self.decoder = decoder
        self.robots = None if robots is None else frozenset(robots)
        self.epoch: int | None = None  # the epoch followed
        # first version of a run of the same S -> the newest of that run, of the epoch followed:
        # an override republishes the S it holds under a new version, and a burst of them
        # (a flood of foreign S) must not push out the version a lockstep world still names
        self.held: dict[int, m.FormationMsg] = {}
        self.live: dict[int, int] = {}  # epoch -> order its token came in
        self.pending: OrderedDict[int, m.FormationMsg] = OrderedDict()
        self.foreign = 0  # valid S not taken: no epoch, or not the live supervisor's
        self._seq = 0

    # --- what the process holds -------------------------------------------------------------
    def newest(self) -> m.FormationMsg | None:
        return self.held[max(self.held)] if self.held else None

    def newest_version(self) -> int | None:
        return self.held[max(self.held)].version if self.held else None

    def at_most(self, version: int) -> m.FormationMsg | None:
        """The S in force at `version` (lockstep: the one the world names): the newest held
        of at most that version, or one with the same teams under a later version."""
        ok = [v for v in self.held if v <= version]
        return self.held[max(ok)] if ok else None

    # --- input ------------------------------------------------------------------------------
    def offer(self, key: str, payload: bytes) -> m.FormationMsg | None:
        """A sample on the formation key (or a query reply): the S if taken as the newest."""
        msg = self.decoder.decode(m.FormationMsg, key, payload)
        return None if msg is None else self.offer_msg(key, msg)

    def offer_msg(self, key: str, msg: m.FormationMsg) -> m.FormationMsg | None:
        try:
            fm.check_msg(msg, self.robots)
        except fm.FormationError as e:
            self.decoder.drop(key, f"invalid S version {msg.version}: {e}")
            return None
        e = msg.epoch
        if e is not None and e == self.epoch:
            if self.held and msg.version <= self.newest_version():
                return None  # a copy, or an older one: normal (reply and subscription)
            return self._take(msg)
        if e is None:
            self._refuse(key, msg)
            return None
        # another issuer's: it waits, in case its supervisor's token is on its way or ours
        # is going (counted only once pushed out by newer ones)
        old = self.pending.pop(e, None)
        self.pending[e] = msg if old is None or msg.version > old.version else old
        if old is not None:
            self._refuse(key, old if self.pending[e] is msg else msg)
        while len(self.pending) > PENDING:
            self._refuse(key, self.pending.popitem(last=False)[1])
        return self._adopt()

    def _refuse(self, key: str, msg: m.FormationMsg) -> None:
        self.foreign += 1
        self.decoder.drop(key + " (not the live supervisor's)",
                          f"S version {msg.version} of epoch {msg.epoch}, following epoch "
                          f"{self.epoch}")

    def token(self, key: str, alive: bool) -> m.FormationMsg | None:
        """A supervisor's token came or went: the S taken, if one was waiting for it."""
        e = epoch_of_token(key)
        if e is None:
            return None
        if alive:
            self._seq += 1
            self.live[e] = self._seq
        else:
            self.live.pop(e, None)
        return self._adopt()

    def _adopt(self) -> m.FormationMsg | None:
        """While the epoch followed has no live supervisor: the waiting S of the newest live
        one, if any."""
        if self.epoch is not None and self.epoch in self.live:
            return None
        ready = [e for e in self.pending if e in self.live]
        if not ready:
            return None
        return self._switch(self.pending.pop(max(ready, key=self.live.__getitem__)))

    def wants_query(self) -> bool:
        """A live supervisor we could follow but hold no S of: ask it for its S."""
        if self.epoch is not None and self.epoch in self.live:
            return False
        return bool(self.live)

    def _switch(self, msg: m.FormationMsg) -> m.FormationMsg:
        # a new issuer numbers as it will: its versions replace ours unless they go on above
        if self.held and msg.version <= self.newest_version():
            self.held.clear()
        self.epoch = msg.epoch
        return self._take(msg)

    def _take(self, msg: m.FormationMsg) -> m.FormationMsg:
        if self.held:
            first = max(self.held)
            top = self.held[first]
            if top.epoch == msg.epoch and top.teams == msg.teams:  # the same S, renumbered
                self.held[first] = msg
                return msg
        self.held[msg.version] = msg
        for v in sorted(self.held)[:-KEEP]:
            del self.held[v]
        return msg
