"""Build a simulated kitchen from a semantic map: each object with a pose, size and model.

Everything is read through the ``knowledge.SemanticMap`` API (objects, sizes, poses,
handles, current models). The map frame becomes the world frame unchanged, so the room
spans ``[0, x] x [0, y]`` of the map from its origin to the farthest object plus a margin.

Rules
-----
- A prismatic current model makes a drawer that slides along the model's direction
  (which must be horizontal); the front then faces that direction. The range becomes the
  joint limits.
- A revolute current model makes a hinged door. A vertical axis is a side hinge: left or
  right from where the axis point lies relative to the front's centre (the object frame's
  ``y``: ``y < 0`` is the left of a person facing the front). A horizontal axis is a bottom
  hinge. The hinge itself sits on the front's outer edge, as everywhere in the simulator.
  A revolute model without parameters (maps such as KnowRob's give none) is a bottom hinge
  for a dishwasher or oven and otherwise the side away from the handle.
- What a map lacks comes from ``MapDefaults`` (mass, joint friction and damping, handle
  kind and geometry, range, a handle for objects without one).
- An object that cannot become a body (no pose or size, no current model, a handle
  outside its front, overlapping an object already placed) is skipped and reported
  (``MapKitchen.skipped``), or raises with ``strict=True``. A model that contradicts the
  object (a rigid model, a vertical drawer direction, an axis that is neither vertical nor
  horizontal, a range that opens into the body) always raises ``InvalidInputError`` naming
  the object.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from articulation import Pose
from articulation.errors import InvalidInputError
from robot_iface.sim._spec import (
    _DEFAULT_COLORS,
    OBJECT_KINDS,
    OVERLAP_TOLERANCE_M,
    ArticulatedSpec,
    HandleSpec,
    KitchenSpec,
    PhysicsSpec,
    _boxes_overlap,
    validate_kitchen,
)

if TYPE_CHECKING:  # knowledge (rdflib) is imported only when a map is read
    from knowledge import ArticulatedObjectRecord, HandleRecord, ModelRecord, SemanticMap

__all__ = [
    "MapDefaults",
    "MapKitchen",
    "SkippedObject",
    "build_kitchen_from_map",
    "kitchen_from_map",
    "kitchen_to_toml",
]

#: Map object kinds -> simulator kinds (room doors are not kitchen furniture).
_SIM_KIND = {
    "drawer": "drawer",
    "cabinet_door": "cabinet_door",
    "refrigerator": "fridge_door",
    "dishwasher": "dishwasher_door",
    "oven": "oven_door",
}
#: Map handle kinds -> simulator handle kinds.
_SIM_HANDLE = {"bar": "bar", "knob": "knob", "lever": "lever"}
#: An axis (or direction) within this angle of vertical / horizontal counts as such.
_AXIS_TOLERANCE_RAD = math.radians(15.0)


@dataclass(frozen=True, slots=True, eq=False)
class MapDefaults:
    """What the simulator needs and a map may lack (units as in ``PhysicsSpec``).

    Attributes
    ----------
    drawer_mass_kg, door_mass_kg : mass of the moving part.
    drawer_friction_n, door_friction_nm : Coulomb friction of the joint (N / N m).
    drawer_damping, door_damping : joint damping (N s/m / N m s/rad).
    drawer_range_m : limits of a drawer whose model has no range; the upper one is cut to
        90 % of the body's depth.
    door_range_rad : limits of a door whose model has no range.
    handle_kind : simulator handle kind when the map gives none.
    handle_length_m, handle_thickness_m, handle_standoff_m : handle geometry when the map
        gives none (a knob's length is its thickness). A map handle's distance in front of
        the front is its standoff unless that is under 1.2 x the thickness; a handle longer
        than its front is shortened to fit.
    handle_edge_m : a missing handle of a side-hinged door sits this far from the free
        edge, mid-height; of a bottom-hinged door this far below the top edge; of a drawer
        at the front's centre.
    room_margin_m : free space around the objects, metres.
    room_height_m : minimum room height, metres.
    robot_start : (x, y, yaw) of the robot, or ``None`` for the centre of the room facing +x.
    """

    drawer_mass_kg: float = 3.0
    door_mass_kg: float = 4.0
    drawer_friction_n: float = 4.0
    door_friction_nm: float = 0.6
    drawer_damping: float = 3.0
    door_damping: float = 0.5
    drawer_range_m: tuple[float, float] = (0.0, 0.4)
    door_range_rad: tuple[float, float] = (0.0, math.pi / 2)
    handle_kind: str = "bar"
    handle_length_m: float = 0.12
    handle_thickness_m: float = 0.014
    handle_standoff_m: float = 0.04
    handle_edge_m: float = 0.06
    room_margin_m: float = 0.6
    room_height_m: float = 2.6
    robot_start: tuple[float, float, float] | None = None


@dataclass(frozen=True, slots=True, eq=False)
class SkippedObject:
    """A map object that did not become a body, and why."""

    iri: str
    reason: str


@dataclass(frozen=True, slots=True, eq=False)
class MapKitchen:
    """A kitchen spec built from a map, which map object each body is, and what was skipped.

    Attributes
    ----------
    spec : the kitchen (passes ``validate_kitchen``).
    object_iris : simulator object id (``"<kitchen>/<name>"``) -> map object IRI.
    skipped : objects that did not become bodies, with the reason.
    """

    spec: KitchenSpec
    object_iris: dict[str, str] = field(default_factory=dict)
    skipped: tuple[SkippedObject, ...] = ()


class _SkipError(Exception):
    """An object that cannot become a body (skipped unless strict)."""


def _local_name(iri: str) -> str:
    tail = re.split(r"[#/]", iri.rstrip("/#"))[-1]
    name = re.sub(r"[^A-Za-z0-9_]+", "_", tail).strip("_")
    return name or "object"


def _unit(v: np.ndarray, what: str, iri: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-9:
        raise InvalidInputError(f"object <{iri}>: the model's {what} must be a non-zero vector")
    return np.asarray(v / n)


def _limits(
    model: ModelRecord, default: tuple[float, float], flip: bool, iri: str
) -> tuple[float, float]:
    """Joint limits (lower >= 0) from the model's range, in the simulator's opening sense."""
    if model.range is None:
        return default
    lo, hi = model.range
    if flip:
        lo, hi = -hi, -lo
    if hi <= 0.0 or lo >= hi:
        raise InvalidInputError(
            f"object <{iri}>: the model's range {model.range} must open the object "
            f"(a positive upper limit in the opening direction, min < max)"
        )
    return (max(lo, 0.0), hi)


def _object_spec(
    smap: SemanticMap,
    obj: ArticulatedObjectRecord,
    kitchen: str,
    name: str,
    d: MapDefaults,
) -> ArticulatedSpec:
    from knowledge import PrismaticParameters, RevoluteParameters

    iri = obj.iri
    if obj.kind not in _SIM_KIND:
        raise _SkipError(f"kind {obj.kind!r} is not kitchen furniture the simulator builds")
    if obj.pose is None or obj.size is None:
        raise _SkipError("the map gives it no " + ("pose" if obj.pose is None else "size"))
    width, height, depth = (float(v) for v in obj.size)
    if min(width, height, depth) <= 0.0:
        raise _SkipError(f"its size {tuple(obj.size)} must be positive")
    model = smap.current_model(iri)
    if model is None:
        raise _SkipError("it has no current articulation model")
    if model.frame != obj.frame:
        raise InvalidInputError(
            f"object <{iri}>: its model is in frame {model.frame!r}, its pose in {obj.frame!r} "
            "(they must share a frame)"
        )
    R = obj.pose.rotation_matrix()
    front = np.array(R[:, 0])
    if abs(front[2]) > math.sin(_AXIS_TOLERANCE_RAD):
        raise _SkipError(f"its front normal {np.round(front, 3).tolist()} is not horizontal")
    yaw = math.atan2(front[1], front[0])
    kind = _SIM_KIND[obj.kind]
    handles = smap.handles_of(iri)
    handle_rec: HandleRecord | None = handles[0] if handles else None

    if model.kind == "rigid":
        raise InvalidInputError(
            f"object <{iri}>: its current model is rigid; only prismatic and revolute "
            "models can become a moving body"
        )
    if model.kind == "prismatic":
        if kind != "drawer":
            raise InvalidInputError(
                f"object <{iri}>: a {obj.kind} with a prismatic model cannot become a body "
                "(only drawers slide in the simulator)"
            )
        hinge = "none"
        flip = False
        if isinstance(model.parameters, PrismaticParameters):
            direction = _unit(np.array(model.parameters.direction), "direction", iri)
            if abs(direction[2]) > math.sin(_AXIS_TOLERANCE_RAD):
                raise InvalidInputError(
                    f"object <{iri}>: its prismatic direction {np.round(direction, 3).tolist()} "
                    "must be horizontal to make a drawer"
                )
            dyaw = math.atan2(direction[1], direction[0])
            delta = math.remainder(dyaw - yaw, 2 * math.pi)
            if abs(abs(delta) - math.pi) < _AXIS_TOLERANCE_RAD:
                flip = True  # the model's q grows into the body: same line, opposite sense
            elif abs(delta) > math.radians(45.0):
                raise InvalidInputError(
                    f"object <{iri}>: its prismatic direction is {math.degrees(delta):.0f} deg "
                    "off the front normal (a drawer slides out of its front, within 45 deg)"
                )
            else:
                yaw = dyaw  # slide exactly along the model's direction
        hi_default = min(d.drawer_range_m[1], 0.9 * depth)
        limits = _limits(model, (d.drawer_range_m[0], hi_default), flip, iri)
        if limits[1] > 0.95 * depth:
            raise InvalidInputError(
                f"object <{iri}>: its stroke {limits[1]:.3f} m must stay below 95 % of its "
                f"depth ({depth:.3f} m)"
            )
    else:
        if kind == "drawer":
            raise InvalidInputError(
                f"object <{iri}>: a drawer with a revolute model cannot become a body "
                "(store it as a cabinet door)"
            )
        X_world_object = Pose.from_xyz_rpy(obj.pose.position, (0.0, 0.0, yaw))
        to_object = X_world_object.inverse()
        if isinstance(model.parameters, RevoluteParameters):
            axis = to_object.rotation_matrix() @ _unit(
                np.array(model.parameters.axis_direction), "axis direction", iri
            )
            point = to_object.transform_points(np.array([model.parameters.axis_point]))[0]
            if abs(axis[2]) > math.cos(_AXIS_TOLERANCE_RAD):
                if abs(point[1]) < 1e-3:
                    raise InvalidInputError(
                        f"object <{iri}>: its vertical hinge axis passes through the front's "
                        "centre, so the hinge side (left or right) is undefined"
                    )
                hinge = "left" if point[1] < 0 else "right"
                sim_axis_z = -1.0 if hinge == "left" else 1.0
                flip = axis[2] * sim_axis_z < 0
            elif abs(axis[2]) < math.sin(_AXIS_TOLERANCE_RAD) and abs(axis[1]) > math.cos(
                _AXIS_TOLERANCE_RAD
            ):
                hinge = "bottom"
                flip = axis[1] < 0
            else:
                raise InvalidInputError(
                    f"object <{iri}>: its hinge axis {np.round(axis, 3).tolist()} (object "
                    "frame) must be vertical (side hinge) or horizontal along the front "
                    "(bottom hinge)"
                )
        else:
            flip = False
            if kind in ("dishwasher_door", "oven_door"):
                hinge = "bottom"
            elif handle_rec is not None and handle_rec.pose is not None:
                hy = to_object.transform_points(np.array([handle_rec.pose.position]))[0][1]
                hinge = "left" if hy > 0 else "right"
            else:
                raise _SkipError(
                    "its revolute model has no axis and it has no handle to tell the hinge side"
                )
        if hinge not in OBJECT_KINDS[kind]:
            raise InvalidInputError(
                f"object <{iri}>: a {obj.kind} in the simulator hinges "
                f"{' or '.join(OBJECT_KINDS[kind])}, its model gives a {hinge} hinge"
            )
        limits = _limits(model, d.door_range_rad, flip, iri)
        if limits[1] > math.pi:
            raise InvalidInputError(
                f"object <{iri}>: a door's upper limit must be <= pi rad (got {limits[1]:.3f})"
            )

    handle = _handle_spec(handle_rec, obj, yaw, (width, height), hinge=hinge, d=d)
    is_drawer = hinge == "none"
    physics = PhysicsSpec(
        mass_kg=d.drawer_mass_kg if is_drawer else d.door_mass_kg,
        friction=d.drawer_friction_n if is_drawer else d.door_friction_nm,
        damping=d.drawer_damping if is_drawer else d.door_damping,
        spring_stiffness=0.0,
        spring_preload=0.0,
        detent=0.0,
        detent_range=0.01 if is_drawer else 0.05,
    )
    p = obj.pose.position
    return ArticulatedSpec(
        name=name,
        object_id=f"{kitchen}/{name}",
        kind=kind,
        hinge=hinge,
        position=(float(p[0]), float(p[1]), float(p[2])),
        yaw=yaw,
        width_m=width,
        height_m=height,
        depth_m=depth,
        limits=limits,
        physics=physics,
        handle=handle,
        color=_DEFAULT_COLORS[kind],
    )


def _handle_spec(
    rec: HandleRecord | None,
    obj: ArticulatedObjectRecord,
    yaw: float,
    front: tuple[float, float],
    *,
    hinge: str,
    d: MapDefaults,
) -> HandleSpec:
    width, height = front
    kind = d.handle_kind
    orientation = "horizontal" if hinge in ("none", "bottom") else "vertical"
    specular = False
    length = d.handle_length_m
    if rec is not None and rec.kind is not None:
        kind = _SIM_HANDLE[rec.kind]
    if rec is not None and rec.specular is not None:
        specular = rec.specular
    if rec is not None and rec.length is not None and rec.length > 0:
        length = rec.length
    thickness = d.handle_thickness_m
    standoff = 0.0
    if kind == "knob":
        length = thickness = max(d.handle_thickness_m, 0.03)
    if rec is not None and rec.pose is not None:
        if rec.frame != obj.frame:
            raise InvalidInputError(
                f"object <{obj.iri}>: its handle is in frame {rec.frame!r}, the object in "
                f"{obj.frame!r} (they must share a frame)"
            )
        assert obj.pose is not None
        to_object = Pose.from_xyz_rpy(obj.pose.position, (0.0, 0.0, yaw)).inverse()
        local = to_object.transform_points(np.array([rec.pose.position]))[0]
        offset = (float(local[1]), float(local[2]))
        standoff = float(local[0])
        bar = to_object.rotation_matrix() @ np.array(rec.pose.rotation_matrix()[:, 1])
        orientation = "vertical" if abs(bar[2]) > abs(bar[1]) else "horizontal"
    elif hinge == "none":
        offset = (0.0, 0.0)
    elif hinge == "bottom":
        offset = (0.0, height / 2 - d.handle_edge_m)
    else:
        free_edge = width / 2 - d.handle_edge_m
        offset = (free_edge if hinge == "left" else -free_edge, 0.0)
    half_y = (length if orientation == "horizontal" else thickness) / 2
    half_z = (thickness if orientation == "horizontal" else length) / 2
    # A map handle longer than its front is shortened to fit (KnowRob gives no lengths).
    room_y = width / 2 - abs(offset[0])
    room_z = height / 2 - abs(offset[1])
    if room_y < thickness / 2 or room_z < thickness / 2:
        raise _SkipError(
            f"its handle (offset y {offset[0]:.3f} m, z {offset[1]:.3f} m from the front's "
            f"centre) lies outside its {width:.3f} m x {height:.3f} m front"
        )
    if orientation == "horizontal" and half_y > room_y:
        length = 2 * room_y
    if orientation == "vertical" and half_z > room_z:
        length = 2 * room_z
    if kind == "knob":
        length = thickness = min(length, thickness)
    return HandleSpec(
        kind=kind,
        length_m=length,
        thickness_m=thickness,
        standoff_m=standoff
        if standoff > 1.2 * thickness
        else max(d.handle_standoff_m, 1.5 * thickness),
        offset_m=offset,
        orientation=orientation,
        friction=0.8,
        specular=specular,
    )


def build_kitchen_from_map(
    smap: SemanticMap,
    kitchen_iri: str,
    *,
    defaults: MapDefaults | None = None,
    strict: bool = False,
) -> MapKitchen:
    """A simulated kitchen from the objects of one kitchen in a semantic map.

    Parameters
    ----------
    smap : the map, read only through its API.
    kitchen_iri : IRI of the kitchen (``SemanticMap.list_kitchens``).
    defaults : what the map lacks (see ``MapDefaults``).
    strict : raise instead of skipping objects that cannot become bodies.

    Returns
    -------
    MapKitchen
        The spec (checked by ``validate_kitchen``), the IRI of each body, what was skipped.

    Raises
    ------
    NotFoundError
        No such kitchen.
    InvalidInputError
        An object's model contradicts it (naming the object), no object could become a
        body, or (``strict``) an object cannot become one.
    """
    d = defaults or MapDefaults()
    kitchen_rec = smap.get_kitchen(kitchen_iri)
    kitchen = _local_name(kitchen_rec.label or kitchen_iri)
    specs: list[ArticulatedSpec] = []
    iris: dict[str, str] = {}
    skipped: list[SkippedObject] = []
    used: set[str] = set()
    for obj in smap.list_objects(kitchen=kitchen_iri):
        name = _local_name(obj.iri)
        base, i = name, 2
        while name in used:
            name, i = f"{base}_{i}", i + 1
        try:
            spec = _object_spec(smap, obj, kitchen, name, d)
            centre, size, _ = spec.footprint()
            low_z = centre[2] - size[2] / 2
            if low_z < -OVERLAP_TOLERANCE_M:
                raise _SkipError(f"it reaches below the floor (z = {low_z:.3f} m)")
            for other in specs:
                if _boxes_overlap(spec.footprint(), other.footprint()):
                    raise _SkipError(f"its body overlaps {iris[other.object_id]}")
        except _SkipError as exc:
            reason = f"object <{obj.iri}> cannot become a body: {exc}"
            if strict:
                raise InvalidInputError(reason) from None
            skipped.append(SkippedObject(obj.iri, reason))
            continue
        used.add(name)
        specs.append(spec)
        iris[spec.object_id] = obj.iri
    if not specs:
        why = "; ".join(s.reason for s in skipped) or "the kitchen has no objects"
        raise InvalidInputError(f"kitchen <{kitchen_iri}>: no object can become a body ({why})")
    corners = np.vstack([_footprint_corners(s) for s in specs])
    if corners.min() < -OVERLAP_TOLERANCE_M:
        raise InvalidInputError(
            f"kitchen <{kitchen_iri}>: objects reach negative map coordinates "
            f"(min {corners.min():.3f} m); the simulated room spans from the map's origin"
        )
    room = (
        float(corners[:, 0].max() + d.room_margin_m),
        float(corners[:, 1].max() + d.room_margin_m),
    )
    top = max(s.position[2] + s.height_m / 2 for s in specs)
    start = d.robot_start or (room[0] / 2, room[1] / 2, 0.0)
    kitchen_spec = KitchenSpec(
        name=kitchen,
        description=f"built from the semantic map kitchen <{kitchen_iri}>",
        room_size=room,
        room_height_m=max(d.room_height_m, top + 0.2),
        robot_start=start,
        boxes=(),
        objects=tuple(specs),
        source=f"map <{kitchen_iri}>",
    )
    validate_kitchen(kitchen_spec)
    return MapKitchen(kitchen_spec, iris, tuple(skipped))


def _footprint_corners(spec: ArticulatedSpec) -> np.ndarray:
    (cx, cy, _), (sx, sy, _), yaw = spec.footprint()
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * np.array([sx, sy]) / 2
    return np.asarray(local @ np.array([[c, -s], [s, c]]).T + np.array([cx, cy]))


def kitchen_from_map(
    smap: SemanticMap,
    kitchen_iri: str,
    *,
    defaults: MapDefaults | None = None,
    strict: bool = False,
) -> KitchenSpec:
    """The ``KitchenSpec`` of ``build_kitchen_from_map``; skipped objects are reported as
    one ``UserWarning`` naming each object and the reason."""
    built = build_kitchen_from_map(smap, kitchen_iri, defaults=defaults, strict=strict)
    if built.skipped:
        warnings.warn(
            f"{len(built.skipped)} map object(s) skipped: "
            + "; ".join(s.reason for s in built.skipped),
            UserWarning,
            stacklevel=2,
        )
    return built.spec


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string (JSON escapes are TOML escapes)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(float(value))  # type: ignore[arg-type]


def kitchen_to_toml(kitchen: KitchenSpec) -> str:
    """The kitchen as a spec file (the TOML format of ``parse_kitchen``), e.g. to keep or
    edit a kitchen built from a map. ``parse_kitchen`` of the text gives the same kitchen
    (room doors are not written)."""
    lines = [
        f"name = {_toml(kitchen.name)}",
        f"description = {_toml(kitchen.description)}",
        "[room]",
        f"size = {_toml(kitchen.room_size)}",
        f"height = {_toml(kitchen.room_height_m)}",
        "[robot]",
        f"start = {_toml(kitchen.robot_start)}",
    ]
    for b in kitchen.boxes:
        lines += [
            "",
            "[[boxes]]",
            f"name = {_toml(b.name)}",
            f"center = {_toml(b.center)}",
            f"size = {_toml(b.size)}",
            f"yaw = {_toml(b.yaw)}",
            f"color = {_toml(b.color)}",
        ]
    for o in kitchen.objects:
        ph, h = o.physics, o.handle
        physics = {
            "mass": ph.mass_kg,
            "friction": ph.friction,
            "damping": ph.damping,
            "spring_stiffness": ph.spring_stiffness,
            "spring_preload": ph.spring_preload,
            "detent": ph.detent,
            "detent_range": ph.detent_range,
        }
        handle = {
            "kind": h.kind,
            "length": h.length_m,
            "thickness": h.thickness_m,
            "standoff": h.standoff_m,
            "offset": h.offset_m,
            "orientation": h.orientation,
            "friction": h.friction,
            "specular": h.specular,
        }
        lines += [
            "",
            "[[objects]]",
            f"name = {_toml(o.name)}",
            f"kind = {_toml(o.kind)}",
            f"hinge = {_toml(o.hinge)}",
            f"position = {_toml(o.position)}",
            f"yaw = {_toml(o.yaw)}",
            f"size = {_toml((o.width_m, o.height_m, o.depth_m))}",
            f"limits = {_toml(o.limits)}",
            f"color = {_toml(o.color)}",
            "physics = { " + ", ".join(f"{k} = {_toml(v)}" for k, v in physics.items()) + " }",
            "handle = { " + ", ".join(f"{k} = {_toml(v)}" for k, v in handle.items()) + " }",
        ]
    return "\n".join(lines) + "\n"
