"""The search that finds close robots (world/neighbours.py) gives exactly what the all-pairs
matrix gives: the same pairs in the same order, and so the same IR readings and contacts, to
the last bit."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.bodies import body
from world import neighbours
from world.kinematics import resolve_contacts, unicycle_step
from world.neighbours import close_pairs
from world.obstacles import Obstacle, geometry
from world.sensors import ir_readings


def dense(x, y, d, self_pairs=True):
    ddx, ddy = x[:, None] - x, y[:, None] - y
    near = ddx * ddx + ddy * ddy <= d * d
    if not self_pairs:
        np.fill_diagonal(near, False)
    return np.nonzero(near)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 300), spread=st.floats(0.5, 40.0), d=st.floats(0.05, 3.0),
       seed=st.integers(0, 2**32 - 1), self_pairs=st.booleans(), on_grid=st.booleans())
def test_close_pairs_are_the_dense_matrix_pairs(n, spread, d, seed, self_pairs, on_grid):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-spread, spread, (2, n))
    if on_grid:  # points exactly d apart: the boundary case
        x, y = np.round(x / d) * d, np.round(y / d) * d
    i, j = close_pairs(x, y, d, self_pairs)
    ri, rj = dense(x, y, d, self_pairs)
    assert np.array_equal(i, ri) and np.array_equal(j, rj)


def test_a_crowd_has_pairs_beyond_the_diagonal():
    # the test above must see crowds, not only points far apart
    x, y = np.random.default_rng(1).uniform(0, 10, (2, 200))
    i, j = close_pairs(x, y, 1.0, self_pairs=False)
    assert len(i) > 200 and not (i == j).any()


def crowd(n=240, seed=3):
    """n robots packed a little over a body apart, with posts and a box among them."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n] * 0.45
    poses = np.column_stack([g + rng.normal(0, 0.03, g.shape), rng.uniform(-np.pi, np.pi, n)])
    obstacles = [Obstacle("circle", (2.0, 2.0), radius=0.3),
                 Obstacle("rect", (4.0, 1.5), size=(0.8, 0.4), angle=0.4)]
    return poses, geometry(obstacles, 0.0)


def both_ways(monkeypatch, f):
    """f() as it runs, then with every robot in the whole-matrix path (what the world did
    before the pair search, and still does up to DENSE_MAX robots)."""
    out = f()
    monkeypatch.setattr(neighbours, "DENSE_MAX", 10**9)
    return out, f()


def test_ir_readings_through_the_tree_are_the_dense_ones(monkeypatch):
    b = body("paper-sim")
    poses, (segs, circs) = crowd()
    active = np.ones(len(poses), bool)
    active[::7] = False

    def read():
        return ir_readings(poses, b, segs, circs, rng=np.random.default_rng(5), active=active)

    fast, full = both_ways(monkeypatch, read)
    assert (fast < b.range_max).mean() > 0.2  # robots see each other
    assert np.array_equal(fast, full)


@pytest.mark.parametrize("packed", [False, True])
def test_contacts_through_the_tree_are_the_dense_ones(monkeypatch, packed):
    b = body("paper-sim")
    old, (segs, circs) = crowd()
    rng = np.random.default_rng(9)
    if packed:  # rows of robots a centimetre apart, jostled by a centimetre or two: contacts
        # by fractions of a millimetre, where a pair missed would show
        old[:, 0] = (np.arange(len(old)) % 40) * 0.31
        old[:, 1] = (np.arange(len(old)) // 40) * 0.5
        new = old + np.column_stack([rng.uniform(-0.02, 0.02, len(old)), np.zeros((len(old), 2))])
    else:
        new = unicycle_step(old, rng.uniform(0.5, 2.0, len(old)), rng.normal(0, 2, len(old)),
                            0.1)
    active = np.ones(len(old), bool)
    active[5] = False

    def resolve():
        return resolve_contacts(old, new, b.radius, segs, circs, active_mask=active)

    (fast, hit), (full, hit_full) = both_ways(monkeypatch, resolve)
    assert 0 < hit.sum() < len(old)  # robots ran into each other, not all of them
    assert np.array_equal(fast, full) and np.array_equal(hit, hit_full)


@pytest.mark.parametrize("n", [1, 2, 129])
def test_contacts_of_small_and_threshold_teams(monkeypatch, n):
    b = body("paper-sim")
    old = np.column_stack([np.arange(n) * 0.35, np.zeros(n), np.zeros(n)])
    new = old.copy()
    new[1::2, 0] -= 0.1  # every other robot backs into the one behind it

    def resolve():
        return resolve_contacts(old, new, b.radius, np.zeros((0, 4)), np.zeros((0, 3)))

    (fast, hit), (full, hit_full) = both_ways(monkeypatch, resolve)
    assert np.array_equal(fast, full) and np.array_equal(hit, hit_full)
    assert hit.any() == (n > 1)
