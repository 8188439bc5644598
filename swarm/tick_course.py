"""Whether a world sample's tick can be the world's next, for a process that hears truth on
a plain bus: ticks go up a little at a time, so one far-future tick in junk must not shut
out the world's samples, nor one from the past turn a run back."""

from __future__ import annotations

AHEAD = 5000  # ticks a sample may be ahead of the last one taken


class TickCourse:
    """The last tick taken, and one off course that waits for the next sample to confirm it
    (a new world, or a process that joined a running one); junk repeating one tick, or
    scattering them, never confirms. In lockstep the first tick is near 0, taken at once."""

    def __init__(self, lockstep: bool, follows: int = 50):
        self.lockstep, self.follows = lockstep, follows
        self.last: int | None = None
        self.candidate: int | None = None

    def fits(self, tick: int) -> bool:
        """Whether `tick` is on course; a tick off course becomes the candidate."""
        last = self.last
        if tick < 0:
            return False
        if last is not None and last < tick <= last + AHEAD:
            return True
        if last is None and self.lockstep and tick <= AHEAD:
            return True
        c, self.candidate = self.candidate, tick
        return c is not None and c < tick <= c + self.follows

    def take(self, tick: int) -> None:
        self.last = tick
