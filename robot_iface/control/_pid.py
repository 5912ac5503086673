"""Joint-space PID trajectory follower on top of the joint impedance command."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import FloatArray
from articulation.errors import InvalidInputError
from robot_iface.control._impedance import ImpedanceConfig
from robot_iface.robot import JointState, Robot

__all__ = ["FollowResult", "JointTrajectoryFollower", "PidConfig", "time_parameterize"]


@dataclass(frozen=True, slots=True)
class PidConfig:
    """Gains and limits of the joint-space follower.

    The reference ``q_ref(t)`` is tracked by adding a PID correction to the impedance
    equilibrium: ``q_eq = q_ref + kp e + ki int(e) + kd de/dt`` with ``e = q_ref - q``.

    Attributes
    ----------
    kp, ki, kd : dimensionless, 1/s, s.
    integral_limit_rad : anti wind-up clip of ``int(e)`` per joint (rad s).
    max_velocity_rad_s : joint speed used to time the trajectory.
    settle_tolerance_rad : the goal is reached when every joint is within this.
    settle_timeout_s : extra time allowed after the reference ends.
    """

    kp: float = 0.6
    ki: float = 0.8
    kd: float = 0.0
    integral_limit_rad: float = 0.1
    max_velocity_rad_s: float = 0.4
    settle_tolerance_rad: float = 0.02
    settle_timeout_s: float = 2.0
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)

    def __post_init__(self) -> None:
        if min(self.kp, self.ki, self.kd, self.integral_limit_rad) < 0:
            raise InvalidInputError("PID gains and integral limit must be >= 0")
        if self.max_velocity_rad_s <= 0 or self.settle_tolerance_rad <= 0:
            raise InvalidInputError("max_velocity_rad_s and settle_tolerance_rad must be > 0")


@dataclass(frozen=True, slots=True, eq=False)
class FollowResult:
    """What happened while following a joint trajectory.

    Attributes
    ----------
    completed : True if the last waypoint was reached within tolerance.
    reached_index : index of the last waypoint passed (-1 if none).
    max_error_rad : largest tracking error over the run.
    stop_reason : None, or the string returned by the abort check.
    duration_s : robot time spent.
    """

    completed: bool
    reached_index: int
    max_error_rad: float
    stop_reason: str | None
    duration_s: float


def time_parameterize(waypoints: FloatArray, max_velocity_rad_s: float) -> FloatArray:
    """(M,) times (s) at which each waypoint is due, the slowest joint at ``max_velocity``."""
    w = np.asarray(waypoints, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 1:
        raise InvalidInputError(f"waypoints must have shape (M, n) with M >= 1 (got {w.shape})")
    seg = (
        np.max(np.abs(np.diff(w, axis=0)), axis=1) / max_velocity_rad_s
        if len(w) > 1
        else np.zeros(0)
    )
    return np.concatenate([[0.0], np.cumsum(np.maximum(seg, 1e-3))])


#: Called at each waypoint with (index, joint state); perception records clouds there.
WaypointHook = Callable[[int, JointState], None]
#: Called every cycle; returns a reason string to stop, or None.
AbortCheck = Callable[[JointState], str | None]


class JointTrajectoryFollower:
    """Follow joint waypoints with a PID on top of the impedance command."""

    def __init__(self, robot: Robot, config: PidConfig | None = None) -> None:
        self._robot = robot
        self.config = config or PidConfig()
        n = len(robot.arm_joint_names)
        self._stiffness, self._damping = self.config.impedance.gains(n)
        self._lower, self._upper = (
            np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits()
        )

    def follow(
        self,
        waypoints: FloatArray,
        *,
        dt_s: float = 0.01,
        on_waypoint: WaypointHook | None = None,
        abort: AbortCheck | None = None,
    ) -> FollowResult:
        """Track ``waypoints`` (M, n) radians; blocks until done, aborted or timed out."""
        w = np.asarray(waypoints, dtype=np.float64)
        n = len(self._stiffness)
        if w.ndim != 2 or w.shape[1] != n or not np.all(np.isfinite(w)):
            raise InvalidInputError(f"waypoints must have shape (M, {n}), finite (got {w.shape})")
        if dt_s <= 0:
            raise InvalidInputError(f"dt_s must be > 0 (got {dt_s})")
        cfg = self.config
        times = time_parameterize(w, cfg.max_velocity_rad_s)
        t0 = self._robot.now()
        integral = np.zeros(n)
        prev_err = np.zeros(n)
        reached = -1
        max_err = 0.0
        t = 0.0
        end_t = float(times[-1]) + cfg.settle_timeout_s
        while True:
            state = self._robot.arm_state()
            q = np.asarray(state.positions)
            settled = float(np.max(np.abs(w[-1] - q))) <= cfg.settle_tolerance_rad
            # a waypoint is passed once its reference time is over; the last one also needs
            # the arm to have settled on it
            while reached + 1 < len(w) and times[reached + 1] <= t + 1e-9:
                if reached + 1 == len(w) - 1 and not settled:
                    break
                reached += 1
                if on_waypoint is not None:
                    on_waypoint(reached, state)
            if abort is not None:
                reason = abort(state)
                if reason is not None:
                    return FollowResult(False, reached, max_err, reason, self._robot.now() - t0)
            q_ref = np.array([np.interp(t, times, w[:, j]) for j in range(n)])
            err = q_ref - q
            max_err = max(max_err, float(np.max(np.abs(err))))
            if reached == len(w) - 1:
                return FollowResult(True, reached, max_err, None, self._robot.now() - t0)
            if t > end_t:
                return FollowResult(False, reached, max_err, "timeout", self._robot.now() - t0)
            integral = np.clip(
                integral + err * dt_s, -cfg.integral_limit_rad, cfg.integral_limit_rad
            )
            deriv = (err - prev_err) / dt_s
            prev_err = err
            q_cmd = q_ref + cfg.kp * err + cfg.ki * integral + cfg.kd * deriv
            q_cmd = np.clip(q_cmd, self._lower, self._upper)
            self._robot.command_arm(q_cmd, stiffness=self._stiffness, damping=self._damping)
            self._robot.step(dt_s)
            t += dt_s
