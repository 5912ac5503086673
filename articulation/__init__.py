"""Kinematic models of articulated objects, learned from pose trajectories.

Rigid, prismatic and revolute models fitted by MLESAC with EM and least-squares
refinement, compared by BIC with a posterior, and an online estimator for the opening
controller. numpy and scipy only: nothing here imports open3d, pybullet, rdflib, zenoh or
rerun.
"""

from articulation._metrics import axis_angle_error, extrapolate, reprojection_error, size_error
from articulation._models import (
    ArticulationModel,
    PrismaticModel,
    RevoluteModel,
    RigidModel,
)
from articulation._online import EstimatorState, OnlineEstimator
from articulation._pose import Pose, normalize_quaternion, rotation_angle
from articulation._select import ModelSelection, posterior_from_bic, select_model
from articulation._trajectory import NoiseModel, load_trajectory, validate_trajectory
from articulation._types import FloatArray, Trajectory, readonly

__all__ = [
    "ArticulationModel",
    "EstimatorState",
    "FloatArray",
    "ModelSelection",
    "NoiseModel",
    "OnlineEstimator",
    "Pose",
    "PrismaticModel",
    "RevoluteModel",
    "RigidModel",
    "Trajectory",
    "axis_angle_error",
    "extrapolate",
    "load_trajectory",
    "normalize_quaternion",
    "posterior_from_bic",
    "readonly",
    "reprojection_error",
    "rotation_angle",
    "select_model",
    "size_error",
    "validate_trajectory",
]
