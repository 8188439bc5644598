"""The world's seal on its closing report.

On the plain bus any session can publish an Event of the closing kind, and whoever takes it
stops treating robots going away as failures (the supervisor stops re-planning; `swarm robots`
ends its robots). So the world commits to its closing report when it starts: it draws a key,
publishes the key's sha256 (the seal) in every WorldInfo, and only its closing report carries
the key. A listener pins the first seal it hears and takes as the end of the run only a
closing report whose key opens it; another session would have to know the key before the
world reveals it at the very end. The secure bus (swarm/secure.py) proves who publishes what;
this only keeps a stray or replayed report from ending a run it does not belong to.
"""

from __future__ import annotations

import hashlib
import secrets

from swarm import messages as m

KEY = "key"  # the closing report's detail that carries the key


def new_key() -> tuple[str, str]:
    """(key, seal): the world keeps the key to itself until its closing report."""
    key = secrets.token_hex(16)
    return key, seal_of(key)


def seal_of(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def opens(seal: str | None, e: m.Event) -> bool:
    """A closing report of the world that published `seal`. Without a seal (a recording made
    before worlds sealed their report) the kind alone says it."""
    if not e.ends_run():
        return False
    if seal is None:
        return True
    key = e.info.get(KEY)
    return isinstance(key, str) and seal_of(key) == seal


class RunSeal:
    """The seal of the world this listener serves: the first one heard stands until that
    world is gone for good (`forget`), so a second world on the same prefix cannot end the
    run with its own report."""

    def __init__(self) -> None:
        self.seal: str | None = None
        self.refused = 0  # closing reports that did not open the seal

    def take_info(self, info: m.WorldInfo) -> None:
        if self.seal is None and info.seal is not None:
            self.seal = info.seal

    def take_info_payload(self, payload: bytes) -> None:
        try:
            self.take_info(m.WorldInfo.from_wire(payload))
        except m.DecodeError:
            pass  # junk info is the recorder's to count

    def forget(self) -> None:
        self.seal = None

    def ends(self, e: m.Event) -> bool:
        """The world's own closing report. Before any seal is known none is: a world always
        publishes its info before its first tick."""
        if not e.ends_run():
            return False
        if self.seal is not None and opens(self.seal, e):
            return True
        self.refused += 1
        return False
