"""Door-handle cleaning rounds (after Ramalingam et al.): tour, drive, verify, spray and wipe.

A round takes the handles from the map (optionally only those not cleaned since a time,
``SemanticMap.handles_not_cleaned_since``), places a base pose in front of each, orders them
as a short tour (nearest neighbour over grid path lengths, then 2-opt), drives along
collision-free paths on a grid over the map's free space (networkx; through the doorways of
room doors known open, the walls from the map's room doors; handles behind a door not known
open are reported unreachable), verifies the handle in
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
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from knowledge import EpisodeRecord, HandleRecord, SemanticMap
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._door_tasks import Doorway, doorways_of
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
    cell_m : grid resolution of the free space; robot_radius_m : obstacles are inflated by it
        (the square base's half width, 0.28 m, and a margin).
    door_open_min_rad : a doorway is passable when its door was seen open at least this far.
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
    door_open_min_rad: float = 1.2
    verify_radius_m: float = 0.05
    verify_min_points: int = 5
    torso_height_m: float = 0.2
    motion: MotionConfig = field(default_factory=lambda: MotionConfig(settle_s=0.1))


@dataclass(frozen=True, slots=True, eq=False)
class CleaningResult:
    """One cleaning of one handle (``doors``: the doorways the drive there passed; for a
    handle not reached, the doors not known open in the way)."""

    handle: str
    succeeded: bool
    verified: bool
    passes: int
    reason: str
    base_moved_m: float
    episode: EpisodeRecord | None
    doors: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True, eq=False)
class RoundResult:
    """A cleaning round: the tour's order, each handle's cleaning, the handles not reached.

    Attributes
    ----------
    order : the handles visited, in tour order; cleanings : their cleanings, in that order.
    path_length_m : the planned tour's length (grid paths), metres.
    unreachable : the selected handles no base path reaches (not driven to): each with
        its reason and, in ``doors``, the doors not known open a path would pass.
    """

    order: tuple[str, ...]
    cleanings: tuple[CleaningResult, ...]
    path_length_m: float
    unreachable: tuple[CleaningResult, ...] = ()


BoolArray = npt.NDArray[np.bool_]

#: A room door's lever is taken off a round when its leaf was seen open more than this, rad.
_LEAF_MOVED_RAD = 0.05

#: Thickness of an open room door's leaf as an obstacle of the grid, metres.
LEAF_OBSTACLE_M = 0.05


def _rect(
    centres: FloatArray, c: FloatArray, u: FloatArray, half_u: float, half_v: float
) -> BoolArray:
    """Cells whose centre lies in the rectangle (centre ``c``, axis ``u``, half sizes)."""
    v = np.array([-u[1], u[0]])
    local = centres - c
    return np.asarray((np.abs(local @ u) < half_u) & (np.abs(local @ v) < half_v))


class FreeSpaceGrid:
    """An 8-connected grid graph over the free floor of a map (networkx), through doorways.

    Obstacles, each inflated by the robot's radius (a rectangle grown by it on every side:
    the base, a square, drives square to the walls): the floor's bounds; the map's objects'
    footprints (front pose + size, the body behind the front), room doors excepted; and
    the walls of the map's room doors (``doorways_of``: ``am:wallLength`` and
    ``am:wallThickness`` either side of the doorway, whose centre is the door's pose). A
    doorway is passable when its door was seen open at least ``door_open_min_rad`` and not
    seen locked (``Doorway.state``); then its open leaf (from the hinge side, the opening
    side and the opening) is an obstacle; otherwise the doorway is one too, as the wall.
    ``open_every_door`` makes every doorway passable and leaves the leaves out (which doors
    a path would need).

    Attributes
    ----------
    free : (nx, ny) bool, free cells; origin : (2,) the grid's corner, metres; cell : metres.
    doorways : door IRI -> ``Doorway``; door_states : door IRI -> its state for the grid
        (``open`` | ``closed`` | ``locked`` | ``unknown``).
    doorway_cells : door IRI -> (nx, ny) bool, the free cells in the doorway's passage
        through the inflated wall.
    graph : the grid's networkx graph (free cells, edge weights in metres).
    """

    def __init__(
        self,
        smap: SemanticMap,
        *,
        bounds: tuple[float, float, float, float],
        cell_m: float,
        robot_radius_m: float,
        door_open_min_rad: float = 1.2,
        open_every_door: bool = False,
    ) -> None:
        from articulation.errors import InvalidInputError

        x0, y0, x1, y1 = bounds
        if not (x1 > x0 and y1 > y0 and cell_m > 0 and robot_radius_m >= 0):
            raise InvalidInputError(
                f"bounds must be (x0, y0, x1, y1) with x1 > x0, y1 > y0, cell_m > 0 and "
                f"robot_radius_m >= 0 (got {bounds}, {cell_m}, {robot_radius_m})"
            )
        self.cell = cell_m
        self.origin = np.array([x0, y0])
        nx_, ny_ = math.ceil((x1 - x0) / cell_m), math.ceil((y1 - y0) / cell_m)
        centres = (
            np.stack(np.meshgrid(np.arange(nx_), np.arange(ny_), indexing="ij"), axis=-1) + 0.5
        ) * cell_m + self.origin
        free = np.ones((nx_, ny_), dtype=bool)
        margin = robot_radius_m
        for k in range(2):
            lo = centres[..., k] < (x0, y0)[k] + margin
            hi = centres[..., k] > (x1, y1)[k] - margin
            free &= ~lo & ~hi
        for obj in smap.list_objects():
            if obj.pose is None or obj.size is None or obj.kind == "room_door":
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
        self.doorways = {d.door: d for d in doorways_of(smap)}
        self.door_states = {
            iri: "open" if open_every_door else d.state(door_open_min_rad)
            for iri, d in self.doorways.items()
        }
        passages: dict[str, BoolArray] = {}
        for iri, dw in self.doorways.items():
            R = dw.X_world_doorway.rotation_matrix()[:2, :2]
            n, t = R[:, 0], R[:, 1]
            c = np.asarray(dw.X_world_doorway.position[:2], dtype=np.float64)
            half_t = dw.wall_thickness_m / 2 + margin
            w = dw.width_m
            side = max(0.0, (dw.wall_m - w) / 2)
            for s in (1.0, -1.0):
                jamb = c + s * (w / 2 + side / 2) * t
                free &= ~_rect(centres, jamb, t, side / 2 + margin, half_t)
            passages[iri] = _rect(centres, c, t, w / 2, half_t)
            if self.door_states[iri] != "open":
                free &= ~passages[iri]
            elif not open_every_door and dw.hinge is not None and dw.opens is not None:
                assert dw.opening_rad is not None
                free &= ~self._leaf(centres, dw, c, (n, t), margin)
        self.free = free
        self.doorway_cells = {iri: m & free for iri, m in passages.items()}
        self.graph = nx.Graph()
        ii, jj = np.nonzero(free)
        self.graph.add_nodes_from(zip(ii.tolist(), jj.tolist(), strict=True))
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            j0, j1 = max(0, -dj), ny_ - max(0, dj)  # (i, j) -> (i + di, j + dj) stays inside
            both = free[: nx_ - di, j0:j1] & free[di:, j0 + dj : j1 + dj]
            if di and dj:  # a diagonal step needs both cells beside it free (no corner cutting)
                both &= free[di:, j0:j1] & free[: nx_ - di, j0 + dj : j1 + dj]
            si, sj = np.nonzero(both)
            wgt = cell_m * math.hypot(di, dj)
            self.graph.add_weighted_edges_from(
                ((i, j), (i + di, j + dj), wgt)
                for i, j in zip(si.tolist(), (sj + j0).tolist(), strict=True)
            )
        self._component = {
            cell: k for k, comp in enumerate(nx.connected_components(self.graph)) for cell in comp
        }

    @staticmethod
    def _leaf(
        centres: FloatArray,
        dw: Doorway,
        c: FloatArray,
        nt: tuple[FloatArray, FloatArray],
        margin: float,
    ) -> BoolArray:
        """Cells of an open leaf inflated by ``margin``: from the hinge on the doorway's edge,
        turned ``opening_rad`` from closed towards its opening side."""
        n, t = nt
        q = float(dw.opening_rad or 0.0)
        hinge_y = (1.0 if dw.hinge == "right" else -1.0) * dw.width_m / 2
        along0 = -np.sign(hinge_y) * t  # closed: from the hinge to the free edge
        out = (-1.0 if dw.opens == "push" else 1.0) * n
        u = math.cos(q) * along0 + math.sin(q) * out
        centre = c + hinge_y * t + u * dw.width_m / 2
        return _rect(centres, centre, u, dw.width_m / 2 + margin, LEAF_OBSTACLE_M / 2 + margin)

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

    def reachable(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether a free path joins the cells of a and b (x, y), metres."""
        return self._component[self.cell_of(a)] == self._component[self.cell_of(b)]

    def path_cells(self, a: FloatArray, b: FloatArray) -> list[tuple[int, int]]:
        """The cells of the shortest free path from a to b (A*); NetworkXNoPath if none."""

        def h(u: tuple[int, int], v: tuple[int, int]) -> float:
            return self.cell * math.hypot(u[0] - v[0], u[1] - v[1])

        ca, cb = self.cell_of(a), self.cell_of(b)
        return list(nx.astar_path(self.graph, ca, cb, heuristic=h, weight="weight"))

    def path(
        self, a: FloatArray, b: FloatArray, cells: list[tuple[int, int]] | None = None
    ) -> tuple[list[FloatArray], float]:
        """Shortest free path from a to b (A*; or along ``cells`` from ``path_cells``):
        waypoints (x, y) and length; NetworkXNoPath if none."""
        cells = self.path_cells(a, b) if cells is None else cells
        pts = [np.asarray(a[:2], dtype=np.float64)] + [self.centre(c) for c in cells[1:-1]]
        pts.append(np.asarray(b[:2], dtype=np.float64))
        length = float(sum(np.linalg.norm(q - p) for p, q in itertools.pairwise(pts)))
        return pts, length

    def doors_on(self, cells: list[tuple[int, int]]) -> list[str]:
        """The room doors whose doorway the cells pass, in the order they are passed."""
        out: list[str] = []
        for i, j in cells:
            for iri, mask in self.doorway_cells.items():
                if mask[i, j] and iri not in out:
                    out.append(iri)
        return out

    def segment_free(self, p: FloatArray, q: FloatArray) -> bool:
        """Whether every point of the straight segment p-q (x, y) lies in a free cell."""
        n = max(2, math.ceil(float(np.linalg.norm(q[:2] - p[:2])) / (self.cell / 4)) + 1)
        pts = np.linspace(p[:2], q[:2], n)
        ij = np.floor((pts - self.origin) / self.cell).astype(int)
        inside = (ij >= 0).all(axis=1) & (ij < self.free.shape).all(axis=1)
        return bool(inside.all() and self.free[ij[:, 0], ij[:, 1]].all())

    def shortcut(self, pts: list[FloatArray]) -> list[FloatArray]:
        """Fewer waypoints: from each, straight on to the farthest later one in free sight."""
        if len(pts) <= 2:
            return list(pts)
        out, i = [pts[0]], 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and not self.segment_free(pts[i], pts[j]):
                j -= 1
            out.append(pts[j])
            i = j
        return out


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
    q_home: FloatArray | None = None,
) -> tuple[bool, bool, int, str, float]:
    """Verify and clean one handle from the current base pose (the base does not move).

    ``q_home``: the arm's joint positions to retract to afterwards (a round's tucked arm),
    or None to leave the arm backed off the handle.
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
        motion.safe_stop(q_home)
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
    motion.safe_stop(q_home)
    moved = float(np.linalg.norm(robot.base_pose().as_array()[:2] - b0[:2]))
    done = passes == 1 + cfg.wipe_passes
    return done, True, passes, "cleaned" if done else "a pass did not reach its poses", moved


def _snap_yaw(yaw: float) -> float:
    """The multiple of pi/2 nearest to ``yaw``: the base, a square, drives square to the walls."""
    return (math.pi / 2) * round(yaw / (math.pi / 2))


def _route(robot: Robot, grid: FreeSpaceGrid, goal: BasePose) -> tuple[bool, float, list[str]]:
    """Drive to ``goal`` along the grid's path (shortcut in free sight), the base's heading
    square to the walls on the way, turned to the goal's heading there.

    Returns (reached, path length in metres, the doors whose doorways the path passes)."""
    here = robot.base_pose()
    cells = grid.path_cells(here.as_array(), goal.as_array())
    pts, length = grid.path(here.as_array(), goal.as_array(), cells)
    doors = grid.doors_on(cells)
    yaw = _snap_yaw(here.yaw)
    if abs(math.remainder(here.yaw - yaw, 2 * math.pi)) > 1e-3 and not robot.move_base(
        BasePose(here.x, here.y, yaw)
    ):
        return False, length, doors
    for p in grid.shortcut(pts)[1:]:
        if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw)):
            return False, length, doors
    return robot.move_base(goal), length, doors


def _unreachable_reason(
    grid: FreeSpaceGrid, every: FreeSpaceGrid, start: FloatArray, goal: BasePose
) -> tuple[str, list[str]]:
    """Why no base path joins start and goal: the doors that a path on ``every`` (the grid
    with every doorway open) passes and that are not known open, or no path at all."""
    if not every.reachable(start, goal.as_array()):
        return "no collision-free base path", []
    doors = every.doors_on(every.path_cells(start, goal.as_array()))
    shut = [d for d in doors if grid.door_states.get(d) != "open"]
    text = ", ".join(f"{d} ({grid.door_states.get(d, 'unknown')})" for d in shut)
    return f"behind a door not known open: {text}", shut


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

    The base paths run on a ``FreeSpaceGrid`` over ``bounds`` through the doorways of the
    doors known open; a handle whose base pose no path reaches (behind a door closed,
    locked or never seen open) is not driven to: it is in ``RoundResult.unreachable`` with
    the reason, and its episode failed (``blocked``); so is the lever of a room door seen
    open (its stored pose is the closed leaf's). After each cleaning the arm retracts
    to its joint positions at the round's start (tucked: the base's footprint).

    Parameters
    ----------
    bounds : (x0, y0, x1, y1) metres, the map's floor area (every room).
    now : the time the round starts (default: now, UTC); episodes are stamped from it.
    """
    cfg = config or CleaningConfig()
    t_wall = now or datetime.now(UTC)
    t0 = robot.now()
    q_home = np.asarray(robot.arm_state().positions, dtype=np.float64)
    records = {
        h.iri: h for o in smap.list_objects() for h in smap.handles_of(o.iri) if h.pose is not None
    }
    selected = set(records) if handles is None else set(handles) & set(records)
    if not_cleaned_for is not None:
        selected &= set(smap.handles_not_cleaned_since(t_wall - not_cleaned_for))
    grid = FreeSpaceGrid(
        smap, bounds=bounds, cell_m=cfg.cell_m, robot_radius_m=cfg.robot_radius_m,
        door_open_min_rad=cfg.door_open_min_rad,
    )  # fmt: skip
    goals = {iri: base_pose_for_handle(records[iri], cfg.standoff_m) for iri in sorted(selected)}
    start = robot.base_pose().as_array()
    # a lever on an open leaf is not where the map has it (stored with the door closed)
    opened = {iri for iri, dw in grid.doorways.items() if (dw.opening_rad or 0.0) > _LEAF_MOVED_RAD}
    on_open_leaf = {k for k in goals if records[k].object in opened}
    reachable = {
        k: g
        for k, g in goals.items()
        if k not in on_open_leaf and grid.reachable(start, g.as_array())
    }
    order, length = plan_tour(grid, start, reachable)
    robot.set_torso_height(cfg.torso_height_m)

    def record(
        iri: str, t_start: datetime, result: tuple[bool, bool, int, str], mode: str
    ) -> EpisodeRecord:
        ok, verified, passes, reason = result
        episode = EpisodeRecord(
            f"{iri}/episode/{uuid.uuid4().hex[:12]}",
            iri,
            "clean",
            robot.robot_id,
            t_start,
            t_wall + timedelta(seconds=robot.now() - t0),
            "succeeded" if ok else "failed",
            None if ok else mode,  # type: ignore[arg-type]
            None,
            None,
            f"passes={passes}; spray=1; wipes={max(0, passes - 1)}; "
            f"verified={str(verified).lower()}; kind={records[iri].kind}; {reason}",
        )
        smap.put(episode, robot=robot.robot_id)
        return episode

    out = []
    for iri in order:
        t_start = t_wall + timedelta(seconds=robot.now() - t0)
        reached, _, doors = _route(robot, grid, reachable[iri])
        if reached:
            ok, verified, passes, reason, moved = clean_handle(
                robot, records[iri], config=cfg, rng=rng, q_home=q_home
            )
        else:
            ok, verified, passes, reason, moved = False, False, 0, "base pose not reached", 0.0
        mode = "handle_not_found" if reached and not verified else "workspace_limit"
        episode = record(iri, t_start, (ok, verified, passes, reason), mode)
        out.append(CleaningResult(iri, ok, verified, passes, reason, moved, episode, tuple(doors)))
    skipped = []
    behind = sorted(set(goals) - set(reachable))
    if behind:
        every = FreeSpaceGrid(
            smap, bounds=bounds, cell_m=cfg.cell_m, robot_radius_m=cfg.robot_radius_m,
            open_every_door=True,
        )  # fmt: skip
    for iri in behind:
        t_start = t_wall + timedelta(seconds=robot.now() - t0)
        shut: list[str] = []
        if iri in on_open_leaf:
            reason = "on an open door's leaf, not at its stored pose"
        else:
            reason, shut = _unreachable_reason(grid, every, start, goals[iri])
        episode = record(iri, t_start, (False, False, 0, reason), "blocked")
        skipped.append(CleaningResult(iri, False, False, 0, reason, 0.0, episode, tuple(shut)))
    return RoundResult(tuple(order), tuple(out), length, tuple(skipped))
