"""The operator page's API against a served simulated kitchen (kitchen2).

Ground truth (object poses, openings) is read only to compute where to click and to check
that nothing moved.
"""

from __future__ import annotations

import time
import urllib.request
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from robot_iface.robot import RGBDFrame
from robot_iface.service._config import ServiceConfig
from robot_iface.service._http import HttpRequest
from robot_iface.service._sparql import ServiceError
from robot_iface.service._web import OperatorWeb

from .helpers import TOKEN, Served, served_kitchen, truth_pixels

pytestmark = [pytest.mark.sim, pytest.mark.net, pytest.mark.slow]

OBJECTS = ("drawer_pots", "door_left_hinged", "door_right_hinged", "drawer_top")


@pytest.fixture(scope="module")
def served() -> Iterator[Served]:
    with served_kitchen("kitchen2") as s:
        yield s


def _snapshot(s: Served) -> dict[str, Any]:
    def read(r: Any) -> dict[str, Any]:
        b = r.base_pose()
        return {
            "arm": np.asarray(r.arm_state().positions).copy(),
            "base": (b.x, b.y, b.yaw),
            "open": [r.world.opening(o) for o in OBJECTS],
        }

    return dict(s.sim(read))


def _unchanged(a: dict[str, Any], b: dict[str, Any]) -> None:
    np.testing.assert_allclose(a["arm"], b["arm"], atol=1e-3)
    np.testing.assert_allclose(a["base"], b["base"], atol=1e-6)
    np.testing.assert_allclose(a["open"], b["open"], atol=1e-4)


def test_page_frame_and_image_are_served(served: Served) -> None:
    with urllib.request.urlopen(served.url + "/", timeout=30) as resp:
        page = resp.read().decode()
        assert resp.headers["Content-Type"].startswith("text/html")
    assert "/web/app.js" in page and "STOP" in page
    for name, ctype in (("app.js", "text/javascript"), ("style.css", "text/css")):
        with urllib.request.urlopen(served.url + "/web/" + name, timeout=30) as resp:
            assert resp.headers["Content-Type"].startswith(ctype)
    served.stand_in_front("drawer_pots", 1.0)
    frame = served.get("/api/frame")
    assert frame["width"] == 640 and frame["height"] == 480
    with urllib.request.urlopen(served.url + frame["image"], timeout=30) as resp:
        png = resp.read()
        assert resp.headers["Content-Type"] == "image/png"
    assert png.startswith(b"\x89PNG")
    # the drawer's front is among the candidates: one of them contains its handle's pixel
    px = truth_pixels(served, frame, "drawer_pots")
    u, v = px["handle"]
    inside = [
        c
        for c in frame["candidates"]
        if min(p[0] for p in c["corners_px"]) <= u <= max(p[0] for p in c["corners_px"])
        and min(p[1] for p in c["corners_px"]) <= v <= max(p[1] for p in c["corners_px"])
    ]
    assert inside, frame["candidates"]
    # the SPARQL endpoints still answer beside the page
    with urllib.request.urlopen(served.url + "/health", timeout=30) as resp:
        assert resp.status == 200


def test_clicks_become_points_through_depth_or_the_front_plane(served: Served) -> None:
    served.stand_in_front("drawer_pots", 1.0)
    frame = served.get("/api/frame")
    px = truth_pixels(served, frame, "drawer_pots")
    status, got = served.post("/api/point", {"frame": frame["frame"], "pixel": px["handle"]})
    assert status == 200 and got["depth"] is True
    assert np.linalg.norm(np.array(got["point"]) - px["handle_world"]) < 0.03
    # a shiny handle returns no depth: the ray meets the front plane behind it
    web = served.web
    real = web.robot
    u, v = px["handle"]

    class Shiny:
        def __getattr__(self, name: str) -> Any:
            return getattr(real, name)

        def capture(self) -> Any:
            f = real.capture()
            depth = np.array(f.depth_m)
            rr, cc = np.mgrid[0 : depth.shape[0], 0 : depth.shape[1]]
            depth[(rr - v) ** 2 + (cc - u) ** 2 <= 8**2] = np.nan
            return RGBDFrame(f.rgb, depth, f.intrinsics, f.X_world_camera, f.stamp_s)

    web.robot = Shiny()
    try:
        shiny = served.get("/api/frame")
    finally:
        web.robot = real
    status, got = served.post("/api/point", {"frame": shiny["frame"], "pixel": px["handle"]})
    assert status == 200, got
    assert got["depth"] is False and got["candidate"] is not None
    # on the front: about the handle's standoff (4 cm) behind the bar
    d = np.linalg.norm(np.array(got["point"]) - px["handle_world"])
    assert 0.02 < d < 0.06


def test_commands_need_a_task_token(served: Served) -> None:
    frame = served.get("/api/frame")
    body = {"frame": frame["frame"], "pixel": [320, 240]}
    assert served.post("/api/point", body, token=None)[0] == 401
    status, got = served.post("/api/point", body, token="not-the-token")
    assert status == 403 and "may not" in got["message"]
    # a service without credentials refuses commands
    web = OperatorWeb(served.service.map, served.robot, ServiceConfig())
    req = HttpRequest("POST", "/api/stop", "", {"authorization": f"Bearer {TOKEN}"}, b"{}")
    with pytest.raises(ServiceError, match="no credential"):
        web.route(req)


def test_bad_input_gives_clear_messages_and_moves_nothing(served: Served) -> None:
    served.stand_in_front("drawer_pots", 1.0)
    frame = served.get("/api/frame")
    fid = frame["frame"]
    px = truth_pixels(served, frame, "drawer_pots")
    before = _snapshot(served)
    teach = {"frame": fid, "corners": px["corners"], "handle": px["handle"], "model": "drawer"}
    # OPEN before anything was taught
    status, got = served.post("/api/operate", {**teach, "action": "open"})
    assert status == 404 and "taught" in got["message"]
    # corner clicks on no candidate
    status, got = served.post("/api/teach", {**teach, "corners": [[5, 5], [40, 30]]})
    assert status == 422 and got["error"] == "no_candidate"
    # no handle click
    status, got = served.post("/api/teach", {**teach, "handle": None})
    assert status == 422 and got["error"] == "no_handle"
    # a handle click beside the handle, on the flat front
    u, v = px["handle"]
    status, got = served.post("/api/teach", {**teach, "handle": [u, v + 25]})
    assert status == 422 and got["error"] == "no_handle" and "surface" in got["message"]
    # a handle click outside the selected door
    status, got = served.post("/api/teach", {**teach, "handle": [u, 5]})
    assert status == 422 and got["error"] in ("handle_outside", "no_depth")
    # no model chosen, an unknown model, a click outside the image, an expired frame
    assert served.post("/api/teach", {**teach, "model": None})[0] == 400
    assert served.post("/api/teach", {**teach, "model": "sliding"})[0] == 400
    assert served.post("/api/teach", {**teach, "handle": [900, 10]})[0] == 400
    status, got = served.post("/api/teach", {**teach, "frame": "f0-gone"})
    assert status == 409 and "refresh" in got["message"]
    # not JSON
    req = urllib.request.Request(
        served.url + "/api/teach",
        b"corners=1",
        {"Authorization": f"Bearer {TOKEN}", "Content-Type": "text/plain"},
        method="POST",
    )
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(req, timeout=30)
    assert info.value.code == 415
    time.sleep(0.2)
    _unchanged(before, _snapshot(served))
    assert served.get("/api/status")["busy"] is False
    assert served.service.map.all_door_features() == []


def test_double_submission_stop_and_unknown_door(served: Served) -> None:
    served.stand_in_front("drawer_pots", 1.0)
    frame = served.get("/api/frame")
    px = truth_pixels(served, frame, "drawer_pots")
    teach = {
        "frame": frame["frame"],
        "corners": px["corners"],
        "handle": px["handle"],
        "model": "drawer",
        "request_id": "r1",
    }
    status, first = served.post("/api/teach", teach)
    assert status == 202, first
    task = first["accepted"]
    # the same request again: the same task, nothing new
    status, again = served.post("/api/teach", teach)
    assert status == 202 and again["duplicate"] is True and again["accepted"] == task
    # another request while it runs: refused
    status, busy = served.post("/api/teach", {**teach, "request_id": "r2"})
    assert status == 409 and "busy" in busy["message"] and "STOP" in busy["message"]
    status, got = served.post("/api/stop", {})
    assert status == 200 and got["stopping"] is True
    view = served.web.wait(120)
    assert view is not None and view.id == task
    assert view.state == "cancelled", view.as_json()
    assert "stopped" in view.message
    assert served.sim(lambda r: r.gripper_width()) > 0.02  # the hand let go
    assert served.opening("drawer_pots") < 0.05
    obj = view.object
    assert obj is not None
    episodes = served.service.map.episodes(obj)
    assert episodes and episodes[-1].outcome == "cancelled"
    # the drawer is taught now (stored before it moved); another door is not known
    served.stand_in_front("door_right_hinged", 1.1)
    frame = served.get("/api/frame")
    px = truth_pixels(served, frame, "door_right_hinged")
    before = _snapshot(served)
    status, got = served.post(
        "/api/operate", {"frame": frame["frame"], "handle": px["handle"], "action": "open"}
    )
    assert status == 404 and got["error"] == "unknown_door", got
    assert "teach it first" in got["message"]
    _unchanged(before, _snapshot(served))
    # teaching the same drawer twice is refused
    served.stand_in_front("drawer_pots", 1.0)
    frame = served.get("/api/frame")
    px = truth_pixels(served, frame, "drawer_pots")
    status, got = served.post(
        "/api/teach",
        {
            "frame": frame["frame"],
            "corners": px["corners"],
            "handle": px["handle"],
            "model": "drawer",
        },
    )
    assert status == 409 and got["error"] == "already_known", got


def test_a_wrong_model_stops_safely_without_forcing_the_door(served: Served) -> None:
    """A right-hinged door taught as left-hinged: the robot never pulls it open."""
    served.stand_in_front("door_right_hinged", 1.1)
    frame = served.get("/api/frame")
    px = truth_pixels(served, frame, "door_right_hinged")
    status, got = served.post(
        "/api/teach",
        {
            "frame": frame["frame"],
            "corners": px["corners"],
            "handle": px["handle"],
            "model": "left_hinge",
        },
    )
    assert status == 202, got
    view = served.web.wait(300)
    assert view is not None and view.state == "failed", view.as_json()
    assert view.failure_mode is not None and view.message.startswith("teach")
    assert abs(served.opening("door_right_hinged")) < 0.05
    assert served.sim(lambda r: r.gripper_width()) > 0.02  # safe state: the hand is open
