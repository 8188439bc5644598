"""What a robot does at an obstacle that its sensors cannot resolve: readings clipped at the
sensor's shortest range, an obstacle that fills its front sensors whichever way it turns, and
slot tracking while the obstacle holds its heading off its way (issue 23: R3 against the box of
khepera-line-obstacle; robot 6 beside the failed lead's body in leader-failure-hex3-body)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from agents import dynamics as dyn
from agents.controller import Controller, Inputs
from swarm.bodies import body
from swarm.params import for_platform, hierarchy_holds

KB = body("khepera")
KP = for_platform("khepera", 0.06)
B = body("paper-sim")
P = for_platform("paper-sim", 0.02)


def _ir(b, seen: dict[float, float]):
    """Readings of body b: range_max everywhere but at the sensors mounted at the given
    angles (degrees)."""
    return tuple(seen.get(round(math.degrees(a)), b.range_max) for a in b.sensor_angles)


def test_a_reading_at_range_min_stops_the_robot():
    """Both front sensors of a Khepera at 2 cm, their shortest reading: the box may be
    touching, and eq. (24) gives 0, not range_min / t2c (2.9 mm/s, with which R3 crept into
    its box). `blind_contact` is the Khepera's default."""
    assert KB.range_min > 0 and KP.blind_contact and not P.blind_contact
    # both hits lie closer together than the robot is wide: with gap_width the opening
    # between them is a reading of its own, nearer than either (tests/test_contact_guard.py)
    kp = replace(KP, gap_width=0.0)
    c = Controller(kp, KB, np.random.default_rng(0), v=0.02, with_fixed_points=False)
    ir = _ir(KB, {-10: KB.range_min, 10: KB.range_min})
    o = c.step(Inputs(0.0, ir, 0.06, (0, 0.0, 0.0), target=(1.0, 0.0)))
    assert o.obstacle and o.v_des == 0.0
    # a centimetre beyond range_min the time to contact is the paper's, from that centimetre
    ir = _ir(KB, {-10: KB.range_min + 0.01, 10: KB.range_min + 0.01})
    o = c.step(Inputs(0.0, ir, 0.06, (0, 0.0, 0.0), target=(1.0, 0.0)))
    assert o.obstacle and o.v_des == pytest.approx(0.01 / KP.t2c_obs)


def test_a_box_against_the_shoulder_is_inside_the_repulsion_range():
    """R3 at 22.3 s: the box 12 deg right of its heading, its -85, -45 and -10 deg sensors at
    2.0 cm. Taken at 2 cm the force-lets were 40 deg wide and the potential (25) called the
    heading clear (u = -0.18), so the row's speed drove it in; at contact they are 52 deg."""
    ir = _ir(KB, {-85: 0.02, -45: 0.02, -10: 0.02})
    lets = dyn.obstacle_forcelets(ir, KB.sensor_angles, KP, KB.radius, KB.sensor_width,
                                  KB.range_max, KB.range_min)
    assert dyn.u_obstacles(0.0, 0.0, lets) > 0
    as_read = dyn.obstacle_forcelets(ir, KB.sensor_angles, KP, KB.radius, KB.sensor_width,
                                     KB.range_max)
    assert dyn.u_obstacles(0.0, 0.0, as_read) < 0  # what R3 went by
    sig = math.atan(math.tan(KB.sensor_width / 2) + 1.0)  # R / (R + 0)
    assert all(s == pytest.approx(sig) for _, _, s in lets)
    # the strength stays the reading's: the hierarchy (26) still holds at range_min
    assert max(lam for _, lam, _ in lets) == pytest.approx(KP.beta1 * math.exp(-0.02 / KP.beta2))
    assert hierarchy_holds(KP, KB.range_min)
    o = Controller(KP, KB, np.random.default_rng(0), with_fixed_points=False).step(
        Inputs(0.0, ir, 0.06, (0, 0.0, 0.0), target=(1.0, 0.0)))
    assert o.obstacle and o.v_des == 0.0


def _facing_a_wall(params, b, dt, seconds, phi0=0.01):
    """Closed loop of the heading alone: a lead robot with its target straight ahead behind
    an obstacle that fills its two front sensors at range_min whichever way it turns (the
    readings do not change with the heading), no noise. Its heading at every step."""
    c = Controller(replace(params, q_stoch=0.0), b, np.random.default_rng(0),
                   with_fixed_points=False)
    ir = _ir(b, {-10: b.range_min, 10: b.range_min})
    phi, out = phi0, []
    for _ in range(int(seconds / dt)):
        o = c.step(Inputs(phi, ir, dt, (0, 0.0, 0.0), target=(1.0, 0.0)))
        phi += o.omega * dt
        out.append(phi)
    return np.array(out)


def test_facing_an_obstacle_its_sensors_cannot_turn_from_the_robot_turns_away():
    """The force-lets turned with the robot cancel at every heading, and the target holds it
    facing the obstacle (heading back to 0 from 0.6 deg off: how R3 faced its box for 8 s);
    held where the encounter began, eq. (19)'s repeller is one and the robot turns away."""
    phi = _facing_a_wall(KP, KB, 0.06, 6.0)
    assert np.abs(phi).max() > 1.0  # rad: turned well away within 6 s
    # the frozen field of those readings: the attractors it turns towards lie beside the box
    lets = dyn.obstacle_forcelets(_ir(KB, {-10: 0.02, 10: 0.02}), KB.sensor_angles, KP,
                                  KB.radius, KB.sensor_width, KB.range_max, KB.range_min)
    att, rep = dyn.fixed_points(lambda ph: dyn.f_target(ph, 0.0, KP.lambda_tar)
                                + dyn.f_obstacles(ph, 0.0, lets))
    assert min(abs(r) for r in rep) < 0.05 and min(abs(a) for a in att) > 1.0


def test_the_encounter_term_is_zero_where_the_robot_has_not_turned():
    """Back at the heading where its encounter began, the robot steps exactly as eqs. (19)
    and (21) say, whatever it did in between (no noise here)."""
    kp = replace(KP, q_stoch=0.0, gap_width=0.0)  # eqs. (19), (21) alone: no gap reading
    ir = _ir(KB, {-10: 0.03, 10: 0.025, 45: 0.04})
    lets = dyn.obstacle_forcelets(ir, KB.sensor_angles, kp, KB.radius, KB.sensor_width,
                                  KB.range_max, KB.range_min)
    c = Controller(kp, KB, np.random.default_rng(5), with_fixed_points=False)
    for phi in (0.3, 0.5, 0.1, 0.3):
        o = c.step(Inputs(phi, ir, 0.06, (0, 0.0, 0.0), target=(1.0, 0.0)))
        assert o.obstacle
    assert o.omega == pytest.approx(dyn.f_target(0.3, 0.0, kp.lambda_tar)
                                    + dyn.f_obstacles(0.3, 0.3, lets), abs=1e-12)
    # turned away from where it began, the term pushes it on away (the world-fixed repeller)
    o = c.step(Inputs(0.5, ir, 0.06, (0, 0.0, 0.0), target=(1.0, 0.0)))
    assert o.omega > dyn.f_target(0.5, 0.0, kp.lambda_tar) + dyn.f_obstacles(0.5, 0.5, lets)


def _turned_from_a_box(params, ir):
    """R3 of khepera-line-obstacle turned away from its box: its slot (beside a leader 0.3 m
    off at cruise speed) 110 deg off its heading. The speed it settles to."""
    c = Controller(params, KB, np.random.default_rng(0), with_fixed_points=False)
    for _ in range(50):
        o = c.step(Inputs(2.2, ir, 0.06, (1, -math.pi / 2, 0.15), leader=(0.3, 0.5),
                          v_ref=KP.v_cruise, leader_phi=0.0))
    return o


def test_held_off_its_way_by_an_obstacle_a_khepera_drives_on_round_it():
    """Tracking's speed along a heading more than 90 deg off its velocity is negative: R3,
    turned away from its box, backed blind (no sensor behind, at v_reverse_max) into it again
    (347-422 collision ticks a seed). With `track_round` (the Khepera's default) the row's own
    speed holds there, forward: it drives on round the box."""
    assert KP.track_round and not P.track_round
    box = _ir(KB, {-85: 0.03, -45: 0.05})  # the box against its right side and behind
    o = _turned_from_a_box(KP, box)
    assert not o.obstacle  # its heading is clear of the box: eq. (24) is not in force
    assert o.v_des > 0.0 and o.speed > 0.0
    # as before, where it would back up however far from its slot (reverse_near = inf);
    # 0.3 m from its leader it is farther from its slot than reverse_near allows backing
    assert _turned_from_a_box(replace(KP, track_round=False, reverse_near=math.inf),
                              box).v_des < 0.0
    assert _turned_from_a_box(replace(KP, track_round=False), box).v_des == 0.0
    # in the open the same heading is a robot turning round, which does not drive away
    assert _turned_from_a_box(KP, _ir(KB, {})).v_des <= 0.0


def _beside_the_failed_lead(params, ir, seconds: float):
    """Robot 2 of leader-failure-reshape seed 1, 6 s after the lead failed: re-planned
    behind robot 3 (2.1 m off, 32 deg right of the world's x axis), its heading 97 deg right
    of it, the failed lead's body 0.17 m off its left side. Its output after `seconds`."""
    c = Controller(params, B, np.random.default_rng(0), with_fixed_points=False)
    for _ in range(round(seconds / 0.02)):
        o = c.step(Inputs(-1.69, ir, 0.02, (3, 0.94, 1.5), leader=(2.13, -0.56),
                          v_ref=P.v_cruise, leader_phi=0.0))
    return o


def test_a_follower_held_from_turning_round_to_its_slot_drives_round_what_holds_it():
    """Its slot is behind it, farther than reverse_near: it may not back there, and stands to
    turn round; the body on its left holds its heading from turning that way. It stood so to
    the end of the run (robot 2 and its follower 14 m off at 80 s, 1 of 10 seeds re-formed).
    Held for round_after, it drives on, forward, which turns the body behind it."""
    assert not P.track_round and 0 < P.round_after < 10
    body_left = _ir(B, {60: 0.25, 90: 0.18})
    o = _beside_the_failed_lead(P, body_left, P.round_after - 1.0)
    assert not o.obstacle and o.v_des == 0.0  # standing to turn round, as a robot in the open
    o = _beside_the_failed_lead(P, body_left, P.round_after + 1.0)
    assert not o.obstacle and o.v_des > 0.0 and o.speed > 0.0
    assert _beside_the_failed_lead(replace(P, round_after=math.inf), body_left, 10.0).v_des == 0.0
    # with something ahead as well it stands: driving on is for going round what is beside it
    # (a robot jammed among its team crept into one 13 deg off its heading)
    also_ahead = _ir(B, {60: 0.25, 90: 0.18, 0: 0.55})
    assert _beside_the_failed_lead(P, also_ahead, P.round_after + 1.0).v_des == 0.0
    # in the open it turns round where it stands, however long that takes
    assert _beside_the_failed_lead(P, _ir(B, {}), P.round_after + 1.0).v_des <= 0.0
    # and it backs where reverse_near lets it, as before
    assert _beside_the_failed_lead(replace(P, reverse_near=math.inf), body_left,
                                   P.round_after + 1.0).v_des < 0.0


def _end_of(name: str, seed: int):
    """A shipped scenario run to its end in one process: (collision events, the team's last
    S as a Formation, the live robots' true poses at the end)."""
    from pathlib import Path

    from swarm import scenario
    from swarm.engine.inproc import InProc
    from swarm.recording import team_formations

    sc = scenario.load(Path(__file__).resolve().parents[1] / "swarm" / "scenarios" / name)
    eng = InProc(replace(sc, seed=seed))
    eng.run()
    poses = {rid: tuple(eng.sim.poses[k]) for rid, k in eng.sim.index.items()
             if rid not in eng.dead}
    return ([e for e in eng.events if e.kind == "collision"], team_formations(eng.form)[0],
            poses)


@pytest.mark.parametrize("name, seed", [("khepera-line-obstacle.toml", 1),
                                        ("leader-failure-hex3-body.toml", 5),
                                        ("leader-failure-reshape.toml", 1)])
def test_the_team_goes_round_the_obstacle_and_ends_formed(name, seed):
    """The runs of issue 23, to their ends: khepera-line-obstacle (every seed touched the
    box from about 22 s on, 0.45 m off at 60 s), leader-failure-hex3-body seed 5 (robot 6
    stood beside the failed lead's body, 3.18 m off at 80 s) and leader-failure-reshape
    seed 1 (robot 2 stood there, its slot behind it, 14 m off at 80 s). Now none touches
    anything and each ends formed, shape and all."""
    from swarm.formation import shape_good, team_good

    hits, f, poses = _end_of(name, seed)
    assert hits == []
    assert team_good(f, poses) and shape_good(f, poses), poses
