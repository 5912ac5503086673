"""Kinematic models of articulated objects, learned from pose trajectories.

numpy and scipy only: nothing here imports open3d, pybullet, rdflib, zenoh or rerun.
"""

from articulation._pose import Pose, normalize_quaternion, rotation_angle
from articulation._types import FloatArray, Trajectory, readonly

__all__ = [
    "FloatArray",
    "Pose",
    "Trajectory",
    "normalize_quaternion",
    "readonly",
    "rotation_angle",
]
