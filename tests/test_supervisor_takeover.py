"""A supervisor started with the state a dead one left (`swarm supervisor --state FILE`, as
`swarm up --restart-supervisor` starts it) takes the swarm over: the same epoch, the next
version, the very same S, then a re-plan for a robot that died while no supervisor ran; the
robots follow it. Real router, world, robots and supervisors, each its own process."""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import pytest

from swarm import messages as m
from swarm.bus import Bus
from swarm.supervisor import takeover
from tests.helpers import swarm, wait_for

pytestmark = [pytest.mark.e2e, pytest.mark.timing]
RUN = ["--n", "4", "--formation", "wedge", "--clock", "realtime", "--duration", "120"]


class Heard:
    def __init__(self, bus: Bus):
        self.lock = threading.Lock()
        self.s: list[m.FormationMsg] = []
        self.events: list[m.Event] = []
        self.leaders: dict[int, int] = {}
        bus.subscribe("swarm/formation", self._s)
        bus.subscribe("swarm/event", self._e)
        bus.subscribe("swarm/robot/*/state", self._st)

    def _s(self, key, payload, att):
        with self.lock:
            self.s.append(m.FormationMsg.from_wire(payload))

    def _e(self, key, payload, att):
        with self.lock:
            self.events.append(m.Event.from_wire(payload))

    def _st(self, key, payload, att):
        with self.lock:
            self.leaders[int(key.split("/")[2])] = m.State.from_wire(payload).leader

    def why(self, why: str) -> list[m.Event]:
        with self.lock:
            return [e for e in self.events if e.kind == "formation" and e.info.get("why") == why]


@pytest.mark.timeout(180)
def test_a_restarted_supervisor_takes_the_swarm_over(router, spawn, tmp_path):
    ep = ["--connect", router]
    state = tmp_path / "state.json"
    with Bus(router) as bus:
        heard = Heard(bus)
        spawn(swarm("world", *ep, *RUN))
        robots = {i: spawn(swarm("robot", "--id", str(i), *ep, *RUN)) for i in (1, 2, 3, 4)}
        first = spawn(swarm("supervisor", *ep, *RUN, "--state", str(state)))
        wait_for(lambda: heard.why("start"), 30, "the first supervisor's S", first)
        wait_for(lambda: state.exists(), 10, "the state file")
        held = json.loads(state.read_text())
        time.sleep(2.0)
        os.kill(first.pid, signal.SIGKILL)
        first.wait(10)
        os.kill(robots[4].pid, signal.SIGKILL)  # dies while no supervisor runs
        robots[4].wait(10)
        time.sleep(1.5)

        second = spawn(swarm("supervisor", *ep, *RUN, "--state", str(state)))
        (took,) = wait_for(lambda: heard.why("taken over"), 30, "the take-over S", second)
        with heard.lock:
            by = {(s.epoch, s.version): s for s in heard.s}
        new = by[(took.info["epoch"], took.info["version"])]
        old = by[(held["epoch"], held["version"])]
        assert new.epoch == old.epoch == held["epoch"]
        assert new.version == old.version + 1
        assert new.teams == old.teams  # the same S: nothing jumps

        (replan,) = wait_for(lambda: heard.why("taken over: robots gone while no supervisor ran"),
                             15, "the re-plan without robot 4", second)
        with heard.lock:
            after = next(s for s in heard.s if s.version == replan.info["version"])
        rows = after.teams[0]["rows"]
        assert set(rows) == {1, 2, 3} and all(r[0] in (0, 1, 2, 3) for r in rows.values())
        # the robots follow the new supervisor's S: their states name its leaders
        want = {rid: r[0] for rid, r in rows.items()}
        wait_for(lambda: all(heard.leaders.get(rid) == ld for rid, ld in want.items()), 15,
                 lambda: f"robots following S {after.version}: {heard.leaders} want {want}")
        assert second.proc.poll() is None, second.err[-5:]


def test_a_state_that_does_not_fit_is_ignored(tmp_path):
    p = tmp_path / "s.json"
    assert takeover.load(p, 1) is None  # no file: a fresh run
    p.write_text("{not json")
    assert takeover.load(p, 1) is None
    p.write_text(json.dumps({"epoch": 5, "version": 3, "teams": [None, None],
                             "design": [None, None], "targets": [[1, 0], [2, 0]]}))
    assert takeover.load(p, 1) is None  # another scenario's two teams
