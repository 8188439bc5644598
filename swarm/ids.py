"""Robot ids on the command line: '1-3,7' both ways, and robots grouped into hosts.

Shared by the command line and the robot process (`swarm robot --ids`), which sits below it."""

from __future__ import annotations

from swarm.errors import InputError


def parse_ids(spec: str, flag: str = "--ids") -> list[int]:
    """'1-3,7' -> [1, 2, 3, 7]; InputError naming every piece that is not an id or range."""
    ids: list[int] = []
    bad: list[str] = []
    for piece in (p.strip() for p in spec.split(",")):
        lo, dash, hi = piece.partition("-")
        try:
            a = int(lo)
            b = int(hi) if dash else a
        except ValueError:
            bad.append(repr(piece))
            continue
        if a < 1 or b < a or b - a > 100_000:
            bad.append(repr(piece))
            continue
        ids.extend(i for i in range(a, b + 1) if i not in ids)
    if bad:
        raise InputError(f"{flag}: not a robot id or range (1-3,7): {', '.join(bad)}")
    return ids


def ranges(ids) -> str:
    """[1, 2, 3, 7] -> '1-3,7'."""
    out: list[list[int]] = []
    for i in sorted(ids):
        if out and out[-1][1] == i - 1:
            out[-1][1] = i
        else:
            out.append([i, i])
    return ",".join(f"{a}-{b}" if b > a else str(a) for a, b in out)


def per_process(k: int | None, flag: str) -> int:
    """The robots a host process runs: 1 (one process a robot) unless asked."""
    if k is None:
        return 1
    if k < 1:
        raise InputError(f"{flag}: must be >= 1, got {k}")
    return k


def hosts(ids, k: int) -> list[list[int]]:
    """The ids in groups of k, in order: the robots of each host process."""
    ids = list(ids)
    return [ids[i:i + k] for i in range(0, len(ids), k)]
