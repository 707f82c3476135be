"""The double-touch behaviour: plan one trajectory (thesis §4.1; Roncone et al.'s doubleTouch).

From home (``body.HOME_DEG``), the *target* arm presents a region (palm or forearm) in front of the
robot, then the other, *touching*, arm brings its index fingertip onto it, the finger against the skin
normal (the touching hand points with its index, :data:`.hand.POINTING_HAND_DEG`, for the whole
trajectory; the target hand stays open, :data:`.hand.DEFAULT_HAND_DEG`: see :func:`hand_postures`);
the touch is held ~5 s, then both arms return home, the target arm starting 0.1-0.3 s after
the fingertip has left the skin. With iCub_SIM's hands (``hands="icub_sim"``) the touching hand stays
open, as in the iCub_SIM recording, and each planning pass aims one of its index, middle, ring and
little fingertips (:data:`ICUB_SIM_AIMING_FINGERS`, drawn from the trajectory's RNG).

Planning, per trajectory (its own RNG), by attempts (see :func:`plan_trajectory` for the passes):

1. Presentation: sample target-arm postures in a box of joint angles (``PRESENT_LO/HI``, within
   ``MAX_EXCURSION`` of home) and keep the collision-free one whose region normal faces the touching
   arm's shoulder most squarely, within that arm's reach (see :func:`_present`).
2. Reach: solve the touching arm's IK (:mod:`.ik`) putting the index fingertip ``TOUCH_DEPTH`` into
   the region's surface, pointing along ``-normal`` (within ``REACH_POS_TOL`` and ``ALIGN_ANGLE``),
   within ``MAX_REACH_EXCURSION`` of home.
3. Approach: home -> reach posture directly if that path is free of contact until the touch, else via
   a posture ``STANDOFF`` in front of the target along its normal. The approach stops where any
   penetration first reaches ``TOUCH_DEPTH``. Accept only if the contacts there are all between
   fingertips of the touching hand and the target arm's skin, the intended region (when aiming at it)
   or, aiming at a neighbour, the region or a neighbour (:func:`.skin.neighbours`) is among them, and
   no penetration exceeds ``MAX_PLAN_DEPTH``; the paths are checked at ``CHECK_MOVE / CHECK_DT``
   points per move. Else retry with a new presentation.

Motion: minimum-jerk joint trajectories ``q(t) = q0 + (q1 - q0) (10 s^3 - 15 s^4 + 6 s^5)``, s = t/T,
whose peak speed ``1.875 |q1 - q0| / T`` is kept <= ``PEAK_SPEED`` deg/s (T >= ``MIN_MOVE`` s); a plan
longer than ``MAX_TRAJECTORY`` s is rejected.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bodyschema import body
from bodyschema.sim import hand, ik, skin
from bodyschema.sim.errors import SimError
from bodyschema.sim.model import ARM_PREFIX, ARMS, SimModel, other_arm

#: Penetration (m) of the fingertip into the target at the end of the approach.
TOUCH_DEPTH = 0.002
#: Deepest penetration (m) accepted anywhere in a planned touch posture.
MAX_PLAN_DEPTH = 0.004
#: Peak joint speed of a movement (deg/s) and the shortest movement (s).
PEAK_SPEED = 30.0
MIN_MOVE = 1.5
#: Touch hold (s): uniform in [HOLD - HOLD_JITTER, HOLD + HOLD_JITTER].
HOLD = 5.0
HOLD_JITTER = 0.5
#: Rest at home before each trajectory (s), uniform.
REST = (0.4, 1.2)
#: Longest trajectory (s).
MAX_TRAJECTORY = 19.8
#: Presentation + reach attempts of the oblique pass aimed at the target; in each of the first two
#: passes its neighbours share 3/4 as many, and the last pass (a touch anywhere) takes 1/4 as many.
ATTEMPTS = 20
#: Attempts of the first pass, which aims at the target and must touch it.
TARGET_ATTEMPTS = 40
#: Step (s) of the planning checks along the paths, taken on a move of nominal length CHECK_MOVE (s).
CHECK_DT = 0.02
CHECK_MOVE = 3.0
#: Margin (m) of the moving arm's geoms while a path is scanned for contact (:func:`_path_free`): the
#: nearest clearance that a check measures.
CLEARANCE = 0.02
#: What the planning scans' bounds leave for MuJoCo's contact depths, which do not follow the motion
#: exactly (m), per hand geometry: between neighbouring points of real approach scans, a depth grew by
#: up to 0.08 mm more than the pair moved with iCub_SIM's cylinder fingers on its palm box (the general
#: convex solver's contact points), and by 4e-10 m with the URDF hands' capsules and boxes; the
#: clearances never did (12 trajectories each).
SCAN_SLACK = {"urdf": 5e-5, "icub_sim": 5e-4}
#: Largest angle (deg) between the finger and the inward normal of a reach (and of its via posture).
ALIGN_ANGLE = 45.0
#: Largest distance (m) of the reached fingertip from its goal, and of the via posture's.
REACH_POS_TOL = 0.003
VIA_POS_TOL = 0.005
#: Steps of the touching arm's approach scan (per unit fraction of the move) and of its release scan.
APPROACH_STEPS = 400
RELEASE_STEPS = 50
#: Minimum-jerk peak speed = MIN_JERK_PEAK x |q1 - q0| / T: the profile's slope at s = 1/2, 30/16.
MIN_JERK_PEAK = 1.875

#: A nominal reaching posture (deg), always among the reach IK's starting candidates.
_Q_REACH = np.array([-50.0, 30.0, 30.0, 70.0, 0.0, -20.0, 0.0])


def palm_forearm_regions() -> tuple[int, ...]:
    """The 32 target regions (palm and forearm of both arms), in thesis order."""
    return tuple(r.number for r in body.REGIONS if r.kind in ("palm", "forearm"))


def schedule(n: int, seed: int) -> list[int]:
    """Target regions of ``n`` trajectories: consecutive shuffled cycles through the 32 targets."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5C4ED]))
    targets = np.array(palm_forearm_regions())
    out: list[int] = []
    while len(out) < n:
        out += rng.permutation(targets).tolist()
    return out[:n]


def min_jerk(q0: np.ndarray, q1: np.ndarray, duration: float, t: np.ndarray) -> np.ndarray:
    """Minimum-jerk interpolation (deg) at times ``t`` (s) in [0, duration], shape (len(t), 7)."""
    s = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)[:, None]
    return q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def move_duration(q0: np.ndarray, q1: np.ndarray, rng: np.random.Generator) -> float:
    """Duration (s) of a minimum-jerk move: peak speed <= PEAK_SPEED, at least MIN_MOVE, jittered +0-10%."""
    base = max(MIN_MOVE, MIN_JERK_PEAK * float(np.max(np.abs(q1 - q0))) / PEAK_SPEED)
    return base * rng.uniform(1.0, 1.1)


@dataclass
class Segment:
    """Arm ``arm`` moves from ``q0`` to ``q1`` (deg) by minimum jerk over [t0, t0 + duration] (s)."""

    arm: str
    q0: np.ndarray
    q1: np.ndarray
    t0: float
    duration: float
    cut: float | None = None  # the move stops (holds) from this fraction of its duration on


@dataclass
class Plan:
    """One planned trajectory; times relative to its start (s)."""

    touching_arm: str
    target_region: int
    q_present: np.ndarray
    q_touch: np.ndarray
    segments: list[Segment]
    duration: float
    touch_start: float
    touch_end: float
    attempts: int
    mode: str = "target"  # how it was planned: "target", "oblique", "any" or "none" (plan_trajectory)
    hand_deg: dict[str, np.ndarray] = field(default_factory=dict)  # arm -> its 9 hand joints (deg)

    def joints(self, arm: str, t: np.ndarray) -> np.ndarray:
        """Joint angles (deg) of ``arm`` at times ``t`` (s), shape (len(t), 7)."""
        t = np.asarray(t, float)
        q = np.tile(body.HOME_DEG[:7], (len(t), 1))
        for seg in self.segments:
            if seg.arm != arm:
                continue
            local = t - seg.t0
            after = local >= 0
            if not after.any():
                continue
            lim = seg.duration if seg.cut is None else seg.cut * seg.duration
            q[after] = min_jerk(seg.q0, seg.q1, seg.duration, np.minimum(local[after], lim))
        return q


def hand_postures(toucher: str, hands: str = hand.DEFAULT_HANDS) -> dict[str, np.ndarray]:
    """The 9 hand joints (deg) of each arm during a trajectory whose touching arm is ``toucher``:
    the touching hand takes :func:`.hand.touching_hand_deg` (it points, with the URDF hands; open, as
    in the iCub_SIM recording, with iCub_SIM's hands), the target hand is open
    (:data:`.hand.DEFAULT_HAND_DEG`, the iCub_SIM recording's posture)."""
    if toucher not in ("left", "right"):
        raise SimError(f"touching arm must be 'left' or 'right', got {toucher!r}")
    return {toucher: hand.touching_hand_deg(hands), other_arm(toucher): hand.DEFAULT_HAND_DEG.copy()}


def set_hands(sm: SimModel, toucher: str) -> dict[str, np.ndarray]:
    """Pose both hands of ``sm`` as :func:`hand_postures` says; returns those postures (deg)."""
    hands = hand_postures(toucher, sm.hands)
    sm.set_hands(toucher)
    return hands


def _pair(arm: str, q: np.ndarray, other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (q, other) if arm == "left" else (other, q)


def _final_ok(sm: SimModel, toucher: str, target: int, strict: bool = True, exact: bool = False) -> bool:
    """The touch posture's contacts are fingertips of ``toucher`` on the other arm's skin only, and they
    touch ``target`` (``exact``), ``target`` or a neighbour (``strict``) or any region (neither)."""
    d = sm.data
    sm.collide()
    tips = {g for g in sm.finger_geoms[toucher] if sm.geom_region[g] > 0}
    other = ARMS.index(other_arm(toucher))  # SimModel.geom_arm of the target arm
    for i in range(d.ncon):
        c = d.contact[i]
        if c.dist >= 0:
            continue
        g1, g2 = int(c.geom1), int(c.geom2)
        if g2 in tips:
            g1, g2 = g2, g1
        if g1 not in tips or sm.geom_arm[g2] != other or sm.geom_part[g2] == 0 or -c.dist > MAX_PLAN_DEPTH:
            return False
    touched = skin.touched(skin.skin_contacts(sm))
    if exact:
        return target in touched
    if not strict:
        return bool(touched)
    return bool(touched & ({target} | skin.neighbours(target, model=sm.name, hands=sm.hands)))


def _path_free(
    sm: SimModel, arm: str, q0: np.ndarray, q1: np.ndarray, other: np.ndarray, upto: float
) -> bool:
    """No contact at all at the points ``s_k`` of the min-jerk path from q0 to q1 before fraction
    ``upto`` of it (``CHECK_MOVE / CHECK_DT`` points per unit fraction).

    The result is that of checking every point; most are skipped, where the clearance measured at a
    checked point leaves no contact possible. The moving arm's geoms carry the margin ``CLEARANCE``
    while the path is scanned, so that a check reports the distance ``c_i`` between the nearest
    surfaces within it (``CLEARANCE`` when none are so near; parts that stand still keep the margin 0,
    and they are clear or touch at every point alike). A distance shrinks no faster than the points
    move: ``c(s_k) >= c_i - |L_i - L_k|`` (m; :meth:`.SimModel.sweep`), so the points within ``|L_i -
    L_k| < c_i - SCAN_SLACK`` of a checked one are free (the slack of the hands, ``sm.hands``). A point
    nearer than the slack is checked again without the margin, which decides: the distance that a
    margin gives a pair can differ in sign from the depth that the plain check finds (by 0.1 mm, seen
    with iCub_SIM's cylinder fingers). The points are checked from the last back: a blocked path is
    mostly blocked near its end, where the finger nears the other arm, and the answer does not depend
    on the order."""
    n = max(2, int(np.ceil(upto * CHECK_MOVE / CHECK_DT)))
    qs = min_jerk(q0, q1, 1.0, np.linspace(0.0, upto, n))
    travel = sm.sweep(arm, qs)
    d = sm.data
    slack = SCAN_SLACK[sm.hands]
    with sm.margin(arm, CLEARANCE):
        k = n - 1
        while k >= 0:
            sm.set_arms(*_pair(arm, qs[k], other))
            sm.collide()
            clear = float(np.min(d.contact.dist[: d.ncon])) if d.ncon else CLEARANCE
            if clear < slack:  # too near to tell by the margin's distance: the plain check decides
                with sm.margin(arm, 0.0):
                    sm.collide()
                if d.ncon:
                    return False
            k = min(k - 1, int(np.searchsorted(travel, travel[k] - clear + slack, side="right")) - 1)
    return True


def _approach_cut(
    sm: SimModel, toucher: str, q0: np.ndarray, q1: np.ndarray, other: np.ndarray, start: float
) -> float:
    """Fraction of the move q0 -> q1 at which a contact first penetrates TOUCH_DEPTH (1.0 if never),
    among the points ``s_k`` from fraction ``start`` in steps of 1/``APPROACH_STEPS``.

    The result is that of checking every point in order; most are skipped, where no point after a
    checked one can yet penetrate so deep. A penetration depth grows no faster than the points that
    make it move (a contact between parts that stand still keeps its depth): ``p(s_k) <= p(s_i) + L_k -
    L_i`` (m), where ``L`` bounds the motion of every point of the arm along the move
    (:meth:`.SimModel.sweep`) and ``p`` is 0 without contact. After a point ``s_i`` checked with depth
    ``p_i``, the next checked is the first with ``L_k - L_i >= TOUCH_DEPTH - SCAN_SLACK - p_i`` (the
    slack of the hands, ``sm.hands``)."""
    s = np.linspace(start, 1.0, round((1.0 - start) * APPROACH_STEPS) + 1)
    qs = min_jerk(q0, q1, 1.0, s)
    travel = sm.sweep(toucher, qs)
    reach = TOUCH_DEPTH - SCAN_SLACK[sm.hands]  # how much deeper a contact can go unchecked
    d = sm.data
    k = 0
    while k < len(s):
        sm.set_arms(*_pair(toucher, qs[k], other))
        sm.collide()
        depth = -float(np.min(d.contact.dist[: d.ncon])) if d.ncon else 0.0
        if depth >= TOUCH_DEPTH:
            return float(s[k])
        k = max(k + 1, int(np.searchsorted(travel, travel[k] + reach - max(depth, 0.0))))
    return 1.0


#: Presentation postures are sampled uniformly in this box (deg) of the target arm's joints.
PRESENT_LO = np.array([-90.0, 10.0, -20.0, 30.0, -90.0, -60.0, -20.0])
PRESENT_HI = np.array([-10.0, 80.0, 80.0, 100.0, 90.0, 0.0, 25.0])
#: Candidates per presentation; the best facing one that is collision-free is kept.
PRESENT_SAMPLES = 150
#: Distance (m) from the index fingertip back to the wrist joint.
HAND_REACH = 0.14
#: A presentation qualifies when the cosine between the region normal and the direction to the
#: touching shoulder exceeds FACING_COS and the touching wrist would be WRIST_RANGE (m) from that
#: shoulder; the relaxed values for oblique touches.
FACING_COS = 0.3
FACING_COS_RELAXED = -0.2
WRIST_RANGE = (0.17, 0.28)
WRIST_RANGE_RELAXED = (0.12, 0.33)
#: The region must lie this far in front of the chest (world x, m; the robot faces -x).
FRONT_X = -0.10
#: Best-facing qualifying candidates checked for collision, in order, before giving up.
PRESENT_CHECKS = 4


def _present(
    sm: SimModel, tarm: str, toucher: str, site: skin.RegionSite, home: np.ndarray, rng: np.random.Generator,
    relaxed: bool = False,
) -> np.ndarray | None:  # fmt: skip
    """A target-arm posture (deg) presenting ``site`` to the touching arm, or None.

    Candidates are sampled in the presentation box within ``MAX_EXCURSION`` of home; one qualifies
    when the region lies in front of the chest (world x < ``FRONT_X``), its normal points back toward
    the touching shoulder (cosine > ``FACING_COS`` = 0.3, so the finger can come along ``-normal``),
    and the touching wrist, a hand length (``HAND_REACH``) out along the normal, would be 17-28 cm
    (``WRIST_RANGE``) from that shoulder (the arm's reach with the elbow between about 30 and 100 deg).
    Of the ``PRESENT_CHECKS`` most squarely facing qualifying candidates the first collision-free one
    is kept, if its path from home is free too. ``relaxed`` (for oblique touches): cosine > -0.2 and a
    wrist 12-33 cm from the shoulder.
    """
    lo, hi = ik.arm_limits(tarm)
    lo = np.maximum(np.maximum(PRESENT_LO, lo), home - MAX_EXCURSION)
    hi = np.minimum(np.minimum(PRESENT_HI, hi), home + MAX_EXCURSION)
    qs = rng.uniform(lo, hi, size=(PRESENT_SAMPLES, 7))
    shoulder = sm.body_id[f"{ARM_PREFIX[toucher]}_shoulder_3"]
    d = sm.data
    sm.set_arms(*_pair(tarm, qs[-1], home))  # the touching arm home (its shoulder below), as a scan leaves it
    pos, rot = sm.link_poses(tarm, qs, site.link)  # every candidate at once
    s = d.xpos[shoulder].copy()  # the touching arm stays home: its shoulder does not move
    p = pos + rot @ site.centre
    n = rot @ site.normal
    v = s - p
    score = np.einsum("ij,ij->i", n, v) / np.linalg.norm(v, axis=1)
    wrist = np.linalg.norm(p + HAND_REACH * n - s, axis=1)
    wmin, wmax = WRIST_RANGE_RELAXED if relaxed else WRIST_RANGE
    cos_min = FACING_COS_RELAXED if relaxed else FACING_COS
    ok = (score > cos_min) & (wrist >= wmin) & (wrist <= wmax) & (p[:, 0] < FRONT_X)
    best = None
    for k in np.flatnonzero(ok)[np.argsort(-score[ok], kind="stable")][:PRESENT_CHECKS]:
        sm.set_arms(*_pair(tarm, qs[k], home))
        sm.collide()
        if d.ncon == 0:
            best = qs[k]
            break
    if best is not None and not _path_free(sm, tarm, home, best, home, 1.0):
        return None
    return best


#: Largest change of a joint from home (deg) in a presentation or a reach seed: a move of 65 deg
#: takes 4.1-4.5 s at the peak speed, so that the moves and the hold fit in ``MAX_TRAJECTORY``.
MAX_EXCURSION = 65.0
#: Largest change of a joint from home (deg) in a reach solution (reaching across the body takes up
#: to ~80 deg of shoulder yaw).
MAX_REACH_EXCURSION = 80.0
#: Random starting postures tried for the reach IK; the one whose fingertip lies nearest is used.
REACH_SEEDS = 40
#: Weight (m) of the direction term ``1 - cos`` in the reach seeds' cost.
SEED_ANGLE_WEIGHT = 0.05
#: Iterations of the reach IK and of the via posture's IK.
REACH_ITERATIONS = 150
VIA_ITERATIONS = 60


def _reach_seed(
    sm: SimModel, arm: str, other: np.ndarray, link: str, tip_p: np.ndarray, tip_u: np.ndarray,
    goal: np.ndarray, goal_dir: np.ndarray, rng: np.random.Generator,
) -> np.ndarray:  # fmt: skip
    """Start of the reach IK: of ``REACH_SEEDS`` postures sampled within the joint limits and
    ``MAX_EXCURSION`` of home, the one minimising ``|tip - goal| + SEED_ANGLE_WEIGHT (1 - cos
    angle(finger, goal_dir))`` (m); the first candidate is the nominal reach posture ``_Q_REACH``."""
    lo, hi = ik.arm_limits(arm)
    home = body.HOME_DEG[:7]
    qs = rng.uniform(
        np.maximum(lo, home - MAX_EXCURSION), np.minimum(hi, home + MAX_EXCURSION), (REACH_SEEDS, 7)
    )
    qs[0] = _Q_REACH
    pos, rot = sm.link_poses(arm, qs, link)  # every candidate at once (the IK then sets its own posture)
    tip = pos + rot @ tip_p
    cost = np.linalg.norm(tip - goal, axis=1) + SEED_ANGLE_WEIGHT * (1.0 - (rot @ tip_u) @ goal_dir)
    return qs[int(np.argmin(cost))]  # the first of the least


def plan_trajectory(sm: SimModel, target: int, rng: np.random.Generator) -> Plan:
    """Plan one double touch of region ``target`` (a palm or forearm region) with the other arm's index.

    Both hands are posed first (:func:`set_hands`: the touching hand points) and stay so; the plan
    records them in ``Plan.hand_deg``. Passes, each a number of presentation + reach attempts, until
    one yields a plan (``Plan.mode``): aim at the region and touch it (``TARGET_ATTEMPTS``), then aim
    at each of its neighbours and touch the region or a neighbour ("target"); the same with the relaxed
    presentation of :func:`_present`, the region facing the shoulder less squarely ("oblique"); aim at
    the region, relaxed, accepting a touch anywhere on the target arm's skin ("any"). Every reach keeps
    the finger within ``ALIGN_ANGLE`` of the normal. Failing all, the target arm presents the region
    and the touching arm stays home ("none": no touch, as the manifest shows).
    """
    reg = body.region(target)
    if reg.kind not in ("palm", "forearm"):
        raise SimError(f"target region {target} ({reg.name}) is not a palm or forearm region")
    toucher = other_arm(reg.arm)
    hands = set_hands(sm, toucher)
    near = sorted(skin.neighbours(target, model=sm.name, hands=sm.hands))
    passes = [("target", r) for r in [target, *near]] + [("oblique", r) for r in [target, *near]]
    passes.append(("any", target))
    for mode, aim in passes:
        relaxed, strict = mode != "target", mode != "any"
        if aim != target:  # the neighbours share 3/4 of the pass's budget
            n_try = max(1, 3 * _PASS_ATTEMPTS[mode] // 4 // len(near))
        else:
            n_try = TARGET_ATTEMPTS if mode == "target" else _PASS_ATTEMPTS[mode]
        plan = _search(sm, target, aim, rng, n_try, relaxed, strict, exact=strict and aim == target)
        if plan is not None:
            plan.mode = mode
            plan.hand_deg = hands
            return plan
    site = skin.region_sites(sm.name, sm.hands)[target]
    home = body.HOME_DEG[:7].copy()
    q = _present(sm, reg.arm, toucher, site, home, rng)
    if q is None:
        q = home
    plan = _timeline(toucher, target, q, [(home, home)], 1.0, rng, 2 * ATTEMPTS)
    plan.mode = "none"
    plan.hand_deg = hands
    return plan


#: The fingers that aim at the target with iCub_SIM's open hand, one drawn per pass (the iCub_SIM
#: recording's touches are made with the index, middle, ring and little fingertips).
ICUB_SIM_AIMING_FINGERS = ("index", "middle", "ring", "little")


def _aiming_finger(sm: SimModel, rng: np.random.Generator) -> str:
    """The fingertip that a pass aims with: the pointing index with the URDF hands (no draw); with
    iCub_SIM's open hand one of :data:`ICUB_SIM_AIMING_FINGERS`, uniformly."""
    if sm.hands != "icub_sim":
        return "index"
    return ICUB_SIM_AIMING_FINGERS[int(rng.integers(len(ICUB_SIM_AIMING_FINGERS)))]


#: Attempts of a pass aimed at the target (the first pass takes ``TARGET_ATTEMPTS``).
_PASS_ATTEMPTS = {"target": ATTEMPTS, "oblique": ATTEMPTS, "any": ATTEMPTS // 4}


def _search(
    sm: SimModel, target: int, aim: int, rng: np.random.Generator, attempts: int, relaxed: bool,
    strict: bool, exact: bool = False,
) -> Plan | None:  # fmt: skip
    """Up to ``attempts`` tries at touching ``target`` (a palm or forearm region) by aiming the fingertip
    at region ``aim`` (the target or a neighbour; ``relaxed``: the presentation of :func:`_present`);
    accepted when the touch posture touches the target itself (``exact``), the target or a neighbour
    (``strict``) or any region of the target arm (neither; see :func:`_final_ok`)."""
    tarm = body.region(target).arm
    toucher = other_arm(tarm)
    site = skin.region_sites(sm.name, sm.hands)[aim]
    home = body.HOME_DEG[:7].copy()
    tip_p, tip_u = ik.fingertip_local(sm, toucher, _aiming_finger(sm, rng))
    hand_link = sm.hand_body(toucher)
    for attempt in range(1, attempts + 1):
        q_pres = _present(sm, tarm, toucher, site, home, rng, relaxed)
        if q_pres is None:
            continue
        sm.set_arms(*_pair(tarm, q_pres, home))
        p = sm.to_world(site.link, site.centre)
        n = sm.rot(site.link) @ site.normal
        goal = p - TOUCH_DEPTH * n
        q0 = _reach_seed(sm, toucher, q_pres, hand_link, tip_p, tip_u, goal, -n, rng)
        reach = ik.solve(
            sm, toucher, q_pres, hand_link, tip_p, tip_u, goal, -n, q0, iterations=REACH_ITERATIONS, rest=home
        )
        if not reach.ok(REACH_POS_TOL, ALIGN_ANGLE) or np.max(np.abs(reach.q - home)) > MAX_REACH_EXCURSION:
            continue

        def touches(q_end: np.ndarray, q_pres: np.ndarray = q_pres) -> bool:
            sm.set_arms(*_pair(toucher, q_end, q_pres))
            return _final_ok(sm, toucher, target, strict, exact)

        legs = _approach(sm, toucher, q_pres, reach.q, hand_link, tip_p, tip_u, goal, n, touches)
        if legs is None:
            continue
        qa, qb, cut = legs[-1]
        q_end = min_jerk(qa, qb, 1.0, np.array([cut]))[0]
        release = _release_fraction(sm, toucher, q_end, q_pres)
        plan = _timeline(toucher, target, q_pres, [(x, y) for x, y, _ in legs], cut, rng, attempt, release)
        if plan.duration <= MAX_TRAJECTORY:
            return plan
    return None


#: Stand-off (m) of the via posture in front of the target, along its normal.
STANDOFF = 0.04
#: Fraction of the direct approach from which its touch is searched for (contact earlier is a collision).
DIRECT_SCAN_START = 0.6
#: Share of a move, before its touch, that is not checked for contact (the fingertip nears the skin):
#: on the direct approach and on the via posture's last leg.
DIRECT_MARGIN = 0.05
VIA_MARGIN = 0.1
#: Pause (s) between the presentation and the approach, uniform; delay (s) of the target arm's
#: return after the fingertip has left the skin, uniform.
PAUSE = (0.1, 0.4)
FOLLOW_LAG = (0.1, 0.3)


def _approach(
    sm: SimModel, toucher: str, other: np.ndarray, q_reach: np.ndarray, link: str, tip_p: np.ndarray,
    tip_u: np.ndarray, goal: np.ndarray, n: np.ndarray, touches: Callable[[np.ndarray], bool],
) -> list[tuple[np.ndarray, np.ndarray, float]] | None:  # fmt: skip
    """Legs (q0, q1, cut) of the touching arm's approach: home -> reach directly when that path is free of
    contact until the touch, else home -> a via posture ``STANDOFF`` in front of the target -> reach;
    None when neither is free, or when ``touches(q)`` rejects the posture ``q`` (deg) where it ends.

    The tests that decide are the same whatever their order, none draws a random number, and each is
    made only when the ones before it pass: on the via route the touch posture (one collision check) is
    tested before the paths' scans, and the last leg's scan, which rejects most via routes (its
    fingertip meets the skin before the leg's last tenth), before the first leg's."""
    home = body.HOME_DEG[:7]
    cut = _approach_cut(sm, toucher, home, q_reach, other, DIRECT_SCAN_START)
    if _path_free(sm, toucher, home, q_reach, other, max(0.0, cut - DIRECT_MARGIN)):
        legs = [(home.copy(), q_reach, cut)]
        return legs if touches(min_jerk(home, q_reach, 1.0, np.array([cut]))[0]) else None
    via_goal = goal + STANDOFF * n
    via = ik.solve(
        sm, toucher, other, link, tip_p, tip_u, via_goal, -n, q_reach, iterations=VIA_ITERATIONS, rest=home
    )
    if not via.ok(VIA_POS_TOL, ALIGN_ANGLE):
        return None
    cut = _approach_cut(sm, toucher, via.q, q_reach, other, 0.0)
    if not touches(min_jerk(via.q, q_reach, 1.0, np.array([cut]))[0]):
        return None
    if not _path_free(sm, toucher, via.q, q_reach, other, max(0.0, cut - VIA_MARGIN)):
        return None
    if not _path_free(sm, toucher, home, via.q, other, 1.0):
        return None
    return [(home.copy(), via.q, 1.0), (via.q, q_reach, cut)]


def _release_fraction(sm: SimModel, toucher: str, q_touch: np.ndarray, other: np.ndarray) -> float:
    """Fraction of the touching arm's move home after which it no longer touches anything (steps of
    1/``RELEASE_STEPS``)."""
    home = body.HOME_DEG[:7]
    s = np.linspace(0.0, 1.0, RELEASE_STEPS + 1)
    for si, q in zip(s, min_jerk(q_touch, home, 1.0, s), strict=True):
        sm.set_arms(*_pair(toucher, q, other))
        sm.collide()
        if sm.data.ncon == 0:
            return float(si)
    return 1.0


def _timeline(
    toucher: str, target: int, q_present: np.ndarray, legs: list[tuple[np.ndarray, np.ndarray]], cut: float,
    rng: np.random.Generator, attempts: int, release: float = 0.0,
) -> Plan:  # fmt: skip
    """Times the moves (s): rest (``REST``), present, pause (``PAUSE``), approach legs (the last one cut
    at ``cut``), hold (``HOLD`` +- ``HOLD_JITTER``), return; the target arm starts home ``FOLLOW_LAG``
    after the fingertip has left the skin (``release``: fraction of the touching arm's return at which
    it does)."""
    tarm = other_arm(toucher)
    home = body.HOME_DEG[:7].copy()
    t = rng.uniform(*REST)
    segs = []
    d1 = move_duration(home, q_present, rng)
    segs.append(Segment(tarm, home, q_present, t, d1))
    t += d1 + rng.uniform(*PAUSE)
    for k, (qa, qb) in enumerate(legs):
        last = k == len(legs) - 1
        dk = move_duration(qa, qb, rng)
        segs.append(Segment(toucher, qa, qb, t, dk, cut=cut if last and cut < 1.0 else None))
        t += dk * (cut if last else 1.0)
    touch_start = t
    hold = rng.uniform(HOLD - HOLD_JITTER, HOLD + HOLD_JITTER)
    t += hold
    touch_end = t
    qa, qb = legs[-1]
    reached = min_jerk(qa, qb, 1.0, np.array([cut]))[0]
    d3 = move_duration(reached, home, rng)
    segs.append(Segment(toucher, reached, home, t, d3))
    lag = release * d3 + rng.uniform(*FOLLOW_LAG)  # the target arm follows once the finger is off
    d4 = move_duration(q_present, home, rng)
    segs.append(Segment(tarm, q_present, home, t + lag, d4))
    t += max(d3, lag + d4)
    return Plan(toucher, target, q_present, legs[-1][1], segs, t, touch_start, touch_end, attempts)
