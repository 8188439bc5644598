"""One set of defaults: the shipped scenarios run on their platform's parameters, so what
they show is what a user's own scenario gets. A scenario may set a controller parameter only
to show that one parameter, and says so here."""

from __future__ import annotations

import tomllib

import pytest

from tests.helpers import ROOT

SCEN = ROOT / "scenarios"
# scenario -> why it sets controller parameters (none today: every shipped scenario runs on
# its platform's defaults, chosen on the gauntlet's tuning seeds)
SHOWS_A_PARAMETER: dict[str, str] = {}


@pytest.mark.parametrize("path", sorted(SCEN.glob("*.toml")), ids=lambda p: p.stem)
def test_no_scenario_tunes_the_controller(path):
    data = tomllib.loads(path.read_text())
    if path.stem in SHOWS_A_PARAMETER:
        assert data.get("params"), f"{path.stem} is listed as showing a parameter and sets none"
        return
    assert "params" not in data, (f"{path.name} sets [params] {sorted(data['params'])}: "
                                  "scenarios run on the platform's defaults (swarm/params.py)")


def test_the_exceptions_exist():
    for name in SHOWS_A_PARAMETER:
        assert (SCEN / f"{name}.toml").is_file(), name
