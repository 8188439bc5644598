"""The supervisor's view of who is alive, with an in-memory bus: a presence re-check must not
bring back a robot that was lost, or killed, while its query was out (its reply still names
the robot), which published an S with a dead robot in it at a moment set by the wall clock."""

from __future__ import annotations

import threading

from swarm import messages as m
from swarm import run_seal, scenario
from swarm.supervisor.supervisor import Supervisor
from swarm.topics import Topics


class MemoryBus:
    """What the supervisor's logic calls on a bus, kept in memory."""

    def __init__(self, t: Topics):
        self.t = t
        self.sent: list[tuple[str, bytes]] = []
        self.tokens: set[int] = set()
        self.during_query = None  # called while a liveliness query is "out"

    def put(self, key, payload, block=False):
        self.sent.append((key, payload))

    def alive_now(self, key, timeout=1.0):
        reply = [self.t.alive("robot", rid) for rid in sorted(self.tokens)]
        if self.during_query is not None:
            self.during_query()
        return reply

    def versions(self) -> list[int]:
        return [m.FormationMsg.from_wire(p).version for k, p in self.sent
                if k == self.t.formation]

KEY, SEAL = run_seal.new_key()  # the world's, as a world process draws it


def start(n: int = 4):
    t = Topics("swarm")
    bus = MemoryBus(t)
    sup = Supervisor(scenario.default(n, "column"), bus, t, on_failure="reshape")
    sup.authority.publish("start")
    for rid in range(1, n + 1):
        bus.tokens.add(rid)
        sup.presence.on_liveliness(t.alive("robot", rid), True)
    return sup, bus, t


def test_a_killed_robot_whose_token_lingers_is_not_brought_back():
    sup, bus, t = start()
    sup.control.kill(2)
    assert 2 not in sup.presence.alive
    after_kill = bus.versions()
    sup.presence.recheck()  # the process is still going down: its token is still there
    assert 2 not in sup.presence.alive
    assert bus.versions() == after_kill
    assert all(2 not in team["rows"] for team in sup.authority.msg.teams)


def test_a_robot_lost_while_the_query_was_out_stays_lost():
    sup, bus, t = start()
    bus.during_query = lambda: sup.presence.on_liveliness(t.alive("robot", 3), False)
    sup.presence.recheck()  # its reply was made before the loss, and names robot 3
    assert 3 not in sup.presence.alive
    assert all(3 not in team["rows"] for team in sup.authority.msg.teams)


def test_a_killed_robot_started_again_is_back():
    sup, bus, t = start()
    sup.control.kill(2)
    sup.presence.on_liveliness(t.alive("robot", 2), False)
    before = len(bus.versions())
    sup.presence.on_liveliness(t.alive("robot", 2), True)  # a new process, a new token
    assert 2 in sup.presence.alive
    assert len(bus.versions()) == before + 1
    assert any(2 in team["rows"] for team in sup.authority.msg.teams)


def test_a_lost_robot_found_by_a_later_recheck_is_back():
    sup, bus, t = start()
    sup.presence.on_liveliness(t.alive("robot", 3), False)
    sup.presence.recheck()  # a later query that names it: the liveliness subscriber missed its return
    assert 3 in sup.presence.alive


def world_events(bus, t) -> list[str]:
    return [m.Event.from_wire(p).kind for k, p in bus.sent
            if k == t.event and m.Event.from_wire(p).kind.startswith("world_")]


WORLD = "swarm/alive/world/0"


def world_gone(monkeypatch, grace: float):
    """A supervisor that saw the world's token come, then go."""
    from swarm.supervisor import presence

    monkeypatch.setattr(presence, "WORLD_GRACE", grace)
    sup, bus, t = start()
    sup.presence.on_world_liveliness(WORLD, True)
    info = m.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", 0.02, (1, 2), (), SEAL)
    sup.intake.on_sample(t.world_info, info.to_wire(), None)
    sup.presence.on_world_liveliness(WORLD, False)
    return sup, bus, t


def test_the_world_ending_its_run_is_not_a_world_lost(monkeypatch):
    """Its token may go before its closing report arrives: the report, within the grace,
    makes the loss the end of the run."""
    sup, bus, t = world_gone(monkeypatch, 0.2)
    end = m.Event(60.0, m.RUN_END, None, {"ticks": 3000, run_seal.KEY: KEY}).to_wire()
    sup.intake.on_sample(t.event, end, None)
    threading.Event().wait(0.5)
    assert world_events(bus, t) == ["world_up"]


def test_a_closing_report_without_the_worlds_key_does_not_end_the_run(monkeypatch):
    """Another session's report (run_seal): the world's loss stands, and re-plans go on."""
    sup, bus, t = world_gone(monkeypatch, 0.2)
    forged = m.Event(60.0, m.RUN_END, None, {"ticks": 3000, run_seal.KEY: "0" * 32}).to_wire()
    sup.intake.on_sample(t.event, forged, None)
    threading.Event().wait(0.5)
    assert world_events(bus, t) == ["world_up", "world_lost"]
    assert not sup.presence.run_over and sup.decoder.total_bad == 1


def test_a_world_that_goes_without_a_closing_report_is_lost(monkeypatch):
    sup, bus, t = world_gone(monkeypatch, 0.2)
    threading.Event().wait(0.5)
    assert world_events(bus, t) == ["world_up", "world_lost"]
    sup.presence.on_world_liveliness(WORLD, False)  # nothing new: still lost
    sup.presence.on_world_liveliness(WORLD, True)
    assert world_events(bus, t) == ["world_up", "world_lost", "world_up"]


def test_a_world_back_within_the_grace_was_lost_all_the_same(monkeypatch):
    sup, bus, t = world_gone(monkeypatch, 30.0)
    sup.presence.on_world_liveliness(WORLD, True)  # a lease lapse: recorded at once, not after 30 s
    assert world_events(bus, t) == ["world_up", "world_lost", "world_up"]
