"""Error metrics against observations or ground truth, and extrapolation beyond the range."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from articulation._likelihood import make_data
from articulation._models import ArticulationModel, PrismaticModel, RevoluteModel, RigidModel
from articulation._pose import Pose
from articulation._quat import qangle
from articulation._trajectory import validate_trajectory
from articulation.errors import InvalidInputError


def reprojection_error(
    model: ArticulationModel, trajectory: npt.ArrayLike, *, inliers_only: bool = False
) -> tuple[float, float]:
    """Mean distance of observed poses from the model at their own configurations.

    Parameters
    ----------
    model : a fitted model.
    trajectory : (N, 7) or (N, 3), metres.
    inliers_only : average only over the poses inside the model's chi-square bound.

    Returns
    -------
    (position_m, rotation_rad) : mean position error (metres) and mean shortest rotation
        angle (radians; NaN for position-only data).
    """
    traj = validate_trajectory(trajectory, min_poses=1)
    q = model._configurations(make_data(traj, model.noise, model_orientation=model.has_orientation))
    pred = model.forward_many(q)
    keep = np.ones(len(traj), dtype=bool)
    if inliers_only:
        keep = model.inliers(traj)
        if not keep.any():
            keep = np.ones(len(traj), dtype=bool)
    pos = float(np.mean(np.linalg.norm(traj[keep, :3] - pred[keep, :3], axis=1)))
    has_rot = traj.shape[1] == 7
    rot = float(np.mean(qangle(traj[keep, 3:], pred[keep, 3:]))) if has_rot else math.nan
    return pos, rot


def size_error(
    model: ArticulationModel,
    truth: ArticulationModel,
    *,
    stroke: float | None = None,
    true_stroke: float | None = None,
) -> float:
    """Relative size error: radius for revolute models, stroke for prismatic ones.

    Returns ``(estimate - truth) / truth`` (e.g. -0.05 = 5 % too small).

    Parameters
    ----------
    model, truth : models of the same kind (revolute or prismatic).
    stroke, true_stroke : metres; the opening lengths compared for prismatic models (e.g.
        the widths of the estimated and the true configuration ranges).

    Raises
    ------
    InvalidInputError
        Different kinds, a rigid model, a zero true size, or a missing stroke.
    """
    _same_kind(model, truth)
    if isinstance(model, RevoluteModel) and isinstance(truth, RevoluteModel):
        est, ref = model.radius, truth.radius
    else:
        if stroke is None or true_stroke is None:
            raise InvalidInputError(
                "size_error of prismatic models needs stroke and true_stroke (metres)"
            )
        est, ref = float(stroke), float(true_stroke)
    if ref <= 0 or not math.isfinite(ref) or not math.isfinite(est):
        raise InvalidInputError(f"true size must be finite and > 0 (got {ref})")
    return (est - ref) / ref


def axis_angle_error(model: ArticulationModel, truth: ArticulationModel) -> float:
    """Angle (radians, [0, pi/2]) between the axes of two models, sign-insensitive.

    The axis is the direction of a prismatic model and the rotation axis of a revolute one.

    Raises
    ------
    InvalidInputError
        Different kinds or a rigid model.
    """
    _same_kind(model, truth)
    a = _axis(model)
    b = _axis(truth)
    c = min(1.0, abs(float(np.dot(a, b))))
    return math.acos(c)


def _axis(model: ArticulationModel) -> npt.NDArray[np.float64]:
    if isinstance(model, PrismaticModel):
        return model.direction
    if isinstance(model, RevoluteModel):
        return model.axis_direction
    raise InvalidInputError("a rigid model has no axis")


def _same_kind(model: ArticulationModel, truth: ArticulationModel) -> None:
    if model.kind != truth.kind:
        raise InvalidInputError(
            f"models must be of the same kind to compare (got {model.kind} and {truth.kind})"
        )
    if isinstance(model, RigidModel):
        raise InvalidInputError("a rigid model has no size or axis to compare")


def extrapolate(model: ArticulationModel, q_range: tuple[float, float], distance: float) -> Pose:
    """The model pose ``distance`` beyond the observed configuration range.

    Parameters
    ----------
    model : a fitted model.
    q_range : (q_min, q_max), metres or radians (e.g. ``ModelSelection.configuration_range``).
    distance : metres (prismatic) or radians (revolute); > 0 goes beyond ``q_max``
        (further open), < 0 beyond ``q_min`` (further closed).

    Returns
    -------
    Pose ``X_world_grasp`` at ``q_max + distance`` or ``q_min + distance``.
    """
    q_min, q_max = (float(v) for v in q_range)
    if not (math.isfinite(q_min) and math.isfinite(q_max) and math.isfinite(distance)):
        raise InvalidInputError(f"q_range and distance must be finite (got {q_range}, {distance})")
    if q_max < q_min:
        raise InvalidInputError(f"q_range must have q_min <= q_max (got {q_range})")
    q = q_max + distance if distance >= 0 else q_min + distance
    return model.forward(q)
