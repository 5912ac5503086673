"""Grasp a handle: pre-grasp, approach along the front normal, contact by force, close, verify."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._motion import Motion

_log = logging.getLogger(__name__)

__all__ = [
    "GraspConfig",
    "GraspResult",
    "grasp_handle",
    "gripper_pose_for_handle",
    "handle_pose_for_gripper",
]

# Columns: the gripper's x, y, z axes in the handle frame (handle x out of the front, y along
# the bar): approach z against the front normal, fingers (y) closing across the bar.
_R_HANDLE_GRIPPER = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def gripper_pose_for_handle(X_world_handle: Pose, *, flip: bool = False) -> Pose:
    """The grasp pose ``X_world_gripper`` for a handle pose.

    The handle frame has ``x`` out of the front and ``y`` along the bar (the convention of
    the map's handle poses). The gripper's z (approach) points into the front, its y
    (fingers) across the bar; ``flip`` turns the hand by 180 degrees about its approach axis
    (the same grasp for a parallel gripper, another arm configuration).
    """
    rot = Rotation.from_matrix(_R_HANDLE_GRIPPER)
    if flip:
        rot = rot * Rotation.from_euler("z", np.pi)
    return X_world_handle @ Pose(np.zeros(3), rot.as_quat())


def handle_pose_for_gripper(X_world_gripper: Pose) -> Pose:
    """The handle frame of a grasping gripper pose (inverse of ``gripper_pose_for_handle``)."""
    rot = Rotation.from_matrix(_R_HANDLE_GRIPPER)
    return X_world_gripper @ Pose(np.zeros(3), rot.inv().as_quat())


@dataclass(frozen=True, slots=True)
class GraspConfig:
    """Thresholds of the grasp skill.

    Attributes
    ----------
    pregrasp_distance_m : the pre-grasp pose lies this far in front of the handle.
    approach_speed_m_s : speed of the approach along the front normal.
    search_depth_m : how far beyond the expected handle the approach may go looking for
        contact (the map's handle pose is off by a few centimetres).
    contact_force_n : a force along the approach axis above this (after removing the
        free-space reading) is contact.
    backoffs_m : after the fingertips touch the front, the gripper backs off by each of
        these in turn and closes, until it holds something (the bar stands off the front by
        an unknown few centimetres).
    grip_force_n : grip force when closing.
    min_aperture_m, max_aperture_m : a closed gripper outside this range holds no handle.
    known_pose : the handle pose is one this gripper grasped before (the map's handle as
        grasped, moved along a learned model): the hand goes straight to the grasp pose
        (stopping at contact) and closes there first; the contact search beyond it runs
        only if that holds nothing. A part that moves easily (an open drawer) is pushed
        away by a searching hand before the contact force builds up.
    seed_turn : of the two hand turns about the approach axis, take the one whose
        pre-grasp posture is nearest ``q_seed`` (the posture from which the base placement
        verified the path), not the one that moves the arm least from pre-grasp to grasp.
    """

    pregrasp_distance_m: float = 0.12
    approach_speed_m_s: float = 0.05
    search_depth_m: float = 0.08
    contact_force_n: float = 5.0
    backoffs_m: tuple[float, ...] = (0.02, 0.035, 0.05)
    grip_force_n: float = 60.0
    min_aperture_m: float = 0.004
    max_aperture_m: float = 0.07
    known_pose: bool = False
    seed_turn: bool = False


@dataclass(frozen=True, slots=True, eq=False)
class GraspResult:
    """Outcome of a grasp attempt.

    Attributes
    ----------
    failure : None on success.
    X_world_grasp : the gripper pose when the grasp closed (the handle pose as grasped).
    aperture_m : fingertip distance after closing.
    contact_depth_m : how far beyond the map's handle pose contact was made (+ = deeper).
    detail : a short human-readable explanation.
    """

    failure: FailureMode | None
    X_world_grasp: Pose | None
    aperture_m: float
    contact_depth_m: float
    detail: str


def _solve(
    motion: Motion,
    X_world: Pose,
    seed: FloatArray | None = None,
    margin_rad: float = 0.1,
    *,
    extra_seeds: int = 4,
    clear_m: float | None = None,
    near_sigma_rad: float = 0.25,
) -> FloatArray | None:
    """IK for a world pose, refusing solutions within ``margin_rad`` of a joint limit.

    The seeds are tried in turn: ``seed``, (only with ``clear_m`` and a ``seed``)
    ``extra_seeds`` perturbations of it by ``near_sigma_rad``, the middle of the limits,
    then (only with ``clear_m``) ``extra_seeds`` random ones from the motion's generator.
    Without ``clear_m`` the first valid solution is returned; with it, the first whose arm
    (every link) clears the perceived world by ``clear_m`` and the robot's body, else the
    clearest. Solutions near the seed come first: the seed is the posture from which the
    base placement verified the rest of the path (an arm flipped to another branch at the
    pre-grasp may be unable to follow it).
    """
    lower, upper = (np.asarray(a, dtype=np.float64) for a in motion.robot.arm_joint_limits())
    seeds: list[FloatArray | None] = [seed] if seed is not None else [None]
    if clear_m is not None and seed is not None:
        s0 = np.asarray(seed, dtype=np.float64)
        seeds.extend(
            np.clip(s0 + motion.rng.normal(0.0, near_sigma_rad, s0.shape), lower, upper)
            for _ in range(extra_seeds)
        )
    seeds.append((lower + upper) / 2)
    if clear_m is not None:
        seeds.extend(motion.rng.uniform(lower, upper) for _ in range(extra_seeds))
    best: tuple[float, FloatArray] | None = None
    for s in seeds:
        q = motion.robot.inverse_kinematics(motion.to_base(X_world), q_seed=s)
        if q is None:
            continue
        q = np.asarray(q, dtype=np.float64)
        if np.any(q < lower + margin_rad) or np.any(q > upper - margin_rad):
            continue
        got = motion.robot.base_pose().as_pose() @ motion.robot.forward_kinematics(q)
        if not got.isclose(X_world, atol_m=0.01, atol_rad=0.05):
            continue
        if clear_m is None:
            return q
        kitchen, body = motion.clearances(q)
        score = min(kitchen - clear_m, body)
        if score >= 0:
            return q
        if best is None or score > best[0]:
            best = (score, q)
    return None if best is None else best[1]


def grasp_handle(
    motion: Motion,
    X_world_handle: Pose,
    config: GraspConfig | None = None,
    *,
    q_seed: FloatArray | None = None,
) -> GraspResult:
    """Grasp the handle at ``X_world_handle`` (map estimate). Leaves the gripper closed on it.

    ``q_seed`` (e.g. the joint solution found when placing the base) seeds the pre-grasp
    IK. On failure the arm is left where it stopped; the caller brings it to the safe state.
    """
    cfg = config or GraspConfig()
    robot = motion.robot
    robot.open_gripper()
    motion.released()
    options: list[tuple[Pose, FloatArray, float]] = []
    for flip in (False, True):
        X_grasp = gripper_pose_for_handle(X_world_handle, flip=flip)
        X_pre = X_grasp @ Pose(np.array([0.0, 0.0, -cfg.pregrasp_distance_m]))
        q_pre = _solve(motion, X_pre, q_seed, clear_m=motion.world.margin_m)
        if q_pre is None:
            continue
        q_in = _solve(motion, X_grasp, q_pre)
        if q_in is None:
            continue
        # the hand's turn that moves the arm least from pre-grasp to grasp; for a known
        # handle the one nearest the placement's posture (the path was verified from it:
        # the other turns the wrist by half a turn, towards its limit along a door's path)
        cost = float(np.max(np.abs(q_in - q_pre)))
        if cfg.seed_turn and q_seed is not None:
            cost = float(np.max(np.abs(q_pre - np.asarray(q_seed, dtype=np.float64))))
        options.append((X_grasp, q_pre, cost))
    if not options:
        return GraspResult(
            FailureMode.IK_FAILURE,
            None,
            robot.gripper_width(),
            0.0,
            "no IK solution for the pre-grasp and grasp poses",
        )
    # the cheaper hand turn first; the other if the arm finds no path to its pre-grasp
    options.sort(key=lambda o: o[2])
    chosen = next((o for o in options if motion.move_joints(o[1])), None)
    if chosen is None:
        return GraspResult(
            FailureMode.IK_FAILURE,
            None,
            robot.gripper_width(),
            0.0,
            "no collision-free path to the pre-grasp pose",
        )
    X_grasp = chosen[0]
    motion.hold(motion.config.settle_s)
    f0 = np.asarray(robot.wrist_wrench().force).copy()

    def contact() -> bool:
        f = np.asarray(robot.wrist_wrench().force) - f0
        # the environment pushes the gripper back along its -z when it touches something
        return bool(-f[2] > cfg.contact_force_n or np.linalg.norm(f) > 2 * cfg.contact_force_n)

    touched = False
    reached = True
    if cfg.known_pose:
        # straight to where the handle was grasped before, and close there
        reached, touched = motion.move_straight(
            X_grasp, speed_m_s=cfg.approach_speed_m_s, stop=contact
        )
        robot.close_gripper(force_n=cfg.grip_force_n)
        width = robot.gripper_width()
        if cfg.min_aperture_m <= width <= cfg.max_aperture_m:
            motion.controller.reset()
            motion.grasped()
            X_now = motion.X_world_gripper()
            depth = float((X_grasp.inverse() @ X_now).position[2])
            return GraspResult(None, X_now, width, depth, "grasped where it was grasped before")
        robot.open_gripper()
    if not touched:
        X_deep = X_grasp @ Pose(np.array([0.0, 0.0, cfg.search_depth_m]))
        reached, touched = motion.move_straight(
            X_deep, speed_m_s=cfg.approach_speed_m_s, stop=contact
        )
    if not touched and not reached:
        # the straight approach left the arm's reach (or was held up) before any contact
        err = float(np.linalg.norm(motion.X_world_gripper().position - X_grasp.position))
        _log.info("grasp approach ended %.3f m from the grasp pose without contact", err)
        return GraspResult(
            FailureMode.IK_FAILURE,
            None,
            robot.gripper_width(),
            0.0,
            f"the approach ended {err:.3f} m from the expected handle without contact",
        )
    if not touched:
        return GraspResult(
            FailureMode.HANDLE_NOT_FOUND,
            None,
            robot.gripper_width(),
            0.0,
            f"no contact within {cfg.search_depth_m} m beyond the expected handle",
        )
    X_touch = motion.X_world_gripper()
    depth = float((X_grasp.inverse() @ X_touch).position[2])
    width = robot.gripper_width()
    for backoff in cfg.backoffs_m:
        robot.open_gripper()
        motion.move_straight(X_touch @ Pose(np.array([0.0, 0.0, -backoff])), speed_m_s=0.05)
        robot.close_gripper(force_n=cfg.grip_force_n)
        width = robot.gripper_width()
        if cfg.min_aperture_m <= width <= cfg.max_aperture_m:
            motion.controller.reset()
            motion.grasped()
            return GraspResult(None, motion.X_world_gripper(), width, depth - backoff, "grasped")
    return GraspResult(
        FailureMode.GRASP_FAILED,
        None,
        width,
        depth,
        f"aperture {width:.4f} m outside [{cfg.min_aperture_m}, {cfg.max_aperture_m}] "
        f"at every backoff {list(cfg.backoffs_m)}",
    )
