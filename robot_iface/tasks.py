"""Tasks: the skills composed with the semantic map.

``explore(map, robot, object)`` learns an object the map does not know how to open;
``open(map, robot, object, to=...)`` and ``close(map, robot, object)`` operate a known one
from its stored model alone. Each reads what it needs from the map, runs the skills on the
``Robot`` protocol, and writes everything it learned and every attempt (``am:Episode``) to
the map in one transaction. Each returns a ``TaskResult`` holding the task's episode.
"""

from __future__ import annotations

import itertools
import uuid
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from articulation import ArticulationModel, FloatArray, Pose, PrismaticModel, RevoluteModel
from articulation.errors import DegenerateDataError, InvalidInputError, NotFoundError
from knowledge import (
    ArticulatedObjectRecord,
    DoorFeaturesRecord,
    EpisodeRecord,
    FitQuality,
    HandleRecord,
    ModelRecord,
    PartRecord,
    PrismaticParameters,
    Record,
    RevoluteParameters,
    SemanticMap,
)
from mapping import (
    FrontPlane,
    HandleDetection,
    LinkSphere,
    ReconstructedPart,
    estimate_opening,
    link_shape_filter,
    load_part,
    mesh_part,
    reconstruct_part,
    save_part,
)
from robot_iface.robot import RGBDFrame, Robot
from robot_iface.skills import (
    ArmGeometry,
    Box,
    CollisionWorld,
    ReachabilityConfig,
    ReachabilityMap,
    load_or_build_reachability_map,
    scan_points,
)
from robot_iface.skills._episode import (
    EpisodeConfig,
    ExploreOutcome,
    ObjectPrior,
    PhaseResult,
    explore_object,
    handle_pose_from_gripper,
    operate_known_object,
)
from robot_iface.skills._failure import SkillOutcome
from robot_iface.skills._geometry import PART_SUFFIX
from robot_iface.skills._grasp import gripper_pose_for_handle
from robot_iface.skills._replay import Observation, ObservationHook
from robot_iface.skills._scan import HandleView, look_for_handle
from robot_iface.viz import Recorder, entity_name

__all__ = [
    "TaskConfig",
    "TaskResult",
    "close",
    "detect_handle",
    "explore",
    "left_open",
    "open",
]

_DOOR_KINDS = ("cabinet_door", "refrigerator", "dishwasher", "oven", "room_door")

#: Thickness of a door leaf in the collision world, metres.
LEAF_THICKNESS_M = 0.025


@dataclass(frozen=True, slots=True)
class TaskConfig:
    """Parameters of the tasks.

    Attributes
    ----------
    episode : the skills' parameters.
    reachability : the reachability map's grid (cached on disk, see ``cache_dir``).
    cache_dir : where the reachability map is cached (default: the user cache directory).
    scan : look around with the head camera for obstacles before acting.
    seed : seeds the planners and the articulation estimator.
    parts_dir : re-opens from the map record the head camera's point cloud along the way,
        reconstruct the moving part (``mapping.reconstruct_part``) and write it here (PLY)
        and to the map (``am:ReconstructedPart``) with the episode; None: no reconstruction.
    part_every_steps : a cloud is recorded at every this many replay steps.
    attempts : an open or close from the map that ends at a workspace limit or without an
        IK solution is tried again from where the part was left (a fresh scan, base
        placement and grasp), up to this many attempts in all, while it makes progress.
    """

    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    cache_dir: Path | None = None
    scan: bool = True
    seed: int = 0
    parts_dir: Path | None = None
    part_every_steps: int = 2
    attempts: int = 2


@dataclass(frozen=True, slots=True, eq=False)
class TaskResult:
    """What a task did.

    Attributes
    ----------
    episode : the task's own episode (explore, open or close), as written to the map.
    episodes : every episode written (explore also writes close / open / close episodes of
        its later phases).
    model : the model written (explore) or followed (open / close); None if none.
    phases : the skill phases, in order.
    from_memory : True if the task used a stored model without learning.
    reachable : False if no base pose reached the handle.
    trajectory : (N, 7) observed gripper trajectory while learning (world frame).
    disagrees : True if execution disagreed with the stored model.
    relearned : True if the stored model disagreed with execution and the object was
        explored again (learning controller); the new model is current, the old one history.
    part : the reconstructed moving part written with the episode, if any.
    """

    episode: EpisodeRecord
    episodes: tuple[EpisodeRecord, ...]
    model: ModelRecord | None
    phases: tuple[PhaseResult, ...]
    from_memory: bool
    reachable: bool
    trajectory: FloatArray = field(default_factory=lambda: np.zeros((0, 7)))
    disagrees: bool = False
    relearned: bool = False
    part: PartRecord | None = None

    @property
    def succeeded(self) -> bool:
        """True if the task's own episode succeeded."""
        return self.episode.outcome == "succeeded"


# map access --------------------------------------------------------------------------------------


def _object_prior(smap: SemanticMap, obj: str) -> tuple[ObjectPrior, HandleRecord]:
    rec = smap.get_object(obj)
    handle = smap.handle_of(obj)
    if rec.pose is None or rec.size is None or handle.pose is None:
        raise InvalidInputError(
            f"object {obj} needs a front pose, a size and a handle pose in the map to be operated"
        )
    w, h, d = (float(v) for v in rec.size)
    return ObjectPrior(obj, rec.kind, rec.pose, (w, h, d), handle.pose), handle


def _part_box(kind: str, X_world_front: Pose, size: tuple[float, float, float]) -> Box:
    """The moving part of an object when closed: the drawer's whole body, or the leaf."""
    w, h, d = size
    depth = d if kind == "drawer" else min(LEAF_THICKNESS_M, d)
    centre = X_world_front @ Pose(np.array([-depth / 2, 0.0, 0.0]))
    return Box(centre, np.array([depth / 2, w / 2, h / 2]))


def part_pose(model: ArticulationModel, q_closed: float, q: float, X_closed: Pose) -> Pose:
    """Where a part (a box at ``X_closed`` when closed) is at configuration ``q``."""
    return model.forward(q) @ model.forward(q_closed).inverse() @ X_closed


def _world(
    smap: SemanticMap,
    robot: Robot,
    cfg: TaskConfig,
    *,
    objects: list[ArticulatedObjectRecord] | None = None,
) -> CollisionWorld:
    """The kitchen as the robot perceives it: the map's boxes, every object's moving part
    where the map says it was left (from its current model and last episode), and
    (optionally) a head scan.

    Each object is a static box (its body, named by its IRI) and a moving part (named
    ``iri + PART_SUFFIX``: a drawer's body, a door's leaf) that the motions move with the
    hand and leave where the hand lets go.
    """
    boxes = []
    for rec in objects if objects is not None else smap.list_objects():
        if rec.pose is None or rec.size is None:
            continue
        w, h, d = (float(v) for v in rec.size)
        centre = rec.pose @ Pose(np.array([-d / 2, 0.0, 0.0]))
        boxes.append(Box(centre, np.array([d / 2, w / 2, h / 2]), name=rec.iri))
        part = _part_box(rec.kind, rec.pose, (w, h, d))
        X_part = part.X_world_box
        model_rec = smap.current_model(rec.iri)
        if model_rec is not None and model_rec.range is not None:
            try:
                q = _current(smap, rec.iri, model_rec)
                X_part = part_pose(record_to_model(model_rec), model_rec.range[0], q, X_part)
            except InvalidInputError:
                pass  # a model the motions cannot use: the part stays where the map has it
        boxes.append(Box(X_part, part.half_extents, name=rec.iri + PART_SUFFIX))
    points = scan_points(robot) if cfg.scan else np.zeros((0, 3))
    return CollisionWorld(boxes, points)


def _rmap(robot: Robot, cfg: TaskConfig) -> ReachabilityMap:
    return load_or_build_reachability_map(robot, cfg.reachability, cache_dir=cfg.cache_dir)


def _iri(obj: str, what: str) -> str:
    return f"{obj}/{what}/{uuid.uuid4().hex[:12]}"


def _now() -> datetime:
    return datetime.now(UTC)


def model_to_record(model: ArticulationModel, iri: str, obj: str, **kw: object) -> ModelRecord:
    """A canonical ``ModelRecord`` (q = 0 closed, growing while opening) of a model."""
    params: PrismaticParameters | RevoluteParameters
    if isinstance(model, PrismaticModel):
        params = PrismaticParameters(model.origin, model.direction, model.rotation)
    elif isinstance(model, RevoluteModel):
        params = RevoluteParameters(
            model.axis_point,
            model.axis_direction,
            model.radius,
            model.rotation_offset,
            model.reference_direction,
        )
    else:
        raise InvalidInputError(f"only prismatic and revolute models are stored (got {model.kind})")
    return ModelRecord(iri, obj, model.kind, params, **kw)  # type: ignore[arg-type]


def record_to_model(rec: ModelRecord) -> ArticulationModel:
    """The articulation model of a stored ``ModelRecord``."""
    p = rec.parameters
    if isinstance(p, PrismaticParameters):
        return PrismaticModel(p.origin, p.direction, p.rotation, has_orientation=False)
    if isinstance(p, RevoluteParameters):
        return RevoluteModel(
            p.axis_point,
            p.axis_direction,
            p.radius,
            p.reference_direction,
            p.grasp_rotation,
            has_orientation=False,
        )
    raise InvalidInputError(f"model {rec.iri} has no prismatic or revolute parameters")


def canonical_model(
    model: ArticulationModel, q_closed: float, q_open: float
) -> tuple[ArticulationModel, float]:
    """The same mechanism re-parametrised so q = 0 is closed and q grows while opening.

    Returns the model and the opening ``q_open`` in the new parametrisation (>= 0).
    """
    sign = 1.0 if q_open >= q_closed else -1.0
    if isinstance(model, PrismaticModel):
        origin = model.forward(q_closed).position
        out: ArticulationModel = PrismaticModel(
            origin, sign * model.direction, model.rotation, model.noise, has_orientation=False
        )
    elif isinstance(model, RevoluteModel):
        closed = model.forward(q_closed).position
        axis = sign * model.axis_direction
        radial = closed - model.axis_point
        radial = radial - axis * float(np.dot(radial, axis))
        out = RevoluteModel(
            model.axis_point, axis, model.radius, radial, noise=model.noise, has_orientation=False
        )
    else:
        raise InvalidInputError(f"a {model.kind} model has no opening direction")
    return out, abs(q_open - q_closed)


def _door_features(prior: ObjectPrior, X_world_handle: Pose) -> DoorFeaturesRecord | None:
    if prior.kind not in _DOOR_KINDS:
        return None
    w, h, _ = prior.size
    local = (prior.X_world_front.inverse() @ X_world_handle).position
    return DoorFeaturesRecord(
        prior.object_id,
        door_height=h,
        door_width=w,
        centre_height=float(prior.X_world_front.position[2]),
        handle_offset_y=float(local[1]),
        handle_offset_z=float(local[2]),
    )


def _episode(  # noqa: PLR0917
    obj: str,
    action: str,
    robot: Robot,
    phase: PhaseResult,
    start: datetime,
    end: datetime,
    model: str | None,
    note: str | None = None,
) -> EpisodeRecord:
    ok = phase.outcome is SkillOutcome.SUCCEEDED
    return EpisodeRecord(
        _iri(obj, "episode"),
        obj,
        action,  # type: ignore[arg-type]
        robot.robot_id,
        start,
        end,
        "succeeded" if ok else "failed",
        None if ok or phase.failure is None else phase.failure.value,  # type: ignore[arg-type]
        phase.q_reached,
        model,
        note or phase.detail or None,
    )


# tasks ------------------------------------------------------------------------------------------


def explore(
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    *,
    config: TaskConfig | None = None,
    on_observation: ObservationHook | None = None,
    recorder: Recorder | None = None,
) -> TaskResult:
    """Explore ``obj``: grasp, open while learning, close, re-open in joint space, close.

    Writes in one transaction: the handle pose as grasped, the learned model (``learned``,
    canonical: q = 0 closed) with its range, door features (doors), and one episode per
    phase (explore, close, open, close), or the explore episode with its failure mode.
    With a ``recorder`` (``robot_iface.viz``), the handle as grasped goes to
    ``detections/handles/{object}`` (see ``log_handles``).
    """
    cfg = config or TaskConfig()
    prior, handle = _object_prior(smap, obj)
    rng = np.random.default_rng(cfg.seed)
    world = _world(smap, robot, cfg)
    rmap = _rmap(robot, cfg)
    wall_start = _now()
    t0 = robot.now()
    out = explore_object(
        robot,
        prior,
        rmap=rmap,
        world=world,
        rng=rng,
        config=cfg.episode,
        on_observation=on_observation,
    )
    if out.X_world_grasp is not None:
        log_handles(recorder, robot, obj, [handle_pose_from_gripper(out.X_world_grasp)])
    return _write_explore(smap, robot, prior, handle, out, wall_start, t0)


def _wall(wall_start: datetime, t0: float, t: float, robot_end: float | None = None) -> datetime:
    """Wall-clock time of robot time ``t`` of a task that started at ``wall_start`` (robot
    time ``t0``) and ends now (robot time ``robot_end``).

    A robot clock may run faster than real time (a simulator): the robot times are then
    compressed into the task's real duration, so no episode is stamped after the task
    ended (the next task's episodes must come later: the last one says where a part was
    left).
    """
    dt = max(0.0, t - t0)
    if robot_end is not None and robot_end > t0:
        wall_span = max(0.0, (_now() - wall_start).total_seconds())
        dt *= min(1.0, wall_span / (robot_end - t0))
    return wall_start + timedelta(seconds=dt)


def _write_explore(  # noqa: PLR0917
    smap: SemanticMap,
    robot: Robot,
    prior: ObjectPrior,
    handle: HandleRecord,
    out: ExploreOutcome,
    wall_start: datetime,
    t0: float,
) -> TaskResult:
    obj = prior.object_id
    records: list[Record] = []
    model_rec: ModelRecord | None = None
    canon: ArticulationModel | None = None
    q_open_c = 0.0
    if (
        out.selection is not None
        and out.q_closed is not None
        and out.q_open is not None
        and out.selection.best.kind != "rigid"
    ):
        canon, q_open_c = canonical_model(out.selection.best, out.q_closed, out.q_open)
        model_rec = model_to_record(
            canon,
            _iri(obj, "model"),
            obj,
            range=(0.0, q_open_c),
            source="learned",
            quality=FitQuality(
                out.selection.confidence, out.selection.inlier_ratio, out.selection.n_poses
            ),
        )
        records.append(model_rec)
    if out.X_world_grasp is not None and out.succeeded:
        X_handle = handle_pose_from_gripper(out.X_world_grasp)
        records.append(
            HandleRecord(
                handle.iri, obj, handle.kind, X_handle, handle.specular, handle.length, handle.frame
            )
        )
        feats = _door_features(prior, X_handle)
        if feats is not None:
            records.append(feats)
    actions = {"explore": "explore", "close": "close", "reopen": "open", "close_again": "close"}
    episodes = []
    robot_end = robot.now()
    model_iri = model_rec.iri if model_rec is not None else None
    for ph in out.phases:
        q = ph.q_reached
        if (
            canon is not None
            and q is not None
            and out.q_closed is not None
            and ph.name != "explore"
        ):
            # phases after learning report the configuration in the canonical parametrisation
            q = abs(q - out.q_closed)
        elif ph.name == "explore" and ph.q_reached is not None and out.q_closed is not None:
            q = abs(ph.q_reached - out.q_closed)
        ph_c = PhaseResult(ph.name, ph.outcome, ph.failure, q, ph.start_s, ph.end_s, ph.detail)
        episodes.append(
            _episode(
                obj,
                actions[ph.name],
                robot,
                ph_c,
                _wall(wall_start, t0, ph.start_s, robot_end),
                _wall(wall_start, t0, ph.end_s, robot_end),
                model_iri,
            )
        )
    records.extend(episodes)
    smap.put(*records, robot=robot.robot_id)
    return TaskResult(
        episodes[0],
        tuple(episodes),
        model_rec,
        tuple(out.phases),
        False,
        out.reachable,
        out.trajectory,
    )


def _last_configuration(smap: SemanticMap, obj: str) -> float | None:
    eps = [e for e in smap.episodes(obj) if e.configuration_reached is not None]
    return eps[-1].configuration_reached if eps else None


def open(
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    *,
    to: float = 1.0,
    absolute: bool = False,
    config: TaskConfig | None = None,
    on_observation: ObservationHook | None = None,
    recorder: Recorder | None = None,
    q_from: float | None = None,
) -> TaskResult:
    """Open ``obj`` from its stored model, in joint space, to ``to``.

    ``to`` is a fraction of the stored range (default: all of it), or with ``absolute`` a
    configuration in metres or radians. Without a stored model the object is explored
    instead. If execution disagrees with the model (force limit, the hand leaving the
    path), the object is explored again and the new model stored (the old one stays as
    history). With a ``recorder``, the handles as grasped and the reconstructed part are
    recorded (``log_handles``, ``log_reconstructed_part``). ``q_from``: where the caller
    saw the part (configuration of the stored model, clipped to its range), instead of where
    the last episode left it (a spring-loaded drawer shuts when released); a part seen at the
    goal (within ``CloseConfig.closed_tolerance_m`` at the handle) is already open: the
    episode is written as succeeded, with no motion.
    """
    cfg = config or TaskConfig()
    rec = smap.current_model(obj)
    if rec is None or rec.range is None or rec.parameters is None:
        return explore(
            smap, robot, obj, config=cfg, on_observation=on_observation, recorder=recorder
        )
    lo, hi = rec.range
    q_to = float(to) if absolute else lo + float(to) * (hi - lo)
    if not (lo - 1e-9 <= q_to <= hi + 1e-9):
        raise InvalidInputError(
            f"the opening must lie within the stored range {rec.range} (got {q_to})"
        )
    # never into the end stop: stay range_end_margin_m (at the handle) short of the end
    speed = max(float(np.linalg.norm(np.asarray(record_to_model(rec).tangent(hi))[:3])), 1e-6)
    q_to = min(q_to, hi - min(cfg.episode.range_end_margin_m / speed, 0.5 * (hi - lo)))
    seen = q_from is not None
    q_from = _current(smap, obj, rec, q_from)
    if seen:
        done = _already_there(smap, robot, obj, rec, q_from, q_to, "open", cfg)
        if done is not None:
            return done
    result = _operate_retrying(
        smap, robot, obj, rec, q_from, q_to, "open", cfg, on_observation, recorder
    )
    if result.succeeded or not result.disagrees:
        return result
    # execution disagrees with the model: back to closed along it if the part moved, then
    # the learning controller; the new model becomes current, the old one stays as history
    episodes = list(result.episodes)
    q_left = result.episode.configuration_reached
    speed = max(float(np.linalg.norm(np.asarray(record_to_model(rec).tangent(lo))[:3])), 1e-6)
    if q_left is not None and abs(q_left - lo) * speed > cfg.episode.close.closed_tolerance_m:
        back = close(smap, robot, obj, config=cfg, recorder=recorder)
        episodes.extend(back.episodes)
    relearned = explore(
        smap, robot, obj, config=cfg, on_observation=on_observation, recorder=recorder
    )
    return TaskResult(
        relearned.episode,
        (*episodes, *relearned.episodes),
        relearned.model,
        (*result.phases, *relearned.phases),
        False,
        relearned.reachable,
        relearned.trajectory,
        disagrees=True,
        relearned=True,
    )


def close(
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    *,
    config: TaskConfig | None = None,
    recorder: Recorder | None = None,
    q_from: float | None = None,
) -> TaskResult:
    """Close ``obj`` along its stored model (joint space), from where it was left (or from
    ``q_from``, where the caller saw it: a part seen closed, within
    ``CloseConfig.closed_tolerance_m`` at the handle, is already closed and the episode is
    written as succeeded, with no motion).

    With a ``recorder``, the handles as grasped are recorded (``log_handles``)."""
    cfg = config or TaskConfig()
    rec = smap.current_model(obj)
    if rec is None or rec.range is None or rec.parameters is None:
        raise NotFoundError(f"object {obj} has no stored model to close along")
    seen = q_from is not None
    q_from = _current(smap, obj, rec, q_from)
    if seen:
        done = _already_there(smap, robot, obj, rec, q_from, rec.range[0], "close", cfg)
        if done is not None:
            return done
    return _operate_retrying(
        smap, robot, obj, rec, q_from, rec.range[0], "close", cfg, None, recorder
    )


def _already_there(  # noqa: PLR0917
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    rec: ModelRecord,
    q_seen: float,
    q_to: float,
    action: str,
    cfg: TaskConfig,
) -> TaskResult | None:
    """A part the caller saw at the goal (within ``CloseConfig.closed_tolerance_m`` at the
    handle, along the stored model): the task is done without any motion; its episode
    (succeeded, the configuration seen) is written. None if the part is not there yet."""
    model = record_to_model(rec)
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_to))[:3])), 1e-6)
    off_m = abs(q_seen - q_to) * speed
    tol_m = cfg.episode.close.closed_tolerance_m
    if off_m > tol_m:
        return None
    state = "closed" if action == "close" else "open"
    detail = (
        f"already {state}: seen at q = {q_seen:.3f}, {100 * off_m:.1f} cm (at the handle) from "
        f"the goal {q_to:.3f}, within {100 * tol_m:.0f} cm; no motion"
    )
    t = robot.now()
    phase = PhaseResult(action, SkillOutcome.SUCCEEDED, None, q_seen, t, t, detail)
    now = _now()
    ep = _episode(obj, action, robot, phase, now, now, rec.iri, f"from the map: {detail}")
    smap.put(ep, robot=robot.robot_id)
    return TaskResult(ep, (ep,), rec, (phase,), True, True)


def left_open(smap: SemanticMap, obj: str, *, config: TaskConfig | None = None) -> float | None:
    """How far open (metres at the handle) the map says ``obj`` was left, if further than
    the closing tolerance (``CloseConfig.closed_tolerance_m``); None if it was left closed
    or the map holds no model of it."""
    cfg = config or TaskConfig()
    rec = smap.current_model(obj)
    if rec is None or rec.range is None or rec.parameters is None:
        return None
    try:
        model = record_to_model(rec)
    except InvalidInputError:
        return None
    q = _current(smap, obj, rec)
    speed = float(np.linalg.norm(np.asarray(model.tangent(rec.range[0]))[:3]))
    out = abs(q - rec.range[0]) * speed
    return out if out > cfg.episode.close.closed_tolerance_m else None


def _current(smap: SemanticMap, obj: str, rec: ModelRecord, seen: float | None = None) -> float:
    """Where the object is: ``seen`` if given, else where the last episode left it; within
    the range."""
    assert rec.range is not None
    if seen is not None and not np.isfinite(seen):
        raise InvalidInputError(f"q_from must be finite (got {seen})")
    q = _last_configuration(smap, obj) if seen is None else float(seen)
    lo, hi = rec.range
    return float(np.clip(q if q is not None else lo, lo, hi))


_RETRY_MODES = ("workspace_limit", "ik_failure")
#: Smallest support score of a reconstructed part by a cloud that counts as seeing it.
MIN_PART_SCORE = 0.3


def locate_part(
    points_world: FloatArray,
    part: ReconstructedPart,
    model: ArticulationModel,
    q_range: tuple[float, float],
    X_world_grasp_closed: Pose,
    *,
    q_closed: float = 0.0,
    min_score: float = MIN_PART_SCORE,
) -> float | None:
    """Where a known part is now (configuration), from one cloud: the reconstructed part
    (grasp frame) placed along the model and scored by the cloud's support
    (``mapping.estimate_opening``); None if no configuration is supported well enough."""
    lo, hi = q_range
    if not hi > lo or len(points_world) == 0:
        return None
    est = estimate_opening(
        points_world,
        part,
        lambda q: part_pose(model, q_closed, q, X_world_grasp_closed),
        (lo, hi),
    )
    return est.q if est.score >= min_score else None


def _relocate(smap: SemanticMap, robot: Robot, obj: str, rec: ModelRecord) -> float | None:
    """The part's configuration from the head camera and its last reconstruction, if any."""
    assert rec.range is not None
    parts = smap.parts_of(obj)
    if not parts:
        return None
    try:
        part = load_part(parts[-1].file.removeprefix("file://"))
    except (OSError, DegenerateDataError, InvalidInputError):
        return None
    prior, _ = _object_prior(smap, obj)
    model = record_to_model(rec)
    lo, hi = rec.range
    X_closed = Pose(model.forward(lo).position, prior.X_world_handle.quaternion)
    X_grasp = gripper_pose_for_handle(X_closed)
    clouds = []
    for q in (lo, 0.5 * (lo + hi), hi):
        robot.point_head(model.forward(q).position)
        clouds.append(robot.capture(low_res=True).point_cloud())
    q_est = locate_part(np.concatenate(clouds), part, model, (lo, hi), X_grasp, q_closed=lo)
    return q_est


def _operate_retrying(  # noqa: PLR0917
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    rec: ModelRecord,
    q_from: float,
    q_to: float,
    action: str,
    cfg: TaskConfig,
    on_observation: ObservationHook | None,
    recorder: Recorder | None = None,
) -> TaskResult:
    """``_operate``, tried again from where the part was left after a workspace limit or an
    IK failure that still made progress (``TaskConfig.attempts``); every attempt's episode
    is written and returned."""
    assert rec.range is not None
    model = record_to_model(rec)
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3])), 1e-6)
    episodes: list[EpisodeRecord] = []
    phases: list[PhaseResult] = []
    q = q_from
    for _attempt in range(max(1, cfg.attempts)):
        result = _operate(smap, robot, obj, rec, q, q_to, action, cfg, on_observation, recorder)
        episodes.extend(result.episodes)
        phases.extend(result.phases)
        q_now = result.episode.configuration_reached
        progressed = q_now is not None and abs(q_now - q) * speed > 0.01
        if result.succeeded or result.disagrees:
            break
        if result.episode.failure_mode == "handle_not_found":
            # the part is not where the map left it (something moved it): look for it
            q_seen = _relocate(smap, robot, obj, rec)
            if q_seen is None or abs(q_seen - q) * speed < 0.03:
                break
            q = q_seen
            continue
        if result.episode.failure_mode not in _RETRY_MODES or not progressed:
            break
        q = _current(smap, obj, rec)
    return TaskResult(
        result.episode,
        tuple(episodes),
        rec,
        tuple(phases),
        True,
        result.reachable,
        disagrees=result.disagrees,
        part=result.part,
    )


def _known_grasp(config: EpisodeConfig, model: ArticulationModel) -> EpisodeConfig:
    """The skills' parameters for an object operated from the map: along a door's path
    the hand turns as the base placement verified it (``GraspConfig.seed_turn``; the other
    turn runs the wrist into its limit). A drawer's hand does not turn along its path:
    either turn follows it, the one moving the arm least is kept."""
    if model.kind != "revolute":
        return config
    return replace(config, grasp=replace(config.grasp, seed_turn=True))


def _operate(  # noqa: PLR0917
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    rec: ModelRecord,
    q_from: float,
    q_to: float,
    action: str,
    cfg: TaskConfig,
    on_observation: ObservationHook | None,
    recorder: Recorder | None = None,
) -> TaskResult:
    prior, _ = _object_prior(smap, obj)
    model = record_to_model(rec)
    assert rec.range is not None
    # the handle is where the model's path starts (the grasp that learned it); the map's
    # handle pose gives the orientation (it is the prior's when the exploration failed)
    X_closed = Pose(model.forward(rec.range[0]).position, prior.X_world_handle.quaternion)
    prior = replace(prior, X_world_handle=X_closed)
    rng = np.random.default_rng(cfg.seed)
    world = _world(smap, robot, cfg)
    rmap = _rmap(robot, cfg)
    grasps = _GraspsSeen(on_observation)
    parts = (
        _PartRecorder(robot, cfg.part_every_steps, grasps)
        if cfg.parts_dir is not None and action == "open"
        else None
    )
    wall_start = _now()
    t0 = robot.now()
    out = operate_known_object(
        robot,
        model,
        prior=prior,
        q_closed=rec.range[0],
        q_from=q_from,
        q_to=q_to,
        rmap=rmap,
        world=world,
        rng=rng,
        config=_known_grasp(cfg.episode, model),
        on_observation=parts if parts is not None else grasps,
        name=action,
    )
    note = f"from the map: model {rec.iri} followed in joint space, no learning; {out.phase.detail}"
    part: PartRecord | None = None
    log_handles(recorder, robot, obj, grasps.handles)
    if parts is not None and cfg.parts_dir is not None:
        part, why = parts.part(obj, cfg.parts_dir)
        note += f"; part: {why}"
        if parts.reconstructed is not None and parts.poses:
            log_reconstructed_part(
                recorder, robot, smap.get_object(obj), parts.reconstructed, parts.poses[-1]
            )
    ep = _episode(
        obj,
        action,
        robot,
        out.phase,
        _wall(wall_start, t0, out.phase.start_s, robot.now()),
        _wall(wall_start, t0, out.phase.end_s, robot.now()),
        rec.iri,
        note,
    )
    smap.put(ep, *([part] if part is not None else []), robot=robot.robot_id)
    return TaskResult(
        ep,
        (ep,),
        rec,
        (out.phase,),
        True,
        out.reachable,
        disagrees=out.disagrees,
        part=part,
    )


class _PartRecorder:
    """Observation hook of a re-open: records the head camera's cloud, the gripper pose and
    the arm's link spheres (the self filter) every few steps, then reconstructs the part.

    The part moves rigidly with the gripper only while one grasp holds it: a re-open that
    re-places the base grasps again (the replay's step index starts over), so the clouds
    are kept per grasp and the part is reconstructed from the grasp with the most clouds.
    The part's points are in that grasp's gripper frame (the part frame); the record says
    where it was (``PartRecord.pose``: the gripper pose at the grasp's first cloud) at which
    configuration of the followed model (``configuration``; ``model`` if given).
    """

    def __init__(self, robot: Robot, every: int, inner: ObservationHook | None) -> None:
        self.robot = robot
        self.every = max(1, every)
        self.inner = inner
        self.geometry = ArmGeometry.for_robot(robot)
        self.clouds: list[FloatArray] = []
        self.poses: list[Pose] = []
        #: the model configuration at each cloud (metres or radians)
        self.configurations: list[float] = []
        self.shapes: list[list[LinkSphere]] = []
        #: index into ``clouds`` where each grasp's clouds begin
        self.grasp_starts: list[int] = []
        self._last_index: int | None = None
        #: the part reconstructed by ``part`` (grasp frame), if any
        self.reconstructed: ReconstructedPart | None = None
        #: where the part frame is at the last cloud of that grasp (world frame), if any
        self.X_world_part_last: Pose | None = None

    def __call__(self, obs: Observation) -> None:
        if self.inner is not None:
            self.inner(obs)
        if self._last_index is None or obs.index < self._last_index:
            self.grasp_starts.append(len(self.clouds))
        self._last_index = obs.index
        if obs.index % self.every:
            return
        self.robot.point_head(obs.X_world_gripper.position)
        cloud = self.robot.capture(low_res=True).point_cloud()
        X_wb = self.robot.base_pose().as_pose()
        shapes = []
        if self.geometry is not None:
            sph = np.array(self.geometry.spheres_base(obs.joints.positions))
            centres = X_wb.transform_points(sph[:, :3])
            shapes = [LinkSphere(c, float(r)) for c, r in zip(centres, sph[:, 3], strict=True)]
        self.clouds.append(cloud)
        self.poses.append(obs.X_world_gripper)
        self.configurations.append(float(obs.configuration))
        self.shapes.append(shapes)

    def part(
        self, obj: str, directory: Path, *, model: str | None = None
    ) -> tuple[PartRecord | None, str]:
        """The reconstructed part (files written under ``directory``) and what happened;
        ``model``: IRI of the model the re-open followed (``PartRecord.model``)."""
        bounds = [*self.grasp_starts, len(self.clouds)]
        spans = list(itertools.pairwise(bounds)) or [(0, 0)]
        a, b = max(spans, key=lambda ab: ab[1] - ab[0])
        if b - a < 2:
            return None, f"not reconstructed ({b - a} clouds recorded in one grasp)"
        try:
            rec = reconstruct_part(
                self.clouds[a:b], self.poses[a:b], self_filter=link_shape_filter(self.shapes[a:b])
            )
        except (DegenerateDataError, InvalidInputError) as exc:
            return None, f"not reconstructed ({exc})"
        self.reconstructed = rec.part
        self.X_world_part_last = self.poses[b - 1]
        part_iri = _iri(obj, "part")
        stem = f"{obj.rsplit('/', 1)[-1]}-{part_iri.rsplit('/', 1)[-1]}"
        files = save_part(rec.part, directory, stem)
        part = rec.part
        record = PartRecord(
            part_iri,
            obj,
            files.cloud_path.resolve().as_uri(),
            "sha256:" + files.cloud_sha256,
            part.point_count,
            part.bbox_min,
            part.bbox_max,
            # the points are in the gripper frame of this grasp (reconstruct_part without an
            # object frame): where that frame was at the grasp's first cloud
            pose=self.poses[a],
            configuration=self.configurations[a],
            model=model,
            mesh_file=files.mesh_path.resolve().as_uri(),
            mesh_checksum="sha256:" + files.mesh_sha256,
        )
        grasps = f" of the longest of {len(spans)} grasps" if len(spans) > 1 else ""
        return record, f"{part.point_count} points from {b - a} clouds{grasps}"


class _GraspsSeen:
    """Observation hook: notes the handle where each replay segment starts (the hand has
    just grasped it there), then passes the observation on."""

    def __init__(self, inner: ObservationHook | None) -> None:
        self.inner = inner
        self.handles: list[Pose] = []

    def __call__(self, obs: Observation) -> None:
        if obs.index == 0:
            self.handles.append(handle_pose_from_gripper(obs.X_world_gripper))
        if self.inner is not None:
            self.inner(obs)


# recording ---------------------------------------------------------------------------------------


def handles_path(obj: str) -> str:
    """Entity path of the handles a task detected on ``obj`` (where its grasps closed)."""
    return f"detections/handles/{entity_name(obj)}"


def log_handles(recorder: Recorder | None, robot: Robot, obj: str, poses: list[Pose]) -> None:
    """Record the handle poses a task detected by grasping (world frame, the handle frame:
    x out of the front, y along the bar) at ``handles_path(obj)``, at the robot's time."""
    if recorder is None or not recorder.enabled or not poses:
        return
    recorder.set_time(robot.now())
    recorder.log_detections(poses, path=handles_path(obj))


def detect_handle(
    smap: SemanticMap,
    robot: Robot,
    obj: str,
    *,
    recorder: Recorder | None = None,
    seed: int = 0,
    look_again: bool = True,
) -> HandleView:
    """Look for ``obj``'s handle with the combined detector; record what it found.

    The head looks at the map's handle; the detector (``mapping.detect_handles``) runs on
    the frame against the object's front from the map, re-fitted to the frame's points
    (``robot_iface.eval._fronts.refine_front``); without a detection within 0.15 m of the
    map's handle the robot looks again (``look_for_handle``: torso lowered, base backed
    off, both put back). With a ``recorder``, every candidate (pose arrow, kind, score,
    specular or not), the chosen one and the fronts used go to
    ``map/{kitchen}/{object}/detected/...`` (``Recorder.log_handle_candidates``) at the
    robot's time. The map is not changed.

    Returns
    -------
    HandleView : the frame, the detections, the chosen one (or None) and the view used.
    """
    from mapping import detect_handles
    from robot_iface.eval._fronts import refine_front

    rec = smap.get_object(obj)
    handle = smap.handle_of(obj)
    if handle.pose is None or rec.pose is None or rec.size is None:
        raise InvalidInputError(
            f"object {obj} needs a front pose, a size and a handle pose in the map to look "
            "for its handle"
        )
    X_front, size = rec.pose, [float(v) for v in rec.size]
    used: dict[int, FrontPlane] = {}  # the front of each frame

    def detect(frame: RGBDFrame) -> list[HandleDetection]:
        front = refine_front(X_front, size, frame.point_cloud())
        used[id(frame)] = front
        return detect_handles(
            frame.depth_m,
            frame.rgb,
            frame.intrinsics.matrix(),
            frame.X_world_camera,
            [front],
            rng=np.random.default_rng([seed, 3]),
        )

    view = look_for_handle(
        robot, handle.pose.position, detect, back_off_m=0.3 if look_again else 0.0
    )
    if recorder is not None and recorder.enabled:
        recorder.set_time(robot.now())
        front = used.get(id(view.frame))
        recorder.log_handle_candidates(
            rec.iri, rec.kitchen, view.detections, [front] if front else [], chosen=view.chosen
        )
    return view


def log_reconstructed_part(
    recorder: Recorder | None,
    robot: Robot,
    rec: ArticulatedObjectRecord,
    part: ReconstructedPart,
    X_world_grasp: Pose,
) -> None:
    """Record a reconstructed part where it is now (its grasp frame at ``X_world_grasp``):
    the points at ``map/{kitchen}/{object}/part`` and, when one can be built, its mesh at
    ``.../part/mesh`` (``Recorder.log_part``)."""
    if recorder is None or not recorder.enabled:
        return
    points = X_world_grasp.transform_points(np.asarray(part.points_object))
    mesh: tuple[FloatArray, FloatArray] | None = None
    try:
        vertices, triangles = mesh_part(part)
        if len(triangles):
            mesh = (X_world_grasp.transform_points(vertices), np.asarray(triangles, float))
    except (DegenerateDataError, InvalidInputError, RuntimeError):
        mesh = None
    recorder.set_time(robot.now())
    recorder.log_part(rec.iri, rec.kitchen, points, mesh=mesh)
