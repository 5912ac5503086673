"""Shared synthetic scenes for the mapping tests (rendered once per session)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from mapping import SceneLayout, classify_planes, fuse_frames, segment_planes
from tests.mapping.synthetic import Frame, Scene, kitchen, render, scan_poses

SCAN_EYE = np.array([0.9, 0.0, 1.4])


@dataclass
class Scan:
    scene: Scene
    frames: list[Frame]
    points_world: np.ndarray
    layout: SceneLayout


def scan(scene: Scene, seed: int) -> Scan:
    gen = np.random.default_rng(seed)
    frames = [render(scene, X, rng=gen) for X in scan_poses(SCAN_EYE)]
    points = fuse_frames([(f.depth, f.K, f.X_world_camera) for f in frames], voxel_size_m=0.02)
    planes = segment_planes(points, viewpoint_world=SCAN_EYE, rng=np.random.default_rng(seed))
    return Scan(scene, frames, points, classify_planes(planes, viewpoint_world=SCAN_EYE))


@pytest.fixture(scope="session")
def kitchen_scan() -> Scan:
    """A nine-pose head scan of the default kitchen (non-specular handles)."""
    return scan(kitchen(), 7)
