"""One robot's controller: one forward Euler step of the integrated dynamics (21)-(23).

Inputs are what a real robot has: its own heading (and position, for the lead robot's
target), its leader's distance and direction (from radio poses or vision), its distance
sensors, the cycle time and its row of S. No I/O: the robot process feeds it, tests and
benchmarks call it directly. Randomness comes from the Generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents import dynamics as dyn
from agents.params import Params
from swarm.bodies import Body
from swarm.formation import row_kind


@dataclass(frozen=True)
class Inputs:
    phi: float  # own heading in the frame the robot uses (its dead-reckoning frame, or 0)
    ir: tuple[float, ...] | np.ndarray  # distance-sensor readings, m
    dt: float  # s, this cycle
    row: tuple[int, float, float] | None  # (leader, dpsi, l); None: no row, stand still
    leader: tuple[float, float] | None = None  # (distance l_i, direction psi_i) of its leader
    v_ref: float | None = None  # the leader's speed if known, else cruise speed is used
    target: tuple[float, float] | None = None  # lead robot: (distance, direction) of target


@dataclass(frozen=True)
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


@dataclass
class Controller:
    params: Params
    body: Body
    rng: np.random.Generator
    v: float = 0.0  # the path-velocity state, integrated across steps
    with_fixed_points: bool = True

    def step(self, u: Inputs, fixed_points: bool | None = None) -> Output:
        """One cycle. `fixed_points` (default: the controller's setting) also finds the
        attractors and repellers of the heading dynamics at this moment, which costs more
        than the step itself; the robot asks for them every few cycles."""
        p, b = self.params, self.body
        lets = dyn.obstacle_forcelets(u.ir, b.sensor_angles, p, b.radius, b.sensor_width,
                                      b.range_max)
        u_obs = dyn.u_obstacles(u.phi, u.phi, lets) if lets else 0.0
        in_obs = bool(lets) and u_obs > 0
        d_min = min(d for d in u.ir if d < b.range_max - 1e-9) if lets else b.range_max

        mode, f_form, v_d, alpha, psi, l = self._formation(u)
        if in_obs:  # eq. (22): the obstacle term dominates the velocity
            v_d, alpha = dyn.v_obstacle(d_min, p.t2c_obs), p.alpha_obs

        q = p.q_wander if mode == "wander" else p.q_stoch
        # f_stoch: white noise, so the heading change over dt has std sqrt(q dt) and the
        # rate std sqrt(q / dt) (PAPER-NOTES 8)
        noise = math.sqrt(q / u.dt) * float(self.rng.standard_normal()) if q > 0 else 0.0
        omega = f_form(u.phi) + (dyn.f_obstacles(u.phi, u.phi, lets) if lets else 0.0) + noise
        if mode == "stopped":
            omega, v_d = 0.0, 0.0
        v_d = max(v_d, -p.v_reverse_max)
        self.v = max(-min(p.v_max, p.v_reverse_max), min(p.v_max, dyn.relax(self.v, v_d, alpha, u.dt)))
        if mode == "stopped":
            self.v = 0.0
        speed, omega = _saturate(self.v, omega, b)
        att: tuple[float, ...] = ()
        rep: tuple[float, ...] = ()
        if self.with_fixed_points if fixed_points is None else fixed_points:
            phi0 = u.phi

            def field_(ph):
                return f_form(ph) + dyn.f_obstacles(ph, phi0, lets)

            a, r = dyn.fixed_points(field_, centre=phi0)
            att, rep = tuple(a), tuple(r)
        half = b.wheel_base / 2
        return Output(speed, omega, speed - half * omega, speed + half * omega, mode, in_obs,
                      float(u_obs), v_d, psi, l, att, rep)

    def _formation(self, u: Inputs):
        """(mode, heading term, desired speed, alpha, psi, l) for the row in force."""
        p = self.params
        if u.row is None:
            return "stopped", _zero, 0.0, p.alpha_col, None, None
        leader, dpsi, l_d = u.row
        if leader == 0:
            if u.target is None:
                return "wander", _zero, p.v_cruise, p.alpha_col, None, None
            dist, psi_t = u.target
            return ("lead", lambda ph: dyn.f_target(ph, psi_t, p.lambda_tar),
                    dyn.v_lead(dist, l_d, p.v_cruise, p.t_delta), p.alpha_col, psi_t, dist)
        if u.leader is None:  # leader silent beyond its hold time: slow down and stop
            return "lost", _zero, 0.0, p.alpha_col, None, None
        l, psi = u.leader
        v_ref = p.v_cruise if u.v_ref is None else u.v_ref
        kind = row_kind(leader, dpsi)
        if kind == "column":
            return ("column", lambda ph: dyn.f_column(ph, psi, p.lambda_col),
                    dyn.v_column(l, l_d, v_ref, p.t_delta), p.alpha_col, psi, l)
        lam = p.lambda_lin if kind == "line" else p.lambda_obl
        f = lambda ph: dyn.f_oblique(ph, psi, dpsi, l, l_d, lam, p.gamma, p.mu)  # noqa: E731
        if kind == "line":
            rule = dyn.v_line_paper if p.line_rule == "paper" else dyn.v_line_invariant
            return "line", f, rule(psi, u.phi, v_ref, p.k_v), p.alpha_lin, psi, l
        return "oblique", f, dyn.v_column(l, l_d, v_ref, p.t_delta), p.alpha_obl, psi, l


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
