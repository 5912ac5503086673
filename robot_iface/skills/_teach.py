"""Teaching a door or drawer by clicks: the articulation model from its shape, handle and kind.

An operator selects a door candidate (a rectangle on a front, ``mapping.DoorCandidate``),
clicks its handle and chooses one of ``TEACH_MODELS``. ``taught_model`` turns that into a
canonical articulation model (q = 0 closed, q grows while opening) and ``teach_records``
into the map records of a new object: front, handle, door features and the model with
source ``taught``. The robot then operates the object along that model with the compliant
controller (``robot_iface.tasks.open``); a wrong guess shows as force or as the hand
leaving the path, and the task learns the true model instead. When the taught model was
right, the hand's observed motion is fitted (``learned_from_motion``) and the learned
model replaces the taught one.

Conventions (the door frame of ``DoorCandidate.X_world_door``): x = the front's outward
normal (towards the robot), y = right as seen from the front, z = up.

- ``drawer``: prismatic along +x from the handle.
- ``left_hinge`` / ``right_hinge``: revolute about a vertical axis on the front's left /
  right edge (as seen from the front); opening swings the handle towards +x.
- ``bottom_hinge``: revolute about a horizontal axis on the bottom edge (a dishwasher or an
  oven): the top comes towards the robot.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from articulation import (
    ArticulationModel,
    Pose,
    PrismaticModel,
    RevoluteModel,
    readonly,
    select_model,
)
from articulation.errors import ArtimapError, InvalidInputError
from knowledge import (
    ArticulatedObjectRecord,
    DoorFeaturesRecord,
    FitQuality,
    HandleRecord,
    ModelRecord,
    PrismaticParameters,
    Record,
    RevoluteParameters,
)

__all__ = [
    "DOOR_ANGLE_RAD",
    "DRAWER_STROKE_M",
    "TEACH_MODELS",
    "TaughtObject",
    "learned_from_motion",
    "taught_handle_pose",
    "taught_model",
    "taught_object",
    "teach_records",
]

#: The manipulation models an operator can choose.
TEACH_MODELS = ("drawer", "left_hinge", "right_hinge", "bottom_hinge")

#: Default range of a taught door, radians (90 degrees, the opening of Nagahama et al.'s
#: doors); the tasks follow it in pieces, re-placing the base where one pose does not reach.
DOOR_ANGLE_RAD = float(np.pi / 2)
#: Default range of a taught drawer, metres.
DRAWER_STROKE_M = 0.4

#: Least handle travel (metres) before a taught model is replaced by one learned from the
#: observed motion, and the least posterior of the learned kind.
LEARN_MIN_TRAVEL_M = 0.05
LEARN_MIN_CONFIDENCE = 0.9

#: Object kind written for each taught model (a hint for later exploration).
_KIND = {
    "drawer": "drawer",
    "left_hinge": "cabinet_door",
    "right_hinge": "cabinet_door",
    "bottom_hinge": "dishwasher",
}


@dataclass(frozen=True, slots=True, eq=False)
class TaughtObject:
    """Everything a teaching step knows of an object (world frame, metres, radians).

    Attributes
    ----------
    choice : one of ``TEACH_MODELS``.
    kind : the object kind for the map (``drawer``, ``cabinet_door``, ``dishwasher``).
    X_world_front : pose of the closed front's centre (x out of the front, z up).
    size : (width, height, depth) metres; the depth behind the front is nominal.
    X_world_handle : the handle frame (x out of the front, y along the handle's line).
    model : the canonical model (q = 0 closed), at the handle.
    range : (0, q_max): metres (drawer) or radians (doors).
    hidden_sides : the sides of the front not seen (``mapping.DoorCandidate.hidden_sides``):
        the front may reach beyond ``size`` there.
    """

    choice: str
    kind: str
    X_world_front: Pose
    size: tuple[float, float, float]
    X_world_handle: Pose
    model: ArticulationModel
    range: tuple[float, float]
    hidden_sides: tuple[str, ...] = ()


def _check_choice(choice: str) -> None:
    if choice not in TEACH_MODELS:
        raise InvalidInputError(
            f"the manipulation model must be one of {list(TEACH_MODELS)} (got {choice!r})"
        )


def taught_handle_pose(X_world_door: Pose, handle_point_world: npt.ArrayLike, choice: str) -> Pose:
    """The handle frame at the clicked point: x = the front's normal, y along the handle.

    The skills' convention (as the map's prior handles): y is the bar's line, z = x cross y.
    Drawers and bottom-hinged fronts are assumed to have a horizontal handle (y = the
    front's +y), side-hinged doors a vertical one (y = up); the grasp closes across it.
    """
    _check_choice(choice)
    p = readonly(handle_point_world, (3,), name="handle_point_world")
    R_door = X_world_door.rotation_matrix()
    x = R_door[:, 0]
    y = R_door[:, 1] if choice in ("drawer", "bottom_hinge") else R_door[:, 2]
    z = np.cross(x, y)
    m = np.eye(4)
    m[:3, :3] = np.column_stack([x, y, z])
    m[:3, 3] = p
    return Pose.from_matrix(m)


def taught_model(
    X_world_door: Pose,
    width_m: float,
    height_m: float,
    handle_point_world: npt.ArrayLike,
    choice: str,
    *,
    drawer_stroke_m: float = DRAWER_STROKE_M,
    door_angle_rad: float = DOOR_ANGLE_RAD,
) -> tuple[ArticulationModel, tuple[float, float]]:
    """The canonical model of a taught front and its range.

    Parameters
    ----------
    X_world_door : the front's centre pose (x out of the front, y right, z up), world frame.
    width_m, height_m : the front's size, metres.
    handle_point_world : (3,) the clicked handle point, metres, world frame.
    choice : one of ``TEACH_MODELS``.
    drawer_stroke_m : range of a taught drawer, metres.
    door_angle_rad : range of a taught door, radians.

    Returns
    -------
    (model, (0, q_max)); ``model.forward(0)`` is at the handle point.

    Raises
    ------
    InvalidInputError
        Unknown choice, a non-positive size, or a handle outside the front (grown by 5 cm)
        or on the hinge line.
    """
    _check_choice(choice)
    if not (width_m > 0 and height_m > 0):
        raise InvalidInputError(f"the front's size must be > 0 (got {width_m} x {height_m} m)")
    p = readonly(handle_point_world, (3,), name="handle_point_world")
    local = X_world_door.inverse().transform_points(p[None])[0]
    margin = 0.05
    if abs(local[1]) > width_m / 2 + margin or abs(local[2]) > height_m / 2 + margin:
        raise InvalidInputError(
            f"the handle point must lie on the front ({width_m:.2f} x {height_m:.2f} m, grown by "
            f"{margin} m); it is {np.round(local[1:], 3).tolist()} m from the centre"
        )
    R = X_world_door.rotation_matrix()
    x, y, z = R[:, 0], R[:, 1], R[:, 2]
    X_handle = taught_handle_pose(X_world_door, p, choice)
    if choice == "drawer":
        model: ArticulationModel = PrismaticModel(p, x, X_handle.quaternion, has_orientation=False)
        return model, (0.0, float(drawer_stroke_m))
    c = X_world_door.position
    if choice == "left_hinge":
        hinge_point, axis, along = c - y * width_m / 2, -z, z
    elif choice == "right_hinge":
        hinge_point, axis, along = c + y * width_m / 2, z, z
    else:  # bottom_hinge
        hinge_point, axis, along = c - z * height_m / 2, y, y
    # the circle's centre: the hinge line's point level with the handle
    axis_point = hinge_point + along * float(np.dot(p - hinge_point, along))
    radial = p - axis_point
    radius = float(np.linalg.norm(radial))
    if radius < 0.05:
        raise InvalidInputError(
            f"the handle must be at least 5 cm from the {choice.replace('_', ' ')} "
            f"(it is {radius * 100:.1f} cm)"
        )
    model = RevoluteModel(
        axis_point, axis, radius, reference_direction=radial / radius, has_orientation=False
    )
    return model, (0.0, float(door_angle_rad))


def taught_object(
    X_world_door: Pose,
    width_m: float,
    height_m: float,
    handle_point_world: npt.ArrayLike,
    choice: str,
    *,
    depth_m: float = 0.5,
    drawer_stroke_m: float = DRAWER_STROKE_M,
    door_angle_rad: float = DOOR_ANGLE_RAD,
    hidden_sides: Iterable[str] = (),
) -> TaughtObject:
    """A ``TaughtObject`` from a selected front, its clicked handle and the chosen model.

    ``depth_m`` is the nominal depth of the body behind the front (unknown from clicks);
    ``hidden_sides`` the front's sides that were not seen (kept with the door features).
    Raises ``InvalidInputError`` as ``taught_model``.
    """
    model, q_range = taught_model(
        X_world_door,
        width_m,
        height_m,
        handle_point_world,
        choice,
        drawer_stroke_m=drawer_stroke_m,
        door_angle_rad=door_angle_rad,
    )
    return TaughtObject(
        choice,
        _KIND[choice],
        X_world_door,
        (float(width_m), float(height_m), float(depth_m)),
        taught_handle_pose(X_world_door, handle_point_world, choice),
        model,
        q_range,
        tuple(sorted(set(hidden_sides))),
    )


def teach_records(
    taught: TaughtObject,
    iri: str,
    *,
    kitchen: str,
    specular: bool | None = None,
    label: str | None = None,
) -> list[Record]:
    """The map records of a taught object in ``kitchen`` (IRI), to write in one transaction.

    The object (front pose and size), its handle (``iri + "/handle"``, a bar), its door
    features (pose-invariant shape and handle offset, for recall) and the model
    (``iri + "/model/taught"``, source ``taught``, canonical, with its range).
    """
    w, h, d = taught.size
    local = taught.X_world_front.inverse().transform_points(taught.X_world_handle.position[None])[0]
    params: PrismaticParameters | RevoluteParameters
    m = taught.model
    if isinstance(m, PrismaticModel):
        params = PrismaticParameters(m.origin, m.direction, m.rotation)
    elif isinstance(m, RevoluteModel):
        params = RevoluteParameters(
            m.axis_point, m.axis_direction, m.radius, m.rotation_offset, m.reference_direction
        )
    else:  # pragma: no cover - taught_model makes only these two
        raise InvalidInputError(f"a taught model is prismatic or revolute (got {m.kind})")
    return [
        ArticulatedObjectRecord(
            iri,
            taught.kind,  # type: ignore[arg-type]
            kitchen,
            taught.X_world_front,
            np.array([w, h, d]),
            label=label,
        ),
        HandleRecord(iri + "/handle", iri, "bar", taught.X_world_handle, specular=specular),
        DoorFeaturesRecord(
            iri,
            door_height=h,
            door_width=w,
            centre_height=float(taught.X_world_front.position[2]),
            handle_offset_y=float(local[1]),
            handle_offset_z=float(local[2]),
            hidden_sides=taught.hidden_sides,
        ),
        ModelRecord(
            iri + "/model/taught",
            iri,
            m.kind,  # type: ignore[arg-type]
            params,
            range=taught.range,
            source="taught",
        ),
    ]


def learned_from_motion(
    positions: npt.ArrayLike,
    taught: ModelRecord,
    *,
    seed: int = 0,
    min_travel_m: float = LEARN_MIN_TRAVEL_M,
    min_confidence: float = LEARN_MIN_CONFIDENCE,
) -> tuple[ModelRecord | None, str]:
    """The model learned from the hand's motion while it opened a taught object.

    The robot holds the handle while it follows the taught model with the compliant
    controller, so the gripper positions are the handle's true motion. When they cover
    ``min_travel_m`` and ``select_model`` picks the taught kind with posterior
    ``min_confidence`` or more, the fit (canonical: q = 0 where the motion started, at the
    closed front) replaces the taught model: a new ``ModelRecord`` with source ``learned``
    and its fit quality. Its range keeps the taught extent when the motion stopped short
    of it (the robot stopped where it was told to, not at an end stop).

    Parameters
    ----------
    positions : (N, 3) gripper positions while opening, world frame, metres.
    taught : the taught model record that was followed.
    seed : seed of the sample-consensus fit.

    Returns
    -------
    (record or None, a sentence saying what was decided and why).
    """
    from robot_iface.tasks import canonical_model, model_to_record

    pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 10:
        return None, f"kept the taught model: {len(pts)} observed poses are too few to learn from"
    travel = float(np.max(np.linalg.norm(pts - pts[0], axis=1)))
    if travel < min_travel_m:
        return None, (
            f"kept the taught model: the handle moved {travel * 100:.1f} cm "
            f"(< {min_travel_m * 100:.0f} cm)"
        )
    try:
        sel = select_model(pts, rng=np.random.default_rng(seed))
    except ArtimapError as exc:
        return None, f"kept the taught model: the observed motion could not be fitted ({exc})"
    best = sel.best
    if best.kind != taught.kind or sel.confidence < min_confidence:
        return None, (
            f"kept the taught model: the observed motion fits {best.kind} with posterior "
            f"{sel.confidence:.2f} (taught {taught.kind})"
        )
    q = np.asarray(best.configurations(pts), dtype=np.float64)
    far = int(np.argmax(np.abs(q - q[0])))
    canon, q_open = canonical_model(best, float(q[0]), float(q[far]))
    hi = max(q_open, taught.range[1]) if taught.range is not None else q_open
    record = model_to_record(
        canon,
        f"{taught.object}/model/learned-{uuid.uuid4().hex[:10]}",
        taught.object,
        range=(0.0, float(hi)),
        source="learned",
        quality=FitQuality(sel.confidence, sel.inlier_ratio, sel.n_poses),
    )
    detail = (
        f"radius {canon.radius:.3f} m"
        if isinstance(canon, RevoluteModel)
        else f"direction {np.round(canon.direction, 2).tolist()}"
        if isinstance(canon, PrismaticModel)
        else ""
    )
    return record, (
        f"learned a {best.kind} model from {len(pts)} observed poses over {travel * 100:.0f} cm "
        f"of handle travel ({detail}, posterior {sel.confidence:.2f}); it replaces the taught one"
    )
