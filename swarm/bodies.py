"""Robot bodies of the three platforms: size, wheel base and distance-sensor layout.

Shared by the world (which ray-casts the sensors against this body) and the robot (which
erects one force-let per sensor), so it lives in `swarm/`, not in `agents/` or `world/`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from swarm import plugins


# slots: an attribute of a slotted class is read several times faster than one of a dict
@dataclass(frozen=True, slots=True)
class Body:
    name: str
    diameter: float  # m
    wheel_base: float  # m, D_wheels of Appendix A
    sensor_angles: tuple[float, ...]  # rad, mounting angle theta_s relative to the heading
    sensor_width: float  # rad, angular width dtheta of each sensor
    range_min: float  # m, readings below are clipped here
    range_max: float  # m, a reading of range_max means "nothing seen"
    max_speed: float  # m/s, wheel saturation
    noise: float  # relative std of an IR reading (0 = exact)
    # m, centre to centre: the farthest robot the camera of vision mode finds. Sect. 5.3
    # gives no figure, only that it works "in our arena"; ours is the 8 m square of the
    # Sect. 5.3 scenarios, about 27 body diameters, and a Khepera's the same in diameters
    camera_range: float = 8.0
    # the wheels' systematic odometry error, (scale error, heading bias in rad per metre
    # travelled; world/kinematics.py odometry): what a scenario's `odometry_drift` defaults to
    odometry_drift: tuple[float, float] = (0.0, 0.0)

    # derived, set once: a controller reads them several times a cycle, and a property's call
    # cost more than the rest of what it reads
    radius: float = field(init=False)
    # the sensors that look backwards (mounted beyond 90 degrees), by index
    rear_sensors: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", self.diameter / 2)
        object.__setattr__(self, "rear_sensors", tuple(
            k for k, a in enumerate(self.sensor_angles) if math.cos(a) < -1e-9))


def _deg(*a: float) -> tuple[float, ...]:
    return tuple(math.radians(x) for x in a)


BODIES: dict[str, Body] = {
    # Sect. 5.1: 30 cm disc, nine IR sensors 30 deg apart around the front, up to 60 cm.
    # The wheel base is not given; 26 cm suits a 30 cm disc with its wheels inside.
    "paper-sim": Body(
        name="paper-sim", diameter=0.30, wheel_base=0.26,
        sensor_angles=_deg(-120, -90, -60, -30, 0, 30, 60, 90, 120),
        sensor_width=math.radians(30), range_min=0.0, range_max=0.60,
        max_speed=1.0, noise=0.0,
    ),
    # Sect. 5.2: Khepera I, about 6 cm (5.5 cm), six front IR sensors reading 2 to 5.5 cm;
    # the mounting angles are those of the Khepera's six front proximity sensors.
    "khepera": Body(
        name="khepera", diameter=0.055, wheel_base=0.053,
        sensor_angles=_deg(-85, -45, -10, 10, 45, 85),
        sensor_width=math.radians(30), range_min=0.02, range_max=0.055,
        max_speed=0.1, noise=0.05, camera_range=1.5,
        # 1 % of the distance and 0.02 rad per metre: docs/paper.md, "Drift as wheels have it"
        odometry_drift=(0.01, 0.02),
    ),
    # Sect. 5.3: the in-house "Gusmao" robots, 30 cm, nine Sharp GP2D12 (10 to 80 cm).
    "gusmao": Body(
        name="gusmao", diameter=0.30, wheel_base=0.26,
        sensor_angles=_deg(-120, -90, -60, -30, 0, 30, 60, 90, 120),
        sensor_width=math.radians(30), range_min=0.10, range_max=0.80,
        max_speed=0.5, noise=0.03,
    ),
}


def body(name: str) -> Body:
    """The body of a platform: built in, or a plugin's (swarm.plugins.Platform)."""
    if name in BODIES:
        return BODIES[name]
    found = plugins.get("platforms", name)
    if found is None:
        raise ValueError(f"robot: {plugins.unknown('platforms', name, list(BODIES))}")
    return found.obj.body


def is_platform(name: str) -> bool:
    """Whether `name` is a platform, built in or a plugin's (PluginError if that plugin is
    broken)."""
    return name in BODIES or plugins.get("platforms", name) is not None


def platform_names() -> list[str]:
    """Every platform: the builtins, then the plugins' (all loaded)."""
    return list(BODIES) + list(plugins.available("platforms", list(BODIES)))
