"""The simulated kitchen: a PyBullet world built from a ``KitchenSpec``, and its ground truth.

``SimWorld`` is the evaluation interface: the true joint types, axes and openings of the
objects, forcing an opening, and a prior map with realistic error. Skills never see it;
they get a ``Robot`` only.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
import pybullet as p

from articulation import FloatArray, Pose
from articulation.errors import InvalidInputError
from robot_iface.sim._camera import enable_renderer, quiet_stdout
from robot_iface.sim._doors import RoomDoors
from robot_iface.sim._spec import ArticulatedSpec, KitchenSpec, validate_kitchen
from robot_iface.sim._urdf import HANDLE_LINK, MOVING_LINK, object_urdf, structure_urdf

#: Standard deviations of the prior map's errors: position (m), yaw (rad).
PRIOR_POSITION_SIGMA_M = 0.02
PRIOR_YAW_SIGMA_RAD = math.radians(2.0)
PRIOR_HANDLE_SIGMA_M = 0.015
#: Joint friction of a locked object (N or N m): far beyond any robot.
LOCKED_FRICTION = 1e4
#: Prior errors are clipped at this many standard deviations.
PRIOR_CLIP_SIGMAS = 2.5


@dataclass(frozen=True, slots=True, eq=False)
class GroundTruth:
    """The true state of one articulated object (evaluation only).

    Attributes
    ----------
    joint_type : ``"prismatic"`` or ``"revolute"``.
    axis_point_world : (3,) metres, a point on the hinge axis (drawers: the closed front centre).
    axis_direction_world : (3,) unit vector; positive motion along / about it opens.
    limits : (lower, upper) metres or radians; 0 is closed.
    opening : current configuration, metres or radians.
    X_world_handle : the handle's grasp frame now; X_world_handle_closed : when closed.
    breakaway_force_n : force at the handle along the opening direction that starts motion.
    handle_lever_m : distance from the hinge axis to the handle (1 for drawers).
    """

    object_id: str
    kind: str
    hinge: str
    joint_type: str
    axis_point_world: FloatArray
    axis_direction_world: FloatArray
    limits: tuple[float, float]
    opening: float
    velocity: float
    X_world_handle: Pose
    X_world_handle_closed: Pose
    breakaway_force_n: float
    handle_lever_m: float
    handle_kind: str
    specular: bool


@dataclass(frozen=True, slots=True, eq=False)
class PriorObject:
    """An object as a prior map would have it: coarse poses with a few cm of error.

    Attributes
    ----------
    X_world_object : front frame (x out of the front, z up), with error.
    size : (width, height, depth) metres.
    X_world_handle : handle grasp frame (x out of the front, y along the bar), with error.
    """

    object_id: str
    kind: str
    X_world_object: Pose
    size: tuple[float, float, float]
    X_world_handle: Pose
    handle_kind: str
    specular: bool


class SimWorld:
    """A PyBullet world holding one kitchen (the robot is added by ``SimRobot``).

    Parameters
    ----------
    kitchen : the spec to build.
    seed : drives the prior map's errors (the robot has its own generator).
    time_step_s : physics step, seconds.
    client : an existing PyBullet client to build into (default: a new DIRECT one).
    renderer : ``"auto"``, ``"egl"`` or ``"tiny"``; the EGL plugin must be loaded before any
        body exists, so the world loads it (``self.renderer`` says which one is in use).
    """

    def __init__(
        self,
        kitchen: KitchenSpec,
        *,
        seed: int = 0,
        time_step_s: float = 1.0 / 240.0,
        client: int | None = None,
        renderer: str = "tiny",
    ) -> None:
        validate_kitchen(kitchen)
        self.kitchen = kitchen
        self.seed = int(seed)
        self.time_step_s = float(time_step_s)
        self._owns_client = client is None
        self.client = p.connect(p.DIRECT) if client is None else client
        self._tmp = tempfile.TemporaryDirectory(prefix="artimap-sim-")
        self._closed = False
        self.renderer = "tiny"
        self.time_s = 0.0
        self._external: dict[str, FloatArray] = {}
        try:
            self.renderer = enable_renderer(self.client, renderer)
            self._build()
        except Exception:
            self.close()
            raise

    # construction -------------------------------------------------------------------------------
    def _write(self, name: str, text: str) -> str:
        path = Path(self._tmp.name) / f"{name}.urdf"
        path.write_text(text, encoding="utf-8")
        return str(path)

    def _build(self) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.time_step_s,
            numSolverIterations=80,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        self.structure = p.loadURDF(
            self._write("structure", structure_urdf(self.kitchen)),
            useFixedBase=True,
            physicsClientId=c,
        )
        self.bodies: dict[str, int] = {}
        for i, obj in enumerate(self.kitchen.objects):
            X = obj.X_world_object()
            body = p.loadURDF(
                self._write(f"object{i}", object_urdf(obj)),
                basePosition=X.position.tolist(),
                baseOrientation=X.quaternion.tolist(),
                useFixedBase=True,
                physicsClientId=c,
            )
            # The default velocity motor would lock the joint: make it the Coulomb friction.
            p.setJointMotorControl2(
                body,
                0,
                p.VELOCITY_CONTROL,
                targetVelocity=0.0,
                force=obj.physics.friction,
                physicsClientId=c,
            )
            p.changeDynamics(
                body,
                HANDLE_LINK,
                lateralFriction=obj.handle.friction,
                spinningFriction=0.0,
                rollingFriction=0.0,
                physicsClientId=c,
            )
            p.changeDynamics(
                body, MOVING_LINK, linearDamping=0.0, angularDamping=0.0, physicsClientId=c
            )
            self.bodies[obj.object_id] = body
        self._specs = {o.object_id: o for o in self.kitchen.objects}
        # room doors (evaluation: ``self.doors.state(door_id)``)
        self.doors = RoomDoors(self.kitchen.doors, c, self._write)
        self.specular_handles = frozenset(
            self.bodies[o.object_id] for o in self.kitchen.objects if o.handle.specular
        )

    # physics ------------------------------------------------------------------------------------
    def joint_force(self, obj: ArticulatedSpec, q: float, dq: float) -> float:
        """Spring, detent and damping force (N or N m) the object's mechanism applies at (q, dq)."""
        ph = obj.physics
        force = -ph.damping * dq
        if q > 0.0:
            force -= ph.spring_preload + ph.spring_stiffness * q
        if q < ph.detent_range:
            force -= ph.detent * min(1.0, 1.0 - q / ph.detent_range)
        return force

    def pre_step(self) -> None:
        """Apply the mechanisms' joint forces and any external test forces for one step."""
        c = self.client
        for object_id, body in self.bodies.items():
            obj = self._specs[object_id]
            q, dq = p.getJointState(body, 0, physicsClientId=c)[:2]
            p.setJointMotorControl2(
                body, 0, p.TORQUE_CONTROL, force=self.joint_force(obj, q, dq), physicsClientId=c
            )
            ext = self._external.get(object_id)
            if ext is not None:
                pos = p.getLinkState(body, HANDLE_LINK, physicsClientId=c)[4]
                p.applyExternalForce(
                    body, HANDLE_LINK, ext.tolist(), pos, p.WORLD_FRAME, physicsClientId=c
                )
        self.doors.pre_step()

    def step(self) -> None:
        """One physics step of the kitchen alone (``SimRobot`` steps robot and kitchen together)."""
        self.pre_step()
        p.stepSimulation(physicsClientId=self.client)
        self.time_s += self.time_step_s

    # evaluation interface --------------------------------------------------------------------------
    def _spec(self, object_id: str) -> ArticulatedSpec:
        return self.kitchen.object(object_id)

    def opening(self, object_id: str) -> float:
        """Current configuration of an object (metres or radians, 0 closed)."""
        body = self.bodies[self._spec(object_id).object_id]
        return float(p.getJointState(body, 0, physicsClientId=self.client)[0])

    def set_opening(self, object_id: str, q: float) -> None:
        """Teleport an object to configuration ``q`` (at rest); evaluation and tests only."""
        obj = self._spec(object_id)
        lo, hi = obj.limits
        if not lo <= q <= hi:
            raise InvalidInputError(
                f"opening of {obj.object_id} must lie in [{lo}, {hi}] (got {q})"
            )
        p.resetJointState(self.bodies[obj.object_id], 0, float(q), 0.0, physicsClientId=self.client)

    def set_locked(self, object_id: str, locked: bool) -> None:
        """Lock an object in place (a jammed or locked door) or release it to its friction."""
        obj = self._spec(object_id)
        force = LOCKED_FRICTION if locked else obj.physics.friction
        p.setJointMotorControl2(
            self.bodies[obj.object_id],
            0,
            p.VELOCITY_CONTROL,
            targetVelocity=0.0,
            force=force,
            physicsClientId=self.client,
        )

    def set_external_force(self, object_id: str, force_world: FloatArray | None) -> None:
        """Push on an object's handle with ``force_world`` (3,) N every step until cleared (None)."""
        obj = self._spec(object_id)
        if force_world is None:
            self._external.pop(obj.object_id, None)
        else:
            self._external[obj.object_id] = np.array(force_world, dtype=np.float64).reshape(3)

    def handle_pose(self, object_id: str) -> Pose:
        """True grasp frame of the object's handle in the world, now."""
        body = self.bodies[self._spec(object_id).object_id]
        st = p.getLinkState(
            body, HANDLE_LINK, computeForwardKinematics=True, physicsClientId=self.client
        )
        return Pose(np.array(st[4]), np.array(st[5]))

    def opening_direction_world(self, object_id: str) -> FloatArray:
        """(3,) unit direction in which the handle moves when the object starts to open."""
        obj = self._spec(object_id)
        X = obj.X_world_object()
        if obj.joint_type == "prismatic":
            return np.asarray(X.rotation_matrix()[:, 0])
        origin, axis = obj.joint_frame()
        r = obj.handle.X_object_handle().position - np.array(origin)
        t = np.cross(np.array(axis), r)
        return np.asarray(X.rotation_matrix() @ (t / np.linalg.norm(t)))

    def ground_truth(self, object_id: str) -> GroundTruth:
        """The true joint and state of an object (evaluation only)."""
        obj = self._spec(object_id)
        X = obj.X_world_object()
        origin, axis = obj.joint_frame()
        q, dq = p.getJointState(self.bodies[obj.object_id], 0, physicsClientId=self.client)[:2]
        return GroundTruth(
            object_id=obj.object_id,
            kind=obj.kind,
            hinge=obj.hinge,
            joint_type=obj.joint_type,
            axis_point_world=X.transform_points([origin])[0],
            axis_direction_world=X.rotation_matrix() @ np.array(axis),
            limits=obj.limits,
            opening=float(q),
            velocity=float(dq),
            X_world_handle=self.handle_pose(obj.object_id),
            X_world_handle_closed=X @ obj.handle.X_object_handle(),
            breakaway_force_n=obj.breakaway_force_n(),
            handle_lever_m=obj.handle_lever_m(),
            handle_kind=obj.handle.kind,
            specular=obj.handle.specular,
        )

    def prior_map(self, *, seed: int | None = None) -> tuple[PriorObject, ...]:
        """Every object as a prior map would have it, with seeded errors of a few cm.

        The errors depend only on ``seed`` (default: the world's seed) and the object's
        place in the spec, never on how the simulation has run.
        """
        rng = np.random.default_rng([self.seed if seed is None else int(seed), 7])
        out = []

        def err(sigma: float, n: int) -> FloatArray:
            e = sigma * rng.standard_normal(n)
            return np.clip(e, -PRIOR_CLIP_SIGMAS * sigma, PRIOR_CLIP_SIGMAS * sigma)

        for obj in self.kitchen.objects:
            X_true = obj.X_world_object()
            d_yaw = float(err(PRIOR_YAW_SIGMA_RAD, 1)[0])
            X_obj = Pose.from_xyz_rpy(
                X_true.position + err(PRIOR_POSITION_SIGMA_M, 3), (0.0, 0.0, obj.yaw + d_yaw)
            )
            X_handle_true = X_true @ obj.handle.X_object_handle()
            X_handle = Pose(
                X_handle_true.position + err(PRIOR_HANDLE_SIGMA_M, 3),
                (Pose.from_xyz_rpy((0, 0, 0), (0, 0, d_yaw)) @ X_handle_true).quaternion,
            )
            out.append(
                PriorObject(
                    object_id=obj.object_id,
                    kind=obj.kind,
                    X_world_object=X_obj,
                    size=(obj.width_m, obj.height_m, obj.depth_m),
                    X_world_handle=X_handle,
                    handle_kind=obj.handle.kind,
                    specular=obj.handle.specular,
                )
            )
        return tuple(out)

    # lifetime -------------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect (if this world owns the client) and delete the generated URDFs."""
        if self._closed:
            return
        self._closed = True
        if self._owns_client:
            quiet = quiet_stdout() if self.renderer == "egl" else contextlib.nullcontext()
            with contextlib.suppress(p.error), quiet:
                p.disconnect(physicsClientId=self.client)
        self._tmp.cleanup()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
