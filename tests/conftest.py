"""Shared fixtures and hooks: free ports, child processes that are always reaped, a router
process. What they are built on (and what test modules share) lives in tests/helpers.

Every test is bounded by pytest-timeout (pyproject: `timeout`, or a test's own
`@pytest.mark.timeout`): past it the test fails with its stack, its children are reaped by
their fixtures, and the rest of the run goes on.
"""

from __future__ import annotations

import sys

import pytest

from tests.helpers import Child, find_free_port


@pytest.fixture
def free_port() -> int:
    return find_free_port()


@pytest.fixture
def spawn():
    """spawn(args, env, cwd) -> Child; every child is killed at teardown, pass or fail."""
    children: list[Child] = []

    def start(args: list[str], env: dict[str, str] | None = None, cwd=None) -> Child:
        child = Child([str(a) for a in args], env=env, cwd=cwd)
        children.append(child)
        return child

    yield start
    for child in children:
        child.kill()


@pytest.fixture
def start_router(spawn):
    """start_router(*extra_args) -> endpoint of a new router process on a free port."""
    def start(*extra: str) -> str:
        endpoint = f"tcp/127.0.0.1:{find_free_port()}"
        child = spawn([sys.executable, "-m", "swarm.bus", "--listen", endpoint, *extra])
        child.expect("router listening on", timeout=20)
        return endpoint
    return start


@pytest.fixture
def router(start_router) -> str:
    """A router process on a free loopback port; its endpoint."""
    return start_router()


def pytest_collection_modifyitems(config, items):
    # The suite runs on two xdist workers (pyproject addopts). Tests that measure or bound
    # wall-clock time share one group, so one worker runs them one after another and never two
    # side by side; the other worker takes the rest (lockstep runs, whose results do not depend
    # on load, and the unit tests).
    for item in items:
        if item.get_closest_marker("timing") is not None:
            item.add_marker(pytest.mark.xdist_group("timing"))
