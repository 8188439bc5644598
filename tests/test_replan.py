"""Re-planning S after failures: reassign (keep the shape) and reshape (a regular shape)."""

import math

import pytest

from swarm import formation as fm
from swarm.supervisor import replan


def test_reassign_lead_failure_gives_corrected_hex3():
    f = fm.preset("hex1")
    g = replan.reassign(f, f.slots(), {2, 3, 4, 5, 6})
    hex3 = fm.preset("hex3")
    assert g.lead == 2
    for i, (x, y) in hex3.slots().items():
        assert g.slots()[i] == pytest.approx((x, y), abs=0.01)


@pytest.mark.parametrize("name", ["hexagon", "hex1", "hex2", "pentagon"])
@pytest.mark.parametrize("dead", [1, 2, 3, 4])
def test_reassign_keeps_slots_and_no_leader_behind(name, dead):
    f = fm.preset(name)
    if dead not in f.rows:
        pytest.skip("robot not in this matrix")
    alive = set(f.rows) - {dead}
    g = replan.reassign(f, f.slots(), alive)
    assert set(g.rows) == alive and dead not in {r.leader for r in g.rows.values()}
    lead_xy = f.slots()[g.lead]
    design = f.slots()
    for i, (x, y) in g.slots().items():  # the same shape, seen from the new lead
        assert (x, y) == pytest.approx((design[i][0] - lead_xy[0], design[i][1] - lead_xy[1]),
                                       abs=1e-6)
    s = g.slots()
    for i, r in g.rows.items():
        if r.leader:
            assert s[r.leader][0] >= s[i][0] - 1e-6, (i, r)
    # untouched robots keep their rows
    for i, r in f.rows.items():
        if i in alive and r.leader in alive and r.leader != 0 and g.lead == f.lead:
            assert g.rows[i] == r


def test_reshape_survivors_on_a_regular_pentagon():
    f = fm.preset("hex1")
    poses = {i: (x, y, 0.0) for i, (x, y) in f.slots().items()}
    g = replan.reshape(f, {2, 3, 4, 5, 6}, poses)
    s = list(g.slots().values())
    d = sorted(math.dist(a, b) for k, a in enumerate(s) for b in s[k + 1:])
    assert d[:5] == pytest.approx([1.5] * 5, abs=1e-6)  # five sides of 1.5 m
    assert g.lead in (2, 3)  # the survivor nearest the old lead's place


def test_reassign_fits_a_returning_robot_back():
    f = fm.preset("hex1")
    g = replan.reassign(f, f.slots(), {1, 2, 3, 4, 5})
    h = replan.reassign(g, f.slots(), {1, 2, 3, 4, 5, 6})
    assert set(h.rows) == set(f.rows)
    assert h.slots()[6] == pytest.approx(f.slots()[6], abs=1e-6)
