"""Recording artimap in rerun: the map, learning, the robot and its camera.

``Recorder`` is the hook the tasks, the demo and the service call; ``NullRecorder`` (the
default) does nothing, ``RerunRecorder`` writes a ``.rrd`` file, streams to a viewer, or
spawns one. Entity paths:

- ``map/{kitchen}/{object}/front`` boxes (the closed front, size), ``.../handle`` pose
  arrows (x red out of the front, y green along the bar, z blue) with the kind as label,
  ``.../model/axis`` (arrow: the prismatic direction or the revolute axis), ``.../model/range``
  (segment or arc over the configuration range), ``.../model/trajectory`` (the
  model sampled over its range: a line strip and its samples as points),
  ``.../part`` (reconstructed points) and ``.../part/mesh`` (its triangle mesh: by the
  tasks where the part is when reconstructed; by ``log_map`` the object's latest stored
  part placed at its current configuration);
- ``learning/{object}/observed`` and ``.../model`` (observed gripper positions vs the current
  model's prediction, on the ``sim_time`` time line);
- ``plots/posterior/{rigid,prismatic,revolute}`` and ``plots/force`` scalars;
- ``robot/base``, ``robot/gripper`` transforms; ``robot/camera`` pinhole with ``rgb`` and
  ``depth`` images; ``robot/cloud`` points; ``detections/handles/{object}`` arrows (the
  handles the tasks grasped);
- ``map/{kitchen}/{object}/detected/handles`` (the handle detector's candidates: pose
  arrows labelled kind, geometric or specular (x arrow magenta) and score; ``.../chosen``
  the one taken) and ``.../detected/fronts`` (outlines of the fronts it ran against).
"""

from __future__ import annotations

import logging
import math
import threading
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from articulation import FloatArray, Pose
from robot_iface.viz._paths import entity_name, object_path
from robot_iface.viz._viewer import ViewerProcess, spawn_viewer

__all__ = ["NullRecorder", "Recorder", "RerunRecorder", "sample_model"]

_log = logging.getLogger(__name__)

MODEL_KINDS = ("rigid", "prismatic", "revolute")
#: gRPC port of a spawned viewer (rerun's default).
SPAWN_PORT = 9876
_AXIS_COLORS = np.array([[230, 60, 60], [60, 200, 60], [60, 100, 230]], dtype=np.uint8)
#: the x arrow of a specular (depth-hole) handle detection
_SPECULAR_COLOR = np.array([250, 0, 250], dtype=np.uint8)
_KIND_COLORS = {
    "drawer": (200, 170, 120),
    "cabinet_door": (150, 180, 210),
    "refrigerator": (220, 220, 230),
    "dishwasher": (160, 160, 160),
    "oven": (90, 90, 90),
    "room_door": (180, 140, 100),
}


class Recorder:
    """The recording hook. Every method is a no-op here; ``RerunRecorder`` records.

    All positions are metres in the map (world) frame; times are seconds.
    """

    enabled = False

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Flush and release the sinks."""

    def set_time(self, seconds: float) -> None:
        """Place what follows at ``seconds`` on the ``sim_time`` time line."""

    def log_map(self, smap: Any) -> None:
        """Every object of a ``SemanticMap`` with its handle, current model and latest
        stored part (placed at the object's current configuration; a part without a frame
        pose is skipped with a ``log`` line)."""

    def log_object(self, obj: Any, handles: Sequence[Any] = (), model: Any = None) -> None:
        """One ``ArticulatedObjectRecord`` with its ``HandleRecord``s and ``ModelRecord``."""

    def log_learning(
        self,
        object_iri: str,
        observed: FloatArray,
        *,
        model_points: FloatArray | None = None,
        posterior: Mapping[str, float] | None = None,
        force_n: float | None = None,
    ) -> None:
        """One control cycle while learning: the observed gripper positions so far
        ((N, 3) or (N, 7)), the current model's prediction ((M, 3)), the posterior over
        models and the pulling force (newtons)."""

    def log_force(self, force_n: float) -> None:
        """The pulling force at the handle, newtons."""

    def log_posterior(self, posterior: Mapping[str, float]) -> None:
        """The posterior probability of each model kind."""

    def log_robot(self, base: Any = None, gripper: Pose | None = None) -> None:
        """The base pose (``BasePose``) and the gripper pose (world frame)."""

    def log_camera(self, frame: Any) -> None:
        """An ``RGBDFrame``: pinhole at the camera pose, RGB and depth images."""

    def log_cloud(self, points_world: FloatArray, *, path: str = "robot/cloud") -> None:
        """A point cloud, (N, 3) metres, world frame."""

    def log_detections(self, poses: Sequence[Pose], *, path: str = "detections/handles") -> None:
        """Detected handle poses (world frame)."""

    def log_handle_candidates(
        self,
        object_iri: str,
        kitchen_iri: str | None,
        detections: Sequence[Any],
        fronts: Sequence[Any] = (),
        *,
        chosen: Any = None,
    ) -> None:
        """What a handle detector found for an object: ``mapping.HandleDetection`` s (pose
        arrows labelled with kind, score and specular or not) and the fronts it ran
        against (``mapping.ScenePlane`` s, their polygons); ``chosen`` (one of the
        detections, or None) is the one taken as the object's handle."""

    def log_part(
        self,
        object_iri: str,
        kitchen_iri: str | None,
        points: FloatArray,
        *,
        mesh: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        """A reconstructed moving part: (N, 3) points, metres, world frame; optionally its
        mesh (vertices (V, 3) metres world frame, triangles (T, 3) vertex indices)."""

    def log_text(self, message: str, *, path: str = "log") -> None:
        """A line of text (task progress, outcomes)."""


class NullRecorder(Recorder):
    """Records nothing (the default hook)."""


def _quat_matrix(q: FloatArray) -> FloatArray:
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _axis_arrows(poses: Sequence[Pose], length: float) -> tuple[list[FloatArray], list[FloatArray]]:
    """The x, y and z axis arrows of each pose in turn: origins and vectors (metres, world
    frame), three of each per pose."""
    origins: list[FloatArray] = []
    vectors: list[FloatArray] = []
    for pose in poses:
        R = _quat_matrix(pose.quaternion)
        for k in range(3):
            origins.append(np.asarray(pose.position))
            vectors.append(R[:, k] * length)
    return origins, vectors


def sample_model(model: Any, handle_position: FloatArray | None, *, n: int = 32) -> FloatArray:
    """Positions along a stored model over its configuration range, (n, 3) metres.

    ``model`` is a ``knowledge.ModelRecord``. A revolute arc starts at the stored
    reference direction (learned models); without one (priors) at the handle
    (``handle_position``) projected onto the circle, else at an arbitrary direction
    perpendicular to the axis.
    Returns an empty (0, 3) array for rigid models or missing parameters.
    """
    params = getattr(model, "parameters", None)
    rng = getattr(model, "range", None) or (0.0, 0.0)
    q = np.linspace(float(rng[0]), float(rng[1]), n)
    if model is None or params is None or model.kind == "rigid":
        return np.zeros((0, 3))
    if model.kind == "prismatic":
        origin = np.asarray(params.origin, dtype=float)
        d = np.asarray(params.direction, dtype=float)
        out: FloatArray = origin[None, :] + q[:, None] * d[None, :]
        return out
    c = np.asarray(params.axis_point, dtype=float)
    a = np.asarray(params.axis_direction, dtype=float)
    a = a / max(np.linalg.norm(a), 1e-12)
    ref = None
    stored = getattr(params, "reference_direction", None)
    if stored is not None:
        # a learned model knows where q = 0 is: the axis point is the circle's centre
        v = np.asarray(stored, dtype=float)
        v = v - a * float(v @ a)
        if np.linalg.norm(v) > 1e-9:
            ref = v / np.linalg.norm(v)
    if ref is None and handle_position is not None:
        v = np.asarray(handle_position, dtype=float) - c
        v = v - a * float(v @ a)
        if np.linalg.norm(v) > 1e-6:
            ref = v / np.linalg.norm(v)
        # the arc lies in the handle's plane across the axis
        c = c + a * float((np.asarray(handle_position, dtype=float) - c) @ a)
    if ref is None:
        ref = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(ref) < 1e-6:
            ref = np.cross(a, [0.0, 1.0, 0.0])
        ref = ref / np.linalg.norm(ref)
    b = np.cross(a, ref)
    r = float(params.radius)
    arc: FloatArray = c[None, :] + r * (
        np.cos(q)[:, None] * ref[None, :] + np.sin(q)[:, None] * b[None, :]
    )
    return arc


class RerunRecorder(Recorder):
    """Records to rerun: a file (``rrd``), a viewer (``connect`` URL), or a spawned viewer.

    Parameters
    ----------
    application : the rerun application id.
    rrd : write the recording to this ``.rrd`` file.
    connect : stream to a viewer at this gRPC URL (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
    spawn : start a viewer (the ``rerun`` executable on the ``PATH``) listening on
        127.0.0.1:``spawn_port``, and stream to it. The recorder owns the viewer it started
        (``viewer``): ``close`` stops it unless ``keep_viewer`` (so does collecting a
        recorder never closed, or the end of the process). A viewer already listening on
        the port is used instead and never stopped (``viewer`` is None).
    spawn_port : the spawned viewer's gRPC port.
    keep_viewer : leave the spawned viewer running after ``close`` (the CLI does, for the
        person watching); ``viewer.stop()`` stops it later.
    recording_id : groups streams of one run.
    """

    enabled = True

    def __init__(
        self,
        application: str = "artimap",
        *,
        rrd: Path | None = None,
        connect: str | None = None,
        spawn: bool = False,
        spawn_port: int = SPAWN_PORT,
        keep_viewer: bool = False,
        recording_id: str | None = None,
    ) -> None:
        if rrd is None and connect is None and not spawn:
            raise ValueError("a RerunRecorder needs rrd, connect or spawn")
        if spawn and not 0 < int(spawn_port) < 65536:
            raise ValueError(f"spawn_port must be a TCP port 1..65535 (got {spawn_port})")
        import rerun as rr

        from robot_iface.viz._blueprint import default_blueprint

        self._rr = rr
        self._lock = threading.Lock()
        self.rec = rr.RecordingStream(application, recording_id=recording_id)
        bp = default_blueprint()
        sinks: list[Any] = []
        if rrd is not None:
            Path(rrd).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(rrd)))
        if connect is not None:
            sinks.append(rr.GrpcSink(connect))
        #: the viewer this recorder started (``spawn``), or None
        self.viewer: ViewerProcess | None = None
        self._stop_owned: Callable[[], Any] = lambda: None
        if spawn:
            self.viewer = spawn_viewer(int(spawn_port))
            if self.viewer is not None and not keep_viewer:
                # stopped on close, or when the recorder is collected or the process exits
                # without being closed
                self._stop_owned = weakref.finalize(self, self.viewer.stop)
        try:
            if spawn:
                sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{int(spawn_port)}/proxy"))
            self.rec.set_sinks(*sinks, default_blueprint=bp)
            self._t = 0.0
            self._closed = False
            #: the lines ``log_map`` already said about parts it could not draw
            self._said: set[str] = set()
            self.rec.log("map", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        except BaseException:
            self._stop_owned()
            raise

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self.rec.flush()
                self.rec.disconnect()
            finally:
                self._stop_owned()

    def _log(self, path: str, *archetypes: Any, static: bool = False) -> None:
        with self._lock:
            if self._closed:
                return
            self.rec.log(path, *archetypes, static=static)

    def set_time(self, seconds: float) -> None:
        with self._lock:
            self._t = float(seconds)
            self.rec.set_time("sim_time", duration=float(seconds))

    # the map --------------------------------------------------------------------------------
    def log_map(self, smap: Any) -> None:
        for obj in smap.list_objects():
            self.log_object(obj, smap.handles_of(obj.iri), smap.current_model(obj.iri))
            self._log_stored_part(smap, obj)

    def _log_stored_part(self, smap: Any, obj: Any) -> None:
        """The object's latest stored part at ``.../part`` (and ``.../part/mesh``), placed
        at the object's current configuration; a part that cannot be placed or read is
        skipped with a line on the ``log`` entity (and the Python log)."""
        from articulation.errors import InvalidInputError
        from robot_iface.viz._parts import latest_part, stored_part

        part = latest_part(smap, obj.iri)
        if part is None:
            return
        try:
            placed = stored_part(smap, part)
        except (OSError, InvalidInputError) as exc:
            why = (
                "its frame pose is not in the map (written before parts were placed)"
                if part.pose is None
                else str(exc)
            )
            message = f"{entity_name(obj.iri)}: stored part {part.iri} not drawn: {why}"
            if message not in self._said:  # once per recording (serve redraws on changes)
                self._said.add(message)
                _log.warning("%s", message)
                self.log_text(message)
            return
        mesh = None if placed.mesh is None else (placed.mesh[0], placed.mesh[1].astype(float))
        self.log_part(obj.iri, obj.kitchen, placed.points, mesh=mesh)

    def log_object(self, obj: Any, handles: Sequence[Any] = (), model: Any = None) -> None:
        rr = self._rr
        base = object_path(obj.iri, obj.kitchen)
        label = obj.label or entity_name(obj.iri)
        if obj.pose is not None and obj.size is not None:
            w, h, d = (float(v) for v in obj.size)
            # the front frame: x out of the front; the body lies behind it (along -x)
            R = _quat_matrix(obj.pose.quaternion)
            centre = np.asarray(obj.pose.position) + R @ np.array([-d / 2.0, 0.0, 0.0])
            self._log(
                f"{base}/front",
                rr.Boxes3D(
                    centers=[centre],
                    half_sizes=[[d / 2.0, w / 2.0, h / 2.0]],
                    quaternions=[rr.Quaternion(xyzw=[float(v) for v in obj.pose.quaternion])],
                    colors=[_KIND_COLORS.get(obj.kind, (180, 180, 180))],
                    labels=[f"{label} ({obj.kind})"],
                ),
            )
        handle_pos = None
        for i, hnd in enumerate(handles):
            if hnd.pose is None:
                continue
            path = f"{base}/handle" if i == 0 else f"{base}/handle_{i}"
            self._pose_arrows(path, hnd.pose, 0.08, label=f"{hnd.kind or 'handle'}")
            if handle_pos is None:
                handle_pos = np.asarray(hnd.pose.position)
        if model is not None:
            self._log_model(base, model, handle_pos)

    def _pose_arrows(self, path: str, pose: Pose, length: float, label: str | None = None) -> None:
        rr = self._rr
        origins, vectors = _axis_arrows([pose], length)
        self._log(
            path,
            rr.Arrows3D(
                origins=origins,
                vectors=vectors,
                colors=_AXIS_COLORS,
                labels=[label, None, None] if label else None,
            ),
        )

    def _log_or_clear(self, path: str, archetype: Any) -> None:
        """Log ``archetype``, or clear ``path`` (not its children) when it is None: an
        empty set of detections replaces the last one."""
        self._log(path, archetype if archetype is not None else self._rr.Clear(recursive=False))

    def _transform(self, X_parent_child: Pose) -> Any:
        rr = self._rr
        return rr.Transform3D(
            translation=X_parent_child.position,
            quaternion=rr.Quaternion(xyzw=X_parent_child.quaternion),
        )

    def _log_model(self, base: str, model: Any, handle_pos: FloatArray | None) -> None:
        rr = self._rr
        params = model.parameters
        if params is None or model.kind == "rigid":
            return
        pts = sample_model(model, handle_pos)
        source = getattr(model, "source", "")
        if model.kind == "prismatic":
            origin = np.asarray(params.origin, dtype=float)
            vec = np.asarray(params.direction, dtype=float) * 0.3
        else:
            origin = np.asarray(params.axis_point, dtype=float)
            if handle_pos is not None:
                a = np.asarray(params.axis_direction, dtype=float)
                origin = origin + a * float((handle_pos - origin) @ a)
            vec = np.asarray(params.axis_direction, dtype=float) * 0.3
        self._log(
            f"{base}/model/axis",
            rr.Arrows3D(
                origins=[origin],
                vectors=[vec],
                colors=[(250, 200, 40)],
                labels=[f"{model.kind} ({source})"],
            ),
        )
        if len(pts):
            self._log(
                f"{base}/model/range",
                rr.LineStrips3D(
                    [pts[[0, -1]] if model.kind == "prismatic" else pts],
                    colors=[(250, 140, 0)],
                    radii=0.006,
                ),
            )
            # the sampled trajectory: a line strip through the samples, each drawn as a dot
            self._log(
                f"{base}/model/trajectory",
                rr.LineStrips3D([pts], colors=[(250, 200, 40)], radii=0.003),
                rr.Points3D(pts, colors=[(250, 200, 40)], radii=0.008),
            )

    # learning -------------------------------------------------------------------------------
    def log_learning(
        self,
        object_iri: str,
        observed: FloatArray,
        *,
        model_points: FloatArray | None = None,
        posterior: Mapping[str, float] | None = None,
        force_n: float | None = None,
    ) -> None:
        rr = self._rr
        name = entity_name(object_iri)
        obs = np.asarray(observed, dtype=float)
        if obs.ndim == 2 and obs.shape[0] > 0 and obs.shape[1] >= 3:
            self._log(
                f"learning/{name}/observed",
                rr.LineStrips3D([obs[:, :3]], colors=[(60, 160, 250)], radii=0.004),
            )
        if model_points is not None and len(model_points):
            pts = np.asarray(model_points, dtype=float)[:, :3]
            self._log(
                f"learning/{name}/model",
                rr.LineStrips3D([pts], colors=[(250, 200, 40)], radii=0.004),
            )
        if posterior is not None:
            self.log_posterior(posterior)
        if force_n is not None:
            self.log_force(force_n)

    def log_force(self, force_n: float) -> None:
        if math.isfinite(float(force_n)):
            self._log("plots/force", self._rr.Scalars([float(force_n)]))

    def log_posterior(self, posterior: Mapping[str, float]) -> None:
        for kind in MODEL_KINDS:
            if kind in posterior and math.isfinite(float(posterior[kind])):
                self._log(f"plots/posterior/{kind}", self._rr.Scalars([float(posterior[kind])]))

    # robot ----------------------------------------------------------------------------------
    def log_robot(self, base: Any = None, gripper: Pose | None = None) -> None:
        rr = self._rr
        if base is not None:
            q = Pose.from_xyz_rpy((float(base.x), float(base.y), 0.0), (0.0, 0.0, float(base.yaw)))
            self._log(
                "robot/base",
                self._transform(q),
                rr.Boxes3D(
                    half_sizes=[[0.3, 0.3, 0.15]],
                    centers=[[0.0, 0.0, 0.15]],
                    colors=[(120, 120, 120)],
                ),
            )
        if gripper is not None:
            self._log(
                "robot/gripper",
                self._transform(gripper),
                rr.Arrows3D(origins=[[0, 0, 0]] * 3, vectors=np.eye(3) * 0.06, colors=_AXIS_COLORS),
            )

    def log_camera(self, frame: Any) -> None:
        rr = self._rr
        X = frame.X_world_camera
        k = frame.intrinsics
        self._log(
            "robot/camera",
            self._transform(X),
            rr.Pinhole(
                image_from_camera=k.matrix(),
                width=int(k.width),
                height=int(k.height),
                camera_xyz=rr.ViewCoordinates.RDF,
            ),
        )
        self._log("robot/camera/rgb", rr.Image(np.asarray(frame.rgb)))
        depth = np.nan_to_num(np.asarray(frame.depth_m, dtype=np.float32), nan=0.0, posinf=0.0)
        self._log("robot/camera/depth", rr.DepthImage(depth, meter=1.0))

    def log_cloud(self, points_world: FloatArray, *, path: str = "robot/cloud") -> None:
        pts = np.asarray(points_world, dtype=float)
        if pts.ndim == 2 and pts.shape[1] == 3:
            self._log(path, self._rr.Points3D(pts, radii=0.003))

    def log_detections(self, poses: Sequence[Pose], *, path: str = "detections/handles") -> None:
        origins, vectors = _axis_arrows(poses, 0.06)
        colors = [_AXIS_COLORS[k % 3] for k in range(len(origins))]
        self._log_or_clear(
            path,
            self._rr.Arrows3D(origins=origins, vectors=vectors, colors=colors) if origins else None,
        )

    def log_handle_candidates(
        self,
        object_iri: str,
        kitchen_iri: str | None,
        detections: Sequence[Any],
        fronts: Sequence[Any] = (),
        *,
        chosen: Any = None,
    ) -> None:
        rr = self._rr
        base = f"{object_path(object_iri, kitchen_iri)}/detected"
        origins, vectors = _axis_arrows([d.X_world_handle for d in detections], 0.06)
        colors: list[Any] = []
        labels: list[str] = []
        for d in detections:
            tag = "specular" if d.specular else "geometric"
            mark = "chosen " if d is chosen else ""
            colors += [_SPECULAR_COLOR if d.specular else _AXIS_COLORS[0], *_AXIS_COLORS[1:]]
            labels += [f"{mark}{d.kind} ({tag}, {float(d.score):.2f})", "", ""]
        self._log_or_clear(
            f"{base}/handles",
            rr.Arrows3D(origins=origins, vectors=vectors, colors=colors, labels=labels)
            if origins
            else None,
        )
        if chosen is not None:
            self._pose_arrows(f"{base}/handles/chosen", chosen.X_world_handle, 0.1, chosen.kind)
        strips = [
            np.vstack([np.asarray(f.polygon_world), np.asarray(f.polygon_world)[:1]])
            for f in fronts
            if len(np.asarray(f.polygon_world)) >= 3
        ]
        self._log_or_clear(
            f"{base}/fronts",
            rr.LineStrips3D(strips, colors=[(90, 200, 220)], radii=0.004) if strips else None,
        )

    def log_part(
        self,
        object_iri: str,
        kitchen_iri: str | None,
        points: FloatArray,
        *,
        mesh: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        base = f"{object_path(object_iri, kitchen_iri)}/part"
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 2 and pts.shape[1] == 3:
            self._log(base, self._rr.Points3D(pts, colors=[(200, 80, 200)], radii=0.003))
        if mesh is not None:
            vertices = np.asarray(mesh[0], dtype=np.float32)
            triangles = np.asarray(mesh[1], dtype=np.uint32)
            if vertices.ndim == 2 and vertices.shape[1] == 3 and triangles.ndim == 2:
                self._log(
                    f"{base}/mesh",
                    self._rr.Mesh3D(
                        vertex_positions=vertices,
                        triangle_indices=triangles,
                        vertex_colors=np.tile(
                            np.array([[200, 80, 200]], np.uint8), (len(vertices), 1)
                        ),
                    ),
                )

    def log_text(self, message: str, *, path: str = "log") -> None:
        self._log(path, self._rr.TextLog(message))
