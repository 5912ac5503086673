"""The values that go in and out of a ``SemanticMap``: frozen dataclasses, SI units.

Records check types, shapes and finiteness when they are built (``InvalidInputError``);
the meaning constraints (unit axes, radius >= 0, min <= max, a failure mode on failed
episodes, ...) are the SHACL shapes' job, checked on every write (``ShapeViolationError``).
IRIs are plain strings. Optional fields are ``None`` when a map does not know them (maps
imported from other systems often lack sizes, handle kinds or model parameters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Literal, get_args

import numpy as np

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError

__all__ = [
    "ACTIONS",
    "FAILURE_MODES",
    "HANDLE_KINDS",
    "MODEL_KINDS",
    "MODEL_SOURCES",
    "OBJECT_KINDS",
    "OUTCOMES",
    "Action",
    "ArticulatedObjectRecord",
    "DoorFeaturesRecord",
    "EpisodeRecord",
    "FailureMode",
    "FitQuality",
    "HandleKind",
    "HandleRecord",
    "KitchenRecord",
    "LastFailure",
    "ModelKind",
    "ModelRecord",
    "ModelSource",
    "NearestObject",
    "ObjectKind",
    "Outcome",
    "PartRecord",
    "PrismaticParameters",
    "Record",
    "RevoluteParameters",
    "RigidParameters",
    "model_from_selection",
]

ObjectKind = Literal["drawer", "cabinet_door", "refrigerator", "dishwasher", "oven", "room_door"]
HandleKind = Literal["bar", "knob", "lever"]
ModelKind = Literal["rigid", "prismatic", "revolute"]
ModelSource = Literal["learned", "prior", "taught"]
Action = Literal["explore", "open", "close", "teach", "traverse", "clean"]
Outcome = Literal["succeeded", "failed", "cancelled"]
FailureMode = Literal[
    "handle_not_found",
    "grasp_failed",
    "slipped_at_start",
    "slipped_during_motion",
    "too_heavy_at_start",
    "too_heavy_during_motion",
    "locked",
    "blocked",
    "workspace_limit",
    "ik_failure",
    "timeout",
    "not_pushable",
    "contact_lost",
    "robot_fault",
]

OBJECT_KINDS: tuple[str, ...] = get_args(ObjectKind)
HANDLE_KINDS: tuple[str, ...] = get_args(HandleKind)
MODEL_KINDS: tuple[str, ...] = get_args(ModelKind)
MODEL_SOURCES: tuple[str, ...] = get_args(ModelSource)
ACTIONS: tuple[str, ...] = get_args(Action)
OUTCOMES: tuple[str, ...] = get_args(Outcome)
FAILURE_MODES: tuple[str, ...] = get_args(FailureMode)


def _choice(value: object, allowed: tuple[str, ...], name: str, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if value not in allowed:
        raise InvalidInputError(f"{name} must be one of {', '.join(allowed)} (got {value!r})")


def _iri(value: object, name: str, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, str) or ":" not in value or any(c in value for c in ' <>"{}|\\^`\n'):
        raise InvalidInputError(f"{name} must be an absolute IRI string (got {value!r})")


def _finite(value: object, name: str, *, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidInputError(f"{name} must be a number (got {value!r})")
    out = float(value)
    if not math.isfinite(out):
        raise InvalidInputError(f"{name} must be finite (got {out})")
    return out


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


def _vec3(obj: object, name: str, optional: bool = False) -> None:
    value = getattr(obj, name)
    if value is None and optional:
        return
    _set(obj, name, readonly(value, (3,), name=name))


def _pose(value: object, name: str, *, optional: bool = False) -> None:
    if value is None and optional:
        return
    if not isinstance(value, Pose):
        raise InvalidInputError(f"{name} must be an articulation.Pose (got {type(value).__name__})")


@dataclass(frozen=True, slots=True, eq=False)
class KitchenRecord:
    """A kitchen (or any room) that holds articulated objects."""

    iri: str
    label: str | None = None

    def __post_init__(self) -> None:
        _iri(self.iri, "kitchen iri")


@dataclass(frozen=True, slots=True, eq=False)
class ArticulatedObjectRecord:
    """An articulated object: a drawer, a cabinet door, a fridge, ...

    Attributes
    ----------
    iri : the object's IRI.
    kind : one of ``OBJECT_KINDS``.
    kitchen : IRI of the kitchen it is in (created if the map does not have it yet).
    pose : ``X_frame_front``, the pose of the closed front in ``frame`` (x out of the front,
        z up); ``None`` if unknown (imported maps only).
    size : (3,) float64, metres: width (along y), height (along z), depth (behind the front,
        along -x); ``None`` if unknown (imported maps only).
    frame : name of the pose's reference frame.
    label : a human-readable name.
    """

    iri: str
    kind: ObjectKind
    kitchen: str | None
    pose: Pose | None
    size: FloatArray | None
    frame: str = "map"
    label: str | None = None

    def __post_init__(self) -> None:
        _iri(self.iri, "object iri")
        _choice(self.kind, OBJECT_KINDS, "object kind")
        _iri(self.kitchen, "kitchen", optional=True)
        _pose(self.pose, "object pose", optional=True)
        _vec3(self, "size", optional=True)


@dataclass(frozen=True, slots=True, eq=False)
class HandleRecord:
    """A handle of an articulated object.

    Attributes
    ----------
    iri : the handle's IRI.
    object : IRI of the object it belongs to.
    kind : one of ``HANDLE_KINDS`` or ``None`` if unknown (imported maps only).
    pose : ``X_frame_grasp``: the grasp frame (x out of the front, y along the bar), in
        ``frame``; ``None`` if unknown (imported maps only).
    specular : whether the handle is shiny (no depth returns); ``None`` if unknown.
    length : metres along the grasp-frame y axis; ``None`` if unknown.
    """

    iri: str
    object: str
    kind: HandleKind | None
    pose: Pose | None
    specular: bool | None = None
    length: float | None = None
    frame: str = "map"

    def __post_init__(self) -> None:
        _iri(self.iri, "handle iri")
        _iri(self.object, "handle object")
        _choice(self.kind, HANDLE_KINDS, "handle kind", optional=True)
        _pose(self.pose, "handle pose", optional=True)
        if self.specular is not None and not isinstance(self.specular, bool):
            raise InvalidInputError(f"specular must be a bool (got {self.specular!r})")
        _set(self, "length", _finite(self.length, "handle length", optional=True))


@dataclass(frozen=True, slots=True, eq=False)
class RigidParameters:
    """Rigid model: the fixed grasp pose ``X_frame_grasp``."""

    pose: Pose

    def __post_init__(self) -> None:
        _pose(self.pose, "rigid pose")


@dataclass(frozen=True, slots=True, eq=False)
class PrismaticParameters:
    """Prismatic model: ``position(q) = origin + q * direction``, constant orientation.

    Attributes
    ----------
    origin : (3,) float64, metres, grasp position at q = 0, model frame.
    direction : (3,) float64, unit vector of motion for increasing q, model frame.
    rotation : (4,) float64, x y z w unit quaternion: the grasp frame's orientation.
    """

    origin: FloatArray
    direction: FloatArray
    rotation: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        _vec3(self, "origin")
        _vec3(self, "direction")
        _set(self, "rotation", readonly(self.rotation, (4,), name="rotation"))


@dataclass(frozen=True, slots=True, eq=False)
class RevoluteParameters:
    """Revolute model: rotation by q about an axis, at a radius.

    Attributes
    ----------
    axis_point : (3,) float64, metres, a point on the axis, model frame.
    axis_direction : (3,) float64, unit axis; q grows by the right-hand rule.
    radius : metres, distance of the grasp point from the axis (>= 0).
    grasp_rotation : (4,) float64, x y z w unit quaternion: rotation offset of the grasp
        frame relative to the rotating radial frame.
    reference_direction : (3,) float64, unit vector from the axis to the grasp point at
        q = 0 (perpendicular to the axis); ``None`` if unknown (priors).
    """

    axis_point: FloatArray
    axis_direction: FloatArray
    radius: float
    grasp_rotation: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    reference_direction: FloatArray | None = None

    def __post_init__(self) -> None:
        _vec3(self, "axis_point")
        _vec3(self, "axis_direction")
        _set(self, "radius", _finite(self.radius, "radius"))
        _set(self, "grasp_rotation", readonly(self.grasp_rotation, (4,), name="grasp_rotation"))
        _vec3(self, "reference_direction", optional=True)


Parameters = RigidParameters | PrismaticParameters | RevoluteParameters
_KIND_OF_PARAMETERS: dict[type, str] = {
    RigidParameters: "rigid",
    PrismaticParameters: "prismatic",
    RevoluteParameters: "revolute",
}


@dataclass(frozen=True, slots=True, eq=False)
class FitQuality:
    """How well a learned model fits: posterior among the candidates, inlier ratio, n poses."""

    posterior: float | None = None
    inlier_ratio: float | None = None
    n_poses: int | None = None

    def __post_init__(self) -> None:
        _set(self, "posterior", _finite(self.posterior, "posterior", optional=True))
        _set(self, "inlier_ratio", _finite(self.inlier_ratio, "inlier_ratio", optional=True))
        if self.n_poses is not None and (
            isinstance(self.n_poses, bool) or not isinstance(self.n_poses, int | np.integer)
        ):
            raise InvalidInputError(f"n_poses must be an int (got {self.n_poses!r})")


@dataclass(frozen=True, slots=True, eq=False)
class ModelRecord:
    """An articulation model of an object; writing one makes it the object's current model.

    Attributes
    ----------
    iri : the model's IRI (every learned model gets its own; old ones stay as history).
    object : IRI of the object it describes.
    kind : ``"rigid"``, ``"prismatic"`` or ``"revolute"``.
    parameters : the kind's parameters, or ``None`` if unknown (imported maps only).
    range : (min, max) configuration, metres (prismatic) or radians (revolute); ``None``
        if unknown.
    source : ``"learned"``, ``"prior"`` or ``"taught"``.
    quality : fit quality (learned models).
    frame : reference frame of the parameters (positions and directions).
    """

    iri: str
    object: str
    kind: ModelKind
    parameters: Parameters | None
    range: tuple[float, float] | None
    source: ModelSource
    quality: FitQuality | None = None
    frame: str = "map"

    def __post_init__(self) -> None:
        _iri(self.iri, "model iri")
        _iri(self.object, "model object")
        _choice(self.kind, MODEL_KINDS, "model kind")
        _choice(self.source, MODEL_SOURCES, "model source")
        if self.parameters is not None:
            expected = _KIND_OF_PARAMETERS.get(type(self.parameters))
            if expected != self.kind:
                raise InvalidInputError(
                    f"a {self.kind} model needs {self.kind} parameters "
                    f"(got {type(self.parameters).__name__})"
                )
        if self.range is not None:
            if len(self.range) != 2:
                raise InvalidInputError(f"range must be (min, max) (got {self.range!r})")
            lo = _finite(self.range[0], "range min")
            hi = _finite(self.range[1], "range max")
            _set(self, "range", (lo, hi))
        if self.quality is not None and not isinstance(self.quality, FitQuality):
            raise InvalidInputError("quality must be a FitQuality")


def model_from_selection(
    iri: str,
    obj: str,
    selection: Mapping[str, Any],
    *,
    source: ModelSource = "learned",
    frame: str = "map",
) -> ModelRecord:
    """A ``ModelRecord`` from a model selection's JSON (``artimap learn --json``, i.e.
    ``articulation`` ``ModelSelection.to_json()``): kind, parameters, range, posterior of
    the chosen model, inlier ratio and number of poses.

    Raises
    ------
    InvalidInputError
        A key is missing or has the wrong shape.
    """
    try:
        kind = selection["model"]
        p = selection["parameters"]
        params: Parameters
        if kind == "rigid":
            params = RigidParameters(Pose(np.asarray(p["position"]), np.asarray(p["quaternion"])))
        elif kind == "prismatic":
            params = PrismaticParameters(
                p["origin"], p["direction"], p.get("rotation", (0.0, 0.0, 0.0, 1.0))
            )
        elif kind == "revolute":
            params = RevoluteParameters(
                p["axis_point"],
                p["axis_direction"],
                p["radius"],
                p.get("rotation_offset", (0.0, 0.0, 0.0, 1.0)),
                p.get("reference_direction"),
            )
        else:
            raise InvalidInputError(f"model must be rigid, prismatic or revolute (got {kind!r})")
        lo, hi = selection["configuration_range"]
        posterior = selection.get("posterior", {}).get(kind)
        n_poses = selection.get("n_poses")
        return ModelRecord(
            iri,
            obj,
            kind,
            params,
            (float(lo), float(hi)),
            source,
            FitQuality(
                posterior, selection.get("inlier_ratio"), None if n_poses is None else int(n_poses)
            ),
            frame,
        )
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(f"not a model selection JSON object: {exc!r}") from exc


@dataclass(frozen=True, slots=True, eq=False)
class PartRecord:
    """A reconstructed moving part, stored as a file next to the map.

    The points (and the bounding box) are in the part's own frame: a frame fixed to the
    moving part. artimap reconstructs a part from the clouds of one grasp of a re-open, in
    the gripper's frame while it held the handle (the grasp frame; ``mapping.reconstruct_part``
    without an object frame), so the part frame is that grasp frame. ``pose`` says where the
    part frame was when it was recorded, at the object's ``configuration`` of ``model``:
    with the model the part can be placed at any other configuration,
    ``X(q) = model.forward(q) @ model.forward(configuration)^-1 @ pose``. Parts written
    before these fields existed (or imported) have ``pose`` None: their frame is unknown.

    Attributes
    ----------
    iri : the part's IRI.
    object : IRI of the object whose moving part it is.
    file : the point cloud file (PLY; relative to the map directory, or an absolute URI).
    checksum : ``"sha256:<64 hex digits>"`` of the file.
    point_count : number of points.
    bbox_min, bbox_max : (3,) float64, metres, axis-aligned bounding box in the part frame.
    pose : ``X_frame_part``: the part frame in ``frame`` (the map) when it was recorded;
        None if unknown.
    configuration : the object's configuration (metres or radians, of ``model``) at which
        the part frame is at ``pose``; None if unknown (then ``pose`` holds only for the
        configuration the object was in when recorded).
    model : IRI of the articulation model whose configuration ``configuration`` is (the
        model the re-open followed); None if unknown.
    mesh_file : the triangle mesh file (PLY, part frame), like ``file``; None if none.
    mesh_checksum : ``"sha256:<64 hex digits>"`` of the mesh file (given with ``mesh_file``).
    frame : name of the frame ``pose`` is in.
    """

    iri: str
    object: str
    file: str
    checksum: str
    point_count: int
    bbox_min: FloatArray
    bbox_max: FloatArray
    pose: Pose | None = None
    configuration: float | None = None
    model: str | None = None
    mesh_file: str | None = None
    mesh_checksum: str | None = None
    frame: str = "map"

    def __post_init__(self) -> None:
        _iri(self.iri, "part iri")
        _iri(self.object, "part object")
        if not isinstance(self.file, str) or not self.file:
            raise InvalidInputError(f"file must be a non-empty string (got {self.file!r})")
        if not isinstance(self.checksum, str):
            raise InvalidInputError(f"checksum must be a string (got {self.checksum!r})")
        if isinstance(self.point_count, bool) or not isinstance(self.point_count, int | np.integer):
            raise InvalidInputError(f"point_count must be an int (got {self.point_count!r})")
        _vec3(self, "bbox_min")
        _vec3(self, "bbox_max")
        _pose(self.pose, "part pose", optional=True)
        _set(
            self, "configuration", _finite(self.configuration, "part configuration", optional=True)
        )
        if self.configuration is not None and self.pose is None:
            raise InvalidInputError("a part configuration needs the part pose it holds for")
        _iri(self.model, "part model", optional=True)
        if self.model is not None and self.configuration is None:
            raise InvalidInputError("a part model needs the part configuration it is of")
        if self.mesh_file is not None and (
            not isinstance(self.mesh_file, str) or not self.mesh_file
        ):
            raise InvalidInputError(
                f"mesh_file must be a non-empty string (got {self.mesh_file!r})"
            )
        if (self.mesh_file is None) != (self.mesh_checksum is None):
            raise InvalidInputError(
                "mesh_file and mesh_checksum go together (got "
                f"{self.mesh_file!r} and {self.mesh_checksum!r})"
            )
        if self.mesh_checksum is not None and not isinstance(self.mesh_checksum, str):
            raise InvalidInputError(f"mesh_checksum must be a string (got {self.mesh_checksum!r})")
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidInputError(f"frame must be a non-empty string (got {self.frame!r})")


#: The sides of a front, as seen from the front (``DoorFeaturesRecord.hidden_sides``).
DOOR_SIDES = ("left", "right", "bottom", "top")


@dataclass(frozen=True, slots=True, eq=False)
class DoorFeaturesRecord:
    """Door features for teach-once recall (metres): D_H, D_W, D_Z and handle offset H_Y, H_Z.

    ``hidden_sides`` names the sides of the front that were not seen when it was taught
    (of ``DOOR_SIDES``, e.g. a bottom hidden behind the robot's own torso): there the door
    may reach beyond these features. Sorted, without repeats.
    """

    object: str
    door_height: float
    door_width: float
    centre_height: float
    handle_offset_y: float
    handle_offset_z: float
    hidden_sides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _iri(self.object, "door features object")
        sides = self.hidden_sides
        if isinstance(sides, str) or not isinstance(sides, (tuple, list, set, frozenset)):
            raise InvalidInputError(
                f"hidden_sides must be a sequence of side names (got {sides!r})"
            )
        unknown = sorted({str(x) for x in sides} - set(DOOR_SIDES))
        if unknown:
            raise InvalidInputError(
                f"hidden_sides must be among {list(DOOR_SIDES)} (got {unknown})"
            )
        _set(self, "hidden_sides", tuple(sorted({str(x) for x in sides})))
        for name in (
            "door_height",
            "door_width",
            "centre_height",
            "handle_offset_y",
            "handle_offset_z",
        ):
            _set(self, name, _finite(getattr(self, name), name))

    def as_array(self) -> FloatArray:
        """(5,) ``[D_H, D_W, D_Z, H_Y, H_Z]``, metres."""
        return np.array(
            [
                self.door_height,
                self.door_width,
                self.centre_height,
                self.handle_offset_y,
                self.handle_offset_z,
            ]
        )


@dataclass(frozen=True, slots=True, eq=False)
class EpisodeRecord:
    """One attempt of a robot to act on an object (or a handle, for cleaning).

    Attributes
    ----------
    iri : the episode's IRI.
    object : IRI of the object (or handle) acted on.
    action : one of ``ACTIONS``.
    robot : the robot's id, e.g. ``"r1"``.
    start, end : timezone-aware times.
    outcome : one of ``OUTCOMES``.
    failure_mode : one of ``FAILURE_MODES`` when the outcome is ``"failed"``, else ``None``.
    configuration_reached : metres or radians, largest configuration reached; ``None`` if
        not measured.
    model : IRI of the model followed or learned, if any.
    note : free text.
    """

    iri: str
    object: str
    action: Action
    robot: str
    start: datetime
    end: datetime
    outcome: Outcome
    failure_mode: FailureMode | None = None
    configuration_reached: float | None = None
    model: str | None = None
    note: str | None = None

    def __post_init__(self) -> None:
        _iri(self.iri, "episode iri")
        _iri(self.object, "episode object")
        _choice(self.action, ACTIONS, "action")
        _choice(self.outcome, OUTCOMES, "outcome")
        _choice(self.failure_mode, FAILURE_MODES, "failure mode", optional=True)
        if not isinstance(self.robot, str) or not self.robot or not self.robot.isprintable():
            raise InvalidInputError(f"robot must be a non-empty id string (got {self.robot!r})")
        for name in ("start", "end"):
            t = getattr(self, name)
            if not isinstance(t, datetime) or t.tzinfo is None:
                raise InvalidInputError(f"{name} must be a timezone-aware datetime (got {t!r})")
        _set(
            self,
            "configuration_reached",
            _finite(self.configuration_reached, "configuration_reached", optional=True),
        )
        _iri(self.model, "episode model", optional=True)


@dataclass(frozen=True, slots=True, eq=False)
class NearestObject:
    """Result of ``SemanticMap.nearest_object``: the object and its distance (metres)."""

    object: str
    distance: float


@dataclass(frozen=True, slots=True, eq=False)
class LastFailure:
    """An object whose latest episode failed: the episode and its failure mode."""

    object: str
    episode: str
    failure_mode: FailureMode | None
    end: datetime


Record = (
    KitchenRecord
    | ArticulatedObjectRecord
    | HandleRecord
    | ModelRecord
    | PartRecord
    | DoorFeaturesRecord
    | EpisodeRecord
)
