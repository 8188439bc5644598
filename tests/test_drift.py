"""tools/drift's measure on hand-made truth and states with a known answer: a follower that
places its leader 3 cm off on a 15 cm row is 20 % off, and the lead robot's travel is its
true path."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from swarm import messages as m
from tools import drift

ROWS = {1: (0, 0.0, 0.0), 2: (1, 0.0, 0.15)}


def fake_run(estimate_off: float) -> SimpleNamespace:
    """Robot 1 drives east at 0.1 m/s for 30 ticks of 0.1 s; robot 2 follows 0.15 m behind,
    heading east, and believes its leader `estimate_off` further ahead than it is."""
    truth, states = [], []
    for k in range(30):
        x = 0.01 * k
        robots = {1: (x, 0.0, 0.0, 0.1), 2: (x - 0.15, 0.0, 0.0, 0.1)}
        truth.append(SimpleNamespace(tick=k, t=0.1 * k, robots=robots))
        states.append(m.State(tick=k, t=0.1 * k, phi=0.0, speed=0.1, omega=0.0, mode="column",
                              leader=1, obstacle=False, u_obs=0.0, v_des=0.1, attractors=[],
                              repellers=[], psi=0.0, l=0.15 + estimate_off))
    s = SimpleNamespace(teams=({"lead": 1, "rows": ROWS},), version=1)
    return SimpleNamespace(truth=truth, states={2: states}, formations=[(0.0, s)],
                           formation_at=lambda t: s)


def test_placing_error_and_lead_travel():
    run = fake_run(0.03)
    travel = drift.lead_travel(run)
    assert travel[29] == pytest.approx(0.29)
    errs = drift.placing_errors(run)
    assert len(errs) == 30
    assert all(e == pytest.approx(0.2) for _, e in errs)
    assert drift.by_travel(errs)[0] == pytest.approx(0.2)
    assert drift.by_travel(errs)[1:] == [None] * (drift.BINS - 1)  # it went 0.29 m
    assert all(e == pytest.approx(0.0, abs=1e-12) for _, e in drift.placing_errors(fake_run(0.0)))


def test_table_names_both_cases():
    runs = [{"case": c, "passed": c == "exact", "time_to_formation": 20.0, "collisions": 0,
             "error_by_travel": [0.01 if c == "exact" else 0.05] + [None] * (drift.BINS - 1)}
            for c in drift.CASES]
    lines = drift.table({"summary": drift.summary(runs)})
    assert lines[2].startswith("| exact | 1 | 1 | 1 | 0 | 1.0 |")
    assert lines[3].startswith(f"| drift {drift.KHEPERA_DRIFT[0]:g}, {drift.KHEPERA_DRIFT[1]:g}"
                               " rad/m | 1 | 0 | 1 | 0 | 5.0 |")
