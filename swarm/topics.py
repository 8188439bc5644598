"""Zenoh key expressions of the swarm, built in one place.

The prefix is configurable so that several swarms can share one router.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_PREFIX = "swarm"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class Topics:
    prefix: str = DEFAULT_PREFIX

    def sensors(self, rid: int) -> str:
        return f"{self.prefix}/robot/{rid}/sensors"

    def cmd(self, rid: int) -> str:
        return f"{self.prefix}/robot/{rid}/cmd"

    def pose(self, rid: int) -> str:
        return f"{self.prefix}/robot/{rid}/pose"

    def state(self, rid: int) -> str:
        return f"{self.prefix}/robot/{rid}/state"

    def control(self, rid: int) -> str:
        """Supervisor -> robot: stop / resume / exit orders."""
        return f"{self.prefix}/robot/{rid}/control"

    @property
    def all_cmd(self) -> str:
        return f"{self.prefix}/robot/*/cmd"

    @property
    def all_pose(self) -> str:
        return f"{self.prefix}/robot/*/pose"

    @property
    def truth(self) -> str:
        return f"{self.prefix}/world/truth"

    @property
    def world_info(self) -> str:
        """World -> all: obstacles and arena, published on change (for recorder and views)."""
        return f"{self.prefix}/world/info"

    @property
    def formation(self) -> str:
        return f"{self.prefix}/formation"

    @property
    def event(self) -> str:
        return f"{self.prefix}/event"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    # queryables
    @property
    def query_formation(self) -> str:
        return f"{self.prefix}/q/formation"

    @property
    def query_control(self) -> str:
        """Supervisor's control queryable: kill, stop, formation set, status."""
        return f"{self.prefix}/q/control"

    # liveliness
    def alive(self, role: str, rid: int | str) -> str:
        return f"{self.prefix}/alive/{role}/{rid}"

    def alive_role(self, role: str) -> str:
        return f"{self.prefix}/alive/{role}/*"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/**"

    def robot_id_of(self, key: str) -> int | None:
        """The robot id in `prefix/robot/{id}/...` or `prefix/alive/robot/{id}`, else None."""
        parts = key.split("/")
        p = self.prefix.split("/")
        rest = parts[len(p):]
        if parts[: len(p)] != p or len(rest) < 2:
            return None
        if rest[0] == "robot" or (rest[0] == "alive" and len(rest) >= 3 and rest[1] == "robot"):
            token = rest[1] if rest[0] == "robot" else rest[2]
            return int(token) if token.isdigit() else None
        return None
