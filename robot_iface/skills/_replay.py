"""Re-open (or close) along a known model in joint space, with an observation hook."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import ArticulationModel, FloatArray, Pose
from robot_iface.control import JointTrajectoryFollower, PidConfig
from robot_iface.robot import JointState, Robot
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._grasp import GraspConfig, grasp_handle, handle_pose_for_gripper
from robot_iface.skills._motion import Motion

__all__ = [
    "Observation",
    "ReplayConfig",
    "ReplayResult",
    "follow_model",
    "local_ik",
    "model_waypoints",
]


@dataclass(frozen=True, slots=True, eq=False)
class Observation:
    """What the observation hook receives at each step of a replay.

    Attributes
    ----------
    index : step number (0 = first sample).
    configuration : the model configuration of this step (metres or radians).
    joints : the arm's joint state at this step.
    X_world_gripper : the gripper pose from forward kinematics, world frame.
    stamp_s : robot time.
    """

    index: int
    configuration: float
    joints: JointState
    X_world_gripper: Pose
    stamp_s: float


ObservationHook = Callable[[Observation], None]


@dataclass(frozen=True, slots=True)
class ReplayConfig:
    """Parameters of the joint-space replay.

    Attributes
    ----------
    step_m : sampling step along the model at the handle (revolute: converted by radius).
    max_joint_jump_rad : consecutive IK solutions further apart than this are an IK branch
        flip: the replay is refused before moving.
    force_limit_n : a wrist force above this ...
    force_time_s : ... for this long stops the replay (too heavy / the model disagrees);
        within ``reach_tolerance_m`` of the goal it is the end stop there (reached).
    slip_aperture_m : a gripper closing below this has lost the handle.
    disagreement_m : the hand further than this from the model's path (after the grasp
        offset) means execution disagrees with the model: the replay stops at once
        (``blocked``, ``disagrees``) so the caller can fall back to learning.
    reach_tolerance_m : the replay has reached its goal when the handle is within this of
        it along the model (the arm need not settle exactly: the part holds it).
    end_stop_m : a follower that times out with the handle within this of the goal and
        not moving has met the part's end stop there: reached (the detail says how short).
    max_regrasps : after the gripper loses the handle, it grasps again where the model
        says the handle is and goes on, this many times.
    pid : the follower's gains.
    """

    step_m: float = 0.02
    max_joint_jump_rad: float = 0.5
    force_limit_n: float = 45.0
    force_time_s: float = 0.3
    slip_aperture_m: float = 0.003
    disagreement_m: float = 0.04
    reach_tolerance_m: float = 0.02
    end_stop_m: float = 0.05
    max_regrasps: int = 1
    pid: PidConfig = field(
        default_factory=lambda: PidConfig(max_velocity_rad_s=0.3, settle_timeout_s=1.5)
    )


@dataclass(frozen=True, slots=True, eq=False)
class ReplayResult:
    """Outcome of a replay: failure (None = reached), configuration reached, samples done."""

    failure: FailureMode | None
    q_reached: float
    steps_done: int
    steps_total: int
    disagrees: bool
    max_force_n: float
    detail: str


def model_waypoints(
    motion: Motion,
    model: ArticulationModel,
    q_from: float,
    q_to: float,
    *,
    X_offset: Pose | None = None,
    step_m: float = 0.02,
    max_joint_jump_rad: float = 0.5,
) -> tuple[FloatArray, FloatArray] | None:
    """Joint waypoints (M, n) that track ``model`` from ``q_from`` to ``q_to``, and the (M,)
    configurations; None if IK fails at some sample or jumps branches."""
    speed_per_q = max(float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3])), 1e-6)
    step_q = step_m / speed_per_q
    n = max(2, int(np.ceil(abs(q_to - q_from) / step_q)) + 1)
    qs = np.linspace(q_from, q_to, n)
    offset = X_offset or Pose.identity()
    seed = np.asarray(motion.robot.arm_state().positions, dtype=np.float64)
    out = []
    for q in qs:
        X_base = motion.to_base(model.forward(float(q)) @ offset)
        sol = motion.robot.inverse_kinematics(X_base, q_seed=seed)
        if sol is None or float(np.max(np.abs(np.asarray(sol) - seed))) > max_joint_jump_rad:
            # the robot's IK found nothing near the last sample (or another branch): track
            # the pose locally from the last solution, as the arm moves along the path
            sol = local_ik(motion.robot, X_base, seed)
            if sol is None or float(np.max(np.abs(sol - seed))) > max_joint_jump_rad:
                return None
        sol = np.asarray(sol, dtype=np.float64)
        out.append(sol)
        seed = sol
    return np.array(out), qs


def local_ik(
    robot: Robot,
    X_base_gripper: Pose,
    q_seed: FloatArray,
    *,
    iterations: int = 30,
    tol_m: float = 0.002,
    tol_rad: float = 0.02,
    margin_rad: float = 0.05,
) -> FloatArray | None:
    """Joints reaching ``X_base_gripper`` (base frame) near ``q_seed``, or None.

    Damped least squares on a numerical Jacobian of the robot's forward kinematics,
    started at ``q_seed`` and kept ``margin_rad`` inside the joint limits: no branch flip.
    Reached within ``tol_m`` and ``tol_rad``.
    """
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    lo, hi = lower + margin_rad, upper - margin_rad
    q = np.clip(np.asarray(q_seed, dtype=np.float64), lo, hi)
    n = len(q)
    eps = 1e-4
    w_rot = 0.3  # metres per radian when weighing orientation against position errors
    R_t = X_base_gripper.rotation
    for _ in range(iterations):
        X = robot.forward_kinematics(q)
        e_p = X_base_gripper.position - X.position
        e_r = (R_t * X.rotation.inv()).as_rotvec()
        if float(np.linalg.norm(e_p)) < tol_m and float(np.linalg.norm(e_r)) < tol_rad:
            return q
        J = np.zeros((6, n))
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = eps
            Xj = robot.forward_kinematics(q + dq)
            J[:3, j] = (Xj.position - X.position) / eps
            J[3:, j] = w_rot * (Xj.rotation * X.rotation.inv()).as_rotvec() / eps
        e = np.concatenate([e_p, w_rot * e_r])
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
        big = float(np.max(np.abs(step)))
        if big > 0.2:
            step *= 0.2 / big
        q = np.clip(q + step, lo, hi)
    return None


def _path_deviation(model: ArticulationModel, X_offset: Pose, X_world_gripper: Pose) -> float:
    """Distance (metres) of the hand from the model's path, after the grasp offset."""
    X_model = X_world_gripper @ X_offset.inverse()
    q = float(model.inverse(X_model.as_array()))
    return float(np.linalg.norm(X_model.position - model.forward(q).position))


def follow_model(
    motion: Motion,
    model: ArticulationModel,
    *,
    q_to: float,
    on_observation: ObservationHook | None = None,
    config: ReplayConfig | None = None,
) -> ReplayResult:
    """Move the grasped handle along ``model`` to ``q_to`` with the joint-space PID follower.

    The grasp offset (current gripper pose against the model pose at the current
    configuration) is kept, so a grasp a little off the learned one still tracks the path.
    The replay has reached ``q_to`` when the handle is within ``reach_tolerance_m`` of it
    (or stopped at an end stop within ``end_stop_m``); it stops at once when the hand
    leaves the model's path by ``disagreement_m`` (``disagrees``); after a slip it grasps
    the handle again where the model puts it (``max_regrasps``) and goes on.
    """
    cfg = config or ReplayConfig()
    robot = motion.robot
    motion.part_follows(model)
    X = motion.X_world_gripper()
    q_from = float(model.inverse(X.as_array()))
    X_offset = model.forward(q_from).inverse() @ X
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3])), 1e-6)
    max_force = 0.0
    steps_done = 0
    steps_total = 0
    regrasps = 0
    q_start = q_from
    index0 = 0
    while True:
        seg = _follow_segment(
            motion, model, q_start, q_to, X_offset, cfg, on_observation, index0, speed
        )
        max_force = max(max_force, seg.max_force_n)
        steps_done += seg.steps_done
        steps_total = steps_done + (seg.steps_total - seg.steps_done)
        index0 += seg.steps_done
        lost = seg.failure in (FailureMode.SLIPPED_AT_START, FailureMode.SLIPPED_DURING_MOTION)
        if not lost or regrasps >= cfg.max_regrasps:
            moved = abs(seg.q_reached - q_from) * speed
            failure = seg.failure
            if lost:
                failure = (
                    FailureMode.SLIPPED_AT_START
                    if moved < 0.01
                    else FailureMode.SLIPPED_DURING_MOTION
                )
            return ReplayResult(
                failure,
                seg.q_reached,
                steps_done,
                steps_total,
                seg.disagrees,
                max_force,
                seg.detail + (f" ({regrasps} re-grasp)" if regrasps else ""),
            )
        # the handle slipped out: grasp it again where the model says it is now
        regrasps += 1
        X_handle = handle_pose_for_gripper(model.forward(seg.q_reached) @ X_offset)
        motion.controller.reset()
        motion.controller.hold()
        robot.open_gripper()
        motion.retreat(0.06)
        g = grasp_handle(motion, X_handle, GraspConfig(known_pose=True), q_seed=None)
        if g.failure is not None or g.X_world_grasp is None:
            return ReplayResult(
                FailureMode.SLIPPED_DURING_MOTION,
                seg.q_reached,
                steps_done,
                steps_total,
                seg.disagrees,
                max_force,
                f"handle lost during the replay; re-grasp failed: {g.detail}",
            )
        motion.part_follows(model)
        X = g.X_world_grasp
        q_start = float(model.inverse((X @ X_offset.inverse()).as_array()))
        X_offset = model.forward(q_start).inverse() @ X


def _follow_segment(  # noqa: PLR0917
    motion: Motion,
    model: ArticulationModel,
    q_from: float,
    q_to: float,
    X_offset: Pose,
    cfg: ReplayConfig,
    on_observation: ObservationHook | None,
    index0: int,
    speed: float,
) -> ReplayResult:
    robot = motion.robot
    plan = model_waypoints(
        motion,
        model,
        q_from,
        q_to,
        X_offset=X_offset,
        step_m=cfg.step_m,
        max_joint_jump_rad=cfg.max_joint_jump_rad,
    )
    if plan is None:
        return ReplayResult(
            FailureMode.IK_FAILURE,
            q_from,
            0,
            0,
            False,
            0.0,
            "no IK solution along the model's trajectory",
        )
    waypoints, qs = plan
    follower = JointTrajectoryFollower(robot, cfg.pid)
    over_since: list[float | None] = [None]
    max_force = [0.0]
    deviation = [0.0]

    def abort(state: JointState) -> str | None:
        force = float(np.linalg.norm(robot.wrist_wrench().force))
        max_force[0] = max(max_force[0], force)
        now = robot.now()
        if robot.gripper_width() < cfg.slip_aperture_m:
            return "slip"
        dev = _path_deviation(model, X_offset, motion.X_world_gripper())
        deviation[0] = max(deviation[0], dev)
        if dev > cfg.disagreement_m:
            return "disagrees"
        if force > cfg.force_limit_n:
            since = now if over_since[0] is None else over_since[0]
            over_since[0] = since
            if now - since >= cfg.force_time_s:
                return "force"
        else:
            over_since[0] = None
        return None

    def hook(i: int, state: JointState) -> None:
        if on_observation is not None:
            Xw = motion.X_world_gripper()
            on_observation(Observation(index0 + i, float(qs[i]), state, Xw, robot.now()))

    res = follower.follow(waypoints, dt_s=motion.config.dt_s, on_waypoint=hook, abort=abort)
    motion.controller.reset()
    motion.controller.hold()
    X_end = motion.X_world_gripper()
    q_reached = float(model.inverse((X_end @ X_offset.inverse()).as_array()))
    moved = abs(q_reached - q_from) * speed
    short = abs(q_to - q_reached) * speed
    failure: FailureMode | None = None
    disagrees = False
    detail = "reached"
    if res.stop_reason == "slip":
        failure = (
            FailureMode.SLIPPED_AT_START if moved < 0.01 else FailureMode.SLIPPED_DURING_MOTION
        )
        detail = "handle lost during the replay"
    elif res.stop_reason == "disagrees":
        failure = FailureMode.BLOCKED
        disagrees = True
        detail = (
            f"execution disagrees with the model: the hand left its path by "
            f"{deviation[0]:.3f} m (> {cfg.disagreement_m} m)"
        )
    elif res.stop_reason == "force" and short <= cfg.reach_tolerance_m:
        # pushed against the end stop (a part closed a little before the model's q = 0)
        detail = f"stopped at an end stop {short:.3f} m short of the goal (force above limit)"
    elif res.stop_reason == "force":
        failure = (
            FailureMode.TOO_HEAVY_AT_START if moved < 0.01 else FailureMode.TOO_HEAVY_DURING_MOTION
        )
        detail = f"force above {cfg.force_limit_n} N"
        disagrees = True
    elif not res.completed:
        still = float(np.max(np.abs(robot.arm_state().velocities))) < 0.05
        if short <= cfg.reach_tolerance_m:
            detail = f"reached within {short:.3f} m"
        elif short <= cfg.end_stop_m and still:
            detail = f"stopped at an end stop {short:.3f} m short of the goal"
        else:
            failure = FailureMode.TIMEOUT
            detail = (
                f"the follower did not get the handle to the goal ({short:.3f} m short, "
                f"reference done at waypoint {res.reached_index + 1} of {len(waypoints)})"
            )
    return ReplayResult(
        failure,
        q_reached,
        res.reached_index + 1,
        len(waypoints),
        disagrees,
        max_force[0],
        detail,
    )
