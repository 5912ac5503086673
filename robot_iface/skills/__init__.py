"""Skills on the ``Robot`` protocol: reachability, motion planning, grasp, open, close, re-open.

Skills use only the ``Robot`` protocol, the map's facts and their own perception; never the
simulator's ground truth.
"""

from robot_iface.skills._failure import FailureMode, SkillOutcome
from robot_iface.skills._geometry import (
    ArmGeometry,
    Box,
    CollisionWorld,
    GripperGeometry,
    RobotGeometry,
    default_geometry,
    scan_points,
)
from robot_iface.skills._grasp import (
    GraspConfig,
    GraspResult,
    grasp_handle,
    gripper_pose_for_handle,
)
from robot_iface.skills._learn import (
    CloseConfig,
    CloseResult,
    OpenConfig,
    OpenResult,
    close_along_model,
    open_while_learning,
    opening_direction,
)
from robot_iface.skills._motion import HeldPart, Motion, MotionConfig
from robot_iface.skills._planner import (
    PlannerConfig,
    arm_state_checker,
    plan_joint_path,
    shortcut_path,
)
from robot_iface.skills._reachability import (
    BaseCandidate,
    BasePlacementConfig,
    CoverageCandidate,
    PathHypothesis,
    ReachabilityConfig,
    ReachabilityMap,
    build_reachability_map,
    default_cache_dir,
    grasp_orientation,
    load_or_build_reachability_map,
    place_base,
    place_base_covering,
    robot_fingerprint,
    verified_base_poses,
)
from robot_iface.skills._replay import (
    Observation,
    ReplayConfig,
    ReplayResult,
    follow_model,
    model_waypoints,
)

__all__ = [
    "ArmGeometry",
    "BaseCandidate",
    "BasePlacementConfig",
    "Box",
    "CloseConfig",
    "CloseResult",
    "CollisionWorld",
    "CoverageCandidate",
    "FailureMode",
    "GraspConfig",
    "GraspResult",
    "GripperGeometry",
    "HeldPart",
    "Motion",
    "MotionConfig",
    "Observation",
    "OpenConfig",
    "OpenResult",
    "PathHypothesis",
    "PlannerConfig",
    "ReachabilityConfig",
    "ReachabilityMap",
    "ReplayConfig",
    "ReplayResult",
    "RobotGeometry",
    "SkillOutcome",
    "arm_state_checker",
    "build_reachability_map",
    "close_along_model",
    "default_cache_dir",
    "default_geometry",
    "follow_model",
    "grasp_handle",
    "grasp_orientation",
    "gripper_pose_for_handle",
    "load_or_build_reachability_map",
    "model_waypoints",
    "open_while_learning",
    "opening_direction",
    "place_base",
    "place_base_covering",
    "plan_joint_path",
    "robot_fingerprint",
    "scan_points",
    "shortcut_path",
    "verified_base_poses",
]
