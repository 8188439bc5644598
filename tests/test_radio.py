"""The radio model of radio mode: per link and broadcast, loss, delay and jitter, fixed by
(seed, link, tick) so that a lockstep run repeats; and what it does to a formation."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from agents.cycle import heard, latency, newest_usable, pose_window
from swarm import messages as m
from swarm import scenario as sc
from swarm.recording import error_series, load
from tests.helpers import ROOT, find_free_port


def scenario(loss=0.0, delay=0.0, jitter=0.0, dt=0.02) -> sc.Scenario:
    return dataclasses.replace(sc.default(3, "triangle"), dt=dt,
                               radio=sc.Radio(loss, delay, jitter))


def poses(ticks) -> dict[int, m.Pose]:
    return {k: m.Pose(k, k * 0.02, float(k), 0.0, 0.0, 0.3) for k in ticks}


def test_no_radio_effects_use_the_last_tick():
    s = scenario()
    assert newest_usable(s, 1, 2, poses(range(10)), 9).tick == 9
    assert newest_usable(s, 1, 2, poses(range(10)), 20) is None  # all older than the window
    assert pose_window(s) == 8


def test_loss_rate_is_the_one_set_and_independent_per_link():
    s = scenario(loss=0.3)
    got = np.array([[heard(s, 1, f, k) for k in range(20000)] for f in (2, 3)])
    assert abs(1 - got.mean() - 0.3) < 0.01
    assert (got[0] != got[1]).mean() > 0.3  # two links lose different broadcasts


def test_a_fixed_delay_shifts_by_its_ticks():
    s = scenario(delay=0.1)  # 5 ticks at 20 ms
    assert pose_window(s) == 13
    assert newest_usable(s, 1, 2, poses(range(30)), 29).tick == 24
    assert newest_usable(s, 1, 2, poses(range(3)), 2) is None  # nothing has arrived yet


def test_jitter_spreads_the_delay_within_its_bounds():
    s = scenario(delay=0.1, jitter=0.04)
    lat = np.array([latency(s, 1, 2, k) for k in range(5000)])
    assert lat.min() >= 0.06 - 1e-12 and lat.max() <= 0.14 + 1e-12
    assert abs(lat.mean() - 0.1) < 0.003 and lat.std() > 0.02
    q = poses(range(400))
    ages = {n - newest_usable(s, 1, 2, q, n).tick for n in range(40, 400)}
    assert ages <= set(range(3, 8)) and len(ages) > 2
    assert latency(scenario(delay=0.01, jitter=0.05), 1, 2, 7) >= 0.0


def test_delay_is_checked():
    with pytest.raises(sc.ScenarioError, match="radio.delay"):
        sc.from_dict({"radio": {"delay": 4.0, "jitter": 2.0},
                      "team": [{"formation": "triangle", "robots": [1, 2, 3]}]})


RUN = ROOT / "scenarios" / "radio-loss.toml"


@pytest.mark.parametrize("radio, engine", [
    # the radio model lives in the robot's cycle (agents/cycle.py), which both engines step
    # alike (tests/test_inproc.py): the 30 % loss in the in-process engine, in 3 s, and
    pytest.param("loss = 0.3", "inproc", id="loss = 0.3-inproc"),
    # a lossy, slow, jittery radio through the real processes (the robot's ring of its
    # leader's broadcasts and the pose window sized by the delay)
    pytest.param("loss = 0.1\ndelay = 0.1\njitter = 0.05", "distributed", marks=pytest.mark.e2e,
                 id="loss = 0.1\ndelay = 0.1\njitter = 0.05"),
])
def test_hexagon_forms_through_a_poor_radio(spawn, tmp_path, radio, engine):
    """Issue 8: with 30 % of the broadcasts lost the hexagon still forms (mean error under
    0.2 m over the last 10 s of a 60 s lockstep run); and so through a slow, jittery one."""
    text = RUN.read_text().replace("[radio]\nloss = 0.3", "[radio]\n" + radio)
    assert radio in text
    scen = tmp_path / "radio.toml"
    scen.write_text(text)
    rec = tmp_path / "radio.mcap"
    bus = (["--engine", "inproc"] if engine == "inproc"
           else ["--listen", f"tcp/127.0.0.1:{find_free_port()}"])
    up = spawn([sys.executable, "-m", "swarm.cli", "up", "--quiet", "--scenario", str(scen),
                *bus, "--record", str(rec)])
    assert up.wait(timeout=110) == 0, up.err[-10:]
    t, err = map(np.array, error_series(load(rec, with_states=False)))
    last = err[t >= t[-1] - 10.0]
    print(f"{radio.replace(chr(10), ', ')}: mean formation error over the last 10 s "
          f"{last.mean():.3f} m, max {last.max():.3f} m")
    assert t[-1] > 59.0 and last.mean() < 0.2
