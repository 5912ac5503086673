"""URDF text for kitchens (static structure, one articulated body per object) and the robot.

URDF joint damping and friction stay zero here on purpose: PyBullet's own joint damping is
unstable when large, so springs, detents and damping are applied as joint torques every
physics step by the world (``_world.py``), and Coulomb friction by the joint's velocity motor.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pybullet_data

from robot_iface.sim._spec import (
    FRONT_THICKNESS_M,
    ArticulatedSpec,
    BoxSpec,
    KitchenSpec,
)

#: Thickness of carcass panels, metres.
PANEL_M = 0.018
#: Gap between a front and its neighbours / its carcass, metres.
GAP_M = 0.002
#: Wall thickness, metres.
WALL_M = 0.1

# Link indices inside every articulated object's body.
MOVING_LINK = 0
HANDLE_LINK = 1


def _f(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _material(rgba: tuple[float, ...]) -> str:
    # URDF materials are shared by name: one name per colour.
    name = "c" + "_".join(f"{round(v * 1000)}" for v in rgba)
    return f'<material name="{name}"><color rgba="{_f(rgba)}"/></material>'


def _box(
    xyz: tuple[float, ...],
    size: tuple[float, ...],
    rgba: tuple[float, ...],
    *,
    rpy: tuple[float, ...] = (0.0, 0.0, 0.0),
) -> str:
    origin = f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>'
    geom = f'<geometry><box size="{_f(size)}"/></geometry>'
    return f"<visual>{origin}{geom}{_material(rgba)}</visual><collision>{origin}{geom}</collision>"


def _cylinder(
    xyz: tuple[float, ...],
    radius: float,
    length: float,
    rgba: tuple[float, ...],
    *,
    rpy: tuple[float, ...] = (0.0, 0.0, 0.0),
) -> str:
    origin = f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>'
    geom = f'<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
    return f"<visual>{origin}{geom}{_material(rgba)}</visual><collision>{origin}{geom}</collision>"


def _sphere(xyz: tuple[float, ...], radius: float, rgba: tuple[float, ...]) -> str:
    origin = f'<origin xyz="{_f(xyz)}"/>'
    geom = f'<geometry><sphere radius="{radius:.6g}"/></geometry>'
    return f"<visual>{origin}{geom}{_material(rgba)}</visual><collision>{origin}{geom}</collision>"


def _inertial(mass: float, xyz: tuple[float, ...], size: tuple[float, float, float]) -> str:
    a, b, c = size
    ixx = mass * (b * b + c * c) / 12
    iyy = mass * (a * a + c * c) / 12
    izz = mass * (a * a + b * b) / 12
    return (
        f'<inertial><origin xyz="{_f(xyz)}"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def handle_geometry(obj: ArticulatedSpec, rgba: tuple[float, ...]) -> str:
    """Visual + collision elements of a handle, in its grasp frame (x out, y along the bar)."""
    h = obj.handle
    s, t, L = h.standoff_m, h.thickness_m, h.length_m
    post_len = s - t / 2
    post = (post_len, 0.012, 0.012)
    parts: list[str] = []
    if h.kind == "knob":
        parts.append(_sphere((0.0, 0.0, 0.0), L / 2, rgba))
        stem = s - L / 2 + 0.005
        parts.append(
            _cylinder((-s + stem / 2, 0.0, 0.0), 0.008, stem, rgba, rpy=(0.0, math.pi / 2, 0.0))
        )
        return "".join(parts)
    if h.kind == "round_bar":
        parts.append(_cylinder((0.0, 0.0, 0.0), t / 2, L, rgba, rpy=(math.pi / 2, 0.0, 0.0)))
    else:  # bar and lever: rectangular cross-section
        # 1.8 t deep and t across the fingers: a flat grip patch that resists rolling.
        parts.append(_box((0.0, 0.0, 0.0), (1.8 * t, L, t), rgba))
    post_x = -s + post_len / 2
    if h.kind == "lever":
        parts.append(_box((post_x, -L / 2 + 0.012, 0.0), post, rgba))
    else:
        for y in (-L / 2 + 0.012, L / 2 - 0.012):
            parts.append(_box((post_x, y, 0.0), post, rgba))
    return "".join(parts)


def object_urdf(obj: ArticulatedSpec) -> str:
    """URDF of one articulated object: fixed carcass, moving front (+ drawer box), handle."""
    t = FRONT_THICKNESS_M
    w, h, d = obj.width_m, obj.height_m, obj.depth_m
    carcass_rgba = (*tuple(0.8 * c for c in obj.color[:3]), 1.0)
    back = d - t - GAP_M  # depth of the carcass behind the front
    xc = -t - GAP_M - back / 2
    carcass = "".join(
        [
            _box((xc, 0.0, h / 2 - PANEL_M / 2), (back, w, PANEL_M), carcass_rgba),
            _box((xc, 0.0, -h / 2 + PANEL_M / 2), (back, w, PANEL_M), carcass_rgba),
            _box((xc, -w / 2 + PANEL_M / 2, 0.0), (back, PANEL_M, h - 2 * PANEL_M), carcass_rgba),
            _box((xc, w / 2 - PANEL_M / 2, 0.0), (back, PANEL_M, h - 2 * PANEL_M), carcass_rgba),
            _box(
                (-d + PANEL_M / 2, 0.0, 0.0),
                (PANEL_M, w - 2 * PANEL_M, h - 2 * PANEL_M),
                carcass_rgba,
            ),
        ]
    )
    origin, axis = obj.joint_frame()
    ox, oy, oz = origin
    front_size = (t, w - 2 * GAP_M, h - 2 * GAP_M)
    front_centre = (-t / 2 - ox, -oy, -oz)
    moving = _box(front_centre, front_size, obj.color)
    mass = obj.physics.mass_kg
    if obj.kind == "drawer":
        inner_w = w - 2 * PANEL_M - 0.016
        inner_d = back - 0.04
        inner_h = max(0.04, (h - 2 * PANEL_M) * 0.7)
        zb = -h / 2 + PANEL_M + 0.01
        box_rgba = (*tuple(0.9 * c for c in obj.color[:3]), 1.0)
        xm = -t - inner_d / 2
        moving += "".join(
            [
                _box((xm, 0.0, zb + 0.006), (inner_d, inner_w, 0.012), box_rgba),
                _box(
                    (xm, -inner_w / 2 + 0.006, zb + inner_h / 2),
                    (inner_d, 0.012, inner_h),
                    box_rgba,
                ),
                _box(
                    (xm, inner_w / 2 - 0.006, zb + inner_h / 2), (inner_d, 0.012, inner_h), box_rgba
                ),
                _box(
                    (-t - inner_d + 0.006, 0.0, zb + inner_h / 2),
                    (0.012, inner_w, inner_h),
                    box_rgba,
                ),
            ]
        )
        inertial = _inertial(mass, (-d / 3, 0.0, 0.0), (d, w, h))
    else:
        inertial = _inertial(mass, front_centre, front_size)
    hp = obj.handle.X_object_handle()
    hx, hy, hz = (float(v) for v in hp.position)
    h_rpy = (math.pi / 2, 0.0, 0.0) if obj.handle.orientation == "vertical" else (0.0, 0.0, 0.0)
    handle_rgba = (0.97, 0.97, 0.99, 1.0) if obj.handle.specular else (0.12, 0.12, 0.12, 1.0)
    lo, hi = obj.limits
    joint_type = "prismatic" if obj.joint_type == "prismatic" else "revolute"
    return f"""<?xml version="1.0"?>
<robot name="{obj.name}">
  <link name="carcass">{_inertial(1.0, (xc, 0.0, 0.0), (back, w, h))}{carcass}</link>
  <link name="moving">{inertial}{moving}</link>
  <link name="handle">{_inertial(0.05, (0.0, 0.0, 0.0), (0.02, 0.02, 0.02))}{handle_geometry(obj, handle_rgba)}</link>
  <joint name="joint" type="{joint_type}">
    <parent link="carcass"/><child link="moving"/>
    <origin xyz="{_f(origin)}"/><axis xyz="{_f(axis)}"/>
    <limit lower="{lo:.6g}" upper="{hi:.6g}" effort="100000" velocity="100"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <joint name="handle_joint" type="fixed">
    <parent link="moving"/><child link="handle"/>
    <origin xyz="{_f((hx - ox, hy - oy, hz - oz))}" rpy="{_f(h_rpy)}"/>
  </joint>
</robot>
"""


def _static_elements(box: BoxSpec) -> str:
    return _box(box.center, box.size, box.color, rpy=(0.0, 0.0, box.yaw))


def structure_urdf(kitchen: KitchenSpec) -> str:
    """URDF of the static structure: floor slab, four walls and every static box."""
    X, Y = kitchen.room_size
    H = kitchen.room_height_m
    wall_rgba = (0.93, 0.92, 0.88, 1.0)
    floor_rgba = (0.62, 0.58, 0.52, 1.0)
    parts = [
        _box((X / 2, Y / 2, -0.05), (X + 2 * WALL_M, Y + 2 * WALL_M, 0.1), floor_rgba),
        _box((X / 2, -WALL_M / 2, H / 2), (X + 2 * WALL_M, WALL_M, H), wall_rgba),
        _box((X / 2, Y + WALL_M / 2, H / 2), (X + 2 * WALL_M, WALL_M, H), wall_rgba),
        _box((-WALL_M / 2, Y / 2, H / 2), (WALL_M, Y, H), wall_rgba),
        _box((X + WALL_M / 2, Y / 2, H / 2), (WALL_M, Y, H), wall_rgba),
    ]
    parts += [_static_elements(b) for b in kitchen.boxes]
    return (
        f'<?xml version="1.0"?>\n<robot name="{kitchen.name}_structure"><link name="structure">'
        f'<inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"{''.join(parts)}</link></robot>\n"
    )


# robot -----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RobotGeometry:
    """Fixed dimensions of the simulated mobile manipulator (metres)."""

    base_size: tuple[float, float, float] = (0.56, 0.56, 0.30)
    base_clearance: float = 0.02
    torso_origin: tuple[float, float, float] = (-0.12, 0.0, 0.32)
    torso_travel: float = 0.45
    torso_size: tuple[float, float, float] = (0.2, 0.28, 0.95)
    arm_mount: tuple[float, float, float] = (0.2, 0.0, 0.08)
    head_origin: tuple[float, float, float] = (-0.02, 0.0, 1.0)
    camera_offset: tuple[float, float, float] = (0.06, 0.0, 0.05)
    tcp_offset: float = 0.1034


GEOMETRY = RobotGeometry()

_ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))


def _panda_tree() -> ET.Element:
    path = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    root = ET.parse(path).getroot()
    meshes = path.parent / "meshes"
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://meshes/"):
            mesh.set("filename", str(meshes / name[len("package://meshes/") :]))
    for link in root.findall("link"):
        if link.get("name") in ("panda_leftfinger", "panda_rightfinger"):
            for tag in ("collision", "contact"):
                for el in link.findall(tag):
                    link.remove(el)
            sign = 1.0 if link.get("name") == "panda_leftfinger" else -1.0
            # Flat rubber pads at the fingertips: a clean contact patch for friction grasps.
            pad = ET.fromstring(
                f'<collision><origin xyz="0 {sign * 0.0045:.4f} 0.044"/>'
                '<geometry><box size="0.02 0.009 0.022"/></geometry></collision>'
            )
            link.append(pad)
    for joint in root.findall("joint"):
        for tag in ("safety_controller",):
            for el in joint.findall(tag):
                joint.remove(el)
        mimic = joint.find("mimic")
        if mimic is not None:
            joint.remove(mimic)
    root.remove(next(j for j in root.findall("joint") if j.get("name") == "panda_grasptarget_hand"))
    root.remove(next(lk for lk in root.findall("link") if lk.get("name") == "panda_grasptarget"))
    return root


def _tcp_elements(g: RobotGeometry) -> list[ET.Element]:
    return [
        ET.fromstring(
            '<link name="gripper_tcp"><inertial><mass value="0.001"/>'
            '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        ),
        ET.fromstring(
            f'<joint name="gripper_tcp_joint" type="fixed"><parent link="panda_hand"/>'
            f'<child link="gripper_tcp"/><origin xyz="0 0 {g.tcp_offset}"/></joint>'
        ),
    ]


def robot_urdf(g: RobotGeometry = GEOMETRY) -> str:
    """The whole robot: planar base joints (x, y, yaw), torso lift, Panda arm, head."""
    _bx, _by, bz = g.base_size
    _tx, _ty, tz = g.torso_size
    light = (0.3, 0.32, 0.36, 1.0)
    dark = (0.15, 0.15, 0.17, 1.0)
    tiny = '<inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    chain = f"""
<robot name="artimap_robot">
  <link name="world_root">{tiny}</link>
  <link name="base_x_link">{tiny}</link>
  <link name="base_y_link">{tiny}</link>
  <link name="base_link">{_inertial(60.0, (0, 0, g.base_clearance + bz / 2), g.base_size)}{_box((0, 0, g.base_clearance + bz / 2), g.base_size, light)}</link>
  <link name="torso_link">{_inertial(10.0, (0, 0, tz / 2), g.torso_size)}{_box((0, 0, tz / 2), g.torso_size, dark)}</link>
  <link name="head_pan_link">{tiny}</link>
  <link name="head_link">{_inertial(0.5, (0, 0, 0), (0.08, 0.2, 0.06))}{_box((0.0, 0.0, 0.0), (0.06, 0.24, 0.05), dark)}</link>
  <joint name="base_x" type="prismatic"><parent link="world_root"/><child link="base_x_link"/>
    <axis xyz="1 0 0"/><limit lower="-100" upper="100" effort="100000" velocity="10"/></joint>
  <joint name="base_y" type="prismatic"><parent link="base_x_link"/><child link="base_y_link"/>
    <axis xyz="0 1 0"/><limit lower="-100" upper="100" effort="100000" velocity="10"/></joint>
  <joint name="base_yaw" type="continuous"><parent link="base_y_link"/><child link="base_link"/>
    <axis xyz="0 0 1"/><limit effort="100000" velocity="10"/></joint>
  <joint name="torso_lift" type="prismatic"><parent link="base_link"/><child link="torso_link"/>
    <origin xyz="{_f(g.torso_origin)}"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="{g.torso_travel}" effort="100000" velocity="0.2"/></joint>
  <joint name="head_pan" type="revolute"><parent link="torso_link"/><child link="head_pan_link"/>
    <origin xyz="{_f(g.head_origin)}"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="1000" velocity="3"/></joint>
  <joint name="head_tilt" type="revolute"><parent link="head_pan_link"/><child link="head_link"/>
    <origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="1.3" effort="1000" velocity="3"/></joint>
  <joint name="arm_mount" type="fixed"><parent link="torso_link"/><child link="panda_link0"/>
    <origin xyz="{_f(g.arm_mount)}"/></joint>
</robot>"""
    root = ET.fromstring(chain)
    panda = _panda_tree()
    for el in list(panda):
        root.append(el)
    for el in _tcp_elements(g):
        root.append(el)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


def arm_urdf(g: RobotGeometry = GEOMETRY) -> str:
    """Kinematic model of the arm alone (root ``panda_link0``, fingers fixed) for FK and IK."""
    panda = _panda_tree()
    for joint in panda.findall("joint"):
        if joint.get("name", "").startswith("panda_finger_joint"):
            joint.set("type", "fixed")
    for link in panda.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for el in _tcp_elements(g):
        panda.append(el)
    return '<?xml version="1.0"?>\n' + ET.tostring(panda, encoding="unicode")


ARM_JOINT_NAMES = _ARM_JOINTS
