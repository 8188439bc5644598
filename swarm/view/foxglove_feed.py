"""What `swarm foxglove` serves: the channels of a recording, made from the swarm's samples.

Foxglove cannot decode msgpack. From each sample (a key, its msgpack payload, a time) the
feed makes the messages of the recording's channels: the derived `/viz/scene` and
`/viz/metrics` (swarm/viz.py, the recorder's own deriver), and the sample itself as JSON on
its key, in its wire form (the JSON Schema of the channel, swarm/messages.py `json_schema`,
describes exactly that form), checked against its Struct first: a bad sample is counted and
dropped, as every receiver of the swarm does. No I/O here.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import msgspec

from swarm import messages as m
from swarm import viz
from swarm.tick_course import TickCourse

# Served by default: what a person looks at (the arena, S, events, each robot's state and the
# supervisor's orders). The 50 Hz per-robot streams (sensors, commands, poses: 150 samples a
# second per robot) only with `everything`.
DEFAULT_FAMILIES = ("world/truth", "world/info", "/formation", "/event", "/state", "/control")
BUSY_FAMILIES = ("/sensors", "/cmd", "/pose")
_JSON = msgspec.json.Encoder()


def served(key: str, everything: bool = False) -> bool:
    """A key of the swarm whose samples this feed serves."""
    if key.startswith("/viz/") or m.family(key) is None:
        return False
    return key.endswith(DEFAULT_FAMILIES) or (everything and key.endswith(BUSY_FAMILIES))


def schema(topic: str) -> tuple[str, dict]:
    """(schema name, JSON Schema) of a channel, as the recorder registers them."""
    if topic in viz.SCHEMAS:
        return viz.SCHEMAS[topic]
    cls = m.family(topic)
    if cls is None:
        raise KeyError(topic)
    return cls.__name__, m.json_schema(cls)


class Feed:
    """Feed it the swarm's samples in order; it answers with the messages due, as JSON."""

    def __init__(self, everything: bool = False):
        self.everything = everything
        self.viz = viz.Viz()
        self.bad = 0  # samples dropped: not what their key says
        self.last_truth: m.Truth | None = None
        self.last_t: float | None = None
        # only truth on the world's course is drawn (junk on a plain bus decodes as truth); a
        # new run's first tick is confirmed by its next
        self.course = TickCourse(lockstep=True)
        self.restarts = 0
        # the newest S and arena heard, whatever their version: a new run's S may have a
        # lower version than the old run's, and it comes before the new run's first tick
        self.carry: dict[str, tuple[str, bytes]] = {}

    def feed(self, key: str, payload: bytes, log_ns: int,
             wanted: Callable[[str], bool] = lambda topic: True) -> list[tuple[str, bytes]]:
        """The (topic, JSON bytes) messages this sample makes. `wanted(topic)` says whether
        anyone listens on a swarm channel, so that nobody's samples are not re-encoded."""
        if not served(key, self.everything):
            return []
        out: list[tuple[str, bytes]] = []
        if key.endswith("world/truth"):
            if not self._truth_taken(payload, log_ns):
                self.bad += 1
                return []
        elif key.endswith(("/formation", "world/info")):
            self.carry[key.rpartition("/")[2]] = (key, payload)
        out += self.viz.feed(key, payload, log_ns)
        if wanted(key):
            try:
                m.family(key).from_wire(payload)  # strict: what Foxglove gets matches the schema
                out.append((key, _JSON.encode(m.unpack(payload))))
            except m.DecodeError:
                self.bad += 1
        return out

    def _truth_taken(self, payload: bytes, log_ns: int) -> bool:
        """Whether a truth sample is the world's. One older than the last: a new run on
        the same router; the scene starts afresh (trails, robots, the scene clock) with the
        newest S and arena heard."""
        try:
            tr = m.Truth.from_wire(payload)
        except m.DecodeError:
            return False
        if not self.course.fits(tr.tick):
            return False
        if self.last_t is not None and tr.t < self.last_t - 1e-9:
            carry = list(self.carry.values())
            self.restart()
            for key, raw in carry:
                self.viz.feed(key, raw, log_ns)
        self.course.take(tr.tick)
        self.last_t, self.last_truth = tr.t, tr
        return True

    def restart(self) -> None:
        """Forget the run: a recording about to be played again from its start."""
        self.viz = viz.Viz(self.viz.period)
        self.last_t = self.last_truth = None
        self.course = TickCourse(lockstep=True)
        self.carry.clear()
        self.restarts += 1

    def scene_again(self, log_ns: int) -> bytes | None:
        """The last scene in full (trails too), for a client that came after the end."""
        if self.last_truth is None:
            return None
        self.viz.trails_changed = True
        return json.dumps(self.viz.scene(self.last_truth, log_ns), separators=(",", ":"),
                          allow_nan=False).encode()
