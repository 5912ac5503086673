"""The ``Robot`` protocol: all that skills, controllers and tasks may use of a robot.

A real mobile manipulator is another implementation of this protocol; the PyBullet robot
in ``robot_iface.sim`` is one. Nothing here exposes simulator ground truth.

Frames
------
``world``   the map frame (z up, floor at z = 0).
``base``    the mobile base: origin on the floor under the base centre, x forward.
``gripper`` the tool frame between the fingertips: z along the approach direction,
            y along the finger closing direction.
``camera``  the optical frame of the head camera: x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError

__all__ = [
    "BasePose",
    "CameraIntrinsics",
    "JointState",
    "RGBDFrame",
    "Robot",
    "Wrench",
]


@dataclass(frozen=True, slots=True, eq=False)
class BasePose:
    """Planar pose of the base in the world frame: x, y (metres) and yaw (radians)."""

    x: float
    y: float
    yaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise InvalidInputError(f"base pose {name} must be finite (got {value})")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "yaw", float(np.arctan2(np.sin(self.yaw), np.cos(self.yaw))))

    def as_pose(self) -> Pose:
        """``X_world_base`` as a 3D pose on the floor."""
        return Pose.from_xyz_rpy((self.x, self.y, 0.0), (0.0, 0.0, self.yaw))

    def as_array(self) -> FloatArray:
        """(3,) ``x y yaw``."""
        return np.array([self.x, self.y, self.yaw])


@dataclass(frozen=True, slots=True, eq=False)
class JointState:
    """Arm joint state from the encoders: positions (rad), velocities (rad/s), efforts (N m)."""

    positions: FloatArray
    velocities: FloatArray
    efforts: FloatArray

    def __post_init__(self) -> None:
        n = np.asarray(self.positions).shape[0]
        for name in ("positions", "velocities", "efforts"):
            object.__setattr__(self, name, readonly(getattr(self, name), (n,), name=name))


@dataclass(frozen=True, slots=True, eq=False)
class Wrench:
    """Force (N) and torque (N m) measured at the wrist, expressed in ``frame``.

    The sign convention is the force the environment exerts on the gripper.
    """

    force: FloatArray
    torque: FloatArray
    frame: str = "gripper"

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", readonly(self.force, (3,), name="force"))
        object.__setattr__(self, "torque", readonly(self.torque, (3,), name="torque"))


@dataclass(frozen=True, slots=True, eq=False)
class CameraIntrinsics:
    """Pinhole intrinsics and the sensor's valid depth range."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    min_depth_m: float = 0.5
    max_depth_m: float = 4.0

    def matrix(self) -> FloatArray:
        """(3, 3) camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, slots=True, eq=False)
class RGBDFrame:
    """One registered colour + depth image.

    Attributes
    ----------
    rgb : (H, W, 3) uint8.
    depth_m : (H, W) float32, metres along the optical axis; NaN where there is no return.
    intrinsics : the camera model.
    X_world_camera : pose of the optical frame in the world frame at capture time.
    stamp_s : robot clock, seconds.
    """

    rgb: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    intrinsics: CameraIntrinsics
    X_world_camera: Pose
    stamp_s: float = 0.0
    extras: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        rgb = np.array(self.rgb, dtype=np.uint8, copy=True)
        depth = np.array(self.depth_m, dtype=np.float32, copy=True)
        if rgb.shape != (h, w, 3):
            raise InvalidInputError(f"rgb must have shape ({h}, {w}, 3) (got {rgb.shape})")
        if depth.shape != (h, w):
            raise InvalidInputError(f"depth_m must have shape ({h}, {w}) (got {depth.shape})")
        rgb.setflags(write=False)
        depth.setflags(write=False)
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth_m", depth)

    def points_camera(self) -> FloatArray:
        """(H, W, 3) float64 organised cloud in the optical frame, metres; NaN without return."""
        k = self.intrinsics
        v, u = np.mgrid[0 : k.height, 0 : k.width]
        z = self.depth_m.astype(np.float64)
        return np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=-1)

    def point_cloud(self, X_frame_world: Pose | None = None) -> FloatArray:
        """(N, 3) valid points, metres, in the world frame or in ``frame`` given ``X_frame_world``.

        For the base frame pass ``base_pose.as_pose().inverse()``.
        """
        pts = self.points_camera().reshape(-1, 3)
        pts = pts[np.isfinite(pts[:, 2])]
        X = self.X_world_camera if X_frame_world is None else X_frame_world @ self.X_world_camera
        return X.transform_points(pts)


@runtime_checkable
class Robot(Protocol):
    """A mobile manipulator: holonomic base, torso, 7-DoF arm, gripper, F/T sensor, RGB-D head.

    Calls that move the robot are commands; ``step`` advances one control cycle (the
    simulator steps physics, a real robot waits for the next cycle). All values are SI.
    """

    @property
    def robot_id(self) -> str:
        """Stable identifier of this robot (used in episodes and provenance)."""
        ...

    # clock ----------------------------------------------------------------------------------
    def now(self) -> float:
        """Robot clock, seconds."""
        ...

    def step(self, dt_s: float) -> None:
        """Advance by one control cycle of ``dt_s`` seconds, holding the current commands."""
        ...

    # base and torso ---------------------------------------------------------------------------
    def base_pose(self) -> BasePose:
        """Localised pose of the base in the world frame."""
        ...

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        """Drive to ``target``; blocks. False if it could not get there (blocked, timeout)."""
        ...

    def torso_height(self) -> float:
        """Torso lift, metres above its lowest position."""
        ...

    def set_torso_height(self, height_m: float) -> None:
        """Move the torso lift; blocks until there."""
        ...

    # arm --------------------------------------------------------------------------------------
    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """Names of the arm joints, in the order of every joint vector."""
        ...

    def arm_joint_limits(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper position limits of the arm joints, radians."""
        ...

    def arm_state(self) -> JointState:
        """Current arm joint state from the encoders."""
        ...

    def forward_kinematics(self, q: FloatArray | None = None) -> Pose:
        """``X_base_gripper`` at joint positions ``q`` (default: now), at the current torso."""
        ...

    def inverse_kinematics(
        self, X_base_gripper: Pose, *, q_seed: FloatArray | None = None
    ) -> FloatArray | None:
        """Joint positions that reach ``X_base_gripper``, or None if out of reach."""
        ...

    def command_arm(
        self, q_equilibrium: FloatArray, *, stiffness: FloatArray, damping: FloatArray
    ) -> None:
        """Joint-space impedance command held until the next one.

        ``tau = stiffness (q_eq - q) - damping dq + gravity(q)``, clipped to the arm's
        torque limits (which is what limits how hard the robot can pull).
        """
        ...

    # gripper and wrist ------------------------------------------------------------------------
    def gripper_width(self) -> float:
        """Distance between the fingertips, metres."""
        ...

    def open_gripper(self, width_m: float | None = None) -> None:
        """Open to ``width_m`` (default: fully); blocks until open."""
        ...

    def close_gripper(self, *, force_n: float) -> None:
        """Close with at most ``force_n`` newtons of grip; blocks until still."""
        ...

    def wrist_wrench(self) -> Wrench:
        """Force/torque at the wrist sensor, in the gripper frame."""
        ...

    # head camera ------------------------------------------------------------------------------
    def point_head(self, target_world: FloatArray) -> None:
        """Pan and tilt the head so the camera looks at ``target_world`` (3,), metres."""
        ...

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        """Take one RGB-D frame (640 x 480, or 320 x 240 with ``low_res``)."""
        ...
