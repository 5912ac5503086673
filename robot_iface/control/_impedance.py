"""Cartesian equilibrium-point impedance control through the arm's joint impedance.

The robot only offers a joint-space impedance command (``Robot.command_arm``). A Cartesian
equilibrium point ``X_base_eq`` becomes a joint equilibrium through inverse kinematics
(seeded with the previous equilibrium, so the solution stays on one branch); the force the
gripper exerts then emerges from the offset between equilibrium and actual pose, limited by
the arm's torque limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from articulation import FloatArray, Pose
from articulation.errors import InvalidInputError
from robot_iface.robot import Robot

__all__ = ["EquilibriumPointController", "ImpedanceConfig"]


@dataclass(frozen=True, slots=True)
class ImpedanceConfig:
    """Gains of the joint impedance behind the Cartesian equilibrium-point controller.

    Attributes
    ----------
    stiffness : N m / rad, per joint (7 values) -- defaults suit a Panda-class arm: stiff
        shoulder, softer wrist, so a hand offset of ~2 cm pulls with ~10-20 N.
    damping : N m s / rad, per joint.
    max_joint_step_rad : largest change of the joint equilibrium per command (rad); larger
        jumps (an IK branch flip) are clipped, so a bad IK solution cannot yank the arm.
    max_ik_jump_rad : an IK solution further than this from the previous equilibrium is
        treated as a branch flip and rejected (the command is not sent).
    """

    stiffness: tuple[float, ...] = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
    damping: tuple[float, ...] = (40.0, 40.0, 40.0, 40.0, 15.0, 10.0, 5.0)
    max_joint_step_rad: float = 0.08
    max_ik_jump_rad: float = 1.0

    def __post_init__(self) -> None:
        if len(self.stiffness) != len(self.damping):
            raise InvalidInputError(
                "stiffness and damping must have the same length "
                f"(got {len(self.stiffness)} and {len(self.damping)})"
            )
        if min(self.stiffness) < 0 or min(self.damping) < 0:
            raise InvalidInputError("stiffness and damping must be >= 0")
        if self.max_joint_step_rad <= 0 or self.max_ik_jump_rad <= 0:
            raise InvalidInputError("max_joint_step_rad and max_ik_jump_rad must be > 0")

    def gains(self, n: int) -> tuple[FloatArray, FloatArray]:
        """(n,) stiffness and damping arrays (a shorter tuple is padded with its last value)."""

        def pad(values: tuple[float, ...]) -> FloatArray:
            out = np.full(n, values[-1], dtype=np.float64)
            m = min(n, len(values))
            out[:m] = values[:m]
            return out

        return pad(self.stiffness), pad(self.damping)


class EquilibriumPointController:
    """Move the arm's Cartesian equilibrium point; the impedance does the rest.

    Parameters
    ----------
    robot : any ``Robot``.
    config : gains and safety clips.
    """

    def __init__(self, robot: Robot, config: ImpedanceConfig | None = None) -> None:
        self._robot = robot
        self.config = config or ImpedanceConfig()
        n = len(robot.arm_joint_names)
        self._stiffness, self._damping = self.config.gains(n)
        self._q_eq = np.array(robot.arm_state().positions, dtype=np.float64)
        self._lower, self._upper = (
            np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits()
        )

    @property
    def q_equilibrium(self) -> FloatArray:
        """(n,) the joint equilibrium last commanded, radians."""
        return self._q_eq.copy()

    def reset(self, q: FloatArray | None = None) -> None:
        """Restart from ``q`` (default: the measured joints), e.g. after a grasp."""
        src = self._robot.arm_state().positions if q is None else q
        self._q_eq = np.array(src, dtype=np.float64)

    def hold(self) -> None:
        """Command the current equilibrium again."""
        self._send(self._q_eq)

    def command(self, X_base_eq: Pose) -> bool:
        """Move the equilibrium to ``X_base_eq`` (gripper frame in the base frame).

        Returns False, and sends nothing, if IK finds no solution near the current one.
        """
        q = self._robot.inverse_kinematics(X_base_eq, q_seed=self._q_eq)
        if q is None:
            return False
        q = np.asarray(q, dtype=np.float64)
        if float(np.max(np.abs(q - self._q_eq))) > self.config.max_ik_jump_rad:
            return False
        step = np.clip(
            q - self._q_eq, -self.config.max_joint_step_rad, self.config.max_joint_step_rad
        )
        self._send(self._q_eq + step)
        return True

    def command_joints(self, q_eq: FloatArray) -> None:
        """Send a joint equilibrium directly (clipped to the joint limits)."""
        self._send(np.asarray(q_eq, dtype=np.float64))

    def _send(self, q_eq: FloatArray) -> None:
        q_eq = np.clip(q_eq, self._lower, self._upper)
        self._q_eq = q_eq
        self._robot.command_arm(q_eq, stiffness=self._stiffness, damping=self._damping)
