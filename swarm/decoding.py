"""Strict decoding at a process's edge: a bad sample is dropped, counted per key and logged
at most once per key and second, and never crashes the process."""

from __future__ import annotations

import logging
import time
from collections import Counter

from swarm.messages import DecodeError

log = logging.getLogger("swarm.decoding")


class Decoder:
    def __init__(self, who: str, log_every: float = 1.0):
        self.who = who
        self.bad: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self._every = log_every

    def decode(self, cls, key: str, payload: bytes):
        """The message, or None (counted and logged) if the payload is not a valid `cls`."""
        try:
            return cls.from_wire(payload)
        except DecodeError as e:
            self._reject(key, str(e))
        except Exception as e:  # a schema check we did not foresee must not kill the process
            self._reject(key, f"{e.__class__.__name__}: {e}")
        return None

    def drop(self, key: str, why: str) -> None:
        """Count and log a sample that decoded but is refused (e.g. an invalid S)."""
        self._reject(key, why)

    def _reject(self, key: str, why: str) -> None:
        self.bad[key] += 1
        now = time.monotonic()
        if now - self._last_log.get(key, -1e9) >= self._every:
            self._last_log[key] = now
            log.warning("%s: dropped bad sample on %s (%d so far): %s", self.who, key,
                        self.bad[key], why)

    @property
    def total_bad(self) -> int:
        return sum(self.bad.values())
