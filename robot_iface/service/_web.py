"""The operator page: teach a door once by clicks on the camera image, repeat it by one click.

``OperatorWeb`` is a route for ``SparqlHttpServer.mount``. It serves the static page
(``robot_iface/service/web/``) at ``/`` and a small JSON API under ``/api/``:

- ``GET /api/frame``: capture a frame, detect door candidates, project the known doors;
  ``GET /api/frame/ID.png``: that frame's colour image.
- ``POST /api/point``: a click -> a 3D point (depth, or the front plane behind a pixel
  without depth).
- ``POST /api/select``: two diagonal corner clicks -> the door candidate they mean.
- ``POST /api/teach``: corners + handle click + model -> the taught object stored in the map
  (source ``taught``) and opened along that model.
- ``POST /api/operate``: handle click + ``open``/``close`` -> recall by door features,
  operate.
- ``POST /api/look``: point the head at a clicked pixel.
- ``GET /api/status``: the current / last task; ``POST /api/stop``: cancel it safely.

Commands (every POST) need ``Authorization: Bearer TOKEN`` naming a credential with the
``task`` scope; a service without such a credential refuses them. Every command is
validated before anything moves; one task runs at a time. See docs/operator.md.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import struct
import threading
import time
import uuid
import zlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import resources
from typing import Any

import numpy as np
import numpy.typing as npt

from articulation import Pose
from articulation.errors import ArtimapError, InvalidInputError, NotFoundError
from knowledge import DATA, EpisodeRecord, SemanticMap
from robot_iface.service._config import ServiceConfig
from robot_iface.service._http import HttpRequest, HttpResponse
from robot_iface.service._sparql import ServiceError

__all__ = [
    "FAILURE_WORDS",
    "OperatorWeb",
    "TaskView",
    "mount_operator",
    "png_bytes",
    "project_points",
    "select_candidate",
]

#: Plain words for each failure mode, shown on the page.
FAILURE_WORDS = {
    "handle_not_found": "the hand found no handle where it was expected",
    "grasp_failed": "the gripper could not close on the handle",
    "slipped_at_start": "the handle slipped out of the hand before it moved",
    "slipped_during_motion": "the handle slipped out of the hand while moving",
    "too_heavy_at_start": "it did not move: too heavy, locked or the wrong model",
    "too_heavy_during_motion": "it stopped moving against a large force (end stop or wrong model)",
    "locked": "it is locked",
    "blocked": "the robot was blocked",
    "workspace_limit": "the arm cannot reach further from where the robot stands",
    "ik_failure": "the arm found no way to reach the handle or to follow the model",
    "timeout": "it took too long",
    "not_pushable": "it cannot be pushed",
    "contact_lost": "the hand lost contact",
    "robot_fault": "the robot reported a fault (a joint stopped following); the arm was held",
}

_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".svg": "image/svg+xml",
}
_STATIC = ("index.html", "app.js", "style.css")
#: Frames kept for clicks that refer to them.
_KEEP_FRAMES = 6
#: A click within this distance (metres) of the front plane is on the surface, not a handle.
MIN_HANDLE_STANDOFF_M = 0.012
#: Nominal standoff of a handle whose pixels have no depth (shiny), metres.
SPECULAR_STANDOFF_M = 0.03
#: A clicked handle point this close to a known handle's path (metres) shows where the part
#: is now; when that is more than ``SEEN_MOVED_M`` from where the map left the handle, the
#: task starts from the configuration seen.
SEEN_ON_PATH_M = 0.04
SEEN_MOVED_M = 0.05
#: Handle clicks farther than this from the door plane do not belong to it, metres.
MAX_HANDLE_STANDOFF_M = 0.12


# images ------------------------------------------------------------------------------------------


def png_bytes(rgb: npt.ArrayLike) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes (8-bit RGB, no dependencies but zlib)."""
    img = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8))
    if img.ndim != 3 or img.shape[2] != 3:
        raise InvalidInputError(f"rgb must have shape (H, W, 3) (got {img.shape})")
    h, w, _ = img.shape
    raw = np.zeros((h, 1 + 3 * w), dtype=np.uint8)
    raw[:, 1:] = img.reshape(h, 3 * w)

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
        + chunk(b"IEND", b"")
    )


def project_points(points_world: npt.ArrayLike, K: npt.ArrayLike, X_world_camera: Pose) -> Any:
    """(N, 2) pixel (u, v) of world points, NaN for points behind the camera (z < 5 cm)."""
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    k = np.asarray(K, dtype=np.float64)
    cam = X_world_camera.inverse().transform_points(pts)
    out = np.full((len(pts), 2), np.nan)
    ok = cam[:, 2] > 0.05
    out[ok, 0] = k[0, 0] * cam[ok, 0] / cam[ok, 2] + k[0, 2]
    out[ok, 1] = k[1, 1] * cam[ok, 1] / cam[ok, 2] + k[1, 2]
    return out


def select_candidate(
    candidates: Sequence[Any], a: Sequence[float], b: Sequence[float], *, min_tol_px: float = 25.0
) -> tuple[int, float]:
    """The candidate whose diagonal two clicks ``a``, ``b`` (u, v) mark, and the worst
    corner distance in pixels.

    Either diagonal, in either order. A click may miss its corner by ``min_tol_px`` or a
    quarter of the candidate's diagonal, whichever is larger.

    Raises
    ------
    ServiceError
        ``no_candidate`` (422) if no candidate's diagonal matches.
    """
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    best: tuple[int, float] | None = None
    nearest = math.inf
    for i, c in enumerate(candidates):
        px = np.asarray(c.corners_px, dtype=np.float64)
        diag = float(np.linalg.norm(px[2] - px[0]))
        tol = max(min_tol_px, 0.25 * diag)
        for j, k in ((0, 2), (2, 0), (1, 3), (3, 1)):
            err = max(float(np.linalg.norm(pa - px[j])), float(np.linalg.norm(pb - px[k])))
            nearest = min(nearest, err)
            if err <= tol and (best is None or err < best[1]):
                best = (i, err)
    if best is None:
        near = "" if not candidates else f" (the nearest is {nearest:.0f} px off)"
        raise ServiceError(
            "no_candidate",
            f"the two corner clicks are not the diagonal of any detected door{near}: click two "
            "opposite corners of one of the drawn rectangles",
            status=422,
        )
    return best


# tasks -------------------------------------------------------------------------------------------


class _StopRequestedError(Exception):
    """Raised inside the robot's calls when STOP was pressed."""


class _Stoppable:
    """The robot as a task sees it: every call first checks for a stop request."""

    def __init__(self, robot: Any, stop: threading.Event) -> None:
        object.__setattr__(self, "_robot", robot)
        object.__setattr__(self, "_stop", stop)

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._robot, name)
        if not callable(value):
            return value
        stop = self._stop

        def call(*args: Any, **kwargs: Any) -> Any:
            if stop.is_set():
                raise _StopRequestedError
            return value(*args, **kwargs)

        return call


@dataclass(slots=True, eq=False)
class TaskView:
    """A task of the operator page, as ``GET /api/status`` shows it."""

    id: str
    action: str
    object: str | None
    state: str = "running"
    message: str = ""
    failure_mode: str | None = None
    progress: float | None = None
    opening: float | None = None
    started: float = field(default_factory=time.time)
    ended: float | None = None
    shape_px: list[list[float]] | None = None

    def as_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "action": self.action,
            "object": self.object,
            "state": self.state,
            "message": self.message,
            "failure_mode": self.failure_mode,
            "progress": self.progress,
            "opening": self.opening,
            "started": self.started,
            "ended": self.ended,
            "shape_px": self.shape_px,
        }


@dataclass(frozen=True, slots=True, eq=False)
class _Frame:
    id: str
    frame: Any  # RGBDFrame
    candidates: tuple[Any, ...]
    png: bytes


def _json(status: int, data: Any) -> HttpResponse:
    return HttpResponse(
        status,
        json.dumps(data).encode("utf-8"),
        "application/json",
        {"Cache-Control": "no-store"},
    )


def _pose_json(pose: Pose) -> dict[str, list[float]]:
    return {
        "position": [float(v) for v in pose.position],
        "quaternion": [float(v) for v in pose.quaternion],
    }


def _pixel(data: dict[str, Any], key: str) -> tuple[float, float]:
    value = data.get(key)
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)
    ):
        raise ServiceError(
            "bad_request", f'"{key}" must be a pixel [u, v] of two numbers (got {value!r})'
        )
    return float(value[0]), float(value[1])


class OperatorWeb:
    """The operator page's backend over a map and a robot; mount ``route`` on the HTTP server.

    Parameters
    ----------
    smap : the served map (taught objects are written here).
    robot : a ``Robot`` whose calls may come from any thread (e.g. ``RobotThread``).
    config : credentials; commands need a bearer token with the ``task`` scope.
    kitchen : IRI of the kitchen taught objects are put in.
    task_config : ``robot_iface.tasks.TaskConfig`` for the tasks (default: theirs).
    """

    def __init__(
        self,
        smap: SemanticMap,
        robot: Any,
        config: ServiceConfig,
        *,
        kitchen: str | None = None,
        task_config: Any = None,
    ) -> None:
        self.map = smap
        self.robot = robot
        self.config = config
        self.kitchen = kitchen or str(DATA["operator_kitchen"])
        self.task_config = task_config
        self._frames: OrderedDict[str, _Frame] = OrderedDict()
        self._frame_ids = itertools.count(1)
        self._capture_lock = threading.Lock()
        self._lock = threading.Lock()
        self._task: TaskView | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._requests: dict[str, str] = {}
        self._head_target: np.ndarray[Any, Any] | None = None

    # routing -------------------------------------------------------------------------------
    def route(self, request: HttpRequest) -> HttpResponse | None:
        """Answer the page's paths; ``None`` for any other path."""
        path = request.path
        if path in ("/", "/index.html") or path.startswith("/web/"):
            if request.method not in ("GET", "HEAD"):
                raise ServiceError("method_not_allowed", "the page is read with GET", status=405)
            return self._static("index.html" if path in ("/", "/index.html") else path[5:])
        if not path.startswith("/api/"):
            return None
        name = path[5:]
        gets: dict[str, Callable[[HttpRequest], HttpResponse]] = {
            "frame": lambda _r: _json(200, self.capture()),
            "status": lambda _r: _json(200, self.status()),
        }
        posts: dict[str, Callable[[dict[str, Any]], HttpResponse]] = {
            "point": lambda d: _json(200, self.point(d)),
            "select": lambda d: _json(200, self.select(d)),
            "teach": lambda d: _json(202, self.teach(d)),
            "operate": lambda d: _json(202, self.operate(d)),
            "look": lambda d: _json(200, self.look(d)),
            "stop": lambda _d: _json(200, self.stop()),
        }
        if name.startswith("frame/") and name.endswith(".png"):
            if request.method not in ("GET", "HEAD"):
                raise ServiceError("method_not_allowed", "images are read with GET", status=405)
            fid = name[len("frame/") : -len(".png")]
            got = self._frames.get(fid)
            if got is None:
                raise ServiceError("not_found", f"no frame {fid!r} (frames expire)", status=404)
            return HttpResponse(200, got.png, "image/png", {"Cache-Control": "no-store"})
        if name in gets:
            if request.method not in ("GET", "HEAD"):
                raise ServiceError(
                    "method_not_allowed", f"/api/{name} is read with GET", status=405
                )
            return gets[name](request)
        if name in posts:
            if request.method != "POST":
                raise ServiceError(
                    "method_not_allowed", f"/api/{name} is a command: POST it", status=405
                )
            self._authorise(request)
            return posts[name](self._body(request))
        raise ServiceError("not_found", f"no operator resource {path!r}", status=404)

    def _static(self, name: str) -> HttpResponse:
        if name not in _STATIC:
            raise ServiceError("not_found", f"no page resource {name!r}", status=404)
        body = resources.files("robot_iface.service").joinpath("web", name).read_bytes()
        ext = name[name.rfind(".") :]
        return HttpResponse(200, body, _CONTENT_TYPES[ext], {"Cache-Control": "no-cache"})

    def _authorise(self, request: HttpRequest) -> None:
        if not any("task" in c.scopes for c in self.config.credentials):
            raise ServiceError(
                "forbidden",
                "robot commands are refused: the service has no credential with the 'task' "
                "scope (add one to the service config)",
                status=403,
            )
        scheme, _, token = request.header("Authorization").partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise ServiceError(
                "unauthorised",
                "robot commands need 'Authorization: Bearer TOKEN' (enter the token on the page)",
                status=401,
            )
        if self.config.authorise(token.strip(), "task") is None:
            raise ServiceError("forbidden", "this token may not command the robot", status=403)

    @staticmethod
    def _body(request: HttpRequest) -> dict[str, Any]:
        if not request.body:
            return {}
        media = request.header("Content-Type").split(";")[0].strip().lower()
        if media != "application/json":
            raise ServiceError(
                "unsupported_media_type",
                f"commands are JSON (Content-Type: application/json; got {media or 'none'!r})",
                status=415,
            )
        try:
            data = json.loads(request.body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise ServiceError("bad_request", f"the body is not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ServiceError("bad_request", "the body must be a JSON object")
        return data

    # frames ---------------------------------------------------------------------------------
    def capture(self) -> dict[str, Any]:
        """Take a frame, detect door candidates, project the known doors (JSON-ready)."""
        from mapping import detect_door_candidates

        with self._capture_lock:
            frame = self.robot.capture()
            K = frame.intrinsics.matrix()
            try:
                cands = tuple(
                    detect_door_candidates(frame.depth_m, frame.rgb, K, frame.X_world_camera)
                )
            except ArtimapError:
                cands = ()
            fid = f"f{next(self._frame_ids)}-{uuid.uuid4().hex[:6]}"
            self._frames[fid] = _Frame(fid, frame, cands, png_bytes(frame.rgb))
            while len(self._frames) > _KEEP_FRAMES:
                self._frames.popitem(last=False)
        return {
            "frame": fid,
            "image": f"/api/frame/{fid}.png",
            "width": int(frame.intrinsics.width),
            "height": int(frame.intrinsics.height),
            "camera": {"K": K.tolist(), "X_world_camera": _pose_json(frame.X_world_camera)},
            "candidates": [
                {
                    "id": i,
                    "corners_px": np.asarray(c.corners_px).tolist(),
                    "width_m": float(c.width_m),
                    "height_m": float(c.height_m),
                    "score": float(c.score),
                }
                for i, c in enumerate(cands)
            ],
            "known": self._known(K, frame.X_world_camera),
        }

    def _known(self, K: Any, X_world_camera: Pose) -> list[dict[str, Any]]:
        """The remembered fronts of doors the map can recall (they have door features)."""
        out = []
        for feats in self.map.all_door_features():
            try:
                rec = self.map.get_object(feats.object)
            except NotFoundError:
                continue
            if rec.pose is None or rec.size is None:
                continue
            px = project_points(_front_corners(rec.pose, rec.size), K, X_world_camera)
            if not np.isfinite(px).all():
                continue
            model = self.map.current_model(rec.iri)
            out.append(
                {
                    "object": rec.iri,
                    "label": rec.label or rec.iri.rsplit("/", 1)[-1],
                    "kind": rec.kind,
                    "model": None if model is None else model.kind,
                    "source": None if model is None else model.source,
                    "corners_px": px.tolist(),
                }
            )
        return out

    def _frame(self, data: dict[str, Any]) -> _Frame:
        fid = data.get("frame")
        if not isinstance(fid, str):
            raise ServiceError("bad_request", '"frame" must name the frame clicked on')
        got = self._frames.get(fid)
        if got is None:
            raise ServiceError(
                "stale_frame",
                f"the frame {fid!r} is no longer kept: refresh the image and click again",
                status=409,
            )
        return got

    def _click_point(
        self, fr: _Frame, u: float, v: float, plane: Any = None
    ) -> tuple[np.ndarray[Any, Any], bool]:
        """The 3D point of a click and whether the pixel had depth."""
        from mapping import pixel_to_point

        f = fr.frame
        w, h = f.intrinsics.width, f.intrinsics.height
        if not (0 <= u <= w - 1 and 0 <= v <= h - 1):
            raise ServiceError(
                "bad_request", f"the click ({u:.0f}, {v:.0f}) lies outside the {w} x {h} image"
            )
        has_depth = bool(np.isfinite(f.depth_m[round(v), round(u)]))
        try:
            p = pixel_to_point(
                u, v, f.depth_m, f.intrinsics.matrix(), f.X_world_camera, fallback_plane=plane
            )
        except NotFoundError:
            raise ServiceError(
                "no_depth",
                "the clicked pixel has no depth and no door plane lies behind it: click on a "
                "door or drawer",
                status=422,
            ) from None
        return np.asarray(p, dtype=np.float64), has_depth

    def _handle_point(self, fr: _Frame, cand: Any, u: float, v: float) -> tuple[Any, bool]:
        """The handle point of a click on ``cand``: validated to stand out of its front."""
        p, has_depth = self._click_point(fr, u, v, cand.plane)
        if not has_depth:
            # a shiny handle: the ray meets the front; the handle stands a little before it
            p = p + cand.X_world_door.rotation_matrix()[:, 0] * SPECULAR_STANDOFF_M
        if not cand.contains(p, margin_m=0.03):
            raise ServiceError(
                "handle_outside",
                "the handle click is not on the selected door: click on its handle",
                status=422,
            )
        standoff = float(cand.plane.signed_distance(p[None])[0])
        if has_depth and abs(standoff) < MIN_HANDLE_STANDOFF_M:
            raise ServiceError(
                "no_handle",
                f"there is no handle at the click: the point lies on the door's surface "
                f"({standoff * 1000:.0f} mm from it); click on the handle itself",
                status=422,
            )
        if abs(standoff) > MAX_HANDLE_STANDOFF_M:
            raise ServiceError(
                "handle_outside",
                f"the click is {abs(standoff):.2f} m from the door's plane, not on its handle",
                status=422,
            )
        return p, not has_depth

    def point(self, data: dict[str, Any]) -> dict[str, Any]:
        """A click -> its 3D point (the candidate it falls on, if any)."""
        fr = self._frame(data)
        u, v = _pixel(data, "pixel")
        cand_i, plane = None, None
        for i, c in enumerate(fr.candidates):
            px = np.asarray(c.corners_px)
            if px[:, 0].min() <= u <= px[:, 0].max() and px[:, 1].min() <= v <= px[:, 1].max():
                cand_i, plane = i, c.plane
                break
        p, has_depth = self._click_point(fr, u, v, plane)
        return {"point": p.tolist(), "depth": has_depth, "candidate": cand_i}

    def select(self, data: dict[str, Any]) -> dict[str, Any]:
        """Two diagonal corner clicks -> the candidate (id, corners, size)."""
        fr = self._frame(data)
        i, err = self._select(fr, data)
        c = fr.candidates[i]
        return {
            "candidate": i,
            "corners_px": np.asarray(c.corners_px).tolist(),
            "width_m": float(c.width_m),
            "height_m": float(c.height_m),
            "error_px": err,
        }

    @staticmethod
    def _select(fr: _Frame, data: dict[str, Any]) -> tuple[int, float]:
        corners = data.get("corners")
        if not isinstance(corners, list) or len(corners) != 2:
            raise ServiceError(
                "bad_request", '"corners" must be two clicks [[u, v], [u, v]] on opposite corners'
            )
        a = _pixel({"c": corners[0]}, "c")
        b = _pixel({"c": corners[1]}, "c")
        if not fr.candidates:
            raise ServiceError(
                "no_candidate",
                "no door was detected in this image: move the view (click LOOK) and refresh",
                status=422,
            )
        return select_candidate(fr.candidates, a, b)

    # commands -------------------------------------------------------------------------------
    def _begin(self, data: dict[str, Any]) -> dict[str, Any] | None:
        """Idempotent submissions and one task at a time; a repeated request id returns the
        task it started."""
        rid = data.get("request_id")
        if rid is not None and not isinstance(rid, str):
            raise ServiceError("bad_request", '"request_id" must be a string')
        if rid is not None and rid in self._requests:
            assert self._task is not None
            return {**self.status(), "accepted": self._requests[rid], "duplicate": True}
        if self._thread is not None and self._thread.is_alive():
            assert self._task is not None
            raise ServiceError(
                "busy",
                f"the robot is busy with task {self._task.id} ({self._task.action}); wait for "
                "it or press STOP",
                status=409,
            )
        return None

    def _start(
        self,
        data: dict[str, Any],
        view: TaskView,
        work: Callable[[Any, TaskView], None],
    ) -> dict[str, Any]:
        lock = getattr(self.robot, "task_lock", None)
        if lock is not None and not lock.acquire(blocking=False):
            raise ServiceError(
                "busy",
                "the robot is running a task of another client (a zenoh task request); wait "
                "for it to end",
                status=409,
            )
        rid = data.get("request_id")
        if isinstance(rid, str):
            self._requests[rid] = view.id
        self._stop.clear()
        self._task = view
        self._thread = threading.Thread(
            target=self._run_locked,
            args=(view, work, lock),
            name=f"operator-{view.action}",
            daemon=True,
        )
        self._thread.start()
        return {**self.status(), "accepted": view.id, "duplicate": False}

    def _run_locked(self, view: TaskView, work: Callable[[Any, TaskView], None], lock: Any) -> None:
        try:
            self._run(view, work)
        finally:
            if lock is not None:
                lock.release()

    def _run(self, view: TaskView, work: Callable[[Any, TaskView], None]) -> None:
        robot = _Stoppable(self.robot, self._stop)
        q_home = None
        with contextlib.suppress(Exception):
            q_home = np.asarray(self.robot.arm_state().positions, dtype=np.float64).copy()
        t0 = time.time()
        try:
            work(robot, view)
        except _StopRequestedError:
            view.state = "cancelled"
            view.message = "stopped by the operator; the hand let go and the arm retracted"
            self._safe_stop(q_home)
            self._cancelled_episode(view, t0)
        except ArtimapError as exc:
            view.state = "failed"
            view.message = f"{view.action} failed: {exc}"
        except Exception as exc:  # a task must never take the service down
            view.state = "failed"
            view.message = f"{view.action} failed: internal error {type(exc).__name__}: {exc}"
            self._safe_stop(q_home)
        finally:
            view.ended = time.time()

    def _safe_stop(self, q_home: Any) -> None:
        from robot_iface.skills import CollisionWorld, Motion

        with contextlib.suppress(Exception):
            motion = Motion(
                self.robot,
                world=CollisionWorld([], np.zeros((0, 3))),
                rng=np.random.default_rng(0),
            )
            motion.safe_stop(q_home)

    def _cancelled_episode(self, view: TaskView, t0: float) -> None:
        if view.object is None:
            return
        action = "teach" if view.action == "teach" else view.action
        now = datetime.now(UTC)
        with contextlib.suppress(Exception):
            self.map.put(
                EpisodeRecord(
                    f"{view.object}/episode/{uuid.uuid4().hex[:12]}",
                    view.object,
                    action,  # type: ignore[arg-type]
                    str(self.robot.robot_id),
                    datetime.fromtimestamp(t0, UTC),
                    now,
                    "cancelled",
                    note="stopped by the operator",
                ),
                robot=str(self.robot.robot_id),
            )

    def _finish(self, view: TaskView, result: Any, what: str) -> None:
        ep = result.episode
        view.opening = ep.configuration_reached
        if ep.outcome == "succeeded":
            view.state = "succeeded"
            view.progress = 1.0
            view.message = f"{what}: done"
        else:
            view.state = "failed"
            view.failure_mode = ep.failure_mode
            words = FAILURE_WORDS.get(ep.failure_mode or "", ep.note or "it failed")
            view.message = f"{what} failed: {words}"

    def _hook(self, view: TaskView, q_to: float | None) -> Callable[[Any], None]:
        def on_observation(obs: Any) -> None:
            if self._stop.is_set():
                raise _StopRequestedError
            q = float(obs.configuration)
            view.message = f"moving: q = {q:.3f}"
            if q_to:
                view.progress = float(np.clip(q / q_to, 0.0, 1.0))

        return on_observation

    def teach(self, data: dict[str, Any]) -> dict[str, Any]:
        """Validate a teaching request, store the taught object, and open it along its model."""
        from robot_iface.skills._teach import TEACH_MODELS, taught_object, teach_records

        with self._lock:
            dup = self._begin(data)
            if dup is not None:
                return dup
            fr = self._frame(data)
            choice = data.get("model")
            if choice not in TEACH_MODELS:
                raise ServiceError(
                    "bad_request",
                    f'"model" must be one of {list(TEACH_MODELS)} (got {choice!r}): pick drawer, '
                    "left hinge, right hinge or bottom hinge",
                )
            if data.get("handle") is None:
                raise ServiceError(
                    "no_handle", "click the handle before teaching (no handle click)", status=422
                )
            i, _ = self._select(fr, data)
            cand = fr.candidates[i]
            u, v = _pixel(data, "handle")
            p, specular = self._handle_point(fr, cand, u, v)
            self._refuse_known(cand, p)
            try:
                taught = taught_object(
                    cand.X_world_door,
                    cand.width_m,
                    cand.height_m,
                    p,
                    str(choice),
                    hidden_sides=cand.hidden_sides,
                )
            except InvalidInputError as exc:
                raise ServiceError("bad_teach", str(exc), status=422) from None
            iri = str(DATA[f"taught/{uuid.uuid4().hex[:10]}"])
            label = data.get("label") if isinstance(data.get("label"), str) else None
            records = teach_records(
                taught, iri, kitchen=self.kitchen, specular=specular, label=label
            )
            view = TaskView(
                f"t{uuid.uuid4().hex[:8]}",
                "teach",
                iri,
                message=f"teaching a {str(choice).replace('_', ' ')}",
                shape_px=np.asarray(cand.corners_px).tolist(),
            )

            def work(robot: Any, view: TaskView) -> None:
                from robot_iface import tasks
                from robot_iface.skills._teach import learned_from_motion

                self.map.put(*records, robot=None)
                view.message = "taught and stored; opening along the taught model"
                seen: list[Any] = []
                progress = self._hook(view, taught.range[1])

                def observe(obs: Any) -> None:
                    seen.append(np.asarray(obs.X_world_gripper.position, dtype=np.float64))
                    progress(obs)

                result = tasks.open(
                    self.map, robot, iri, config=self.task_config, on_observation=observe
                )
                note = ""
                taught_ok = result.model is not None and result.model.source == "taught"
                if result.succeeded and result.model is not None and taught_ok:
                    # the motion was observed: the model learned from it replaces the taught one
                    learned, note = learned_from_motion(np.asarray(seen), result.model)
                    if learned is not None:
                        self.map.put(learned, robot=str(self.robot.robot_id))
                self._finish(view, result, "teach (open along the taught model)")
                if result.model is not None and result.model.source == "learned":
                    view.message += (
                        f" (the taught model did not fit; the robot explored it and stored a "
                        f"learned {result.model.kind} model instead)"
                    )
                elif note:
                    view.message += f" ({note})"

            return self._start(data, view, work)

    def _refuse_known(self, cand: Any, p: Any) -> None:
        """A door already stored at this place is not taught twice."""
        from mapping import door_features, door_similarity

        feats = door_features(cand, p)
        for rec in self.map.all_door_features():
            stored = _features(rec)
            try:
                obj = self.map.get_object(rec.object)
            except NotFoundError:
                continue
            if obj.pose is None:
                continue
            near = float(np.linalg.norm(obj.pose.position - cand.X_world_door.position)) < 0.1
            if near and door_similarity(feats, stored) >= 0.2:
                raise ServiceError(
                    "already_known",
                    f"this door is already taught ({obj.label or obj.iri}); use OPEN or CLOSE",
                    status=409,
                )

    def operate(self, data: dict[str, Any]) -> dict[str, Any]:
        """Recall the door under a handle click and open or close it."""

        with self._lock:
            dup = self._begin(data)
            if dup is not None:
                return dup
            action = data.get("action")
            if action not in ("open", "close"):
                raise ServiceError(
                    "bad_request", f'"action" must be "open" or "close" (got {action!r})'
                )
            fr = self._frame(data)
            if data.get("handle") is None:
                raise ServiceError(
                    "no_handle", f"click the handle of the door to {action} first", status=422
                )
            u, v = _pixel(data, "handle")
            stored = {r.object: _features(r) for r in self.map.all_door_features()}
            if not stored:
                raise ServiceError(
                    "unknown_door", "no door has been taught yet: teach it first", status=404
                )
            p, obj, similarity, shape, note = self._recall(fr, u, v, stored)
            rec = self.map.current_model(obj)
            if rec is None or rec.range is None:
                raise ServiceError(
                    "no_model", f"the door {obj} has no stored model to {action} along", status=409
                )
            q_to = rec.range[1]
            q_from, moved = self._start_configuration(obj, p)
            view = TaskView(
                f"t{uuid.uuid4().hex[:8]}",
                str(action),
                obj,
                message=f"{action}: recalled {self._label(obj)} "
                + (
                    f"(similarity {similarity:.2f})"
                    if similarity is not None
                    else "(by its stored model: the click is on its handle's path)"
                )
                + (
                    f"; the handle is {moved * 100:.0f} cm from where the map left it: "
                    f"starting from q = {q_from:.3f} as seen"
                    if q_from is not None and moved is not None
                    else ""
                ),
                shape_px=shape,
            )

            def work(robot: Any, view: TaskView) -> None:
                from robot_iface import tasks

                if action == "open":
                    result = tasks.open(
                        self.map,
                        robot,
                        obj,
                        config=self.task_config,
                        on_observation=self._hook(view, q_to),
                        q_from=q_from,
                    )
                else:
                    result = tasks.close(
                        self.map, robot, obj, config=self.task_config, q_from=q_from
                    )
                self._finish(view, result, str(action))

            out = self._start(data, view, work)
            out["recalled"] = {
                "object": obj,
                "similarity": similarity,
                "note": note,
                "q_seen": q_from,
            }
            return out

    def _start_configuration(self, obj: str, p: Any) -> tuple[float | None, float | None]:
        """(q to start from, how far the handle moved, metres) when the clicked handle point
        ``p`` shows the part elsewhere than the map left it; (None, None) otherwise."""
        seen = self._seen_at(obj, p)
        path = self._handle_path(obj)
        if seen is None or path is None:
            return None, None
        q_seen, q_map = seen
        qs, points, _ = path
        moved = float(
            np.linalg.norm(
                points[int(np.argmin(np.abs(qs - q_seen)))]
                - points[int(np.argmin(np.abs(qs - q_map)))]
            )
        )
        return (q_seen, moved) if moved > SEEN_MOVED_M else (None, None)

    def _label(self, obj: str) -> str:
        with contextlib.suppress(Exception):
            rec = self.map.get_object(obj)
            return rec.label or obj.rsplit("/", 1)[-1]
        return obj.rsplit("/", 1)[-1]

    def _recall(
        self, fr: _Frame, u: float, v: float, stored: dict[str, Any]
    ) -> tuple[Any, str, float | None, list[list[float]] | None, str | None]:
        """(click point, object, similarity or None, shape in pixels, why the features did
        not recall it or None) of a handle click.

        By door features and the click first (``mapping.recall``); a door left open is
        often no detected rectangle, so then by the stored model: the click within 8 cm of
        a known door's handle path (where its last episode left it, or anywhere it may have
        gone since along its model).
        """
        from mapping import recall

        err: ServiceError | None = None
        try:
            p = self._recall_point(fr, u, v)
        except ServiceError as exc:
            p, err = None, exc
        if p is not None:
            try:
                got = recall(list(fr.candidates), p, stored)
            except NotFoundError as exc:
                err = ServiceError(
                    "unknown_door", f"this is not a known door ({exc}); teach it first", status=404
                )
            else:
                self._handle_point(fr, got.candidate, u, v)
                shape = np.asarray(got.candidate.corners_px).tolist()
                return p, got.door_id, got.similarity, shape, None
        # by the stored model, from the ray of the click (the pixel may lack depth)
        f = fr.frame
        k = f.intrinsics
        ray = f.X_world_camera.rotation_matrix() @ np.array(
            [(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0]
        )
        ray /= np.linalg.norm(ray)
        o = f.X_world_camera.position
        best: tuple[float, str, Any] | None = None
        for obj in stored:
            path = self._handle_path(obj)
            if path is None:
                continue
            # anywhere along the handle's path: where the map left it, or where it went since
            d = path[1] - o
            t = np.maximum(d @ ray, 0.0)
            offs = np.linalg.norm(d - t[:, None] * ray, axis=1)
            if p is not None:
                offs = np.maximum(offs, np.linalg.norm(path[1] - p, axis=1) - 0.03)
            i = int(np.argmin(offs))
            off, h = float(offs[i]), path[1][i]
            if off <= 0.08 and (best is None or off < best[0]):
                best = (off, obj, h)
        if best is None:
            assert err is not None
            raise err
        return best[2], best[1], None, None, None if err is None else err.message

    def _handle_now(self, obj: str) -> Any:
        """Where the handle of ``obj`` is now by its model and last episode (None if unknown)."""
        path = self._handle_path(obj)
        if path is None:
            return None
        qs, points, q_map = path
        return points[int(np.argmin(np.abs(qs - q_map)))]

    def _handle_path(self, obj: str, samples: int = 241) -> Any:
        """(q (S,), handle positions (S, 3) over the stored range, q where the last episode
        left it) of ``obj`` by its current model; None without a model or handle."""
        from robot_iface.tasks import record_to_model

        try:
            rec = self.map.current_model(obj)
            handle = self.map.handle_of(obj)
        except (NotFoundError, InvalidInputError):
            return None
        if rec is None or rec.range is None or rec.parameters is None or handle.pose is None:
            return None
        eps = [e for e in self.map.episodes(obj) if e.configuration_reached is not None]
        last = eps[-1].configuration_reached if eps else None
        q_map = rec.range[0] if last is None else float(np.clip(last, *rec.range))
        model = record_to_model(rec)
        X_grasp_handle = model.forward(rec.range[0]).inverse() @ handle.pose
        qs = np.unique(np.append(np.linspace(rec.range[0], rec.range[1], samples), q_map))
        # the handle moves with the model's grasp frame
        points = np.array([(model.forward(float(q)) @ X_grasp_handle).position for q in qs])
        return qs, points, q_map

    def _seen_at(self, obj: str, p: Any) -> tuple[float, float] | None:
        """(q, q where the map left it) when the clicked handle point ``p`` lies on the
        handle's path within ``SEEN_ON_PATH_M``: the click shows where the part is now (a
        spring-loaded drawer shuts when released, a person may have moved a door)."""
        path = self._handle_path(obj)
        if path is None or p is None:
            return None
        qs, points, q_map = path
        d = np.linalg.norm(points - np.asarray(p, dtype=np.float64), axis=1)
        i = int(np.argmin(d))
        return (float(qs[i]), float(q_map)) if d[i] <= SEEN_ON_PATH_M else None

    def _recall_point(self, fr: _Frame, u: float, v: float) -> Any:
        """A handle click's point for recall: its depth, else the nearest candidate's plane
        along the ray that contains the intersection (a shiny handle)."""
        f = fr.frame
        w, h = f.intrinsics.width, f.intrinsics.height
        if not (0 <= u <= w - 1 and 0 <= v <= h - 1):
            raise ServiceError(
                "bad_request", f"the click ({u:.0f}, {v:.0f}) lies outside the {w} x {h} image"
            )
        if np.isfinite(f.depth_m[round(v), round(u)]):
            return self._click_point(fr, u, v)[0]
        best = None
        for c in fr.candidates:
            with contextlib.suppress(ServiceError):
                p, _ = self._click_point(fr, u, v, c.plane)
                d = float(np.linalg.norm(p - f.X_world_camera.position))
                if c.contains(p, margin_m=0.03) and (best is None or d < best[0]):
                    best = (d, p)
        if best is None:
            raise ServiceError(
                "unknown_door",
                "the click is on no detected door: click on the handle of a known door",
                status=404,
            )
        return best[1]

    def look(self, data: dict[str, Any]) -> dict[str, Any]:
        """Point the head at a clicked pixel's point (1.5 m along its ray without depth)."""
        with self._lock:
            self._begin({})
            fr = self._frame(data)
            u, v = _pixel(data, "pixel")
            f = fr.frame
            try:
                p, _ = self._click_point(fr, u, v)
            except ServiceError as err:
                if err.code != "no_depth":
                    raise
                k = f.intrinsics
                ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
                p = f.X_world_camera.transform_points((1.5 * ray / np.linalg.norm(ray))[None])[0]
            self.robot.point_head(np.asarray(p, dtype=np.float64))
            return {"target": [float(x) for x in p]}

    def stop(self) -> dict[str, Any]:
        """Cancel the running task (the hand lets go, the arm retracts)."""
        running = self._thread is not None and self._thread.is_alive()
        if running:
            self._stop.set()
        return {"stopping": running, **self.status()}

    def status(self) -> dict[str, Any]:
        """``{"busy": bool, "task": TaskView JSON or None}``."""
        busy = self._thread is not None and self._thread.is_alive()
        return {"busy": busy, "task": None if self._task is None else self._task.as_json()}

    def wait(self, timeout_s: float = 600.0) -> TaskView | None:
        """Block until the current task has ended (tests, scripts); the task."""
        if self._thread is not None:
            self._thread.join(timeout_s)
        return self._task

    def close(self) -> None:
        """Stop a running task and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=60)


def _front_corners(pose: Pose, size: Any) -> Any:
    """(4, 3) bottom-left, bottom-right, top-right, top-left of a front (seen from the front)."""
    w, h = float(size[0]), float(size[1])
    R = pose.rotation_matrix()
    y, z = R[:, 1], R[:, 2]
    c = pose.position
    return np.array(
        [
            c - y * w / 2 - z * h / 2,
            c + y * w / 2 - z * h / 2,
            c + y * w / 2 + z * h / 2,
            c - y * w / 2 + z * h / 2,
        ]
    )


def _features(rec: Any) -> Any:
    from mapping import DoorFeatures

    return DoorFeatures(
        rec.door_height,
        rec.door_width,
        rec.centre_height,
        rec.handle_offset_y,
        rec.handle_offset_z,
        frozenset(rec.hidden_sides),
    )


def mount_operator(service: Any, robot: Any, **kwargs: Any) -> OperatorWeb | None:
    """Serve the operator page on ``service``'s HTTP endpoint for ``robot``; ``None``
    without HTTP. Keywords go to ``OperatorWeb``."""
    http = getattr(service, "http", None)
    if http is None or robot is None:
        return None
    web = OperatorWeb(service.map, robot, service.options.config, **kwargs)
    http.mount(web.route)
    return web
