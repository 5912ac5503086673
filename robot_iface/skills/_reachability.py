"""Reachability map of the arm and its inverse: where to put the base to reach targets.

The map scores gripper poses with a horizontal approach (the way handles on fronts are
grasped) in the base frame. It is built by sampling the arm's forward kinematics (IK is far
too slow to query cell by cell, especially where it fails) and uses the symmetry of the
arm about its first, vertical joint: a pose's reachability depends only on its distance
``r`` from that axis, its height ``z`` and the approach heading relative to the azimuth,
``phi``. The axis is found through the protocol (forward kinematics while turning the first
joint). Each cell holds a score in [0, 1]: 0 if never reached, else the
reachability index of its (r, z) (the fraction of approach headings reached there). The map is computed once per robot and cached on disk, keyed by
a hash of its version, its configuration and a fingerprint of the robot's kinematics.
Callers verify the chosen base pose with real IK.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._geometry import CollisionWorld

__all__ = [
    "BaseCandidate",
    "BasePlacementConfig",
    "CoverageCandidate",
    "PathHypothesis",
    "ReachabilityConfig",
    "ReachabilityMap",
    "build_reachability_map",
    "default_cache_dir",
    "grasp_orientation",
    "load_or_build_reachability_map",
    "place_base",
    "place_base_covering",
    "robot_fingerprint",
    "verified_base_poses",
]

#: Bump when the meaning of the stored scores changes: old caches are then ignored.
REACHABILITY_VERSION = 2


@dataclass(frozen=True, slots=True)
class ReachabilityConfig:
    """Extent, resolution and sampling of the reachability map.

    Attributes
    ----------
    r_max_m : largest distance from the first joint's axis, metres.
    z_range_m : heights covered (base frame), metres.
    resolution_m : cell edge in r and z.
    yaw_bins : bins of the approach heading relative to the azimuth, over a full turn.
    samples : forward-kinematics samples of random joint positions.
    horizontal_tolerance_rad : a sample counts if its approach axis is within this of
        horizontal.
    seed : the sampling generator's seed (the map is deterministic).
    """

    r_max_m: float = 1.2
    z_range_m: tuple[float, float] = (0.0, 2.0)
    resolution_m: float = 0.1
    yaw_bins: int = 12
    samples: int = 60000
    horizontal_tolerance_rad: float = 0.3
    seed: int = 0

    def __post_init__(self) -> None:
        lo, hi = self.z_range_m
        if not lo < hi:
            raise InvalidInputError(f"z_range_m must be (low, high) with low < high (got {lo, hi})")
        if self.r_max_m <= 0 or self.resolution_m <= 0 or self.yaw_bins < 1 or self.samples < 1:
            raise InvalidInputError(
                "r_max_m and resolution_m must be > 0, yaw_bins and samples >= 1"
            )

    def shape(self) -> tuple[int, int, int]:
        """(n_r, n_z, yaw_bins)."""
        n_r = int(np.ceil(self.r_max_m / self.resolution_m))
        n_z = int(np.ceil((self.z_range_m[1] - self.z_range_m[0]) / self.resolution_m))
        return n_r, n_z, self.yaw_bins


def grasp_orientation(approach_yaw: float, *, fingers_vertical: bool = False) -> Rotation:
    """Gripper orientation approaching horizontally at heading ``approach_yaw`` (radians).

    The gripper's z axis (approach) points along the heading; its y axis (finger closing)
    is horizontal, or vertical with ``fingers_vertical`` (for horizontal bars).
    """
    # columns: gripper x, y, z in the frame of the heading 0
    r0 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    rot = Rotation.from_euler("z", approach_yaw) * Rotation.from_matrix(r0)
    if fingers_vertical:
        rot = rot * Rotation.from_euler("z", np.pi / 2)
    return rot


def robot_fingerprint(robot: Robot) -> str:
    """A hash of the arm's kinematics as seen through the protocol (names, limits, FK)."""
    lower, upper = robot.arm_joint_limits()
    parts: list[object] = [list(robot.arm_joint_names), np.round(lower, 4).tolist()]
    parts.append(np.round(upper, 4).tolist())
    parts.append(round(float(robot.torso_height()), 3))
    mid = (np.asarray(lower) + np.asarray(upper)) / 2
    for frac in (0.0, 0.25, -0.25):
        q = mid + frac * (np.asarray(upper) - np.asarray(lower))
        parts.append(np.round(robot.forward_kinematics(q).as_array(), 4).tolist())
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()[:16]


def default_cache_dir() -> Path:
    """``$ARTIMAP_CACHE_DIR``, else ``$XDG_CACHE_HOME/artimap``, else ``~/.cache/artimap``."""
    env = os.environ.get("ARTIMAP_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "artimap"


def first_axis(robot: Robot) -> FloatArray:
    """(2,) x y (base frame, metres) of the arm's first joint axis, which must be vertical.

    Found by turning the first joint at fixed other joints and fitting the circle the
    gripper draws.

    Raises
    ------
    DegenerateDataError
        If the first joint's axis is not vertical (the map's symmetry does not hold).
    """
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    q = (lower + upper) / 2
    pts = []
    for a in np.linspace(lower[0] * 0.8, upper[0] * 0.8, 5):
        q2 = q.copy()
        q2[0] = a
        pts.append(robot.forward_kinematics(q2).position)
    p = np.array(pts)
    if float(np.ptp(p[:, 2])) > 1e-4:
        raise DegenerateDataError("the arm's first joint axis is not vertical")
    # algebraic circle fit in x y
    A = np.column_stack([2 * p[:, 0], 2 * p[:, 1], np.ones(len(p))])
    b = p[:, 0] ** 2 + p[:, 1] ** 2
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.asarray(sol[:2], dtype=np.float64)


@dataclass(frozen=True, slots=True, eq=False)
class ReachabilityMap:
    """Scores of horizontal-approach gripper poses in the base frame.

    Attributes
    ----------
    config : the grid.
    scores : (n_r, n_z, yaw_bins) float32 in [0, 1]; 0 = not reachable.
    axis_xy : (2,) x y of the first joint's vertical axis, base frame, metres.
    key : the cache key it was built for.
    """

    config: ReachabilityConfig
    scores: np.ndarray
    axis_xy: FloatArray
    key: str

    def __post_init__(self) -> None:
        want = self.config.shape()
        if self.scores.shape != want:
            raise InvalidInputError(f"scores must have shape {want} (got {self.scores.shape})")
        arr = np.array(self.scores, dtype=np.float32)
        arr.setflags(write=False)
        object.__setattr__(self, "scores", arr)
        axis = np.array(self.axis_xy, dtype=np.float64).reshape(2)
        axis.setflags(write=False)
        object.__setattr__(self, "axis_xy", axis)

    def reachable_fraction(self) -> float:
        """Fraction of cells reached at all."""
        return float(np.mean(self.scores > 0))

    def lookup(self, positions_base: FloatArray, approach_yaw: FloatArray) -> FloatArray:
        """Vectorised scores of (N, 3) positions (base frame) with (N,) approach headings."""
        cfg = self.config
        p = np.asarray(positions_base, dtype=np.float64).reshape(-1, 3)
        d = p[:, :2] - self.axis_xy
        r = np.hypot(d[:, 0], d[:, 1])
        az = np.arctan2(d[:, 1], d[:, 0])
        phi = np.mod(np.asarray(approach_yaw, dtype=np.float64) - az, 2 * np.pi)
        n_r, n_z, n_y = self.scores.shape
        ir = np.floor(r / cfg.resolution_m).astype(np.int64)
        iz = np.floor((p[:, 2] - cfg.z_range_m[0]) / cfg.resolution_m).astype(np.int64)
        iy = np.mod(np.floor(phi / (2 * np.pi / n_y) + 0.5).astype(np.int64), n_y)
        inside = (ir >= 0) & (ir < n_r) & (iz >= 0) & (iz < n_z)
        out = self.scores[np.clip(ir, 0, n_r - 1), np.clip(iz, 0, n_z - 1), iy]
        return np.where(inside, out.astype(np.float64), 0.0)

    def lookup_any_heading(self, positions_base: FloatArray) -> FloatArray:
        """(N,) best score over all approach headings at (N, 3) positions (base frame).

        A position-only estimate, for gripper poses whose approach is far from horizontal
        (the map holds horizontal approaches only).
        """
        cfg = self.config
        p = np.asarray(positions_base, dtype=np.float64).reshape(-1, 3)
        d = p[:, :2] - self.axis_xy
        r = np.hypot(d[:, 0], d[:, 1])
        n_r, n_z, _ = self.scores.shape
        ir = np.floor(r / cfg.resolution_m).astype(np.int64)
        iz = np.floor((p[:, 2] - cfg.z_range_m[0]) / cfg.resolution_m).astype(np.int64)
        inside = (ir >= 0) & (ir < n_r) & (iz >= 0) & (iz < n_z)
        best = self.scores.max(axis=2)
        out = best[np.clip(ir, 0, n_r - 1), np.clip(iz, 0, n_z - 1)]
        return np.where(inside, out.astype(np.float64), 0.0)

    def score_poses(self, X_base_gripper: Sequence[Pose]) -> FloatArray:
        """(N,) scores of gripper poses in the base frame (their approach heading is used)."""
        pos, yaw, _ = _pose_features(X_base_gripper)
        return self.lookup(pos, yaw)

    def save(self, path: Path) -> None:
        """Write to ``path`` (.npz)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            scores=self.scores,
            axis_xy=self.axis_xy,
            key=self.key,
            config=json.dumps(asdict(self.config)),
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> ReachabilityMap:
        """Read a map written by ``save``."""
        with np.load(path, allow_pickle=False) as data:
            raw = json.loads(str(data["config"]))
            cfg = ReachabilityConfig(
                r_max_m=float(raw["r_max_m"]),
                z_range_m=(float(raw["z_range_m"][0]), float(raw["z_range_m"][1])),
                resolution_m=float(raw["resolution_m"]),
                yaw_bins=int(raw["yaw_bins"]),
                samples=int(raw["samples"]),
                horizontal_tolerance_rad=float(raw["horizontal_tolerance_rad"]),
                seed=int(raw["seed"]),
            )
            return cls(cfg, np.array(data["scores"]), np.array(data["axis_xy"]), str(data["key"]))


def _pose_features(poses: Sequence[Pose]) -> tuple[FloatArray, FloatArray, FloatArray]:
    if not poses:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    pos = np.array([p.position for p in poses])
    mats = Rotation.from_quat(np.array([p.quaternion for p in poses])).as_matrix()
    z = mats[:, :, 2]
    y = mats[:, :, 1]
    yaw = np.arctan2(z[:, 1], z[:, 0])
    roll = (np.abs(y[:, 2]) > np.sqrt(0.5)).astype(np.int64)
    return pos, yaw, roll


def build_reachability_map(
    robot: Robot, config: ReachabilityConfig | None = None
) -> ReachabilityMap:
    """Compute the map from forward-kinematics samples (about 0.2 ms each)."""
    cfg = config or ReachabilityConfig()
    axis = first_axis(robot)
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    rng = np.random.default_rng(cfg.seed)
    counts = np.zeros(cfg.shape(), dtype=np.float64)
    n_r, n_z, n_y = cfg.shape()
    sin_tol = np.sin(cfg.horizontal_tolerance_rad)
    for _ in range(cfg.samples):
        q = rng.uniform(lower, upper)
        X = robot.forward_kinematics(q)
        z_axis = X.rotation_matrix()[:, 2]
        if abs(z_axis[2]) > sin_tol:
            continue
        d = X.position[:2] - axis
        r = float(np.hypot(d[0], d[1]))
        phi = (np.arctan2(z_axis[1], z_axis[0]) - np.arctan2(d[1], d[0])) % (2 * np.pi)
        ir = int(r / cfg.resolution_m)
        iz = int(np.floor((X.position[2] - cfg.z_range_m[0]) / cfg.resolution_m))
        if 0 <= ir < n_r and 0 <= iz < n_z:
            counts[ir, iz, int(np.floor(phi / (2 * np.pi / n_y) + 0.5)) % n_y] += 1
    # a cell counts as reached if sampled, or if it is a hole between reached neighbours
    # (in r, z or heading); reach never spreads beyond the sampled boundary
    hit = counts > 0
    hole = np.zeros_like(hit)
    for axis_ in range(3):
        lo_n = np.roll(hit, 1, axis=axis_)
        hi_n = np.roll(hit, -1, axis=axis_)
        if axis_ < 2:  # no wrap-around in r and z
            idx_lo = [slice(None)] * 3
            idx_lo[axis_] = slice(0, 1)
            lo_n[tuple(idx_lo)] = False
            idx_hi = [slice(None)] * 3
            idx_hi[axis_] = slice(-1, None)
            hi_n[tuple(idx_hi)] = False
        hole |= lo_n & hi_n
    reached = hit | hole
    # the score is Zacharias' reachability index: the fraction of approach headings reached
    # at that (r, z); low at the edge of the workspace, where only one heading is possible
    index = reached.mean(axis=2, keepdims=True)
    scores = np.where(reached, 0.1 + 0.9 * index, 0.0).astype(np.float32)
    return ReachabilityMap(cfg, scores, axis, _cache_key(robot, cfg))


def _cache_key(robot: Robot, cfg: ReachabilityConfig) -> str:
    payload = json.dumps([REACHABILITY_VERSION, asdict(cfg), robot_fingerprint(robot)])
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def load_or_build_reachability_map(
    robot: Robot, config: ReachabilityConfig | None = None, *, cache_dir: Path | None = None
) -> ReachabilityMap:
    """The cached map for this robot and config, built (and cached) if absent or stale.

    ``cache_dir`` defaults to ``default_cache_dir() / "reachability"``.
    """
    cfg = config or ReachabilityConfig()
    key = _cache_key(robot, cfg)
    folder = cache_dir if cache_dir is not None else default_cache_dir() / "reachability"
    path = folder / f"reach-{key}.npz"
    if path.is_file():
        try:
            rmap = ReachabilityMap.load(path)
            if rmap.key == key:
                return rmap
        except (OSError, ValueError, KeyError, TypeError):
            pass  # a corrupt or old cache is rebuilt
    rmap = build_reachability_map(robot, cfg)
    rmap.save(path)
    return rmap


# inverse reachability ------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class BasePlacementConfig:
    """Search for base poses that reach a set of gripper targets.

    Attributes
    ----------
    max_distance_m : candidates lie within this distance of the targets' centroid.
    step_m : grid spacing of candidate positions.
    yaw_offsets_rad : candidate headings relative to facing the targets' centroid.
    footprint_half_size_m : the base as a box of these half extents (x forward, y left) ...
    footprint_height_m : ... and this height (the robot below its arm: up to just under a
        counter top), checked against the map's boxes and the cloud.
    clearance_m : extra gap to obstacles and to the swept volume of the moving part.
    min_score : every target must score at least this.
    max_candidates : how many to return, best first.
    """

    max_distance_m: float = 1.2
    step_m: float = 0.05
    yaw_offsets_rad: tuple[float, ...] = tuple(np.deg2rad([-60, -40, -20, 0, 20, 40, 60]).tolist())
    footprint_half_size_m: tuple[float, float] = (0.28, 0.28)
    footprint_height_m: float = 0.85
    clearance_m: float = 0.05
    min_score: float = 0.3
    max_candidates: int = 60


@dataclass(frozen=True, slots=True, eq=False)
class BaseCandidate:
    """A base pose and its score: the worst target score (all targets must be reachable)."""

    base: BasePose
    score: float
    mean_score: float


def _grid_around(centre: FloatArray, cfg: BasePlacementConfig) -> FloatArray:
    """(K, 2) floor points on a ``cfg.step_m`` grid between 0.2 m and ``cfg.max_distance_m``
    of ``centre`` (x, y)."""
    r = cfg.max_distance_m
    gx = np.arange(centre[0] - r, centre[0] + r + 1e-9, cfg.step_m)
    gy = np.arange(centre[1] - r, centre[1] + r + 1e-9, cfg.step_m)
    xx, yy = np.meshgrid(gx, gy, indexing="ij")
    cand = np.column_stack([xx.ravel(), yy.ravel()])
    dist = np.linalg.norm(cand - centre[:2], axis=1)
    out: FloatArray = cand[(dist <= r) & (dist >= 0.2)]
    return out


def place_base(
    rmap: ReachabilityMap,
    targets_world: Sequence[Pose],
    *,
    world: CollisionWorld | None = None,
    swept_points_world: FloatArray | None = None,
    config: BasePlacementConfig | None = None,
) -> list[BaseCandidate]:
    """Base poses (best first) from which every target gripper pose is reachable.

    Parameters
    ----------
    rmap : the arm's reachability map.
    targets_world : gripper poses in the world frame (one handle pose, or a whole trajectory).
    world : obstacles the base footprint must clear (map boxes, point cloud).
    swept_points_world : (N, 3) points the moving part sweeps through (the base must clear
        them, so the door or drawer can open without hitting the robot).

    Returns
    -------
    Up to ``config.max_candidates`` candidates, sorted by worst-target score then mean score.
    Empty if no candidate reaches all targets.
    """
    cfg = config or BasePlacementConfig()
    if not targets_world:
        raise InvalidInputError("targets_world must hold at least one pose")
    pos_w, yaw_w, _ = _pose_features(targets_world)
    centre = pos_w.mean(axis=0)
    cand = _grid_around(centre, cfg)
    cand = _free_footprints(cand, world, swept_points_world, cfg)
    if len(cand) == 0:
        return []
    facing = np.arctan2(centre[1] - cand[:, 1], centre[0] - cand[:, 0])
    results: list[tuple[float, float, float, float, float]] = []
    for off in cfg.yaw_offsets_rad:
        yaw_all = facing + off
        free = np.asarray(_free_footprints(cand, world, swept_points_world, cfg, yaw_all))
        if not free.any():
            continue
        cand_y = cand[free]
        yaw_b = yaw_all[free]
        c, s = np.cos(yaw_b), np.sin(yaw_b)
        # targets in every candidate's base frame: (C, T, 3)
        dx = pos_w[None, :, 0] - cand_y[:, None, 0]
        dy = pos_w[None, :, 1] - cand_y[:, None, 1]
        lx = c[:, None] * dx + s[:, None] * dy
        ly = -s[:, None] * dx + c[:, None] * dy
        lz = np.broadcast_to(pos_w[None, :, 2], lx.shape)
        lyaw = yaw_w[None, :] - yaw_b[:, None]
        n_c, n_t = lx.shape
        sc = rmap.lookup(np.stack([lx, ly, lz], axis=-1).reshape(-1, 3), lyaw.ravel())
        sc = sc.reshape(n_c, n_t)
        worst = sc.min(axis=1)
        mean = sc.mean(axis=1)
        for k in np.nonzero(worst >= cfg.min_score)[0]:
            results.append(
                (
                    float(worst[k]),
                    float(mean[k]),
                    float(cand_y[k, 0]),
                    float(cand_y[k, 1]),
                    float(yaw_b[k]),
                )
            )
    results.sort(key=lambda t: (-t[0], -t[1]))
    return [
        BaseCandidate(BasePose(x, y, yaw), w, m)
        for w, m, x, y, yaw in results[: cfg.max_candidates]
    ]


def _obstacles_2d(
    world: CollisionWorld | None, swept: FloatArray | None, cfg: BasePlacementConfig
) -> FloatArray:
    """(M, 2) x y of everything the base footprint must clear: cloud points and map boxes
    below ``footprint_height_m`` (boxes sampled every 5 cm) and the swept points."""
    parts = [np.zeros((0, 2))]
    if world is not None:
        pts = world.points_world
        if pts.shape[0]:
            parts.append(pts[pts[:, 2] <= cfg.footprint_height_m][:, :2])
        for box in world.boxes:
            corners = box.corners()
            if corners[:, 2].min() > cfg.footprint_height_m:
                continue
            he = box.half_extents
            xs = np.linspace(-he[0], he[0], max(2, int(2 * he[0] / 0.05) + 1))
            ys = np.linspace(-he[1], he[1], max(2, int(2 * he[1] / 0.05) + 1))
            local = np.array([[x, y, 0.0] for x in xs for y in ys])
            parts.append(box.X_world_box.transform_points(local)[:, :2])
    if swept is not None and len(swept):
        parts.append(np.asarray(swept, dtype=np.float64)[:, :2])
    return np.concatenate(parts)


def _free_footprints(
    cand: FloatArray,
    world: CollisionWorld | None,
    swept: FloatArray | None,
    cfg: BasePlacementConfig,
    yaw: FloatArray | None = None,
) -> FloatArray | np.ndarray:
    """Candidates (C, 2) whose footprint clears every obstacle.

    Without ``yaw`` the footprint's inscribed circle is checked (a necessary condition, for
    any heading) and the kept candidates are returned; with ``yaw`` (C,) the oriented
    rectangle is checked and a boolean mask (C,) is returned.
    """
    obstacles = _obstacles_2d(world, swept, cfg)
    hx, hy = (h + cfg.clearance_m for h in cfg.footprint_half_size_m)
    if yaw is None:
        if len(obstacles) == 0 or len(cand) == 0:
            return cand
        d, _ = cKDTree(obstacles).query(cand)
        return cand[np.asarray(d) >= min(hx, hy)]
    keep = np.ones(len(cand), dtype=bool)
    if len(obstacles) == 0:
        return keep
    tree = cKDTree(obstacles)
    near = tree.query_ball_point(cand, r=float(np.hypot(hx, hy)))
    for k, idx in enumerate(near):
        if not idx:
            continue
        rel = obstacles[idx] - cand[k]
        c, s_ = np.cos(yaw[k]), np.sin(yaw[k])
        bx = c * rel[:, 0] + s_ * rel[:, 1]
        by = -s_ * rel[:, 0] + c * rel[:, 1]
        if np.any((np.abs(bx) < hx) & (np.abs(by) < hy)):
            keep[k] = False
    return keep


def verified_base_poses(
    robot: Robot,
    candidates: Sequence[BaseCandidate],
    targets_world: Sequence[Pose],
    *,
    max_checks: int = 8,
    max_joint_jump_rad: float = 0.6,
    joint_margin_rad: float = 0.1,
    diversity_m: float = 0.12,
    diversity_rad: float = 0.3,
) -> list[tuple[BaseCandidate, FloatArray]]:
    """The candidates (in order) from which IK reaches every target, with the joint path.

    IK is solved along the targets in order, each seeded by the previous solution, so the
    returned (T, n) joint path has no branch flips larger than ``max_joint_jump_rad``.
    At most ``max_checks`` candidates are tried (IK failures are slow), none within
    ``diversity_m`` and ``diversity_rad`` of one tried before. Solutions closer
    than ``joint_margin_rad`` to a joint limit are refused (the arm cannot hold them against
    gravity with torque to spare, nor move on from them).
    """
    out: list[tuple[BaseCandidate, FloatArray]] = []
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    tried: list[FloatArray] = []
    for cand in candidates:
        if len(tried) >= max_checks:
            break
        b = cand.base.as_array()
        # candidates next to one already tried fail alike: spread the IK checks
        if any(
            np.hypot(*(b[:2] - t[:2])) < diversity_m
            and abs(np.angle(np.exp(1j * (b[2] - t[2])))) < diversity_rad
            for t in tried
        ):
            continue
        tried.append(b)
        X_base_world = cand.base.as_pose().inverse()
        seed: FloatArray | None = None
        path = []
        for target in targets_world:
            q = robot.inverse_kinematics(X_base_world @ target, q_seed=seed)
            if q is None:
                break
            q = np.asarray(q, dtype=np.float64)
            if seed is not None and float(np.max(np.abs(q - seed))) > max_joint_jump_rad:
                break
            if np.any(q < lower + joint_margin_rad) or np.any(q > upper - joint_margin_rad):
                break
            path.append(q)
            seed = q
        if len(path) == len(targets_world):
            out.append((cand, np.array(path)))
    return out


# coverage of opening hypotheses (the seed's second use of inverse reachability) --------------


@dataclass(frozen=True, slots=True, eq=False)
class PathHypothesis:
    """One way a part may move, as gripper poses along its path (for placing the base).

    Attributes
    ----------
    name : a label (``"drawer"``, ``"hinge_left"``, ``"learned"``, ...).
    weight : how plausible it is (>= 0); the coverage score weighs hypotheses by this.
    targets : gripper poses along the path in order, world frame; the first is the grasp.
    swept_world : (N, 3) points the moving part sweeps along this path, world frame.
    keep_clear : the base footprint must clear ``swept_world`` (else it is only scored).
    """

    name: str
    weight: float
    targets: tuple[Pose, ...]
    swept_world: FloatArray
    keep_clear: bool = True

    def __post_init__(self) -> None:
        if not self.targets:
            raise InvalidInputError(f"hypothesis {self.name!r} needs at least one target pose")
        if not (np.isfinite(self.weight) and self.weight >= 0):
            raise InvalidInputError(f"weight must be finite and >= 0 (got {self.weight})")
        pts = np.asarray(self.swept_world, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "swept_world", pts)


@dataclass(frozen=True, slots=True, eq=False)
class CoverageCandidate:
    """A base pose and how much of each hypothesis it reaches.

    Attributes
    ----------
    base : the base pose.
    score : weighted mean coverage over the hypotheses, in [0, 1].
    coverage : per hypothesis (in the order given), the fraction of its targets that IK
        reaches in order from the grasp (a path is followed from its start, so the first
        unreachable target ends it).
    joints : (A, n) joint solutions of the approach poses (pre-grasp ... grasp), with the
        arm lifted by ``lift_m``.
    map_score : the reachability map's estimate of ``score`` (before IK).
    lift_m : the torso lift this candidate assumes, relative to the current torso height.
    approach_score : the map's mean score of the approach poses (higher: more room to
        move around the grasp; breaks ties between equal scores).
    """

    base: BasePose
    score: float
    coverage: tuple[float, ...]
    joints: FloatArray
    map_score: float
    lift_m: float = 0.0
    approach_score: float = 0.0


def _connected(
    cand: FloatArray, start: FloatArray, world: CollisionWorld | None, cfg: BasePlacementConfig
) -> np.ndarray:
    """(C,) mask of the candidates (C, 2) connected to ``start`` through free grid spots."""
    step = cfg.step_m
    lo = np.minimum(cand.min(axis=0), start) - 2 * step
    hi = np.maximum(cand.max(axis=0), start) + 2 * step
    nx, ny = (int(v) + 1 for v in np.ceil((hi - lo) / step))
    gx, gy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    cells = lo + step * np.column_stack([gx.ravel(), gy.ravel()])
    obstacles = _obstacles_2d(world, None, cfg)
    radius = min(cfg.footprint_half_size_m) + cfg.clearance_m
    if len(obstacles):
        d, _ = cKDTree(obstacles).query(cells)
        free = (np.asarray(d) >= radius).reshape(nx, ny)
    else:
        free = np.ones((nx, ny), dtype=bool)
    s_ij = tuple(np.clip(np.round((start - lo) / step).astype(int), 0, [nx - 1, ny - 1]))
    # the robot stands at the start: what is seen there is (mostly) the robot itself
    own = np.linalg.norm(cells - start, axis=1).reshape(nx, ny) <= float(
        np.hypot(*cfg.footprint_half_size_m)
    )
    free |= own
    seen = np.zeros_like(free)
    seen[s_ij] = True
    stack = [s_ij]
    while stack:
        i, j = stack.pop()
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and not seen[a, b]:
                seen[a, b] = True
                stack.append((a, b))
    idx = np.clip(np.round((cand - lo) / step).astype(int), 0, [nx - 1, ny - 1])
    return np.asarray(seen[idx[:, 0], idx[:, 1]])


def _prefix_fraction(ok: np.ndarray) -> np.ndarray:
    """(C,) fraction of leading True values along the last axis of (C, T)."""
    if ok.shape[-1] == 0:
        return np.ones(ok.shape[:-1])
    return np.asarray(np.cumprod(ok, axis=-1).sum(axis=-1) / ok.shape[-1], dtype=np.float64)


def _scores_in_bases(
    rmap: ReachabilityMap,
    poses: Sequence[Pose],
    cand: FloatArray,
    yaw_b: FloatArray,
    tol_rad: float,
    *,
    lift_m: float = 0.0,
) -> FloatArray:
    """(C, T) map scores of world poses seen from bases (C, 2) with headings (C,), the arm
    lifted by ``lift_m`` above the height the map was built at.

    Poses whose approach axis is further than ``tol_rad`` from horizontal (a bottom-hinged
    door turns the hand down) get the position-only score (best heading)."""
    pos_w, yaw_w, _ = _pose_features(poses)
    mats = Rotation.from_quat(np.array([p.quaternion for p in poses])).as_matrix()
    pitched = np.abs(mats[:, 2, 2]) > np.sin(tol_rad)
    c, s = np.cos(yaw_b), np.sin(yaw_b)
    dx = pos_w[None, :, 0] - cand[:, None, 0]
    dy = pos_w[None, :, 1] - cand[:, None, 1]
    lx = c[:, None] * dx + s[:, None] * dy
    ly = -s[:, None] * dx + c[:, None] * dy
    lz = np.broadcast_to(pos_w[None, :, 2] - lift_m, lx.shape)
    lyaw = yaw_w[None, :] - yaw_b[:, None]
    n_c, n_t = lx.shape
    pts = np.stack([lx, ly, lz], axis=-1).reshape(-1, 3)
    sc = rmap.lookup(pts, lyaw.ravel()).reshape(n_c, n_t)
    if pitched.any():
        anyh = rmap.lookup_any_heading(pts).reshape(n_c, n_t)
        sc = np.where(pitched[None, :], anyh, sc)
    return sc


def _ik_prefix(
    robot: Robot,
    X_base_world: Pose,
    targets: Sequence[Pose],
    seed: FloatArray | None,
    limits: tuple[FloatArray, FloatArray, float, float],
) -> list[FloatArray]:
    """Joint solutions of the leading targets IK reaches in order (the first seeded by
    ``seed``, each further one by the last; no jump between them above the limit).

    ``limits``: (lower, upper, max_joint_jump_rad, joint_margin_rad)."""
    lower, upper, max_joint_jump_rad, joint_margin_rad = limits
    path: list[FloatArray] = []
    for target in targets:
        q = robot.inverse_kinematics(X_base_world @ target, q_seed=seed)
        if q is None:
            break
        q = np.asarray(q, dtype=np.float64)
        if path and float(np.max(np.abs(q - path[-1]))) > max_joint_jump_rad:
            break
        if np.any(q < lower + joint_margin_rad) or np.any(q > upper - joint_margin_rad):
            break
        path.append(q)
        seed = q
    return path


def _track_prefix(
    robot: Robot,
    X_base_world: Pose,
    targets: Sequence[Pose],
    seed: FloatArray,
    limits: tuple[FloatArray, FloatArray, float, float],
    *,
    iterations: int = 8,
) -> list[FloatArray]:
    """Joint solutions of the leading targets a local IK tracker reaches in order.

    Damped least squares on a numerical Jacobian from forward kinematics, started at the
    previous solution and kept ``joint_margin_rad`` inside the limits: the way the
    equilibrium-point controller moves along a path (no branch flips), and much cheaper
    than a global IK where the path leaves the workspace. A target counts as reached
    within 2 mm and 0.02 rad after at most ``iterations`` steps.
    """
    lower, upper, max_jump, margin = limits
    lo, hi = lower + margin, upper - margin
    q = np.clip(np.asarray(seed, dtype=np.float64), lo, hi)
    n = len(q)
    eps = 1e-4
    rot_scale = 0.3  # metres per radian when weighing orientation against position errors
    path: list[FloatArray] = []
    for target in targets:
        X_t = X_base_world @ target
        R_t = X_t.rotation
        q_start = q.copy()
        reached = False
        for _ in range(iterations + 1):
            X = robot.forward_kinematics(q)
            e_p = X_t.position - X.position
            e_r = (R_t * X.rotation.inv()).as_rotvec()
            if float(np.linalg.norm(e_p)) < 0.002 and float(np.linalg.norm(e_r)) < 0.02:
                reached = True
                break
            J = np.zeros((6, n))
            for j in range(n):
                dq = np.zeros(n)
                dq[j] = eps
                Xj = robot.forward_kinematics(q + dq)
                J[:3, j] = (Xj.position - X.position) / eps
                J[3:, j] = rot_scale * (Xj.rotation * X.rotation.inv()).as_rotvec() / eps
            e = np.concatenate([e_p, rot_scale * e_r])
            step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
            norm = float(np.max(np.abs(step)))
            if norm > 0.3:
                step *= 0.3 / norm
            q = np.clip(q + step, lo, hi)
        if not reached or float(np.max(np.abs(q - q_start))) > max_jump:
            break
        path.append(q.copy())
    return path


def place_base_covering(
    robot: Robot,
    rmap: ReachabilityMap,
    hypotheses: Sequence[PathHypothesis],
    approach_world: Sequence[Pose],
    *,
    world: CollisionWorld | None = None,
    config: BasePlacementConfig | None = None,
    lifts_m: Sequence[float] = (0.0,),
    reachable_from: FloatArray | None = None,
    max_checks: int = 10,
    verify_weight: float = 0.2,
    bound_slack: float = 0.05,
    max_joint_jump_rad: float = 0.6,
    joint_margin_rad: float = 0.1,
    diversity_m: float = 0.12,
    diversity_rad: float = 0.3,
) -> list[CoverageCandidate]:
    """Base poses (best first) that reach the approach and as much of the paths as possible.

    Every candidate reaches all of ``approach_world`` (pre-grasp ... grasp); its score is
    the weighted mean over ``hypotheses`` of the fraction of each path it reaches in order
    from the grasp. The footprint clears the world and the swept points of every
    hypothesis with ``keep_clear``.

    The reachability map scores every candidate of the grid (positions, headings and torso
    lifts ``lifts_m``); candidates are then verified with IK in that order (along the
    approach and along each hypothesis of at least ``verify_weight`` (normalised), seeded
    by the previous solution; no joint jump above ``max_joint_jump_rad``, no joint within
    ``joint_margin_rad`` of a limit; lighter hypotheses keep the map's estimate). The
    search stops after ``max_checks`` verified candidates (spread by ``diversity_m`` /
    ``diversity_rad``), or as soon as the best verified score is within ``bound_slack`` of
    the next candidate's map estimate (the map's estimate bounds what IK finds).

    With ``reachable_from`` ((2,) x y, world frame: where the base stands now), only
    candidates the base can drive to (connected to it through spots whose footprint circle
    clears ``world``) are kept: a free spot behind a wall is no candidate.

    A lift scores the arm as if the torso stood that much higher than now (the torso lifts
    the arm vertically: the map is looked up, and IK solved, for the targets lowered by
    the lift); the map must have been built at the current torso height.

    Returns
    -------
    The verified candidates, sorted by score, then the map's score of the approach, then
    the smaller torso move. Empty if no candidate's IK reaches the approach.
    """
    cfg = config or BasePlacementConfig()
    if not approach_world:
        raise InvalidInputError("approach_world must hold at least one pose")
    if not hypotheses:
        raise InvalidInputError("hypotheses must hold at least one path")
    weights = np.array([h.weight for h in hypotheses], dtype=np.float64)
    if weights.sum() <= 0:
        raise InvalidInputError("at least one hypothesis needs a weight > 0")
    weights = weights / weights.sum()
    clear = [h.swept_world for h in hypotheses if h.keep_clear and len(h.swept_world)]
    swept = np.concatenate(clear) if clear else None
    pos_a, _, _ = _pose_features(approach_world)
    centre = pos_a.mean(axis=0)
    cand = _grid_around(centre, cfg)
    cand = np.asarray(_free_footprints(cand, world, swept, cfg))
    if reachable_from is not None and len(cand):
        cand = cand[_connected(cand, np.asarray(reachable_from, dtype=np.float64), world, cfg)]
    if len(cand) == 0:
        return []
    tol = rmap.config.horizontal_tolerance_rad
    all_pos = np.concatenate([pos_a, *[_pose_features(h.targets)[0] for h in hypotheses]])
    look_at = all_pos.mean(axis=0)
    facing = np.arctan2(look_at[1] - cand[:, 1], look_at[0] - cand[:, 0])
    # (estimate, mean approach score, x, y, yaw, lift, per-hypothesis estimates)
    ranked: list[tuple[float, float, float, float, float, float, tuple[float, ...]]] = []
    for off in cfg.yaw_offsets_rad:
        yaw_all = facing + off
        free = np.asarray(_free_footprints(cand, world, swept, cfg, yaw_all))
        if not free.any():
            continue
        cand_y, yaw_b = cand[free], yaw_all[free]
        for lift in lifts_m:
            sa = _scores_in_bases(rmap, approach_world, cand_y, yaw_b, tol, lift_m=lift)
            ok_a = sa.min(axis=1) >= cfg.min_score
            if not ok_a.any():
                continue
            per = np.stack(
                [
                    _prefix_fraction(
                        _scores_in_bases(rmap, h.targets, cand_y, yaw_b, tol, lift_m=lift)
                        >= cfg.min_score
                    )
                    for h in hypotheses
                ],
                axis=1,
            )
            est = per @ weights
            mean_a = sa.mean(axis=1)
            for k in np.nonzero(ok_a)[0]:
                ranked.append(
                    (
                        float(est[k]),
                        float(mean_a[k]),
                        float(cand_y[k, 0]),
                        float(cand_y[k, 1]),
                        float(yaw_b[k]),
                        float(lift),
                        tuple(float(v) for v in per[k]),
                    )
                )
    # best estimate first; among equals the better approach, then the smaller torso move
    ranked.sort(key=lambda t: (-t[0], -t[1], abs(t[5])))
    lower, upper = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
    limits = (lower, upper, max_joint_jump_rad, joint_margin_rad)
    out: list[CoverageCandidate] = []
    tried: list[FloatArray] = []
    for est_k, mean_k, x, y, yaw, lift, per_k in ranked:
        if len(tried) >= max_checks:
            break
        if out and max(c.score for c in out) >= est_k - bound_slack:
            break
        b = np.array([x, y, yaw, lift])
        if any(
            abs(b[3] - t[3]) < 1e-6
            and np.hypot(*(b[:2] - t[:2])) < diversity_m
            and abs(np.angle(np.exp(1j * (b[2] - t[2])))) < diversity_rad
            for t in tried
        ):
            continue
        tried.append(b)
        base = BasePose(x, y, yaw)
        # the arm lifted by `lift` reaches what the arm now reaches that much lower
        X_bw = Pose(np.array([0.0, 0.0, -lift])) @ base.as_pose().inverse()
        # IK returns the first solution it finds, which may lie near a joint limit: seed
        # it again from the middle of the joint ranges before giving up
        q_app: list[FloatArray] = []
        for seed in (None, (lower + upper) / 2):
            q_app = _ik_prefix(robot, X_bw, approach_world, seed, limits)
            if len(q_app) == len(approach_world):
                break
        if len(q_app) < len(approach_world):
            continue
        cov = []
        for w, h, e in zip(weights, hypotheses, per_k, strict=True):
            if w < verify_weight:
                cov.append(e)
                continue
            # the path starts at the grasp (the last approach pose): skip a repeat of it
            tg = list(h.targets)
            skip = 1 if tg[0].isclose(approach_world[-1], atol_m=1e-4, atol_rad=1e-3) else 0
            q_h = _track_prefix(robot, X_bw, tg[skip:], q_app[-1], limits)
            cov.append((len(q_h) + skip) / len(tg))
        score = float(np.dot(weights, cov))
        out.append(CoverageCandidate(base, score, tuple(cov), np.array(q_app), est_k, lift, mean_k))
    out.sort(key=lambda c: (-round(c.score, 3), -c.approach_score, abs(c.lift_m)))
    return out
