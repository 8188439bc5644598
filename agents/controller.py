"""One robot's controller: one forward Euler step of the integrated dynamics (21)-(23).

Inputs are what a real robot has: its own heading (and position, for the lead robot's
target), its leader's distance and direction (from radio poses or vision), its distance
sensors, the cycle time and its row of S. No I/O: the robot process feeds it, tests and
benchmarks call it directly. Randomness comes from the Generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agents import dynamics as dyn
from swarm.bodies import Body
from swarm.formation import row_kind
from swarm.params import Params
from swarm.plugins import PluginError, TermContext, describe_error

# slots, not frozen: a frozen dataclass's __init__ sets each field through object.__setattr__,
# five times slower, and a robot builds one of each every cycle
TURN = 0.1  # rad: a leader's heading this far from its smoothed one is smoothed over tau / 2


@dataclass(slots=True)
class Inputs:
    phi: float  # own heading in the frame the robot uses (its dead-reckoning frame, or 0)
    ir: tuple[float, ...] | np.ndarray  # distance-sensor readings, m
    dt: float  # s, this cycle
    row: tuple[int, float, float] | None  # (leader, dpsi, l); None: no row, stand still
    leader: tuple[float, float] | None = None  # (distance l_i, direction psi_i) of its leader
    v_ref: float | None = None  # the leader's speed if known, else cruise speed is used
    target: tuple[float, float] | None = None  # lead robot: (distance, direction) of target
    # the leader's heading in the same frame as phi (radio: its broadcast pose); with it a
    # follower knows its slot, which the slot dynamics need when the leader stands still
    leader_phi: float | None = None
    t: float | None = None  # s, simulated time of the cycle (for the plugins' terms only)
    # vision, its leader lost from sight for longer than vision_hold: (distance, direction)
    # of where it was last seen, which the follower drives to
    last_seen: tuple[float, float] | None = None
    # vision: (distance, direction) of every robot its camera sees this cycle, which it does
    # not back into
    seen: tuple = ()


_COS_AHEAD = math.cos(math.radians(35.0))  # the sensors _ahead_clear looks at


@dataclass(slots=True)
class Output:
    speed: float  # path velocity v, m/s (the command)
    omega: float  # heading rate, rad/s (the command)
    v_left: float  # wheel speeds of Appendix A, m/s
    v_right: float
    mode: str
    obstacle: bool  # gamma_obs: heading inside a repulsion range
    u_obs: float
    v_des: float
    psi: float | None
    l: float | None
    attractors: tuple[float, ...] = ()
    repellers: tuple[float, ...] = ()


@dataclass(slots=True)  # its state is read and written a few dozen times a step
class Controller:
    params: Params
    body: Body
    rng: np.random.Generator
    v: float = 0.0  # the path-velocity state, integrated across steps
    with_fixed_points: bool = True
    arrived: bool = False  # lead robot: within its arrival radius (left again at 3 radii)
    settled: bool = False  # follower of a standing leader: at its slot (left again at 2 d_align)
    _calm: float = 0.0  # weight of a settled robot's standing dynamics in this step
    # plugins' heading and speed terms (swarm.plugins.Term), in the scenario's order
    terms: tuple = ()
    robot: int = 0  # the robot's id, for the terms
    # the leader's heading, smoothed, that slot tracking places the slot by (None: unset),
    # and the leader it belongs to
    _phi_l: float | None = None
    _phi_l_of: int = -1
    _backing: bool = False  # standing: backing into a slot behind it
    _near: bool = False  # within reverse_near l_d of its slot (known: its leader's heading is)
    # s it has stood turned away from a slot it may not back to, its sensors seeing something
    # (_tracking), and the same as of the last step
    _held: float = 0.0
    _held_was: float = 0.0
    # lead robot within lead_hold of its target: the course it holds there (None: farther)
    _course: float | None = None
    # the obstacle encounter in force: (heading at its start, its force-lets then, age in s);
    # None outside a repulsion range (_turned)
    _met: tuple | None = None
    # rng's standard normals drawn ahead, a batch at a time (the same numbers in the same
    # order as one draw a step: numpy's Generator fills a batch draw by draw), to be popped
    _normals: list = field(default_factory=list)

    def step(self, u: Inputs, fixed_points: bool | None = None) -> Output:
        """One cycle. `fixed_points` (default: the controller's setting) also finds the
        attractors and repellers of the heading dynamics at this moment, which costs more
        than the step itself; the robot asks for them every few cycles."""
        p, b = self.params, self.body
        r_min = b.range_min if p.blind_contact else 0.0
        ir, angles = u.ir, b.sensor_angles
        if p.gap_width > 0:
            ir, angles = dyn.with_gaps(ir, angles, b.radius, b.range_max,
                                       p.gap_width * b.diameter)
        lets = dyn.obstacle_forcelets(ir, angles, p, b.radius, b.sensor_width, b.range_max,
                                      r_min)
        u_obs = dyn.u_obstacles(u.phi, u.phi, lets) if lets else 0.0
        in_obs = bool(lets) and u_obs > 0
        d_min = min(d for d in ir if d < b.range_max - 1e-9) if lets else b.range_max

        mode, f_form, v_d, alpha, psi, l = self._formation(u, bool(lets))
        if self.terms and mode not in ("stopped", "arrived"):
            f_form, v_d = self._with_terms(u, mode, f_form, v_d)
        if in_obs:  # eq. (22): the obstacle term dominates the velocity
            v_d, alpha = dyn.v_obstacle(d_min, p.t2c_obs, r_min), p.alpha_obs
        elif lets and p.guard_ahead > 0:
            v_s = dyn.v_ahead(ir, angles, b.range_max, p.guard_ahead * p.t2c_obs, r_min)
            if v_s < v_d:
                v_d, alpha = v_s, p.alpha_obs

        q = p.q_wander if mode == "wander" else p.q_stoch
        # settled on its slot a robot sits at an attractor with nowhere to go: the noise, there
        # to push it off repellers, would only turn its followers' slots round
        q *= 1.0 - self._calm
        # f_stoch: white noise, so the heading change over dt has std sqrt(q dt) and the
        # rate std sqrt(q / dt) (docs/paper.md, erratum 8)
        noise = math.sqrt(q / u.dt) * self._normal() if q > 0 else 0.0
        turned = self._turned(u.phi, u.dt, lets, in_obs)
        omega = (f_form(u.phi) + (dyn.f_obstacles(u.phi, u.phi, lets) if lets else 0.0)
                 + turned(u.phi) + noise)
        if mode == "stopped":
            omega, v_d = 0.0, 0.0
        elif mode == "arrived":  # at the target: no noise turning the formation round
            omega = 0.0
        back = self._reverse_limit(u.ir, u.phi, u.leader, u.seen) if self._near else 0.0
        v_d = max(v_d, -back)
        self.v = max(-min(p.v_max, back), min(p.v_max, dyn.relax(self.v, v_d, alpha, u.dt)))
        if mode == "stopped":
            self.v = 0.0
        speed, omega = _saturate(self.v, omega, b)
        att: tuple[float, ...] = ()
        rep: tuple[float, ...] = ()
        if self.with_fixed_points if fixed_points is None else fixed_points:
            phi0 = u.phi

            def field_(ph):
                return f_form(ph) + dyn.f_obstacles(ph, phi0, lets) + turned(ph)

            a, r = dyn.fixed_points(field_, centre=phi0)
            att, rep = tuple(a), tuple(r)
        half = b.wheel_base / 2
        return Output(speed, omega, speed - half * omega, speed + half * omega, mode, in_obs,
                      float(u_obs), v_d, psi, l, att, rep)

    def _normal(self) -> float:
        """The next standard normal of rng (a scalar draw costs as much as a batch of 64)."""
        if not self._normals:
            self._normals = self.rng.standard_normal(64).tolist()[::-1]
        return self._normals.pop()

    def _turned(self, phi: float, dt: float, lets, in_obs: bool):
        """The heading term that puts back what the sensors' turning with the robot takes out
        of eqs. (19)-(20) (beyond the paper): a function of the heading, 0 at the heading the
        robot had when its encounter began.

        Eq. (19) erects each force-let at phi + theta_s, fixed in the world while the heading
        relaxes, so that a heading straight at an obstacle is a repeller. But the sensors turn
        with the robot, and where turning does not change what they read (a wide obstacle
        filling both front sensors, or readings clipped at range_min) the force-lets turn with
        it: their pushes cancel at every heading, and the repeller ahead is neutral. The
        target or slot behind the obstacle then holds the robot on it. Three Kheperas in a line
        (khepera-line-obstacle): R3 faced its box for 8 s with attractors at +-95 deg either
        side, its two front sensors at 2.0 cm, and crept into it; a paper-sim follower faced
        a failed robot's body for 7 s (leader-failure-hex3-body, seeds 5 and 10). So the
        force-lets that began the encounter (the heading entering a repulsion range) are held
        where they were in the world, and the difference between them there and them turned
        with the robot is added: zero where the robot has not turned, the world-fixed
        repeller once it has. Where the readings do follow the turn the term adds to a push
        the fresh readings already give (the robot turns away somewhat faster: the safe way
        round). The encounter ends outside the repulsion range; one older than t2c_obs (the
        time to reach the obstacle) is begun again, as the robot has moved since."""
        if not in_obs:
            self._met = None
            return _zero
        met = self._met
        if met is None or met[2] >= self.params.t2c_obs:
            self._met = (phi, lets, 0.0)
            return _zero
        phi0, then, age = met
        self._met = (phi0, then, age + dt)

        def f(ph):
            return dyn.f_obstacles(ph, phi0, then) - dyn.f_obstacles(ph, phi, then)

        return f

    def _reverse_limit(self, ir, phi: float, leader, seen) -> float:
        """The top reverse speed, v_reverse_max, slowed to 0 as the sensors that look
        backwards (mounted beyond 90 degrees) see something near: a robot backing into its
        slot has no obstacle dynamics behind it, and two such robots back into each other.
        Slowed as well for each robot it knows of behind it (its leader, what its camera
        sees), as a sensor facing that way would read the gap between the bodies."""
        p, b = self.params, self.body
        top = p.v_reverse_max
        if top <= 0:
            return 0.0
        rear = b.rear_sensors
        if rear:
            top *= min(1.0, max(0.0, min([ir[k] for k in rear]) / b.range_max))
        for l, psi in ((leader,) if leader is not None else ()) + seen:
            c = math.cos(psi - phi)
            if c < 0.0:  # behind it: backing up closes the gap at |v| (-c)
                top *= min(1.0, max(0.0, (l - 2.0 * b.radius) / (b.range_max * -c)))
        return top

    def _with_terms(self, u: Inputs, mode: str, f_form, v_d: float):
        """The formation's heading term and desired speed with the plugins' terms added.
        The heading terms join the field whose attractors are searched; near an obstacle
        eq. (22) still replaces the desired speed, terms and all."""
        ctx = TermContext(self.robot, u.t, u.dt, u.phi, self.v, mode, u.row, u.leader, u.target,
                          tuple(u.ir), v_d, self.params, self.body)
        terms = self.terms
        extra = 0.0
        for t in terms:
            try:
                extra += float(t.speed(ctx))
            except Exception as e:  # noqa: BLE001 - a plugin's bug: one line naming it
                raise _term_failed(t, "speed", ctx, e) from None

        def f(ph):
            out = f_form(ph)
            for t in terms:
                try:
                    h = t.heading(ph, ctx)
                except Exception as e:  # noqa: BLE001 - as above
                    raise _term_failed(t, "heading", ctx, e) from None
                out = out + h
            return out

        return f, v_d + extra

    def _formation(self, u: Inputs, sees: bool = False):
        """(mode, heading term, desired speed, alpha, psi, l) for the row in force."""
        p = self.params
        self._calm = 0.0
        self._near = p.reverse_near == math.inf
        self._held_was, self._held = self._held, 0.0  # kept on by _tracking alone
        course, self._course = self._course, None  # kept below by a lead robot near its target
        if u.row is None:
            return "stopped", _zero, 0.0, p.alpha_col, None, None
        leader, dpsi, l_d = u.row
        if leader == 0:
            if u.target is None:
                return "wander", _zero, p.v_cruise, p.alpha_col, None, None
            dist, psi_t = u.target
            r = p.arrival_radius
            ahead = dist
            if dist <= p.lead_hold:
                # the last stretch on the course it came in on, the target's direction as it
                # entered: homing on the target to the end turned it as it stopped (a small
                # miss sideways is a large bearing near it), and the whole shape with it
                psi_t = self._course = psi_t if course is None else course
                ahead = dist * math.cos(u.target[1] - psi_t)  # left to go along that course
            self.arrived = ahead <= (3 * r if self.arrived else r)
            if self.arrived:
                return "arrived", _zero, 0.0, p.alpha_col, psi_t, dist
            # held off its course by something its sensors see, it slows, by lead_yield: side
            # by side with another team's lead, each held off its target by the other, the
            # one more off course lets the other pass instead of both marching on together.
            # In the open it turns to its target at speed (slowing there held its team back)
            k = p.lead_yield if sees else 0.0
            v = dyn.v_lead(ahead, r, p.v_cruise, p.t_delta)
            v *= (1.0 - k) + k * max(0.0, math.cos(u.phi - psi_t))
            return ("lead", lambda ph: dyn.f_target(ph, psi_t, p.lambda_tar), v, p.alpha_col,
                    psi_t, dist)
        if u.leader is None and u.last_seen is not None:
            # a camera's leader out of sight: to where it was last seen, stopping l_d short
            dist, psi_s = u.last_seen
            return ("lost", lambda ph: dyn.f_target(ph, psi_s, p.lambda_tar),
                    dyn.v_lead(dist, l_d, p.v_cruise, p.t_delta), p.alpha_col, psi_s, dist)
        if u.leader is None:  # leader silent beyond its hold time: slow down and stop
            return "lost", _zero, 0.0, p.alpha_col, None, None
        l, psi = u.leader
        if u.leader_phi is not None and not self._near:
            ex, ey = dyn.slot_offset(l, psi, u.leader_phi, dpsi, l_d)
            self._near = math.hypot(ex, ey) < p.reverse_near * l_d
        v_ref = p.v_cruise if u.v_ref is None else u.v_ref
        kind = row_kind(leader, dpsi)
        if kind == "column":
            lam, alpha = p.lambda_col, p.alpha_col
            f = lambda ph: dyn.f_column(ph, psi, lam)  # noqa: E731
            v_d = dyn.v_column(l, l_d, v_ref, p.t_delta)
        else:
            lam = p.lambda_lin if kind == "line" else p.lambda_obl
            f = lambda ph: dyn.f_oblique(ph, psi, dpsi, l, l_d, lam, p.gamma, p.mu)  # noqa: E731
            if kind == "line":
                rule = dyn.v_line_paper if p.line_rule == "paper" else dyn.v_line_invariant
                v_d, alpha = rule(psi, u.phi, v_ref, p.k_v), p.alpha_lin
            else:
                v_d, alpha = dyn.v_column(l, l_d, v_ref, p.t_delta), p.alpha_obl
        if p.track > 0 and u.leader_phi is not None:
            f, v_d = self._tracking(u, f, v_d, v_ref, lam, dpsi, l_d, sees)
        w = (dyn.standing_weight(v_ref, p.v_stand)
             if p.standing == "slot" and u.leader_phi is not None else 0.0)
        if w > 0:
            f, v_d = self._standing(u, f, v_d, w, lam, dpsi, l_d)
        return kind, f, v_d, alpha, psi, l

    def _tracking(self, u: Inputs, f_paper, v_paper: float, v_ref: float, lam: float,
                  dpsi: float, l_d: float, sees: bool = False):
        """The row's terms blended with slot tracking (beyond the paper): a heading attractor
        at dyn.v_track's heading (lambda the row's), and its speed along the robot's heading.
        At the slot, in step with the leader, both agree with the row's. The weight, `track`
        at cruise speed, fades with the leader's speed: as the leader stops, the row's terms
        and the standing extension take over, as without tracking.

        Its speed along the heading is negative where the heading is more than 90 deg off
        dyn.v_track's: in the open that is a robot turning round, which should not drive
        away meanwhile. But where the sensors see something, the obstacles may be what holds
        the heading there, going round them, and backing takes the robot back to them. With
        `track_round` (the Khepera's default: it backs blind, no sensor facing back) the
        row's own speed holds there, forward only, which drives round the obstacle as the
        paper's robots do (eq. (22) still slows it inside a repulsion range): R3 of
        khepera-line-obstacle, turned away from its box, backed into it at v_reverse_max.
        Without it, a robot farther from its slot than reverse_near may not back, and stands
        to turn round; where what it sees holds its heading from turning it would stand there
        for good (a survivor re-planned behind the failed lead's body, leader-failure-reshape),
        so after `round_after` seconds held so it too drives on at the row's speed."""
        p = self.params
        l, psi = u.leader
        phi_l = self._smoothed_leader_phi(u)
        ex, ey = dyn.slot_offset(l, psi, phi_l, dpsi, l_d)
        ex, ey = dyn.around_leader(ex, ey, l, psi, phi_l, self.body.radius,
                                   max(0.0, v_ref) * p.t_delta)
        psi_v, v_v = dyn.v_track(ex, ey, v_ref, phi_l, p.t_delta, p.v_max)
        if v_v < 0 and math.hypot(ex, ey) > p.slot_reverse * l_d:
            # far ahead of its slot: wait for it rather than back blind all the way
            v_v = 0.0
        k = p.track * min(1.0, max(0.0, v_ref) / p.v_cruise)

        def f(ph):
            return (1.0 - k) * f_paper(ph) + k * dyn.f_column(ph, psi_v, lam)

        along = math.cos(u.phi - psi_v)
        if sees and along < 0.0:
            if p.track_round:
                return f, max(0.0, v_paper)
            if not self._near:  # it may not back: it stands to turn round
                self._held = self._held_was + u.dt
                if self._held_was > p.round_after and self._ahead_clear(u.ir):
                    return f, max(0.0, v_paper)
        return f, (1.0 - k) * v_paper + k * v_v * along

    def _ahead_clear(self, ir) -> bool:
        """Nothing read by the sensors within 35 deg of the heading: what holds a robot from
        turning round is beside it, and driving on is for going round that. Driving on at
        what stood ahead, a robot jammed among its team crept into one 13 deg off its heading,
        whose body came nearer than that sensor's ray read (gauntlet tuning failure 56)."""
        b = self.body
        return all(d >= b.range_max - 1e-9 for d, a in zip(ir, b.sensor_angles, strict=True)
                   if math.cos(a) > _COS_AHEAD)

    def _smoothed_leader_phi(self, u: Inputs) -> float:
        """The leader's heading through a first-order filter of time constant track_tau.
        A slot placed by the raw heading swings l_i sin(dphi) sideways with every wobble of
        the leader, and a follower chasing it turns further than its leader did: down a
        chain the wobble grows link by link (string instability)."""
        leader = u.row[0] if u.row else -1
        tau = self.params.track_tau
        if self._phi_l is None or self._phi_l_of != leader or tau <= 0:
            self._phi_l, self._phi_l_of = u.leader_phi, leader
        else:
            d = math.remainder(u.leader_phi - self._phi_l, math.tau)
            # a wobble of a few degrees is smoothed over tau; a real turn (the lead turning
            # to its target) goes through at once, as the slot must turn with it
            tau /= 1.0 + (d / TURN) ** 2
            self._phi_l = math.remainder(self._phi_l + min(1.0, u.dt / tau) * d, math.tau)
        return self._phi_l

    def _standing(self, u: Inputs, f_paper, v_paper: float, w: float, lam: float, dpsi: float,
                  l_d: float):
        """The slot dynamics, weighted by w against the paper's terms (beyond the paper:
        eq. (4) leaves a follower off its bearing still for good when its leader stops)."""
        p = self.params
        l, psi = u.leader
        phi_l = u.leader_phi
        ex, ey = dyn.slot_offset(l, psi, phi_l, dpsi, l_d)
        d = math.hypot(ex, ey)
        d_align = p.slot_align * l_d
        self.settled = d < ((p.slot_leave if self.settled else 1.0) * d_align)
        # the way to the slot, round the leader if it stands in it (d stays the slot's)
        wx, wy = dyn.around_leader(ex, ey, l, psi, phi_l, self.body.radius)
        psi_s, d_way = math.atan2(wy, wx), math.hypot(wx, wy)
        # settled: aligned with the leader and still; a unicycle cannot slide sideways onto
        # the last centimetres, and chasing them would turn it to and fro
        a = 0.0 if self.settled else dyn.slot_weight(d, d_align)
        # with hysteresis: a slot beside the leader's heading lies ahead one moment and
        # behind the next, and flipping the way by pi each time wags the robot to and fro
        behind = math.cos(psi_s - phi_l)
        self._backing = d < p.slot_reverse * l_d and behind < (p.back_band if self._backing
                                                                else -p.back_band)
        if self._backing:
            # near a slot behind it, the robot backs into it: heading for it would set the
            # slot and the alignment terms against each other (opposite directions, equal
            # weight at d_align: no heading control at all), and turning round swings the
            # slots of its own followers round with it
            psi_s_head = psi_s + math.pi
        else:
            psi_s_head = psi_s

        def f(ph):
            return (1.0 - w) * f_paper(ph) + w * dyn.f_slot(ph, psi_s_head, phi_l, a, lam)

        # settled, it still closes the slot's distance along its heading (the leader's): that
        # moves its own followers' slots along with it, but never turns them round
        v_s = dyn.v_slot(d_way, psi_s, u.phi, p.v_approach, p.t_delta)
        self._calm = w if self.settled else 0.0
        return f, (1.0 - w) * v_paper + w * v_s


def _term_failed(term, method: str, ctx: TermContext, e: Exception) -> PluginError:
    return PluginError(f"term {type(term).__name__} of robot {ctx.robot}: {method}() failed "
                       f"at t = {ctx.t} s ({describe_error(e)})")


def _zero(ph):
    return 0.0 * ph


def _saturate(v: float, omega: float, b: Body) -> tuple[float, float]:
    """Scale both wheels together so that neither exceeds the platform's top speed."""
    half = b.wheel_base / 2
    peak = max(abs(v - half * omega), abs(v + half * omega))
    if peak <= b.max_speed:
        return v, omega
    k = b.max_speed / peak
    return v * k, omega * k
