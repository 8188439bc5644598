"""Parameters of the behavioural dynamics for the three platforms of Appendix B, in SI.

Appendix B states the Khepera and large-robot rates as multiples of the cycle time dt, so
they are rebuilt for each cycle's dt ("the relaxation rates are adapted automatically as a
function of the computation cycle", Sect. 5.2). Entries written `k dt` for alpha are read as
relaxation *times*, alpha = 1/(k dt): read as rates they would violate the hierarchy (26)
(alpha_col = 4.5 dt would be far slower than lambda_col = 1/(40 dt)), read as times they keep it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

from swarm import plugins


# slots: the controller reads a dozen of these a cycle, each several times faster than from
# an instance dict
@dataclass(frozen=True, slots=True)
class Params:
    beta1: float  # 1/s, maximal obstacle repulsion strength (lambda_obs at contact)
    beta2: float  # m, decay length of the repulsion with distance
    lambda_col: float  # 1/s
    lambda_lin: float  # 1/s
    lambda_obl: float  # 1/s
    t_delta: float  # s, T_Delta of eq. (4)
    alpha_obs: float  # 1/s
    alpha_col: float  # 1/s
    alpha_lin: float  # 1/s
    alpha_obl: float  # 1/s
    gamma: float  # rad, half separation of the approach and divert attractors
    mu: float  # m, width of the sigmoid (9)
    k_v: float  # gain of the line speed rule (12)
    t2c_obs: float  # s, time to contact kept near obstacles (24)
    v_cruise: float  # m/s, the lead robot's cruise speed and the followers' reference
    v_max: float  # m/s, limit on the path velocity
    lambda_tar: float  # 1/s, the lead robot's target attractor (docs/paper.md, erratum 5)
    q_stoch: float  # rad^2/s, strength of the Gaussian white noise f_stoch (docs/paper.md, erratum 8)
    q_wander: float  # rad^2/s, heading noise of a lead robot with no target
    line_rule: str = "invariant"  # "paper": eqs. (12)-(16) as written; "invariant": docs/paper.md, erratum 7
    leader_timeout: float = 1.0  # s a follower holds a silent leader's last estimate
    # m/s; a robot backs up blind (its sensors face forward), so backing up is limited to
    # this speed. The paper's eq. (4) has no limit (inf), and at random starts its followers
    # reversed at up to 1 m/s into robots behind them.
    v_reverse_max: float = math.inf
    # A leader standing still (at its target, halted, paused): eq. (4) with v_j = 0 and
    # l = l_d gives v = 0, so a follower off its bearing never moves again. "slot" (default)
    # blends in the slot dynamics (agents/dynamics.py f_slot, v_slot) as the leader's speed
    # falls below v_stand; "paper" keeps eq. (4) as written. docs/tuning.md has the figures.
    standing: str = "slot"
    v_stand: float = 0.05  # m/s, leader speed below which the slot dynamics start to count
    v_approach: float = 0.4  # m/s, top speed of the approach to the slot
    slot_align: float = 0.06  # d_align / l_d: where the heading turns from the slot to the leader's
    slot_reverse: float = 0.1  # / l_d: a slot behind and nearer than this is backed into
    # / l_d: farther from its slot than this a follower never backs up (only the slot's own
    # last stretch is worth backing blind into), and nowhere does it back into a robot it
    # knows is behind it (its leader; in vision mode every robot its camera sees). In the
    # gauntlet's collisions (tuning seeds 1-100 and 1001-1200 alike) a robot backed into one
    # behind it, mostly while forming from a random start: 7 runs of 800 on the tuning seeds
    # had a contact with backing anywhere, 3 with 0.5 (685 formed and held, against 689),
    # 3 with 0.1 (670: a follower ahead of its slot beside its leader looped round to it)
    reverse_near: float = 0.5
    slot_leave: float = 1.5  # a settled robot leaves its slot at this many d_align (under 10 % of l_d)
    back_band: float = 0.2  # |cos| hysteresis of backing into a slot (0: none)
    arrival_radius: float = 0.05  # m: the lead robot stops this near its target
    # m: within this of its target the lead robot holds the course it came in on (the
    # target's direction there) and stops where the target is abeam or within arrival_radius;
    # 0: it homes on the target to the end, as the paper's (turning as it stops, a few
    # centimetres off sideways being a large bearing there, and its team's shape with it)
    lead_hold: float = 0.0
    # Beyond the paper: in motion, the weight of the slot-tracking terms (agents/dynamics.py
    # v_track) against the row's own, where the leader's heading is known (its broadcast).
    # In the oblique dynamics (6)-(11) a follower off its bearing drifts back at about
    # v_j / l_i per second, and a chain of line or oblique rows sways link by link; tracking
    # closes the slot at 1 / T_Delta. 1 (on) by default: on the gauntlet's tuning seeds 1-12
    # of six families (docs/reproduction.md, "The gauntlet") 46 of 72 runs formed and held
    # with 0 (and a live switch's rows taken by id), 56 with 1 (and the switch matched to
    # the slots); a live switch to line-6 from random starts, ids fixed: 2 of 6 with 0, 5
    # of 6 with 1. 0 runs the paper's terms alone.
    track: float = 1.0
    # Beyond the paper: while its sensors see something, the lead robot's speed falls with
    # cos(heading - target's direction), by this weight. Two teams crossing, each lead held
    # off its course by the other beside it, marched on together for metres; the one more off
    # course now lets the other pass. Tuning seeds 1-12, crossing family: 9 of 12 formed and
    # held with 0, 12 with 1. Slowing in the open too (turning to the target at the start)
    # held the team back: random-start p50 26.6 s against 22.8 s.
    lead_yield: float = 1.0
    # s: the time constant of the leader's heading that tracking places the slot by (a turn
    # of more than agents/controller.TURN passes faster). By the raw heading (0) the sway of a
    # column of seven grew link by link to 10 deg at its tail; 1.5 s: 1.2 deg (test_chains)
    track_tau: float = 1.5
    # Beyond the paper: a reading at the sensor's shortest range (Body.range_min, where it is
    # clipped) counts as a contact: the force-let's width sigma_s (20) and eq. (24)'s time to
    # contact are measured from range_min (agents/dynamics.py obstacle_forcelets,
    # v_obstacle). On for the Khepera, whose IR reads 2 cm for a box against its rim (range_min
    # 2 cm, its radius 2.75 cm, beta2 2.5 cm): khepera-line-obstacle's R3 crept into its box
    # at 0.02 / t2c_obs = 2.9 mm/s and took a box 12 deg beside its heading for clear; with it
    # on (and track_round), 0 collisions in 10 seeds, 6185 collision ticks without. Off
    # elsewhere: paper-sim reads down to 0 (no difference), and Gusmao robots (10 cm) with it
    # formed later or not at all behind a lead wandering among the walls (vision-column seeds
    # 1-4, first formed at 11.4, 17.6, 19.7, 10.3 s without it; never, never, 85.1, 10.3 s
    # with it).
    blind_contact: bool = False
    # Beyond the paper: outside a repulsion range too, a time to contact of guard_ahead x
    # t2c_obs is kept with whatever each sensor ahead sees, along that sensor (agents/
    # dynamics.py v_ahead). Without it a robot turning towards a standing robot beside its
    # heading drove into it (the gauntlet's report seeds: 5 of 8 runs with a contact were of
    # this kind). 0: off.
    guard_ahead: float = 0.25
    # Beyond the paper: an opening narrower than this many body diameters between two things
    # the sensors see is taken for a wall between them (agents/dynamics.py with_gaps): a
    # robot drove into the gap between a box and a post, its two sides' force-lets
    # cancelling, and stayed wedged there. 0: off.
    gap_width: float = 1.25
    # Beyond the paper: with slot tracking on, where the sensors see something and the
    # heading is more than 90 deg off the tracking velocity, the row's own speed (forward
    # only) replaces tracking's (negative) one (agents/controller.py _tracking). On for the
    # Khepera: R3, turned away from
    # its box, backed blind into it (v_reverse_max, no rear sensors; 347-422 collision
    # ticks a seed without it). Off for paper-sim, whose rear sensors stop its backing:
    # there, teams crossing each other drove on at the row's speed beside the other team
    # (gauntlet tuning seeds 1-40, crossing: draws 14, 20 and 30 formed and held without
    # it, not with it).
    track_round: bool = False
    # s: without track_round, a follower farther than reverse_near from a slot behind it may
    # not back, and stands to turn round; one that has stood so this long with its sensors
    # seeing something beside it, nothing within 35 deg of its heading, drives on at the
    # row's speed (forward only) as track_round has it, as what it sees may be what holds
    # its heading. With something ahead too, a robot jammed among its team crept into one
    # 13 deg off its heading (tuning failure 56, 444 contact ticks; none with the rule). A
    # survivor re-planned behind the failed lead's body (leader-failure-reshape) stood
    # beside the body, the body holding it from turning round, to the end of the run: 1 of
    # 10 seeds re-formed, 10 of 10 with this.
    # Gauntlet tuning seeds 1-40, the seven paper-sim families: 271 of 280 formed and held
    # with it as without (231 runs the same to the tick; failure 18 and vision 15 now hold,
    # switch 32's column-11 and radio-loss 4's twelve end just off). At once (0): 271 as
    # well, but crossing teams drove on beside each other (40 -> 38) and random-start's p50
    # rose from 18.7 to 22.6 s. inf: it stands for good.
    round_after: float = 3.0
    # Vision mode (beyond the paper): a follower estimates its leader's velocity from the
    # camera's sightings placed by its own odometry (agents/sighting.py). The filter's time
    # constant, in [vision_tau_min, vision_tau_max], is set by the camera's error, measured,
    # so that the speed's noise is vision_v_noise; a leader seen moving slower than
    # vision_v_heading, or than twenty times that noise, says nothing of its heading, and
    # the last one is held (docs/paper.md, "What a camera does not give").
    vision_v_noise: float = 0.008  # m/s, 2 % of paper-sim's cruise speed
    vision_v_heading: float = 0.01  # m/s
    vision_tau_min: float = 0.2  # s, ten 20 ms cycles
    vision_tau_max: float = 3.0  # s
    # a leader the camera loses (hidden behind another robot, or out of range) is carried on
    # its track, placed by the follower's odometry, for this long; then the follower drives
    # to where it last saw it and stops there (mode "lost"). A robot crossing between two at
    # cruise speed hides the leader for well under a second; 3 s carries a track of a few
    # metres' error at most, by its speed's noise of vision_v_noise
    vision_hold: float = 3.0  # s
    # the heading is read off the velocity averaged over vision_tau_h: read off the filter's
    # own velocity, a leader stopping on its target left the direction of its last slow,
    # noisy centimetres, and its standing follower's slot swung by l per radian of it. On the
    # tuning seeds 1-20 with Sect. 5.3's errors, chain of three 13 -> 19 of 20, hexagon
    # 14 -> 20 (1 and 2 s alike)
    vision_tau_h: float = 1.0  # s

    def __post_init__(self):
        if self.standing not in STANDING:
            raise ValueError(f"params.standing: expected one of {', '.join(STANDING)}, "
                             f"got {self.standing!r}")
        for name, lo, hi in (("track", 0.0, 1.0), ("lead_yield", 0.0, 1.0),
                             ("back_band", 0.0, 0.99), ("slot_leave", 1.0, math.inf),
                             ("track_tau", 0.0, math.inf), ("gap_width", 0.0, math.inf),
                             ("guard_ahead", 0.0, math.inf)):
            x = getattr(self, name)
            if not lo <= x <= hi:
                raise ValueError(f"params.{name}: must be in [{lo:g}, {hi:g}], got {x!r}")


STANDING = ("slot", "paper")


def paper_sim(dt: float = 0.02) -> Params:
    """Sect. 5.1 simulation. Appendix B leaves alpha blank (docs/paper.md, erratum 6): alpha_k = 10/s is
    well above lambda_k = 1.5/s (lambda_k << alpha_k), and alpha_obs = 1/dt = 50/s is the
    fastest relaxation a forward Euler step of 20 ms can take, above lambda_obs <= beta1 = 20/s
    (lambda_obs << alpha_obs as far as the step allows); lambda_k << lambda_obs holds too.
    The paper gives no cruise speed (docs/paper.md, erratum 10): 0.4 m/s with a 1 m/s limit suits a
    30 cm robot. T_Delta is 1.5 s, not the paper's 4 s: with 4 s a follower closes a gap
    of 1 m at only 0.25 m/s over the reference and S_hex1 needs about 20 s from a line
    start, the triangle from a column about 36 s; 1.5 s gives 16 s and 17 s
    (docs/tuning.md has the sweep)."""
    return Params(
        beta1=20.0, beta2=0.20, lambda_col=1.5, lambda_lin=1.5, lambda_obl=1.5, t_delta=1.5,
        alpha_obs=min(50.0, 1.0 / dt), alpha_col=10.0, alpha_lin=10.0, alpha_obl=10.0,
        gamma=math.pi / 4, mu=0.15, k_v=6.0, t2c_obs=4.0, v_cruise=0.4, v_max=1.0,
        lambda_tar=1.5, q_stoch=1e-3, q_wander=0.05,
        # its nine sensors cover the front 240 deg only: backing up blind at the leader's
        # speed or more (eq. (4)) ran followers into robots behind them at random starts.
        # On the gauntlet's tuning seeds 1-12 of six families (docs/reproduction.md, "The
        # gauntlet"), slot tracking on: at 0.1 m/s two followers backed into each other in 9
        # runs of 72. With the way round the leader too: 0 (never back up) 51 of 72 formed
        # and held, 1 run with a contact, robots ahead of their slots having to loop round;
        # 0.05, 61 of 72, 2 runs with a contact
        v_reverse_max=0.05,
        standing="slot", v_stand=0.05, v_approach=0.4, arrival_radius=0.05,
        lead_hold=1.0,
    )


def khepera(dt: float = 0.06) -> Params:
    """Sect. 5.2 Kheperas, matrices in mm (beta2 = 25 mm, mu = 100 mm). Cycle 40-80 ms."""
    return Params(
        beta1=1 / (4 * dt), beta2=0.025, lambda_col=1 / (40 * dt), lambda_lin=1 / (40 * dt),
        lambda_obl=1 / (40 * dt), t_delta=7 * dt, alpha_obs=1 / (4.5 * dt),
        alpha_col=1 / (4.5 * dt), alpha_lin=1 / (4.5 * dt), alpha_obl=1 / (4.5 * dt),
        gamma=math.pi / 4, mu=0.100, k_v=4.0, t2c_obs=115 * dt, v_cruise=0.02, v_max=0.1,
        lambda_tar=1 / (40 * dt), q_stoch=1e-4, q_wander=0.02,
        # six sensors, none facing back, so backing up is blind: at most an eighth of the
        # cruise speed, as paper-sim's 0.05 of 0.4. Never backing up, a column's follower left
        # too near its stopped leader cannot close the last centimetres of its slot: gauntlet
        # tuning seeds 1-100, khepera draws without drift, 77 formed and held with 0 (8 runs
        # with a contact), 86 with 0.0025 (9). Unlimited (eq. (4)), followers backed into
        # each other in 4 of 12 draws
        v_reverse_max=0.0025,
        # the paper-sim values scaled by cruise speed (0.02 / 0.4) and by body (6 / 30 cm)
        standing="slot", v_stand=0.0025, v_approach=0.02, arrival_radius=0.01,
        lead_hold=0.1,  # paper-sim's at the gauntlet's Khepera scale (its shapes at a tenth)
        # paper-sim's scaled by cruise speed; ten 60 ms cycles
        vision_v_noise=0.0004, vision_v_heading=0.0005, vision_tau_min=0.6,
        # IR clipped at 2 cm, six sensors all facing forward (the fields say why)
        blind_contact=True, track_round=True,
    )


def gusmao(dt: float = 0.053) -> Params:
    """Sect. 5.3 large robots with vision, lengths in cm (beta2 = 25 cm, mu = 10 cm). K_v is
    not given (they ran no line formation); the Khepera value stands in."""
    return Params(
        beta1=1 / (5 * dt), beta2=0.25, lambda_col=1 / (20 * dt), lambda_lin=1 / (20 * dt),
        lambda_obl=1 / (20 * dt), t_delta=6.0, alpha_obs=1 / dt, alpha_col=1 / (5 * dt),
        alpha_lin=1 / (5 * dt), alpha_obl=1 / (5 * dt), gamma=math.pi / 4, mu=0.10, k_v=4.0,
        t2c_obs=100 * dt, v_cruise=0.15, v_max=0.5, lambda_tar=1 / (20 * dt), q_stoch=1e-4,
        # a gentle wander, turning mostly at the walls, as the lead robot of Fig. 41 does
        q_wander=0.004,
        standing="slot", v_stand=0.02, v_approach=0.15, arrival_radius=0.05,
        # paper-sim's scaled by cruise speed; ten 53 ms cycles
        vision_v_noise=0.003, vision_v_heading=0.004, vision_tau_min=0.5,
        # its lead robot wanders and turns at the walls: averaged over 1 s the heading lagged
        # the turns, and in vision-oblique seed 1 the follower ran into its leader (346
        # ticks in contact), in vision-column seed 2 it grazed a wall; over 0.3 s, seeds 1-10
        # of both, no contact (0.0001 s alike)
        vision_tau_h=0.3,
    )


PLATFORMS = {"paper-sim": paper_sim, "khepera": khepera, "gusmao": gusmao}


@lru_cache(maxsize=256)
def for_platform(name: str, dt: float, **overrides) -> Params:
    """The platform's parameters at cycle time dt, with named fields overridden: a builtin's,
    or a plugin's (swarm.plugins.Platform.params)."""
    if name in PLATFORMS:
        p = PLATFORMS[name](dt)
    else:
        p = _plugin_params(name, dt)
    return replace(p, **overrides) if overrides else p


def _plugin_params(name: str, dt: float) -> Params:
    found = plugins.get("platforms", name)
    if found is None:
        raise ValueError(f"robot: {plugins.unknown('platforms', name, list(PLATFORMS))}")
    try:
        p = found.obj.params(dt)
    except Exception as e:  # noqa: BLE001 - whatever a plugin raises, one line naming it
        raise plugins.PluginError(f"plugin {found.source}: platform {name!r}: params({dt:g}) "
                                  f"failed ({plugins.describe_error(e)})") from None
    if not isinstance(p, Params):
        raise plugins.PluginError(f"plugin {found.source}: platform {name!r}: params(dt) must "
                                  f"return swarm.params.Params, got {type(p).__name__}")
    return p


def hierarchy_holds(p: Params, range_min: float = 0.0) -> bool:
    """The relaxation-rate hierarchy (26): lambda_k < alpha_k, lambda_obs < alpha_obs,
    lambda_k < lambda_obs (strict; "<<" is a matter of degree). lambda_obs is the strongest
    repulsion a sensor can produce, at its shortest reading (docs/paper.md, erratum 4)."""
    lam = (p.lambda_col, p.lambda_lin, p.lambda_obl)
    alp = (p.alpha_col, p.alpha_lin, p.alpha_obl)
    lam_obs = p.beta1 * math.exp(-range_min / p.beta2)
    return (all(a > l for a, l in zip(alp, lam, strict=True)) and lam_obs < p.alpha_obs
            and max(lam) < lam_obs)
