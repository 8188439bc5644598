"""A leader's motion from a camera's sightings (beyond the paper): what the radio would have
said of it, its speed and heading, estimated by the follower itself.

A camera gives a follower its leader's distance and bearing, nothing more (Sect. 5.3). The
paper's speed rules (4) and (12) need the leader's speed, and the slot dynamics of a leader
that stands still need its heading (docs/paper.md, "What a camera does not give"). Every
robot has wheel encoders, so a follower places each sighting in its own dead-reckoning frame,
where a leader driving straight moves in a straight line whatever the follower does, and
tracks it there with a constant-velocity filter. No I/O: agents/cycle.py feeds it a sighting
a cycle; the same numbers in give the same numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from agents.dynamics import wrap


def place(x: float, y: float, phi: float, dist: float, bearing: float) -> tuple[float, float]:
    """The leader seen at (dist, bearing) from a follower at (x, y, phi), in the follower's
    frame (bearing from its heading): where it stands in that frame."""
    a = phi + bearing
    return x + dist * math.cos(a), y + dist * math.sin(a)


def gains(n: int, dt: float, tau: float) -> tuple[float, float]:
    """(g, h) of the n-th update (n = 1 the second sighting): a least-squares line through
    all sightings so far while that weighs them more (it starts from the first two, with no
    guess of the speed), then the steady-state filter with both poles at -1/tau, critically
    damped: g = 2 dt / tau, h = (dt / tau)^2."""
    w = dt / tau
    g_ss, h_ss = min(1.0, 2 * w), min(1.0, w * w)
    g_ls, h_ls = 2 * (2 * n + 1) / ((n + 1) * (n + 2)), 6 / ((n + 1) * (n + 2))
    return (g_ls, h_ls) if h_ls > h_ss else (g_ss, h_ss)


def speed_noise(sigma: float, dt: float, tau: float) -> float:
    """The steady-state filter's speed error (std, per axis) for sightings of error sigma
    every dt: sigma sqrt(dt / (4 tau^3)) (Kalata's variance of an alpha-beta filter, with
    the gains of `gains`, for dt << tau)."""
    return sigma * math.sqrt(dt / (4 * tau ** 3))


def time_constant(sigma: float, dt: float, v_noise: float, tau_min: float,
                  tau_max: float) -> float:
    """The shortest time constant whose speed error is v_noise, within [tau_min, tau_max]:
    an exact camera is followed within a few cycles, a noisy one averaged over seconds."""
    if sigma <= 0:
        return tau_min
    return min(tau_max, max(tau_min, (sigma * sigma * dt / (4 * v_noise * v_noise)) ** (1 / 3)))


# how far out of the filter's speed noise a speed must stand for its direction to be the
# heading: at twenty standard deviations that direction is within 3 deg, and a still
# leader's noise never gets there (exp(-200) on the speed's two axes)
HEADING_OUT = 20.0
# how far out of the speed's noise a speed must stand to be told at all (and at least
# v_heading): a standing leader read as creeping at its noise (a centimetre a second behind
# a noisy camera) weighed the paper's terms into its follower's standing dynamics by as much
# (dyn.standing_weight), and turned the follower off its leader's heading, unseen by its own
# followers
STILL_OUT = 3.0  # times the speed's noise
# how far above v_back a speed must stand to be read as forwards for certain: a leader backing
# at its top reverse speed is measured at it give or take the noise (or rounding, by an exact
# camera), and read as driving forwards it turns its heading, and every slot placed by it,
# round by pi
BACK_OUT = 5.0  # times the speed's noise
BACK_SLACK = 1.05  # times v_back


@dataclass(slots=True)
class LeaderTrack:
    """One leader's track in the follower's frame: position, velocity and heading.

    The camera's error is not known beforehand: it is measured from the filter's own
    residuals, and sets the time constant (`time_constant`) so that the speed's noise is
    v_noise. The heading is the direction of motion when the leader moves at v_heading or
    HEADING_OUT times the speed's noise, whichever is more (an exact camera sees the
    direction of the slightest motion, a noisy one only of a brisk one). A unicycle moves
    along its heading, backwards at most v_back, so well above that (BACK_OUT times the
    speed's noise) it is going forwards; slower,
    the direction is read as forwards or backwards, whichever is nearer the heading held.
    Slower still (a leader standing, or its speed lost in the noise) the heading is held:
    the last one it drove with, which is what a leader that stopped on its target, or
    settled on its slot, keeps."""

    tau_min: float  # s, the filter's shortest time constant (an exact camera)
    tau_max: float  # s, and its longest (the noisiest)
    v_noise: float  # m/s, the speed's noise the time constant is chosen for
    v_heading: float  # m/s: slower than this the motion says nothing of the heading
    v_back: float  # m/s, the fastest a robot backs up (inf: it may back up at any speed)
    leader: int | None = None  # whose track this is
    n: int = 0  # sightings so far
    t0: float = 0.0  # s, of the first
    t: float = 0.0  # s, of the last
    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    var: float = 0.0  # m^2, mean square residual per axis: the camera's error, measured
    tau: float = 0.0  # s, the time constant in use
    heading: float | None = None  # None until the leader has been seen moving
    tau_h: float = 0.0  # s: the heading is read off the velocity averaged over this long
    hvx: float = 0.0
    hvy: float = 0.0
    noise: float = 0.0  # m/s, the speed's noise (std per axis) at the time constant in use

    def update(self, leader: int, t: float, px: float, py: float) -> None:
        """A sighting of `leader` at (px, py) at time t; another leader starts a new track."""
        if leader != self.leader or t <= self.t:
            self.leader, self.n, self.heading = leader, 0, None
        if self.n == 0:
            self.x, self.y, self.vx, self.vy, self.t0 = px, py, 0.0, 0.0, t
            self.var, self.tau = 0.0, self.tau_min
        elif t - self.t > self.tau_min:
            # seen again after a gap (hidden, or out of range): what the leader did meanwhile
            # is no camera error, so it is not measured as one; the place is taken as seen,
            # the velocity and heading as they were
            self.x, self.y = px, py
        else:
            dt = t - self.t
            g, h = gains(self.n, dt, self.tau)
            ex = px - (self.x + self.vx * dt)
            ey = py - (self.y + self.vy * dt)
            self.x += self.vx * dt + g * ex
            self.y += self.vy * dt + g * ey
            self.vx += h / dt * ex
            self.vy += h / dt * ey
            kh = 1.0 if self.tau_h <= 0 else min(1.0, dt / self.tau_h)
            self.hvx += kh * (self.vx - self.hvx)
            self.hvy += kh * (self.vy - self.hvy)
            # the residuals' mean square over about tau_max (all of them while fewer)
            k = max(1.0 / self.n, dt / self.tau_max)
            self.var += k * ((ex * ex + ey * ey) / 2 - self.var)
            sigma = math.sqrt(self.var)
            self.tau = time_constant(sigma, dt, self.v_noise, self.tau_min, self.tau_max)
            self.noise = noise = speed_noise(sigma, dt, self.tau)
            if self.settled(t):
                self._turn(max(self.v_heading, HEADING_OUT * noise),
                           self.v_back * BACK_SLACK + BACK_OUT * noise)
        self.n, self.t = self.n + 1, t

    def _turn(self, v_min: float, v_forwards: float) -> None:
        v = math.hypot(self.hvx, self.hvy)
        if v < v_min:
            return
        moving = math.atan2(self.hvy, self.hvx)
        if self.heading is None or v > v_forwards:
            self.heading = moving
        elif abs(wrap(moving - self.heading)) > math.pi / 2:
            self.heading = wrap(moving + math.pi)  # backing up
        else:
            self.heading = moving

    def predict(self, t: float) -> tuple[float, float]:
        """Where the leader is at t by its track: the last place carried on at its velocity
        once the track has settled (before, the velocity is noise), else the last place."""
        if not self.settled(self.t):
            return self.x, self.y
        return self.x + self.vx * (t - self.t), self.y + self.vy * (t - self.t)

    def settled(self, t: float) -> bool:
        """Whether the track is as long as its time constant: before, the first few
        sightings' errors are the speed's (two sightings 15 cm apart by the camera's error,
        20 ms apart, make 7.5 m/s), and the speed and heading are not told."""
        return self.n >= 2 and t - self.t0 >= self.tau

    def speed(self) -> float | None:
        """The leader's speed along its heading (negative backing up); without a heading yet,
        how fast it moves; None until the track has settled."""
        if not self.settled(self.t):
            return None
        if self.heading is None:
            v = math.hypot(self.vx, self.vy)
        else:
            v = self.vx * math.cos(self.heading) + self.vy * math.sin(self.heading)
        return 0.0 if abs(v) < max(self.v_heading, STILL_OUT * self.noise) else v


def slot_offsets(rows: dict) -> dict[int, tuple[float, float]]:
    """Each robot's slot relative to the lead robot's position, in the lead's frame (x ahead),
    through the chain of rows {id: (leader, dpsi, l)} (leader 0: the lead); a robot whose
    chain does not reach the lead is left out."""
    out: dict[int, tuple[float, float]] = {}
    for rid in rows:
        ox = oy = 0.0
        cur, hops = rid, 0
        while cur in rows and rows[cur][0] != 0 and hops <= len(rows):
            lid, dpsi, l_d = rows[cur]
            ox, oy, cur, hops = ox - l_d * math.cos(dpsi), oy + l_d * math.sin(dpsi), lid, hops + 1
        if cur in rows and rows[cur][0] == 0:
            out[rid] = (ox, oy)
    return out


def shape_heading(pairs) -> float:
    """The heading of a team's frame: the turn that best lays the slots (x, y in the lead's
    frame, `slot_offsets`) onto the places seen, in least squares, for pairs
    ((slot_x, slot_y), (x, y)) of two or more robots (as formation.shape_error fits it)."""
    n = len(pairs)
    sx = sum(o[0] for o, _ in pairs) / n
    sy = sum(o[1] for o, _ in pairs) / n
    px = sum(p[0] for _, p in pairs) / n
    py = sum(p[1] for _, p in pairs) / n
    cross = dot = 0.0
    for (ox, oy), (x, y) in pairs:
        ax, ay, bx, by = ox - sx, oy - sy, x - px, y - py
        cross += ax * by - ay * bx
        dot += ax * bx + ay * by
    return math.atan2(cross, dot)
