"""The world's true state and one tick of it, with no transport: robots' poses, obstacles,
sensors, odometry, vision and contacts. The world process wraps it in Zenoh; the
single-process benchmark and the tests step it directly."""

from __future__ import annotations

import math

import numpy as np

from swarm import messages as m
from swarm.bodies import body
from swarm.scenario import Scenario
from world import kinematics as kin
from world import neighbours
from world import obstacles as obs
from world import sensors as sen

INFO_EVERY = 250  # ticks between two world info messages

class WorldSim:
    def __init__(self, scenario: Scenario):
        self.sc = scenario
        self.body = body(scenario.robot)
        self.ids = list(scenario.robots)
        self.index = {rid: k for k, rid in enumerate(self.ids)}
        start = scenario.initial_poses()
        self.poses = np.array([start[i] for i in self.ids], float)
        self.speed = np.zeros(len(self.ids))
        self.obstacles = obs.parse_obstacles(list(scenario.obstacles))
        # obstacles that never move: the arena of t = 0 is the arena of every tick (the same
        # numbers: a centre plus 0.0 * t), so it is flattened once, not twice a tick. Left
        # writeable, as the compiled loops take their arrays (kin.loop_array would copy a
        # read-only one twice a tick); nothing writes them
        self._still = None
        if all(o.velocity == (0.0, 0.0) for o in self.obstacles):
            segs, circs = obs.geometry(self.obstacles, 0.0)
            self._still = (segs, circs), tuple(tuple(map(float, o.center_at(0.0)))
                                               for o in self.obstacles)
        seed = scenario.seed
        self.rng_ir = np.random.default_rng([seed, 101])
        self.rng_odom = np.random.default_rng([seed, 102])
        self.rng_vision = np.random.default_rng([seed, 103])
        self.rng_dt = np.random.default_rng([seed, 104])
        self.odom = np.zeros((len(self.ids), 2))  # (ds, dphi) of the last step, as encoders read
        self.enc = np.zeros((len(self.ids), 2))  # the same summed since the start (encoder counts)
        self.present = np.ones(len(self.ids), bool)  # False: the body was taken out (remove)
        self.tick, self.t = 0, 0.0
        self.dt = self._next_dt()

    def _next_dt(self) -> float:
        """This tick's cycle time: fixed, or drawn in the scenario's jitter range (Sect. 5.2)."""
        if self.sc.dt_jitter is None:
            return self.sc.dt
        lo, hi = self.sc.dt_jitter
        return round(float(self.rng_dt.uniform(lo, hi)), 6)

    def remove(self, rid: int) -> None:
        """Take robot rid's body out of the arena: no longer seen, touched or in the truth."""
        self.present[self.index[rid]] = False
        self.speed[self.index[rid]] = 0.0

    def geometry(self, t: float | None = None):
        """Segments and circles of the arena at t (default: now)."""
        if self._still is not None:
            return self._still[0]
        return obs.geometry(self.obstacles, self.t if t is None else t)

    def sense(self, camera: bool = False):
        """(ir (N, S), blobs {id: ((tag, distance, bearing), ...)}) at the current tick: the
        IR readings, and with `camera` (vision mode) what each robot's camera sees of the
        others. The world does not pick a follower's leader out of them: the follower does,
        by its tag, as a camera that finds colour blobs must."""
        segs, circs = self.geometry()
        ir = sen.ir_readings(self.poses, self.body, segs, circs, rng=self.rng_ir,
                             active=None if self.present.all() else self.present)
        blobs: dict[int, tuple] = {}
        if camera:
            v = self.sc.vision
            seen, d, b = sen.camera(
                self.poses, self.body.radius,
                self.sc.camera_range,
                self.rng_vision if v.noise else None, present=self.present,
                segments=segs if v.occluding_obstacles else None,
                circles=circs if v.occluding_obstacles else None)
            for k, i in enumerate(self.ids):
                cols = np.flatnonzero(seen[k])
                blobs[i] = tuple((self.ids[j], float(d[k, j]), float(b[k, j])) for j in cols)
        return ir, blobs

    def step(self, speed: np.ndarray, omega: np.ndarray) -> list[int]:
        """Move every robot by its command over this tick's dt; return the ids that collided."""
        dt, b, n = self.dt, self.body, len(self.ids)
        t_next = self.t + dt
        segs, circs = self.geometry(t_next)
        here = self.present
        everyone = bool(here.all())
        clear = False
        if kin.SCALAR and n <= neighbours.DENSE_MAX:
            v, w, new = np.empty(n), np.empty(n), np.empty((n, 3))
            clear = kin.free_step(self.poses, kin.loop_array(speed), kin.loop_array(omega), dt,
                                  b.wheel_base, b.max_speed, b.radius, kin.loop_array(segs),
                                  kin.loop_array(circs), here.view(np.uint8), v, w, new)
        else:
            v, w = kin.saturate(np.asarray(speed, float), np.asarray(omega, float),
                                b.wheel_base, b.max_speed)
            new = kin.unicycle_step(self.poses, v, w, dt)
            if not everyone:
                new[~here] = self.poses[~here]
        if clear:  # what resolve_contacts gives where nobody touches anything
            hit, touched = None, False
        else:
            new, hit = kin.resolve_contacts(self.poses, new, b.radius, segs, circs,
                                            active_mask=None if everyone else here)
            touched = bool(hit.any())
        scale_err, bias = self.sc.drift
        if clear:
            self.odom = np.empty((n, 2))
            kin.free_odometry(self.poses, new, v, dt, scale_err, bias, self.odom, self.enc)
        else:
            ds_true = v * dt
            if touched:  # a robot held back moved only as far as it got
                moved = np.hypot(new[:, 0] - self.poses[:, 0], new[:, 1] - self.poses[:, 1])
                ds_true = np.where(hit, np.sign(v) * moved, ds_true)
            dphi_true = kin.wrap_angle(new[:, 2] - self.poses[:, 2])
            ds, dphi = kin.odometry(ds_true, dphi_true, self.rng_odom, scale_err, bias)
            self.odom = np.column_stack([ds, dphi])
            self.enc += self.odom
        self.poses, self.speed = new, np.where(hit, 0.0, v) if touched else v
        self.t, self.tick = t_next, self.tick + 1
        self.dt = self._next_dt()
        return [self.ids[k] for k in np.flatnonzero(hit)] if touched else []

    def info(self) -> m.WorldInfo:
        """What the world says of itself on `world/info` (every INFO_EVERY ticks)."""
        sc = self.sc
        return m.WorldInfo(self.t, sc.robot, self.body.diameter, sc.sensing, sc.clock, sc.dt,
                           tuple(self.ids), tuple(o.to_dict() for o in self.obstacles))

    def truth_robots(self) -> dict[int, tuple[float, float, float, float]]:
        # tolist(): the same Python floats as float() of each element, in one call
        return {i: (p[0], p[1], p[2], v)
                for i, p, v, here in zip(self.ids, self.poses.tolist(), self.speed.tolist(),
                                         self.present.tolist(), strict=True) if here}

    def obstacle_centres(self) -> tuple[tuple[float, float], ...]:
        if self._still is not None:
            return self._still[1]
        return tuple(tuple(map(float, o.center_at(self.t))) for o in self.obstacles)

    def clearances(self) -> tuple[float, float]:
        """(min robot-robot, min robot-obstacle) surface distance now, m."""
        pts = self.poses[self.present, :2]
        rr = obs.pairwise_clearance(pts, self.body.radius)
        segs, circs = self.geometry()
        ro = obs.disc_clearance(pts, self.body.radius, segs, circs)
        return (float(rr.min()) if len(pts) > 1 else math.inf,
                float(ro.min()) if len(ro) else math.inf)
