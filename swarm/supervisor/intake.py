"""Every sample the supervisor hears: zenoh's callback queues it, with the time it came, and
takes at once what decisions need (the truth, the end of the run under the world's seal,
an S to guard); the writer
thread records it (swarm/supervisor/recorder.py) and, in realtime, runs what goes by
simulated time.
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

    def start(self) -> None:
        self.writer = threading.Thread(target=self._write_loop, name="writer", daemon=True)
        self.writer.start()

    def on_sample(self, key: str, payload: bytes, attachment) -> None:
        """zenoh's callback only queues the sample, with the time it came: the writer thread
        records it. Recording on this thread made zenoh wait whenever the recorder fell
        behind, and with BLOCK traffic that back-pressure reached the router, whose link
        tasks then waited on us, sometimes past a lease (a link dropped: a robot went
        silent, or we heard nothing more). Nothing is dropped: the queue is drained whole."""
        self.inbox.append((time.time_ns(), key, payload))
        self.ready.set()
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
        if key == self.t.truth and self.on_truth is not None:
            self.on_truth()

    def drain(self) -> None:
        """Handle every queued sample, in the order they came."""
        while self.inbox:
            self._handle(*self.inbox.popleft())

    def _write_loop(self) -> None:
        while not self.stopping.is_set():
            self.ready.wait(0.2)
            self.ready.clear()
            try:
                self.drain()
            except Exception as e:  # noqa: BLE001 - keep recording whatever one sample does
                log.error("supervisor: handling a sample failed: %s: %s", type(e).__name__, e)

    def finish(self) -> None:
        """After the bus is closed (no more samples) and `stopping` is set: the writer's
        backlog, all of it."""
        self.ready.set()  # the writer may be in its 0.2 s wait: end it now
        if self.writer is not None:
            self.writer.join(10.0)
        self.drain()
