"""Door-handle cleaning rounds (after Ramalingam et al.): tour, drive, verify, spray and wipe.

A round takes the handles from the map (optionally only those not cleaned since a time,
``SemanticMap.handles_not_cleaned_since``), places a base pose in front of each, orders them
as a short tour (nearest neighbour over grid path lengths, then 2-opt), drives along
collision-free paths on a grid over the map's free space (networkx), verifies the handle in
the depth image near its stored pose, and runs the cleaning motion without moving the base:
one spray pass at a distance, then ``wipe_passes`` wipes in light contact along the handle
from one end to the other (``+- l_h / 2``; a circle for knobs). Every cleaning is an
``am:Episode`` (action ``clean``) on the handle.
"""

from __future__ import annotations

import itertools
import math
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta

import networkx as nx
import numpy as np
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from knowledge import EpisodeRecord, HandleRecord, SemanticMap
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._motion import Motion, MotionConfig

__all__ = [
    "CleaningConfig",
    "CleaningResult",
    "FreeSpaceGrid",
    "RoundResult",
    "base_pose_for_handle",
    "clean_handle",
    "cleaning_round",
    "plan_tour",
]


@dataclass(frozen=True, slots=True)
class CleaningConfig:
    """Parameters of a cleaning round (SI units).

    Attributes
    ----------
    wipe_passes : wipes along the handle after the spray pass.
    standoff_m : base centre distance in front of the handle.
    spray_distance_m : the tool's distance from the handle during the spray pass.
    wipe_contact_m : the wipe's equilibrium this far into the handle's front (light contact).
    default_length_m : handle length when the map has none.
    cell_m : grid resolution of the free space; robot_radius_m : obstacles are inflated by it.
    verify_radius_m, verify_min_points : the handle is verified when at least this many
        depth points lie within the radius of its stored pose (specular handles: the front
        plane around it).
    torso_height_m : torso lift while cleaning.
    """

    wipe_passes: int = 2
    standoff_m: float = 0.75
    spray_distance_m: float = 0.12
    wipe_contact_m: float = 0.005
    default_length_m: float = 0.14
    cell_m: float = 0.1
    robot_radius_m: float = 0.36
    verify_radius_m: float = 0.05
    verify_min_points: int = 5
    torso_height_m: float = 0.2
    motion: MotionConfig = field(default_factory=lambda: MotionConfig(settle_s=0.1))


@dataclass(frozen=True, slots=True, eq=False)
class CleaningResult:
    """One cleaning of one handle."""

    handle: str
    succeeded: bool
    verified: bool
    passes: int
    reason: str
    base_moved_m: float
    episode: EpisodeRecord | None


@dataclass(frozen=True, slots=True, eq=False)
class RoundResult:
    """A cleaning round: the tour's order and each handle's cleaning."""

    order: tuple[str, ...]
    cleanings: tuple[CleaningResult, ...]
    path_length_m: float


class FreeSpaceGrid:
    """A 4-/8-connected grid graph over the free floor of a map (networkx).

    Obstacles are the map's objects' footprints (front pose + size, the body behind the
    front) inflated by the robot's radius, plus the room's bounds.
    """

    def __init__(
        self,
        smap: SemanticMap,
        *,
        bounds: tuple[float, float, float, float],
        cell_m: float,
        robot_radius_m: float,
    ) -> None:
        x0, y0, x1, y1 = bounds
        self.cell = cell_m
        self.origin = np.array([x0, y0])
        nx_, ny_ = math.ceil((x1 - x0) / cell_m), math.ceil((y1 - y0) / cell_m)
        centres = (
            np.stack(np.meshgrid(np.arange(nx_), np.arange(ny_), indexing="ij"), axis=-1) + 0.5
        ) * cell_m + self.origin
        free = np.ones((nx_, ny_), dtype=bool)
        margin = robot_radius_m
        for c in range(2):
            lo = centres[..., c] < (x0, y0)[c] + margin
            hi = centres[..., c] > (x1, y1)[c] - margin
            free &= ~lo & ~hi
        for obj in smap.list_objects():
            if obj.pose is None or obj.size is None:
                continue
            w, _, d = (float(v) for v in obj.size)
            R = obj.pose.rotation_matrix()[:2, :2]
            local = (centres - obj.pose.position[:2]) @ R  # object frame (x out of the front)
            inside = (
                (local[..., 0] > -d - margin)
                & (local[..., 0] < margin)
                & (np.abs(local[..., 1]) < w / 2 + margin)
            )
            free &= ~inside
        self.free = free
        self.graph = nx.Graph()
        for i in range(nx_):
            for j in range(ny_):
                if not free[i, j]:
                    continue
                self.graph.add_node((i, j))
                for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
                    a, b = i + di, j + dj
                    if 0 <= a < nx_ and 0 <= b < ny_ and free[a, b]:
                        self.graph.add_edge((i, j), (a, b), weight=cell_m * math.hypot(di, dj))

    def cell_of(self, xy: FloatArray) -> tuple[int, int]:
        """The free cell nearest to a point (x, y), metres."""
        ij = np.floor((np.asarray(xy[:2]) - self.origin) / self.cell).astype(int)
        key = (int(ij[0]), int(ij[1]))
        if key in self.graph:
            return key
        nodes = np.array(list(self.graph.nodes))
        k = int(np.argmin(np.sum((nodes - ij) ** 2, axis=1)))
        return int(nodes[k][0]), int(nodes[k][1])

    def centre(self, cell: tuple[int, int]) -> FloatArray:
        """Centre of a cell, metres."""
        return np.asarray((np.array(cell, dtype=np.float64) + 0.5) * self.cell + self.origin)

    def path(self, a: FloatArray, b: FloatArray) -> tuple[list[FloatArray], float]:
        """Shortest free path from a to b (A*): waypoints (x, y) and length; NetworkXNoPath if none."""
        ca, cb = self.cell_of(a), self.cell_of(b)

        def h(u: tuple[int, int], v: tuple[int, int]) -> float:
            return self.cell * math.hypot(u[0] - v[0], u[1] - v[1])

        cells = nx.astar_path(self.graph, ca, cb, heuristic=h, weight="weight")
        pts = [np.asarray(a[:2], dtype=np.float64)] + [self.centre(c) for c in cells[1:-1]]
        pts.append(np.asarray(b[:2], dtype=np.float64))
        length = float(sum(np.linalg.norm(q - p) for p, q in itertools.pairwise(pts)))
        return pts, length


def base_pose_for_handle(handle: HandleRecord, standoff_m: float) -> BasePose:
    """Base pose facing the handle's front, ``standoff_m`` out along the handle's x."""
    assert handle.pose is not None
    x_out = handle.pose.rotation_matrix()[:, 0]
    p = handle.pose.position + standoff_m * x_out
    return BasePose(float(p[0]), float(p[1]), math.atan2(-x_out[1], -x_out[0]))


def plan_tour(
    grid: FreeSpaceGrid, start: FloatArray, goals: dict[str, BasePose]
) -> tuple[list[str], float]:
    """Order the goals as a short open tour from ``start``: nearest neighbour on grid path
    lengths (a complete networkx graph), improved by 2-opt. Returns (order, length)."""
    keys = list(goals)
    if not keys:
        return [], 0.0
    pts = {"start": np.asarray(start[:2])} | {k: goals[k].as_array()[:2] for k in keys}
    G = nx.Graph()
    names = ["start", *keys]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            try:
                _, length = grid.path(pts[a], pts[b])
            except nx.NetworkXNoPath:
                length = math.inf
            G.add_edge(a, b, weight=length)
    order: list[str] = []
    here = "start"
    left = set(keys)
    while left:
        nxt = min(sorted(left), key=lambda k: G[here][k]["weight"])
        order.append(nxt)
        left.remove(nxt)
        here = nxt

    def total(seq: list[str]) -> float:
        route = ["start", *seq]
        return float(sum(G[a][b]["weight"] for a, b in itertools.pairwise(route)))

    improved = True
    while improved:
        improved = False
        for i in range(len(order) - 1):
            for j in range(i + 1, len(order)):
                cand = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
                if total(cand) < total(order) - 1e-9:
                    order, improved = cand, True
    return order, total(order)


def _verify(robot: Robot, handle: HandleRecord, cfg: CleaningConfig) -> bool:
    assert handle.pose is not None
    target = np.asarray(handle.pose.position)
    robot.point_head(target)
    frame = robot.capture(low_res=True)
    cam = frame.points_camera().reshape(-1, 3)
    cam = cam[np.isfinite(cam[:, 2])]
    pts = frame.X_world_camera.transform_points(cam)
    near = np.linalg.norm(pts - target, axis=1) < cfg.verify_radius_m
    if handle.specular:
        # no returns on a shiny handle: the front around it must be there
        near = np.linalg.norm(pts - target, axis=1) < 3 * cfg.verify_radius_m
    return int(near.sum()) >= cfg.verify_min_points


def clean_handle(
    robot: Robot,
    handle: HandleRecord,
    *,
    config: CleaningConfig | None = None,
    rng: np.random.Generator,
) -> tuple[bool, bool, int, str, float]:
    """Verify and clean one handle from the current base pose (the base does not move).

    Returns (succeeded, verified, passes done, reason, base displacement in metres).
    """
    cfg = config or CleaningConfig()
    assert handle.pose is not None
    b0 = robot.base_pose().as_array()
    verified = _verify(robot, handle, cfg)
    if not verified:
        return False, False, 0, "handle not verified in the depth image", 0.0
    motion = Motion(robot, rng=rng, config=cfg.motion)
    X_h = handle.pose
    R = X_h.rotation_matrix()
    x_out, along = R[:, 0], R[:, 1]
    # the tool points into the front: gripper z = -x_out, gripper y along the handle
    q = Rotation.from_matrix(np.column_stack([np.cross(along, -x_out), along, -x_out])).as_quat()
    half = (handle.length or cfg.default_length_m) / 2
    centre = np.asarray(X_h.position)

    def pose(p: FloatArray) -> Pose:
        return Pose(p, q)

    kind = handle.kind or "bar"
    robot.close_gripper(force_n=40.0)  # holding the tool

    def stroke(offset: float) -> list[FloatArray]:
        base = centre + offset * x_out
        if kind == "knob":
            ang = np.linspace(0.0, 2 * math.pi, 9)
            up = np.cross(x_out, along)
            return [base + half * (math.cos(a) * along + math.sin(a) * up) for a in ang]
        return [base - half * along, base + half * along]

    first = stroke(cfg.spray_distance_m)[0]
    qa = robot.inverse_kinematics(motion.to_base(pose(first)))
    if qa is None or not motion.move_joints(qa):
        motion.safe_stop(None)
        return False, True, 0, "the handle is out of reach from this base pose", 0.0
    passes = 0
    for k in range(1 + cfg.wipe_passes):
        offset = cfg.spray_distance_m if k == 0 else -cfg.wipe_contact_m
        pts = stroke(offset)
        if k % 2 == 0 and kind != "knob":
            pts = pts[::-1]
        ok = True
        for p in pts:
            reached, _ = motion.move_straight(pose(p), speed_m_s=0.15)
            ok = ok and (reached or k > 0)  # a wipe in contact need not reach its equilibrium
        if not ok:
            break
        passes += 1
    motion.retreat(0.1)
    motion.safe_stop(None)
    moved = float(np.linalg.norm(robot.base_pose().as_array()[:2] - b0[:2]))
    done = passes == 1 + cfg.wipe_passes
    return done, True, passes, "cleaned" if done else "a pass did not reach its poses", moved


def _route(robot: Robot, grid: FreeSpaceGrid, goal: BasePose) -> tuple[bool, float]:
    here = robot.base_pose()
    pts, length = grid.path(here.as_array(), goal.as_array())
    # waypoints every ~3 cells keep the straight drives on the free grid
    for p in pts[3:-1:3]:
        yaw = math.atan2(p[1] - robot.base_pose().y, p[0] - robot.base_pose().x)
        if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw)):
            return False, length
    return robot.move_base(goal), length


def cleaning_round(
    smap: SemanticMap,
    robot: Robot,
    *,
    bounds: tuple[float, float, float, float],
    config: CleaningConfig | None = None,
    rng: np.random.Generator,
    not_cleaned_for: timedelta | None = None,
    handles: list[str] | None = None,
    now: datetime | None = None,
) -> RoundResult:
    """Clean every handle in the map (or ``handles``, or only those not cleaned for
    ``not_cleaned_for``), recording one ``clean`` episode per handle.

    Parameters
    ----------
    bounds : (x0, y0, x1, y1) metres, the map's floor area (the room).
    now : the time the round starts (default: now, UTC); episodes are stamped from it.
    """
    cfg = config or CleaningConfig()
    t_wall = now or datetime.now(UTC)
    t0 = robot.now()
    records = {
        h.iri: h for o in smap.list_objects() for h in smap.handles_of(o.iri) if h.pose is not None
    }
    selected = set(records) if handles is None else set(handles) & set(records)
    if not_cleaned_for is not None:
        selected &= set(smap.handles_not_cleaned_since(t_wall - not_cleaned_for))
    grid = FreeSpaceGrid(smap, bounds=bounds, cell_m=cfg.cell_m, robot_radius_m=cfg.robot_radius_m)
    goals = {iri: base_pose_for_handle(records[iri], cfg.standoff_m) for iri in sorted(selected)}
    order, length = plan_tour(grid, robot.base_pose().as_array(), goals)
    robot.set_torso_height(cfg.torso_height_m)
    out = []
    for iri in order:
        start = t_wall + timedelta(seconds=robot.now() - t0)
        reached, _ = _route(robot, grid, goals[iri])
        if reached:
            ok, verified, passes, reason, moved = clean_handle(
                robot, records[iri], config=cfg, rng=rng
            )
        else:
            ok, verified, passes, reason, moved = False, False, 0, "base pose not reached", 0.0
        end = t_wall + timedelta(seconds=robot.now() - t0)
        episode = EpisodeRecord(
            f"{iri}/episode/{uuid.uuid4().hex[:12]}",
            iri,
            "clean",
            robot.robot_id,
            start,
            end,
            "succeeded" if ok else "failed",
            None if ok else ("handle_not_found" if not verified else "workspace_limit"),
            None,
            None,
            f"passes={passes}; spray=1; wipes={max(0, passes - 1)}; verified={str(verified).lower()}; "
            f"kind={records[iri].kind}; {reason}",
        )
        smap.put(episode, robot=robot.robot_id)
        out.append(CleaningResult(iri, ok, verified, passes, reason, moved, episode))
    return RoundResult(tuple(order), tuple(out), length)
