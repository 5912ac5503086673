"""Reconstruction of the moving part, scored per object kind in the simulated kitchens.

The simulator moves the part along its joint (evaluation side: ``SimWorld.set_opening``)
while the robot's head camera records one frame per step; the gripper pose of each step
is the true handle pose, as forward kinematics gives it while the hand holds the handle.
``mapping.PartRecorder`` records the clouds and reconstructs the part exactly as in a
re-opening. The simulator's segmentation (the object's moving and handle links) gives the
true visible part for the score; the reconstruction never sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

import mapping
from articulation import FloatArray
from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.sim._urdf import HANDLE_LINK, MOVING_LINK

__all__ = ["ReconstructionScore", "score_part", "score_reconstruction"]


@dataclass(frozen=True, slots=True, eq=False)
class ReconstructionScore:
    """Precision and recall of one reconstructed part.

    Attributes
    ----------
    object_id : the simulated object (``kitchen/name``).  kind : its kind in the spec.
    precision : fraction of the part's points within ``tol_m`` of the true visible part.
    recall : fraction of the true visible part's surface (``voxel_m`` voxels) within
        ``cover_m`` of a part point.
    n_points : the part's point count.  n_clouds : clouds recorded.
    """

    object_id: str
    kind: str
    precision: float
    recall: float
    n_points: int
    n_clouds: int


def score_part(
    part_points: FloatArray,
    truth_points: FloatArray,
    *,
    tol_m: float = 0.015,
    voxel_m: float = 0.015,
    cover_m: float = 0.02,
) -> tuple[float, float]:
    """(precision, recall) of reconstructed points against the true visible part's points.

    Both (N, 3) in one frame, metres. Precision: part points within ``tol_m`` of a true
    point. Recall: true points voxel filtered at ``voxel_m`` within ``cover_m`` of a part
    point. The metric of ``tests/mapping/test_reconstruct.py``.
    """
    part = np.asarray(part_points, dtype=np.float64).reshape(-1, 3)
    truth = np.asarray(truth_points, dtype=np.float64).reshape(-1, 3)
    if len(part) == 0 or len(truth) == 0:
        return 0.0, 0.0
    d, _ = cKDTree(truth).query(part, k=1)
    surface = mapping.voxel_filter(truth, voxel_m)
    d2, _ = cKDTree(part).query(surface, k=1)
    return float(np.mean(d < tol_m)), float(np.mean(d2 < cover_m))


def score_reconstruction(
    kitchen: str,
    name: str,
    *,
    q_max: float,
    steps: int = 12,
    distance_m: float = 1.4,
    side_m: float = 0.0,
    look_at_m: float = 0.0,
    seed: int = 0,
) -> ReconstructionScore:
    """Reconstruct one object's moving part from ``steps`` frames and score it.

    The base stands ``distance_m`` in front of the closed front and ``side_m`` to its
    right (seen from the front) facing it; the head looks at the point ``look_at_m`` out
    of the front's centre (so that an opened leaf stays in view). The part moves from 0 to
    ``q_max`` (metres or radians) in ``steps`` steps; every step is recorded.
    """
    object_id = f"{kitchen}/{name}"
    with SimRobot(SimConfig(kitchen=kitchen, seed=seed)) as r:
        spec = next(o for o in r.world.kitchen.objects if o.name == name)
        X = spec.X_world_object()
        R = X.rotation_matrix()
        base = X.position + distance_m * R[:, 0] + side_m * R[:, 1]
        yaw = float(np.arctan2(-R[1, 0], -R[0, 0]))
        r.reset_base(BasePose(float(base[0]), float(base[1]), yaw))
        r.point_head(X.position + look_at_m * R[:, 0])
        body = r.world.bodies[object_id]
        recorder = mapping.PartRecorder(every=1, max_clouds=steps)
        truth = []
        for q in np.linspace(0.0, q_max, steps):
            r.world.set_opening(object_id, float(q))
            frame, _, seg = r.render()
            X_world_gripper = r.world.handle_pose(object_id)
            K = frame.intrinsics.matrix()
            recorder.record(frame.depth_m, K, frame.X_world_camera, X_world_gripper)
            link = (seg >> 24) - 1
            on_part = ((seg & ((1 << 24) - 1)) == body) & np.isin(link, (MOVING_LINK, HANDLE_LINK))
            depth = np.where(on_part & (seg >= 0), frame.depth_m, np.nan)
            pts = mapping.depth_to_points_world(
                depth, K, frame.X_world_camera, max_depth_m=recorder.max_depth_m
            )
            truth.append(X_world_gripper.inverse().transform_points(pts))
        r.world.set_opening(object_id, 0.0)
    result = recorder.reconstruct()
    precision, recall = score_part(result.part.points_object, np.concatenate(truth))
    return ReconstructionScore(
        object_id,
        spec.kind,
        precision,
        recall,
        result.part.point_count,
        recorder.n_clouds,
    )
