"""Open an unknown object while learning its model; close it along a model.

The opening controller is a Cartesian equilibrium-point controller: the equilibrium point
advances along the direction the online articulation estimator predicts (at first, straight
out along the front normal), at most ``speed`` per second, and only while the pulling force
stays below the current force target. The target starts gentle and ramps up to the robot's
limit only when the object does not move. The force that the mechanism exerts across the
direction of motion shifts the equilibrium point towards where the mechanism pushes (a
compliant correction that keeps the force moderate while the model is still poor).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from articulation import (
    ArticulationModel,
    EstimatorState,
    FloatArray,
    OnlineEstimator,
    Pose,
)
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._motion import Motion

__all__ = [
    "CloseConfig",
    "CloseResult",
    "OpenConfig",
    "OpenResult",
    "close_along_model",
    "open_while_learning",
    "opening_direction",
]


@dataclass(frozen=True, slots=True)
class OpenConfig:
    """Thresholds of the open-while-learning controller.

    Attributes
    ----------
    dt_s : control cycle, seconds.
    speed_m_s : largest speed of the equilibrium point along the predicted path.
    lookahead_m : the predicted continuation is taken this far ahead on the model.
    max_lead_m : largest distance of the equilibrium point ahead of the gripper.
    force_start_n : initial pulling-force target (gentle).
    force_max_n : the force target never exceeds this (the robot's documented pull).
    force_ramp_n_s : how fast the target rises while the object does not move.
    lateral_compliance_m_n : equilibrium shift per newton of force across the motion ...
    max_lateral_shift_m : ... at most this far.
    follow_confidence : posterior of the best model above which its prediction is followed.
    stall_speed_m_s : below this handle speed the object counts as not moving.
    stall_time_s : not moving this long at the force limit ends the opening.
    speed_window_s : the handle speed is measured over this window.
    min_motion_m : less opening than this at a stall is "too heavy at start".
    end_force_ratio : at a stall after motion, the range has ended (success) if the mean
        pulling force while moving was below this fraction of ``force_max_n``; otherwise the
        object got too heavy during motion.
    end_motion_m, end_margin_n : after this much opening (metres, radians on a revolute
        model) with such an easy motion, the
        stall is decided once the force target is this far above the mean moving force
        (not at ``force_max_n``: an end stop pulled at full force makes the grasp slip) ...
    end_window_s, end_progress_m : ... or once the handle moved less than this in this
        window while pulled at least half that margin above the moving force.
    slip_aperture_m : a gripper closing below this has lost the handle.
    slip_divergence_m : the gripper further than this from the confident model's path has
        slipped on the handle.
    max_opening_m, max_opening_rad : stop (success) once opened this far.
    timeout_s : the whole opening may take at most this long.
    settle_s : hold still this long after the grasp, then tare the wrist force.
    force_filter : smoothing factor (0..1] of the first-order filter on the pulling force.
    record_min_step_m : the estimator is updated in a cycle only if the gripper moved this
        far since the last pose it received (poses at standstill carry no information and
        would only slow the estimator down).
    extrapolate_m : at a stall after motion, the pose this far beyond the observed range ...
    joint_margin_rad : ... must have an IK solution, and no joint may be this close to its
        limit; otherwise the stall is the arm's workspace limit (the base is re-placed).
    turn_with_model : turn the hand's equilibrium orientation as the model predicts; off by
        default: the equilibrium orientation is the measured one, so the wrist is compliant
        in rotation and the handle turns the hand (no torque that would twist the grasp).
    free_roll : when the next equilibrium point has no IK solution with the measured
        orientation, the equilibria from then on are solved with the hand's roll about the
        grasped bar (its own x axis) left free, by a local damped-least-squares solve from
        the last equilibrium; the opening stops at the workspace limit only when that
        fails too.
    """

    dt_s: float = 0.01
    speed_m_s: float = 0.08
    lookahead_m: float = 0.05
    max_lead_m: float = 0.08
    force_start_n: float = 15.0
    force_max_n: float = 45.0
    force_ramp_n_s: float = 25.0
    lateral_compliance_m_n: float = 0.001
    max_lateral_shift_m: float = 0.015
    follow_confidence: float = 0.8
    stall_speed_m_s: float = 0.004
    stall_time_s: float = 0.6
    speed_window_s: float = 0.3
    min_motion_m: float = 0.01
    end_force_ratio: float = 0.7
    end_motion_m: float = 0.2
    end_margin_n: float = 12.0
    end_window_s: float = 1.0
    end_progress_m: float = 0.012
    slip_aperture_m: float = 0.003
    slip_divergence_m: float = 0.03
    max_opening_m: float = 0.7
    max_opening_rad: float = float(np.deg2rad(95.0))
    timeout_s: float = 60.0
    settle_s: float = 0.3
    force_filter: float = 0.2
    record_min_step_m: float = 0.002
    turn_with_model: bool = False
    extrapolate_m: float = 0.04
    joint_margin_rad: float = 0.05
    free_roll: bool = True


@dataclass(frozen=True, slots=True, eq=False)
class OpenResult:
    """What the opening did.

    Attributes
    ----------
    failure : None if the object opened to the end of its range or to the requested opening.
    trajectory : (N, 7) gripper poses, world frame, metres, from forward kinematics.
    opening : how far it opened (metres along a prismatic path, radians for a revolute one;
        metres of straight displacement while no model was confident).
    opening_kind : ``"prismatic"``, ``"revolute"`` or ``"displacement"``.
    max_force_n : largest pulling force measured.
    forces_n : (N,) pulling force at each pose.
    stamps_s : (N,) robot time at each pose.
    detail : a short explanation.
    extra : ``estimator_state`` (the last one) and ``last_moving_pose`` ((7,) the last pose
        at which the handle was moving, or None): at an end stop the hand creeps on in the
        grasp a little after the part stopped.
    """

    failure: FailureMode | None
    trajectory: FloatArray
    opening: float
    opening_kind: str
    max_force_n: float
    forces_n: FloatArray
    stamps_s: FloatArray
    detail: str
    extra: dict[str, Any] = field(default_factory=dict)


def opening_direction(model: ArticulationModel, trajectory: FloatArray) -> tuple[float, float]:
    """(q at the first pose, +1 or -1): the sign of q's change from the first to the last pose."""
    q0 = float(model.inverse(trajectory[0]))
    q1 = float(model.inverse(trajectory[-1]))
    return q0, (1.0 if q1 >= q0 else -1.0)


def _unit(v: FloatArray) -> FloatArray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-9 else v / n


def open_while_learning(
    motion: Motion,
    estimator: OnlineEstimator,
    *,
    pull_direction_world: FloatArray,
    config: OpenConfig | None = None,
    opening_offset: float = 0.0,
) -> OpenResult:
    """Pull the grasped handle open while the online estimator learns the mechanism.

    Parameters
    ----------
    motion : the robot's motions (the gripper must hold the handle).
    estimator : an ``articulation.OnlineEstimator``; it keeps the trajectory across calls,
        so a call after re-placing the base continues the same learning.
    pull_direction_world : (3,) the initial pull direction (out of the front), world frame.
    opening_offset : opening already reached before this call (after a base re-placement).

    Returns
    -------
    OpenResult; on failure the gripper still holds (or has lost) the handle and the caller
    brings the robot to its safe state.
    """
    cfg = config or OpenConfig()
    robot = motion.robot
    ctrl = motion.controller
    ctrl.reset()
    commander = _RollingCommander(motion, cfg)
    pull = _unit(np.asarray(pull_direction_world, dtype=np.float64))
    if pull is None:
        raise ValueError("pull_direction_world must be a non-zero vector")
    # let the grasp settle, then tare the wrist: the grip's squeeze is not a pull
    motion.hold(cfg.settle_s)
    X_tare = motion.X_world_gripper()
    f_tare_world = X_tare.rotation.apply(np.array(robot.wrist_wrench().force))
    f_filtered = 0.0
    f_lat_filtered = np.zeros(3)
    t0 = robot.now()
    X0 = motion.X_world_gripper()
    p_start = X0.position.copy()
    poses: list[FloatArray] = []
    forces: list[float] = []
    stamps: list[float] = []
    window: deque[tuple[float, FloatArray]] = deque()
    moving_forces: list[float] = []
    long_window: deque[tuple[float, FloatArray]] = deque()
    last_moving: FloatArray | None = None
    f_target = cfg.force_start_n
    lead = 0.0
    stalled_since: float | None = None
    opening, kind = 0.0, "displacement"
    max_force = 0.0
    state: EstimatorState | None = None
    last_fed = X0.position.copy()

    def result(failure: FailureMode | None, detail: str) -> OpenResult:
        ctrl.reset()
        ctrl.hold()
        return OpenResult(
            failure,
            np.array(poses).reshape(-1, 7),
            opening_offset + opening if kind == "displacement" else opening,
            kind,
            max_force,
            np.array(forces),
            np.array(stamps),
            detail,
            {"estimator_state": state, "last_moving_pose": last_moving},
        )

    while True:
        now = robot.now()
        X = motion.X_world_gripper()
        row = X.as_array()
        poses.append(row)
        stamps.append(now)
        if state is None or float(np.linalg.norm(X.position - last_fed)) >= cfg.record_min_step_m:
            state = estimator.update(X)
            last_fed = X.position.copy()
        wrench = robot.wrist_wrench()
        f_world = X.rotation.apply(np.array(wrench.force)) - f_tare_world

        # direction and orientation of the next equilibrium point
        direction = pull
        target_rot = X.quaternion
        model = state.model
        if (
            model is not None
            and model.kind != "rigid"
            and state.confidence >= cfg.follow_confidence
            and len(poses) >= 10
        ):
            traj = np.asarray(estimator.trajectory())
            q_first, sign = opening_direction(model, traj)
            q_now = float(model.inverse(row))
            speed_per_q = float(np.linalg.norm(np.asarray(model.tangent(q_now))[:3]))
            step_q = cfg.lookahead_m / max(speed_per_q, 1e-6)
            X_here = model.forward(q_now)
            X_ahead = model.forward(q_now + sign * step_q)
            d = _unit(X_ahead.position - X.position)
            if d is not None:
                direction = d
                if cfg.turn_with_model:
                    # turn the hand as the model turns between here and ahead
                    delta = X_ahead.rotation * X_here.rotation.inv()
                    target_rot = (delta * X.rotation).as_quat()
            kind = str(model.kind)
            opening = abs(q_now - q_first)
        else:
            opening = float(np.linalg.norm(X.position - p_start))
            kind = "displacement"

        f_raw = -float(np.dot(f_world, direction))
        f_filtered += cfg.force_filter * (f_raw - f_filtered)
        f_pull = f_filtered
        f_lat_filtered += cfg.force_filter * (f_world + f_raw * direction - f_lat_filtered)
        shift = cfg.lateral_compliance_m_n * f_lat_filtered
        shift_norm = float(np.linalg.norm(shift))
        if shift_norm > cfg.max_lateral_shift_m:
            shift *= cfg.max_lateral_shift_m / shift_norm
        max_force = max(max_force, f_pull)
        forces.append(f_pull)

        # handle speed over a short window
        window.append((now, X.position.copy()))
        while window and now - window[0][0] > cfg.speed_window_s:
            window.popleft()
        span = now - window[0][0]
        speed = float(np.linalg.norm(X.position - window[0][1])) / span if span > 0 else 0.0
        moving = span >= 0.5 * cfg.speed_window_s and speed > cfg.stall_speed_m_s
        if moving:
            stalled_since = None
            moving_forces.append(f_pull)
            if speed > 5 * cfg.stall_speed_m_s:
                last_moving = row
        elif span >= 0.5 * cfg.speed_window_s:
            if stalled_since is None:
                stalled_since = now
            f_target = min(cfg.force_max_n, f_target + cfg.force_ramp_n_s * cfg.dt_s)

        # stop conditions -------------------------------------------------------------------
        total = opening_offset + opening if kind == "displacement" else opening
        limit = cfg.max_opening_rad if kind == "revolute" else cfg.max_opening_m
        if total >= limit:
            return result(None, f"opened to the requested {total:.3f} ({kind})")
        if robot.gripper_width() < cfg.slip_aperture_m:
            mode = (
                FailureMode.SLIPPED_AT_START
                if total < cfg.min_motion_m
                else FailureMode.SLIPPED_DURING_MOTION
            )
            return result(mode, f"gripper closed to {robot.gripper_width():.4f} m: handle lost")
        if (
            model is not None
            and kind != "displacement"
            and state.confidence >= cfg.follow_confidence
        ):
            off_path = float(
                np.linalg.norm(model.forward(float(model.inverse(row))).position - X.position)
            )
            if off_path > cfg.slip_divergence_m:
                mode = (
                    FailureMode.SLIPPED_AT_START
                    if total < cfg.min_motion_m
                    else FailureMode.SLIPPED_DURING_MOTION
                )
                return result(mode, f"the gripper left the learned path by {off_path:.3f} m")
        # after a long easy motion, pulling clearly harder while the handle only creeps
        # (less than end_progress_m in end_window_s) is the end stop
        long_window.append((now, X.position.copy()))
        while long_window and now - long_window[0][0] > cfg.end_window_s:
            long_window.popleft()
        if total >= cfg.end_motion_m and moving_forces and not moving:
            mean_now = float(np.mean(moving_forces))
            creep = float(np.linalg.norm(X.position - long_window[0][1]))
            if (
                mean_now < cfg.end_force_ratio * cfg.force_max_n
                and now - long_window[0][0] >= 0.9 * cfg.end_window_s
                and creep < cfg.end_progress_m
                and f_pull >= mean_now + 0.5 * cfg.end_margin_n
            ):
                if _at_workspace_limit(motion, state, estimator, cfg):
                    return result(
                        FailureMode.WORKSPACE_LIMIT,
                        f"stopped at {total:.3f} ({kind}) where the arm cannot go further",
                    )
                return result(None, f"end of range after {total:.3f} ({kind}), creeping")
        # after a long easy motion, a stall is most likely the end stop: it is declared at
        # a force a margin above the moving force rather than at the limit (pulling an end
        # stop at full force makes the grasp slip)
        f_decide = cfg.force_max_n
        if total >= cfg.end_motion_m and moving_forces:
            mean_now = float(np.mean(moving_forces))
            if mean_now < cfg.end_force_ratio * cfg.force_max_n:
                f_decide = min(cfg.force_max_n, max(cfg.force_start_n, mean_now + cfg.end_margin_n))
        if (
            stalled_since is not None
            and f_target >= f_decide
            and now - stalled_since
            >= cfg.stall_time_s + (f_decide - cfg.force_start_n) / cfg.force_ramp_n_s
        ):
            if total < cfg.min_motion_m:
                return result(
                    FailureMode.TOO_HEAVY_AT_START,
                    f"no motion at the force limit ({max_force:.1f} N)",
                )
            mean_moving = float(np.mean(moving_forces)) if moving_forces else cfg.force_max_n
            if _at_workspace_limit(motion, state, estimator, cfg):
                return result(
                    FailureMode.WORKSPACE_LIMIT,
                    f"stopped at {total:.3f} ({kind}) where the arm cannot go further",
                )
            if mean_moving < cfg.end_force_ratio * cfg.force_max_n:
                return result(None, f"end of range after {total:.3f} ({kind})")
            return result(
                FailureMode.TOO_HEAVY_DURING_MOTION,
                f"stopped at {total:.3f} ({kind}) pulling {mean_moving:.1f} N on average",
            )
        if now - t0 > cfg.timeout_s:
            return result(FailureMode.TIMEOUT, f"still opening after {cfg.timeout_s} s")

        # next equilibrium point -------------------------------------------------------------
        # the lead grows while the force is below target and the handle slower than allowed
        gate = min(
            float(np.clip((f_target - f_pull) / 5.0, -1.0, 1.0)),
            float(np.clip((cfg.speed_m_s - speed) / (0.5 * cfg.speed_m_s), -1.0, 1.0)),
        )
        lead = float(np.clip(lead + gate * cfg.speed_m_s * cfg.dt_s, 0.0, cfg.max_lead_m))
        p_eq = X.position + lead * direction + shift
        if not commander.command(p_eq, target_rot):
            return result(
                FailureMode.WORKSPACE_LIMIT,
                f"no IK solution for the next equilibrium point after {total:.3f} ({kind})",
            )
        robot.step(cfg.dt_s)


def _solve_free_roll(
    robot: Any,
    q_start: FloatArray,
    X_base_target: Pose,
    margin_rad: float,
    *,
    iterations: int = 6,
) -> FloatArray | None:
    """Joints near ``q_start`` that put the hand at ``X_base_target`` with its roll about its
    own x axis (along the grasped bar) left free; None if not within 2 mm and 0.03 rad.

    Damped least squares on a numerical Jacobian from forward kinematics, kept
    ``margin_rad`` inside the joint limits: the smallest joint motion that reaches the
    position and the orientation but for the roll (a hand holding a bar may turn about it).
    """
    lower, upper = (np.asarray(v, dtype=np.float64) for v in robot.arm_joint_limits())
    lo, hi = lower + margin_rad, upper - margin_rad
    q = np.clip(np.asarray(q_start, dtype=np.float64), lo, hi)
    n, eps, rot_scale = len(q), 1e-4, 0.3
    R_t = X_base_target.rotation
    for _ in range(iterations + 1):
        X = robot.forward_kinematics(q)
        axis = X.rotation.apply([1.0, 0.0, 0.0])
        P = np.eye(3) - np.outer(axis, axis)  # the roll about the bar does not count
        e_p = X_base_target.position - X.position
        e_r = P @ (R_t * X.rotation.inv()).as_rotvec()
        if float(np.linalg.norm(e_p)) < 0.002 and float(np.linalg.norm(e_r)) < 0.03:
            return q
        J = np.zeros((6, n))
        for j in range(n):
            dq = np.zeros(n)
            dq[j] = eps
            Xj = robot.forward_kinematics(q + dq)
            J[:3, j] = (Xj.position - X.position) / eps
            J[3:, j] = rot_scale * (P @ (Xj.rotation * X.rotation.inv()).as_rotvec()) / eps
        e = np.concatenate([e_p, rot_scale * e_r])
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
        norm = float(np.max(np.abs(step)))
        if norm > 0.3:
            step *= 0.3 / norm
        q = np.clip(q + step, lo, hi)
    return None


class _RollingCommander:
    """Commands the opening's equilibrium points; where IK has no solution with the measured
    orientation, it switches (for the rest of the opening) to joint equilibria solved with
    the hand's roll about the grasped bar left free (``_solve_free_roll``): a turned wrist
    reaches where the measured orientation does not, and the roll is only as large as the
    reach needs (no runaway turning)."""

    def __init__(self, motion: Motion, cfg: OpenConfig) -> None:
        self.motion = motion
        self.cfg = cfg
        self.free_roll = False

    def command(self, p_eq: FloatArray, quat: FloatArray) -> bool:
        motion, cfg = self.motion, self.cfg
        ctrl = motion.controller
        X_base = motion.to_base(Pose(p_eq, quat))
        if not self.free_roll:
            if ctrl.command(X_base):
                return True
            if not cfg.free_roll:
                return False
            self.free_roll = True
        q_eq = ctrl.q_equilibrium
        q = _solve_free_roll(motion.robot, q_eq, X_base, cfg.joint_margin_rad)
        if q is None:
            return False
        limit = ctrl.config.max_joint_step_rad
        ctrl.command_joints(q_eq + np.clip(q - q_eq, -limit, limit))
        return True


def _at_workspace_limit(
    motion: Motion, state: EstimatorState | None, estimator: OnlineEstimator, cfg: OpenConfig
) -> bool:
    """Is a stall the arm's limit rather than the object's? The seed's test: the pose a
    little beyond the observed range (``extrapolate_m``) has no IK solution, or a joint is
    near its limit (the arm has no torque to spare there)."""
    robot = motion.robot
    q = np.asarray(robot.arm_state().positions, dtype=np.float64)
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    if np.any(q < lower + cfg.joint_margin_rad) or np.any(q > upper - cfg.joint_margin_rad):
        return True
    if state is None or state.model is None or state.model.kind == "rigid":
        return False
    model = state.model
    traj = np.asarray(estimator.trajectory())
    _, sign = opening_direction(model, traj)
    q_now = float(model.inverse(traj[-1]))
    speed = max(float(np.linalg.norm(np.asarray(model.tangent(q_now))[:3])), 1e-6)
    X_here = model.forward(q_now)
    X_beyond = model.forward(q_now + sign * cfg.extrapolate_m / speed)
    X_now = motion.X_world_gripper()
    # the pose beyond, with the current grasp offset
    X_target = X_beyond @ (X_here.inverse() @ X_now)
    sol = robot.inverse_kinematics(motion.to_base(X_target), q_seed=q)
    return sol is None


@dataclass(frozen=True, slots=True)
class CloseConfig:
    """Thresholds of closing along a model.

    Attributes
    ----------
    dt_s : control cycle.
    speed_m_s : speed of the equilibrium point along the model (revolute: at the handle).
    max_lead_m : largest distance of the equilibrium point ahead of the gripper.
    force_max_n : pushing-force limit.
    overshoot_m : the target lies this far beyond the closed configuration (pushes it shut).
    closed_tolerance_m : closer than this (at the handle) to the closed configuration is closed.
    stall_speed_m_s, stall_time_s : not moving for this long ends the closing.
    timeout_s : the closing may take at most this long.
    turn_with_model : the equilibrium orientation turns as the model predicts (with the
        grasp offset at the start); off by default: it is the measured orientation, so the
        wrist is compliant in rotation as while opening (the hand turned less than the part
        while opening, and the model's orientation at the closed end may be out of reach).
    ik_retries : cycles in a row without an IK solution for the next equilibrium point
        (each retried half as far ahead) before the closing ends at the workspace limit.
    stop_force_n : pushing at least this hard within ``closed_tolerance_m`` of closed is
        the closed end stop: the closing ends there (pushing on, the arm can turn to another
        posture and lose the handle, the hand then stalling short of closed).
    stop_settle_s : there the equilibrium is set to where the arm is and held up to this
        long, until the wrist force falls below half ``stop_force_n``.
    """

    dt_s: float = 0.01
    speed_m_s: float = 0.1
    max_lead_m: float = 0.08
    force_max_n: float = 45.0
    overshoot_m: float = 0.01
    closed_tolerance_m: float = 0.02
    stall_speed_m_s: float = 0.004
    stall_time_s: float = 0.8
    timeout_s: float = 40.0
    turn_with_model: bool = False
    ik_retries: int = 20
    stop_force_n: float = 20.0
    stop_settle_s: float = 1.0


@dataclass(frozen=True, slots=True, eq=False)
class CloseResult:
    """Outcome of a closing: failure (None = closed), configuration reached, trajectory."""

    failure: FailureMode | None
    q_reached: float
    trajectory: FloatArray
    detail: str


def close_along_model(
    motion: Motion,
    model: ArticulationModel,
    *,
    q_closed: float,
    config: CloseConfig | None = None,
) -> CloseResult:
    """Push the grasped handle along ``model`` back to ``q_closed``.

    The equilibrium point moves along the model at ``speed`` (gated by the pushing force),
    keeping the grasp orientation the model predicts, corrected by the offset between the
    current grasp and the model pose. Within ``closed_tolerance_m`` of closed, a push of
    ``stop_force_n`` or a stall is the closed end stop; a stall after the hand came within
    the tolerance is closed too (the hand may have lost the handle at the stop since).
    """
    cfg = config or CloseConfig()
    robot = motion.robot
    ctrl = motion.controller
    ctrl.reset()
    X = motion.X_world_gripper()
    q_now = float(model.inverse(X.as_array()))
    X_offset = model.forward(q_now).inverse() @ X
    sign = 1.0 if q_closed >= q_now else -1.0
    speed_per_q = max(float(np.linalg.norm(np.asarray(model.tangent(q_now))[:3])), 1e-6)
    q_goal = q_closed + sign * cfg.overshoot_m / speed_per_q
    tol_q = cfg.closed_tolerance_m / speed_per_q
    dq_step = cfg.speed_m_s * cfg.dt_s / speed_per_q
    max_lead_q = cfg.max_lead_m / speed_per_q
    q_cmd = q_now
    t0 = robot.now()
    poses: list[FloatArray] = []
    window: deque[tuple[float, float]] = deque()
    stalled_since: float | None = None
    misses = 0
    nearest = float("inf")  # the closest the hand came to closed, in q
    while True:
        now = robot.now()
        X = motion.X_world_gripper()
        poses.append(X.as_array())
        q_now = float(model.inverse(X.as_array()))
        remaining = (q_closed - q_now) * sign
        nearest = min(nearest, remaining)
        if remaining <= tol_q * 0.5:
            ctrl.hold()
            return CloseResult(None, q_now, np.array(poses), "closed")
        window.append((now, q_now))
        while window and now - window[0][0] > 0.3:
            window.popleft()
        span = now - window[0][0]
        speed = abs(q_now - window[0][1]) * speed_per_q / span if span > 0 else 0.0
        if span >= 0.15 and speed < cfg.stall_speed_m_s:
            stalled_since = now if stalled_since is None else stalled_since
            if now - stalled_since >= cfg.stall_time_s:
                ctrl.hold()
                if nearest <= tol_q:
                    return CloseResult(
                        None,
                        q_now,
                        np.array(poses),
                        f"closed (against the stop; came within {nearest * speed_per_q:.3f} m)",
                    )
                return CloseResult(
                    FailureMode.BLOCKED,
                    q_now,
                    np.array(poses),
                    f"stopped {remaining * speed_per_q:.3f} m before closed",
                )
        else:
            stalled_since = None
        if now - t0 > cfg.timeout_s:
            ctrl.hold()
            return CloseResult(FailureMode.TIMEOUT, q_now, np.array(poses), "closing timed out")
        f_world = X.rotation.apply(np.array(robot.wrist_wrench().force))
        tangent = np.asarray(model.tangent(q_now))[:3] * sign
        d = tangent / max(float(np.linalg.norm(tangent)), 1e-9)
        f_push = -float(np.dot(f_world, d))
        if remaining <= tol_q and f_push >= cfg.stop_force_n:
            # the equilibrium to where the hand is: it stops pushing into the stop, and
            # the impact settles (a follower started under it would stop at its force cap)
            ctrl.reset()
            t_settle = robot.now() + cfg.stop_settle_s
            while robot.now() < t_settle:
                ctrl.hold()
                robot.step(cfg.dt_s)
                if float(np.linalg.norm(robot.wrist_wrench().force)) < 0.5 * cfg.stop_force_n:
                    break
            return CloseResult(
                None,
                q_now,
                np.array(poses),
                f"closed (against the stop at {f_push:.0f} N, "
                f"{max(remaining, 0.0) * speed_per_q:.3f} m from the model's closed end)",
            )
        if f_push < cfg.force_max_n:
            q_cmd = q_cmd + sign * dq_step
        # never more than max_lead ahead of the handle, never past the goal
        q_cmd = q_now + sign * float(np.clip((q_cmd - q_now) * sign, 0.0, max_lead_q))
        if (q_cmd - q_goal) * sign > 0:
            q_cmd = q_goal
        X_eq = model.forward(q_cmd) @ X_offset
        if not cfg.turn_with_model:
            X_eq = Pose(X_eq.position, X.quaternion)
        if ctrl.command(motion.to_base(X_eq)):
            misses = 0
        else:
            # no IK that far ahead: retry nearer the hand, hold meanwhile
            misses += 1
            q_cmd = q_now + (q_cmd - q_now) / 2
            ctrl.hold()
            if misses > cfg.ik_retries:
                return CloseResult(
                    FailureMode.WORKSPACE_LIMIT,
                    q_now,
                    np.array(poses),
                    "no IK solution along the closing path",
                )
        robot.step(cfg.dt_s)
