"""Reachability map of the arm and its inverse: where to put the base to reach targets.

The map voxelises gripper poses in the base frame: positions on a regular grid, orientations
as horizontal approach directions (``yaw_bins`` headings of the gripper's z axis) times two
finger rolls (fingers closing horizontally, for vertical handles, or vertically). Each cell
holds 0 (no IK solution) or a score in (0, 1] that grows with the manipulability of the IK
solution. It is computed once per robot and cached on disk, keyed by a hash of its version,
its configuration and a fingerprint of the robot's kinematics.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from articulation.errors import InvalidInputError
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._geometry import CollisionWorld

__all__ = [
    "BaseCandidate",
    "BasePlacementConfig",
    "ReachabilityConfig",
    "ReachabilityMap",
    "build_reachability_map",
    "default_cache_dir",
    "grasp_orientation",
    "load_or_build_reachability_map",
    "place_base",
    "robot_fingerprint",
]

#: Bump when the meaning of the stored scores changes: old caches are then ignored.
REACHABILITY_VERSION = 1


@dataclass(frozen=True, slots=True)
class ReachabilityConfig:
    """Extent and resolution of the reachability map (base frame, metres, radians).

    Attributes
    ----------
    x_range_m, y_range_m, z_range_m : the voxelised box in the base frame.
    resolution_m : voxel edge.
    yaw_bins : number of horizontal approach headings over a full turn.
    position_tolerance_m, orientation_tolerance_rad : an IK solution counts only if its
        forward kinematics lands this close to the target.
    """

    x_range_m: tuple[float, float] = (-0.1, 1.1)
    y_range_m: tuple[float, float] = (-0.9, 0.9)
    z_range_m: tuple[float, float] = (0.2, 1.6)
    resolution_m: float = 0.1
    yaw_bins: int = 8
    position_tolerance_m: float = 0.01
    orientation_tolerance_rad: float = 0.05

    def __post_init__(self) -> None:
        for name in ("x_range_m", "y_range_m", "z_range_m"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise InvalidInputError(
                    f"{name} must be (low, high) with low < high (got {lo, hi})"
                )
        if self.resolution_m <= 0 or self.yaw_bins < 1:
            raise InvalidInputError("resolution_m must be > 0 and yaw_bins >= 1")

    def axes(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The voxel centre coordinates along x, y, z."""
        r = self.resolution_m

        def axis(lo: float, hi: float) -> FloatArray:
            n = int(np.floor((hi - lo) / r + 1e-9)) + 1
            return np.asarray(lo + r * np.arange(n), dtype=np.float64)

        return axis(*self.x_range_m), axis(*self.y_range_m), axis(*self.z_range_m)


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


@dataclass(frozen=True, slots=True, eq=False)
class ReachabilityMap:
    """Scores of gripper poses in the base frame.

    Attributes
    ----------
    config : the grid.
    scores : (nx, ny, nz, yaw_bins, 2) float32 in [0, 1]; 0 = unreachable. The last axis is
        the finger roll (0: fingers close horizontally, 1: vertically).
    key : the cache key it was built for.
    """

    config: ReachabilityConfig
    scores: np.ndarray
    key: str

    def __post_init__(self) -> None:
        xs, ys, zs = self.config.axes()
        want = (len(xs), len(ys), len(zs), self.config.yaw_bins, 2)
        if self.scores.shape != want:
            raise InvalidInputError(f"scores must have shape {want} (got {self.scores.shape})")
        arr = np.array(self.scores, dtype=np.float32)
        arr.setflags(write=False)
        object.__setattr__(self, "scores", arr)

    def reachable_fraction(self) -> float:
        """Fraction of cells with an IK solution."""
        return float(np.mean(self.scores > 0))

    def lookup(
        self, positions_base: FloatArray, approach_yaw: FloatArray, roll: FloatArray
    ) -> FloatArray:
        """Vectorised scores of (N, 3) positions with (N,) approach headings and (N,) roll bins.

        Positions outside the grid score 0.
        """
        cfg = self.config
        p = np.asarray(positions_base, dtype=np.float64).reshape(-1, 3)
        lo = np.array([cfg.x_range_m[0], cfg.y_range_m[0], cfg.z_range_m[0]])
        idx = np.rint((p - lo) / cfg.resolution_m).astype(np.int64)
        shape = np.array(self.scores.shape[:3])
        inside = np.all((idx >= 0) & (idx < shape), axis=1)
        idx = np.clip(idx, 0, shape - 1)
        yb = np.rint(np.mod(np.asarray(approach_yaw), 2 * np.pi) / (2 * np.pi / cfg.yaw_bins))
        yb = np.mod(yb.astype(np.int64), cfg.yaw_bins)
        rb = np.asarray(roll, dtype=np.int64)
        out = self.scores[idx[:, 0], idx[:, 1], idx[:, 2], yb, rb].astype(np.float64)
        return np.where(inside, out, 0.0)

    def score_poses(self, X_base_gripper: Sequence[Pose]) -> FloatArray:
        """(N,) scores of gripper poses in the base frame."""
        pos, yaw, roll = _pose_features(X_base_gripper)
        return self.lookup(pos, yaw, roll)

    def save(self, path: Path) -> None:
        """Write to ``path`` (.npz)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(
            tmp, scores=self.scores, key=self.key, config=json.dumps(asdict(self.config))
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> ReachabilityMap:
        """Read a map written by ``save``."""
        with np.load(path, allow_pickle=False) as data:
            raw = json.loads(str(data["config"]))
            cfg = ReachabilityConfig(
                x_range_m=(float(raw["x_range_m"][0]), float(raw["x_range_m"][1])),
                y_range_m=(float(raw["y_range_m"][0]), float(raw["y_range_m"][1])),
                z_range_m=(float(raw["z_range_m"][0]), float(raw["z_range_m"][1])),
                resolution_m=float(raw["resolution_m"]),
                yaw_bins=int(raw["yaw_bins"]),
                position_tolerance_m=float(raw["position_tolerance_m"]),
                orientation_tolerance_rad=float(raw["orientation_tolerance_rad"]),
            )
            return cls(cfg, np.array(data["scores"]), str(data["key"]))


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


def _manipulability(robot: Robot, q: FloatArray, eps: float = 1e-4) -> float:
    x0 = robot.forward_kinematics(q)
    cols = []
    for j in range(len(q)):
        dq = np.array(q, dtype=np.float64)
        dq[j] += eps
        x1 = robot.forward_kinematics(dq)
        dpos = (x1.position - x0.position) / eps
        drot = (x1.rotation * x0.rotation.inv()).as_rotvec() / eps
        cols.append(np.concatenate([dpos, drot]))
    jac = np.array(cols).T
    return float(np.sqrt(max(np.linalg.det(jac @ jac.T), 0.0)))


def build_reachability_map(
    robot: Robot, config: ReachabilityConfig | None = None
) -> ReachabilityMap:
    """Compute the map by solving IK at every cell (slow: minutes for the default grid)."""
    cfg = config or ReachabilityConfig()
    xs, ys, zs = cfg.axes()
    manip = np.zeros((len(xs), len(ys), len(zs), cfg.yaw_bins, 2), dtype=np.float32)
    lower, upper = robot.arm_joint_limits()
    q_mid = (np.asarray(lower) + np.asarray(upper)) / 2
    rots = [
        [grasp_orientation(2 * np.pi * b / cfg.yaw_bins, fingers_vertical=bool(r)) for r in (0, 1)]
        for b in range(cfg.yaw_bins)
    ]
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            seed: FloatArray | None = np.asarray(robot.arm_state().positions)
            for k, z in enumerate(zs):
                for b in range(cfg.yaw_bins):
                    for r in (0, 1):
                        target = Pose(np.array([x, y, z]), rots[b][r].as_quat())
                        q = robot.inverse_kinematics(
                            target, q_seed=seed if seed is not None else q_mid
                        )
                        if q is None:
                            continue
                        got = robot.forward_kinematics(q)
                        if not got.isclose(
                            target,
                            atol_m=cfg.position_tolerance_m,
                            atol_rad=cfg.orientation_tolerance_rad,
                        ):
                            continue
                        manip[i, j, k, b, r] = max(_manipulability(robot, np.asarray(q)), 1e-6)
    top = float(manip.max()) if manip.max() > 0 else 1.0
    scores = np.where(manip > 0, 0.25 + 0.75 * manip / top, 0.0).astype(np.float32)
    return ReachabilityMap(cfg, scores, _cache_key(robot, cfg))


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
    footprint_radius_m : the base as a vertical cylinder of this radius ...
    footprint_height_m : ... and this height, checked against the map's boxes.
    clearance_m : extra gap to obstacles and to the swept volume of the moving part.
    min_score : every target must score at least this.
    max_candidates : how many to return, best first.
    """

    max_distance_m: float = 1.2
    step_m: float = 0.05
    yaw_offsets_rad: tuple[float, ...] = tuple(np.deg2rad([-60, -40, -20, 0, 20, 40, 60]).tolist())
    footprint_radius_m: float = 0.33
    footprint_height_m: float = 0.4
    clearance_m: float = 0.05
    min_score: float = 0.01
    max_candidates: int = 10


@dataclass(frozen=True, slots=True, eq=False)
class BaseCandidate:
    """A base pose and its score: the worst target score (all targets must be reachable)."""

    base: BasePose
    score: float
    mean_score: float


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
    pos_w, yaw_w, roll = _pose_features(targets_world)
    centre = pos_w.mean(axis=0)
    r = cfg.max_distance_m
    gx = np.arange(centre[0] - r, centre[0] + r + 1e-9, cfg.step_m)
    gy = np.arange(centre[1] - r, centre[1] + r + 1e-9, cfg.step_m)
    xx, yy = np.meshgrid(gx, gy, indexing="ij")
    cand = np.column_stack([xx.ravel(), yy.ravel()])
    dist = np.linalg.norm(cand - centre[:2], axis=1)
    cand = cand[(dist <= r) & (dist >= 0.2)]
    cand = _free_footprints(cand, world, swept_points_world, cfg)
    if len(cand) == 0:
        return []
    facing = np.arctan2(centre[1] - cand[:, 1], centre[0] - cand[:, 0])
    results: list[tuple[float, float, float, float, float]] = []
    for off in cfg.yaw_offsets_rad:
        yaw_b = facing + off
        c, s = np.cos(yaw_b), np.sin(yaw_b)
        # targets in every candidate's base frame: (C, T, 3)
        dx = pos_w[None, :, 0] - cand[:, None, 0]
        dy = pos_w[None, :, 1] - cand[:, None, 1]
        lx = c[:, None] * dx + s[:, None] * dy
        ly = -s[:, None] * dx + c[:, None] * dy
        lz = np.broadcast_to(pos_w[None, :, 2], lx.shape)
        lyaw = yaw_w[None, :] - yaw_b[:, None]
        n_c, n_t = lx.shape
        sc = rmap.lookup(
            np.stack([lx, ly, lz], axis=-1).reshape(-1, 3),
            lyaw.ravel(),
            np.broadcast_to(roll[None, :], (n_c, n_t)).ravel(),
        ).reshape(n_c, n_t)
        worst = sc.min(axis=1)
        mean = sc.mean(axis=1)
        for k in np.nonzero(worst >= cfg.min_score)[0]:
            results.append(
                (
                    float(worst[k]),
                    float(mean[k]),
                    float(cand[k, 0]),
                    float(cand[k, 1]),
                    float(yaw_b[k]),
                )
            )
    results.sort(key=lambda t: (-t[0], -t[1]))
    return [
        BaseCandidate(BasePose(x, y, yaw), w, m)
        for w, m, x, y, yaw in results[: cfg.max_candidates]
    ]


def _free_footprints(
    cand: FloatArray,
    world: CollisionWorld | None,
    swept: FloatArray | None,
    cfg: BasePlacementConfig,
) -> FloatArray:
    keep = np.ones(len(cand), dtype=bool)
    need = cfg.footprint_radius_m + cfg.clearance_m
    if world is not None:
        for z in np.linspace(0.05, cfg.footprint_height_m, 3):
            pts = np.column_stack([cand, np.full(len(cand), z)])
            for box in world.boxes:
                keep &= box.distance(pts) >= need
            if world.points_world.shape[0]:
                low = world.points_world[world.points_world[:, 2] <= cfg.footprint_height_m + 0.05]
                if len(low):
                    from scipy.spatial import cKDTree

                    d, _ = cKDTree(low[:, :2]).query(cand)
                    keep &= np.asarray(d) >= need
    if swept is not None and len(swept):
        from scipy.spatial import cKDTree

        d, _ = cKDTree(np.asarray(swept)[:, :2]).query(cand)
        keep &= np.asarray(d) >= need
    return cand[keep]
