"""Re-open (or close) along a known model in joint space, with an observation hook."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import ArticulationModel, FloatArray, Pose
from articulation.errors import InvalidInputError
from robot_iface.control import (
    FollowResult,
    JointTrajectoryFollower,
    PidConfig,
    time_parameterize,
)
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
    force_time_s : ... for this long stops the replay (too heavy / the model disagrees;
        compliant mode: only with less than ``progress_m`` of motion in that time);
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
    compliant : follow with the admittance correction below (False: the stiff joint-space
        PID of the samples alone, as before).
    admittance_m_per_ns : the commanded path yields to the wrist force across the path at
        this rate (metres per second per newton): a model a few millimetres off is not
        forced onto the part.
    deadband_n : forces across the path below this do not move the path.
    max_offset_m : the yielded offset stays within this (keep it below ``disagreement_m``).
    pull_force_n : above this wrist force the reference slows down (linearly to a stop at
        ``force_limit_n``) and the PID integral holds, so the pull stays moderate; a force
        above ``force_limit_n`` stops the replay only after ``force_time_s`` with less
        than ``progress_m`` of motion along the model (compliant mode).
    progress_m : see ``pull_force_n``.
    force_ceiling_n : a wrist force above this stops the replay at once (compliant mode).
    slip_close_m : the gripper closing this much below its width at the grasp has lost the
        handle (the handle held the fingers apart), as has one below ``slip_aperture_m``.
    slip_open_m : the gripper opening this much beyond its width at the grasp has let go.
    free_force_n : the part moves with the hand: the wrist feels at least this force once
        in every ``free_travel_m`` of the hand's travel along the model, else the hand
        moves free (the handle is lost: a slip). The hand off the model's path by
        ``disagreement_m`` with a force below this (nothing pulls it back) is a slip too,
        not a disagreement.
    free_travel_m : see ``free_force_n``.
    stall_s : the reference held back by the force (above ``pull_force_n``) with less than
        ``progress_m`` of motion for this long stops the replay as a force stop (compliant
        mode): the end stop near the goal, else too heavy.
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
    compliant: bool = True
    admittance_m_per_ns: float = 0.002
    deadband_n: float = 2.0
    max_offset_m: float = 0.03
    pull_force_n: float = 25.0
    progress_m: float = 0.01
    force_ceiling_n: float = 70.0
    slip_close_m: float = 0.003
    slip_open_m: float = 0.01
    free_force_n: float = 0.5
    free_travel_m: float = 0.04
    stall_s: float = 2.0

    def __post_init__(self) -> None:
        positive = {
            "step_m": self.step_m,
            "force_limit_n": self.force_limit_n,
            "admittance_m_per_ns": self.admittance_m_per_ns,
            "progress_m": self.progress_m,
            "free_travel_m": self.free_travel_m,
            "stall_s": self.stall_s,
        }
        bad = [f"{k}={v}" for k, v in positive.items() if not (np.isfinite(v) and v > 0)]
        if bad:
            raise InvalidInputError(f"ReplayConfig: these must be finite and > 0: {bad}")
        if not 0 <= self.max_offset_m < self.disagreement_m:
            raise InvalidInputError(
                "ReplayConfig: 0 <= max_offset_m < disagreement_m must hold (a yielded path "
                f"is not a disagreement; got {self.max_offset_m} and {self.disagreement_m})"
            )
        if not self.pull_force_n < self.force_limit_n <= self.force_ceiling_n:
            raise InvalidInputError(
                "ReplayConfig: pull_force_n < force_limit_n <= force_ceiling_n must hold "
                f"(got {self.pull_force_n}, {self.force_limit_n}, {self.force_ceiling_n})"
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
    With ``config.compliant`` (the default) the path yields to the wrist force across it
    (a bounded offset) and the reference slows under a rising pull, so a model a few
    millimetres off does not load the part and the grasp; a force stop needs the force
    high without progress. The handle is lost (a slip) when the gripper closes or opens,
    when the hand travels ``free_travel_m`` without feeling the part, or leaves the path
    with no force at the wrist.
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


class _Guard:
    """The checks run every cycle of a replay: the grip, the path, the force.

    ``check`` returns None or the stop reason: ``"slip"`` (the gripper closed or opened:
    the handle is gone; the hand moved ``free_travel_m`` along the model without feeling
    the part; or it left the path with nothing pulling it back), ``"disagrees"`` (the
    hand left the model's path under load), ``"force"`` (the stiff follower: force above
    the limit for ``force_time_s``; the compliant one: above ``force_ceiling_n``).
    """

    def __init__(
        self, motion: Motion, model: ArticulationModel, X_offset: Pose, cfg: ReplayConfig
    ) -> None:
        self.motion = motion
        self.model = model
        self.X_offset = X_offset
        self.cfg = cfg
        self.width0 = float(motion.robot.gripper_width())
        self.max_force = 0.0
        self.deviation = 0.0
        self.over_since: float | None = None
        #: the configuration where the grip was last seen holding (width kept)
        self.q_held: float | None = None
        #: the configuration where the wrist last felt the part (``free_force_n``)
        self.q_felt: float | None = None
        #: why the last "slip" was called
        self.slip_why = ""

    def lost_grip(self, width: float) -> bool:
        """The fingers closed (below ``slip_aperture_m`` or ``slip_close_m`` below the
        width they had on the handle) or opened (``slip_open_m`` beyond it)."""
        cfg = self.cfg
        if width < cfg.slip_aperture_m or width < self.width0 - cfg.slip_close_m:
            self.slip_why = "the gripper closed"
            return True
        if width > self.width0 + cfg.slip_open_m:
            self.slip_why = "the gripper opened"
            return True
        return False

    def check(self, force_n: float, X_world_gripper: Pose, now: float) -> str | None:
        cfg = self.cfg
        self.max_force = max(self.max_force, force_n)
        width = float(self.motion.robot.gripper_width())
        if self.lost_grip(width):
            return "slip"
        X_model = X_world_gripper @ self.X_offset.inverse()
        q = float(self.model.inverse(X_model.as_array()))
        dev = float(np.linalg.norm(X_model.position - self.model.forward(q).position))
        self.deviation = max(self.deviation, dev)
        if dev > cfg.disagreement_m:
            # off the path: pulled there by the part (it disagrees), or the hand is free
            if force_n < cfg.free_force_n:
                self.slip_why = "the hand left the path with no force at the wrist"
                return "slip"
            return "disagrees"
        if force_n >= cfg.free_force_n or self.q_felt is None:
            self.q_felt = q
        speed = max(float(np.linalg.norm(np.asarray(self.model.tangent(q))[:3])), 1e-6)
        if abs(q - self.q_felt) * speed > cfg.free_travel_m:
            self.slip_why = (
                f"no force at the wrist over {cfg.free_travel_m:.2f} m: the part does not "
                "move with the hand"
            )
            return "slip"
        if width >= self.width0 - cfg.slip_close_m / 3 and force_n >= cfg.free_force_n:
            self.q_held = q
        if cfg.compliant:
            return "force" if force_n > cfg.force_ceiling_n else None
        if force_n > cfg.force_limit_n:
            self.over_since = now if self.over_since is None else self.over_since
            if now - self.over_since >= cfg.force_time_s:
                return "force"
        else:
            self.over_since = None
        return None


#: seconds of reference over which the compliant follower speeds up and slows down
_RAMP_S = 0.6


def _jacobian(robot: Robot, q: FloatArray) -> FloatArray:
    """(6, n) numerical Jacobian of the gripper pose (base frame) at ``q``: position rows
    in metres, rotation rows in radians, per radian of each joint."""
    eps = 1e-5
    X = robot.forward_kinematics(q)
    J = np.zeros((6, len(q)))
    for j in range(len(q)):
        dq = np.zeros(len(q))
        dq[j] = eps
        Xj = robot.forward_kinematics(q + dq)
        J[:3, j] = (Xj.position - X.position) / eps
        J[3:, j] = (Xj.rotation * X.rotation.inv()).as_rotvec() / eps
    return J


def _track_compliant(  # noqa: PLR0917
    motion: Motion,
    model: ArticulationModel,
    waypoints: FloatArray,
    q_goal: float,
    guard: _Guard,
    cfg: ReplayConfig,
    on_waypoint: Callable[[int, JointState], None],
) -> FollowResult:
    """Follow ``waypoints`` (M, n) with the PID, the path yielding to the wrist force.

    Every cycle the wrist force (world frame) across the model's direction of motion
    (towards ``q_goal``) moves a position offset of the path
    (``admittance_m_per_ns``, dead band, bounded by ``max_offset_m``), applied to the
    joint reference through the Jacobian at the current sample (orientation kept). The
    reference time runs slower as the force rises from ``pull_force_n`` to
    ``force_limit_n`` (stopped there) and the PID integral holds above ``pull_force_n``.
    Stops (``stop_reason``) on the guard, or ``"force"`` when the force stays above
    ``force_limit_n`` for ``force_time_s`` (or the reference is held back for
    ``stall_s``) with less than ``progress_m`` of motion along the model.
    """
    robot = motion.robot
    pid = cfg.pid
    w = np.asarray(waypoints, dtype=np.float64)
    m, n = w.shape
    stiffness, damping = pid.impedance.gains(n)
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    times = time_parameterize(w, pid.max_velocity_rad_s)
    dt = motion.config.dt_s
    t_ref_end = float(times[-1])
    t_limit = 3.0 * t_ref_end + pid.settle_timeout_s + cfg.stall_s
    t_done: float | None = None  # robot time the reference ended
    X_offset_inv = guard.X_offset.inverse()
    X0 = robot.base_pose().as_pose() @ robot.forward_kinematics()
    direction = 1.0 if q_goal >= float(model.inverse((X0 @ X_offset_inv).as_array())) else -1.0
    t0 = robot.now()
    t = 0.0  # robot time since the start
    s = 0.0  # reference time
    integral = np.zeros(n)
    prev_err = np.zeros(n)
    offset = np.zeros(3)  # world frame, metres
    jac: dict[int, FloatArray] = {}
    reached = -1
    max_err = 0.0
    over: tuple[float, float] | None = None  # (since, q) above the force limit
    held: tuple[float, float] | None = None  # (since, q) reference held back by force

    def speed_at(q: float) -> float:
        return max(float(np.linalg.norm(np.asarray(model.tangent(q))[:3])), 1e-6)

    def result(done: bool, reason: str | None) -> FollowResult:
        return FollowResult(done, reached, max_err, reason, robot.now() - t0)

    while True:
        state = robot.arm_state()
        q = np.asarray(state.positions, dtype=np.float64)
        X_wb = robot.base_pose().as_pose()
        X_wg = X_wb @ robot.forward_kinematics()
        k = min(int(np.searchsorted(times, s, side="left")), m - 1)
        if k not in jac:
            J = _jacobian(robot, w[k])
            jac = {k: J}
        J = jac[k]
        c_base = X_wb.rotation_matrix().T @ offset
        task = np.concatenate([c_base, np.zeros(3)])
        dq_off = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), task)
        q_m = float(model.inverse((X_wg @ X_offset_inv).as_array()))
        speed = speed_at(q_m)
        # the last sample is passed once the arm settled on it, or the handle is at the
        # goal along the model (the offset keeps the joints from settling exactly)
        settled = float(np.max(np.abs(w[-1] + dq_off - q))) <= pid.settle_tolerance_rad or (
            abs(q_goal - q_m) * speed <= 0.5 * cfg.reach_tolerance_m
        )
        while reached + 1 < m and times[reached + 1] <= s + 1e-9:
            if reached + 1 == m - 1 and not settled:
                break
            reached += 1
            on_waypoint(reached, state)
        f_world = X_wg.rotation_matrix() @ np.asarray(robot.wrist_wrench().force)
        f_mag = float(np.linalg.norm(f_world))
        reason = guard.check(f_mag, X_wg, robot.now())
        if reason is not None:
            return result(False, reason)
        if reached == m - 1:
            return result(True, None)
        if s >= t_ref_end and t_done is None:
            t_done = t
        if t > t_limit or (t_done is not None and t - t_done > pid.settle_timeout_s):
            return result(False, "timeout")
        if f_mag > cfg.force_limit_n:
            over = over if over is not None else (t, q_m)
            if abs(q_m - over[1]) * speed >= cfg.progress_m:
                over = (t, q_m)
            elif t - over[0] >= cfg.force_time_s:
                return result(False, "force")
        else:
            over = None
        rate = float(
            np.clip(
                (cfg.force_limit_n - f_mag) / max(cfg.force_limit_n - cfg.pull_force_n, 1e-6),
                0.0,
                1.0,
            )
        )
        if rate < 1.0 and s < t_ref_end:
            held = held if held is not None else (t, q_m)
            if abs(q_m - held[1]) * speed >= cfg.progress_m:
                held = (t, q_m)
            elif t - held[0] >= cfg.stall_s:
                return result(False, "force")
        else:
            held = None
        # the path yields to the force across the direction of motion
        t_hat = direction * np.asarray(model.tangent(q_m))[:3] / speed
        f_across = f_world - float(f_world @ t_hat) * t_hat
        a = float(np.linalg.norm(f_across))
        if a > cfg.deadband_n:
            offset = offset + cfg.admittance_m_per_ns * dt * f_across * (1.0 - cfg.deadband_n / a)
            norm = float(np.linalg.norm(offset))
            if norm > cfg.max_offset_m:
                offset *= cfg.max_offset_m / norm
        # ease in and out over the first and last ``_RAMP_S`` of the reference: a part
        # stopped at once pushes the hand with its inertia
        ease = min(1.0, 0.2 + t / _RAMP_S, 0.1 + np.sqrt(max(t_ref_end - s, 0.0) / _RAMP_S))
        s = min(s + rate * ease * dt, t_ref_end)
        q_ref = np.array([np.interp(s, times, w[:, j]) for j in range(n)]) + dq_off
        err = q_ref - q
        max_err = max(max_err, float(np.max(np.abs(err))))
        if f_mag < cfg.pull_force_n:
            integral = np.clip(integral + err * dt, -pid.integral_limit_rad, pid.integral_limit_rad)
        deriv = (err - prev_err) / dt
        prev_err = err
        q_cmd = q_ref + pid.kp * err + pid.ki * integral + pid.kd * deriv
        robot.command_arm(np.clip(q_cmd, lower, upper), stiffness=stiffness, damping=damping)
        robot.step(dt)
        t += dt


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
    guard = _Guard(motion, model, X_offset, cfg)

    def hook(i: int, state: JointState) -> None:
        if on_observation is not None:
            Xw = motion.X_world_gripper()
            on_observation(Observation(index0 + i, float(qs[i]), state, Xw, robot.now()))

    if cfg.compliant:
        res = _track_compliant(motion, model, waypoints, q_to, guard, cfg, hook)
    else:

        def abort(state: JointState) -> str | None:
            force = float(np.linalg.norm(robot.wrist_wrench().force))
            return guard.check(force, motion.X_world_gripper(), robot.now())

        follower = JointTrajectoryFollower(robot, cfg.pid)
        res = follower.follow(waypoints, dt_s=motion.config.dt_s, on_waypoint=hook, abort=abort)
    motion.controller.reset()
    motion.controller.hold()
    X_end = motion.X_world_gripper()
    q_reached = float(model.inverse((X_end @ X_offset.inverse()).as_array()))
    stop = res.stop_reason
    if stop is None and guard.lost_grip(float(robot.gripper_width())):
        stop = "slip"  # the goal reached with the fingers closed: the part stayed behind
    if stop == "slip" and guard.q_held is not None:
        q_reached = guard.q_held  # the part went no further than the hand held it
    moved = abs(q_reached - q_from) * speed
    short = abs(q_to - q_reached) * speed
    failure: FailureMode | None = None
    disagrees = False
    detail = "reached"
    if stop == "slip":
        failure = (
            FailureMode.SLIPPED_AT_START if moved < 0.01 else FailureMode.SLIPPED_DURING_MOTION
        )
        detail = (
            f"handle lost during the replay: {guard.slip_why} (gripper "
            f"{robot.gripper_width() * 1000:.1f} mm, {guard.width0 * 1000:.1f} mm on the "
            f"handle)"
        )
    elif stop == "disagrees":
        failure = FailureMode.BLOCKED
        disagrees = True
        detail = (
            f"execution disagrees with the model: the hand left its path by "
            f"{guard.deviation:.3f} m (> {cfg.disagreement_m} m)"
        )
    elif stop == "force" and short <= cfg.reach_tolerance_m:
        # pushed against the end stop (a part closed a little before the model's q = 0)
        detail = f"stopped at an end stop {short:.3f} m short of the goal (force above limit)"
    elif stop == "force":
        failure = (
            FailureMode.TOO_HEAVY_AT_START if moved < 0.01 else FailureMode.TOO_HEAVY_DURING_MOTION
        )
        detail = (
            f"force above {cfg.force_limit_n} N without progress"
            if cfg.compliant
            else f"force above {cfg.force_limit_n} N"
        )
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
        guard.max_force,
        detail,
    )
