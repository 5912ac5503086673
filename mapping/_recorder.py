"""Record clouds during a re-opening, for :func:`mapping.reconstruct_part`.

The skills' replay calls an observation hook at every step with the step's index and the
gripper pose from forward kinematics. :class:`PartRecorder` takes that observation and an
RGB-D frame of the same moment, keeps the frame's cloud in the world frame next to the
gripper pose, and reconstructs the moving part when the replay is done. It is duck-typed
on both (``mapping`` never imports ``robot_iface``): any object with ``index`` and
``X_world_gripper`` is an observation, any object with ``depth_m``, ``intrinsics.matrix()``
and ``X_world_camera`` is a frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from articulation import FloatArray, Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping._cloud import depth_to_points_world, voxel_filter
from mapping._reconstruct import (
    LinkBox,
    LinkSphere,
    Reconstruction,
    link_shape_filter,
    reconstruct_part,
)
from mapping._validate import check_positive


class ObservationLike(Protocol):
    """What the recorder reads from a replay observation."""

    @property
    def index(self) -> int: ...

    @property
    def X_world_gripper(self) -> Pose: ...


class FrameLike(Protocol):
    """What the recorder reads from an RGB-D frame."""

    @property
    def depth_m(self) -> npt.NDArray[Any]: ...

    @property
    def intrinsics(self) -> Any: ...  # has .matrix() -> (3, 3)

    @property
    def X_world_camera(self) -> Pose: ...


#: Robot link shapes at one observation, for the self filter (from the robot model).
LinkShapes = Callable[[ObservationLike], Sequence[LinkBox | LinkSphere]]


class PartRecorder:
    """Collect one cloud per replay step; reconstruct the moving part afterwards.

    Parameters
    ----------
    every : record every ``every``-th observation (by ``index``); each capture costs a
        render or a sensor read, and 8-16 clouds over the opening suffice.
    max_clouds : stop recording after this many clouds.
    max_depth_m : returns beyond this are dropped, metres (noise grows with z^2).
    voxel_size_m : each cloud is voxel filtered at this resolution when recorded, metres
        (memory; :func:`reconstruct_part` filters again at its own resolution).
    link_shapes : optional ``observation -> [LinkBox | LinkSphere]`` of the robot's own
        links at that step (from the robot model); the reconstruction then removes the
        arm with :func:`link_shape_filter`.

    Use
    ---
    ``recorder.hook(capture)`` is an observation hook: at each observation it calls
    ``capture()`` (e.g. ``robot.capture``) and records the frame. After the replay,
    ``recorder.reconstruct()`` returns the :class:`Reconstruction` (part in the grasp frame
    by default).
    """

    def __init__(
        self,
        *,
        every: int = 1,
        max_clouds: int = 16,
        max_depth_m: float = 2.5,
        voxel_size_m: float = 0.01,
        link_shapes: LinkShapes | None = None,
    ) -> None:
        if int(every) < 1 or int(max_clouds) < 2:
            raise InvalidInputError(
                f"every >= 1 and max_clouds >= 2 must hold (got every={every}, "
                f"max_clouds={max_clouds})"
            )
        self.every = int(every)
        self.max_clouds = int(max_clouds)
        self.max_depth_m = check_positive(max_depth_m, "max_depth_m")
        self.voxel_size_m = check_positive(voxel_size_m, "voxel_size_m")
        self.link_shapes = link_shapes
        self._clouds: list[FloatArray] = []
        self._grippers: list[Pose] = []
        self._indices: list[int] = []
        self._shapes: list[Sequence[LinkBox | LinkSphere]] = []

    @property
    def n_clouds(self) -> int:
        """Number of clouds recorded so far."""
        return len(self._clouds)

    @property
    def indices(self) -> tuple[int, ...]:
        """Observation index of each recorded cloud."""
        return tuple(self._indices)

    def wants(self, observation: ObservationLike) -> bool:
        """Whether :meth:`observe` would record this observation (check before capturing)."""
        return len(self._clouds) < self.max_clouds and int(observation.index) % self.every == 0

    def observe(self, observation: ObservationLike, frame: FrameLike) -> bool:
        """Record ``frame`` with the observation's gripper pose; False if skipped."""
        if not self.wants(observation):
            return False
        self.record(
            frame.depth_m,
            frame.intrinsics.matrix(),
            frame.X_world_camera,
            observation.X_world_gripper,
            index=int(observation.index),
        )
        if self.link_shapes is not None:
            self._shapes.append(tuple(self.link_shapes(observation)))
        return True

    def record(
        self,
        depth: npt.ArrayLike,
        K: npt.ArrayLike,
        X_world_camera: Pose,
        X_world_gripper: Pose,
        *,
        index: int | None = None,
    ) -> None:
        """Record one depth image (H, W metres) taken while the gripper was at ``X_world_gripper``."""
        if not isinstance(X_world_gripper, Pose) or not isinstance(X_world_camera, Pose):
            raise InvalidInputError(
                "X_world_camera and X_world_gripper must be articulation.Pose "
                f"(got {type(X_world_camera).__name__}, {type(X_world_gripper).__name__})"
            )
        pts = depth_to_points_world(depth, K, X_world_camera, max_depth_m=self.max_depth_m)
        self._clouds.append(voxel_filter(pts, self.voxel_size_m) if len(pts) else pts)
        self._grippers.append(X_world_gripper)
        self._indices.append(len(self._indices) if index is None else int(index))

    def hook(self, capture: Callable[[], FrameLike]) -> Callable[[ObservationLike], None]:
        """An observation hook that captures a frame (only when wanted) and records it."""

        def on_observation(observation: ObservationLike) -> None:
            if self.wants(observation):
                self.observe(observation, capture())

        return on_observation

    def clear(self) -> None:
        """Forget every recorded cloud."""
        self._clouds.clear()
        self._grippers.clear()
        self._indices.clear()
        self._shapes.clear()

    def reconstruct(self, **kwargs: Any) -> Reconstruction:
        """:func:`reconstruct_part` over the recorded clouds (``kwargs`` passed on).

        With ``link_shapes`` the self filter is built from the recorded shapes unless
        ``self_filter`` is given.

        Raises
        ------
        DegenerateDataError
            With fewer than 2 recorded clouds, or when nothing moved with the gripper.
        """
        if len(self._clouds) < 2:
            raise DegenerateDataError(
                f"need at least 2 recorded clouds to reconstruct (got {len(self._clouds)})"
            )
        if self._shapes and "self_filter" not in kwargs:
            kwargs["self_filter"] = link_shape_filter([list(s) for s in self._shapes])
        return reconstruct_part(self._clouds, self._grippers, **kwargs)

    def gripper_poses(self) -> tuple[Pose, ...]:
        """The gripper pose of each recorded cloud, world frame."""
        return tuple(self._grippers)

    def clouds_world(self) -> tuple[FloatArray, ...]:
        """The recorded clouds (N_i, 3), world frame, metres (read-only copies)."""
        out = []
        for c in self._clouds:
            a = np.array(c)
            a.setflags(write=False)
            out.append(a)
        return tuple(out)
