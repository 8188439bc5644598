"""The supervisor SIGKILLed 8 times at random moments of one realtime run (issue 8; 20 times
before the suite was cut down to size: each kill is the same check again, and 8 still give
seven restarts going on from the version in force and eight gaps without a supervisor).

A router, a realtime world and three robots run as their own processes for the whole test;
supervisors come and go in turn, each recording to its own file and each SIGKILLed at a
seeded random moment. After every kill: the file reads (the project's reader) up to at most
about a second before the kill (the recorder closes a chunk every second), and `swarm
recover` turns it into a complete, indexed MCAP that the `mcap` library reads back whole.
Meanwhile the robots, which hear S only from the supervisor, keep their last S and keep
going while no supervisor runs, and nothing else dies.

What a restart looks like (checked here): the world in realtime waits for a supervisor (and
its S) before its first tick, so the first supervisor starts the run; every later one finds
the world ticking and goes on from the S version the world names in its sensors, so its S
(the same one) is version k for the k-th supervisor: robots take only newer versions, and
would ignore a new supervisor starting afresh at 1 after a re-plan of the old one.
"""

from __future__ import annotations

import math
import os
import random
import signal
import statistics
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from mcap.reader import make_reader

from swarm import messages as m
from swarm.bus import Bus
from swarm.recording import ReadEnd, is_complete, load, samples
from tests.helpers import swarm, wait_for
from tests.helpers.figures import keep
from tests.helpers.recordings import truth_on_disk

pytestmark = [pytest.mark.e2e, pytest.mark.timing]

KILLS = 8
SEED = 8
SCENARIO = ["--n", "3", "--formation", "triangle", "--clock", "realtime", "--duration", "300"]
MAX_LOSS_S = 1.5  # the recorder flushes every second; "about 1 s" with scheduling slack
WAIT_S = (0.5, 2.5)  # kill this long after the file first holds a truth sample


class Watch:
    """What the test hears on the bus itself: truth, the S published, the robots' states."""

    def __init__(self, bus: Bus):
        self.lock = threading.Lock()
        self.truth: list[tuple[int, m.Truth]] = []  # (wall ns it came, truth)
        self.formations: list[tuple[int, m.FormationMsg]] = []
        self.states: list[tuple[int, int, m.State]] = []  # (wall ns, robot, state)
        bus.subscribe("swarm/world/truth", self._on_truth)
        bus.subscribe("swarm/formation", self._on_formation)
        bus.subscribe("swarm/robot/*/state", self._on_state)

    def _on_truth(self, key, payload, attachment):
        msg = m.Truth.from_wire(payload)
        with self.lock:
            self.truth.append((time.time_ns(), msg))

    def _on_formation(self, key, payload, attachment):
        msg = m.FormationMsg.from_wire(payload)
        with self.lock:
            self.formations.append((time.time_ns(), msg))

    def _on_state(self, key, payload, attachment):
        msg = m.State.from_wire(payload)
        with self.lock:
            self.states.append((time.time_ns(), int(key.split("/")[-2]), msg))

    def truth_between(self, a: int, b: int) -> list[m.Truth]:
        with self.lock:
            return [tr for t, tr in self.truth if a <= t <= b]

    def states_between(self, a: int, b: int) -> list[tuple[int, m.State]]:
        with self.lock:
            return [(rid, st) for t, rid, st in self.states if a <= t <= b]

    def formations_since(self, a: int) -> list[tuple[int, m.FormationMsg]]:
        with self.lock:
            return [(t, f) for t, f in self.formations if t >= a]


def check_recovered(src: Path, dst: Path, kept: int, last_ns: int) -> dict:
    """`swarm recover` as a process, then the output read back by the `mcap` library alone:
    a summary whose statistics and index agree with the messages, all of them kept."""
    rec = subprocess.run(swarm("recover", str(src), "-o", str(dst)), capture_output=True,
                         text=True, timeout=60)
    assert rec.returncode == 0, rec.stderr
    assert "cut off" in rec.stdout, rec.stdout  # the input had no footer
    assert f"kept {kept} messages" in rec.stdout, rec.stdout
    assert is_complete(dst)
    with open(dst, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == kept
        assert summary.chunk_indexes, "no chunk index"
        topics = {c.topic for c in summary.channels.values()}
        assert {"swarm/world/truth", "swarm/formation"} <= topics
        n, last = 0, 0
        for _schema, _channel, msg in reader.iter_messages(log_time_order=False):
            n += 1
            last = max(last, msg.log_time)
    assert n == kept
    assert last == last_ns
    return {"messages": n, "out": dst.name}


def test_supervisor_sigkilled_8_times(router, spawn, tmp_path):
    t_start = time.monotonic()
    rng = random.Random(SEED)
    ep = ["--connect", router]
    pool = ThreadPoolExecutor(max_workers=1)  # recovers each file while the next one records
    try:
        with Bus(router) as bus:
            watch = Watch(bus)
            world = spawn(swarm("world", *ep, *SCENARIO))
            robots = [spawn(swarm("robot", "--id", str(i), *ep, *SCENARIO)) for i in (1, 2, 3)]

            # the realtime world waits for a supervisor and its S before its first tick
            time.sleep(3.0)
            before = len(watch.truth_between(0, time.time_ns()))
            print(f"truth samples before any supervisor ran: {before}")
            assert before == 0

            losses: list[float] = []
            checks = []
            s_rows = None
            gaps: list[tuple[int, int]] = []  # wall ns with no supervisor running
            killed_at = None
            for k in range(1, KILLS + 1):
                path = tmp_path / f"sup-{k}.mcap"
                started = time.time_ns()
                sup = spawn(swarm("supervisor", *ep, *SCENARIO, "--record", str(path)))
                ((s_at, s),) = wait_for(lambda a=started: watch.formations_since(a), 20,
                                        f"S of supervisor {k}", every=0.05)
                if killed_at is not None:
                    gaps.append((killed_at, s_at))  # no supervisor ran before its S came
                assert s.version == k  # it goes on from the version in force
                rows = {rid: row[0] for team in s.teams for rid, row in team["rows"].items()}
                s_rows = s_rows or rows
                assert rows == s_rows
                wait_for(lambda p=path: truth_on_disk(p) > 0, 20,
                         f"truth on disk from supervisor {k}", sup, every=0.05)
                time.sleep(rng.uniform(*WAIT_S))
                assert sup.proc.poll() is None, sup.err[-5:]
                os.kill(sup.pid, signal.SIGKILL)
                killed_at = time.time_ns()
                assert sup.wait(timeout=10) == -signal.SIGKILL

                end = ReadEnd()
                kept = list(samples(path, end=end))
                assert not end.complete and kept
                last = max(x.log_time for x in kept)
                loss = (killed_at - last) / 1e9
                run = load(path)
                assert run.truth and run.formations and run.formations[0][1].version == k
                truth_end = max(x.log_time for x in kept if x.key == "swarm/world/truth")
                last_truth = (killed_at - truth_end) / 1e9
                print(f"kill {k:2d}: {len(kept)} messages ({len(run.truth)} truth) readable; recording "
                      f"ends {loss:.3f} s before the kill (truth {last_truth:.3f} s)")
                assert loss < MAX_LOSS_S
                assert last_truth < MAX_LOSS_S
                losses.append(loss)
                # recovered and read back in the background, while the next supervisor starts
                checks.append(pool.submit(check_recovered, path, tmp_path / f"rec-{k}.mcap",
                                          len(kept), last))
            time.sleep(1.0)  # the run goes on without any supervisor after the last kill too
            gaps.append((killed_at, time.time_ns()))

            for k, fut in enumerate(checks, 1):
                got = fut.result(timeout=60)
                assert got["messages"] > 0, (k, got)

            # while no supervisor ran: the world ticked, every robot moved and kept its row of S
            moved_total: dict[int, float] = {}
            for a, b in gaps:
                truth = watch.truth_between(a, b)
                assert len(truth) >= 2, f"no truth during a gap of {(b - a) / 1e9:.2f} s"
                assert all(y.tick > x.tick for x, y in zip(truth, truth[1:], strict=False))
                first, last_tr = truth[0].robots, truth[-1].robots
                moved = {rid: ((last_tr[rid][0] - first[rid][0]) ** 2
                               + (last_tr[rid][1] - first[rid][1]) ** 2) ** 0.5 for rid in first}
                print(f"gap of {(b - a) / 1e9:.2f} s without a supervisor: ticks {truth[0].tick}-"
                      f"{truth[-1].tick}, robots moved "
                      + ", ".join(f"{rid}: {d:.2f} m" for rid, d in sorted(moved.items())))
                # the lead heads for its target; a follower may slow down to let it by, so
                # followers are held to the total over all gaps (below)
                lead = next(rid for rid, leader in s_rows.items() if leader == 0)
                assert moved[lead] > 0.05, moved
                for rid, d in moved.items():
                    moved_total[rid] = moved_total.get(rid, 0.0) + d
                states = watch.states_between(a, b)
                assert {rid for rid, _ in states} == set(s_rows)  # every robot kept cycling
                for rid, st in states:
                    assert st.leader == s_rows[rid] and st.mode not in ("idle", "stopped"), (rid, st)
            assert all(d > 0.5 for d in moved_total.values()), moved_total
            assert world.proc.poll() is None, world.err[-5:]
            assert all(r.proc.poll() is None for r in robots), [r.err[-5:] for r in robots]

            # for the record only (no assertion): how far each follower ends from its leader
            # against its row's l; realtime robots act on the newest sensor reading and drop
            # the odometry of any they skip, so under CPU load dead reckoning drifts
            s_l = {rid: row[2] for team in s.teams for rid, row in team["rows"].items()}
            end_pose = watch.truth[-1][1].robots
            print("at the end, follower to leader: " + ", ".join(
                f"{rid}->{ld}: {math.dist(end_pose[rid][:2], end_pose[ld][:2]):.2f} m "
                f"(S: {s_l[rid]:.2f} m)" for rid, ld in sorted(s_rows.items()) if ld))
            versions = [f.version for _, f in watch.formations]
            span_s = (watch.truth[-1][1].t - watch.truth[0][1].t)
            print(f"S published {len(versions)} times, versions {sorted(set(versions))}; the world "
                  f"ran {span_s:.1f} simulated s; during the {len(gaps)} gaps without a supervisor "
                  f"(p50 {statistics.median((b - a) / 1e9 for a, b in gaps):.2f} s) the robots kept "
                  f"their leaders and moved "
                  + ", ".join(f"{rid}: {d:.1f} m" for rid, d in sorted(moved_total.items())))
            keep("supervisor-kills", "tests/test_supervisor_kills.py", kills=KILLS,
                 recording_ends_before_kill_s={
                     "p50": round(statistics.median(losses), 2), "max": round(max(losses), 2)},
                 recovered=len(checks),
                 gaps_p50_s=round(statistics.median((b - a) / 1e9 for a, b in gaps), 2),
                 moved_over_gaps_m={str(r): round(d, 1) for r, d in sorted(moved_total.items())})
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # on a failure: no queue of recovers
    print(f"recording ends before the kill over {KILLS} kills: p50 {statistics.median(losses):.3f} s, "
          f"max {max(losses):.3f} s; all {len(checks)} files recovered and read back by mcap; "
          f"test took {time.monotonic() - t_start:.1f} s")
