"""Perception: from depth images and point clouds to map facts.

Planes (floor, walls, ceiling, furniture fronts), handles (geometric and specular
detectors), door candidates and door features for recall, reconstruction of a moving part
and opening-state estimation. Inputs and outputs are plain values (numpy arrays,
``articulation.Pose``, frozen dataclasses). The only package that imports open3d (lazily,
through ``mapping._o3d``); it never imports robot_iface, knowledge, pybullet, zenoh or rerun.
"""

from mapping._cloud import (
    depth_to_points_camera,
    depth_to_points_world,
    estimate_normals,
    fuse_frames,
    voxel_filter,
)
from mapping._doors import (
    DoorCandidate,
    DoorFeatures,
    DoorRecall,
    bilateral_filter_depth,
    detect_door_candidates,
    door_features,
    door_similarity,
    pixel_to_point,
    recall,
)
from mapping._fronts import split_front, split_fronts
from mapping._handles import (
    HandleDetection,
    classify_handle_kind,
    closest_to,
    detect_handles,
    detect_handles_geometric,
    detect_handles_specular,
)
from mapping._planes import (
    FrontPlane,
    SceneLayout,
    ScenePlane,
    classify_planes,
    scan_layout,
    segment_planes,
)
from mapping._reconstruct import (
    LinkBox,
    LinkSphere,
    OpeningEstimate,
    PartFiles,
    ReconstructedPart,
    Reconstruction,
    SelfFilter,
    classify_static_moving,
    estimate_opening,
    link_shape_filter,
    load_part,
    mesh_part,
    points_checksum,
    reconstruct_part,
    save_part,
)
from mapping._recorder import PartRecorder

__all__ = [
    "DoorCandidate",
    "DoorFeatures",
    "DoorRecall",
    "FrontPlane",
    "HandleDetection",
    "LinkBox",
    "LinkSphere",
    "OpeningEstimate",
    "PartFiles",
    "PartRecorder",
    "ReconstructedPart",
    "Reconstruction",
    "SceneLayout",
    "ScenePlane",
    "SelfFilter",
    "bilateral_filter_depth",
    "classify_handle_kind",
    "classify_planes",
    "classify_static_moving",
    "closest_to",
    "depth_to_points_camera",
    "depth_to_points_world",
    "detect_door_candidates",
    "detect_handles",
    "detect_handles_geometric",
    "detect_handles_specular",
    "door_features",
    "door_similarity",
    "estimate_normals",
    "estimate_opening",
    "fuse_frames",
    "link_shape_filter",
    "load_part",
    "mesh_part",
    "pixel_to_point",
    "points_checksum",
    "recall",
    "reconstruct_part",
    "save_part",
    "scan_layout",
    "segment_planes",
    "split_front",
    "split_fronts",
    "voxel_filter",
]
