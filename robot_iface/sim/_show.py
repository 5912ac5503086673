"""Pictures of a kitchen for people: the robot's view from its start pose and a top view."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from articulation import Pose
from robot_iface.robot import CameraIntrinsics
from robot_iface.sim._camera import render
from robot_iface.sim._robot import SimConfig, SimRobot

#: Height of the top-view camera above the floor, metres.
TOP_VIEW_HEIGHT_M = 9.0


def top_view_camera(
    room_size: tuple[float, float], *, width: int = 800
) -> tuple[CameraIntrinsics, Pose]:
    """Intrinsics and pose of a camera straight above the room centre that sees all of it."""
    X, Y = room_size
    height = max(2, round(width * (Y + 0.6) / (X + 0.6)))
    f = (width / 2) * TOP_VIEW_HEIGHT_M / (X / 2 + 0.3)
    k = CameraIntrinsics(
        width=width,
        height=height,
        fx=f,
        fy=f,
        cx=(width - 1) / 2,
        cy=(height - 1) / 2,
        min_depth_m=0.0,
        max_depth_m=100.0,
    )
    # Optical frame looking down: z = -world z, x = world x, y = -world y (image top = +y).
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    m = np.eye(4)
    m[:3, :3] = R
    m[:3, 3] = (X / 2, Y / 2, TOP_VIEW_HEIGHT_M)
    return k, Pose.from_matrix(m)


def _depth_image(depth_m: np.ndarray) -> np.ndarray:
    """Colour depth from its 2nd to 98th percentile (viridis); black where there is no return."""
    from matplotlib import colormaps

    finite = depth_m[np.isfinite(depth_m)]
    lo, hi = np.percentile(finite, [2, 98]) if finite.size else (0.5, 4.0)
    hi = max(hi, lo + 1e-3)
    scaled = np.clip((np.nan_to_num(depth_m, nan=hi) - lo) / (hi - lo), 0.0, 1.0)
    rgb = np.asarray(colormaps["viridis"](scaled)[..., :3] * 255, dtype=np.uint8)
    rgb[~np.isfinite(depth_m)] = 0
    return rgb


def show_kitchen(
    kitchen: str | Path, out_dir: Path, *, seed: int = 0, renderer: str = "auto"
) -> list[Path]:
    """Write ``rgb.png``, ``depth.png`` (from the robot's start pose) and ``top.png`` to ``out_dir``.

    The head looks at the centre of the kitchen's articulated fronts. Depth is coloured from
    near (dark blue) to far (yellow); black is no return. Returns the files written.
    """
    import matplotlib.image

    out_dir.mkdir(parents=True, exist_ok=True)
    with SimRobot(SimConfig(kitchen=kitchen, seed=seed, renderer=renderer)) as robot:
        fronts = np.array([o.position for o in robot.world.kitchen.objects])
        robot.point_head(fronts.mean(axis=0))
        frame = robot.capture()
        k, X = top_view_camera(robot.world.kitchen.room_size)
        top, _, _ = render(robot.world.client, k, X, robot.renderer)
    paths = [out_dir / "rgb.png", out_dir / "depth.png", out_dir / "top.png"]
    matplotlib.image.imsave(paths[0], np.asarray(frame.rgb))
    matplotlib.image.imsave(paths[1], _depth_image(np.asarray(frame.depth_m)))
    matplotlib.image.imsave(paths[2], top)
    return paths
