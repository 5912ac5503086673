"""Arm motions shared by the skills: planned joint moves, straight Cartesian moves, retreat."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from articulation import ArticulationModel, FloatArray, Pose
from robot_iface.control import (
    EquilibriumPointController,
    ImpedanceConfig,
    JointTrajectoryFollower,
    PidConfig,
)
from robot_iface.robot import Robot
from robot_iface.skills._geometry import (
    PART_SUFFIX,
    CollisionWorld,
    RobotGeometry,
    default_geometry,
)
from robot_iface.skills._planner import PlannerConfig, plan_joint_path

__all__ = ["HeldPart", "Motion", "MotionConfig"]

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
    part_grasp_radius_m : a grasp within this of a moving part's box (a drawer, a door leaf)
        holds that part: it moves with the hand, and is left where the hand lets go.
    self_margin_m : clearance kept between the arm and the robot's own body.
    escape_retreat_m : when no collision-free path home exists after the retreat, or the
        guarded retraction met something, the hand backs off this much further before
        planning again.
    guard_force_n : a planned joint move stops when the wrist force changes by more than
        this (N) from its start (contact the perceived world did not predict).
    planner : the joint-space planner's parameters.
    pid : the joint-space follower's parameters.
    impedance : gains of the equilibrium-point controller.
    """

    dt_s: float = 0.01
    cartesian_speed_m_s: float = 0.1
    retreat_m: float = 0.12
    settle_s: float = 0.3
    goal_tolerance_rad: float = 0.06
    part_grasp_radius_m: float = 0.12
    self_margin_m: float = 0.01
    escape_retreat_m: float = 0.08
    guard_force_n: float = 15.0
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    pid: PidConfig = field(default_factory=PidConfig)
    impedance: ImpedanceConfig = field(default_factory=ImpedanceConfig)


@dataclass(slots=True, eq=False)
class HeldPart:
    """A moving part held by the gripper: its box in a collision world, and how it moves.

    Attributes
    ----------
    name : the box's name (``iri + PART_SUFFIX``).
    world : the collision world holding the box.
    X_world_box : the box pose when grasped.
    X_world_gripper : the gripper pose when grasped.
    model : the part's articulation model, once known (else the hand's motion moves it).
    """

    name: str
    world: CollisionWorld
    X_world_box: Pose
    X_world_gripper: Pose
    model: ArticulationModel | None = None

    def pose_now(self, X_world_gripper: Pose) -> Pose:
        """Where the box is when the gripper is at ``X_world_gripper``."""
        if self.model is not None:
            q0 = float(self.model.inverse(self.X_world_gripper.as_array()))
            q1 = float(self.model.inverse(X_world_gripper.as_array()))
            T = self.model.forward(q1) @ self.model.forward(q0).inverse()
        else:
            T = X_world_gripper @ self.X_world_gripper.inverse()
            angle = float(np.linalg.norm(T.rotation.as_rotvec()))
            if angle < np.radians(10.0):  # a drawer: the hand's small turns are compliance
                T = Pose(X_world_gripper.position - self.X_world_gripper.position)
        return T @ self.X_world_box


class Motion:
    """Planned and straight-line arm motions of one robot against its perceived world.

    Parameters
    ----------
    robot : the robot.
    world : obstacles as perceived (map boxes, point cloud), world frame.
    geometry : collision spheres of the arm (default: every link from the arm's kinematics,
        ``default_geometry``; the hand alone for an arm it does not know).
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
        self.geometry = geometry or default_geometry(robot)
        self.held: HeldPart | None = None
        #: why the last ``move_joints`` stopped early: None, "no_path" or "contact".
        self.last_stop: str | None = None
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
        """State checker of the arm against ``world`` (default: the whole perceived world)
        and against the robot's own body."""
        w = world or self.world
        X_wb = self.robot.base_pose().as_pose()

        def free(q: FloatArray) -> bool:
            kitchen, body = self.clearances(q, w, X_wb)
            return kitchen >= w.margin_m and body >= self.config.self_margin_m

        return free

    def clearances(
        self, q: FloatArray, world: CollisionWorld | None = None, X_world_base: Pose | None = None
    ) -> tuple[float, float]:
        """(kitchen, body): the arm's smallest gap (metres) to the perceived world and to the
        robot's own body at joint positions ``q``."""
        w = world or self.world
        X_wb = X_world_base or self.robot.base_pose().as_pose()
        sph = np.array(self.geometry.spheres_base(np.asarray(q, dtype=np.float64)))
        sph[:, :3] = X_wb.transform_points(sph[:, :3])
        return w.clearance(sph), float(self.geometry.self_clearance(q))

    def plan(self, q_goal: FloatArray, *, world: CollisionWorld | None = None) -> FloatArray | None:
        """A collision-free joint path (M, n) from now to ``q_goal``, or None.

        The whole arm is checked against ``world`` (default: the perceived world) and the
        robot's body. A start or goal already closer than the margin (the hand beside a front
        after a release) may still move: each clearance is relaxed to what the worse of the
        two has, less 1 cm.
        """
        q0 = np.asarray(self.robot.arm_state().positions, dtype=np.float64)
        qg = np.asarray(q_goal, dtype=np.float64)
        lo, hi = self.robot.arm_joint_limits()
        w = world or self.world
        X_wb = self.robot.base_pose().as_pose()
        k0, b0 = self.clearances(q0, w, X_wb)
        kg, bg = self.clearances(qg, w, X_wb)
        need_k = min(w.margin_m, k0 - 0.01, kg - 0.01)
        need_b = min(self.config.self_margin_m, b0 - 0.01, bg - 0.01)

        def free(q: FloatArray) -> bool:
            k, b = self.clearances(q, w, X_wb)
            return k >= need_k and b >= need_b

        path = plan_joint_path(
            q0, qg, free=free, lower=lo, upper=hi, rng=self.rng, config=self.config.planner
        )
        if path is None:
            _log.info(
                "no collision-free joint path (start clearance %.3f m, body %.3f m; goal %.3f,"
                " %.3f)",
                k0,
                b0,
                kg,
                bg,
            )
        return path

    def move_joints(self, q_goal: FloatArray, *, world: CollisionWorld | None = None) -> bool:
        """Plan a collision-free joint path to ``q_goal`` (``plan``) and follow it, guarded:
        a wrist force change above ``guard_force_n`` (the arm met something the perceived
        world did not hold, or drags a part) stops it (``last_stop == "contact"``).

        False if no path was found or the arm did not get there.
        """
        self.last_stop = None
        path = self.plan(q_goal, world=world)
        if path is None:
            self.last_stop = "no_path"
            return False
        f0 = np.asarray(self.robot.wrist_wrench().force, dtype=np.float64).copy()
        limit = self.config.guard_force_n

        def guard(_state: object) -> str | None:
            f = np.asarray(self.robot.wrist_wrench().force) - f0
            return "contact" if float(np.linalg.norm(f)) > limit else None

        result = self.follower.follow(path, dt_s=self.config.dt_s, abort=guard)
        if result.stop_reason == "contact":
            self.last_stop = "contact"
            self.controller.reset(np.asarray(self.robot.arm_state().positions))
            self.controller.hold()
            _log.info("guarded joint move stopped by contact")
            return False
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

    # the part in the hand -------------------------------------------------------------------
    def grasped(self) -> HeldPart | None:
        """Note that the gripper now holds the nearest moving part's box (if any is within
        ``part_grasp_radius_m``); it is moved where the hand lets go (``released``)."""
        X = self.X_world_gripper()
        parts = [b for b in self.world.boxes if b.name.endswith(PART_SUFFIX)]
        self.held = None
        if parts:
            d = [float(b.distance(X.position[None, :])[0]) for b in parts]
            i = int(np.argmin(d))
            if d[i] <= self.config.part_grasp_radius_m:
                self.held = HeldPart(parts[i].name, self.world, parts[i].X_world_box, X)
        return self.held

    def part_follows(self, model: ArticulationModel) -> None:
        """The held part moves along ``model`` (its box is placed by the model on release)."""
        if self.held is not None:
            self.held.model = model

    def released(self) -> None:
        """The gripper let go: leave the held part's box where the part is now."""
        held, self.held = self.held, None
        if held is None:
            return
        X_box = held.pose_now(self.X_world_gripper())
        for w in {id(held.world): held.world, id(self.world): self.world}.values():
            if w.box(held.name) is not None:
                w.move_box(held.name, X_box)
        _log.info("part %s left at %s", held.name, np.round(X_box.position, 3))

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

    def retreat(self, distance_m: float | None = None) -> bool:
        """Back the gripper off along its approach axis (its -z). True if it got at least
        half way.

        A straight equilibrium move first; if that stops short (no IK along the line), a
        short joint-space move to an IK solution of the end pose, then of half of it.
        """
        d = self.config.retreat_m if distance_m is None else distance_m
        X0 = self.X_world_gripper()

        def backed() -> float:
            return float(-(X0.inverse() @ self.X_world_gripper()).position[2])

        self.move_straight(X0 @ Pose(np.array([0.0, 0.0, -d])))
        if backed() >= 0.5 * d:
            return True
        q_now = np.asarray(self.robot.arm_state().positions, dtype=np.float64)
        for frac in (1.0, 0.5):
            X = X0 @ Pose(np.array([0.0, 0.0, -frac * d]))
            q = self.robot.inverse_kinematics(self.to_base(X), q_seed=q_now)
            if q is None or float(np.max(np.abs(np.asarray(q) - q_now))) > 1.0:
                continue
            self.follower.follow(np.linspace(q_now, np.asarray(q), 5), dt_s=self.config.dt_s)
            self.controller.reset(np.asarray(self.robot.arm_state().positions))
            if backed() >= 0.5 * frac * d:
                return True
        _log.info("the hand backed off only %.3f m of %.3f m", backed(), d)
        return backed() >= 0.5 * d

    def hold(self, seconds: float) -> None:
        """Hold the current equilibrium for ``seconds``."""
        t_end = self.robot.now() + seconds
        while self.robot.now() < t_end:
            self.controller.hold()
            self.robot.step(self.config.dt_s)

    def safe_stop(self, q_home: FloatArray | None) -> None:
        """The safe state: gripper opened, hand backed off, arm retracted, base still.

        The retraction is planned (whole arm against the perceived world, the released part
        where it was left); without a plan the hand backs off further and plans again, and
        only then moves straight in joint space, slowly.
        """
        self.controller.reset()
        self.controller.hold()
        self.robot.open_gripper()
        self.released()
        self.retreat()
        if q_home is not None and not self.move_joints(q_home):
            self.robot.open_gripper()
            self.retreat(self.config.escape_retreat_m)
            if not self.move_joints(q_home):
                _log.info("no collision-free retraction: straight in joint space")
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
