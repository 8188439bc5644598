"""Which S a process takes (swarm/formation_intake.py): only a valid S of the live
supervisor's epoch; versions compare within an epoch; a restarted supervisor takes over."""

from __future__ import annotations

import math

import pytest

from swarm import formation as fm
from swarm import messages as m
from swarm.decoding import Decoder
from swarm.formation_intake import FormationIntake, epoch_of_token

HEX = fm.preset("hexagon")
KEY = "swarm/formation"
A, B, C = 11, 22, 33  # epochs


def team(f: fm.Formation = HEX, lead=None, rows=None) -> dict:
    return {"lead": f.lead if lead is None else lead, "target": (30.0, 0.0),
            "rows": f.to_wire_rows() if rows is None else rows, "name": f.name}


def s(version, epoch=A, *teams) -> m.FormationMsg:
    return m.FormationMsg(version, teams or (team(),), epoch)


def tok(epoch) -> str:
    return f"swarm/alive/supervisor/{epoch}"


def wire(msg: m.FormationMsg) -> bytes:
    return msg.to_wire()


# --- the check, the rules of `swarm formation set` -------------------------------------------

@pytest.mark.parametrize("msg, needle", [
    # the sample that bricked a swarm: no lead robot, robot 1 following itself at -1 m
    (m.FormationMsg(10**9, ({"lead": 5, "target": None, "rows": {1: (1, 0.0, -1.0)},
                             "name": None},)), "lead robot"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 2: (3, 0.0, 1.5)}, lead=1)), "leader 3 is not in the team"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 2: (3, 0.0, 1.5), 3: (2, 0.0, 1.5)}, lead=1)), "cycle"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 2: (1, 0.0, 0.0)}, lead=1)), "distance must be > 0"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 2: (1, 0.0, 1.5)}, lead=2)), "lead 2 is not"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 9: (1, 0.0, 1.5)}, lead=1)), "robot 9 is not in the swarm"),
    (s(1, A, team(rows={1: (0, 0.0, 1.5), 2: (1, 0.0, 1.5)}, lead=1),
       team(rows={2: (0, 0.0, 1.5), 3: (2, 0.0, 1.5)}, lead=2)), "robot 2 is in another team"),
    (s(0), "version: 0"),
    (s(fm.MAX_VERSION + 1), "version"),
    (s(1, -4), "epoch"),
])
def test_check_msg_refuses_with_one_line(msg, needle):
    with pytest.raises(fm.FormationError) as e:
        fm.check_msg(msg, range(1, 7))
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_check_msg_accepts_the_supervisors_s():
    two = s(3, A, team(fm.preset("triangle")), team(fm.preset("column").renumbered([4, 5, 6])))
    assert [f.lead for f in fm.check_msg(two, range(1, 7))] == [1, 4]
    assert len(fm.check_msg(s(1), range(1, 7))) == 1
    assert fm.check_msg(s(1, None), None)  # no epoch and any ids: valid, not ours to take


# --- the intake -------------------------------------------------------------------------------

def intake():
    return FormationIntake(Decoder("test", log_every=math.inf), range(1, 7))


def test_takes_only_valid_s_of_the_live_supervisor_and_counts_the_rest():
    i = intake()
    i.token(tok(A), True)
    assert i.offer(KEY, wire(s(1))) is not None
    bad = m.FormationMsg(10**9, ({"lead": 5, "target": None, "rows": {1: (1, 0.0, -1.0)},
                                  "name": None},), A)
    assert i.offer(KEY, wire(bad)) is None  # invalid, even with our epoch
    assert i.offer(KEY, wire(s(10**6, None))) is None  # no issuer
    for k in range(10):  # foreign epochs with huge versions
        assert i.offer(KEY, wire(s(10**9 + k, 1000 + k))) is None
    assert i.offer(KEY, b"\x93junk") is None
    assert i.newest().version == 1 and i.epoch == A
    assert i.offer(KEY, wire(s(2))) is not None  # ours goes on as before
    assert i.decoder.bad[KEY] == 2  # the invalid one and the undecodable one
    # not ours: the one without epoch, and the foreign ones once pushed out of the wait
    assert i.foreign == 1 + 10 - 4
    assert i.decoder.total_bad == 2 + i.foreign


def test_s_before_its_token_waits_for_it():
    i = intake()
    assert i.offer(KEY, wire(s(1))) is None
    assert i.newest() is None and i.wants_query() is False
    assert i.token(tok(A), True).version == 1
    assert i.newest().epoch == A


def test_restarted_supervisor_takes_over_and_a_second_one_does_not():
    i = intake()
    i.token(tok(A), True)
    i.offer(KEY, wire(s(5)))
    i.token(tok(B), True)  # a second token while ours lives (forged, or a stray supervisor)
    assert i.offer(KEY, wire(s(1, B))) is None and i.epoch == A
    i.token(tok(A), False)  # ours is gone: the other one, which waited, takes over
    assert i.epoch == B and i.newest().version == 1  # its own numbering, even from 1
    assert i.at_most(5).version == 1
    # a restart that goes on from the version in force keeps what was held below it
    i.token(tok(B), False)
    i.token(tok(C), True)
    assert i.wants_query()  # a live supervisor and nothing of it: ask
    assert i.offer(KEY, wire(s(2, C))).version == 2
    assert i.at_most(1).epoch == B and i.newest().epoch == C


def test_a_huge_version_in_a_foreign_epoch_locks_nothing_out():
    i = intake()
    i.token(tok(A), True)
    i.offer(KEY, wire(s(1)))
    i.offer(KEY, wire(s(fm.MAX_VERSION, B)))
    i.token(tok(A), False)
    i.token(tok(C), True)  # the next supervisor starts at 1 and is taken
    assert i.offer(KEY, wire(s(1, C))).epoch == C


def test_epoch_of_token():
    assert epoch_of_token("swarm/alive/supervisor/123") == 123
    assert epoch_of_token("swarm/alive/supervisor/x") is None
    assert epoch_of_token("swarm/alive/supervisor/" + "9" * 30) is None


def test_epoch_is_omitted_on_the_wire_when_none():
    assert b"epoch" not in s(1, None).to_wire()
    assert m.FormationMsg.from_wire(s(1, A).to_wire()).epoch == A
    assert m.FormationMsg.from_wire(s(1, None).to_wire()).epoch is None


def test_a_burst_of_overrides_keeps_the_version_a_lockstep_world_names():
    """A flood of foreign S makes the supervisor republish its S under a new version for
    each: more than KEEP of them between two ticks must not push out the version the world
    still names (the robots then had no S for a tick and stopped dead)."""
    from swarm.formation_intake import KEEP

    i = intake()
    i.token(tok(A), True)
    i.offer(KEY, wire(s(1)))
    col = fm.preset("column")
    assert i.offer(KEY, wire(s(2, A, team(col)))).version == 2  # a real change of S
    for v in range(3, 3 + 3 * KEEP):  # the same S, renumbered by the overrides
        assert i.offer(KEY, wire(s(v, A, team(col)))).version == v
    assert i.newest_version() == 2 + 3 * KEEP
    assert i.at_most(2).teams == (team(col),)  # the version named: still held, by content
    assert i.at_most(1).teams == (team(),)  # and the one before the change
    assert i.offer(KEY, wire(s(5))) is None  # older than the newest: not taken
    for v in range(100, 100 + 2 * KEEP):  # real changes push old ones out, as before
        i.offer(KEY, wire(s(v, A, team(col if v % 2 else HEX))))
    assert i.at_most(2) is None and i.at_most(100 + 2 * KEEP - 1) is not None
