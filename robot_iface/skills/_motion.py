"""Arm motions shared by the skills: planned joint moves, straight Cartesian moves, retreat."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import FloatArray, Pose
from robot_iface.control import (
    EquilibriumPointController,
    ImpedanceConfig,
    JointTrajectoryFollower,
    PidConfig,
)
from robot_iface.robot import Robot
from robot_iface.skills._geometry import CollisionWorld, GripperGeometry, RobotGeometry
from robot_iface.skills._planner import PlannerConfig, arm_state_checker, plan_joint_path

__all__ = ["Motion", "MotionConfig"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class MotionConfig:
    """Parameters of approach, retreat and transfer motions.

    Attributes
    ----------
    dt_s : control cycle, seconds.
    cartesian_speed_m_s : speed of straight-line equilibrium moves.
    retreat_m : how far the gripper backs off along its approach axis before a transfer.
    settle_s : time to let the arm settle after a straight move.
    goal_tolerance_rad : a planned move that ends within this of its goal (every joint)
        counts as done even if the follower did not settle within its own tolerance.
    planner : the joint-space planner's parameters.
    pid : the joint-space follower's parameters.
    impedance : gains of the equilibrium-point controller.
    """

    dt_s: float = 0.01
    cartesian_speed_m_s: float = 0.1
    retreat_m: float = 0.12
    settle_s: float = 0.3
    goal_tolerance_rad: float = 0.06
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    pid: PidConfig = field(default_factory=PidConfig)
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)


class Motion:
    """Planned and straight-line arm motions of one robot against its perceived world.

    Parameters
    ----------
    robot : the robot.
    world : obstacles as perceived (map boxes, point cloud), world frame.
    geometry : collision spheres of the arm (default: hand and wrist from FK).
    rng : seeded generator for the planner.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        world: CollisionWorld | None = None,
        geometry: RobotGeometry | None = None,
        rng: np.random.Generator,
        config: MotionConfig | None = None,
    ) -> None:
        self.robot = robot
        self.world = world or CollisionWorld()
        self.geometry = geometry or GripperGeometry(robot)
        self.rng = rng
        self.config = config or MotionConfig()
        self.controller = EquilibriumPointController(robot, self.config.impedance)
        self.follower = JointTrajectoryFollower(robot, self.config.pid)

    def X_world_gripper(self) -> Pose:
        """The gripper pose now, from forward kinematics and the localised base."""
        return self.robot.base_pose().as_pose() @ self.robot.forward_kinematics()

    def to_base(self, X_world: Pose) -> Pose:
        """A world-frame pose in the current base frame."""
        return self.robot.base_pose().as_pose().inverse() @ X_world

    def free_checker(self, world: CollisionWorld | None = None) -> Callable[[FloatArray], bool]:
        """State checker of the arm against ``world`` (default: the whole perceived world)."""
        return arm_state_checker(
            self.geometry, world or self.world, self.robot.base_pose().as_pose()
        )

    def move_joints(self, q_goal: FloatArray, *, world: CollisionWorld | None = None) -> bool:
        """Plan a collision-free joint path to ``q_goal`` and follow it. False if none/failed.

        If the start itself is in collision (e.g. the hand next to a front after a grasp),
        the planner ignores obstacles for the first straight segment of ``retreat``; callers
        retreat first.
        """
        q0 = np.asarray(self.robot.arm_state().positions, dtype=np.float64)
        lo, hi = self.robot.arm_joint_limits()
        w = world or self.world
        X_wb = self.robot.base_pose().as_pose()

        def clearance(q: FloatArray) -> float:
            sph = np.array(self.geometry.spheres_base(q))
            sph[:, :3] = X_wb.transform_points(sph[:, :3])
            return w.clearance(sph)

        # a start or goal already closer than the margin (the hand beside a front) may still
        # move: the allowed clearance is relaxed to what the worse of the two has, less 1 cm
        need = min(w.margin_m, clearance(q0) - 0.01, clearance(np.asarray(q_goal)) - 0.01)

        def free(q: FloatArray) -> bool:
            return clearance(q) >= need

        path = plan_joint_path(
            q0,
            np.asarray(q_goal),
            free=free,
            lower=lo,
            upper=hi,
            rng=self.rng,
            config=self.config.planner,
        )
        if path is None:
            _log.info("no collision-free joint path (start clearance %.3f m)", clearance(q0))
            return False
        result = self.follower.follow(path, dt_s=self.config.dt_s)
        self.controller.reset(np.asarray(self.robot.arm_state().positions))
        self.controller.command_joints(path[-1])
        err = float(np.max(np.abs(np.asarray(self.robot.arm_state().positions) - path[-1])))
        if not result.completed:
            _log.info(
                "joint path not completed: %s, error %.3f rad, q %s goal %s",
                result.stop_reason,
                err,
                np.round(self.robot.arm_state().positions, 2),
                np.round(path[-1], 2),
            )
        return result.completed or err < self.config.goal_tolerance_rad

    def move_straight(
        self,
        X_world_target: Pose,
        *,
        speed_m_s: float | None = None,
        stop: Callable[[], bool] | None = None,
        timeout_s: float = 10.0,
    ) -> tuple[bool, bool]:
        """Move the equilibrium point along a straight line to ``X_world_target``.

        Returns (reached, stopped): ``stopped`` is True if ``stop()`` ended the motion early.
        """
        cfg = self.config
        speed = speed_m_s or cfg.cartesian_speed_m_s
        start = self.X_world_gripper()
        X_base_start = self.to_base(start)
        X_base_goal = self.to_base(X_world_target)
        dist = float(np.linalg.norm(X_base_goal.position - X_base_start.position))
        n = max(1, int(np.ceil(dist / (speed * cfg.dt_s))))
        self.controller.reset()
        rot_a, rot_b = X_base_start.rotation, X_base_goal.rotation
        from scipy.spatial.transform import Rotation, Slerp

        slerp = Slerp([0.0, 1.0], Rotation.concatenate([rot_a, rot_b]))
        for i in range(1, n + 1):
            s = i / n
            pos = X_base_start.position + s * (X_base_goal.position - X_base_start.position)
            if not self.controller.command(Pose(pos, slerp([s]).as_quat()[0])):
                return False, False
            self.robot.step(cfg.dt_s)
            if stop is not None and stop():
                return False, True
        t_end = self.robot.now() + min(timeout_s, cfg.settle_s)
        while self.robot.now() < t_end:
            self.controller.command(X_base_goal)
            self.robot.step(cfg.dt_s)
            if stop is not None and stop():
                return False, True
        err = float(np.linalg.norm(self.X_world_gripper().position - X_world_target.position))
        return err < 0.02, False

    def retreat(self, distance_m: float | None = None) -> None:
        """Back the gripper off along its approach axis (its -z)."""
        d = self.config.retreat_m if distance_m is None else distance_m
        X = self.X_world_gripper()
        self.move_straight(X @ Pose(np.array([0.0, 0.0, -d])))

    def hold(self, seconds: float) -> None:
        """Hold the current equilibrium for ``seconds``."""
        t_end = self.robot.now() + seconds
        while self.robot.now() < t_end:
            self.controller.hold()
            self.robot.step(self.config.dt_s)

    def safe_stop(self, q_home: FloatArray | None) -> None:
        """The safe state: gripper opened, hand backed off, arm retracted, base still."""
        self.controller.reset()
        self.controller.hold()
        self.robot.open_gripper()
        self.retreat()
        if q_home is not None and not self.move_joints(q_home):
            # no collision-free plan from here: retract straight in joint space, slowly
            q0 = np.asarray(self.robot.arm_state().positions)
            self.follower.follow(np.linspace(q0, np.asarray(q_home), 10), dt_s=self.config.dt_s)
        self.controller.reset()
        if q_home is not None:
            self.controller.command_joints(np.asarray(q_home))
        else:
            self.controller.hold()
        self.settle()

    def settle(self, *, speed_rad_s: float = 0.05, timeout_s: float = 2.0) -> None:
        """Hold until every joint moves slower than ``speed_rad_s`` (or ``timeout_s``)."""
        t_end = self.robot.now() + timeout_s
        while self.robot.now() < t_end:
            if float(np.max(np.abs(self.robot.arm_state().velocities))) < speed_rad_s:
                return
            self.controller.hold()
            self.robot.step(self.config.dt_s)
