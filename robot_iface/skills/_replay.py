"""Re-open (or close) along a known model in joint space, with an observation hook."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import ArticulationModel, FloatArray, Pose
from robot_iface.control import JointTrajectoryFollower, PidConfig
from robot_iface.robot import JointState
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._motion import Motion

__all__ = ["Observation", "ReplayConfig", "ReplayResult", "follow_model", "model_waypoints"]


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
    force_time_s : ... for this long stops the replay (too heavy / the model disagrees).
    slip_aperture_m : a gripper closing below this has lost the handle.
    disagreement_m : the gripper further than this from the model pose (after the grasp
        offset) means execution disagrees with the model.
    pid : the follower's gains.
    """

    step_m: float = 0.02
    max_joint_jump_rad: float = 0.5
    force_limit_n: float = 45.0
    force_time_s: float = 0.3
    slip_aperture_m: float = 0.003
    disagreement_m: float = 0.04
    pid: PidConfig = field(default_factory=lambda: PidConfig(max_velocity_rad_s=0.3))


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
        X_world = model.forward(float(q)) @ offset
        sol = motion.robot.inverse_kinematics(motion.to_base(X_world), q_seed=seed)
        if sol is None:
            return None
        sol = np.asarray(sol, dtype=np.float64)
        if float(np.max(np.abs(sol - seed))) > max_joint_jump_rad:
            return None
        out.append(sol)
        seed = sol
    return np.array(out), qs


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
    """
    cfg = config or ReplayConfig()
    robot = motion.robot
    motion.part_follows(model)
    X = motion.X_world_gripper()
    q_from = float(model.inverse(X.as_array()))
    X_offset = model.forward(q_from).inverse() @ X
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
    disagrees = [False]

    def abort(state: JointState) -> str | None:
        force = float(np.linalg.norm(robot.wrist_wrench().force))
        max_force[0] = max(max_force[0], force)
        now = robot.now()
        if robot.gripper_width() < cfg.slip_aperture_m:
            return "slip"
        if force > cfg.force_limit_n:
            since = now if over_since[0] is None else over_since[0]
            over_since[0] = since
            if now - since >= cfg.force_time_s:
                return "force"
        else:
            over_since[0] = None
        return None

    def hook(i: int, state: JointState) -> None:
        Xw = motion.X_world_gripper()
        expected = model.forward(float(qs[i])) @ X_offset
        if float(np.linalg.norm(Xw.position - expected.position)) > cfg.disagreement_m:
            disagrees[0] = True
        if on_observation is not None:
            on_observation(Observation(i, float(qs[i]), state, Xw, robot.now()))

    res = follower.follow(waypoints, dt_s=motion.config.dt_s, on_waypoint=hook, abort=abort)
    motion.controller.reset()
    motion.controller.hold()
    q_reached = float(model.inverse(motion.X_world_gripper().as_array()))
    moved = abs(q_reached - q_from) * float(np.linalg.norm(np.asarray(model.tangent(q_from))[:3]))
    failure: FailureMode | None = None
    detail = "reached"
    if res.stop_reason == "slip":
        failure = (
            FailureMode.SLIPPED_AT_START if moved < 0.01 else FailureMode.SLIPPED_DURING_MOTION
        )
        detail = "handle lost during the replay"
    elif res.stop_reason == "force":
        failure = (
            FailureMode.TOO_HEAVY_AT_START if moved < 0.01 else FailureMode.TOO_HEAVY_DURING_MOTION
        )
        detail = f"force above {cfg.force_limit_n} N"
        disagrees[0] = True
    elif not res.completed:
        failure = FailureMode.TIMEOUT
        detail = "the follower did not settle on the last waypoint"
    return ReplayResult(
        failure,
        q_reached,
        res.reached_index + 1,
        len(waypoints),
        disagrees[0],
        max_force[0],
        detail,
    )
