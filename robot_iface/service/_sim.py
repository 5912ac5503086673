"""Tasks on a robot through the map: resolving requests, and the simulated robot's executor."""

from __future__ import annotations

import contextlib
import importlib
import inspect
import threading
import uuid
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np

from articulation.errors import ArtimapError, NotFoundError
from knowledge import DATA, HANDLE_KINDS, SemanticMap
from robot_iface.service._guard import FAULT_FAILURE_MODE, RobotFault, TaskCancelled, TaskRobot
from robot_iface.service._sparql import ServiceError
from robot_iface.service._tasks import TaskContext, TaskOutcome, TaskRequest

__all__ = [
    "SimTaskExecutor",
    "attach_sim",
    "log_state",
    "resolve_object",
    "sim_object_iri",
    "write_sim_prior",
]

#: How far (metres) a designated point may be from the nearest object's front.
MAX_POINT_DISTANCE_M = 1.0


def resolve_object(
    smap: SemanticMap, request: TaskRequest, *, max_distance_m: float = MAX_POINT_DISTANCE_M
) -> str:
    """The IRI of the articulated object a task request means.

    The IRI travels as a typed value (``get_object``), never as query text.

    Raises
    ------
    ServiceError
        ``unknown_object``: no such articulated object, or none within ``max_distance_m``
        of the designated point.
    """
    if request.object is not None:
        try:
            smap.get_object(request.object)
        except NotFoundError:
            raise ServiceError(
                "unknown_object", f"no articulated object <{request.object}> in the map", status=404
            ) from None
        except ValueError as exc:
            raise ServiceError("bad_request", f"bad object IRI: {exc}") from None
        return request.object
    if request.point is None:  # pragma: no cover - parse_task_request forbids it
        raise ServiceError("bad_request", 'a task request needs "object" or "point"')
    near = smap.nearest_object(list(request.point))
    if near is None or near.distance > max_distance_m:
        where = "" if near is None else f" (the nearest is {near.distance:.2f} m away)"
        raise ServiceError(
            "unknown_object",
            f"no articulated object within {max_distance_m:g} m of {list(request.point)}{where}",
            status=404,
        )
    return near.object


class SimTaskExecutor:
    """Runs tasks with ``robot_iface.tasks`` on a (simulated) robot and the served map.

    ``robot_iface.tasks.explore|open|close(map, robot, object, ...)`` return the episode;
    optional keywords they accept (``to``, ``progress``, ``cancelled``, ``recorder``,
    ``config``) are passed when their signature has them.

    Each task drives a ``TaskRobot`` around ``robot``: a ``cancel`` makes the robot call in
    progress (after its current physics step, on the simulated robot) or the next motion
    command raise ``TaskCancelled``; the executor then stops the robot safely (base and
    torso held, gripper open, hand backed off, arm back where the task started) and writes
    an episode with outcome ``cancelled`` whose note says where it stopped. An arm error
    the robot's driver reports (``RobotFault``) stops the task the same way without moving
    the arm, and the episode is ``failed`` (``FAULT_FAILURE_MODE``), its note naming the
    fault. With a recorder,
    the pulling force and camera frames of the task are logged at bounded rates.

    Parameters
    ----------
    smap, robot : the served map and robot.
    recorder : a ``robot_iface.viz.Recorder`` or None.
    task_config : ``robot_iface.tasks.TaskConfig`` for every task (default: theirs).
    force_hz, camera_hz : recording rates of ``TaskRobot``.
    """

    def __init__(
        self,
        smap: SemanticMap,
        robot: Any,
        *,
        recorder: Any = None,
        task_config: Any = None,
        force_hz: float = 20.0,
        camera_hz: float = 0.5,
    ) -> None:
        self.map = smap
        self.robot = robot
        self.recorder = recorder
        self.task_config = task_config
        self.force_hz = force_hz
        self.camera_hz = camera_hz
        #: the ``TaskRobot`` of the task running now (or the last one)
        self.task_robot: TaskRobot | None = None

    def resolve(self, request: TaskRequest) -> str:
        return resolve_object(self.map, request)

    def __call__(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        # one driver at a time: the operator page's tasks take the same lock
        lock = getattr(self.robot, "task_lock", None)
        if lock is None:
            return self._execute(request, object_iri, context)
        with lock:
            return self._execute(request, object_iri, context)

    def _execute(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        try:
            tasks = importlib.import_module("robot_iface.tasks")
        except ImportError as exc:
            raise ServiceError(
                "unavailable", f"robot tasks are not available in this build: {exc}", status=501
            ) from None
        fn = getattr(tasks, request.action)
        params = inspect.signature(fn).parameters
        kwargs: dict[str, Any] = {}
        if request.to is not None and "to" in params:
            kwargs["to"] = request.to
        for name, value in (
            ("progress", context.progress),
            ("cancelled", context.cancelled),
            ("should_stop", context.cancelled),
            ("recorder", self.recorder),
            ("config", self.task_config),
        ):
            if name in params and value is not None:
                kwargs[name] = value
        if "on_observation" in params:
            kwargs["on_observation"] = self._observer(context)
        context.progress(0.0, f"{request.action} {object_iri}")
        robot = TaskRobot(
            self.robot,
            should_stop=context.cancelled,
            recorder=self.recorder,
            force_hz=self.force_hz,
            camera_hz=self.camera_hz,
        )
        self.task_robot = robot
        start = datetime.now(UTC)
        try:
            result = fn(self.map, robot, object_iri, **kwargs)
        except TaskCancelled as stop:
            return self._cancelled(request, object_iri, robot, stop, start)
        except RobotFault as fault:
            return self._faulted(request, object_iri, robot, fault, start)
        except ArtimapError as exc:
            return TaskOutcome(False, object=object_iri, message=f"{type(exc).__name__}: {exc}")
        finally:
            robot.close()
        # robot_iface.tasks returns a TaskResult holding the episode (or the episode itself)
        episode = getattr(result, "episode", result)
        self._record(object_iri, result)
        outcome = getattr(episode, "outcome", None)
        return TaskOutcome(
            succeeded=outcome == "succeeded",
            object=object_iri,
            failure_mode=getattr(episode, "failure_mode", None),
            episode=getattr(episode, "iri", None),
            message=getattr(episode, "note", None),
            cancelled=outcome == "cancelled",
        )

    def _cancelled(
        self,
        request: TaskRequest,
        object_iri: str,
        robot: TaskRobot,
        stop: TaskCancelled,
        start: datetime,
    ) -> TaskOutcome:
        """Safe stop after a cancel, and the ``cancelled`` episode in the map."""

        try:
            robot.safe_stop(world=self._world())
            safe = "safe stop: gripper opened, hand backed off, arm retracted, base still"
        except Exception as exc:  # the episode is written whatever happened
            safe = f"safe stop failed: {type(exc).__name__}: {exc}"
        note = (
            f"cancelled on request: stopped at {stop.command} in control cycle {stop.cycle}; {safe}"
        )
        iri, note = self._stop_episode(
            request, object_iri, robot, start, "cancelled", None, note, "cancelled"
        )
        return TaskOutcome(False, object=object_iri, episode=iri, message=note, cancelled=True)

    def _stop_episode(  # noqa: PLR0917
        self,
        request: TaskRequest,
        object_iri: str,
        robot: TaskRobot,
        start: datetime,
        outcome: str,
        failure_mode: str | None,
        note: str,
        what: str,
    ) -> tuple[str | None, str]:
        """Write the episode of a task stopped by a cancel or a fault (and log ``what`` to
        the recorder); (its IRI or None if it could not be written, the note)."""
        from knowledge import EpisodeRecord

        episode = EpisodeRecord(
            f"{object_iri}/episode/{uuid.uuid4().hex[:12]}",
            object_iri,
            request.action,  # type: ignore[arg-type]
            robot.robot_id,
            start,
            max(start, datetime.now(UTC)),
            outcome,  # type: ignore[arg-type]
            failure_mode=failure_mode,  # type: ignore[arg-type]
            note=note,
        )
        iri: str | None = episode.iri
        try:
            self.map.put(episode, robot=robot.robot_id)
        except ArtimapError as exc:
            iri = None
            note += f"; the episode could not be written: {exc}"
        if self.recorder is not None and getattr(self.recorder, "enabled", False):
            with contextlib.suppress(Exception):
                self.recorder.log_text(f"{object_iri}: {request.action} {what}")
        return iri, note

    def _faulted(
        self,
        request: TaskRequest,
        object_iri: str,
        robot: TaskRobot,
        fault: RobotFault,
        start: datetime,
    ) -> TaskOutcome:
        """Stop after a robot fault (the arm is not moved), and a ``failed`` episode."""

        try:
            robot.fault_stop()
            safe = "safe stop: base and torso held, gripper opened, arm held where it stopped"
        except Exception as exc:  # the episode is written whatever happened
            safe = f"safe stop failed: {type(exc).__name__}: {exc}"
        note = f"robot fault: {fault}; {safe}"
        iri, note = self._stop_episode(
            request, object_iri, robot, start, "failed", FAULT_FAILURE_MODE, note,
            "stopped by a robot fault",
        )  # fmt: skip
        return TaskOutcome(
            False, object=object_iri, failure_mode=FAULT_FAILURE_MODE, episode=iri, message=note
        )

    def _world(self) -> Any:
        """The map's boxes as obstacles for the safe stop's retract."""
        from articulation import Pose
        from robot_iface.skills import Box, CollisionWorld

        boxes = []
        for rec in self.map.list_objects():
            if rec.pose is None or rec.size is None:
                continue
            w, h, d = (float(v) for v in rec.size)
            centre = rec.pose @ Pose(np.array([-d / 2, 0.0, 0.0]))
            boxes.append(Box(centre, np.array([d / 2, w / 2, h / 2]), name=rec.iri))
        return CollisionWorld(boxes)

    def _record(self, object_iri: str, result: Any) -> None:
        """Learning (observed vs model, posterior) and the updated object in the recording.

        Runs in a background thread: the refits cost seconds and must not delay the task's
        result or the next task.
        """
        rec = self.recorder
        if rec is None or not getattr(rec, "enabled", False):
            return
        trajectory = getattr(result, "trajectory", None)
        episode = getattr(result, "episode", None)
        now = float(self.robot.now())
        obj = self.map.get_object(object_iri)
        handles = self.map.handles_of(object_iri)
        model = self.map.current_model(object_iri)

        def record() -> None:
            from robot_iface.viz import replay_learning

            with contextlib.suppress(Exception):
                rec.log_object(obj, handles, model)
                if episode is not None:
                    rec.log_text(
                        f"{object_iri}: {episode.action} {episode.outcome} "
                        f"{episode.failure_mode or ''}"
                    )
                if trajectory is not None and len(trajectory):
                    t0 = max(0.0, now - 0.01 * len(trajectory))
                    replay_learning(rec, object_iri, trajectory, t0_s=t0)

        threading.Thread(target=record, name="record-learning", daemon=True).start()

    def _observer(self, context: TaskContext) -> Any:
        """The skills' observation hook: progress messages and the gripper in the recording."""
        recorder = self.recorder

        def on_observation(obs: Any) -> None:
            context.progress(None, f"step {obs.index}: q = {obs.configuration:.3f}")
            if recorder is not None and getattr(recorder, "enabled", False):
                recorder.set_time(float(obs.stamp_s))
                recorder.log_robot(None, obs.X_world_gripper)

        return on_observation


_HANDLE_KIND = {"round_bar": "bar"}
#: simulator object kinds -> map object kinds
_OBJECT_KIND = {
    "fridge_door": "refrigerator",
    "dishwasher_door": "dishwasher",
    "oven_door": "oven",
}


def sim_object_iri(object_id: str) -> str:
    """The map IRI of a simulated kitchen's object (``kitchen1/drawer_top_left``), as
    ``artimap demo`` names it."""
    return str(DATA[object_id])


def write_sim_prior(smap: SemanticMap, prior: Sequence[Any], *, kitchen: str) -> int:
    """Write a simulated kitchen's prior map (``SimWorld.prior_map()``) for the objects the
    map does not hold yet, in one transaction; return how many were written."""
    from knowledge import ArticulatedObjectRecord, HandleRecord

    kitchen_iri = str(DATA[entity_safe(kitchen)])
    records: list[Any] = []
    for p in prior:
        iri = sim_object_iri(p.object_id)
        try:
            smap.get_object(iri)
            continue
        except NotFoundError:
            pass
        records.append(
            ArticulatedObjectRecord(
                iri,
                _OBJECT_KIND.get(p.kind, p.kind),
                kitchen_iri,
                p.X_world_object,
                np.array(p.size),
                label=p.object_id,
            )
        )
        # the map knows bar, knob and lever; a thin round bar is a bar there
        kind = _HANDLE_KIND.get(p.handle_kind, p.handle_kind)
        records.append(
            HandleRecord(
                iri + "/handle",
                iri,
                kind if kind in HANDLE_KINDS else None,
                p.X_world_handle,
                specular=p.specular,
            )
        )
    if records:
        smap.add(*records, robot=None)
    return len(records) // 2


def entity_safe(name: str) -> str:
    """``name`` (a kitchen name or spec path) as one IRI path segment."""
    stem = name.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]
    stem = stem.removesuffix(".toml")
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in stem) or "kitchen"


def log_state(recorder: Any, state: dict[str, Any]) -> None:
    """Record a published robot state (``robot_state`` form) on the recorder's time line."""
    from articulation import Pose
    from robot_iface.robot import BasePose

    b = state["base"]
    g = state["gripper"]["X_world_gripper"]
    recorder.set_time(float(state.get("time_robot", 0.0)))
    recorder.log_robot(
        BasePose(b["x"], b["y"], b["yaw"]),
        Pose(np.array(g["position"]), np.array(g["quaternion"])),
    )


def attach_sim(
    service: Any, kitchen: str, *, robot_id: str, seed: int = 0, recorder: Any = None
) -> Any:
    """Start a simulated robot in ``kitchen``; serve its tasks and state through ``service``.

    The robot lives in its own thread (``RobotThread``: PyBullet and its EGL renderer must
    be used from the thread that made them). The kitchen's prior map (coarse poses, a few cm
    of error) is written into the map for objects it does not hold yet. Returns the
    ``RobotThread``; close it after the service.
    """
    from robot_iface.service._serve import RobotThread, robot_state
    from robot_iface.sim import SimConfig, SimRobot

    robot = RobotThread(lambda: SimRobot(SimConfig(kitchen=kitchen, seed=seed, robot_id=robot_id)))
    try:
        # the same prior map (and IRIs) as `artimap demo`, so both can share one map
        try:
            demo: Any = importlib.import_module("robot_iface._cli_demo")
        except ImportError:
            demo = None
        writer = getattr(demo, "write_prior_map", None)
        if writer is not None:
            robot.run(lambda raw: writer(service.map, raw))
        else:
            prior = robot.run(lambda raw: raw.world.prior_map())
            write_sim_prior(service.map, prior, kitchen=kitchen)
        executor = SimTaskExecutor(service.map, robot, recorder=recorder)
        robot.executor = executor

        def state() -> dict[str, Any]:
            msg: dict[str, Any] = robot.run(robot_state)
            if recorder is not None and getattr(recorder, "enabled", False):
                log_state(recorder, msg)
            return msg

        service.add_robot(robot_id, executor=executor, state=state)
    except BaseException:
        robot.close()
        raise
    return robot
