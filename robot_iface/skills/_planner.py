"""Collision-free joint-space motion: RRT-Connect with shortcutting."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from articulation import FloatArray, Pose
from articulation.errors import InvalidInputError
from robot_iface.skills._geometry import CollisionWorld, RobotGeometry

__all__ = ["PlannerConfig", "arm_state_checker", "plan_joint_path", "shortcut_path"]

#: True if the joint configuration (n,) is free of collisions.
StateChecker = Callable[[FloatArray], bool]


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Parameters of the RRT-Connect planner.

    Attributes
    ----------
    step_rad : largest extension of a tree per iteration (max-norm, radians).
    resolution_rad : edges are checked at this spacing (max-norm, radians).
    max_iterations : iterations before giving up.
    shortcut_iterations : random shortcut attempts on the found path.
    """

    step_rad: float = 0.3
    resolution_rad: float = 0.05
    max_iterations: int = 4000
    shortcut_iterations: int = 150

    def __post_init__(self) -> None:
        if self.step_rad <= 0 or self.resolution_rad <= 0 or self.max_iterations < 1:
            raise InvalidInputError("step_rad, resolution_rad must be > 0, max_iterations >= 1")


def arm_state_checker(
    geometry: RobotGeometry,
    world: CollisionWorld,
    X_world_base: Pose,
    *,
    self_margin_m: float = 0.01,
) -> StateChecker:
    """A state checker of the arm spheres against the perceived world from a base pose,
    and against the robot's own body (``geometry.self_clearance`` at least
    ``self_margin_m``)."""

    def free(q: FloatArray) -> bool:
        s = np.array(geometry.spheres_base(q))
        s[:, :3] = X_world_base.transform_points(s[:, :3])
        if world.in_collision(s):
            return False
        return bool(geometry.self_clearance(q) >= self_margin_m)

    return free


def _edge_free(a: FloatArray, b: FloatArray, free: StateChecker, resolution: float) -> bool:
    n = max(1, int(np.ceil(float(np.max(np.abs(b - a))) / resolution)))
    return all(free(a + (b - a) * (i / n)) for i in range(1, n + 1))


class _Tree:
    def __init__(self, root: FloatArray) -> None:
        self.nodes: list[FloatArray] = [root]
        self.parent: list[int] = [-1]

    def nearest(self, q: FloatArray) -> int:
        d = np.max(np.abs(np.asarray(self.nodes) - q), axis=1)
        return int(np.argmin(d))

    def add(self, q: FloatArray, parent: int) -> int:
        self.nodes.append(q)
        self.parent.append(parent)
        return len(self.nodes) - 1

    def path_to_root(self, i: int) -> list[FloatArray]:
        out = []
        while i >= 0:
            out.append(self.nodes[i])
            i = self.parent[i]
        return out


def _steer(a: FloatArray, b: FloatArray, step: float) -> FloatArray:
    d = b - a
    m = float(np.max(np.abs(d)))
    return b.copy() if m <= step else a + d * (step / m)


def _extend(
    tree: _Tree, target: FloatArray, free: StateChecker, cfg: PlannerConfig
) -> tuple[str, int]:
    i = tree.nearest(target)
    q_new = _steer(tree.nodes[i], target, cfg.step_rad)
    if not _edge_free(tree.nodes[i], q_new, free, cfg.resolution_rad):
        return "trapped", i
    j = tree.add(q_new, i)
    return ("reached" if np.allclose(q_new, target) else "advanced"), j


def _connect(
    tree: _Tree, target: FloatArray, free: StateChecker, cfg: PlannerConfig
) -> tuple[str, int]:
    while True:
        status, j = _extend(tree, target, free, cfg)
        if status != "advanced":
            return status, j


def plan_joint_path(
    q_start: FloatArray,
    q_goal: FloatArray,
    *,
    free: StateChecker,
    lower: FloatArray,
    upper: FloatArray,
    rng: np.random.Generator,
    config: PlannerConfig | None = None,
) -> FloatArray | None:
    """A collision-free joint path from ``q_start`` to ``q_goal`` or None.

    Parameters
    ----------
    q_start, q_goal : (n,) radians.
    free : state checker; True where the arm is clear of obstacles.
    lower, upper : (n,) joint limits, radians.
    rng : seeded generator (sampling and shortcutting).

    Returns
    -------
    (M, n) waypoints from start to goal, each consecutive pair collision-free; or None if
    the start or goal is in collision or no path was found within the iteration budget.
    """
    cfg = config or PlannerConfig()
    a = np.asarray(q_start, dtype=np.float64)
    b = np.asarray(q_goal, dtype=np.float64)
    lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    if a.shape != b.shape or a.shape != lo.shape or lo.shape != hi.shape:
        raise InvalidInputError(
            f"q_start, q_goal, lower, upper must share one shape (got {a.shape}, {b.shape}, "
            f"{lo.shape}, {hi.shape})"
        )
    if not (free(a) and free(b)):
        return None
    if _edge_free(a, b, free, cfg.resolution_rad):
        return np.array([a, b])
    t_a, t_b = _Tree(a), _Tree(b)
    a_is_start = True
    for _ in range(cfg.max_iterations):
        sample = rng.uniform(lo, hi)
        status, i = _extend(t_a, sample, free, cfg)
        if status != "trapped":
            status2, j = _connect(t_b, t_a.nodes[i], free, cfg)
            if status2 == "reached":
                pa = t_a.path_to_root(i)[::-1]
                pb = t_b.path_to_root(j)[1:]
                path = np.array(pa + pb) if a_is_start else np.array(pa + pb)[::-1]
                return shortcut_path(path, free=free, rng=rng, config=cfg)
        t_a, t_b = t_b, t_a
        a_is_start = not a_is_start
    return None


def shortcut_path(
    path: FloatArray,
    *,
    free: StateChecker,
    rng: np.random.Generator,
    config: PlannerConfig | None = None,
) -> FloatArray:
    """Shorten ``path`` (M, n) by replacing random sub-paths with straight free segments."""
    cfg = config or PlannerConfig()
    pts = [np.asarray(p, dtype=np.float64) for p in path]
    for _ in range(cfg.shortcut_iterations):
        if len(pts) < 3:
            break
        i, j = sorted(rng.choice(len(pts), size=2, replace=False))
        if j - i < 2:
            continue
        if _edge_free(pts[i], pts[j], free, cfg.resolution_rad):
            pts = pts[: i + 1] + pts[j:]
    return np.array(pts)
