"""An example swarm plugin: one formation generator, one heading term, one robot platform.

Installed (`pip install examples/swarm-plugin-example`), its entry points (pyproject.toml)
make them known by name; without installing, `--plugin swarm_plugin_example` with this
folder on PYTHONPATH does the same through SWARM_EXTENSIONS below.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from swarm.bodies import Body
from swarm.params import paper_sim
from swarm.plugins import Platform, Term, TermContext

ARROW_SPACING = 1.2  # m between a robot and the one it follows
ARROW_ANGLE = math.pi / 6  # rad: each arm 30 degrees off the heading


def arrow(n: int) -> list[list[float]]:
    """Arrowhead: two arms 30 degrees off the heading, 1.2 m apart, the lead robot at the tip.

    A generator gets the team's size n and returns n rows [leader, dpsi, l] for robots 1..n
    (or a swarm.formation.Formation); swarm checks them as any matrix."""
    rows = [[0, 0.0, 0.2]]  # the lead robot: its stop distance from the target
    for i in range(2, n + 1):
        inner = 1 if i <= 3 else i - 2  # the robot ahead of it on its own arm
        rows.append([inner, ARROW_ANGLE if i % 2 == 0 else -ARROW_ANGLE, ARROW_SPACING])
    return rows


class Compass(Term):
    """A force-let drawing the heading to a fixed direction, as a wind or a slope would:
    -strength sin(phi - direction), the form of eq. (3). `direction` in rad (world frame:
    the frame of the robot's dead reckoning), `strength` in 1/s."""

    def __init__(self, direction: float = math.pi / 2, strength: float = 0.5):
        for name, x in (("direction", direction), ("strength", strength)):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ValueError(f"{name}: expected a number, got {x!r}")
        if strength < 0:
            raise ValueError(f"strength: must be >= 0, got {strength!r}")
        self.direction, self.strength = float(direction), float(strength)

    def heading(self, phi, ctx: TermContext):
        # np.sin takes a float or the array of headings the attractor search passes
        return -self.strength * np.sin(phi - self.direction)


def minibot_params(dt: float):
    """The paper-sim dynamics, slower and with a shorter obstacle reach, for a 12 cm robot."""
    return replace(paper_sim(dt), v_cruise=0.15, v_max=0.3, beta2=0.08, v_approach=0.15,
                   v_stand=0.02, arrival_radius=0.03)


MINIBOT = Platform(
    body=Body(name="minibot", diameter=0.12, wheel_base=0.10,
              sensor_angles=tuple(math.radians(a) for a in (-90, -45, 0, 45, 90)),
              sensor_width=math.radians(40), range_min=0.01, range_max=0.30,
              max_speed=0.3, noise=0.0),
    params=minibot_params,
    about="12 cm disc, five IR sensors over the front half, 0.3 m/s",
)

# what `--plugin swarm_plugin_example` reads: the same objects as the entry points
SWARM_EXTENSIONS = {
    "formations": {"arrow": arrow},
    "terms": {"compass": Compass},
    "platforms": {"minibot": MINIBOT},
}
