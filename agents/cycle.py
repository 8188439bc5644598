"""One robot's cycle with no transport: dead reckoning, its row of S, its leader's
broadcast, the controller, and the three messages it sends.

The robot process (agents/robot.py) feeds it what it hears over Zenoh; the single-process
benchmark (tools/bench_floor.py) feeds it straight from world.sim, so both compute the same.
"""

from __future__ import annotations

import math

import numpy as np

from agents import dynamics as dyn
from agents.controller import Controller, Inputs
from agents.sighting import LeaderTrack, place, shape_heading, slot_offsets
from swarm import messages as m
from swarm import plugins
from swarm import scenario as sc
from swarm.bodies import body
from swarm.draws import u01
from swarm.params import for_platform

FIXED_POINTS_EVERY = 5  # cycles between two fixed-point searches (10 Hz at 20 ms)
# The state (behaviour variables) goes out with each fixed-point search, and at once whenever
# its discrete part changes (mode, leader, obstacle flag): the attractors exist only then,
# the rest moves smoothly at 10 Hz, and a state a tick was a third of a robot's messages.
STATE_EVERY = FIXED_POINTS_EVERY
POSE_WINDOW = 8  # broadcasts of a leader kept: the newest heard one among them is used


class DeadReckoning:
    """Pose from odometry alone, from the known start pose (Sect. 5.2)."""

    __slots__ = ("x", "y", "phi")  # read and written every cycle: slots, not a dict

    def __init__(self, x: float, y: float, phi: float):
        self.x, self.y, self.phi = x, y, phi

    def towards(self, x: float, y: float) -> tuple[float, float]:
        """(distance, direction) of the point (x, y) from here, in this frame."""
        return math.hypot(x - self.x, y - self.y), math.atan2(y - self.y, x - self.x)

    def update(self, ds: float, dphi: float) -> None:
        mid = self.phi + dphi / 2
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.phi = math.pi - (math.pi - (self.phi + dphi)) % (2 * math.pi)


class RobotCycle:
    def __init__(self, rid: int, scenario: sc.Scenario, states: bool = True):
        self.id, self.sc = rid, scenario
        # without `states` (a one-process run nobody records) no state is built, nor the
        # fixed points it carries, a fifth of a cycle: they never reach the command
        self.states = states
        self.body = body(scenario.robot)
        self.vision = scenario.sensing == "vision"
        # each robot its own instances of the scenario's terms: a term may keep state
        terms = tuple(plugins.make_term(t.name, t.params) for t in scenario.terms
                      if t.applies_to(rid))
        self.ctl = Controller(self._params(scenario.dt), self.body,
                              np.random.default_rng([scenario.seed, rid]), terms=terms, robot=rid)
        x, y, phi = scenario.initial_poses()[rid]
        self.dr = DeadReckoning(x, y, phi)
        # vision mode: a track of every robot the camera has seen, by its tag, so that a new
        # leader (a re-plan, a swap) is taken over with its speed and heading already known
        self.tracks: dict[int, LeaderTrack] = {}
        # (leader, time it was last seen) of a lost leader's last-seen place reached: from
        # there the follower heads for the team's target
        self.searching: tuple[int, float] | None = None
        self.fp_count = 0
        self.ctl_dt = scenario.dt
        self.state_key: tuple | None = None  # (mode, leader, obstacle) of the last state sent
        # vision: every robot's slot relative to the lead's (sighting.slot_offsets), and the
        # rows of S they were placed from
        self._offsets: dict[int, tuple[float, float]] = {}
        self._offsets_of: dict | None = None

    def _params(self, dt: float):
        return for_platform(self.sc.robot, round(dt, 6), **self.sc.params)

    def begin(self, s: m.Sensors, form: m.FormationMsg | None):
        """Start a cycle: integrate the encoders, find the row in force. (team, row), or
        (None, None) without one. The caller then finds `needs_leader(row, s)`'s broadcast."""
        if abs(s.dt - self.ctl_dt) > 1e-9:  # a jittering cycle: rates follow dt (App. B)
            self.ctl.params, self.ctl_dt = self._params(s.dt), s.dt
        # encoders are always integrated: a lead robot heading for a target uses them, and in
        # vision mode a follower places its sightings of its leader by them
        self.dr.update(*s.odom)
        if form is not None:
            found = form.row_of(self.id)
            if found:
                return found
        return None, None

    def needs_leader(self, row, s: m.Sensors) -> bool:
        """Whether this cycle uses its leader's radio broadcast."""
        return row is not None and not s.halt and row[0] != 0 and not self.vision

    def watch(self, s: m.Sensors) -> None:
        """Vision: every blob the camera found this cycle onto its tag's track."""
        dr = self.dr
        for tag, d, b in s.blobs:
            tr = self.tracks.get(tag)
            if tr is None:
                q = self.ctl.params
                tr = self.tracks[tag] = LeaderTrack(q.vision_tau_min, q.vision_tau_max,
                                                    q.vision_v_noise, q.vision_v_heading,
                                                    min(q.v_max, q.v_reverse_max),
                                                    tau_h=q.vision_tau_h)
            tr.update(tag, s.t, *place(dr.x, dr.y, dr.phi, d, b))

    def _lead_speed(self, team: dict, phi: float) -> float:
        """Vision: the speed the lead robot has by its own rule (dyn.v_lead) where this
        follower's place in S puts it, the team heading phi (its leader's). A camera's
        track learns that the lead stops on its target seconds late (a leader slowing from
        cruise speed was still tracked at 0.2 m/s as it stood), and its followers drove on
        past their slots; but S gives every robot the target and its own slot, which say
        when the lead slows. Ahead of its slot the follower takes the lead for nearer the
        target than it is and slows the more; behind it, sooner at cruise speed."""
        ox, oy = self.offsets(team).get(self.id, (0.0, 0.0))  # its slot from the lead's
        c, si = math.cos(phi), math.sin(phi)
        lx = self.dr.x - (c * ox - si * oy)
        ly = self.dr.y - (si * ox + c * oy)
        tx, ty = team["target"]
        q = self.ctl.params
        dist = math.hypot(tx - lx, ty - ly)
        if dist < q.v_cruise * q.t_delta:
            # where the lead slows its heading is on the target: what is left along it (a
            # follower past its place puts the lead past the target, which is no way to go)
            dist = max(0.0, c * (tx - lx) + si * (ty - ly))
        return dyn.v_lead(dist, q.arrival_radius, q.v_cruise, q.t_delta)

    def offsets(self, team: dict) -> dict[int, tuple[float, float]]:
        """The team's slots relative to its lead's, placed once for each S."""
        rows = team["rows"]
        if self._offsets_of is not rows:
            self._offsets_of, self._offsets = rows, slot_offsets(rows)
        return self._offsets

    def _team_heading(self, team: dict, t: float, phi: float) -> float:
        """Vision: the heading a standing leader is taken to face (`phi`: its track's).
        A camera sees no turning on the spot, so a track holds the heading its robot last
        drove in, and a settled robot still turns a tenth of a radian from that to its own
        leader's heading: its followers stood placed in a frame it had left. But so turns
        every settled robot, its leader to its own, and a standing team faces one way: the
        way that turns S's slots onto where the camera sees the team's standing robots
        (sighting.shape_heading), fitted on two or more of them besides this one (whose own
        error would fit itself away); with fewer, the track's heading."""
        hold = self.ctl.params.vision_hold + 1e-9
        offsets = self.offsets(team)
        pairs = []
        for rid in team["rows"]:
            tr = self.tracks.get(rid)
            if (tr is not None and rid != self.id and rid in offsets and t - tr.t <= hold
                    and tr.speed() == 0.0):
                pairs.append((offsets[rid], (tr.x, tr.y)))
        return shape_heading(pairs) if len(pairs) >= 2 else phi

    def finish(self, s: m.Sensors, team, row, p: m.Pose | None):
        """The rest of the cycle, with the leader's broadcast `p` if `needs_leader`:
        (pose broadcast or None in vision mode, state or None when none is due, command)."""
        target = leader = v_ref = leader_phi = last_seen = None
        phi = self.dr.phi
        if self.vision:  # every robot, so that one that becomes a follower knows its leader
            self.watch(s)
        if row is not None and not s.halt:
            if row[0] == 0:
                if team["target"] is not None:
                    tx, ty = team["target"]
                    target = self.dr.towards(tx, ty)
            elif self.vision:
                # in the dead-reckoning frame, as the radio's poses are: the leader's place,
                # speed and heading from its track there (agents/sighting.py); the camera
                # sees robots, and the follower picks its leader's tag out of them
                dr = self.dr
                tr = self.tracks.get(row[0])
                if tr is not None:
                    if s.t - tr.t <= self.ctl.params.vision_hold + 1e-9:
                        x, y = tr.predict(s.t)  # unseen a while: carried on its track
                        leader = dr.towards(x, y)
                        v_ref, leader_phi = tr.speed(), tr.heading
                        if v_ref == 0.0 and leader_phi is not None:
                            leader_phi = self._team_heading(team, s.t, leader_phi)
                        if v_ref is not None and leader_phi is not None and team["target"]:
                            v_ref = min(v_ref, self._lead_speed(team, leader_phi))
                    else:
                        last_seen = dr.towards(tr.x, tr.y)
                        if team["target"] is not None and (
                                self.searching == (row[0], tr.t) or last_seen[0] <= row[2]):
                            # where it last saw its leader and still not seeing it: the leader
                            # went on to the team's target, and so does the follower, until
                            # its camera finds the leader again (standing there, it waited
                            # for good once the team was out of the camera's range)
                            self.searching = (row[0], tr.t)
                            last_seen = dr.towards(*team["target"])
                elif s.blobs:
                    # never seen (hidden from the start, or out of range): toward the robots
                    # it does see, where its team is, so that the view changes
                    pts = [place(dr.x, dr.y, dr.phi, d, b) for _, d, b in s.blobs]
                    cx = sum(q[0] for q in pts) / len(pts)
                    cy = sum(q[1] for q in pts) / len(pts)
                    last_seen = dr.towards(cx, cy)
            else:
                age = s.t - p.t if p is not None else math.inf
                if age <= self.ctl.params.leader_timeout + 1e-9:
                    # extrapolate the leader's broadcast to now along its heading
                    px = p.x + p.speed * age * math.cos(p.phi)
                    py = p.y + p.speed * age * math.sin(p.phi)
                    leader = self.dr.towards(px, py)
                    v_ref, leader_phi = p.speed, p.phi
        self.fp_count += 1
        search = self.fp_count % FIXED_POINTS_EVERY == 1
        seen = tuple((d, phi + b) for _, d, b in s.blobs) if self.vision else ()
        out = self.ctl.step(Inputs(phi, s.ir, s.dt, None if s.halt else row, leader, v_ref, target,
                                   leader_phi, s.t, last_seen, seen),
                            fixed_points=search and self.states)
        pose = None if self.vision else m.Pose(s.tick, s.t, self.dr.x, self.dr.y, self.dr.phi,
                                               out.speed)
        mode, lead = "stopped" if s.halt else out.mode, row[0] if row else -1
        state = None
        if self.states and (search or (mode, lead, out.obstacle) != self.state_key):
            self.state_key = (mode, lead, out.obstacle)
            state = m.State(s.tick, s.t, phi, out.speed, out.omega, mode, lead, out.obstacle,
                            out.u_obs, out.v_des, out.attractors, out.repellers, out.psi, out.l)
        return pose, state, m.Cmd(s.tick, out.speed, out.omega)


# --- the radio model: per link and broadcast, loss and latency fixed by (seed, link, tick) ---

def heard(scenario: sc.Scenario, leader: int, follower: int, tick: int) -> bool:
    """Whether `follower` hears `leader`'s broadcast of `tick` at all."""
    radio = scenario.radio
    if radio.outages:
        t = tick * scenario.dt
        if any(t0 <= t < t1 for t0, t1 in radio.outages):
            return False
    loss = radio.loss
    return not (loss > 0 and u01(scenario.seed, leader, follower, tick) < loss)


def latency(scenario: sc.Scenario, leader: int, follower: int, tick: int) -> float:
    """The radio's delay of that broadcast on that link, s: uniform in delay +- jitter
    (never below 0), on top of what the transport itself takes."""
    r = scenario.radio
    if r.jitter == 0:
        return r.delay
    return max(0.0, r.delay + r.jitter * (2 * u01(scenario.seed, leader, follower, tick, 1) - 1))


def pose_window(scenario: sc.Scenario) -> int:
    """How many of a leader's latest broadcasts a follower keeps and searches: POSE_WINDOW
    beyond the longest radio delay, in ticks."""
    r = scenario.radio
    return POSE_WINDOW + math.ceil((r.delay + r.jitter) / scenario.dt - 1e-9)


def newest_usable(scenario: sc.Scenario, leader: int, follower: int, poses, newest_tick: int):
    """Lockstep: of a leader's broadcasts `poses` (tick -> Pose), the newest that reached the
    follower by the time it acts on `newest_tick`'s: heard, and its delay in ticks passed.
    It depends on ticks alone, never on arrival times, so a lossy, slow radio repeats."""
    radio = scenario.radio
    if not (radio.loss or radio.delay or radio.jitter or radio.outages):
        # a perfect radio: the newest broadcast up to newest_tick, which is nearly always
        # that very tick's (the search below would find it first)
        p = poses.get(newest_tick)
        if p is not None:
            return p
    window = pose_window(scenario)
    for k in sorted((k for k in poses if newest_tick - window < k <= newest_tick), reverse=True):
        if not heard(scenario, leader, follower, k):
            continue
        if radio.delay or radio.jitter:
            late = math.ceil(latency(scenario, leader, follower, k) / scenario.dt - 1e-9)
            if k + late > newest_tick:
                continue
        return poses[k]
    return None
