"""Random numbers fixed by keys, not drawn from a stream: the radio's loss and delay of one
broadcast on one link (agents/cycle.py) and the overhead tracker's error on one robot at one
tick (swarm/supervisor/knowledge.py) depend on their keys alone, so a lockstep run repeats
whichever process asks, in whichever order."""

from __future__ import annotations

import math


def u01(*keys: int) -> float:
    """A uniform number in [0, 1) fixed by the keys (splitmix64)."""
    x = 0x9E3779B97F4A7C15
    for k in keys:
        x = (x ^ (k & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 31
        x = (x * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
        x ^= x >> 29
    return (x >> 11) / float(1 << 53)


def normal(*keys: int) -> float:
    """A standard normal number fixed by the keys (Box-Muller on two of u01's)."""
    a = 1.0 - u01(*keys, 0)  # in (0, 1]: log(a) is finite
    return math.sqrt(-2.0 * math.log(a)) * math.cos(2 * math.pi * u01(*keys, 1))
