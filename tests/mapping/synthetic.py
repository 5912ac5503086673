"""Synthetic RGB-D scenes for the mapping tests: a numpy z-buffer ray caster of oriented boxes.

World: z up, floor at z = 0, a wall at x = 3 m, the ceiling at 2.6 m. A kitchen unit stands
against the wall; its frame F has x out of the fronts (towards the room), z up, and the
front faces at x_F = 0. Camera frame: x right, y down, z forward (pinhole, OpenCV style).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from articulation import Pose

W, H = 640, 480
K = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
WOOD = (200, 175, 135)
DARK = (55, 45, 40)
METAL = (150, 150, 160)
SHINY = (235, 235, 240)


@dataclass
class Box:
    """An oriented box: pose of its centre, half extents (metres), colour, label."""

    X_world_box: Pose
    half: np.ndarray
    colour: tuple[int, int, int]
    label: str
    specular: bool = False


@dataclass
class HandleTruth:
    """Ground truth of one handle (evaluation only)."""

    name: str
    kind: str
    position_world: np.ndarray
    direction_world: np.ndarray
    specular: bool
    length_m: float


@dataclass
class DoorTruth:
    """Ground truth of one front (door or drawer) as seen closed."""

    name: str
    X_world_door: Pose  # centre of the front face, x out of the front, z up
    width_m: float
    height_m: float
    handle: str


@dataclass
class Scene:
    """Boxes plus the ground truth of the handles and fronts they contain."""

    boxes: list[Box] = field(default_factory=list)
    handles: list[HandleTruth] = field(default_factory=list)
    doors: list[DoorTruth] = field(default_factory=list)

    def labels(self) -> list[str]:
        return [b.label for b in self.boxes]


@dataclass
class Frame:
    depth: np.ndarray  # (H, W) float32, metres, NaN = no return
    rgb: np.ndarray  # (H, W, 3) uint8
    label: np.ndarray  # (H, W) int, index into scene.boxes, -1 = nothing
    K: np.ndarray
    X_world_camera: Pose


def look_at(eye, target) -> Pose:
    """Camera pose at ``eye`` looking at ``target`` (camera y down, world z up)."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, y, z])
    M[:3, 3] = eye
    return Pose.from_matrix(M)


def _box(X_parent: Pose, lo, hi, colour, label, specular=False) -> Box:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Box(X_parent @ Pose((lo + hi) / 2), (hi - lo) / 2, colour, label, specular)


def add_handle(
    scene: Scene,
    X_world_front: Pose,
    name: str,
    kind: str,
    y: float,
    z: float,
    *,
    vertical: bool = False,
    length: float = 0.16,
    specular: bool = False,
) -> None:
    """Add a handle on a front whose frame has x out of the face at x = 0 (y, z in the face)."""
    c = METAL if not specular else SHINY
    if kind == "bar":
        along = np.array([0.0, 0.0, 1.0]) if vertical else np.array([0.0, 1.0, 0.0])
        half = np.array([0.006, 0.006, 0.006]) + along * (length / 2 - 0.006)
        centre = np.array([0.035, y, z])
        scene.boxes.append(_box(X_world_front, centre - half, centre + half, c, name, specular))
        for s in (-1, 1):
            foot = centre + along * s * (length / 2 - 0.015)
            fh = np.array([0.015, 0.005, 0.005])
            scene.boxes.append(
                _box(
                    X_world_front,
                    foot - fh - [0.02, 0, 0],
                    foot + fh - [0.02, 0, 0],
                    c,
                    name,
                    specular,
                )
            )
        direction = along
        grip = centre
    elif kind == "knob":
        grip = np.array([0.03, y, z])
        h = np.array([0.014, 0.015, 0.015])
        scene.boxes.append(_box(X_world_front, grip - h, grip + h, c, name, specular))
        stem = np.array([0.008, 0.006, 0.006])
        sc = np.array([0.008, y, z])
        scene.boxes.append(_box(X_world_front, sc - stem, sc + stem, c, name, specular))
        direction = np.array([0.0, 0.0, 1.0])
        length = 0.03
    elif kind == "lever":
        rose = np.array([0.0075, y, z])
        rh = np.array([0.0075, 0.03, 0.03])
        scene.boxes.append(_box(X_world_front, rose - rh, rose + rh, c, name, specular))
        grip = np.array([0.035, y + 0.055, z])
        gh = np.array([0.007, 0.065, 0.01])
        scene.boxes.append(_box(X_world_front, grip - gh, grip + gh, c, name, specular))
        sc = np.array([0.02, y, z])
        sh = np.array([0.012, 0.008, 0.008])
        scene.boxes.append(_box(X_world_front, sc - sh, sc + sh, c, name, specular))
        direction = np.array([0.0, 1.0, 0.0])
        length = 0.13
    else:
        raise ValueError(kind)
    R = X_world_front.rotation_matrix()
    scene.handles.append(
        HandleTruth(
            name,
            kind,
            X_world_front.transform_points(grip[None])[0],
            R @ direction,
            specular,
            length,
        )
    )


def room(scene: Scene) -> None:
    """Floor, back wall (x = 3 m) and ceiling."""
    scene.boxes.append(_box(Pose.identity(), [-6, -6, -0.1], [6, 6, 0.0], (120, 120, 115), "floor"))
    scene.boxes.append(
        _box(Pose.identity(), [3.0, -6, 0.0], [3.1, 6, 2.6], (225, 222, 210), "wall")
    )
    scene.boxes.append(
        _box(Pose.identity(), [-6, -6, 2.6], [6, 6, 2.7], (240, 240, 240), "ceiling")
    )


DEFAULT_FURNITURE = Pose.from_xyz_rpy((2.4, 0.0, 0.0), (0.0, 0.0, np.pi))


def kitchen(
    *,
    X_world_furniture: Pose = DEFAULT_FURNITURE,
    door_angle: float = 0.0,
    drawer_open: float = 0.0,
    specular: bool = False,
    with_room: bool = True,
) -> Scene:
    """A kitchen unit: two doors (hinged left / right) and a column of three drawers.

    ``door_angle`` (radians) opens the right door about its hinge; ``drawer_open`` (metres)
    pulls out the middle drawer. ``specular`` makes every handle shiny (no depth).
    """
    s = Scene()
    if with_room:
        room(s)
    F = X_world_furniture
    s.boxes.append(_box(F, [-0.58, -0.6, 0.1], [-0.02, 1.1, 0.86], DARK, "carcass"))
    s.boxes.append(_box(F, [-0.55, -0.58, 0.0], [-0.07, 1.08, 0.1], DARK, "plinth"))
    s.boxes.append(_box(F, [-0.6, -0.62, 0.86], [0.02, 1.12, 0.9], (235, 230, 220), "counter"))
    # left door, hinge at y = -0.6
    s.boxes.append(_box(F, [-0.02, -0.598, 0.102], [0.0, -0.002, 0.858], WOOD, "door_left"))
    add_handle(s, F, "door_left", "bar", -0.06, 0.62, vertical=True, length=0.2, specular=specular)
    s.doors.append(DoorTruth("door_left", F @ Pose((0.0, -0.3, 0.48)), 0.596, 0.756, "door_left"))
    # right door, hinge at y = 0.6 (x = 0), opens outwards by door_angle
    X_F_hinge = Pose.from_xyz_rpy((0.0, 0.6, 0.0), (0.0, 0.0, door_angle))
    Hg = F @ X_F_hinge
    s.boxes.append(_box(Hg, [-0.02, -0.598, 0.102], [0.0, -0.002, 0.858], WOOD, "door_right"))
    add_handle(
        s, Hg, "door_right", "bar", -0.54, 0.62, vertical=True, length=0.2, specular=specular
    )
    s.doors.append(
        DoorTruth("door_right", Hg @ Pose((0.0, -0.3, 0.48)), 0.596, 0.756, "door_right")
    )
    # drawers at y in [0.602, 1.098]
    for i, (z0, z1) in enumerate([(0.102, 0.35), (0.354, 0.602), (0.606, 0.858)]):
        name = f"drawer_{i}"
        X = F @ Pose((drawer_open if i == 1 else 0.0, 0.0, 0.0))
        s.boxes.append(_box(X, [-0.02, 0.602, z0], [0.0, 1.098, z1], WOOD, name))
        if i == 1 and drawer_open > 0:  # the drawer's box body, visible when pulled out
            s.boxes.append(
                _box(X, [-0.5, 0.62, z0 + 0.02], [-0.02, 1.08, z1 - 0.04], (215, 215, 210), name)
            )
        kind = "knob" if i == 2 else "bar"
        add_handle(s, X, name, kind, 0.85, z1 - 0.06, specular=specular)
        s.doors.append(DoorTruth(name, X @ Pose((0.0, 0.85, (z0 + z1) / 2)), 0.496, z1 - z0, name))
    return s


def render(
    scene: Scene,
    X_world_camera: Pose,
    *,
    rng: np.random.Generator | None = None,
    noise: bool = True,
    max_depth_m: float = 4.0,
    min_depth_m: float = 0.5,
) -> Frame:
    """Ray-cast ``scene``: depth with 0.0012 z^2 noise (quantised), NaN on specular boxes."""
    R = X_world_camera.rotation_matrix()
    o = X_world_camera.position
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    dirs_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    dirs = (dirs_cam.reshape(-1, 3) @ R.T).astype(np.float32)  # t = depth along the axis
    depth = np.full(H * W, np.inf, dtype=np.float32)
    label = np.full(H * W, -1, dtype=np.int64)
    shade = np.ones(H * W)
    corner_signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for bi, box in enumerate(scene.boxes):
        Rb = box.X_world_box.rotation_matrix()
        corners = box.X_world_box.position + (corner_signs * box.half) @ Rb.T
        cc = (corners - o) @ R
        if np.all(cc[:, 2] > 0.05):
            pu = K[0, 0] * cc[:, 0] / cc[:, 2] + K[0, 2]
            pv = K[1, 1] * cc[:, 1] / cc[:, 2] + K[1, 2]
            u0, u1 = int(max(0, np.floor(pu.min()))), int(min(W - 1, np.ceil(pu.max())))
            v0, v1 = int(max(0, np.floor(pv.min()))), int(min(H - 1, np.ceil(pv.max())))
            if u0 > u1 or v0 > v1:
                continue
            vv, uu = np.meshgrid(np.arange(v0, v1 + 1), np.arange(u0, u1 + 1), indexing="ij")
            idx = (vv * W + uu).reshape(-1)
        elif np.all(cc[:, 2] <= 0):
            continue
        else:
            idx = np.arange(H * W)
        ob = ((o - box.X_world_box.position) @ Rb).astype(np.float32)
        db = dirs[idx] @ Rb.astype(np.float32)
        half = box.half.astype(np.float32)
        tmin = np.full(len(idx), -np.inf, dtype=np.float32)
        tmax = np.full(len(idx), np.inf, dtype=np.float32)
        axis = np.zeros(len(idx), dtype=np.int8)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for a in range(3):
                inv = 1.0 / db[:, a]
                t1 = (-half[a] - ob[a]) * inv
                t2 = (half[a] - ob[a]) * inv
                lo = np.fmin(t1, t2)
                hi_t = np.fmax(t1, t2)
                better = lo > tmin
                axis[better] = a
                tmin = np.where(better, lo, tmin)
                tmax = np.fmin(tmax, hi_t)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < depth[idx])
        if not np.any(hit):
            continue
        hi_idx = idx[hit]
        depth[hi_idx] = tmin[hit]
        label[hi_idx] = bi
        ax = axis[hit]
        n_box = np.zeros((len(ax), 3))
        n_box[np.arange(len(ax)), ax] = 1.0
        n_world = n_box @ Rb.T
        d = dirs[hi_idx] / np.linalg.norm(dirs[hi_idx], axis=1, keepdims=True)
        shade[hi_idx] = 0.45 + 0.55 * np.abs(np.einsum("ij,ij->i", n_world, d))
    # contact shadows: surfaces just behind a nearby closer surface are darker (cheap
    # ambient occlusion, so that fronts of one colour at different depths show an edge)
    z_img = depth.reshape(H, W)
    closer = ndimage.minimum_filter(np.where(np.isfinite(z_img), z_img, 1e3), size=7)
    occluded = (z_img - closer > 0.015).reshape(-1)
    shade[occluded] *= 0.6
    colours = np.array([b.colour for b in scene.boxes] + [(0, 0, 0)], dtype=float)
    rgb = colours[label] * shade[:, None]
    if noise:
        gen = rng if rng is not None else np.random.default_rng(0)
        rgb = rgb + gen.normal(0.0, 2.0, rgb.shape)
        z = depth.astype(np.float64)
        finite = np.isfinite(z)
        step = 0.0012 * z[finite] ** 2
        zn = z[finite] + gen.normal(0.0, 1.0, step.shape) * step
        z[finite] = np.round(zn / step) * step
        depth = z
    specular = np.array([b.specular for b in scene.boxes] + [False])
    depth[specular[label]] = np.nan
    depth[~np.isfinite(depth) | (depth > max_depth_m) | (depth < min_depth_m)] = np.nan
    return Frame(
        depth.reshape(H, W).astype(np.float32),
        np.clip(rgb, 0, 255).astype(np.uint8).reshape(H, W, 3),
        label.reshape(H, W),
        K.copy(),
        X_world_camera,
    )


def scan_poses(eye=(0.9, 0.0, 1.4)) -> list[Pose]:
    """Head poses of a room scan: pan -26/0/26 degrees, tilt down (29) and up (32 degrees)."""
    eye = np.asarray(eye, float)
    poses = []
    for pan in (-0.45, 0.0, 0.45):
        for tilt in (-0.5, 0.55):
            d = np.array([np.cos(pan) * np.cos(tilt), np.sin(pan) * np.cos(tilt), np.sin(tilt)])
            poses.append(look_at(eye, eye + d))
    return poses
