"""RGB-D camera model: Kinect-like intrinsics, rendering, and the depth sensor's flaws.

Depth is rendered exactly, then spoiled the way a structured-light sensor spoils it:
Gaussian noise with a standard deviation growing with distance squared (Nguyen et al.
2012: ``0.0012 + 0.0019 (z - 0.4)^2`` m), disparity quantisation (1/8 pixel at a 7.5 cm
baseline and 580 px focal length), no return nearer than 0.5 m or beyond 4 m, none on
specular (shiny) surfaces, and none at depth discontinuities.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np
import numpy.typing as npt
import pybullet as p

from articulation import FloatArray, Pose
from robot_iface.robot import CameraIntrinsics

#: Full and fast camera modes.
KINECT_VGA = CameraIntrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)
KINECT_QVGA = CameraIntrinsics(width=320, height=240, fx=262.5, fy=262.5, cx=159.5, cy=119.5)

#: Rendering clip planes, metres (the sensor's range is applied afterwards).
NEAR_M, FAR_M = 0.05, 12.0
#: Structured-light model constants.
BASELINE_M, IR_FOCAL_PX, DISPARITY_STEP_PX = 0.075, 580.0, 0.125
#: A depth jump larger than this fraction of the depth (or 3 cm) to a neighbour is an edge.
EDGE_RELATIVE, EDGE_ABSOLUTE_M = 0.04, 0.03

#: Optical frame (x right, y down, z forward) in a link frame (x forward, y left, z up).
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
# OpenGL camera frame (x right, y up, looking along -z) in the optical frame.
_R_OPTICAL_GL = np.diag([1.0, -1.0, -1.0])


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (the EGL plugin prints its GL vendor there)."""
    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        _flush_c_stdio()
        os.dup2(saved, fd)
        os.close(saved)


def _flush_c_stdio() -> None:
    # C code buffers its prints; flush them into /dev/null before stdout comes back.
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).fflush(None)


def enable_renderer(client: int, renderer: str) -> str:
    """Load the EGL plugin if asked (``"egl"``) or if present (``"auto"``).

    Returns
    -------
    ``"egl"`` or ``"tiny"``: the renderer that ``render`` will use.
    """
    if renderer == "tiny":
        return "tiny"
    spec = importlib.util.find_spec("eglRenderer")
    if spec is not None and spec.origin:
        with quiet_stdout():
            plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client)
        if plugin >= 0:
            return "egl"
    if renderer == "egl":
        from articulation.errors import RobotLinkError

        raise RobotLinkError("the EGL renderer plugin is not available on this machine")
    return "tiny"


def projection_matrix(k: CameraIntrinsics) -> list[float]:
    """OpenGL projection (column-major) that reproduces the pinhole model ``k`` exactly."""
    w, h = k.width, k.height
    P = np.zeros((4, 4))
    P[0, 0] = 2 * k.fx / w
    P[0, 2] = 1 - (2 * k.cx + 1) / w
    P[1, 1] = 2 * k.fy / h
    P[1, 2] = (2 * k.cy + 1) / h - 1
    P[2, 2] = -(FAR_M + NEAR_M) / (FAR_M - NEAR_M)
    P[2, 3] = -2 * FAR_M * NEAR_M / (FAR_M - NEAR_M)
    P[3, 2] = -1.0
    return [float(v) for v in P.T.reshape(-1)]


def view_matrix(X_world_camera: Pose) -> list[float]:
    """OpenGL view matrix (column-major) of the optical frame ``X_world_camera``."""
    m = np.eye(4)
    m[:3, :3] = X_world_camera.rotation_matrix() @ _R_OPTICAL_GL
    m[:3, 3] = X_world_camera.position
    return [float(v) for v in np.linalg.inv(m).T.reshape(-1)]


def render(
    client: int, k: CameraIntrinsics, X_world_camera: Pose, renderer: str
) -> tuple[npt.NDArray[np.uint8], FloatArray, npt.NDArray[np.int32]]:
    """Render RGB (H, W, 3) uint8, exact depth (H, W) metres, segmentation (H, W) int32."""
    flags = p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
    # The EGL plugin prints its GL vendor to stdout whenever it (re)creates its context;
    # keep that out of the program's output (stdout only, for the duration of the call).
    with quiet_stdout() if renderer == "egl" else contextlib.nullcontext():
        out: Any = p.getCameraImage(
            k.width,
            k.height,
            viewMatrix=view_matrix(X_world_camera),
            projectionMatrix=projection_matrix(k),
            renderer=p.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else p.ER_TINY_RENDERER,
            flags=flags,
            shadow=0,
            lightDirection=[0.4, -0.6, 2.0],
            physicsClientId=client,
        )
    rgba = np.reshape(np.asarray(out[2], dtype=np.uint8), (k.height, k.width, 4))
    zbuf = np.reshape(np.asarray(out[3], dtype=np.float64), (k.height, k.width))
    seg = np.reshape(np.asarray(out[4], dtype=np.int64), (k.height, k.width)).astype(np.int32)
    depth = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * zbuf)
    depth[zbuf >= 1.0] = np.inf
    return np.ascontiguousarray(rgba[:, :, :3]), depth, seg


def depth_edges(depth: FloatArray) -> npt.NDArray[np.bool_]:
    """Pixels with a neighbour (8-connected) more than the edge threshold away in depth."""
    z = np.where(np.isfinite(depth), depth, FAR_M * 2)
    thresh = np.maximum(EDGE_ABSOLUTE_M, EDGE_RELATIVE * z)
    edge = np.zeros(z.shape, dtype=bool)
    # Each neighbour pair once (right, down, two diagonals); an edge marks both pixels
    # whose own threshold it exceeds.
    for a, b in (
        ((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
        ((slice(0, -1), slice(None)), (slice(1, None), slice(None))),
        ((slice(0, -1), slice(0, -1)), (slice(1, None), slice(1, None))),
        ((slice(0, -1), slice(1, None)), (slice(1, None), slice(0, -1))),
    ):
        jump = np.abs(z[a] - z[b])
        edge[a] |= jump > thresh[a]
        edge[b] |= jump > thresh[b]
    return edge


def spoil_depth(
    depth: FloatArray,
    invalid: npt.NDArray[np.bool_],
    k: CameraIntrinsics,
    rng: np.random.Generator,
) -> npt.NDArray[np.float32]:
    """Apply the sensor model to exact depth; ``invalid`` marks specular pixels."""
    sigma = 0.0012 + 0.0019 * np.square(np.clip(depth, 0.0, FAR_M) - 0.4)
    noisy = depth + sigma * rng.standard_normal(depth.shape)
    disparity = BASELINE_M * IR_FOCAL_PX / np.maximum(noisy, 1e-3)
    disparity = np.maximum(np.round(disparity / DISPARITY_STEP_PX), 1.0) * DISPARITY_STEP_PX
    out = BASELINE_M * IR_FOCAL_PX / disparity
    bad = invalid | depth_edges(depth) | ~np.isfinite(depth)
    bad |= (depth < k.min_depth_m) | (depth > k.max_depth_m)
    out[bad] = np.nan
    return out.astype(np.float32)
