"""The behavioural dynamics of Monteiro & Bicho (2010), Sects. 4.1-4.3, as pure functions.

Heading: column (3), oblique (6)-(11), line (oblique with dpsi = +-pi/2), obstacle
force-lets (19)-(20), their sum (21), the obstacle potential (25). Path velocity: (4)-(5),
the line rule (12)-(16) and a frame-invariant alternative, the obstacle rule (24), combined
as in (22)-(23). Angles in radians, lengths in metres. Every function of `phi` also accepts
a numpy array of headings, which is how the fixed points are found.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.params import Params

try:
    import cython
except ImportError:  # plain Python, no Cython installed: its decorators, doing nothing
    from swarm import cython_shim as cython

if cython.compiled:  # C's own: the functions Python's math module calls, the same numbers
    from cython.cimports.libc.math import atan, atan2, copysign, cos, exp, sin, tan
else:
    from math import atan, atan2, copysign, cos, exp, sin, tan

# The functions of scalars alone are typed for the compiled kernel (swarm/kernel.py): C
# doubles throughout, Python's own algorithm kept where it has one (math.hypot).

TWO_PI = 2 * math.pi


def wrap(a):
    """Angle(s) to (-pi, pi]."""
    if isinstance(a, np.ndarray):
        return np.pi - np.mod(np.pi - a, TWO_PI)
    return math.pi - (math.pi - a) % TWO_PI


def _sin(x):
    return np.sin(x) if isinstance(x, np.ndarray) else math.sin(x)





# --- heading: formation terms ---------------------------------------------------------------


def f_column(phi, psi: float, lam: float):
    """Eq. (3): an attractor at the direction psi in which the leader is seen."""
    return -lam * _sin(phi - psi)


@cython.ccall
@cython.locals(l=cython.double, l_d=cython.double, mu=cython.double, z=cython.double)
@cython.returns(cython.double)
def approach_strength(l: float, l_d: float, mu: float) -> float:
    """Eq. (9): grows with the distance to the leader; 1/2 at the desired distance."""
    z = -(l - l_d) / mu
    if z > 700:  # exp overflows; the sigmoid is 0 to double precision there
        return 0.0
    return 1.0 / (1.0 + exp(z))


@cython.ccall
@cython.locals(psi=cython.double, dpsi=cython.double, gamma=cython.double, s=cython.double)
def oblique_directions(psi: float, dpsi: float, gamma: float) -> tuple[float, float]:
    """Eqs. (8), (10): the approach and divert directions, 2 gamma apart around psi + dpsi."""
    s = copysign(1.0, dpsi) if dpsi != 0 else 0.0
    return psi + dpsi - s * gamma, psi + dpsi + s * gamma


def f_oblique(phi, psi: float, dpsi: float, l: float, l_d: float, lam: float, gamma: float,
              mu: float):
    """Eqs. (6)-(11), and line formation (Sect. 4.1.3) with dpsi = +-pi/2."""
    lam_app = approach_strength(l, l_d, mu)
    psi_app, psi_div = oblique_directions(psi, dpsi, gamma)
    return -lam * (lam_app * _sin(phi - psi_app) + (1.0 - lam_app) * _sin(phi - psi_div))


def f_target(phi, psi_tar: float, lam: float):
    """The lead robot's attractor at the direction of its target (docs/paper.md, erratum 5)."""
    return -lam * _sin(phi - psi_tar)


# --- heading: obstacles ---------------------------------------------------------------------


@cython.locals(radius=cython.double, sensor_width=cython.double, range_max=cython.double,
               range_min=cython.double, half=cython.double, d=cython.double, theta=cython.double,
               beta1=cython.double, beta2=cython.double)
def obstacle_forcelets(ranges, sensor_angles, p: Params, radius: float, sensor_width: float,
                       range_max: float, range_min: float = 0.0
                       ) -> list[tuple[float, float, float]]:
    """(theta_s, lambda_s, sigma_s) of the repulsive force-let of each sensor that sees
    something (docs/paper.md, erratum 4); its direction is psi_s = phi + theta_s.

    lambda_s = beta1 exp(-d_s / beta2); sigma_s = arctan(tan(dtheta/2) + R / (R + d_s)). A
    sensor reading its full range saw nothing and erects no force-let: otherwise a robot in
    open space would be pushed by every sensor at beta1 exp(-range / beta2). Scalar maths:
    for nine sensors it is several times faster than numpy.

    With `range_min` (the caller's, under params.blind_contact) sigma_s, the angle the
    obstacle (grown by the robot's radius) takes up, is measured from the sensor's shortest
    reading, not from the rim: a sensor reads range_min for anything at or inside it, so at
    that reading the obstacle may be touching, and is taken to be. A Khepera's IR reads 2 cm
    for a box against its rim; with sigma_s of 2 cm (40 deg, not 52) the box beside its
    heading fell outside the repulsion range and the robot drove its shoulder into it.
    lambda_s stays the reading's, the strongest being beta1 exp(-range_min / beta2), which
    keeps the hierarchy (26) (hierarchy_holds)."""
    if len(ranges) != len(sensor_angles):
        raise ValueError(f"{len(ranges)} readings for {len(sensor_angles)} sensors")
    if not len(ranges) or min(ranges) >= range_max - 1e-9:  # the open: nothing seen
        return []
    half = tan(sensor_width / 2)
    beta1, beta2 = p.beta1, p.beta2
    out = []
    for d, theta in zip(ranges, sensor_angles, strict=True):
        if d < range_max - 1e-9:
            out.append((theta, beta1 * exp(-d / beta2),
                        atan(half + radius / (radius + max(0.0, d - range_min)))))
    return out


@cython.locals(radius=cython.double, range_max=cython.double, width=cython.double,
               i=cython.int, j=cython.int, n=cython.int, di=cython.double, dj=cython.double,
               ax=cython.double, ay=cython.double, bx=cython.double, by=cython.double,
               mx=cython.double, my=cython.double, best=cython.double, bx_=cython.double,
               by_=cython.double)
def with_gaps(ranges, sensor_angles, radius: float, range_max: float, width: float):
    """(ranges, angles): the readings, and where the way ahead passes between two things the
    sensors see closer together than `width`, one more reading: of the wall that opening is
    taken for, at its middle, its distance from the rim (the nearest such opening's).

    A sensor sees along its axis from the rim, at (R + d_s)(cos theta_s, sin theta_s) in
    the robot's frame; between two hits on either side of the heading closer together than
    the robot is wide it cannot pass. Seen as two force-lets beside the heading, the two
    sides' repulsion cancelled, the potential (25) stayed negative and (24) never slowed
    the robot: one drove into the gap between a box and a post, on a box corner that no
    sensor's ray met, and stayed wedged there."""
    n = len(ranges)
    best = math.inf
    bx_ = by_ = 0.0
    for i in range(n):
        if sensor_angles[i] >= 0.0 or ranges[i] >= range_max - 1e-9:
            continue
        di = radius + ranges[i]
        ax, ay = di * cos(sensor_angles[i]), di * sin(sensor_angles[i])
        for j in range(n):
            if sensor_angles[j] <= 0.0 or ranges[j] >= range_max - 1e-9:
                continue
            dj = radius + ranges[j]
            bx, by = dj * cos(sensor_angles[j]), dj * sin(sensor_angles[j])
            if (bx - ax) * (bx - ax) + (by - ay) * (by - ay) >= width * width:
                continue
            mx, my = (ax + bx) / 2, (ay + by) / 2
            if mx > 0.0 and mx * mx + my * my < best:
                best, bx_, by_ = mx * mx + my * my, mx, my
    if best == math.inf:
        return ranges, sensor_angles
    return (tuple(ranges) + (max(0.0, math.hypot(bx_, by_) - radius),),
            tuple(sensor_angles) + (atan2(by_, bx_),))


def f_obstacles(phi, phi_now: float, forcelets):
    """Eqs. (19)-(20) at heading(s) phi, for force-lets erected at heading phi_now."""
    if isinstance(phi, np.ndarray):
        total = np.zeros_like(phi, dtype=float)
        for theta, lam, sig in forcelets:
            d = wrap(phi - (phi_now + theta))
            total += lam * d * np.exp(-d * d / (2 * sig * sig))
        return total
    total = 0.0
    for theta, lam, sig in forcelets:
        d = wrap(phi - (phi_now + theta))
        total += lam * d * math.exp(-d * d / (2 * sig * sig))
    return total


_INV_SQRT_E = 1 / math.sqrt(math.e)


def u_obstacles(phi, phi_now: float, forcelets):
    """Eq. (25): positive where phi lies inside a repulsion range, negative outside."""
    arr = isinstance(phi, np.ndarray)
    ex = np.exp if arr else math.exp
    total = np.zeros_like(phi, dtype=float) if arr else 0.0
    for theta, lam, sig in forcelets:
        d = wrap(phi - (phi_now + theta))
        total = total + lam * sig * sig * (ex(-d * d / (2 * sig * sig)) - _INV_SQRT_E)
    return total


# --- path velocity --------------------------------------------------------------------------


@cython.ccall
@cython.locals(l=cython.double, l_d=cython.double, v_ref=cython.double, t_delta=cython.double)
@cython.returns(cython.double)
def v_column(l: float, l_d: float, v_ref: float, t_delta: float) -> float:
    """Eq. (4): faster than the leader when too far; the reference flips sign when too close,
    so that the follower can back away."""
    if l >= l_d:
        return v_ref - (l_d - l) / t_delta
    return -v_ref - (l_d - l) / t_delta


def _quadrant(a: float) -> int:
    """0..3 for A..D of Fig. 8: [0, pi/2), [pi/2, pi), [pi, 3pi/2), [3pi/2, 2pi)."""
    return int((a % TWO_PI) // (math.pi / 2)) % 4


def v_line_paper(psi: float, phi: float, v_ref: float, k_v: float) -> float:
    """Eqs. (12)-(16) as written: quadrant tests on the absolute angles psi and phi. This
    depends on the world frame (docs/paper.md, erratum 7); kept as the "paper" option."""
    qa, qb = _quadrant(psi), _quadrant(phi)
    A, B, C, D = (qa == 0, qa == 1, qa == 2, qa == 3)
    Ap, Bp, Cp, Dp = (qb == 0, qb == 1, qb == 2, qb == 3)
    de1 = (A and Bp) or (B and Cp) or (Ap and (C or D))
    de2 = (A and Cp) or (D and Bp) or (Dp and (B or C))
    ac1 = (A and (Ap or Dp)) or (C and (Bp or Cp))
    ac2 = (B and (Ap or Bp)) or (D and (Cp or Dp))
    s, c = abs(math.sin(psi)), abs(math.cos(psi))
    # the four terms are meant to be mutually exclusive; (13)-(16) overlap in a few cells,
    # where the sum is what the equation says
    return v_ref * (de1 * (1 - s) + de2 * (1 - c) + ac1 * (1 + k_v * s) + ac2 * (1 + k_v * c))


@cython.ccall
@cython.locals(psi=cython.double, phi=cython.double, v_ref=cython.double, k_v=cython.double,
               e=cython.double)
@cython.returns(cython.double)
def v_line_invariant(psi: float, phi: float, v_ref: float, k_v: float) -> float:
    """What Sect. 4.1.3 says the rule does, from the leader's bearing psi - phi only: speed
    up to v_ref (1 + K_v e) when the leader is ahead (e = cos(psi - phi) > 0, the follower is
    behind), slow down to v_ref (1 - |e|) when it is behind; v_ref when beside."""
    e = cos(psi - phi)
    return v_ref * (1 + k_v * e) if e >= 0 else v_ref * (1 - abs(e))


@cython.ccall
@cython.locals(d_min=cython.double, t2c=cython.double, range_min=cython.double)
@cython.returns(cython.double)
def v_obstacle(d_min: float, t2c: float, range_min: float = 0.0) -> float:
    """Eq. (24): a constant time to contact with the nearest sensed obstruction, its distance
    counted from `range_min` (params.blind_contact: at the sensor's shortest reading the
    obstruction may be touching, obstacle_forcelets; v = range_min / t2c, 2.9 mm/s for a
    Khepera, pushed a robot on into a box it was already against)."""
    return max(0.0, d_min - range_min) / t2c


@cython.locals(range_max=cython.double, t2c=cython.double, range_min=cython.double,
               d=cython.double, theta=cython.double, c=cython.double, v=cython.double)
@cython.returns(cython.double)
def v_ahead(ranges, sensor_angles, range_max: float, t2c: float, range_min: float = 0.0
            ) -> float:
    """Eq. (24) along each sensor that looks ahead: at path velocity v an obstruction seen
    at theta_s closes at v cos(theta_s), so v <= (d_s - range_min) / (t2c cos(theta_s)) keeps
    the time to contact t2c with each. Eq. (22) applies (24) only inside a repulsion range;
    outside it (the potential (25) summed over the sensors being negative) a robot turning
    towards a standing one beside its heading drove into it at up to 0.7 m/s. inf where no
    sensor ahead sees anything."""
    v = math.inf
    for d, theta in zip(ranges, sensor_angles, strict=True):
        c = cos(theta)
        if d < range_max - 1e-9 and c > 1e-9:
            v = min(v, max(0.0, d - range_min) / (t2c * c))
    return v


@cython.ccall
@cython.locals(dist=cython.double, radius=cython.double, v_cruise=cython.double,
               t_delta=cython.double)
@cython.returns(cython.double)
def v_lead(dist: float, radius: float, v_cruise: float, t_delta: float) -> float:
    """The lead robot cruises, slows down on the target itself (dist / T_Delta) and stops once
    within `radius` of it. Aiming at the target, not at the radius, brings it inside in
    finite time: slowing to stop at the radius only approaches it exponentially."""
    return 0.0 if dist <= radius else min(v_cruise, dist / t_delta)


# --- standing leader: the slot dynamics (beyond the paper) ----------------------------------


@cython.ccall
@cython.locals(l=cython.double, psi=cython.double, phi_leader=cython.double, dpsi=cython.double,
               l_d=cython.double, c=cython.double, s=cython.double, ox=cython.double,
               oy=cython.double)
def slot_offset(l: float, psi: float, phi_leader: float, dpsi: float, l_d: float
                ) -> tuple[float, float]:
    """The follower's slot relative to itself: its leader at distance l, direction psi, with
    heading phi_leader, and the slot l_d (-cos dpsi, sin dpsi) in the leader's frame (the
    formation matrix's slot, which puts the leader at psi = phi - dpsi, distance l_d)."""
    c, s = cos(phi_leader), sin(phi_leader)
    ox, oy = -l_d * cos(dpsi), l_d * sin(dpsi)
    return l * cos(psi) + c * ox - s * oy, l * sin(psi) + s * ox + c * oy


@cython.ccall
@cython.locals(ex=cython.double, ey=cython.double, l=cython.double, psi=cython.double,
               phi_leader=cython.double, radius=cython.double, back=cython.double, lx=cython.double,
               ly=cython.double, n2=cython.double, t=cython.double, behind=cython.double)
def around_leader(ex: float, ey: float, l: float, psi: float, phi_leader: float,
                  radius: float, back: float = 0.0) -> tuple[float, float]:
    """Where to head for a slot (ex, ey, relative to the follower) on the far side of its own
    leader (at distance l, direction psi): the straight way runs through the leader's body,
    whose repulsion then holds the follower on the wrong side for good (a line follower
    stuck beside its lead, the slot just across it). Then the way goes round behind the
    leader, to a point 4 radii behind it; a way that clears the leader by 3 radii or more is
    taken as it is. Beyond the paper, as the slot dynamics are."""
    lx, ly = l * cos(psi), l * sin(psi)
    n2 = ex * ex + ey * ey
    if n2 <= (3 * radius) * (3 * radius):
        return ex, ey
    t = (lx * ex + ly * ey) / n2
    if not 0.0 < t < 1.0 or math.hypot(lx - t * ex, ly - t * ey) >= 3 * radius:
        return ex, ey
    behind = 4 * radius + back
    return lx - behind * cos(phi_leader), ly - behind * sin(phi_leader)


@cython.ccall
@cython.locals(d=cython.double, d_align=cython.double)
@cython.returns(cython.double)
def slot_weight(d: float, d_align: float) -> float:
    """How much the heading is drawn to the slot rather than aligned with the leader: 0 at the
    slot, 1/2 at d_align, towards 1 beyond; 1 everywhere when d_align = 0 (no alignment)."""
    if d_align <= 0:
        return 1.0
    return d * d / (d * d + d_align * d_align)


def f_slot(phi, psi_slot: float, phi_leader: float, a: float, lam: float):
    """Standing heading dynamics: an attractor at the direction of the slot while far from it,
    moving over to the leader's heading as the slot is reached (weight a, `slot_weight`);
    the same form as the approach / divert blend of eq. (11)."""
    return -lam * (a * _sin(phi - psi_slot) + (1.0 - a) * _sin(phi - phi_leader))


@cython.ccall
@cython.locals(d=cython.double, psi_slot=cython.double, phi=cython.double, v_max=cython.double,
               t_delta=cython.double)
@cython.returns(cython.double)
def v_slot(d: float, psi_slot: float, phi: float, v_max: float, t_delta: float) -> float:
    """Standing speed: the slot's distance along the heading closed in T_Delta (backwards when
    the slot is behind), limited to v_max: zero at the slot, so nothing to jitter about."""
    return max(-v_max, min(v_max, d * cos(phi - psi_slot) / t_delta))


@cython.ccall
@cython.locals(ex=cython.double, ey=cython.double, v_leader=cython.double, phi_leader=cython.double,
               t_delta=cython.double, v_max=cython.double, c=cython.double, s=cython.double,
               vx=cython.double, vy=cython.double, n=cython.double, along=cython.double)
def v_track(ex: float, ey: float, v_leader: float, phi_leader: float, t_delta: float,
            v_max: float) -> tuple[float, float]:
    """Slot tracking in motion (beyond the paper): (heading, speed) from the velocity that
    keeps pace with the leader (its speed along its heading) and closes the slot offset
    (ex, ey) in T_Delta, limited to v_max. Where that velocity points backwards (a follower
    ahead of its slot, as its leader slows) the heading stays the leader's and the speed is
    its component along it: turning round would swing every slot behind it round too."""
    c, s = cos(phi_leader), sin(phi_leader)
    vx, vy = v_leader * c + ex / t_delta, v_leader * s + ey / t_delta
    n = math.hypot(vx, vy)
    if n > v_max:
        vx, vy, n = vx * v_max / n, vy * v_max / n, v_max
    along = vx * c + vy * s
    if along <= 0.0:
        return phi_leader, along
    return atan2(vy, vx), n


@cython.ccall
@cython.locals(v_ref=cython.double, v_stand=cython.double)
@cython.returns(cython.double)
def standing_weight(v_ref: float, v_stand: float) -> float:
    """1 when the leader stands still, falling linearly to 0 at a reference speed v_stand:
    the paper's dynamics in motion, the slot dynamics at rest, blended in between."""
    if v_stand <= 0:
        return 0.0
    return max(0.0, 1.0 - abs(v_ref) / v_stand)


@cython.ccall
@cython.locals(v=cython.double, v_d=cython.double, alpha=cython.double, dt=cython.double)
@cython.returns(cython.double)
def relax(v: float, v_d: float, alpha: float, dt: float) -> float:
    """Eq. (23) by one forward Euler step (Appendix A): v <- v + dt (-alpha (v - v_d))."""
    return v - dt * alpha * (v - v_d)


# --- fixed points ---------------------------------------------------------------------------

# half a degree off the whole degrees: the force-lets (19) jump at the antipode of their
# sensor, and sensors sit at whole degrees; a grid point exactly there gets the sign that
# rounding gives it, which made the fixed points depend on the frame
_GRID = np.linspace(-math.pi, math.pi, 361)[:-1] + math.pi / 360


def fixed_points(f, centre: float = 0.0, grid: np.ndarray = _GRID):
    """Zeros of a heading vector field f (vectorised over phi) on the circle, with their
    stability: (attractors, repellers) as angles in (-pi, pi]. An attractor is a zero where f
    crosses from + to - as phi grows. Found on a 1 deg grid (at half degrees) and refined linearly."""
    phis = grid + centre
    vals = np.asarray(f(phis), dtype=float)
    pos = vals > 0
    cross = np.nonzero(pos != np.append(pos[1:], pos[0]))[0]
    step = float(grid[1] - grid[0])
    n = len(vals)
    att, rep = [], []
    for i in cross.tolist():
        a, b = float(vals[i]), float(vals[(i + 1) % n])
        x = float(phis[i]) + step * (a / (a - b) if a != b else 0.5)
        (att if a > 0 else rep).append(wrap(x))
    return att, rep
