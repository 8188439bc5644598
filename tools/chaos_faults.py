"""The faults of `swarm chaos` that are not a signal to a process: junk on the bus, an
outsider's S, and a robot's network link (in a network namespace of its own) cut.

Each works through the ordinary means an outsider or an operator has: a Zenoh session of its
own (closed when done), `ip` for the link. Where the machine lacks what a kind needs
(network namespaces need root and a kernel that allows them), `Link.make` says why and the
chaos run leaves that kind out.
"""

from __future__ import annotations

import math
import random
import subprocess
import time
import uuid

from swarm import messages as m
from swarm.topics import Topics

JUNK_RATE = 500  # samples a second: well under the flood a robot's link lapses at (reliability.md)


def junk(bus, topics: Topics, robots: list[int], seconds: float, seed: int) -> int:
    """Random bytes and ill-formed maps on every key the swarm listens on; the count sent."""
    rng = random.Random(seed)
    keys = [topics.formation, topics.truth, topics.event, topics.world_info]
    for rid in robots:
        keys += [topics.sensors(rid), topics.cmd(rid), topics.pose(rid), topics.state(rid)]
    bad = [b"", b"\xc1", b"\xff" * 7, m.pack({"v": 1, "tick": -1}), m.pack({"v": 2}),
           m.pack({"v": 1, "version": 10**9, "teams": [{"lead": 1, "rows": {1: [1, 0, -1]}}]}),
           m.pack([1, 2, 3]), m.pack({"v": 1, "t": math.inf})]
    n, t_end = 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        key = rng.choice(keys)
        payload = rng.choice(bad) if rng.random() < 0.5 else rng.randbytes(rng.randint(1, 64))
        bus.put(key, payload)
        n += 1
        time.sleep(1.0 / JUNK_RATE)
    return n


def foreign_s(held: m.FormationMsg) -> m.FormationMsg:
    """A valid S the supervisor did not issue: each team as a column behind its lead, the
    live epoch copied (the worst a plain bus allows), the version a million higher."""
    teams = []
    for team in held.teams:
        ids = sorted(int(i) for i in team["rows"])
        lead = int(team["lead"])
        order = [lead] + [i for i in ids if i != lead]
        lead_row = team["rows"][lead] if lead in team["rows"] else team["rows"][str(lead)]
        rows = {order[0]: tuple(lead_row)}  # the lead's row as the supervisor writes it
        for a, b in zip(order, order[1:], strict=False):
            rows[b] = (a, math.pi, 1.0)
        teams.append({"lead": lead, "target": team.get("target"), "rows": rows, "name": "column"})
    return m.FormationMsg(held.version + 10**6, tuple(teams), held.epoch)


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=check, timeout=30)


class Link:
    """One network namespace joined to a bridge on this host: a robot started inside it
    reaches the router over a link that `cut` takes down (as tests/test_hosts.py does)."""

    def __init__(self):
        tag = uuid.uuid4().hex[:5]
        self.subnet = 200 + int(tag[:2], 16) % 50
        self.br, self.ns = f"swcb{tag}", f"swc{tag}"
        self.outer, self.inner = f"swco{tag}", f"swci{tag}"
        self.gw = f"10.{self.subnet}.0.1"
        self.made: list[str] = []

    @classmethod
    def make(cls) -> tuple[Link | None, str | None]:
        """(the link, None), or (None, why not) where namespaces cannot be made here."""
        import os

        if os.geteuid() != 0:
            return None, "network namespaces need root"
        link = cls()
        try:
            link._build()
        except (subprocess.CalledProcessError, OSError, subprocess.TimeoutExpired) as e:
            err = getattr(e, "stderr", "") or str(e)
            link.remove()
            return None, f"cannot make a network namespace here: {err.strip()}"
        return link, None

    def _build(self) -> None:
        sh("ip", "link", "add", self.br, "type", "bridge")
        self.made.append("bridge")
        sh("ip", "addr", "add", f"{self.gw}/24", "dev", self.br)
        sh("ip", "link", "set", self.br, "up")
        sh("ip", "netns", "add", self.ns)
        self.made.append("netns")
        sh("ip", "link", "add", self.outer, "type", "veth", "peer", "name", self.inner)
        self.made.append("veth")
        sh("ip", "link", "set", self.inner, "netns", self.ns)
        sh("ip", "link", "set", self.outer, "master", self.br)
        sh("ip", "link", "set", self.outer, "up")
        sh("ip", "netns", "exec", self.ns, "ip", "addr", "add", f"10.{self.subnet}.0.10/24",
           "dev", self.inner)
        sh("ip", "netns", "exec", self.ns, "ip", "link", "set", self.inner, "up")
        sh("ip", "netns", "exec", self.ns, "ip", "link", "set", "lo", "up")

    def prefix(self) -> list[str]:
        """The command prefix that runs a process inside the namespace."""
        return ["ip", "netns", "exec", self.ns]

    def set(self, up: bool) -> None:
        sh("ip", "link", "set", self.outer, "up" if up else "down")

    def leftovers(self) -> list[int]:
        """Processes still inside the namespace."""
        if "netns" not in self.made:
            return []
        out = sh("ip", "netns", "pids", self.ns, check=False).stdout.split()
        return [int(p) for p in out]

    def remove(self) -> None:
        if "netns" in self.made:
            sh("ip", "netns", "del", self.ns, check=False)  # its end of the veth goes with it
        if "veth" in self.made:
            sh("ip", "link", "del", self.outer, check=False)
        if "bridge" in self.made:
            sh("ip", "link", "del", self.br, check=False)
        self.made.clear()
