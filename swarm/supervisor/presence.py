"""Who is there: the robots alive (by their liveliness tokens, re-checked by query, since a
liveliness subscriber can miss a return after a partition heals), the ones we killed, the
world, and whether the world has ended its run.

A robot of the swarm coming or going asks for a re-plan (swarm/supervisor/planning.py),
under the supervisor's one lock, after its event.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm.run_seal import RunSeal
from swarm.supervisor.authority import Authority
from swarm.topics import Topics

if TYPE_CHECKING:
    from swarm.bus import Bus

WORLD_GRACE = 1.0  # s a lost world token waits for the world's closing report


class Presence:
    def __init__(self, bus: Bus, topics: Topics, lock: threading.RLock,
                 event: Callable[..., None], authority: Authority,
                 replan: Callable[[str], bool], clock: Callable[[], float]):
        self.bus, self.t, self.lock, self.event = bus, topics, lock, event
        self.authority, self.replan, self.clock = authority, replan, clock
        self.alive: set[int] = set()
        self.ever_alive: set[int] = set()
        self.lost_at: dict[int, float] = {}
        self.killed: set[int] = set()  # killed by us, and no new token seen since
        self.world_alive = False
        self.world_lost_at: float | None = None  # a loss waiting for WORLD_GRACE
        self.run_over = False
        self.seal = RunSeal()  # which closing report is the world's (swarm/run_seal.py)

    def run_ended(self) -> None:
        """The world's closing report: robots are being shut down, not failing (no re-plans)."""
        self.run_over = True

    def mark_killed(self, rid: int) -> None:
        with self.lock:
            self.killed.add(rid)

    def on_liveliness(self, key: str, alive: bool) -> None:
        rid = self.t.robot_id_of(key)
        if rid is None:
            return
        if alive:  # a new token: the process was started again
            with self.lock:
                self.killed.discard(rid)
        self.robot_seen(rid, alive, "liveliness")

    def on_world_liveliness(self, key: str, alive: bool) -> None:
        """The world's token: its loss means no more ticks (robots stop on their own). A
        world that ends its run drops its token right after its closing report, and the two
        can come in either order (a declaration may overtake data on a busy link): a loss
        stands if no closing report comes within WORLD_GRACE, or if the token returns."""
        with self.lock:
            if alive == self.world_alive:
                return
            self.world_alive = alive
            if not alive:
                self.world_lost_at = self.clock()
                timer = threading.Timer(WORLD_GRACE, self.world_gone)
                timer.daemon = True
                timer.start()
                return
            self.world_gone()  # a loss still pending was a real one: it is recorded first
            self.event("world_up", None, how="liveliness")

    def world_gone(self) -> None:
        with self.lock:
            since, self.world_lost_at = self.world_lost_at, None
            if since is not None and not self.run_over:
                self.seal.forget()  # a world started again draws a new key
                self.event("world_lost", None, how="liveliness", since=since)

    def robot_seen(self, rid: int, alive: bool, how: str) -> None:
        with self.lock:
            if alive == (rid in self.alive):
                return
            if alive:
                self.alive.add(rid)
                back = rid in self.ever_alive
                self.ever_alive.add(rid)
                self.event("robot_up", rid, how=how, back=back)
                if back and self.authority.team_index(rid) is not None:
                    self.replan(f"robot {rid} is back")
            else:
                self.alive.discard(rid)
                self.lost_at[rid] = time.monotonic()
                self.event("robot_lost", rid, how=how)
                if self.authority.team_index(rid) is not None:
                    self.replan(f"robot {rid} lost")

    def recheck(self) -> None:
        """Presence by query: catches a return that the liveliness subscriber missed."""
        from swarm.bus import BusError

        asked = time.monotonic()
        try:
            keys = self.bus.alive_now(self.t.alive_role("robot"), timeout=0.5)
        except BusError:
            return
        # only returns: a reply can be partial under load, and losses come reliably from the
        # liveliness subscriber (token gone, or lease run out). A robot lost (or killed)
        # while the query was out may still be in its reply, and a killed robot's token
        # lingers until its process is gone: neither is a return, and taking it for one
        # would publish an S with the dead robot in it
        now = {self.t.robot_id_of(k) for k in keys} - {None}
        with self.lock:
            back = {rid for rid in now - self.alive - self.killed
                    if self.lost_at.get(rid, -math.inf) < asked}
        for rid in back:
            self.robot_seen(rid, True, "recheck")
