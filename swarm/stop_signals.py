"""SIGTERM and SIGINT as a request to stop, handed to a thread of its own.

Python runs a signal handler in the main thread between two bytecodes, which may be inside
threading's own code with a lock held: a main thread waiting on an Event holds that Event's
lock at the start and end of each wait, and a handler calling the same Event's set() then
waits for a lock its own thread holds, for ever (a supervisor was seen so, its process left
running after its run). The handler here only starts a thread; the thread does the setting,
once the main thread has let the lock go."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

SIGNALS = (signal.SIGTERM, signal.SIGINT)


def on_stop(action: Callable[[], object]) -> dict:
    """Run `action()` on its own thread at each SIGTERM or SIGINT; returns the handlers it
    replaced (for signal.signal, to put them back)."""

    def handler(signum, frame) -> None:
        threading.Thread(target=action, daemon=True, name="stop-signal").start()

    return {sig: signal.signal(sig, handler) for sig in SIGNALS}
