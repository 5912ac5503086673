"""The RGB-D camera: intrinsics, range limits, specular holes, agreement with ray casts."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.sim._urdf import HANDLE_LINK

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def robot() -> Iterator[SimRobot]:
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny")) as r:
        r.reset_base(BasePose(1.5, 1.75, np.pi / 2))
        r.point_head(np.array([1.5, 2.8, 0.7]))
        yield r


def _handle_mask(robot: SimRobot, seg: np.ndarray, object_id: str) -> np.ndarray:
    body = robot.world.bodies[object_id]
    return ((seg & 0xFFFFFF) == body) & ((seg >> 24) - 1 == HANDLE_LINK) & (seg >= 0)


def test_frame_shapes_intrinsics_and_range(robot: SimRobot) -> None:
    for low_res, (w, h) in ((False, (640, 480)), (True, (320, 240))):
        frame = robot.capture(low_res=low_res)
        assert frame.rgb.shape == (h, w, 3) and frame.depth_m.shape == (h, w)
        assert frame.intrinsics.width == w
        valid = frame.depth_m[np.isfinite(frame.depth_m)]
        assert valid.size > 0.3 * w * h
        assert valid.min() >= 0.5 and valid.max() <= 4.0
    assert robot.renderer in ("egl", "tiny")


def test_specular_handle_is_missing_in_depth_but_present_in_rgb(robot: SimRobot) -> None:
    frame, _exact, seg = robot.render()
    shiny = _handle_mask(robot, seg, "kitchen1/dishwasher")
    matte = _handle_mask(robot, seg, "kitchen1/cabinet_door_middle")
    assert shiny.sum() > 200 and matte.sum() > 100
    assert np.all(np.isnan(frame.depth_m[shiny]))
    assert np.isfinite(frame.depth_m[matte]).mean() > 0.3
    # In colour the shiny bar stands out from the dishwasher front right around it.
    front = ((seg & 0xFFFFFF) == robot.world.bodies["kitchen1/dishwasher"]) & ~shiny
    contrast = frame.rgb[shiny].astype(float).mean(0) - frame.rgb[front].astype(float).mean(0)
    assert np.abs(contrast).max() > 25.0


def test_point_cloud_matches_ray_casts(robot: SimRobot) -> None:
    frame = robot.capture()
    k = frame.intrinsics
    pts = frame.points_camera()
    X = frame.X_world_camera
    pixels = [(u, v) for u in range(5, k.width, 23) for v in range(5, k.height, 19)]
    rays = np.array([[(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0] for u, v in pixels])
    ends = X.transform_points(rays * 6.0)
    hits = p.rayTestBatch(
        [X.position.tolist()] * len(pixels), ends.tolist(), physicsClientId=robot.world.client
    )
    checked = 0
    for (u, v), hit in zip(pixels, hits, strict=True):
        z = frame.depth_m[v, u]
        if hit[0] < 0 or not np.isfinite(z):
            continue
        p_world = X.transform_points([pts[v, u]])[0]
        sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
        quantum = z * z * 0.125 / (0.075 * 580.0)
        assert np.linalg.norm(p_world - np.array(hit[3])) < 5 * sigma + quantum + 2e-3
        checked += 1
    assert checked > 300
    cloud_world = frame.point_cloud()
    cloud_base = frame.point_cloud(robot.base_pose().as_pose().inverse())
    assert cloud_world.shape == cloud_base.shape and cloud_world.shape[0] > 1000
    back = robot.base_pose().as_pose().transform_points(cloud_base)
    assert np.allclose(back, cloud_world, atol=1e-9)


def test_renderer_falls_back_cleanly_without_the_egl_plugin(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import importlib.util

    from articulation.errors import RobotLinkError
    from robot_iface.sim import _camera

    client = p.connect(p.DIRECT)
    try:
        assert _camera.enable_renderer(client, "tiny") == "tiny"
        real = importlib.util.find_spec
        monkeypatch.setattr(
            importlib.util,
            "find_spec",
            lambda name, *a: None if name == "eglRenderer" else real(name, *a),
        )
        assert _camera.enable_renderer(client, "auto") == "tiny"
        with pytest.raises(RobotLinkError, match="EGL renderer plugin is not available"):
            _camera.enable_renderer(client, "egl")
    finally:
        p.disconnect(physicsClientId=client)
