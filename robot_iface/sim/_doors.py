"""Room doors: a leaf on a vertical hinge in a wall, a spring-loaded lever that releases a latch.

Door frame
----------
Each room door has a frame on the floor at the centre of its doorway, on the wall's centre
line: ``x`` out of the *front* (the side the robot approaches from), ``z`` up, ``y`` to
the right of a person facing the front. The hinge side (``left`` / ``right``) is as that
person sees it; ``opens = "push"`` swings the leaf away from them (towards ``-x``),
``"pull"`` towards them. The lever sits on the front face near the free edge; ``lever =
"clockwise"`` means its free end points to the person's right and is twisted down
clockwise (as they see it), ``"counter_clockwise"`` the mirror image.

Mechanism (all from joint motors and torques, applied every physics step)
---------------------------------------------------------------------------
- the lever turns on its spindle against a return spring (``lever_preload +
  lever_stiffness q``, N m); a locked door's lever is held by a motor of 10^4 N m;
- the latch: while the lever is below ``latch_threshold`` (rad) the bolt is out, and while
  the leaf is within ``LATCH_RANGE_RAD`` of closed the bolt holds it with up to
  ``LATCH_TORQUE_NM`` (the hinge's velocity motor); otherwise the hinge has only its
  Coulomb ``friction`` (N m), a door closer spring ``closer`` (N m, constant) and
  ``damping`` (N m s/rad);
- a blocked door has a fixed obstacle behind it that the leaf hits after a few degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pybullet as p

from articulation import Pose
from articulation.errors import InvalidInputError

if TYPE_CHECKING:
    from robot_iface.sim._spec import _Reader

__all__ = [
    "LATCH_RANGE_RAD",
    "LATCH_TORQUE_NM",
    "LEAF_LINK",
    "LEVER_LINK",
    "RoomDoorSpec",
    "RoomDoorState",
    "RoomDoors",
    "obstacle_urdf",
    "parse_door",
    "room_door_urdf",
]

#: Link indices in a room door's body.
LEAF_LINK = 0
LEVER_LINK = 1
#: The bolt holds the leaf while it is within this angle of closed, radians.
LATCH_RANGE_RAD = 0.02
#: Largest torque the engaged bolt resists, N m (far beyond any robot).
LATCH_TORQUE_NM = 2000.0
#: A locked lever is held by a motor of this torque, N m.
LOCKED_LEVER_TORQUE_NM = 1e4
#: Leaf thickness, wall thickness, gap around the leaf, metres.
LEAF_M = 0.04
DOOR_WALL_M = 0.1
DOOR_GAP_M = 0.004
#: Distance from the free edge to the nearest end of the lever bar, metres.
LEVER_EDGE_M = 0.05
#: Lever bar cross-section (square), metres.
LEVER_BAR_M = 0.02

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True, eq=False)
class RoomDoorSpec:
    """One room door in a wall (see the module docstring for frames and mechanism).

    Attributes
    ----------
    door_id : ``"<kitchen>/<name>"``.
    position : (x, y) of the doorway centre on the floor, world frame, metres.
    yaw : heading of the front normal (door x) about world z, radians.
    width_m, height_m : the doorway's clear width and height; wall_m : length of the wall
        segment the doorway sits in (centred on it); wall_height_m : its height.
    hinge : ``left`` | ``right``; opens : ``push`` | ``pull``;
    lever : ``clockwise`` | ``counter_clockwise`` (twist-down direction seen from the front).
    limit_rad : largest opening.
    lever_length_m, lever_height_m, lever_standoff_m : the lever bar's length, the spindle's
        height above the floor and the bar's distance from the leaf face.
    lever_limit_rad : the lever's end stop; latch_threshold_rad : where the bolt retracts.
    """

    name: str
    door_id: str
    position: Vec2
    yaw: float
    width_m: float
    height_m: float
    wall_m: float
    wall_height_m: float
    hinge: str
    opens: str
    lever: str
    locked: bool
    blocked: bool
    limit_rad: float
    mass_kg: float
    friction: float
    damping: float
    closer: float
    lever_length_m: float
    lever_height_m: float
    lever_standoff_m: float
    lever_limit_rad: float
    latch_threshold_rad: float
    lever_preload: float
    lever_stiffness: float

    # geometry in the door frame -------------------------------------------------------------
    @property
    def leaf_width_m(self) -> float:
        """Width of the leaf (the doorway less the gaps), metres."""
        return self.width_m - 2 * DOOR_GAP_M

    @property
    def leaf_height_m(self) -> float:
        """Height of the leaf, metres."""
        return self.height_m - 2 * DOOR_GAP_M

    def X_world_door(self) -> Pose:
        """Pose of the door frame (doorway centre on the floor) in the world."""
        return Pose.from_xyz_rpy((*self.position, 0.0), (0.0, 0.0, self.yaw))

    def hinge_frame(self) -> tuple[Vec3, Vec3]:
        """Hinge axis point and unit direction in the door frame (positive q opens)."""
        side = -1.0 if self.hinge == "left" else 1.0
        y = side * (self.leaf_width_m / 2)
        x = -LEAF_M / 2 if self.opens == "push" else LEAF_M / 2
        s = 1.0 if (self.hinge == "left") == (self.opens == "push") else -1.0
        return (x, y, 0.0), (0.0, 0.0, s)

    @property
    def lever_sign(self) -> float:
        """+1 if the lever's free end points to door +y (clockwise), else -1."""
        return 1.0 if self.lever == "clockwise" else -1.0

    def spindle_door(self) -> Vec3:
        """The lever's spindle on the leaf's front face, door frame, metres."""
        free_side = 1.0 if self.hinge == "left" else -1.0  # y sign of the free edge
        edge = free_side * self.leaf_width_m / 2
        toward_hinge = self.lever_sign == -free_side
        inset = LEVER_EDGE_M if toward_hinge else LEVER_EDGE_M + self.lever_length_m
        return (LEAF_M / 2, edge - free_side * inset, self.lever_height_m)

    def X_door_handle(self) -> Pose:
        """Closed lever's grasp frame (bar centre) in the door frame: x out, y along the bar."""
        sx, sy, sz = self.spindle_door()
        return Pose.from_xyz_rpy(
            (sx + self.lever_standoff_m, sy + self.lever_sign * self.lever_length_m / 2, sz),
            (0.0, 0.0, 0.0),
        )

    def X_world_handle(self) -> Pose:
        """Closed lever's grasp frame in the world."""
        return self.X_world_door() @ self.X_door_handle()

    def obstacle_door(self) -> tuple[Vec3, Vec3]:
        """Centre and size of a blocked door's obstacle, door frame (behind the leaf)."""
        free_side = 1.0 if self.hinge == "left" else -1.0
        back = -1.0 if self.opens == "push" else 1.0
        y = free_side * (self.leaf_width_m / 2 - 0.25)
        x = back * (LEAF_M / 2 + 0.09 + 0.1)
        return (x, y, 0.45), (0.2, 0.3, 0.9)


@dataclass(frozen=True, slots=True, eq=False)
class RoomDoorState:
    """True state of a room door (evaluation only): angles in radians."""

    door_id: str
    opening: float
    lever_angle: float
    latched: bool
    locked: bool


def parse_door(r: _Reader, kitchen: str) -> RoomDoorSpec:
    """Read one ``[[doors]]`` table (see docs/doors.md for the keys)."""
    name = r.string("name")
    r.where = f"{r.where} ({name!r})"
    width, height = r.vector("size", 2, positive=True)
    ph = r.sub("physics") if "physics" in r.table else None
    phys: dict[str, float] = {
        "mass": 15.0,
        "friction": 0.5,
        "damping": 2.0,
        "closer": 0.0,
        "latch_threshold": 0.45,
        "lever_preload": 0.25,
        "lever_stiffness": 0.3,
    }
    if ph is not None:
        for key, default in list(phys.items()):
            phys[key] = ph.number(key, default, positive=key in ("mass", "latch_threshold"))
        ph.finish()
    lv = r.sub("handle") if "handle" in r.table else None
    lever_keys: dict[str, float] = {"length": 0.12, "height": 1.0, "standoff": 0.06, "limit": 0.8}
    if lv is not None:
        for key, default in list(lever_keys.items()):
            lever_keys[key] = lv.number(key, default, positive=True)
        lever_dir = lv.string("direction", "clockwise", choices=("clockwise", "counter_clockwise"))
        lv.finish()
    else:
        lever_dir = "clockwise"
    spec = RoomDoorSpec(
        name=name,
        door_id=f"{kitchen}/{name}",
        position=r.vector("position", 2),
        yaw=r.number("yaw", 0.0),
        width_m=width,
        height_m=height,
        wall_m=r.number("wall", width + 1.0, positive=True),
        wall_height_m=r.number("wall_height", height + 0.4, positive=True),
        hinge=r.string("hinge", choices=("left", "right")),
        opens=r.string("opens", choices=("push", "pull")),
        lever=lever_dir,
        locked=r.flag("locked", False),
        blocked=r.flag("blocked", False),
        limit_rad=r.number("limit", 1.7, positive=True),
        mass_kg=phys["mass"],
        friction=phys["friction"],
        damping=phys["damping"],
        closer=phys["closer"],
        lever_length_m=lever_keys["length"],
        lever_height_m=lever_keys["height"],
        lever_standoff_m=lever_keys["standoff"],
        lever_limit_rad=lever_keys["limit"],
        latch_threshold_rad=phys["latch_threshold"],
        lever_preload=phys["lever_preload"],
        lever_stiffness=phys["lever_stiffness"],
    )
    r.finish()
    _check_door(spec, r.where)
    return spec


def _check_door(d: RoomDoorSpec, where: str) -> None:
    if d.wall_m < d.width_m + 0.2:
        raise InvalidInputError(
            f"{where}: wall ({d.wall_m} m) must be at least 0.2 m longer than the doorway "
            f"({d.width_m} m)"
        )
    if d.wall_height_m <= d.height_m:
        raise InvalidInputError(
            f"{where}: wall_height ({d.wall_height_m} m) must exceed the doorway height "
            f"({d.height_m} m)"
        )
    if not d.latch_threshold_rad < d.lever_limit_rad:
        raise InvalidInputError(
            f"{where}: latch_threshold ({d.latch_threshold_rad} rad) must lie below the "
            f"lever's limit ({d.lever_limit_rad} rad), or the latch never releases"
        )
    if d.limit_rad > math.pi:
        raise InvalidInputError(f"{where}: limit must be <= pi rad (got {d.limit_rad})")
    if not 0.3 < d.lever_height_m < d.leaf_height_m - 0.1:
        raise InvalidInputError(
            f"{where}: handle height ({d.lever_height_m} m) must lie between 0.3 m and 0.1 m "
            f"below the leaf's top ({d.leaf_height_m:.3f} m)"
        )
    if d.lever_length_m + LEVER_EDGE_M + 0.05 > d.leaf_width_m / 2:
        raise InvalidInputError(
            f"{where}: lever length ({d.lever_length_m} m) must fit on the leaf's free half"
        )


# URDF -----------------------------------------------------------------------------------------
def obstacle_urdf(d: RoomDoorSpec) -> str:
    """URDF of a blocked door's obstacle, a static box in the door frame.

    A body of its own: PyBullet does not collide the links of one body with each other.
    """
    from robot_iface.sim._urdf import _box

    centre, size = d.obstacle_door()
    return (
        f'<?xml version="1.0"?>\n<robot name="{d.name}_obstacle"><link name="obstacle">'
        '<inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>'
        f"</inertial>{_box(centre, size, (0.3, 0.3, 0.35, 1.0))}</link></robot>\n"
    )


def room_door_urdf(d: RoomDoorSpec) -> str:
    """URDF of one room door: wall with doorway, leaf on its hinge, lever."""
    from robot_iface.sim._urdf import _box, _f, _inertial

    wall_rgba = (0.9, 0.89, 0.85, 1.0)
    leaf_rgba = (0.62, 0.45, 0.3, 1.0)
    lever_rgba = (0.7, 0.7, 0.72, 1.0)
    w, wl, hw = d.width_m, d.wall_m, d.wall_height_m
    side_len = (wl - w) / 2
    parts = [
        _box((0.0, -(w / 2 + side_len / 2), hw / 2), (DOOR_WALL_M, side_len, hw), wall_rgba),
        _box((0.0, w / 2 + side_len / 2, hw / 2), (DOOR_WALL_M, side_len, hw), wall_rgba),
        _box((0.0, 0.0, (d.height_m + hw) / 2), (DOOR_WALL_M, w, hw - d.height_m), wall_rgba),
    ]
    (hx, hy, _), axis = d.hinge_frame()
    leaf_size = (LEAF_M, d.leaf_width_m, d.leaf_height_m)
    leaf_centre = (-hx, -hy, DOOR_GAP_M + d.leaf_height_m / 2)
    sx, sy, sz = d.spindle_door()
    s, L, t = d.lever_standoff_m, d.lever_length_m, LEVER_BAR_M
    sign = d.lever_sign
    lever = _box((s / 2, 0.0, 0.0), (s, 0.018, 0.018), lever_rgba) + _box(
        (s, sign * L / 2, 0.0), (t, L, t), lever_rgba
    )
    lever_axis = (-sign, 0.0, 0.0)
    return f"""<?xml version="1.0"?>
<robot name="{d.name}">
  <link name="wall">{_inertial(1.0, (0.0, 0.0, 1.0), (0.1, 1.0, 2.0))}{"".join(parts)}</link>
  <link name="leaf">{_inertial(d.mass_kg, leaf_centre, leaf_size)}{_box(leaf_centre, leaf_size, leaf_rgba)}</link>
  <link name="lever">{_inertial(0.1, (s, sign * L / 2, 0.0), (t, L, t))}{lever}</link>
  <joint name="hinge" type="revolute">
    <parent link="wall"/><child link="leaf"/>
    <origin xyz="{_f((hx, hy, 0.0))}"/><axis xyz="{_f(axis)}"/>
    <limit lower="0" upper="{d.limit_rad:.6g}" effort="100000" velocity="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="lever_spindle" type="revolute">
    <parent link="leaf"/><child link="lever"/>
    <origin xyz="{_f((sx - hx, sy - hy, sz))}"/><axis xyz="{_f(lever_axis)}"/>
    <limit lower="0" upper="{d.lever_limit_rad:.6g}" effort="100000" velocity="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>
</robot>
"""


# physics --------------------------------------------------------------------------------------
class RoomDoors:
    """The room doors of one world: bodies, their mechanisms each step, their true state."""

    def __init__(self, doors: tuple[RoomDoorSpec, ...], client: int, write: Any) -> None:
        self.client = client
        self.specs = {d.door_id: d for d in doors}
        self.bodies: dict[str, int] = {}
        self.obstacles: dict[str, int] = {}
        self._hinge_force: dict[str, float] = {}
        for i, d in enumerate(doors):
            X = d.X_world_door()
            body = p.loadURDF(
                write(f"room_door{i}", room_door_urdf(d)),
                basePosition=X.position.tolist(),
                baseOrientation=X.quaternion.tolist(),
                useFixedBase=True,
                physicsClientId=client,
            )
            lever_hold = LOCKED_LEVER_TORQUE_NM if d.locked else 0.02
            p.setJointMotorControl2(
                body, 1, p.VELOCITY_CONTROL, targetVelocity=0.0, force=lever_hold,
                physicsClientId=client,
            )  # fmt: skip
            for link in (LEAF_LINK, LEVER_LINK):
                p.changeDynamics(
                    body, link, linearDamping=0.0, angularDamping=0.0, lateralFriction=0.8,
                    physicsClientId=client,
                )  # fmt: skip
            self.bodies[d.door_id] = body
            if d.blocked:
                self.obstacles[d.door_id] = p.loadURDF(
                    write(f"room_door{i}_obstacle", obstacle_urdf(d)),
                    basePosition=X.position.tolist(),
                    baseOrientation=X.quaternion.tolist(),
                    useFixedBase=True,
                    physicsClientId=client,
                )
            self._set_hinge_hold(d.door_id, LATCH_TORQUE_NM)

    def _set_hinge_hold(self, door_id: str, force: float) -> None:
        if self._hinge_force.get(door_id) == force:
            return
        self._hinge_force[door_id] = force
        p.setJointMotorControl2(
            self.bodies[door_id], 0, p.VELOCITY_CONTROL, targetVelocity=0.0, force=force,
            physicsClientId=self.client,
        )  # fmt: skip

    def spec(self, door_id: str) -> RoomDoorSpec:
        """The spec of a door by id or bare name."""
        for d in self.specs.values():
            if door_id in (d.door_id, d.name):
                return d
        raise InvalidInputError(
            f"no room door {door_id!r} (doors: {', '.join(self.specs) or 'none'})"
        )

    def pre_step(self) -> None:
        """Lever spring, latch, hinge friction, closer and damping for one physics step."""
        c = self.client
        for door_id, body in self.bodies.items():
            d = self.specs[door_id]
            (q, dq, *_), (ql, dql, *_) = p.getJointStates(body, [0, 1], physicsClientId=c)
            bolt_out = ql < d.latch_threshold_rad
            hold = LATCH_TORQUE_NM if bolt_out and q < LATCH_RANGE_RAD else d.friction
            self._set_hinge_hold(door_id, hold)
            hinge_tau = -d.damping * dq - (d.closer if q > 0.0 else 0.0)
            lever_tau = -(d.lever_preload + d.lever_stiffness * ql) - 0.02 * dql
            p.setJointMotorControlArray(
                body, [0, 1], p.TORQUE_CONTROL, forces=[hinge_tau, lever_tau], physicsClientId=c
            )

    def state(self, door_id: str) -> RoomDoorState:
        """True opening, lever angle, latch and lock of a door (evaluation only)."""
        d = self.spec(door_id)
        (q, *_), (ql, *_) = p.getJointStates(
            self.bodies[d.door_id], [0, 1], physicsClientId=self.client
        )
        return RoomDoorState(
            door_id=d.door_id,
            opening=float(q),
            lever_angle=float(ql),
            latched=bool(ql < d.latch_threshold_rad and q < LATCH_RANGE_RAD),
            locked=d.locked,
        )

    def set_opening(self, door_id: str, q: float) -> None:
        """Teleport a door's leaf to ``q`` (radians, at rest); tests only."""
        d = self.spec(door_id)
        if not 0.0 <= q <= d.limit_rad:
            raise InvalidInputError(
                f"opening of {d.door_id} must lie in [0, {d.limit_rad}] (got {q})"
            )
        p.resetJointState(self.bodies[d.door_id], 0, float(q), 0.0, physicsClientId=self.client)

    def lever_pose(self, door_id: str) -> Pose:
        """True grasp frame of the lever bar's centre now, world (evaluation only)."""
        d = self.spec(door_id)
        st = p.getLinkState(
            self.bodies[d.door_id], LEVER_LINK, computeForwardKinematics=True,
            physicsClientId=self.client,
        )  # fmt: skip
        X_world_lever = Pose(np.array(st[4]), np.array(st[5]))
        return X_world_lever @ Pose(
            np.array([d.lever_standoff_m, d.lever_sign * d.lever_length_m / 2, 0.0])
        )
