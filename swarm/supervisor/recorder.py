"""The MCAP writer the supervisor records with (docs/recordings.md).

One channel per key, message encoding `msgpack`, a JSON Schema per channel. Payloads are
written as they came off the bus, bad ones included (they are part of what happened). The
open chunk is closed at least every second, so a killed recorder loses about a second.

From what it records the recorder also derives the Foxglove channels `/viz/scene` and
`/viz/metrics` (swarm/viz.py), so that the file opens in Foxglove without a plugin and no
process has to publish them; a failure there is counted and never stops the recording.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from swarm import messages as m
from swarm import viz

log = logging.getLogger("swarm.recorder")

FLUSH_EVERY = 1.0  # s



class Recorder:
    def __init__(self, path: str | Path, metadata: dict[str, str] | None = None,
                 chunk_size: int = 256 * 1024, derive_viz: bool = True):
        self.path = Path(path)
        self._f = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="", library="swarm")
        if metadata:
            self._w.add_metadata("swarm", {k: str(v) for k, v in metadata.items()})
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._last_flush = time.monotonic()
        self.count = 0
        self.closed = False
        self._viz = viz.Viz() if derive_viz else None
        self.viz_errors = 0
        self._stop = threading.Event()
        self._timer = threading.Thread(target=self._flusher, daemon=True, name="mcap-flush")
        self._timer.start()

    def _schema(self, name: str, schema: dict) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._w.register_schema(name, "jsonschema", json.dumps(schema).encode())
            self._schemas[name] = sid
        return sid

    def _channel(self, key: str, encoding: str = "msgpack", schema: tuple[str, dict] | None = None) -> int:
        cid = self._channels.get(key)
        if cid is None:
            if schema is None:
                cls = m.family(key)
                schema = (cls.__name__, m.json_schema(cls)) if cls else ("raw", {"type": "object"})
            cid = self._w.register_channel(key, encoding, self._schema(*schema))
            self._channels[key] = cid
            self._seq[cid] = 0
        return cid

    def write(self, key: str, payload: bytes, log_time_ns: int | None = None,
              encoding: str = "msgpack", schema: tuple[str, dict] | None = None) -> None:
        now = time.time_ns() if log_time_ns is None else log_time_ns
        with self._lock:
            if not self.closed:
                self._put(key, payload, now, encoding, schema)
                self._flush_due()

    def write_batch(self, samples: list[tuple[int, str, bytes]]) -> None:
        """(log time ns, key, payload) of msgpack samples, in order: as write() each, under
        one hold of the lock (the supervisor's writer takes them off zenoh in batches)."""
        with self._lock:
            if not self.closed:
                for now, key, payload in samples:
                    self._put(key, payload, now, "msgpack", None)
                self._flush_due()

    def _put(self, key: str, payload: bytes, now: int, encoding: str, schema) -> None:
        """One sample, and the viz channels derived from it (msgpack only)."""
        self._add(key, payload, now, encoding, schema)
        if self._viz is not None and encoding == "msgpack" and not key.startswith("/viz/"):
            self._derive(key, payload, now)

    def _flush_due(self) -> None:
        if time.monotonic() - self._last_flush >= FLUSH_EVERY:
            self._flush_locked()

    def _add(self, key: str, payload: bytes, now: int, encoding: str, schema) -> None:
        cid = self._channel(key, encoding, schema)
        self._seq[cid] += 1
        self._w.add_message(cid, now, bytes(payload), now, self._seq[cid])
        self.count += 1

    def _derive(self, key: str, payload: bytes, now: int) -> None:
        try:
            for channel, data in self._viz.feed(key, payload, now):
                self._add(channel, data, now, "json", viz.SCHEMAS[channel])
        except Exception as e:  # noqa: BLE001 - a view must never cost the recording
            self.viz_errors += 1
            if self.viz_errors == 1:
                log.error("deriving %s from %s failed: %s: %s", viz.SCENE, key, type(e).__name__, e)

    def _flush_locked(self) -> None:
        self._w.flush()  # closes the open chunk and writes it out
        self._f.flush()
        self._last_flush = time.monotonic()

    def _flusher(self) -> None:
        while not self._stop.wait(FLUSH_EVERY / 2):
            with self._lock:
                if self.closed:
                    return
                if time.monotonic() - self._last_flush >= FLUSH_EVERY:
                    self._flush_locked()

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._w.finish()
            self._f.close()
