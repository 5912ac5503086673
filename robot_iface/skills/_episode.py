"""Whole skill sequences on one object: explore (grasp, open while learning, close, re-open
in joint space, close), and re-open / close a known object from its model.

These functions know nothing of the map: ``robot_iface.tasks`` reads the map, calls them and
writes what they return. Every failure ends in the safe state (gripper open, hand backed off,
arm retracted to where it started, base still).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import (
    ArticulationModel,
    FloatArray,
    ModelSelection,
    NoiseModel,
    OnlineEstimator,
    Pose,
    select_model,
)
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._drive import _drive
from robot_iface.skills._failure import FailureMode, SkillOutcome
from robot_iface.skills._geometry import CollisionWorld
from robot_iface.skills._grasp import (
    _R_HANDLE_GRIPPER,
    GraspConfig,
    GraspResult,
    grasp_handle,
    gripper_pose_for_handle,
)
from robot_iface.skills._learn import (
    CloseConfig,
    OpenConfig,
    OpenResult,
    close_along_model,
    open_while_learning,
)
from robot_iface.skills._motion import Motion, MotionConfig
from robot_iface.skills._reachability import (
    BasePlacementConfig,
    CoverageCandidate,
    PathHypothesis,
    ReachabilityMap,
    place_base_covering,
)
from robot_iface.skills._replay import ObservationHook, ReplayConfig, follow_model

_log = logging.getLogger(__name__)

__all__ = [
    "EpisodeConfig",
    "ExploreOutcome",
    "ObjectPrior",
    "PhaseResult",
    "ReplayOutcome",
    "explore_object",
    "handle_pose_from_gripper",
    "opening_hypotheses",
    "operate_known_object",
]


@dataclass(frozen=True, slots=True, eq=False)
class ObjectPrior:
    """What the robot knows of an object before touching it (from the map).

    Attributes
    ----------
    object_id : the object's identifier (map IRI).
    kind : object kind (drawer, cabinet_door, ...), a hint only.
    X_world_front : front frame (x out of the front, z up), world frame.
    size : (width, height, depth) of the front and body, metres.
    X_world_handle : handle frame (x out of the front, y along the bar), world frame.
    """

    object_id: str
    kind: str
    X_world_front: Pose
    size: tuple[float, float, float]
    X_world_handle: Pose


@dataclass(frozen=True, slots=True)
class EpisodeConfig:
    """Parameters of the skill sequences (each part documented in its own config).

    Attributes
    ----------
    pull_out_m : length of the straight pull of the drawer hypothesis when placing the base
        for exploring an object.
    door_prior_angle_rad : opening angle of the door hypotheses (a hinge at either vertical
        edge of the front, or at its bottom edge) when placing the base.
    hypothesis_step_m, hypothesis_step_rad : spacing of the target poses along each path
        hypothesis (and along a learned path when re-placing the base).
    hand_turn_ratio : the hand turns by this share of a door's rotation along the door
        hypotheses and a learned revolute path when placing the base for opening (the wrist
        is compliant while opening, so the handle turns the hand less than the door).
    replace_goal_rad, replace_goal_m : when the base is re-placed during an opening, the
        rest of the learned path up to this opening is to be covered.
    min_progress_rad, min_progress_m : a re-placement is only worth it if the new base
        reaches at least this much further along the learned path.
    door_done_rad, drawer_done_m : reaching the workspace limit (or slipping off the handle)
        beyond this opening ends the exploration as a success (the seed's success bar),
        without re-placing the base.
    falling_done_rad : a door about a horizontal axis (a dishwasher's: it falls open when
        let go, its handle then out of reach) that reaches the workspace limit beyond this
        is held there and the exploration ends as a success, without letting go to
        re-place the base.
    max_base_replacements : how often the base may be re-placed when the arm reaches its
        workspace limit during an opening.
    operate_max_segments : operating along a model, at most this many pieces of the path,
        each from its own base pose (grasp, follow, release, re-place the base).
    regrasp_join_max_m : after a re-grasp during the exploration, the new piece of a door's
        trajectory is moved along the approach axis to where the first grasp held the
        handle (``_joined_pieces``), by at most this much (metres).
    front_clearance_m : the base keeps out of this depth in front of the object's front.
    base_detour_m : when the straight drive is blocked, the base goes round through a point
        this much further out from the handle than its target.
    range_end_margin_m : replays stop this far (at the handle) short of the end of the
        observed range.
    regrasp_steps_rad, regrasp_steps_m : after a base re-placement the handle is grasped
        where the camera sees the part, else where it was released, then this much further
        closed along the learned path (and, for the first step, this much further open: a
        released door may fall open).
    regrasp_attempts : at most this many grasps after a base re-placement (the camera
        looks again before each) ...
    regrasp_same_rad, regrasp_same_m : ... never twice within this of a configuration
        tried before.
    regrasp_depth_m, regrasp_backoffs_m : a re-grasp approaches up to this far beyond the
        expected grasp (a released door yields to the fingertips instead of stopping them)
        and closes there, then this much further out in turn.
    locate_range_rad, locate_range_m : the camera looks for a released part from closed up
        to this far open along the learned model.
    base_block_rad : a door's end of range short of ``door_done_rad`` is the robot's own
        base if the leaf turned this much further reaches into the footprint (then the base
        is re-placed).
    first_grasp_flip : the first grasp turns the hand half a turn about its approach axis
        where IK reaches that (``_first_grasp``).
    release_wait_s, release_backoff_m : letting go of a part during an opening, the arm
        holds still this long with the gripper open, then moves the open hand this far
        along the part's opening direction, before it retracts (``_let_go``).
    operate_clear_rad, operate_clear_m : operating along a model, when no base pose clear
        of the part swept along all of the rest of the trajectory reaches it, the base keeps
        clear of the part swept along only this much of it (each in turn), and follows it
        no further than that from there.
    base_backoff_m : before driving to a new base pose the base first backs away this far
        from the handle (clear of open doors and drawers).
    replay_step_m : sampling step of the learned trajectory for joint-space replay.
    torso_heights_m : torso heights considered besides the current one when placing the
        base (the torso returns to its height when the sequence ends).
    learn_only : end an exploration after opening and learning (no close and re-open).
    final_settle_s : after the safe stop, hold up to this long until the arm is still.
    noise : the tracking noise assumed by the articulation estimator. Its orientation part
        is off by default: the grasp can turn on the handle while pulling, so the gripper's
        orientation is weak evidence of the part's; positions decide the model.
    """

    grasp: GraspConfig = field(default_factory=GraspConfig)
    open: OpenConfig = field(default_factory=OpenConfig)
    close: CloseConfig = field(default_factory=CloseConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    placement: BasePlacementConfig = field(default_factory=BasePlacementConfig)
    pull_out_m: float = 0.45
    door_prior_angle_rad: float = 1.3
    hypothesis_step_m: float = 0.08
    hypothesis_step_rad: float = 0.2
    hand_turn_ratio: float = 0.8
    replace_goal_rad: float = 1.45
    replace_goal_m: float = 0.5
    min_progress_rad: float = 0.15
    min_progress_m: float = 0.06
    door_done_rad: float = 1.1
    falling_done_rad: float = 1.06
    drawer_done_m: float = 0.42
    max_base_replacements: int = 2
    operate_max_segments: int = 5
    regrasp_join_max_m: float = 0.05
    front_clearance_m: float = 0.3
    base_backoff_m: float = 0.25
    base_detour_m: float = 0.5
    range_end_margin_m: float = 0.015
    regrasp_steps_rad: tuple[float, ...] = (0.15, 0.3, 0.5)
    regrasp_steps_m: tuple[float, ...] = (0.04, 0.08, 0.15, 0.25)
    regrasp_attempts: int = 4
    regrasp_depth_m: float = 0.01
    regrasp_backoffs_m: tuple[float, ...] = (0.0, 0.012, 0.025)
    regrasp_same_rad: float = 0.04
    regrasp_same_m: float = 0.02
    locate_range_rad: float = 1.8
    operate_clear_rad: tuple[float, ...] = (1.2, 0.45)
    release_wait_s: float = 0.0
    release_backoff_m: float = 0.08
    first_grasp_flip: bool = True
    base_block_rad: float = 0.15
    operate_clear_m: tuple[float, ...] = (0.3, 0.15)
    locate_range_m: float = 0.7
    torso_heights_m: tuple[float, ...] = (0.0, 0.2, 0.45)
    learn_only: bool = False
    final_settle_s: float = 4.0
    noise: NoiseModel = field(default_factory=lambda: NoiseModel(0.005, 0.035, orientation=False))


@dataclass(frozen=True, slots=True, eq=False)
class PhaseResult:
    """One phase of an episode: outcome, failure mode, configuration reached, times."""

    name: str
    outcome: SkillOutcome
    failure: FailureMode | None
    q_reached: float | None
    start_s: float
    end_s: float
    detail: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class ExploreOutcome:
    """Everything an exploration produced.

    Attributes
    ----------
    phases : explore (grasp + open while learning), close, reopen, close_again; in order.
    failure : the first failure mode, or None.
    selection : the model selection over the observed trajectory (None if it failed early).
    trajectory : (N, 7) the observed gripper trajectory while opening, world frame.
    X_world_grasp : the gripper pose at the grasp (the handle as grasped).
    q_closed, q_open : configurations of the closed and the most open observed pose.
    reachable : False if no base pose reaches the handle.
    base : the base pose(s) used.
    """

    phases: list[PhaseResult]
    failure: FailureMode | None
    selection: ModelSelection | None
    trajectory: FloatArray
    X_world_grasp: Pose | None
    q_closed: float | None
    q_open: float | None
    reachable: bool
    bases: list[BasePose]

    @property
    def succeeded(self) -> bool:
        """True if the exploration learned a model (later phases may still have failed)."""
        return bool(self.phases) and self.phases[0].outcome is SkillOutcome.SUCCEEDED


@dataclass(frozen=True, slots=True, eq=False)
class ReplayOutcome:
    """Outcome of operating a known object along its model."""

    phase: PhaseResult
    disagrees: bool
    base: BasePose | None
    reachable: bool


def handle_pose_from_gripper(X_world_gripper: Pose) -> Pose:
    """Inverse of the grasp convention: the handle frame of a grasping gripper pose."""
    R = Rotation.from_matrix(_R_HANDLE_GRIPPER)
    return X_world_gripper @ Pose(np.zeros(3), R.inv().as_quat())


def _front_swept_points(prior: ObjectPrior, depth_m: float) -> FloatArray:
    """Points of the region in front of the front the base must keep out of."""
    w = prior.size[0]
    ys = np.linspace(-w / 2, w / 2, max(2, int(w / 0.1) + 1))
    xs = np.linspace(0.0, depth_m, max(2, int(depth_m / 0.1) + 1))
    local = np.array([[x, y, 0.0] for x in xs for y in ys])
    pts = prior.X_world_front.transform_points(local)
    pts[:, 2] = 0.2
    return pts


#: Largest gap between the points standing for a door leaf the arm works beside (m): the
#: arm's clearance is measured to these points, and a finger passes between sparser ones.
_LEAF_STEP_M = 0.04


def _swept_by_model(
    model: ArticulationModel, q_a: float, q_b: float, prior: ObjectPrior
) -> FloatArray:
    """Points swept by the moving part: the front moved along the handle path (a drawer),
    or the door leaf from its axis to beyond the handle (a door: 8 points across, 5 along
    the axis per configuration). A single leaf (``q_a == q_b``: the arm works beside it) is
    sampled every ``_LEAF_STEP_M`` at most, else a finger passes between the points."""
    single = abs(q_b - q_a) < 1e-12
    qs = np.linspace(q_a, q_b, 12)
    path = np.asarray(model.forward_many(qs))[:, :3]
    if model.kind != "revolute":
        # the drawer's body from the closed front (the map's) out to the furthest point
        front = _front_swept_points(prior, 0.0)
        d = np.asarray(model.tangent(q_a))[:3]
        d = d / max(float(np.linalg.norm(d)), 1e-9)
        n_out = prior.X_world_handle.rotation_matrix()[:, 0]
        d = d if float(np.dot(d, n_out)) >= 0 else -d
        s = (path - prior.X_world_handle.position) @ d
        s_max = max(float(s.max()), 0.0)
        return np.concatenate(
            [front + t * d for t in np.linspace(0.0, s_max, max(2, int(s_max / 0.05) + 1))]
        )
    axis = np.asarray(model.parameters()["axis_point"])
    direction = np.asarray(model.parameters()["axis_direction"])
    direction = direction / max(float(np.linalg.norm(direction)), 1e-9)
    # the leaf spans the front's height along a vertical axis, its width along a horizontal one
    half = (prior.size[1] if abs(direction[2]) > 0.7 else prior.size[0]) / 2
    n_t, n_z = 8, 5
    if single:
        path = path[:1]
        radius = float(np.linalg.norm(np.cross(path[0] - axis, direction)))
        n_t = max(n_t, int(np.ceil(1.15 * radius / _LEAF_STEP_M)) + 1)
        n_z = max(n_z, int(np.ceil(2 * half / _LEAF_STEP_M)) + 1)
    ts = np.linspace(0.0, 1.15, n_t)
    dzs = np.linspace(-half, half, n_z)
    pts = []
    for p in path:
        foot = axis + direction * float(np.dot(p - axis, direction))
        radial = foot[None, :] + ts[:, None] * (p - foot)[None, :]
        pts.append((radial[:, None, :] + dzs[None, :, None] * direction).reshape(-1, 3))
    return np.concatenate(pts)


#: Kinds whose door is hinged at the bottom edge of the front.
_BOTTOM_HINGED = ("dishwasher", "dishwasher_door", "oven", "oven_door")


def _leaf_points(
    prior: ObjectPrior,
    hinge_local: FloatArray,
    axis_local: FloatArray,
    sign: float,
    angles: FloatArray,
) -> FloatArray:
    """Points of the front (and its handle, 5 cm out) turned about a hinge by each angle."""
    w, h, _ = prior.size
    ys = np.linspace(-w / 2, w / 2, max(2, int(w / 0.08) + 1))
    zs = np.linspace(-h / 2, h / 2, max(2, int(h / 0.08) + 1))
    local = np.array([[x, y, z] for x in (0.0, 0.05) for y in ys for z in zs])
    X_wf = prior.X_world_front
    pts = X_wf.transform_points(local)
    hinge = X_wf.transform_points([hinge_local])[0]
    axis = X_wf.rotation_matrix() @ axis_local
    out = [Rotation.from_rotvec(axis * sign * a).apply(pts - hinge) + hinge for a in angles]
    return np.concatenate(out)


def _door_hypothesis(
    prior: ObjectPrior,
    X_grasp: Pose,
    cfg: EpisodeConfig,
    hinge: str,
    weight: float,
    *,
    keep_clear: bool,
) -> PathHypothesis:
    """A door hinged at the front's ``"left"``, ``"right"`` or ``"bottom"`` edge (in the front
    frame: y to the right, z up), turning the way that pulls the handle out."""
    w, h, _ = prior.size
    if hinge == "bottom":
        hinge_local, axis_local = np.array([0.0, 0.0, -h / 2]), np.array([0.0, 1.0, 0.0])
    else:
        side = -1.0 if hinge == "left" else 1.0
        hinge_local, axis_local = np.array([0.0, side * w / 2, 0.0]), np.array([0.0, 0.0, 1.0])
    X_wf = prior.X_world_front
    p_hinge = X_wf.transform_points([hinge_local])[0]
    axis = X_wf.rotation_matrix() @ axis_local
    n_world = prior.X_world_handle.rotation_matrix()[:, 0]
    probe = Rotation.from_rotvec(axis * 0.1).apply(X_grasp.position - p_hinge) + p_hinge
    sign = 1.0 if float(np.dot(probe - X_grasp.position, n_world)) > 0 else -1.0
    angle = cfg.door_prior_angle_rad
    n = max(2, int(np.ceil(angle / cfg.hypothesis_step_rad)) + 1)
    targets = []
    for a in np.linspace(0.0, angle, n):
        rot = Rotation.from_rotvec(axis * sign * a)
        turn = Rotation.from_rotvec(axis * sign * a * cfg.hand_turn_ratio)
        position = rot.apply(X_grasp.position - p_hinge) + p_hinge
        targets.append(Pose(position, (turn * X_grasp.rotation).as_quat()))
    swept = _leaf_points(prior, hinge_local, axis_local, sign, np.linspace(0.0, angle, 8))
    return PathHypothesis(f"hinge_{hinge}", weight, tuple(targets), swept, keep_clear)


def _drawer_hypothesis(
    prior: ObjectPrior, X_grasp: Pose, cfg: EpisodeConfig, weight: float, *, keep_clear: bool
) -> PathHypothesis:
    """A drawer pulled ``pull_out_m`` straight out along the front normal."""
    n_world = prior.X_world_handle.rotation_matrix()[:, 0]
    length = cfg.pull_out_m
    n = max(2, int(np.ceil(length / cfg.hypothesis_step_m)) + 1)
    targets = tuple(
        Pose(X_grasp.position + s * n_world, X_grasp.quaternion) for s in np.linspace(0, length, n)
    )
    front = _front_swept_points(prior, 0.0)
    swept = np.concatenate([front + s * n_world for s in np.linspace(0.0, length, 8)])
    return PathHypothesis("drawer", weight, targets, swept, keep_clear)


def opening_hypotheses(
    prior: ObjectPrior, X_grasp: Pose, config: EpisodeConfig | None = None
) -> list[PathHypothesis]:
    """The plausible ways an unknown object opens, from the map's facts alone.

    A drawer pulled straight out along the front normal; a door hinged at either vertical
    edge of the front, or at its bottom edge (dishwashers, ovens), turned by
    ``door_prior_angle_rad``. The kind hint and the handle's place on the front weigh them:
    a door's hinge is most likely at the edge away from the handle. The base keeps clear of
    the parts swept by the likely hypotheses and is scored on all of them.
    Only the base placement uses these guesses; the learned model decides after the grasp.
    """
    cfg = config or EpisodeConfig()
    X_front_handle = prior.X_world_front.inverse() @ prior.X_world_handle
    y = float(X_front_handle.position[1])
    w = prior.size[0]
    far = "left" if y >= 0 else "right"
    near = "right" if far == "left" else "left"
    if prior.kind == "drawer":
        return [
            _drawer_hypothesis(prior, X_grasp, cfg, 1.0, keep_clear=True),
            _door_hypothesis(prior, X_grasp, cfg, "left", 0.05, keep_clear=False),
            _door_hypothesis(prior, X_grasp, cfg, "right", 0.05, keep_clear=False),
        ]
    if prior.kind in _BOTTOM_HINGED:
        return [
            _door_hypothesis(prior, X_grasp, cfg, "bottom", 1.0, keep_clear=True),
            _drawer_hypothesis(prior, X_grasp, cfg, 0.1, keep_clear=False),
        ]
    if abs(y) < w / 6:  # a handle in the middle: either edge
        return [
            _door_hypothesis(prior, X_grasp, cfg, "left", 0.45, keep_clear=True),
            _door_hypothesis(prior, X_grasp, cfg, "right", 0.45, keep_clear=True),
            _drawer_hypothesis(prior, X_grasp, cfg, 0.1, keep_clear=False),
        ]
    return [
        _door_hypothesis(prior, X_grasp, cfg, far, 0.85, keep_clear=True),
        _door_hypothesis(prior, X_grasp, cfg, near, 0.1, keep_clear=False),
        _drawer_hypothesis(prior, X_grasp, cfg, 0.05, keep_clear=False),
    ]


#: Failures after which the observed motion still yields a model worth storing.
_LEARNED_BEFORE = (
    FailureMode.SLIPPED_DURING_MOTION,
    FailureMode.TOO_HEAVY_DURING_MOTION,
    FailureMode.TIMEOUT,
)


class _Phases:
    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.items: list[PhaseResult] = []
        self._start = robot.now()

    def begin(self) -> None:
        self._start = self.robot.now()

    def end(
        self, name: str, failure: FailureMode | None, q: float | None, detail: str = ""
    ) -> PhaseResult:
        outcome = SkillOutcome.SUCCEEDED if failure is None else SkillOutcome.FAILED
        ph = PhaseResult(name, outcome, failure, q, self._start, self.robot.now(), detail)
        self.items.append(ph)
        self._start = self.robot.now()
        return ph


def _choose_base(  # noqa: PLR0917
    robot: Robot,
    rmap: ReachabilityMap,
    hypotheses: Sequence[PathHypothesis],
    approach: Sequence[Pose],
    world: CollisionWorld,
    cfg: EpisodeConfig,
) -> CoverageCandidate | None:
    """The verified base pose (and torso lift, from the current height or one of
    ``torso_heights_m``) that covers the most of the hypotheses; None if none reaches the
    approach."""
    now = robot.torso_height()
    lifts = [0.0, *[h - now for h in cfg.torso_heights_m if abs(h - now) >= 0.02]]
    cands = place_base_covering(
        robot, rmap, hypotheses, approach, world=world, config=cfg.placement, lifts_m=lifts,
        reachable_from=robot.base_pose().as_array()[:2],
    )  # fmt: skip
    return cands[0] if cands else None


def _blocked_by_base(
    robot: Robot,
    estimator: OnlineEstimator,
    res: OpenResult,
    prior: ObjectPrior,
    cfg: EpisodeConfig,
) -> bool:
    """Is a door's end of range (or workspace limit) short of ``door_done_rad`` the robot's
    own base? True if
    the leaf, turned ``base_block_rad`` further along the model learned so far, reaches
    into the base footprint (grown by the placement's clearance): a base placed in the
    swept region (when no spot clear of it was found) stops the door."""
    state = res.extra.get("estimator_state")
    model = None if state is None else state.model
    if (
        res.failure not in (None, FailureMode.WORKSPACE_LIMIT)
        or res.opening_kind != "revolute"
        or res.opening >= cfg.door_done_rad
        or model is None
        or model.kind != "revolute"
    ):
        return False
    traj = np.asarray(estimator.trajectory())
    q0, q1 = float(model.inverse(traj[0])), float(model.inverse(traj[-1]))
    sign = 1.0 if q1 >= q0 else -1.0
    pts = _swept_by_model(model, q1, q1 + sign * cfg.base_block_rad, prior)
    local = robot.base_pose().as_pose().inverse().transform_points(pts)
    hx, hy = (h + cfg.placement.clearance_m for h in cfg.placement.footprint_half_size_m)
    inside = (np.abs(local[:, 0]) < hx) & (np.abs(local[:, 1]) < hy) & (local[:, 2] < 1.6)
    return bool(inside.any())


def _falls_open(res: OpenResult) -> bool:
    """Is the part opened so far a door about a horizontal axis (by the model learned so
    far)? Gravity swings such a door on when it is let go."""
    state = res.extra.get("estimator_state")
    model = None if state is None else state.model
    if res.opening_kind != "revolute" or model is None or model.kind != "revolute":
        return False
    u = np.asarray(model.parameters()["axis_direction"], dtype=np.float64)
    return abs(float(u[2])) < 0.3 * float(np.linalg.norm(u))


def _first_grasp(
    motion: Motion, prior: ObjectPrior, cfg: EpisodeConfig, q_seed: FloatArray
) -> GraspResult:
    """The first grasp of an exploration, at the map's handle pose: the contact search of
    ``grasp_handle`` (up to ``search_depth_m`` beyond the expected handle, back-offs after
    the contact), with the hand turned half a turn about its approach axis where IK
    reaches it (``first_grasp_flip``; the posture the opening paths were tuned and
    tested with), else as given."""
    X_g = gripper_pose_for_handle(prior.X_world_handle)
    g = _grasp_open_part(
        motion, X_g, cfg, q_seed, depth_m=cfg.grasp.search_depth_m,
        flips=(cfg.first_grasp_flip, not cfg.first_grasp_flip), first_wins=True,
        need_contact=True,
    )  # fmt: skip
    if g.failure is FailureMode.IK_FAILURE:
        return replace(g, detail="no IK solution for the pre-grasp and grasp poses")
    return g


def _most_open(model: ArticulationModel, trajectory: FloatArray, q_closed: float) -> float:
    """The configuration of the most open pose of ``trajectory`` (furthest from
    ``q_closed``): after a base re-placement the part may have been pushed back and the
    last pose is not the most open one."""
    step = max(1, len(trajectory) // 400)
    qs = np.array(
        [float(model.inverse(p)) for p in trajectory[::step]]
        + [float(model.inverse(trajectory[-1]))]
    )
    return float(qs[int(np.argmax(np.abs(qs - q_closed)))])


def _set_torso(robot: Robot, chosen: CoverageCandidate) -> None:
    """Lift the torso as the chosen base pose assumes (the arm must be retracted)."""
    if abs(chosen.lift_m) > 1e-3:
        robot.set_torso_height(robot.torso_height() + chosen.lift_m)


def _joined_pieces(
    trajectory: FloatArray, starts: Sequence[int], cfg: EpisodeConfig, rng: np.random.Generator
) -> FloatArray:
    """The grasp trajectory (N, 7) with each door piece after a re-grasp (from index
    ``starts``) moved to where the first grasp held the part.

    A re-grasp holds the handle a little deeper or shallower in the hand (the hand finds it
    by touch): as the hand then turns against the leaf (``hand_turn_ratio``) the tracked
    gripper point drifts across the leaf, and one model fitted through all pieces is off
    (a door's radius by centimetres). Each piece's points are moved along the gripper's
    approach axis by the depth (at most ``regrasp_join_max_m``) that puts them closest to
    the revolute model fitted to what came before (its distance from the axis).
    """
    out = np.array(trajectory, dtype=np.float64, copy=True)
    bounds = [*starts, len(out)]
    for k, i in enumerate(bounds[:-1]):
        j = bounds[k + 1]
        if i < 10 or j - i < 10:
            continue
        model = select_model(out[:i], noise=cfg.noise, rng=rng).best
        if model.kind != "revolute":
            continue
        par = model.parameters()
        a = np.asarray(par["axis_point"], dtype=np.float64)
        u = np.asarray(par["axis_direction"], dtype=np.float64)
        u = u / max(float(np.linalg.norm(u)), 1e-9)
        radius = float(par["radius"])
        approach = Rotation.from_quat(out[i:j, 3:7]).apply(np.array([0.0, 0.0, 1.0]))
        # the mean squared gap to the model's radius, each depth tried (the last is 0)
        depths = np.linspace(-cfg.regrasp_join_max_m, cfg.regrasp_join_max_m, 81)
        v = out[None, i:j, :3] + np.append(depths, 0.0)[:, None, None] * approach - a
        r = np.linalg.norm(v - (v @ u)[..., None] * u, axis=2)
        costs = np.mean((r - radius) ** 2, axis=1)
        best = float(depths[int(np.argmin(costs[:-1]))])
        if costs[:-1].min() < 0.5 * costs[-1]:
            _log.info("re-grasped piece moved %.3f m along the approach onto the first grasp", best)
            out[i:, :3] += best * Rotation.from_quat(out[i:, 3:7]).apply([0.0, 0.0, 1.0])
    return out


def explore_object(
    robot: Robot,
    prior: ObjectPrior,
    *,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    on_observation: ObservationHook | None = None,
) -> ExploreOutcome:
    """Explore an object the map does not know: the seed system's whole loop.

    Place the base (and torso) by inverse reachability so the plausible opening paths are
    covered, look at the handle, grasp, open while learning (re-placing the base at a
    workspace limit), fit the model, close along it, re-open it in joint space (calling
    ``on_observation`` at each step), close again, release, retract. The torso returns to
    its height at the start.
    """
    torso0 = robot.torso_height()
    try:
        return _explore_object(
            robot, prior, rmap=rmap, world=world, rng=rng, config=config,
            on_observation=on_observation,
        )  # fmt: skip
    finally:
        if abs(robot.torso_height() - torso0) > 1e-3:
            robot.set_torso_height(torso0)


def _explore_object(
    robot: Robot,
    prior: ObjectPrior,
    *,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    on_observation: ObservationHook | None = None,
) -> ExploreOutcome:
    """``explore_object`` at the torso height it chooses."""
    cfg = config or EpisodeConfig()
    motion = Motion(robot, world=world, rng=rng, config=cfg.motion)
    q_home = np.asarray(robot.arm_state().positions, dtype=np.float64).copy()
    phases = _Phases(robot)
    bases: list[BasePose] = []
    empty = np.zeros((0, 7))

    def finish(  # noqa: PLR0917
        failure: FailureMode | None,
        sel: ModelSelection | None = None,
        traj: FloatArray = empty,
        X_grasp: Pose | None = None,
        q_closed: float | None = None,
        q_open: float | None = None,
        reachable: bool = True,
    ) -> ExploreOutcome:
        motion.safe_stop(q_home)
        # the safe state is still: let a swinging wrist come to rest
        motion.settle(timeout_s=cfg.final_settle_s)
        return ExploreOutcome(
            phases.items, failure, sel, traj, X_grasp, q_closed, q_open, reachable, bases
        )

    # 1-2. base placement ---------------------------------------------------------------------
    n_world = prior.X_world_handle.rotation_matrix()[:, 0]
    X_grasp_nominal = prior.X_world_handle @ Pose(
        np.zeros(3), Rotation.from_matrix(_R_HANDLE_GRIPPER).as_quat()
    )
    X_pre = X_grasp_nominal @ Pose(np.array([0.0, 0.0, -cfg.grasp.pregrasp_distance_m]))
    # the base pose that covers the most of the plausible opening paths (the rest by
    # re-placement); if the swept parts leave no free spot, clear only their first part
    chosen = None
    for cfg_h in (cfg, replace(cfg, door_prior_angle_rad=0.45, pull_out_m=0.15)):
        hyps = opening_hypotheses(prior, X_grasp_nominal, cfg_h)
        chosen = _choose_base(robot, rmap, hyps, [X_pre, X_grasp_nominal], world, cfg)
        if chosen is not None:
            _log.info(
                "base placed covering %s (score %.2f)",
                ", ".join(f"{h.name} {c:.0%}" for h, c in zip(hyps, chosen.coverage, strict=True)),
                chosen.score,
            )
            break
    if chosen is None:
        phases.end("explore", FailureMode.WORKSPACE_LIMIT, None, "no base pose reaches the handle")
        return finish(FailureMode.WORKSPACE_LIMIT, reachable=False)
    base, q_pre = chosen.base, chosen.joints[0]
    if not _drive(robot, base, prior.X_world_handle.position, cfg, world):
        phases.end("explore", FailureMode.BLOCKED, None, "the base could not drive there")
        return finish(FailureMode.BLOCKED)
    bases.append(robot.base_pose())
    _set_torso(robot, chosen)
    robot.point_head(prior.X_world_handle.position)

    # 3. grasp --------------------------------------------------------------------------------
    g = _first_grasp(motion, prior, cfg, q_pre)
    if g.failure is not None or g.X_world_grasp is None:
        phases.end("explore", g.failure, None, g.detail)
        return finish(g.failure)
    X_grasp = g.X_world_grasp

    # 4. open while learning, re-placing the base at workspace limits ----------------------------
    estimator = OnlineEstimator(noise=cfg.noise, rng=rng)
    offset = 0.0
    replacements = 0
    regrasped_at: list[int] = []  # where in the trajectory each re-grasped piece starts
    opened_seen: float | None = None  # released, and seen open this far (beyond the bar)
    slipped_off = False  # the hand slipped off the handle beyond the bar (not holding it)
    while True:
        res = open_while_learning(
            motion, estimator, pull_direction_world=n_world, config=cfg.open, opening_offset=offset
        )
        blocked = _blocked_by_base(robot, estimator, res, prior, cfg)
        if blocked and res.failure is None:
            # the end of the range is the robot itself: re-place the base
            res = replace(
                res,
                failure=FailureMode.WORKSPACE_LIMIT,
                detail=f"{res.detail}; the part would run into the base",
            )
        done = cfg.door_done_rad if res.opening_kind == "revolute" else cfg.drawer_done_m
        if (
            res.failure is FailureMode.SLIPPED_DURING_MOTION
            and res.opening_kind != "displacement"
            and res.opening >= done
        ):
            # the hand slipped off beyond the success bar: opened far enough
            res = replace(res, failure=None, detail=res.detail + "; far enough")
            slipped_off = True
        if res.failure is not FailureMode.WORKSPACE_LIMIT:
            break
        if res.opening_kind != "displacement" and res.opening >= done:
            res = replace(res, failure=None, detail=res.detail + "; far enough")
            break
        if _falls_open(res) and res.opening >= cfg.falling_done_rad:
            # a door about a horizontal axis falls open once let go (out of reach then):
            # past the bar it is held, not re-grasped
            res = replace(res, failure=None, detail=res.detail + "; far enough (held)")
            break
        if replacements >= cfg.max_base_replacements:
            break
        replacements += 1
        traj_now = np.asarray(estimator.trajectory())
        moved = _replace_base(
            robot, motion, rmap, world, traj_now, cfg, rng, prior, q_home, backoff=blocked
        )
        if moved.opened_seen is not None:
            opened_seen = moved.opened_seen
            res = replace(
                res,
                failure=None,
                detail=f"{res.detail}; released, seen open {moved.opened_seen:.3f} from closed",
            )
            break
        if moved.base is None:
            break
        bases.append(moved.base)
        regrasped_at.append(len(traj_now))
        offset = res.opening if res.opening_kind == "displacement" else 0.0
    trajectory = np.asarray(estimator.trajectory())
    if replacements:
        res = replace(
            res, detail=f"{res.detail}; base re-placed {len(bases) - 1} of {replacements}"
        )
    if res.failure is not None and res.failure is not FailureMode.WORKSPACE_LIMIT:
        phases.end("explore", res.failure, res.opening, res.detail)
        if res.failure in _LEARNED_BEFORE and len(trajectory) >= 10:
            # the motion observed before the failure is still evidence: keep its model
            sel_f = select_model(trajectory, noise=cfg.noise, rng=rng)
            q_c = float(sel_f.best.inverse(trajectory[0]))
            q_o = float(sel_f.best.inverse(trajectory[-1]))
            return finish(res.failure, sel_f, trajectory, X_grasp, q_c, q_o)
        return finish(res.failure, traj=trajectory, X_grasp=X_grasp)
    if len(trajectory) < 10:
        phases.end("explore", res.failure or FailureMode.TOO_HEAVY_AT_START, 0.0, res.detail)
        return finish(res.failure or FailureMode.TOO_HEAVY_AT_START, traj=trajectory)
    trajectory = _joined_pieces(trajectory, regrasped_at, cfg, rng)
    sel = select_model(trajectory, noise=cfg.noise, rng=rng)
    model = sel.best
    q_closed = float(model.inverse(trajectory[0]))
    q_open = _most_open(model, trajectory, q_closed)
    last_moving = res.extra.get("last_moving_pose")
    if res.failure is None and last_moving is not None and "end of range" in res.detail:
        # the part stopped at its end stop where the handle last moved; the hand crept on
        q_stop = float(model.inverse(np.asarray(last_moving)))
        if 0.0 <= (q_open - q_stop) * np.sign(q_open - q_closed) <= 0.05:
            q_open = q_stop
    if opened_seen is not None:
        # let go and seen further open than the hand took it (a heavy door falls open)
        sign_o = 1.0 if q_open >= q_closed else -1.0
        q_open = q_closed + sign_o * max(opened_seen, abs(q_open - q_closed))
    if res.failure is not None:  # workspace limit after every re-placement: learned anyway
        phases.end("explore", res.failure, q_open, res.detail)
        return finish(res.failure, sel, trajectory, X_grasp, q_closed, q_open)
    phases.end("explore", None, q_open, res.detail)
    if model.kind == "rigid":
        return finish(FailureMode.TOO_HEAVY_AT_START, sel, trajectory, X_grasp, q_closed, q_open)
    if cfg.learn_only:
        return finish(None, sel, trajectory, X_grasp, q_closed, q_open)

    # 5-6. close along the learned model, re-open in joint space (observation hook), close
    # again; while the grasp holds and the arm reaches, without letting go, else through a
    # fresh base placement and grasp from the learned model
    learned = replace(prior, X_world_handle=handle_pose_from_gripper(X_grasp))
    # a hand that slipped off the handle does not hold it: closing along the model would
    # push nothing and stall short of closed; the part is grasped again from the model
    holding = opened_seen is None and not slipped_off
    # re-open to just short of the observed end (the end stop itself would be a fight)
    sign = 1.0 if q_open >= q_closed else -1.0
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_open))[:3])), 1e-6)
    q_reopen = q_open - sign * min(cfg.range_end_margin_m / speed, 0.5 * abs(q_open - q_closed))

    def via_map(name: str, q_from: float, q_to: float) -> PhaseResult:
        motion.safe_stop(q_home)
        rep = operate_known_object(
            robot,
            model,
            prior=learned,
            q_closed=q_closed,
            q_from=q_from,
            q_to=q_to,
            rmap=rmap,
            world=world,
            rng=rng,
            config=cfg,
            on_observation=on_observation,
            name=name,
        )
        return phases.end(name, rep.phase.failure, rep.phase.q_reached, rep.phase.detail)

    if not holding:  # released (or slipped off) open: close it from the learned model
        ph = via_map("close", q_open, q_closed)
    else:
        c = close_along_model(motion, model, q_closed=q_closed, config=cfg.close)
        if c.failure is FailureMode.WORKSPACE_LIMIT:
            ph = via_map("close", c.q_reached, q_closed)
            holding = False
        else:
            ph = phases.end("close", c.failure, c.q_reached, c.detail)
    if ph.failure is not None:
        return finish(ph.failure, sel, trajectory, X_grasp, q_closed, q_open)
    if holding:
        r = follow_model(
            motion, model, q_to=q_reopen, on_observation=on_observation, config=cfg.replay
        )
        if r.failure is FailureMode.IK_FAILURE:
            ph = via_map("reopen", r.q_reached, q_reopen)
            holding = False
        else:
            ph = phases.end("reopen", r.failure, r.q_reached, r.detail)
    else:
        ph = via_map("reopen", q_closed, q_reopen)
    if ph.failure is not None:
        return finish(ph.failure, sel, trajectory, X_grasp, q_closed, q_open)
    q_now = ph.q_reached if ph.q_reached is not None else q_reopen
    if holding:
        c2 = close_along_model(motion, model, q_closed=q_closed, config=cfg.close)
        if c2.failure is FailureMode.WORKSPACE_LIMIT:
            ph = via_map("close_again", c2.q_reached, q_closed)
        else:
            ph = phases.end("close_again", c2.failure, c2.q_reached, c2.detail)
    else:
        ph = via_map("close_again", q_now, q_closed)
    return finish(ph.failure, sel, trajectory, X_grasp, q_closed, q_open)


def _rest_of_path(  # noqa: PLR0917
    model: ArticulationModel,
    X_off: Pose,
    q_from: float,
    q_to: float,
    step_m: float,
    turn_ratio: float = 1.0,
) -> tuple[FloatArray, list[Pose]]:
    """Configurations from ``q_from`` to ``q_to`` every ``step_m`` (at the handle) and the
    gripper poses there (``X_off``: the grasp in the model's frame); the hand turns by
    ``turn_ratio`` of the part's rotation from ``q_from`` on."""
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3])), 1e-6)
    n = max(2, int(np.ceil(abs(q_to - q_from) * speed / step_m)) + 1)
    qs = np.linspace(q_from, q_to, n)
    poses = [model.forward(float(q)) @ X_off for q in qs]
    if turn_ratio != 1.0:
        R0 = poses[0].rotation
        poses = [
            Pose(
                p.position,
                (
                    Rotation.from_rotvec(turn_ratio * (p.rotation * R0.inv()).as_rotvec()) * R0
                ).as_quat(),
            )
            for p in poses
        ]
    return qs, poses


def _locate_along_model(  # noqa: PLR0917
    robot: Robot,
    model: ArticulationModel,
    q_lo: float,
    q_hi: float,
    front_closed: FloatArray,
    q_closed: float,
    look_at: FloatArray,
) -> float | None:
    """Where the part stands now along ``model``, seen by the head camera; None if unsure.

    The head looks at ``look_at``; every configuration in [q_lo, q_hi] (1 cm steps at the
    handle) moves the front's points as seen closed (``front_closed`` (P, 3), world frame,
    at ``q_closed``; ``_closed_front_points``) the way the model moves the handle, and the
    one with the most of its points near the cloud wins (at least 30 % of its points within
    2.5 cm).
    """
    from scipy.spatial import cKDTree

    robot.point_head(np.asarray(look_at, dtype=np.float64))
    cloud = robot.capture(low_res=True).point_cloud()
    if len(cloud) < 50:
        return None
    tree = cKDTree(cloud)
    a, b = min(q_lo, q_hi), max(q_lo, q_hi)
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(0.5 * (a + b)))[:3])), 1e-6)
    qs = np.linspace(a, b, max(2, int((b - a) * speed / 0.01) + 1))
    X_closed_inv = model.forward(q_closed).inverse()
    best_q, best = None, 0.0
    for q in qs:
        pts = (model.forward(float(q)) @ X_closed_inv).transform_points(front_closed)
        d, _ = tree.query(pts, distance_upper_bound=0.025)
        share = float(np.mean(np.isfinite(d)))
        if share > best:
            best_q, best = float(q), share
    _log.info("part located at %s (%.0f %% of its points seen)", best_q, 100 * best)
    return best_q if best >= 0.3 else None


def _closed_front_points(prior: ObjectPrior, cloud_world: FloatArray) -> FloatArray:
    """(P, 3) sample points of the closed front (away from its edges), world frame.

    The map's front pose is off by a few centimetres and degrees, and the handle stands
    off the front (the gripper path is not the front): the front plane is fitted to the
    points of ``cloud_world`` (a scan taken while it was closed) near the map's front,
    ``x = a + b y + c z`` in the front frame by least squares, refitted once without the
    points further than 1.5 cm from the first fit (the handle). With fewer than 30 points
    the map's front plane is used.
    """
    w, h, _ = prior.size
    ys, zs = np.linspace(-0.4 * w, 0.4 * w, 7), np.linspace(-0.35 * h, 0.35 * h, 5)
    grid = np.array([[y, z] for y in ys for z in zs])
    coef = np.zeros(3)
    pts = np.asarray(cloud_world, dtype=np.float64).reshape(-1, 3)
    if len(pts):
        local = prior.X_world_front.inverse().transform_points(pts)
        near = (
            (np.abs(local[:, 0]) < 0.06)
            & (np.abs(local[:, 1]) < 0.45 * w)
            & (np.abs(local[:, 2]) < 0.45 * h)
        )
        sel = local[near]
        for _ in range(2):
            if len(sel) < 30:
                break
            A = np.column_stack([np.ones(len(sel)), sel[:, 1], sel[:, 2]])
            coef = np.asarray(np.linalg.lstsq(A, sel[:, 0], rcond=None)[0], dtype=np.float64)
            sel = sel[np.abs(A @ coef - sel[:, 0]) < 0.015]
    xs = coef[0] + coef[1] * grid[:, 0] + coef[2] * grid[:, 1]
    return prior.X_world_front.transform_points(np.column_stack([xs, grid]))


def _grasp_open_part(
    motion: Motion,
    X_world_grasp: Pose,
    cfg: EpisodeConfig,
    q_seed: FloatArray | None,
    *,
    depth_m: float | None = None,
    flips: tuple[bool, ...] = (False, True),
    first_wins: bool = False,
    need_contact: bool = False,
    keep_order: bool = False,
) -> GraspResult:
    """Grasp the handle of a part left open, at the gripper pose ``X_world_grasp`` (from the
    learned model and where the camera sees the part).

    As ``grasp_handle`` (pre-grasp, straight approach, close, check the aperture), but a
    released door swings freely and yields to the fingertips without the contact force
    the grasp waits for: the approach ends at contact or ``regrasp_depth_m`` beyond the
    expected grasp, and the gripper closes there, then at each of ``regrasp_backoffs_m``
    further out (after a contact, at the grasp's own back-offs). ``depth_m`` overrides
    ``regrasp_depth_m``. The hand's turn about its approach axis (``flips``: False as
    given, True half a turn) with the smaller joint jump from pre-grasp to grasp is taken,
    or with ``first_wins`` the first in ``flips`` that IK reaches, or with ``keep_order``
    the first in ``flips`` the arm finds a path to (the hand turn a base placement verified
    along the rest of the path: the other one may run the wrist into its limit there).
    With ``need_contact`` no contact is ``handle_not_found`` (a closed part stops the
    fingertips).
    """
    from robot_iface.skills._grasp import _solve

    gcfg = cfg.grasp
    robot = motion.robot
    robot.open_gripper()
    motion.released()
    options: list[tuple[Pose, FloatArray, float, bool]] = []
    for flip in flips:
        if first_wins and options:
            break
        X_g = X_world_grasp
        if flip:
            X_g = X_g @ Pose(np.zeros(3), Rotation.from_euler("z", np.pi).as_quat())
        X_pre = X_g @ Pose(np.array([0.0, 0.0, -gcfg.pregrasp_distance_m]))
        q_pre = _solve(motion, X_pre, q_seed, clear_m=motion.world.margin_m)
        if q_pre is None:
            continue
        q_in = _solve(motion, X_g, q_pre)
        if q_in is None:
            continue
        options.append((X_g, q_pre, float(np.max(np.abs(q_in - q_pre))), flip))
    if not options:
        return GraspResult(
            FailureMode.IK_FAILURE, None, robot.gripper_width(), 0.0, "no IK for the re-grasp"
        )
    # the smaller joint jump first; the other hand turn if the arm cannot get to it
    if not keep_order:
        options.sort(key=lambda o: o[2])
    chosen = next((o for o in options if motion.move_joints(o[1])), None)
    if chosen is None:
        return GraspResult(
            FailureMode.IK_FAILURE, None, robot.gripper_width(), 0.0, "no path to the pre-grasp"
        )
    X_g = chosen[0]
    _log.info("re-grasp with the hand %s", "turned half a turn" if chosen[3] else "as given")
    motion.hold(motion.config.settle_s)
    f0 = np.asarray(robot.wrist_wrench().force).copy()

    def contact() -> bool:
        f = np.asarray(robot.wrist_wrench().force) - f0
        return bool(-f[2] > gcfg.contact_force_n or np.linalg.norm(f) > 2 * gcfg.contact_force_n)

    depth = cfg.regrasp_depth_m if depth_m is None else depth_m
    X_deep = X_g @ Pose(np.array([0.0, 0.0, depth]))
    _, touched = motion.move_straight(X_deep, speed_m_s=gcfg.approach_speed_m_s, stop=contact)
    if need_contact and not touched:
        return GraspResult(
            FailureMode.HANDLE_NOT_FOUND,
            None,
            robot.gripper_width(),
            0.0,
            f"no contact within {depth:.3f} m beyond the expected handle",
        )
    X_end = motion.X_world_gripper() if touched else X_deep
    width = robot.gripper_width()
    for backoff in gcfg.backoffs_m if touched else cfg.regrasp_backoffs_m:
        robot.open_gripper()
        if backoff > 0 or touched:
            motion.move_straight(X_end @ Pose(np.array([0.0, 0.0, -backoff])), speed_m_s=0.05)
        robot.close_gripper(force_n=gcfg.grip_force_n)
        width = robot.gripper_width()
        if gcfg.min_aperture_m <= width <= gcfg.max_aperture_m:
            motion.controller.reset()
            motion.grasped()
            return GraspResult(None, motion.X_world_gripper(), width, 0.0, "grasped (open part)")
    return GraspResult(
        FailureMode.GRASP_FAILED,
        None,
        width,
        0.0,
        f"aperture {width:.4f} m outside [{gcfg.min_aperture_m}, {gcfg.max_aperture_m}]",
    )


@dataclass(frozen=True, slots=True, eq=False)
class _Replacement:
    """What a base re-placement did: ``base`` (grasped again from there), or ``opened_seen``
    (released, and seen this far open from closed, metres or radians, beyond the success
    bar), or neither (failed; ``holding``: the arm never let go)."""

    base: BasePose | None
    opened_seen: float | None
    holding: bool = False


def _locate_after_release(  # noqa: PLR0917
    robot: Robot,
    model: ArticulationModel,
    traj: FloatArray,
    cfg: EpisodeConfig,
    prior: ObjectPrior,
    world: CollisionWorld,
    look_at: FloatArray,
) -> float | None:
    """Where the camera sees the released part along ``model``, searched from the closed
    configuration (the trajectory's first pose) up to ``locate_range_*`` open."""
    q0, q1 = float(model.inverse(traj[0])), float(model.inverse(traj[-1]))
    sign = 1.0 if q1 >= q0 else -1.0
    search = cfg.locate_range_rad if model.kind == "revolute" else cfg.locate_range_m
    front_closed = _closed_front_points(prior, world.points_world)
    return _locate_along_model(robot, model, q0, q0 + sign * search, front_closed, q0, look_at)


def _opened(model: ArticulationModel, traj: FloatArray, q: float) -> float:
    """How far ``q`` is open from the closed configuration (the trajectory's first pose)."""
    q0, q1 = float(model.inverse(traj[0])), float(model.inverse(traj[-1]))
    return (q - q0) * (1.0 if q1 >= q0 else -1.0)


def _past_done(model: ArticulationModel, traj: FloatArray, q: float, cfg: EpisodeConfig) -> bool:
    """Is ``q`` opened beyond the seed's success bar (``door_done_rad`` / ``drawer_done_m``)?"""
    done = cfg.door_done_rad if model.kind == "revolute" else cfg.drawer_done_m
    return _opened(model, traj, q) >= done


def _let_go(
    motion: Motion,
    cfg: EpisodeConfig,
    model: ArticulationModel | None = None,
    traj: FloatArray | None = None,
) -> None:
    """Open the gripper, hold still ``release_wait_s``, and (with a model learned so far)
    move the open hand ``release_backoff_m`` along the part's opening direction at the
    handle (a door leaf's outward normal there): the bar leaves between the fingers, and
    the hand stands in front of the part before the arm retracts (a hand backed off along
    its own turned axis drags a light door with it)."""
    motion.controller.reset()
    motion.controller.hold()
    motion.robot.open_gripper()
    motion.released()
    motion.hold(cfg.release_wait_s)
    if model is None or traj is None or len(traj) < 2 or cfg.release_backoff_m <= 0:
        return
    X = motion.X_world_gripper()
    q0, q1 = float(model.inverse(traj[0])), float(model.inverse(traj[-1]))
    sign = 1.0 if q1 >= q0 else -1.0
    t = np.asarray(model.tangent(float(model.inverse(X.as_array()))))[:3] * sign
    norm = float(np.linalg.norm(t))
    if norm < 1e-9:
        return
    target = Pose(X.position + cfg.release_backoff_m * t / norm, X.quaternion)
    motion.move_straight(target, speed_m_s=0.05)


def _release_and_look(  # noqa: PLR0917
    robot: Robot,
    motion: Motion,
    model: ArticulationModel,
    traj: FloatArray,
    cfg: EpisodeConfig,
    prior: ObjectPrior,
    world: CollisionWorld,
    q_home: FloatArray,
    *,
    backoff: bool = False,
) -> _Replacement:
    """No base pose reaches further: let go (the safe state) and look where the part is."""
    X_now = motion.X_world_gripper()
    _let_go(motion, cfg, model if backoff else None, traj)
    motion.safe_stop(q_home)
    q_seen = _locate_after_release(robot, model, traj, cfg, prior, world, X_now.position)
    if q_seen is not None and _past_done(model, traj, q_seen, cfg):
        _log.info("released, the part is seen open at %.3f", q_seen)
        return _Replacement(None, _opened(model, traj, q_seen))
    return _Replacement(None, None)


def _replace_base(  # noqa: PLR0917
    robot: Robot,
    motion: Motion,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    traj: FloatArray,
    cfg: EpisodeConfig,
    rng: np.random.Generator,
    prior: ObjectPrior,
    q_home: FloatArray,
    *,
    backoff: bool = False,
) -> _Replacement:
    """Release, retreat, move the base so the rest of the opening is reachable, re-grasp.

    The rest of the path is predicted by the model learned so far, up to
    ``replace_goal_rad`` / ``replace_goal_m``; the base pose covering the most of it (clear
    of the part swept from closed to there) is taken if it reaches at least
    ``min_progress_*`` further than now. After the release the head camera looks where the
    part stands along the learned path (``_locate_along_model``): seen open beyond
    ``door_done_rad`` / ``drawer_done_m`` (a heavy door falls open when let go), the
    opening is done without a re-grasp. Otherwise the base drives there and the handle is
    grasped where the camera sees the part (looked for again before every attempt: a
    missed approach pushes a light door), else where it was released and a few steps each
    way, up to ``regrasp_attempts`` grasps. Without a base pose that reaches further, the
    part is released and looked at all the same. ``backoff``: the hand leaves the part
    along its opening direction when letting go (``_let_go``; when the part ran into the
    base, not at the arm's reach limit).
    """
    X_now = motion.X_world_gripper()
    X_pre = X_now @ Pose(np.array([0.0, 0.0, -cfg.grasp.pregrasp_distance_m]))
    model: ArticulationModel | None = None
    if len(traj) >= 10:
        model = select_model(traj, noise=cfg.noise, rng=rng).best
        if model.kind == "rigid":
            model = None
    chosen = None
    if model is not None:
        q0, q1 = float(model.inverse(traj[0])), float(model.inverse(traj[-1]))
        sign = 1.0 if q1 >= q0 else -1.0
        revolute = model.kind == "revolute"
        goal = cfg.replace_goal_rad if revolute else cfg.replace_goal_m
        need = cfg.min_progress_rad if revolute else cfg.min_progress_m
        q_end = q0 + sign * goal
        if (q_end - q1) * sign < need:
            return _release_and_look(
                robot, motion, model, traj, cfg, prior, world, q_home, backoff=backoff
            )
        # the re-grasp holds the handle as the first grasp did (square to the front), the
        # first grasp carried along by the model to where the part stands
        X_g0 = Pose(np.asarray(traj[0][:3]), np.asarray(traj[0][3:]))
        X_off = model.forward(q0).inverse() @ X_g0
        X_pre = (model.forward(q1) @ X_off) @ Pose(
            np.array([0.0, 0.0, -cfg.grasp.pregrasp_distance_m])
        )
        ratio = cfg.hand_turn_ratio if revolute else 1.0
        qs, targets = _rest_of_path(model, X_off, q1, q_end, cfg.hypothesis_step_m, ratio)
        hyp = PathHypothesis(
            "learned", 1.0, tuple(targets), _swept_by_model(model, q0, q_end, prior)
        )
        chosen = _choose_base(robot, rmap, [hyp], [X_pre, targets[0]], world, cfg)
        if chosen is not None:
            k = max(0, round(chosen.coverage[0] * len(qs)) - 1)
            gain = (float(qs[k]) - q1) * sign
            _log.info("re-placed base reaches %.3f further (%s)", gain, model.kind)
            if gain < need:
                chosen = None
    else:
        # no model yet: keep pulling straight along the motion so far
        d = X_now.position - np.asarray(traj[0][:3]) if len(traj) else np.zeros(3)
        if float(np.linalg.norm(d)) < 1e-3:
            d = prior.X_world_handle.rotation_matrix()[:, 0]
        d = d / float(np.linalg.norm(d))
        targets = [Pose(X_now.position + s * d, X_now.quaternion) for s in np.linspace(0, 0.2, 5)]
        swept = _front_swept_points(prior, cfg.front_clearance_m)
        hyp = PathHypothesis("straight", 1.0, tuple(targets), swept)
        chosen = _choose_base(robot, rmap, [hyp], [X_pre, X_now], world, cfg)
        if chosen is not None and chosen.coverage[0] < 0.4:
            chosen = None
    if chosen is None:
        _log.info("no base pose reaches the rest of the opening")
        if model is not None:
            return _release_and_look(
                robot, motion, model, traj, cfg, prior, world, q_home, backoff=backoff
            )
        return _Replacement(None, None, holding=True)
    base, q_pre = chosen.base, chosen.joints[0]
    # the open part is an obstacle now (the map's box is the closed object)
    part: FloatArray | None = None
    if model is not None:
        part = _swept_by_model(model, q1, q1, prior)
        motion.world = CollisionWorld(
            world.boxes, np.concatenate([world.points_world, part]), world.margin_m
        )
    _let_go(motion, cfg, model if backoff else None, traj)
    motion.safe_stop(q_home)
    motion.world = world
    if model is None:
        if not _drive(robot, base, X_now.position, cfg, world, part):
            _log.info("the base could not drive to %s", base.as_array())
            return _Replacement(None, None)
        _set_torso(robot, chosen)
        robot.point_head(X_now.position)
        g = grasp_handle(motion, handle_pose_from_gripper(X_now), cfg.grasp, q_seed=q_pre)
        if g.failure is None:
            return _Replacement(robot.base_pose(), None)
        _log.info("re-grasp after base re-placement failed: %s", g.detail)
        motion.safe_stop(q_home)
        return _Replacement(None, None)
    # a released part may have moved (a door swings or falls open, a self-closing drawer
    # retracts, a missed approach pushes it): the camera looks where it stands along the
    # learned path, before driving and before every grasp attempt
    revolute = model.kind == "revolute"

    def locate() -> float | None:
        assert model is not None
        return _locate_after_release(robot, model, traj, cfg, prior, world, X_now.position)

    q_seen = locate()
    if q_seen is not None and _past_done(model, traj, q_seen, cfg):
        _log.info("released, the part is seen open at %.3f (released at %.3f)", q_seen, q1)
        return _Replacement(None, _opened(model, traj, q_seen))
    steps = cfg.regrasp_steps_rad if revolute else cfg.regrasp_steps_m
    if q_seen is not None and abs(q_seen - q1) > steps[0]:
        # it moved (the retracting arm pushed it): place the base for the rest from there
        _log.info("the part moved to %.3f (released at %.3f): base placed again", q_seen, q1)
        _, targets2 = _rest_of_path(model, X_off, q_seen, q_end, cfg.hypothesis_step_m, ratio)
        X_pre2 = targets2[0] @ Pose(np.array([0.0, 0.0, -cfg.grasp.pregrasp_distance_m]))
        hyp2 = PathHypothesis(
            "learned", 1.0, tuple(targets2), _swept_by_model(model, q0, q_end, prior)
        )
        again = _choose_base(robot, rmap, [hyp2], [X_pre2, targets2[0]], world, cfg)
        if again is not None:
            chosen, base, q_pre = again, again.base, again.joints[0]
            q1 = q_seen
    if not _drive(robot, base, X_now.position, cfg, world, part):
        _log.info("the base could not drive to %s", base.as_array())
        return _Replacement(None, None)
    _set_torso(robot, chosen)
    fallback = [q1, q1 - sign * steps[0], q1 + sign * steps[0]]
    fallback += [q1 - sign * dq for dq in steps[1:]]
    fallback = [q for q in fallback if (q - q0) * sign >= 0]
    got, q_got = _grasp_along_model(
        motion, model, X_off, locate, fallback, cfg, prior, world, q_pre, q_home,
        done=lambda q: _past_done(model, traj, q, cfg),
    )  # fmt: skip
    if got == "seen_done" and q_got is not None:
        _log.info("the part is seen open at %.3f (released at %.3f)", q_got, q1)
        return _Replacement(None, _opened(model, traj, q_got))
    if got == "grasped":
        return _Replacement(robot.base_pose(), None)
    return _Replacement(None, None)


def _grasp_along_model(  # noqa: PLR0917
    motion: Motion,
    model: ArticulationModel,
    X_off: Pose,
    locate: Callable[[], float | None],
    fallback: Sequence[float],
    cfg: EpisodeConfig,
    prior: ObjectPrior,
    world: CollisionWorld,
    q_seed: FloatArray | None,
    q_home: FloatArray,
    *,
    done: Callable[[float], bool] | None = None,
    keep_hand: bool = False,
) -> tuple[str, float | None]:
    """Grasp a part left open, up to ``regrasp_attempts`` times: before each attempt the
    camera looks where it stands (``locate``); it is grasped there (``_grasp_open_part``;
    ``X_off``: the grasp in the model's frame), else at the next of ``fallback``
    (configurations), never twice within ``regrasp_same_*``; the open leaf is an obstacle
    of the approach plan. Returns ("grasped", q), ("seen_done", q) if ``done(q)`` holds
    where it is seen, or ("failed", None) (the arm retracted). ``keep_hand``: the hand
    turn of ``X_off`` first, the other only where the arm finds no path to it
    (``_grasp_open_part``'s ``keep_order``)."""
    tol = cfg.regrasp_same_rad if model.kind == "revolute" else cfg.regrasp_same_m
    tried: list[float] = []
    last_seen: float | None = None
    for _attempt in range(cfg.regrasp_attempts):
        q_seen = locate()
        if q_seen is not None and done is not None and done(q_seen):
            return "seen_done", q_seen
        if q_seen is not None:
            last_seen = q_seen
        if q_seen is not None and all(abs(q_seen - t) > tol for t in tried):
            q_try = q_seen
        else:
            # where it was seen last, a little either way, then the given fallbacks
            near = [] if last_seen is None else [last_seen - tol * 1.5, last_seen + tol * 1.5]
            rest = [q for q in near + list(fallback) if all(abs(q - t) > tol for t in tried)]
            if not rest:
                break
            q_try = rest[0]
        tried.append(q_try)
        _log.info("grasp of the open part at %.3f (seen at %s)", q_try, q_seen)
        seen_part = _swept_by_model(model, q_try, q_try, prior)
        motion.world = CollisionWorld(
            world.boxes, np.concatenate([world.points_world, seen_part]), world.margin_m
        )
        g = _grasp_open_part(
            motion, model.forward(q_try) @ X_off, cfg, q_seed, keep_order=keep_hand
        )
        motion.world = world
        if g.failure is None:
            return "grasped", q_try
        _log.info("grasp of the open part failed: %s", g.detail)
        motion.safe_stop(q_home)
    return "failed", None


def operate_known_object(
    robot: Robot,
    model: ArticulationModel,
    *,
    prior: ObjectPrior,
    q_closed: float,
    q_from: float,
    q_to: float,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    on_observation: ObservationHook | None = None,
    name: str = "reopen",
) -> ReplayOutcome:
    """Open or close a known object along ``model`` from ``q_from`` to ``q_to`` in joint space.

    ``prior.X_world_handle`` is the handle's pose when closed (at ``q_closed``); the object
    is assumed to stand at ``q_from`` (where the last episode left it). The path is done in
    pieces (at most ``operate_max_segments``): from where the part stands, the base (and
    torso) is placed where the longest piece of the rest is reachable (``_plan_segment``:
    either hand turn, clear of the part swept along it); the piece is followed in joint
    space and the part released, and the next piece starts from where the camera sees the
    part (the released part may have moved: it is grasped where it is seen, along the
    model). A part seen at ``q_to`` (a released door falls open) ends the operation there.
    Each piece: grasp, follow in joint space, release, retract. The torso returns to its
    height at the start. Door paths are grasped with the hand turn their base placement
    verified (``GraspConfig.seed_turn``).
    """
    torso0 = robot.torso_height()
    try:
        return _operate_known_object(
            robot, model, prior=prior, q_closed=q_closed, q_from=q_from, q_to=q_to,
            rmap=rmap, world=world, rng=rng, config=config, on_observation=on_observation,
            name=name,
        )  # fmt: skip
    finally:
        if abs(robot.torso_height() - torso0) > 1e-3:
            robot.set_torso_height(torso0)


def _operate_known_object(
    robot: Robot,
    model: ArticulationModel,
    *,
    prior: ObjectPrior,
    q_closed: float,
    q_from: float,
    q_to: float,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    rng: np.random.Generator,
    config: EpisodeConfig | None = None,
    on_observation: ObservationHook | None = None,
    name: str = "reopen",
) -> ReplayOutcome:
    """``operate_known_object`` at the torso height it chooses."""
    cfg = config or EpisodeConfig()
    if model.kind == "revolute":
        # along a door's path the hand turns as the base placement verified it, and goes
        # straight to where it grasped the handle before (the base placement verified the
        # grasp pose, not a search beyond it: at the edge of the reach it may stop short)
        cfg = replace(cfg, grasp=replace(cfg.grasp, seed_turn=True, known_pose=True))
    motion = Motion(robot, world=world, rng=rng, config=cfg.motion)
    q_home = np.asarray(robot.arm_state().positions, dtype=np.float64).copy()
    phases = _Phases(robot)
    X_grasp_closed = prior.X_world_handle @ Pose(
        np.zeros(3), Rotation.from_matrix(_R_HANDLE_GRIPPER).as_quat()
    )
    X_off0 = model.forward(q_closed).inverse() @ X_grasp_closed
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3])), 1e-6)
    tol_q = 0.02 / speed
    way = 1.0 if q_to >= q_from else -1.0
    q_cur = q_from
    base: BasePose | None = None
    disagrees = False

    def end(failure: FailureMode | None, detail: str, reachable: bool = True) -> ReplayOutcome:
        ph = phases.end(name, failure, q_cur, detail)
        motion.safe_stop(q_home)
        return ReplayOutcome(ph, disagrees, base, reachable)

    search = cfg.locate_range_rad if model.kind == "revolute" else cfg.locate_range_m
    front_closed = _closed_front_points(prior, world.points_world)

    def locate_near(q: float) -> float | None:
        """Where the camera sees the part along the model (looking at the handle at q)."""
        out = 1.0 if q >= q_closed else -1.0  # the opening direction
        look_at = (model.forward(q) @ X_off0).position
        return _locate_along_model(
            robot, model, q_closed, q_closed + out * search, front_closed, q_closed, look_at
        )

    for segment in range(max(1, cfg.operate_max_segments)):
        left_open_door = model.kind == "revolute" and abs(q_cur - q_closed) > 2 * tol_q
        if segment or left_open_door:
            # released (part-way, or a door left open): it may have moved on (a door falls
            # open, a light door swings to its stop) or back (a spring, a retracting arm).
            # A drawer left open stays where it was left, and the plane match of a drawer
            # pulled far out (its front low in the view) can settle on the carcass near
            # closed instead: it is not looked for before the first piece.
            q_seen = locate_near(q_cur)
            if q_seen is not None and (q_seen - q_to) * way >= -tol_q:
                q_cur = q_seen
                return end(None, f"reached (the released part moved on to {q_seen:.3f})")
            steps0 = (cfg.regrasp_steps_rad if model.kind == "revolute" else cfg.regrasp_steps_m)[0]
            if q_seen is not None and abs(q_seen - q_cur) > steps0:
                _log.info("%s: the released part moved to %.3f (left at %.3f)", name, q_seen, q_cur)
                q_cur = q_seen
        plan = _plan_segment(
            robot, model, X_off0, q_cur, q_to, rmap, world, cfg, prior, name, q_closed
        )
        if plan is None:
            detail = "no base pose reaches the trajectory"
            if segment:
                detail += f" (after {segment} segment{'s' if segment > 1 else ''})"
            return end(FailureMode.WORKSPACE_LIMIT, detail, base is not None)
        chosen, X_off, q_end = plan
        X_world_handle = handle_pose_from_gripper(model.forward(q_cur) @ X_off)
        base, q_pre = chosen.base, chosen.joints[0]
        part_now = _swept_by_model(model, q_cur, q_cur, prior)
        if not _drive(robot, base, X_world_handle.position, cfg, world, part_now):
            base = None
            return end(FailureMode.BLOCKED, "the base could not drive there")
        _set_torso(robot, chosen)
        robot.point_head(X_world_handle.position)
        # the part may have moved towards closed since it was left (a retracting arm, a
        # spring): look for the handle further closed along the model
        opening = 1.0 if q_to >= q_closed else -1.0
        if q_to == q_closed:
            opening = -1.0 if q_cur >= q_closed else 1.0
        steps = cfg.regrasp_steps_rad if model.kind == "revolute" else cfg.regrasp_steps_m
        # further closed first, then further open than the map says
        offsets = [-opening * dq for dq in steps] + [opening * dq for dq in steps]
        if abs(q_cur - q_closed) > 2 * tol_q:
            # left open: a free part yields to the fingertips; the camera finds it first
            out = 1.0 if q_cur >= q_closed else -1.0  # the opening direction
            locate = partial(
                _locate_along_model, robot, model, q_closed, q_closed + out * search,
                front_closed, q_closed, X_world_handle.position,
            )  # fmt: skip
            fallback = [q_cur, *[q_cur - out * dq for dq in steps], q_cur + out * steps[0]]
            fallback = [q for q in fallback if (q - q_closed) * out >= 0]
            got, q_got = _grasp_along_model(
                motion, model, X_off, locate, fallback, cfg, prior, world, q_pre, q_home,
                done=lambda q: (q - q_to) * way >= -tol_q, keep_hand=True,
            )  # fmt: skip
            if got == "seen_done" and q_got is not None:
                # released part-way, the part went on by itself (a door falls open)
                q_cur = q_got
                return end(None, f"reached (the released part moved on to {q_got:.3f})")
            if got != "grasped" or q_got is None:
                return end(FailureMode.HANDLE_NOT_FOUND, "the open part was not grasped")
            g = GraspResult(None, motion.X_world_gripper(), robot.gripper_width(), 0.0, "grasped")
            offsets = []
        else:
            g = grasp_handle(motion, X_world_handle, cfg.grasp, q_seed=q_pre)
        for dq in offsets:
            if g.failure not in (FailureMode.HANDLE_NOT_FOUND, FailureMode.IK_FAILURE):
                break
            q_try = q_cur + dq
            if (q_try - q_closed) * opening < 0:
                continue
            motion.safe_stop(q_home)
            X_try = handle_pose_from_gripper(model.forward(q_try) @ X_off)
            g = grasp_handle(motion, X_try, cfg.grasp, q_seed=q_pre)
        if g.failure is not None:
            return end(g.failure, g.detail)
        if g.X_world_grasp is not None:
            q_cur = float(model.inverse((g.X_world_grasp @ X_off.inverse()).as_array()))
        r = follow_model(
            motion, model, q_to=q_end, on_observation=on_observation, config=cfg.replay
        )
        disagrees = disagrees or r.disagrees
        q_cur = r.q_reached
        if r.failure in (FailureMode.SLIPPED_AT_START, FailureMode.SLIPPED_DURING_MOTION):
            # the handle slipped out: a door falling open may have gone on to the goal
            motion.safe_stop(q_home)
            q_seen = locate_near(q_cur)
            if q_seen is not None and (q_seen - q_to) * way >= -tol_q:
                q_cur = q_seen
                return end(None, f"reached (slipped, the part moved on to {q_seen:.3f})")
        if r.failure is not None or abs(q_to - q_cur) <= tol_q:
            return end(r.failure, r.detail)
        motion.safe_stop(q_home)
    return end(FailureMode.WORKSPACE_LIMIT, "too many base re-placements")


#: The hand turned half a turn about its approach axis (the other way to hold a bar).
_FLIP = Pose(np.zeros(3), Rotation.from_euler("z", np.pi).as_quat())


def _plan_segment(  # noqa: PLR0917
    robot: Robot,
    model: ArticulationModel,
    X_off: Pose,
    q_cur: float,
    q_to: float,
    rmap: ReachabilityMap,
    world: CollisionWorld,
    cfg: EpisodeConfig,
    prior: ObjectPrior,
    name: str,
    q_closed: float,
) -> tuple[CoverageCandidate, Pose, float] | None:
    """The base pose (and torso lift) from which the longest piece of the rest of the path
    from ``q_cur`` to ``q_to`` is reachable, with the hand turn that reaches it (the grasp
    ``X_off`` in the model's frame, or turned half a turn about its approach axis) and the
    configuration where that piece ends; None if no base pose reaches even its start.
    A door left open (further than ``min_progress_rad`` from ``q_closed``) may also be
    held with the hand turned back towards square to the front by ``1 - hand_turn_ratio``
    of the door's rotation (either hand turn), as the compliant wrist held it while
    opening; the follower then turns it with the door from there.

    The base keeps clear of the part swept along all of the rest, else along only
    ``operate_clear_*`` of it (each in turn; the piece then ends there). Of all these, the
    one reaching furthest is taken; one that reaches ``q_to`` ends the search.
    """
    way = 1.0 if q_to >= q_cur else -1.0
    parts = cfg.operate_clear_rad if model.kind == "revolute" else cfg.operate_clear_m
    clear_ends = [q_to] + [q_cur + way * d for d in parts if d < abs(q_to - q_cur)]
    # the part where it stands is an obstacle of the drive there (the map's box is closed)
    world = CollisionWorld(
        world.boxes,
        np.concatenate([world.points_world, _swept_by_model(model, q_cur, q_cur, prior)]),
        world.margin_m,
    )
    best_plan: tuple[CoverageCandidate, Pose, float] | None = None
    best_gain = 0.0
    hands = [X_off, X_off @ _FLIP] if model.kind == "revolute" else [X_off]
    if model.kind == "revolute" and abs(q_cur - q_closed) > cfg.min_progress_rad:
        # a door left open: the hand may hold the bar turned back towards square to the
        # front, as the compliant wrist held it while opening (``hand_turn_ratio``)
        axis = np.asarray(model.parameters()["axis_direction"], dtype=np.float64)
        axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
        back = Rotation.from_rotvec(-(1.0 - cfg.hand_turn_ratio) * (q_cur - q_closed) * axis)
        X_part_inv = model.forward(q_cur).inverse()
        for X_h in list(hands):
            X_w = model.forward(q_cur) @ X_h
            hands.append(X_part_inv @ Pose(X_w.position, (back * X_w.rotation).as_quat()))
    for X_o in hands:
        qs, targets = _rest_of_path(model, X_o, q_cur, q_to, cfg.hypothesis_step_m)
        X_pre = targets[0] @ Pose(np.array([0.0, 0.0, -cfg.grasp.pregrasp_distance_m]))
        for q_clear in clear_ends:
            if (q_clear - q_cur) * way <= best_gain:
                break  # cannot beat the best piece found
            hyp = PathHypothesis(
                "model", 1.0, tuple(targets), _swept_by_model(model, q_cur, q_clear, prior)
            )
            cand = _choose_base(robot, rmap, [hyp], [X_pre, targets[0]], world, cfg)
            k = -1 if cand is None else round(cand.coverage[0] * len(qs)) - 1
            if cand is None or k < 1:
                continue
            q_end = float(qs[min(k, len(qs) - 1)])
            if (q_end - q_clear) * way > 0:
                q_end = q_clear
            gain = (q_end - q_cur) * way
            _log.info(
                "%s: base covers %.0f %% of the rest from %.3f (clear of it up to %.3f%s)",
                name, 100 * cand.coverage[0], q_cur, q_clear, f", hand {hands.index(X_o)}",
            )  # fmt: skip
            if gain > best_gain + 1e-9:
                best_plan, best_gain = (cand, X_o, q_end), gain
            if abs(q_end - q_to) < 1e-9:
                return best_plan
    return best_plan
