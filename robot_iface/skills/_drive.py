"""Base drives between placements: round the kitchen and the open part, on a grid.

The planner keeps the base's footprint circle clear of the obstacles seen in the map (the
kitchen's boxes, its points and the swept open part); the drive follows the path with the
simulator's (or robot's) straight ``move_base`` legs and recovers where a leg is blocked.
"""

from __future__ import annotations

import logging
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from articulation import FloatArray
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._geometry import CollisionWorld
from robot_iface.skills._reachability import _free_footprints, _obstacles_2d

if TYPE_CHECKING:
    from robot_iface.skills._episode import EpisodeConfig

_log = logging.getLogger(__name__)


def _drive_path(
    start: FloatArray,
    goal: FloatArray,
    world: CollisionWorld,
    extra: FloatArray | None,
    cfg: EpisodeConfig,
) -> list[FloatArray] | None:
    """Waypoints (x, y) from ``start`` to ``goal`` around obstacles: a breadth-first search
    on a 0.1 m grid of spots whose footprint circle is free, shortcut where the straight
    way is free. None if the goal cannot be reached."""
    from scipy.spatial import cKDTree

    step = 0.1
    # the base turns on the way: its corners sweep the circle through them
    radius = max(
        min(cfg.placement.footprint_half_size_m) + cfg.placement.clearance_m,
        float(np.hypot(*cfg.placement.footprint_half_size_m)),
    )
    obstacles = _obstacles_2d(world, extra, cfg.placement)
    tree = cKDTree(obstacles) if len(obstacles) else None

    def free(pts: FloatArray) -> np.ndarray:
        if tree is None:
            return np.ones(len(pts), dtype=bool)
        d, _ = tree.query(pts)
        return np.asarray(d) >= radius

    lo = np.minimum(start, goal) - 1.5
    hi = np.maximum(start, goal) + 1.5
    nx, ny = (int(v) + 1 for v in np.ceil((hi - lo) / step))
    gx, gy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    cells = lo + step * np.column_stack([gx.ravel(), gy.ravel()])
    ok = free(cells).reshape(nx, ny)
    s_ij = tuple(np.round((start - lo) / step).astype(int))
    g_ij = tuple(np.round((goal - lo) / step).astype(int))
    ok[s_ij] = ok[g_ij] = True  # the robot stands there (the start may be tight)
    parent: dict[tuple[int, int], tuple[int, int]] = {s_ij: s_ij}
    queue = deque([s_ij])
    while queue and g_ij not in parent:
        i, j = queue.popleft()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            n_ij = (i + di, j + dj)
            if 0 <= n_ij[0] < nx and 0 <= n_ij[1] < ny and ok[n_ij] and n_ij not in parent:
                parent[n_ij] = (i, j)
                queue.append(n_ij)
    if g_ij not in parent:
        return None
    cells_path = [g_ij]
    while cells_path[-1] != s_ij:
        cells_path.append(parent[cells_path[-1]])
    pts = [lo + step * np.array(c, dtype=np.float64) for c in reversed(cells_path)]
    pts[0], pts[-1] = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)

    def clear(a: FloatArray, b: FloatArray) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / 0.05) + 1)
        seg = np.linspace(a, b, n)[1:-1]
        return bool(free(seg).all()) if len(seg) else True

    out = [pts[0]]
    k = 0
    while k < len(pts) - 1:
        m = len(pts) - 1
        while m > k + 1 and not clear(pts[k], pts[m]):
            m -= 1
        out.append(pts[m])
        k = m
    return out


def _drive(  # noqa: PLR0917
    robot: Robot,
    target: BasePose,
    away_from_world: FloatArray,
    cfg: EpisodeConfig,
    world: CollisionWorld,
    extra_obstacles: FloatArray | None = None,
) -> bool:
    """Back away from ``away_from_world`` first (clear of open parts) if that spot is free,
    then drive to ``target``: straight, or round the obstacles (the world and
    ``extra_obstacles``, e.g. an open part) along a planned path."""
    now = robot.base_pose()
    d = now.as_array()[:2] - np.asarray(away_from_world)[:2]
    dist = float(np.linalg.norm(d))
    if dist > 1e-6 and cfg.base_backoff_m > 0:
        for frac in (1.0, 0.5):
            p = now.as_array()[:2] + d / dist * cfg.base_backoff_m * frac
            if bool(
                np.asarray(
                    _free_footprints(
                        p[None, :], world, extra_obstacles, cfg.placement, np.array([now.yaw])
                    )
                )[0]
            ):
                robot.move_base(BasePose(float(p[0]), float(p[1]), now.yaw))
                break
    path = _drive_path(
        robot.base_pose().as_array()[:2], target.as_array()[:2], world, extra_obstacles, cfg
    )
    if path is not None and len(path) > 2:
        # round the obstacles: turn to the target heading on the way
        start_yaw = robot.base_pose().yaw
        dyaw = float(np.angle(np.exp(1j * (target.yaw - start_yaw))))
        for k, p in enumerate(path[1:-1], start=1):
            yaw = start_yaw + dyaw * k / (len(path) - 1)
            # turning while leaving a tight spot swings the base's corners into what is near
            # (a door that swung against the base): then translate, and turn further on
            if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw)) and not (
                robot.move_base(BasePose(float(p[0]), float(p[1]), robot.base_pose().yaw))
            ):
                _log.info("blocked on the way round at %s", np.round(p, 2))
                break
    if robot.move_base(target):
        return True
    # turning on the way swept the base into something: turn where it stands, then go
    here = robot.base_pose()
    if robot.move_base(BasePose(here.x, here.y, target.yaw)) and robot.move_base(target):
        return True
    _log.info(
        "drive to %s blocked at %s (path %s)",
        np.round(target.as_array(), 2),
        np.round(robot.base_pose().as_array(), 2),
        None if path is None else len(path),
    )
    # blocked: go round through a point further out from the handle
    out = target.as_array()[:2] - np.asarray(away_from_world)[:2]
    norm = float(np.linalg.norm(out))
    if norm < 1e-6:
        return False
    via = target.as_array()[:2] + out / norm * cfg.base_detour_m
    if not bool(
        np.asarray(
            _free_footprints(via[None, :], world, None, cfg.placement, np.array([target.yaw]))
        )[0]
    ):
        return False
    robot.move_base(BasePose(float(via[0]), float(via[1]), target.yaw))
    return robot.move_base(target)
