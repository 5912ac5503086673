"""Kitchen specs: TOML files parsed into frozen dataclasses, validated with clear errors.

Object frame
------------
Each articulated object has a frame at the centre of its closed front's outer surface:
``x`` out of the front (towards a person standing in front of it), ``z`` up, ``y`` to that
person's right. The object's body (carcass) lies behind the front, ``x`` in ``[-depth, 0]``.

Joint units
-----------
Drawers are prismatic (metres, newtons); doors are revolute (radians, newton metres).
``friction``, ``spring_preload`` and ``detent`` are in N (drawer) or N m (door);
``spring_stiffness`` in N/m or N m/rad; ``damping`` in N s/m or N m s/rad.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError

if TYPE_CHECKING:
    from robot_iface.sim._doors import RoomDoorSpec

#: Kinds of articulated objects and the hinge each allows.
OBJECT_KINDS: dict[str, tuple[str, ...]] = {
    "drawer": ("none",),
    "cabinet_door": ("left", "right"),
    "fridge_door": ("left", "right"),
    "dishwasher_door": ("bottom",),
    "oven_door": ("bottom",),
}
#: Kinds of handles: a rectangular bar, a thin round bar, a knob, a lever.
HANDLE_KINDS = ("bar", "round_bar", "knob", "lever")
#: Tolerance (metres) below which touching boxes do not count as overlapping.
OVERLAP_TOLERANCE_M = 2e-3

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Rgba = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True, eq=False)
class HandleSpec:
    """The handle on an object's front.

    Attributes
    ----------
    kind : one of ``HANDLE_KINDS``.
    length_m : length along the bar's axis (knob: its diameter), metres.
    thickness_m : bar thickness or round-bar diameter (knob: its diameter), metres.
    standoff_m : distance from the front surface to the bar's axis, metres.
    offset_m : (y, z) of the grasp centre from the front centre, object frame, metres.
    orientation : ``"horizontal"`` (axis along object y) or ``"vertical"`` (along z).
    friction : Coulomb friction coefficient of its surface.
    specular : a shiny surface that returns no depth.
    """

    kind: str
    length_m: float
    thickness_m: float
    standoff_m: float
    offset_m: Vec2
    orientation: str
    friction: float
    specular: bool

    @property
    def is_round(self) -> bool:
        """A round cross-section: a grasp can roll about its axis."""
        return self.kind in ("round_bar", "knob")

    def X_object_handle(self) -> Pose:
        """Grasp frame of the handle in the object frame (closed): ``x`` out, ``y`` along the bar."""
        rpy = (0.0, 0.0, 0.0) if self.orientation == "horizontal" else (math.pi / 2, 0.0, 0.0)
        return Pose.from_xyz_rpy((self.standoff_m, *self.offset_m), rpy)


@dataclass(frozen=True, slots=True, eq=False)
class PhysicsSpec:
    """Joint physics of an articulated object (units: see the module docstring)."""

    mass_kg: float
    friction: float
    damping: float
    spring_stiffness: float
    spring_preload: float
    detent: float
    detent_range: float


@dataclass(frozen=True, slots=True, eq=False)
class ArticulatedSpec:
    """One articulated object: its front, body, joint, physics and handle.

    Attributes
    ----------
    object_id : stable id ``"<kitchen>/<name>"``.
    kind : one of ``OBJECT_KINDS``; hinge : ``none`` (drawer), ``left``, ``right``, ``bottom``.
    position : (x, y, z) of the closed front's centre, world frame, metres.
    yaw : heading of the front normal (object x) about world z, radians.
    width_m, height_m : size of the front; depth_m : size of the body behind it.
    limits : (lower, upper) of the joint; 0 is closed (metres or radians).
    """

    name: str
    object_id: str
    kind: str
    hinge: str
    position: Vec3
    yaw: float
    width_m: float
    height_m: float
    depth_m: float
    limits: Vec2
    physics: PhysicsSpec
    handle: HandleSpec
    color: Rgba

    @property
    def joint_type(self) -> str:
        """``"prismatic"`` for drawers, ``"revolute"`` for doors."""
        return "prismatic" if self.kind == "drawer" else "revolute"

    def X_world_object(self) -> Pose:
        """Pose of the object frame in the world."""
        return Pose.from_xyz_rpy(self.position, (0.0, 0.0, self.yaw))

    def joint_frame(self) -> tuple[Vec3, Vec3]:
        """Joint origin and unit axis in the object frame (positive q opens).

        Hinges sit on the outer edge of the front (as real cabinet hinges do), so a door
        swings clear of its neighbours.
        """
        if self.hinge == "none":
            return (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
        if self.hinge == "left":
            return (0.0, -self.width_m / 2, 0.0), (0.0, 0.0, -1.0)
        if self.hinge == "right":
            return (0.0, self.width_m / 2, 0.0), (0.0, 0.0, 1.0)
        return (0.0, 0.0, -self.height_m / 2), (0.0, 1.0, 0.0)

    def handle_lever_m(self) -> float:
        """Distance from the hinge axis to the handle's grasp centre (1 for drawers)."""
        if self.hinge == "none":
            return 1.0
        origin, _ = self.joint_frame()
        p = self.handle.X_object_handle().position
        if self.hinge == "bottom":
            return float(math.hypot(p[0] - origin[0], p[2] - origin[2]))
        return float(math.hypot(p[0] - origin[0], p[1] - origin[1]))

    def breakaway_force_n(self) -> float:
        """Force at the handle, along the opening direction, needed to start it moving."""
        p = self.physics
        return (p.friction + p.spring_preload + p.detent) / self.handle_lever_m()

    def footprint(self) -> tuple[Vec3, Vec3, float]:
        """Bounding box of the closed object: centre (world), size (x depth, y, z), yaw."""
        centre = self.X_world_object().transform_points([[-self.depth_m / 2, 0.0, 0.0]])[0]
        return (
            (float(centre[0]), float(centre[1]), float(centre[2])),
            (self.depth_m, self.width_m, self.height_m),
            self.yaw,
        )


@dataclass(frozen=True, slots=True, eq=False)
class BoxSpec:
    """A static box (counter top, plinth, wall unit without doors): centre, size, yaw."""

    name: str
    center: Vec3
    size: Vec3
    yaw: float
    color: Rgba


@dataclass(frozen=True, slots=True, eq=False)
class KitchenSpec:
    """A whole kitchen: a room with walls, static boxes and articulated objects.

    Attributes
    ----------
    room_size : (x, y) inner size of the room, metres; the room spans ``[0, x] x [0, y]``.
    robot_start : (x, y, yaw) where the robot starts, world frame.
    source : the file (or text label) it was read from, used in error messages.
    doors : room doors (``[[doors]]`` tables; see ``robot_iface.sim._doors``).
    """

    name: str
    description: str
    room_size: Vec2
    room_height_m: float
    robot_start: Vec3
    boxes: tuple[BoxSpec, ...]
    objects: tuple[ArticulatedSpec, ...]
    source: str
    doors: tuple[RoomDoorSpec, ...] = ()

    def object(self, object_id: str) -> ArticulatedSpec:
        """The object with this id (or bare name)."""
        for obj in self.objects:
            if object_id in (obj.object_id, obj.name):
                return obj
        raise NotFoundError(
            f"kitchen {self.name!r} has no object {object_id!r} "
            f"(objects: {', '.join(o.object_id for o in self.objects)})"
        )

    @property
    def object_ids(self) -> tuple[str, ...]:
        """Ids of all articulated objects, in spec order."""
        return tuple(o.object_id for o in self.objects)


#: Thickness of every front panel (door leaf, drawer front), metres.
FRONT_THICKNESS_M = 0.02

_DEFAULT_COLORS = {
    "drawer": (0.85, 0.80, 0.70, 1.0),
    "cabinet_door": (0.80, 0.75, 0.65, 1.0),
    "fridge_door": (0.92, 0.92, 0.94, 1.0),
    "dishwasher_door": (0.75, 0.76, 0.78, 1.0),
    "oven_door": (0.25, 0.25, 0.27, 1.0),
}


# parsing ---------------------------------------------------------------------------------------
class _Reader:
    """Typed access to one TOML table, with errors that name the file and the object."""

    def __init__(self, table: Any, where: str) -> None:
        if not isinstance(table, dict):
            raise InvalidInputError(f"{where} must be a table (got {type(table).__name__})")
        self.table: dict[str, Any] = table
        self.where = where
        self.used: set[str] = set()

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is _REQUIRED:
                raise InvalidInputError(f"{self.where}: missing required key {key!r}")
            return default
        return self.table[key]

    def number(self, key: str, default: Any = None, *, positive: bool = False) -> float:
        value = self._get(key, _REQUIRED if default is None else default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidInputError(f"{self.where}: {key} must be a number (got {value!r})")
        value = float(value)
        if not math.isfinite(value):
            raise InvalidInputError(f"{self.where}: {key} must be finite (got {value})")
        if positive and value <= 0.0:
            raise InvalidInputError(f"{self.where}: {key} must be > 0 (got {value})")
        if not positive and key != "yaw" and default is not None and value < 0.0:
            raise InvalidInputError(f"{self.where}: {key} must be >= 0 (got {value})")
        return value

    def vector(self, key: str, n: int, default: Any = None, *, positive: bool = False) -> Any:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, list | tuple) or len(value) != n:
            raise InvalidInputError(
                f"{self.where}: {key} must be a list of {n} numbers (got {value!r})"
            )
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InvalidInputError(
                    f"{self.where}: {key} must hold finite numbers (got {value!r})"
                )
            if positive and v <= 0.0:
                raise InvalidInputError(
                    f"{self.where}: {key} must be positive in every entry (got {value!r})"
                )
            out.append(float(v))
        return tuple(out)

    def string(self, key: str, default: Any = None, *, choices: tuple[str, ...] = ()) -> str:
        value = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(value, str):
            raise InvalidInputError(f"{self.where}: {key} must be a string (got {value!r})")
        if choices and value not in choices:
            raise InvalidInputError(
                f"{self.where}: unknown {key} {value!r} (must be one of: {', '.join(choices)})"
            )
        return value

    def flag(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise InvalidInputError(f"{self.where}: {key} must be true or false (got {value!r})")
        return value

    def sub(self, key: str) -> _Reader:
        value = self._get(key, _REQUIRED)
        return _Reader(value, f"{self.where}.{key}")

    def finish(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise InvalidInputError(
                f"{self.where}: unknown key(s) {', '.join(unknown)} "
                f"(allowed: {', '.join(sorted(self.used))})"
            )


_REQUIRED = object()


def _parse_handle(r: _Reader, front: tuple[float, float]) -> HandleSpec:
    kind = r.string("kind", choices=HANDLE_KINDS)
    thickness = r.number("thickness", 0.02 if kind != "round_bar" else 0.012, positive=True)
    length = r.number("length", thickness if kind == "knob" else 0.12, positive=True)
    handle = HandleSpec(
        kind=kind,
        length_m=length,
        thickness_m=thickness,
        standoff_m=r.number("standoff", 0.04, positive=True),
        offset_m=r.vector("offset", 2, (0.0, 0.0)),
        orientation=r.string("orientation", "horizontal", choices=("horizontal", "vertical")),
        friction=r.number("friction", 0.8, positive=True),
        specular=r.flag("specular", False),
    )
    r.finish()
    if handle.standoff_m <= handle.thickness_m:
        raise InvalidInputError(
            f"{r.where}: standoff ({handle.standoff_m} m) must exceed the thickness "
            f"({handle.thickness_m} m) so the handle stands off the front"
        )
    half_y = (handle.length_m if handle.orientation == "horizontal" else handle.thickness_m) / 2
    half_z = (handle.thickness_m if handle.orientation == "horizontal" else handle.length_m) / 2
    w, h = front
    y, z = handle.offset_m
    if abs(y) + half_y > w / 2 + 1e-9 or abs(z) + half_z > h / 2 + 1e-9:
        raise InvalidInputError(
            f"{r.where}: the handle (offset {handle.offset_m}, length {handle.length_m} m) "
            f"must lie inside the {w} m x {h} m front"
        )
    return handle


def _parse_object(r: _Reader, kitchen: str) -> ArticulatedSpec:
    name = r.string("name")
    r.where = f"{r.where} ({name!r})"
    kind = r.string("kind", choices=tuple(OBJECT_KINDS))
    hinges = OBJECT_KINDS[kind]
    hinge = r.string("hinge", hinges[0] if len(hinges) == 1 else None, choices=hinges)
    size = r.vector("size", 3, positive=True)
    limits = r.vector("limits", 2)
    if not 0.0 <= limits[0] < limits[1]:
        raise InvalidInputError(f"{r.where}: limits must satisfy 0 <= lower < upper (got {limits})")
    if kind != "drawer" and limits[1] > math.pi:
        raise InvalidInputError(
            f"{r.where}: a door's upper limit must be <= pi rad (got {limits[1]})"
        )
    if kind == "drawer" and limits[1] > size[2] * 0.95:
        raise InvalidInputError(
            f"{r.where}: a drawer's stroke ({limits[1]} m) must stay below 95 % of its depth ({size[2]} m)"
        )
    if "physics" not in r.table:
        raise InvalidInputError(f"{r.where}: missing required table 'physics'")
    if "handle" not in r.table:
        raise InvalidInputError(
            f"{r.where}: missing required table 'handle' (every object needs one)"
        )
    pr = r.sub("physics")
    physics = PhysicsSpec(
        mass_kg=pr.number("mass", positive=True),
        friction=pr.number("friction", 0.0),
        damping=pr.number("damping", 0.0),
        spring_stiffness=pr.number("spring_stiffness", 0.0),
        spring_preload=pr.number("spring_preload", 0.0),
        detent=pr.number("detent", 0.0),
        detent_range=pr.number("detent_range", 0.01 if kind == "drawer" else 0.05, positive=True),
    )
    pr.finish()
    handle = _parse_handle(r.sub("handle"), (size[0], size[1]))
    spec = ArticulatedSpec(
        name=name,
        object_id=f"{kitchen}/{name}",
        kind=kind,
        hinge=hinge,
        position=r.vector("position", 3),
        yaw=r.number("yaw", 0.0),
        width_m=size[0],
        height_m=size[1],
        depth_m=size[2],
        limits=limits,
        physics=physics,
        handle=handle,
        color=r.vector("color", 4, _DEFAULT_COLORS[kind]),
    )
    r.finish()
    return spec


def _parse_box(r: _Reader) -> BoxSpec:
    name = r.string("name")
    r.where = f"{r.where} ({name!r})"
    box = BoxSpec(
        name=name,
        center=r.vector("center", 3),
        size=r.vector("size", 3, positive=True),
        yaw=r.number("yaw", 0.0),
        color=r.vector("color", 4, (0.55, 0.55, 0.58, 1.0)),
    )
    r.finish()
    return box


def _corners_2d(center: Vec3, size: Vec3, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    half = np.array([size[0], size[1]]) / 2
    local = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * half
    return np.asarray(local @ rot.T + np.array(center[:2]))


def _boxes_overlap(a: tuple[Vec3, Vec3, float], b: tuple[Vec3, Vec3, float]) -> bool:
    """Separating-axis test for two yawed boxes, shrunk by the tolerance."""
    (ca, sa, ya), (cb, sb, yb) = a, b
    if abs(ca[2] - cb[2]) >= (sa[2] + sb[2]) / 2 - OVERLAP_TOLERANCE_M:
        return False
    pa, pb = _corners_2d(ca, sa, ya), _corners_2d(cb, sb, yb)
    for yaw in (ya, yb):
        for axis in (
            np.array([math.cos(yaw), math.sin(yaw)]),
            np.array([-math.sin(yaw), math.cos(yaw)]),
        ):
            da, db = pa @ axis, pb @ axis
            if (
                da.max() <= db.min() + OVERLAP_TOLERANCE_M
                or db.max() <= da.min() + OVERLAP_TOLERANCE_M
            ):
                return False
    return True


def parse_kitchen(text: str, *, source: str = "<string>") -> KitchenSpec:
    """Parse and validate a kitchen spec from TOML text.

    Raises
    ------
    InvalidInputError
        Naming ``source`` and the offending object: bad TOML, unknown kind, missing handle,
        negative size, overlapping objects, objects outside the room, unknown keys.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{source}: not valid TOML: {exc}") from exc
    top = _Reader(data, source)
    name = top.string("name")
    description = top.string("description", "")
    room = top.sub("room")
    room_size = room.vector("size", 2, positive=True)
    room_height = room.number("height", 2.6, positive=True)
    room.finish()
    robot = top.sub("robot")
    start = robot.vector("start", 3)
    robot.finish()
    raw_boxes = top._get("boxes", [])
    raw_doors = top._get("doors", [])
    raw_objects = top._get("objects", [] if raw_doors else _REQUIRED)
    top.finish()
    if not all(isinstance(raw, list) for raw in (raw_boxes, raw_objects, raw_doors)):
        raise InvalidInputError(
            f"{source}: boxes, objects and doors must be arrays of tables ([[objects]])"
        )
    boxes = tuple(_parse_box(_Reader(b, f"{source}: boxes[{i}]")) for i, b in enumerate(raw_boxes))
    objects = tuple(
        _parse_object(_Reader(o, f"{source}: objects[{i}]"), name)
        for i, o in enumerate(raw_objects)
    )
    from robot_iface.sim._doors import parse_door  # here: _doors imports this module

    doors = tuple(
        parse_door(_Reader(d, f"{source}: doors[{i}]"), name) for i, d in enumerate(raw_doors)
    )
    kitchen = KitchenSpec(
        name=name,
        description=description,
        room_size=room_size,
        room_height_m=room_height,
        robot_start=start,
        boxes=boxes,
        objects=objects,
        source=source,
        doors=doors,
    )
    validate_kitchen(kitchen)
    return kitchen


def validate_kitchen(kitchen: KitchenSpec) -> None:
    """Check a kitchen built in code (e.g. from a semantic map) as ``parse_kitchen`` does.

    Raises
    ------
    InvalidInputError
        No objects, duplicate names, an object or box outside the room, or two that overlap.
    """
    source, boxes, objects = kitchen.source, kitchen.boxes, kitchen.objects
    room_size, room_height = kitchen.room_size, kitchen.room_height_m
    if not objects and not kitchen.doors:
        raise InvalidInputError(f"{source}: a kitchen needs at least one articulated object")
    seen: set[str] = set()
    items: tuple[BoxSpec | ArticulatedSpec | RoomDoorSpec, ...] = (
        *boxes,
        *objects,
        *kitchen.doors,
    )
    for item in items:
        if item.name in seen:
            raise InvalidInputError(
                f"{source}: name {item.name!r} is used twice (names must be unique)"
            )
        seen.add(item.name)
    volumes: list[tuple[str, tuple[Vec3, Vec3, float]]] = [
        (f"box {b.name!r}", (b.center, b.size, b.yaw)) for b in boxes
    ] + [(f"object {o.name!r}", o.footprint()) for o in objects]
    for i, (name_a, vol_a) in enumerate(volumes):
        corners = _corners_2d(*vol_a)
        low_z, high_z = vol_a[0][2] - vol_a[1][2] / 2, vol_a[0][2] + vol_a[1][2] / 2
        if (
            corners.min() < -OVERLAP_TOLERANCE_M
            or np.any(corners.max(axis=0) > np.array(room_size) + OVERLAP_TOLERANCE_M)
            or low_z < -OVERLAP_TOLERANCE_M
            or high_z > room_height + OVERLAP_TOLERANCE_M
        ):
            raise InvalidInputError(
                f"{source}: {name_a} must lie inside the room [0, {room_size[0]}] x "
                f"[0, {room_size[1]}] x [0, {room_height}] m"
            )
        for name_b, vol_b in volumes[i + 1 :]:
            if _boxes_overlap(vol_a, vol_b):
                raise InvalidInputError(
                    f"{source}: {name_a} overlaps {name_b} (they must not intersect)"
                )


def kitchen_names() -> tuple[str, ...]:
    """Names of the kitchens shipped with artimap, sorted."""
    folder = resources.files("robot_iface.sim") / "kitchens"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml")))


def load_kitchen(name_or_path: str | Path) -> KitchenSpec:
    """Load a shipped kitchen by name (see ``kitchen_names``) or a spec file by path.

    Raises
    ------
    NotFoundError
        If it is neither a shipped kitchen nor an existing file.
    InvalidInputError
        If the spec is invalid (see ``parse_kitchen``).
    """
    text_name = str(name_or_path)
    if text_name in kitchen_names():
        res = resources.files("robot_iface.sim") / "kitchens" / f"{text_name}.toml"
        return parse_kitchen(res.read_text(encoding="utf-8"), source=f"{text_name}.toml")
    path = Path(name_or_path)
    if not path.is_file():
        raise NotFoundError(
            f"kitchen {text_name!r} is neither a shipped kitchen ({', '.join(kitchen_names())}) "
            "nor a spec file"
        )
    return parse_kitchen(path.read_text(encoding="utf-8"), source=str(path))
