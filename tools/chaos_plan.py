"""`swarm chaos`'s fault schedule: drawn from a seed, or read from a file.

A drawn schedule puts one fault every `every` seconds from `first` on, in rounds: each round
is the kinds asked for in a seeded random order (so over a long run every kind comes about
equally often, and each at least once a round), with a `resume` right after the round's
`freeze` (it resumes the robot that froze: a robot frozen longer falls far behind the team,
and a lead robot frozen for a minute left its team 25 m to come back for). A file lists one
fault a line, `T KIND` (T in seconds from the start, `#` starts a comment), or is JSON:
[{"at": T, "kind": KIND}, ...].
"""

from __future__ import annotations

import json
import math
import random
from dataclasses import dataclass
from pathlib import Path

from swarm.errors import InputError

# what each kind does (docs/reliability.md, "A chaos soak")
KINDS = {
    "kill": "SIGKILL a robot process; it is started again (a new process) RESPAWN_S later",
    "freeze": "SIGSTOP a robot process (it stays frozen until the next resume)",
    "resume": "SIGCONT the robot frozen last",
    "host-kill": "SIGKILL the two-robot host process; it is started again RESPAWN_S later",
    "supervisor": "SIGKILL the supervisor; the launcher starts it again and it takes over",
    "router": "SIGKILL the router; started again on the same port ROUTER_DOWN_S later",
    "radio-burst": "every radio broadcast lost for RADIO_S (a radio outage of the scenario)",
    "link-cut": "cut the network link of the robot in its own network namespace for LINK_S",
    "junk": "JUNK_S of undecodable and ill-formed samples on every key of the swarm",
    "foreign-s": "an outsider's valid S (a column) with the live epoch copied, version + 10^6",
}
# a killed robot's new process is started this long after the kill: the team goes on at up
# to 0.4 m/s meanwhile, and the new process has that far to catch up
RESPAWN_S = 3.0
ROUTER_DOWN_S = 0.5
RADIO_S = 3.0
LINK_S = 3.0
JUNK_S = 2.0
FIRST_S = 15.0  # the first fault: the swarm has formed by then (about 10 s from a line)


@dataclass(frozen=True)
class Fault:
    at: float  # s from the start of the run (sim time of a realtime run)
    kind: str

    def window(self) -> tuple[float, float] | None:
        """The span a fault with a duration of its own lasts (sim time), else None."""
        span = {"radio-burst": RADIO_S, "link-cut": LINK_S, "junk": JUNK_S}.get(self.kind)
        return None if span is None else (self.at, self.at + span)


def parse_kinds(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise InputError(f"--faults: unknown kind {bad[0]!r} (kinds: {', '.join(KINDS)})"
                         if bad else "--faults: give at least one kind")
    if "resume" in kinds and "freeze" not in kinds:
        raise InputError("--faults: resume needs freeze (it resumes a frozen robot)")
    return list(dict.fromkeys(kinds))


def parse_every(text: str) -> float:
    """10s, 500ms, 2m, or plain seconds."""
    t = text.strip()
    scale = 1.0
    for unit, k in (("ms", 1e-3), ("s", 1.0), ("m", 60.0)):
        if t.endswith(unit):
            t, scale = t[: -len(unit)], k
            break
    try:
        v = float(t) * scale
    except ValueError:
        raise InputError(f"--every: expected a time like 10s, got {text!r}") from None
    if not (math.isfinite(v) and v >= 2.0):
        raise InputError(f"--every: at least 2 s between faults, got {text!r}")
    return v


def draw(seed: int, every: float, duration: float, kinds: list[str],
         first: float = FIRST_S) -> list[Fault]:
    """One fault every `every` s from `first` until `every` before the end, kinds in rounds."""
    rng = random.Random(seed)
    out: list[Fault] = []
    t = first
    bag: list[str] = []
    while t <= duration - every + 1e-9:
        if not bag:
            bag = _round(rng, kinds)
        out.append(Fault(round(t, 3), bag.pop(0)))
        t += every
    return out


def _round(rng: random.Random, kinds: list[str]) -> list[str]:
    order = [k for k in kinds if k != "resume"]
    rng.shuffle(order)
    if "resume" in kinds:  # right after its freeze: a robot frozen longer falls far behind
        order.insert(order.index("freeze") + 1, "resume")
    return order


def read(path: str | Path, duration: float) -> list[Fault]:
    """A schedule file (see the module's docstring); every line checked, one-line errors."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise InputError(f"--schedule: cannot read {p} ({e.strerror})") from None
    rows: list[tuple[str, object, object]] = []
    if text.lstrip().startswith("["):
        try:
            data = json.loads(text)
        except ValueError as e:
            raise InputError(f"--schedule: {p}: not valid JSON ({e})") from None
        for k, d in enumerate(data):
            if not isinstance(d, dict) or set(d) != {"at", "kind"}:
                raise InputError(f"--schedule: {p}: entry {k}: expected {{\"at\": T, \"kind\": K}}")
            rows.append((f"entry {k}", d["at"], d["kind"]))
    else:
        for n, line in enumerate(text.splitlines(), 1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.split()
            if len(parts) != 2:
                raise InputError(f"--schedule: {p}:{n}: expected 'T KIND', got {line!r}")
            try:
                at: object = float(parts[0])
            except ValueError:
                at = parts[0]
            rows.append((f"line {n}", at, parts[1]))
    out = []
    for where, at, kind in rows:
        if isinstance(at, bool) or not isinstance(at, int | float) or not (
                math.isfinite(at) and 0 <= at < duration):
            raise InputError(f"--schedule: {p}: {where}: time {at!r} is not in [0, {duration:g}) s")
        if kind not in KINDS:
            raise InputError(f"--schedule: {p}: {where}: unknown kind {kind!r}")
        out.append(Fault(float(at), str(kind)))
    if not out:
        raise InputError(f"--schedule: {p}: no faults")
    return sorted(out, key=lambda f: f.at)


def radio_outages(faults: list[Fault]) -> str | None:
    """The radio bursts as --radio-outages (every process of the run gets them at start)."""
    wins = [f.window() for f in faults if f.kind == "radio-burst"]
    return ",".join(f"{a:g}-{b:g}" for a, b in wins) or None
