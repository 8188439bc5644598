"""The gauntlet's draws: valid scenarios, a function of (family, seed) alone, on the
platform's defaults, and long enough for the team to settle after its lead arrives."""

import math

import pytest

from swarm import params
from swarm import scenario as sc
from tools import gauntlet_draws as gd

SEEDS = range(1, 16)


@pytest.mark.parametrize("family", gd.FAMILIES)
def test_every_draw_is_a_valid_scenario_without_parameters(family):
    for seed in SEEDS:
        data = gd.draw(family, seed)
        assert "params" not in data and all("params" not in t for t in data["team"])
        sc.from_dict(data, name=data["name"])  # raises on a bad draw


@pytest.mark.parametrize("family", gd.FAMILIES)
def test_a_draw_depends_on_its_family_and_seed_alone(family):
    assert gd.draw(family, 7) == gd.draw(family, 7)
    assert gd.draw(family, 7) != gd.draw(family, 8)


@pytest.mark.parametrize("family", [f for f in gd.FAMILIES if f != "khepera"])
def test_a_run_lasts_until_its_team_settled_after_the_lead_arrived(family):
    v = params.for_platform("paper-sim", 0.02).v_cruise
    floor = gd.DURATION + (10.0 if family == "crossing" else 0.0)
    longer = 0
    for seed in SEEDS:
        data = gd.draw(family, seed)
        way = max(math.dist(t["start"]["at"], t["target"]) for t in data["team"])
        assert data["duration"] >= floor
        assert data["duration"] >= way / v + gd.SETTLE - 0.05
        longer += data["duration"] > floor
    assert longer  # the rule, not the floor, sets most lengths (18-28 m at 0.4 m/s)


def test_a_khepera_run_keeps_its_own_length():
    assert {gd.draw("khepera", s)["duration"] for s in SEEDS} == {gd.KHEPERA_DURATION}
