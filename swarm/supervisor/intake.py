"""Every sample the supervisor hears. What decisions need (the truth, the end of the run
under the world's seal, an S to guard) is taken at once by zenoh's callbacks on those four
keys; the writer thread records every sample (swarm/supervisor/recorder.py) and, in
realtime, runs what goes by simulated time on each truth.

Recording, the writer takes the samples of `swarm/**` straight from a zenoh FIFO channel,
in batches: recv() sleeps in zenoh until one is there, then it drains all that came, with no
Python callback, thread hand-off or wake-up per sample (docs/performance.md: the
supervisor's CPU per tick), writes them as one batch and hands each robot's pose broadcast
to the `reported` pose source. A FIFO never drops a sample: when full, zenoh waits for the
writer, so it is deep (BACKLOG). A batch (what is taken between two moments the FIFO was
found empty) as large as BACKLOG is the only way it can have been full, and is counted
(`full`, warned of at the end; counted generously, never missed). Closing the bus ends the
subscription, and the writer still takes what was queued. Without a recording the
supervisor hears only the four keys, and their callbacks queue them for the writer.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm import messages as m
from swarm.decoding import Decoder
from swarm.run_seal import RunSeal
from swarm.supervisor.truth import TruthView
from swarm.topics import Topics

if TYPE_CHECKING:
    from swarm.supervisor.recorder import Recorder

log = logging.getLogger("swarm.supervisor")
# samples the recording FIFO holds: zenoh allocates as they come, so only a backlog costs
# memory; about a minute of the fastest stream measured (lockstep N = 24, ~19 000 a second)
BACKLOG = 1 << 20
YIELD_EVERY = 64  # samples taken in a row before the writer lets other threads run


class Intake:
    def __init__(self, topics: Topics, decoder: Decoder, truth: TruthView,
                 recorder: Recorder | None, stopping: threading.Event, *,
                 seal: RunSeal, on_formation: Callable[[bytes], None],
                 on_run_end: Callable[[], None], on_truth: Callable[[], None] | None):
        self.t, self.decoder, self.truth, self.rec, self.stopping = (
            topics, decoder, truth, recorder, stopping)
        self.seal = seal
        self.on_formation, self.on_run_end, self.on_truth = on_formation, on_run_end, on_truth
        self.inbox: collections.deque = collections.deque()
        self.ready = threading.Event()
        self.writer: threading.Thread | None = None
        self.rx = None  # recording: the FIFO of every sample (swarm.bus.Channel)
        self.taken = 0  # samples taken off it
        self.batches = 0  # wake-ups of the writer that took them
        self.largest = 0  # the most taken in one batch
        self.full = 0  # batches of BACKLOG or more: the FIFO may have been full (none lost)
        # recording: what the writer hands each robot's pose broadcast to (the `reported`
        # pose source, swarm/supervisor/knowledge.py), after writing it
        self.on_pose: Callable[[str, bytes], None] | None = None
        self._robot, self._pose = f"{topics.prefix}/robot/", "/pose"

    def start(self) -> None:
        self.writer = threading.Thread(target=self._write_loop, name="writer", daemon=True)
        self.writer.start()

    def listen(self, bus) -> None:
        """Subscribe: recording, every sample into the writer's FIFO and the four keys of
        decisions to `decide`; else those four keys alone, to `on_sample`."""
        t = self.t
        keys = [t.truth, t.event, t.formation, t.world_info]
        if self.rec is None:
            for key in keys:
                bus.subscribe(key, self.on_sample)
            return
        self.rx = bus.channel(t.everything, keep="all", size=BACKLOG, drain_after_close=True)
        self.ready.set()  # the writer reads the channel from now on
        for key in keys:
            bus.subscribe(key, self.decide)

    def on_sample(self, key: str, payload: bytes, attachment) -> None:
        """Without a recording: zenoh's callback queues the sample, with the time it came,
        for the writer thread (it runs what goes by simulated time), and decides. Handling
        on this thread made zenoh wait whenever the writer fell behind, and with BLOCK
        traffic that back-pressure reached the router, whose link tasks then waited on us,
        sometimes past a lease. Nothing is dropped: the queue is drained whole."""
        self.inbox.append((time.time_ns(), key, payload))
        self.ready.set()
        self.decide(key, payload, attachment)

    def decide(self, key: str, payload: bytes, attachment) -> None:
        """What a sample of the four keys decides, at once, on zenoh's callback thread."""
        if key == self.t.formation:
            self.on_formation(payload)
        elif key == self.t.truth:
            # the poses a re-plan starts from, taken here and not by the writer: a lockstep
            # event's query follows the truth of the tick before it on the same link, so its
            # re-plan always sees that truth and the run repeats exactly (the writer could lag
            # a tick)
            msg = self.decoder.decode(m.Truth, key, payload)
            if msg is not None and self.truth.fits(msg):
                self.truth.take(msg)
            elif msg is not None and self.truth.course.last is not None:  # not the first one
                self.decoder.drop(key, f"truth of tick {msg.tick} after tick "
                                       f"{self.truth.course.last}")
        elif key == self.t.world_info:
            info = self.decoder.decode(m.WorldInfo, key, payload)
            if info is not None:
                self.seal.take_info(info)
        elif key == self.t.event:
            e = self.decoder.decode(m.Event, key, payload)
            if e is not None and e.ends_run():
                if self.seal.ends(e):
                    self.on_run_end()
                else:  # another session's (run_seal): robots going now still fail
                    self.decoder.drop(key, "a closing report without the world's key")

    def _handle(self, now_ns: int, key: str, payload: bytes) -> None:
        if self.rec is not None:
            self.rec.write(key, payload, log_time_ns=now_ns)
        if key == self.t.truth:
            if self.on_truth is not None:
                self.on_truth()
        elif self.on_pose is not None and self._is_pose(key):
            self.on_pose(key, payload)

    def _is_pose(self, key: str) -> bool:
        """Whether key is a robot's pose broadcast, as `robot/*/pose`."""
        robot, pose = self._robot, self._pose
        return (key.endswith(pose) and key.startswith(robot)
                and "/" not in key[len(robot):-len(pose)])

    def drain(self) -> None:
        """Handle every queued sample, in the order they came."""
        while self.inbox:
            self._handle(*self.inbox.popleft())

    def _write_loop(self) -> None:
        while not self.stopping.is_set():
            if self.rx is not None:
                self._take_channel()  # until the bus closes and the FIFO is empty
                return
            self.ready.wait(0.2)
            self.ready.clear()
            try:
                self.drain()
            except Exception as e:  # noqa: BLE001 - keep recording whatever one sample does
                log.error("supervisor: handling a sample failed: %s: %s", type(e).__name__, e)

    def _take_channel(self) -> None:
        """Recording: sleep in zenoh until a sample is there, then take every one queued, in
        the order they came, each with the time it was taken; write them as one batch."""
        rx, rec, t = self.rx, self.rec, self.t
        truth, on_truth, is_pose = t.truth, self.on_truth, self._is_pose
        n = 0  # samples taken since the FIFO was last found empty
        while batch := rx.recv_batch(YIELD_EVERY):
            on_pose = self.on_pose
            stamped = [(time.time_ns(), key, payload) for key, payload in batch]
            try:
                rec.write_batch(stamped)
            except Exception as e:  # noqa: BLE001 - keep recording whatever one batch does
                log.error("supervisor: recording a batch failed: %s: %s", type(e).__name__, e)
            for _now, key, payload in stamped:
                try:
                    if key == truth:
                        if on_truth is not None:
                            on_truth()
                    elif on_pose is not None and is_pose(key):
                        on_pose(key, payload)
                except Exception as e:  # noqa: BLE001 - keep recording whatever one does
                    log.error("supervisor: handling a sample failed: %s: %s",
                              type(e).__name__, e)
            self.taken += len(batch)
            n += len(batch)
            if len(batch) < YIELD_EVERY:  # the FIFO was found empty: a batch ends here
                self._batch_of(n)
                n = 0
            else:
                time.sleep(0)  # the GIL to zenoh's callbacks of decisions (the truth)
        if n:
            self._batch_of(n)

    def _batch_of(self, n: int) -> None:
        """Count a batch of n samples (one of BACKLOG or more: the FIFO may have been full)."""
        self.batches += 1
        self.largest = max(self.largest, n)
        if n >= BACKLOG:
            self.full += 1

    def finish(self) -> None:
        """After the bus is closed (no more samples) and `stopping` is set: the writer's
        backlog, all of it."""
        self.ready.set()  # the writer may be in its 0.2 s wait: end it now
        if self.writer is not None:
            self.writer.join(10.0)
        self.drain()
        if self.rx is not None and (self.writer is None or not self.writer.is_alive()):
            self._take_channel()  # what the writer did not get to (it returns at once if none)
        if self.full:
            log.warning("supervisor: the recording FIFO may have been full %d times (zenoh "
                        "waited for the writer; nothing was lost)", self.full)
        log.info("supervisor: recorded %d samples in %d batches (at most %d in one)",
                 self.taken, self.batches, self.largest)
