"""Closing along a model ends at the closed end stop (the kinematic double with a wall)."""

from __future__ import annotations

import numpy as np

from articulation import FloatArray, Pose, PrismaticModel
from robot_iface.robot import Wrench
from robot_iface.skills import CloseConfig, CollisionWorld, Motion, close_along_model
from tests.robot_iface.fakes import KinematicRobot


class _DrawerStop(KinematicRobot):
    """The double holding a drawer whose front stops the hand at ``x = wall``: pushed on
    there for 0.3 s, the arm turns to another posture and loses the handle, the hand 3 cm
    back (as a real arm pushing on at an end stop can)."""

    def __init__(self, wall: float) -> None:
        super().__init__()
        self.wall = wall
        self.pushing_s = 0.0
        self.lost = False
        self._force = np.zeros(3)

    def step(self, dt_s: float) -> None:
        q_old = self._q.copy()
        super().step(dt_s)
        X = self.forward_kinematics()
        if X.position[0] <= self.wall:
            self._force = np.zeros(3)
            return
        self._q, self._dq = q_old, np.zeros(6)  # the front stops the hand
        if self.lost:
            return
        self.pushing_s += dt_s
        # the front pushes back (-x in the world), in the gripper frame
        self._force = X.rotation.inv().apply(np.array([-40.0, 0.0, 0.0]))
        if self.pushing_s > 0.3:
            self.lost, self._force = True, np.zeros(3)
            back = Pose(X.position - np.array([0.03, 0.0, 0.0]), X.quaternion)
            q = self.inverse_kinematics(back)
            assert q is not None
            self._q = self._q_eq = np.asarray(q, dtype=float)
            self._width = 0.08
            self.wall -= 0.03

    def wrist_wrench(self) -> Wrench:
        return Wrench(self._force.copy(), np.zeros(3))


def test_a_push_at_the_closed_end_stop_is_closed_not_blocked_short_of_it() -> None:
    robot = _DrawerStop(wall=0.0)
    motion = Motion(robot, world=CollisionWorld(), rng=np.random.default_rng(2))
    X0 = motion.X_world_gripper()
    robot.wall = float(X0.position[0]) + 0.1  # the stop, 10 cm ahead of the hand
    # the learned closed end lies 1.2 cm beyond the stop (within the 2 cm tolerance)
    X_closed = Pose(X0.position + np.array([0.112, 0.0, 0.0]), X0.quaternion)
    model = PrismaticModel(X_closed.position, (-1.0, 0.0, 0.0), has_orientation=False)
    result = close_along_model(motion, model, q_closed=0.0, config=CloseConfig())
    assert result.failure is None, result.detail
    assert "against the stop" in result.detail
    # it stopped at the stop, before pushing on long enough to lose the handle
    assert not robot.lost
    assert abs(result.q_reached - 0.012) < 0.005
    # and it stopped pushing: the equilibrium is where the hand is
    q_eq: FloatArray = motion.controller.q_equilibrium
    assert np.max(np.abs(q_eq - robot.arm_state().positions)) < 0.02
