"""The router dies and comes back: every process reconnects by itself and the swarm resumes.

A realtime swarm (`swarm up --connect`, so the launcher has no router of its own to treat
as vital) runs on a router process that the test SIGKILLs and starts again on the same
port. zenoh clients retry their router for good after losing it (swarm/bus.py
make_config) and re-declare what they had declared, so truth and the robots' commands
flow again from the very same processes. Figures are printed, not asserted (a shared
machine): only "it resumes at all" within generous bounds.
"""

from __future__ import annotations

import signal
import sys
import threading
import time

import pytest

from swarm import messages as m
from swarm.bus import Bus
from swarm.recording import load
from swarm.topics import Topics
from tests.helpers import swarm, swarm_pids, wait_for
from tests.helpers.figures import keep

pytestmark = [pytest.mark.e2e, pytest.mark.timing]

N = 3
ROBOTS = set(range(1, N + 1))
RESUME_BOUND = 20.0  # s: "it resumes at all", not a timing requirement
OUTAGE = 2.0  # s with no router


class Traffic:
    """Arrival times of truth (with its tick) and of each robot's commands, as seen here."""

    def __init__(self):
        self.lock = threading.Lock()
        self.truth: list[tuple[float, int]] = []
        self.cmds: dict[int, list[float]] = {rid: [] for rid in ROBOTS}

    def on_truth(self, key, payload, attachment):
        tick = m.Truth.from_wire(payload).tick
        with self.lock:
            self.truth.append((time.monotonic(), tick))

    def on_cmd(self, key, payload, attachment):
        rid = int(key.split("/")[-2])
        with self.lock:
            self.cmds.setdefault(rid, []).append(time.monotonic())

    def truth_since(self, t: float) -> list[tuple[float, int]]:
        with self.lock:
            return [x for x in self.truth if x[0] > t]

    def first_cmds_since(self, t: float) -> dict[int, float]:
        """Each robot's first command after `t` (robots with none left out)."""
        with self.lock:
            return {rid: next(ts for ts in v if ts > t) for rid, v in self.cmds.items()
                    if v and v[-1] > t}


def same_rows(a: m.FormationMsg, b: m.FormationMsg) -> bool:
    ra, rb = a.teams[0]["rows"], b.teams[0]["rows"]
    return ra.keys() == rb.keys() and all(
        ra[i][0] == rb[i][0] and abs(ra[i][1] - rb[i][1]) < 1e-9 and abs(ra[i][2] - rb[i][2]) < 1e-9
        for i in ra)


def test_router_restart_swarm_resumes_same_processes(spawn, free_port, tmp_path):
    ep = f"tcp/127.0.0.1:{free_port}"
    rec = tmp_path / "restart.mcap"

    def start_router():
        r = spawn([sys.executable, "-m", "swarm.bus", "--listen", ep])
        r.expect("router listening on", timeout=20)
        return r, time.monotonic()

    router, _ = start_router()
    launcher = spawn(swarm("up", "--connect", ep, "--n", str(N), "--formation", "triangle",
                           "--clock", "realtime", "--duration", "60", "--quiet",
                           "--record", str(rec)))
    marker = f"connect {ep}"  # the launcher and each process it starts (no "--": pgrep)
    seen = Traffic()
    t = Topics()
    try:
        with Bus(ep) as bus:
            bus.subscribe(t.truth, seen.on_truth)
            bus.subscribe("swarm/robot/*/cmd", seen.on_cmd)
            wait_for(lambda: len(seen.first_cmds_since(0.0)) == N and seen.truth, 30,
                     "truth and every robot's commands", every=0.01)
            # launcher, supervisor, world and one process per robot
            pids = set(wait_for(lambda: len(p := swarm_pids(marker)) == N + 3 and p, 20,
                                f"{N + 3} swarm processes", every=0.01))
            wait_for(lambda: len(bus.alive_now(t.alive_role("robot"), timeout=0.5)) == N, 20,
                     "every robot's token", every=0.01)
            time.sleep(1.0)  # the supervisor has seen them all up

            with seen.lock:
                last_tick = seen.truth[-1][1]
            router.kill()  # SIGKILL, reaped
            t_kill = time.monotonic()
            time.sleep(OUTAGE)
            assert not seen.truth_since(t_kill + 0.2), "truth with no router?"
            assert launcher.proc.poll() is None, launcher.err[-10:]

            router, t_up = start_router()  # same port
            # a session opened now connects at once: it times the swarm's own return, which
            # `seen` (declared before the outage, reconnecting like the others) would bound
            # by its own retry period
            fresh = Traffic()
            with Bus(ep) as bus2:
                bus2.subscribe(t.truth, fresh.on_truth)
                bus2.subscribe("swarm/robot/*/cmd", fresh.on_cmd)
                first_truth = wait_for(lambda: fresh.truth_since(t_up), RESUME_BOUND,
                                       "truth after the router came back", every=0.01)[0]
                cmds = wait_for(lambda: len(c := fresh.first_cmds_since(t_up)) == N and c,
                                RESUME_BOUND, "every robot's commands after the router came back", every=0.01)
            assert first_truth[1] > last_tick
            # and the subscribers declared before the outage are back too
            old_truth = wait_for(lambda: seen.truth_since(t_up), RESUME_BOUND,
                                 "truth on the subscriber declared before", every=0.01)[0]
            old_cmds = wait_for(lambda: len(c := seen.first_cmds_since(t_up)) == N and c,
                                RESUME_BOUND, "commands on the subscriber declared before", every=0.01)
            time.sleep(3.0)  # it keeps going, not one last burst
            after = seen.truth_since(t_up)
            ticks = [k for _, k in after]
            assert ticks[-1] - ticks[0] >= 50, ticks[-5:]  # 1 s of 50 Hz ticks, at least
            assert ticks == sorted(ticks)
            assert len(seen.first_cmds_since(time.monotonic() - 1.0)) == N
            alive = bus.alive_now(t.alive_role("robot"), timeout=1.0)
            assert {t.robot_id_of(k) for k in alive} == ROBOTS
            assert launcher.proc.poll() is None, launcher.err[-10:]
            assert set(swarm_pids(marker)) == pids  # nobody restarted, nobody gone
            print(f"\nrouter down {t_up - t_kill:.2f} s; from its restart: first truth "
                  f"{(first_truth[0] - t_up) * 1e3:.0f} ms (tick {last_tick} -> "
                  f"{first_truth[1]}), every robot's commands "
                  f"{(max(cmds.values()) - t_up) * 1e3:.0f} ms "
                  f"({', '.join(f'R{r} {(v - t_up) * 1e3:.0f}' for r, v in sorted(cmds.items()))}"
                  f" ms); on a session declared before the outage: truth "
                  f"{(old_truth[0] - t_up) * 1e3:.0f} ms, commands "
                  f"{(max(old_cmds.values()) - t_up) * 1e3:.0f} ms")
            keep("router-restart", "tests/test_router_restart.py", robots=N,
                 router_down_s=round(t_up - t_kill, 2),
                 truth_after_restart_ms=round((first_truth[0] - t_up) * 1e3),
                 every_robots_cmd_after_restart_ms=round((max(cmds.values()) - t_up) * 1e3),
                 old_session_truth_ms=round((old_truth[0] - t_up) * 1e3),
                 old_session_cmds_ms=round((max(old_cmds.values()) - t_up) * 1e3))
    finally:
        if launcher.proc.poll() is None:
            launcher.proc.send_signal(signal.SIGTERM)  # a clean stop closes the recording
    assert launcher.wait(timeout=30) == 0, launcher.err[-10:]

    # What the supervisor made of it: with the router gone its session loses every robot's
    # token at once, so it declares them all lost (and re-plans down to nothing); once the
    # router is back they come back, and the S in force must hold the whole team again.
    run = load(rec)
    live = [e for e, _ in run.live_events()]
    lost = {e.robot for e in live if e.kind == "robot_lost"}
    back = {e.robot for e in live if e.kind == "robot_up" and e.info.get("back")}
    assert lost == ROBOTS and back == ROBOTS, [(e.kind, e.robot) for e in live]
    final = max((f for _, f in run.formations), key=lambda f: f.version)
    assert len(final.teams) == 1 and set(final.teams[0]["rows"]) == ROBOTS, final
    first = min((f for _, f in run.formations), key=lambda f: f.version)
    print(f"supervisor: {sum(e.kind == 'formation' for e in live) - 1} re-plans over the "
          f"outage; S v{first.version} lead {first.teams[0]['lead']} -> S v{final.version} "
          f"lead {final.teams[0]['lead']}, rows {final.teams[0]['rows']}")
    # whatever order the tokens went and came back in, the whole team back is the S designed
    assert same_rows(final, first), (first, final)
