"""Skills on the ``Robot`` protocol: reachability, motion planning, grasp, open, close, re-open."""

from robot_iface.skills._geometry import Box, CollisionWorld, GripperGeometry, RobotGeometry
from robot_iface.skills._planner import (
    PlannerConfig,
    arm_state_checker,
    plan_joint_path,
    shortcut_path,
)
from robot_iface.skills._reachability import (
    BaseCandidate,
    BasePlacementConfig,
    ReachabilityConfig,
    ReachabilityMap,
    build_reachability_map,
    default_cache_dir,
    grasp_orientation,
    load_or_build_reachability_map,
    place_base,
    robot_fingerprint,
)

__all__ = [
    "BaseCandidate",
    "BasePlacementConfig",
    "Box",
    "CollisionWorld",
    "GripperGeometry",
    "PlannerConfig",
    "ReachabilityConfig",
    "ReachabilityMap",
    "RobotGeometry",
    "arm_state_checker",
    "build_reachability_map",
    "default_cache_dir",
    "grasp_orientation",
    "load_or_build_reachability_map",
    "place_base",
    "plan_joint_path",
    "robot_fingerprint",
    "shortcut_path",
]
