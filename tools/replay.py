"""`swarm replay FILE.mcap`: republish a recording on the bus with its recorded timing.

Each sample goes out on the key it was recorded on, with the payload it had, at its recorded
log time scaled by `--rate`; a subscriber sees what it would have seen live. The one mark of
a replay is the attachment b"replay" on every sample (REPLAY_TAG), for a consumer that asks.
The derived `/viz/*` channels are never published: they are views, not bus traffic.
Times (`--start-offset`, `--duration`) are seconds of recorded log time from the first sample.
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass

from swarm.bus import Bus, BusError
from swarm.errors import InputError
from swarm.recording import VIZ_KEYS, check_file, key_filter, samples

REPLAY_TAG = b"replay"
LINGER = 0.3  # s: zenoh drops what is still queued when a session closes; let it drain first


@dataclass
class Plan:
    first: int  # ns, log time of the recording's first sample (time zero of the offsets)
    count: int  # samples to send per pass
    span: float  # s of recorded time they cover
    keys: int


def plan(path, keep, start: float, duration: float | None) -> Plan:
    """A first pass over the file: how many samples the window holds, for the progress bar."""
    first, n, lo, hi, keys = None, 0, None, None, set()
    for s in samples(path, exclude=[VIZ_KEYS]):
        first = s.log_time if first is None else first
        rel = (s.log_time - first) / 1e9
        if not keep(s.key) or rel < start or (duration is not None and rel > start + duration):
            continue
        n += 1
        lo = rel if lo is None else lo
        hi = rel
        keys.add(s.key)
    return Plan(first or 0, n, (hi - lo) if n else 0.0, len(keys))


class Progress:
    """A one-line bar on stderr, redrawn at most 5 times a second, only on a terminal."""

    def __init__(self, total: int, quiet: bool):
        self.total, self.on = total, not quiet and sys.stderr.isatty()
        self.last, self.rel = 0.0, 0.0

    def show(self, sent: int, rel: float | None = None, force: bool = False) -> None:
        self.rel = self.rel if rel is None else rel
        now = time.monotonic()
        if not self.on or (not force and now - self.last < 0.2):
            return
        self.last = now
        frac = sent / self.total if self.total else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] {100 * frac:5.1f}%  {sent}/{self.total} samples  "
                         f"t = {self.rel:7.2f} s ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.on:
            sys.stderr.write("\n")


def _check(args) -> None:
    if not args.rate > 0:
        raise InputError(f"--rate: must be > 0, got {args.rate:g}")
    if args.start_offset < 0:
        raise InputError(f"--start-offset: must be >= 0, got {args.start_offset:g}")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration: must be > 0, got {args.duration:g}")
    for flag, pats in (("--topics", args.topics), ("--exclude", args.exclude)):
        for p in pats or ():
            if not p or "//" in p or p.endswith("/"):
                raise InputError(f"{flag}: {p!r} is not a key expression")


@dataclass
class Sent:
    """Kept outside the loop so that a Ctrl-C still leaves the counts behind."""

    samples: int = 0
    passes: int = 0
    first_at: float = 0.0  # monotonic s of the first and the last put
    last_at: float = 0.0
    late: float = 0.0  # s, the most a sample went out after its time (a slow bus or reader)


def replay(args, bus: Bus, keep, p: Plan, progress: Progress, done: Sent) -> None:
    """Send the window once per pass (forever with --loop), counting into `done`."""
    pubs: dict = {}
    while True:
        t0, base = time.monotonic(), None
        for s in samples(args.file, exclude=[VIZ_KEYS]):
            rel = (s.log_time - p.first) / 1e9
            if rel < args.start_offset or not keep(s.key):
                continue
            if args.duration is not None and rel > args.start_offset + args.duration:
                break
            base = rel if base is None else base  # the window's first sample goes at once
            wait = t0 + (rel - base) / args.rate - time.monotonic()
            if wait > 0.0005:
                time.sleep(wait)
            done.late = max(done.late, -wait)
            pub = pubs.get(s.key)
            if pub is None:
                pub = pubs[s.key] = bus.publisher(s.key, block=True)
            pub.put(s.data, attachment=REPLAY_TAG)
            done.last_at = time.monotonic()
            done.first_at = done.first_at or done.last_at
            done.samples += 1
            progress.show(done.samples - done.passes * p.count, rel)
        done.passes += 1
        if not args.loop or p.count == 0:
            return


def main(args) -> int:
    check_file(args.file)
    _check(args)
    keep = key_filter(args.topics, args.exclude)
    p = plan(args.file, keep, args.start_offset, args.duration)
    progress = Progress(p.count, args.quiet)
    done = Sent()
    interrupted = False
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM = Ctrl-C
    try:
        with Bus(args.connect) as bus:
            try:
                replay(args, bus, keep, p, progress, done)
            except KeyboardInterrupt:
                interrupted = True
            time.sleep(LINGER)
    except BusError as e:
        print(f"swarm replay: {e}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    progress.show(done.samples - max(done.passes - 1, 0) * p.count, force=True)
    progress.done()
    wall = done.last_at - done.first_at
    print(f"swarm replay: sent {done.samples} samples ({p.count} recorded in the window, {p.keys} keys"
          f"{f', {done.passes} passes' if args.loop else ''}) in {wall:.2f} s wall; they span "
          f"{p.span:.2f} s recorded, {p.span / args.rate:.2f} s at rate {args.rate:g}"
          + (f"; up to {done.late:.2f} s behind schedule (subscribers too slow?)" if done.late > 0.1 else "")
          + (" (interrupted)" if interrupted else ""))
    return 130 if interrupted else 0

