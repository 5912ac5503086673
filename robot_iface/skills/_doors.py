"""Room doors by force sensing (after Jain & Kemp): align, touch, find the lever, twist, push.

Everything here runs on the ``Robot`` protocol: depth frames, forward/inverse kinematics,
the wrist wrench and base motion. Nothing reads simulator ground truth.

The sequence (``open_room_door``):

1. ``align_to_door``: look at the coarse point, fit a line to the door surface (the depth
   points in horizontal bands above and below the point, robust least squares) and place
   the base square in front of it.
2. ``touch_door``: move the closed gripper into the door above the point until the force
   exceeds ``contact_n``: the door surface's distance, measured by touch.
3. ``find_lever``: at the depth of a lever bar, sweep down over a small grid around the
   point until the bar pushes back.
4. ``probe_lever_ends``: press down on either side of the contact; the end that moves under
   ``limit_n`` is the free end (the lever direction). Both rigid: locked. Both move: not a
   lever.
5. ``twist_lever``: press the free end down along the direction opposite the contact force,
   re-estimated every ``direction_step_m``; done when the force exceeds ``limit_n`` (the
   lever's end stop), failed when it falls below ``lost_n`` (contact lost).
6. ``push_test``: keep the lever down and push ``push_test_m`` into the door. Pushable if
   the door surface moves away in the depth data and the force stays under ``limit_n``.
7. ``push_through``: push the leaf open with the hand, then drive through the doorway in
   steps while the arm holds the leaf aside. Stop (blocked) when the door needs more than
   ``limit_n``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from robot_iface.robot import BasePose, Robot
from robot_iface.skills._failure import FailureMode, SkillOutcome
from robot_iface.skills._motion import Motion, MotionConfig

__all__ = [
    "DoorConfig",
    "DoorResult",
    "DoorSurface",
    "fit_door_line",
    "open_room_door",
]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class DoorConfig:
    """Documented thresholds and distances of the room-door behaviours (SI units).

    Attributes
    ----------
    limit_n : force above which a press is "rigid", a twist is done and a push stops (the
        seed used 20 N on a weaker arm).
    lost_n : below this the contact is lost while twisting (seed: 2 N).
    twist_done_n : a twist is done (the lever at its end stop) when the contact force in the
        door plane exceeds this; a counterbalanced PR2-class arm presses down with only
        about 10-15 N at a handle, so it lies below ``limit_n``.
    contact_n : force that counts as touching a surface.
    standoff_m : distance of the base centre from the door surface after alignment.
    search_half_width_m, search_step_m : the touch search grid along the door around the point.
    search_above_m, search_below_m : the vertical sweep of the search, from above the point.
    lever_depth_m : distance in front of the door surface at which the search sweeps
        (the bar of a lever stands off the leaf by 4-7 cm).
    probe_offset_m : how far either side of the contact the ends are probed.
    probe_travel_m : a probed end that goes down this far under ``limit_n`` moves.
    lever_force_ratio : when both probed points go down, the free end is the one that took
        less force at 1 cm; if the other took less than this ratio times more, the part is
        not a lever.
    direction_step_m : the twist direction is re-estimated every this much motion.
    twist_travel_m : largest travel of a twist; twist_min_m : a twist is done only after
        this much travel (0 by default: 2 cm made the counter-clockwise pull door's hand
        catch under the returning lever in the safe stop; see docs/doors.md).
    push_test_m : depth of the pushability test; door_moved_m : the surface must move away by
        at least this much in the depth data.
    traverse_beyond_m : the base ends this far beyond the door plane.
    pass_offset_m : the base passes this far off the doorway's centre line, towards the
        free edge (the open leaf fills the hinge side).
    torso_height_m : torso lift while working at the handle.
    speed_m_s : speed of the equilibrium point during contact motions.
    """

    limit_n: float = 20.0
    lost_n: float = 2.0
    twist_done_n: float = 8.0
    contact_n: float = 4.0
    standoff_m: float = 0.72
    search_half_width_m: float = 0.06
    search_step_m: float = 0.03
    search_above_m: float = 0.06
    search_below_m: float = 0.12
    lever_depth_m: float = 0.06
    probe_offset_m: float = 0.06
    probe_travel_m: float = 0.025
    lever_force_ratio: float = 1.15
    direction_step_m: float = 0.02
    twist_travel_m: float = 0.12
    twist_min_m: float = 0.0
    push_test_m: float = 0.05
    door_moved_m: float = 0.02
    traverse_beyond_m: float = 0.6
    pass_offset_m: float = 0.08
    torso_height_m: float = 0.45
    speed_m_s: float = 0.06
    motion: MotionConfig = field(default_factory=lambda: MotionConfig(settle_s=0.15))


@dataclass(frozen=True, slots=True, eq=False)
class DoorSurface:
    """A door surface line fitted to depth points: a point on it and its normal (world).

    ``normal`` is horizontal and points towards the robot; ``tangent`` is horizontal along
    the door, to the robot's right when it faces the door (``cross(tangent, normal) = z``).
    """

    point: FloatArray
    normal: FloatArray
    rms_m: float
    n_points: int

    @property
    def tangent(self) -> FloatArray:
        """(3,) horizontal unit vector along the door, to the right of a person facing it."""
        n = self.normal
        return np.array([-n[1], n[0], 0.0])


@dataclass(frozen=True, slots=True, eq=False)
class DoorResult:
    """What happened at a room door and what was learned (everything from the robot's own sensing).

    Attributes
    ----------
    outcome : succeeded (through the doorway), or failed with ``failure_mode``.
    phase : the last phase reached (align, touch, find_lever, probe, twist, push_test,
        push, traverse, done).
    lever_direction : ``"clockwise"`` | ``"counter_clockwise"`` seen from the robot, or None.
    locked : True if both lever ends were rigid.
    pushable : True / False once tested, else None.
    opens : ``"push"`` once the push test moved the door, else None (pull doors are
        recognised only as not pushable).
    hinge : ``"left"`` | ``"right"`` as seen from the robot, or None.
    doorway_width_m : the leaf's width measured in the depth data, or None.
    X_world_handle : the lever's grasp frame found by touch (x out of the door), or None.
    surface : the fitted door surface.
    max_force_n : largest contact force seen.
    traversed : the base ended beyond the door plane.
    """

    outcome: SkillOutcome
    failure_mode: FailureMode | None
    phase: str
    lever_direction: str | None = None
    locked: bool = False
    pushable: bool | None = None
    opens: str | None = None
    hinge: str | None = None
    doorway_width_m: float | None = None
    X_world_handle: Pose | None = None
    surface: DoorSurface | None = None
    max_force_n: float = 0.0
    traversed: bool = False
    start_s: float = 0.0
    end_s: float = 0.0
    notes: tuple[str, ...] = ()


def fit_door_line(
    points_world: FloatArray, *, toward: FloatArray, inlier_m: float = 0.004
) -> DoorSurface:
    """Robust line fit (x-y) to door-surface points; ``toward`` orients the normal.

    Parameters
    ----------
    points_world : (N, 3) float64, metres, world frame; N >= 10.
    toward : (3,) a point on the robot's side (the normal points to it).

    Raises
    ------
    DegenerateDataError
        Fewer than 10 points.
    """
    from articulation.errors import DegenerateDataError

    pts = np.asarray(points_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 10:
        raise DegenerateDataError(
            f"a door line fit needs at least 10 points (got {pts.shape[0] if pts.ndim == 2 else 0})"
        )
    xy = pts[:, :2]
    # RANSAC over point pairs (a fixed seed: the fit is deterministic), then least squares:
    # a leaf recessed a few cm behind its wall must not tilt the line through both
    gen = np.random.default_rng(0)
    sub = xy[gen.choice(len(xy), size=min(len(xy), 3000), replace=False)]
    best, best_count = np.ones(len(xy), dtype=bool), -1
    for _ in range(150):
        i, j = gen.choice(len(sub), size=2, replace=False)
        d = sub[j] - sub[i]
        length = float(np.linalg.norm(d))
        if length < 0.2:
            continue
        normal2 = np.array([-d[1], d[0]]) / length
        count = int(np.sum(np.abs((sub - sub[i]) @ normal2) < inlier_m))
        if count > best_count:
            best_count = count
            best = np.abs((xy - sub[i]) @ normal2) < inlier_m
    mask = best
    sel = xy[mask]
    centre = sel.mean(axis=0)
    _, _, vt = np.linalg.svd(sel - centre, full_matrices=False)
    normal2 = np.array([-vt[0][1], vt[0][0]])
    if float((np.asarray(toward)[:2] - centre) @ normal2) < 0:
        normal2 = -normal2
    rms = float(np.sqrt(np.mean(((sel - centre) @ normal2) ** 2)))
    z = float(np.median(pts[mask, 2]))
    return DoorSurface(
        point=np.array([centre[0], centre[1], z]),
        normal=np.array([normal2[0], normal2[1], 0.0]),
        rms_m=rms,
        n_points=int(mask.sum()),
    )


class _DoorArm:
    """Cartesian contact motions of the gripper in front of a door (world frame)."""

    def __init__(
        self, robot: Robot, surface: DoorSurface, config: DoorConfig, rng: np.random.Generator
    ) -> None:
        self.robot = robot
        self.cfg = config
        self.motion = Motion(robot, rng=rng, config=config.motion)
        n, t = surface.normal, surface.tangent
        z_g = -n
        y_g = t
        x_g = np.cross(y_g, z_g)
        self.quat = Rotation.from_matrix(np.column_stack([x_g, y_g, z_g])).as_quat()
        self.max_force = 0.0

    def pose(self, point: FloatArray) -> Pose:
        return Pose(np.asarray(point, dtype=np.float64), self.quat)

    def position(self) -> FloatArray:
        return np.asarray(self.motion.X_world_gripper().position)

    def force_world(self) -> FloatArray:
        w = self.robot.wrist_wrench()
        R = self.motion.X_world_gripper().rotation_matrix()
        f = np.asarray(R @ np.asarray(w.force))
        self.max_force = max(self.max_force, float(np.linalg.norm(f)))
        return f

    def go(self, point: FloatArray) -> bool:
        """Planned joint move to a free-space pose (no contact expected)."""
        X_base = self.motion.to_base(self.pose(point))
        q = self.robot.inverse_kinematics(X_base)
        if q is None:
            return False
        return self.motion.move_joints(q)

    def line(
        self,
        target: FloatArray,
        *,
        stop: Callable[[FloatArray], bool] | None = None,
        speed: float | None = None,
    ) -> tuple[bool, bool]:
        """Straight equilibrium move; ``stop(force_world)`` ends it early. (reached, stopped)."""

        def check() -> bool:
            return stop is not None and stop(self.force_world())

        return self.motion.move_straight(
            self.pose(target), speed_m_s=speed or self.cfg.speed_m_s, stop=check if stop else None
        )


# phases ---------------------------------------------------------------------------------------
def _band_points(
    robot: Robot, point: FloatArray, *, lateral_m: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Depth points in horizontal bands above and below ``point``: (points, pixel indices)."""
    robot.point_head(point)
    frame = robot.capture(low_res=True)
    cam = frame.points_camera().reshape(-1, 3)
    idx = np.flatnonzero(np.isfinite(cam[:, 2]))
    pts = frame.X_world_camera.transform_points(cam[idx])
    d = pts - point
    dz = np.abs(d[:, 2])
    keep = (np.hypot(d[:, 0], d[:, 1]) < lateral_m) & (dz > 0.12) & (dz < 0.55)
    return pts[keep], idx[keep].astype(np.float64)


def align_to_door(
    robot: Robot, point_world: FloatArray, cfg: DoorConfig
) -> tuple[DoorSurface, FloatArray, tuple[float, float] | None] | None:
    """Fit the door surface near the point and place the base square in front of it.

    Returns (surface, band points after alignment, leaf span along the tangent relative to
    the point's projection, or None), or None if the door surface is not seen or the base
    cannot get there.
    """
    robot.set_torso_height(cfg.torso_height_m)
    for attempt in range(2):
        pts, _ = _band_points(robot, point_world)
        if len(pts) < 30:
            return None
        surface = fit_door_line(pts, toward=robot.base_pose().as_pose().position)
        n = surface.normal
        on = point_world - float((point_world - surface.point) @ n) * n
        target = on + cfg.standoff_m * n
        yaw = math.atan2(-n[1], -n[0])
        here = robot.base_pose()
        if attempt == 1 and math.hypot(here.x - target[0], here.y - target[1]) < 0.01:
            break
        if not robot.move_base(BasePose(float(target[0]), float(target[1]), yaw)):
            return None
    pts, _ = _band_points(robot, point_world)
    surface = fit_door_line(pts, toward=robot.base_pose().as_pose().position)
    # the leaf may be wider than one view: look along the door both ways for its extent
    views = [pts] + [
        _band_points(robot, point_world + side * 0.45 * surface.tangent)[0] for side in (-1, 1)
    ]
    both = np.concatenate(views)
    return surface, pts, _leaf_span(both, surface, point_world)


def _leaf_span(
    pts: FloatArray, surface: DoorSurface, point: FloatArray
) -> tuple[float, float] | None:
    """The leaf's extent along the tangent (relative to the point): the surface level the
    points around the point lie on, followed without gaps either way."""
    n, t = surface.normal, surface.tangent
    s = (pts - surface.point) @ n
    u = (pts - point) @ t
    near = np.abs(u) < 0.12
    if near.sum() < 5:
        return None
    level = float(np.median(s[near]))
    on_leaf = np.abs(s - level) < 0.012
    us = np.sort(u[on_leaf])
    if len(us) < 10:
        return None
    centre = int(np.searchsorted(us, 0.0))
    lo = hi = min(max(centre, 0), len(us) - 1)
    while lo > 0 and us[lo] - us[lo - 1] < 0.05:
        lo -= 1
    while hi < len(us) - 1 and us[hi + 1] - us[hi] < 0.05:
        hi += 1
    return float(us[lo]), float(us[hi])


class _Session:
    """One attempt at a door: the arm, the surface and everything learned so far."""

    def __init__(self, robot: Robot, cfg: DoorConfig, rng: np.random.Generator) -> None:
        self.robot = robot
        self.cfg = cfg
        self.rng = rng
        self.phase = "align"
        self.notes: list[str] = []
        self.learned: dict[str, object] = {}
        self.arm: _DoorArm | None = None
        self.start_s = robot.now()

    def result(self, mode: FailureMode | None, **extra: object) -> DoorResult:
        values = {**self.learned, **extra}
        return DoorResult(
            outcome=SkillOutcome.SUCCEEDED if mode is None else SkillOutcome.FAILED,
            failure_mode=mode,
            phase=self.phase,
            max_force_n=self.arm.max_force if self.arm else 0.0,
            start_s=self.start_s,
            end_s=self.robot.now(),
            notes=tuple(self.notes),
            **values,  # type: ignore[arg-type]
        )

    def safe_stop(self) -> None:
        """Back the hand off the door, lift it clear and fold the arm; the base stays still."""
        if self.arm is None:
            return
        arm = self.arm
        surface = self.learned.get("surface")
        if isinstance(surface, DoorSurface):
            n = surface.normal
            for _ in range(3):  # back off in short straight moves (each may hit an IK limit)
                arm.line(arm.position() + 0.1 * n + np.array([0.0, 0.0, 0.02]), speed=0.08)
                if float((arm.position() - surface.point) @ n) > 0.25:
                    break
            if float((arm.position() - surface.point) @ n) <= 0.25:
                back = arm.position() + (0.3 - float((arm.position() - surface.point) @ n)) * n
                arm.go(back)
        arm.motion.safe_stop(None)


def _touch_along(  # noqa: PLR0917
    arm: _DoorArm,
    start: FloatArray,
    direction: FloatArray,
    travel: float,
    axis: FloatArray,
    threshold: float,
) -> FloatArray | None:
    """Move from ``start`` along ``direction`` until the force along ``axis`` exceeds
    ``threshold``; the gripper position at contact, or None."""
    hit: list[bool] = []

    def stop(f: FloatArray) -> bool:
        if float(f @ axis) > threshold:
            hit.append(True)
            return True
        return False

    arm.line(start + travel * direction, stop=stop, speed=0.03)
    return arm.position() if hit else None


def _press(arm: _DoorArm, at: FloatArray, cfg: DoorConfig) -> tuple[str, float]:
    """Press down at ``at`` (above a bar): (``"none"`` | ``"rigid"`` | ``"moves"``, the force
    it took to push the contact down by 1 cm, or inf)."""
    up = np.array([0.0, 0.0, 1.0])
    arm.line(at + 0.03 * up)
    contact = _touch_along(arm, at + 0.03 * up, -up, 0.08, up, cfg.contact_n)
    if contact is None:
        arm.line(at + 0.03 * up)
        return "none", math.inf
    z0 = float(contact[2])
    at_1cm: list[float] = []

    def stop(f: FloatArray) -> bool:
        if not at_1cm and z0 - float(arm.position()[2]) >= 0.01:
            at_1cm.append(float(f[2]))
        return float(np.linalg.norm(f)) > cfg.limit_n

    arm.line(contact - (cfg.probe_travel_m + 0.02) * up, stop=stop, speed=0.02)
    travel = z0 - float(arm.position()[2])
    _log.info(
        "pressed at %s: contact z %.3f, travel %.3f m, force at 1 cm %s",
        np.round(at, 3),
        z0,
        travel,
        at_1cm,
    )
    arm.line(contact + 0.04 * up)
    moved = travel >= cfg.probe_travel_m
    return ("moves" if moved else "rigid"), (at_1cm[0] if at_1cm else math.inf)


def _twist(
    arm: _DoorArm, start: FloatArray, surface: DoorSurface, cfg: DoorConfig
) -> tuple[str, float]:
    """Twist the lever down from ``start`` with force feedback: ("done"|"lost"|"short", travel)."""
    up = np.array([0.0, 0.0, 1.0])
    contact = _touch_along(arm, start + 0.03 * up, -up, 0.08, up, cfg.contact_n)
    if contact is None:
        return "lost", 0.0
    t = surface.tangent
    direction = -up
    travelled = 0.0
    state: dict[str, int | str] = {"low": 0, "why": ""}

    def stop(f: FloatArray) -> bool:
        fp = np.array([f @ t, f[2]])
        mag = float(np.linalg.norm(fp))
        if mag > cfg.twist_done_n:
            # the first contact's spike is not the end stop: done only after some travel
            if float(np.linalg.norm(arm.position() - contact)) < cfg.twist_min_m:
                return False
            state["why"] = "done"
            return True
        low = int(state["low"]) + 1 if mag < cfg.lost_n else 0
        state["low"] = low
        if low > 10:
            state["why"] = "lost"
            return True
        return False

    while travelled < cfg.twist_travel_m:
        here = arm.position()
        arm.line(here + cfg.direction_step_m * direction + 0.005 * direction, stop=stop, speed=0.03)
        travelled += float(np.linalg.norm(arm.position() - here))
        if state["why"]:
            return str(state["why"]), travelled
        f = arm.force_world()
        fp = float(f @ t) * t + float(f[2]) * up
        if float(np.linalg.norm(fp)) > cfg.lost_n:
            new = -fp / float(np.linalg.norm(fp))
            if float(new[2]) < -0.2:  # the lever turns down, never up
                direction = new
    return "short", travelled


def _depth_change(
    robot: Robot,
    look_at: FloatArray,
    before: FloatArray | None,
    surface: DoorSurface,
    span_u: tuple[float, float],
) -> tuple[FloatArray, float]:
    """Signed offset (along -normal, metres) of the leaf's points from the fitted surface:
    the median over the leaf between ``span_u`` (tangent coordinates around ``look_at``)."""
    pts, _ = _band_points(robot, look_at, lateral_m=0.8)
    n, t = surface.normal, surface.tangent
    u = (pts - look_at) @ t
    s = -((pts - surface.point) @ n)
    sel = (
        (u > span_u[0])
        & (u < span_u[1])
        & (s > -0.03)
        & (s < 0.3)
        & (pts[:, 2] > look_at[2] + 0.15)
    )
    if sel.sum() < 5:
        return pts, 0.0
    return pts, float(np.median(s[sel]))


def open_room_door(
    robot: Robot,
    point_world: FloatArray,
    *,
    config: DoorConfig | None = None,
    rng: np.random.Generator,
    traverse: bool = True,
) -> DoorResult:
    """Open a room door from a coarse point near its lever and (optionally) drive through.

    Parameters
    ----------
    robot : the robot (``Robot`` protocol only).
    point_world : (3,) metres, world frame: a coarse point near the handle (a click).
    config : thresholds and distances (documented defaults).
    rng : seeded generator (joint-space planner).
    traverse : after opening, drive through the doorway.

    Returns
    -------
    DoorResult : outcome, failure mode and what was learned. Every failure ends with the
    hand backed off the door, the arm folded and the base still.
    """
    cfg = config or DoorConfig()
    point = np.asarray(point_world, dtype=np.float64).reshape(3)
    sess = _Session(robot, cfg, rng)
    try:
        return _run(sess, point, traverse)
    except Exception:
        sess.safe_stop()
        raise


def _run(sess: _Session, point: FloatArray, traverse: bool) -> DoorResult:
    robot, cfg = sess.robot, sess.cfg
    up = np.array([0.0, 0.0, 1.0])
    aligned = align_to_door(robot, point, cfg)
    if aligned is None:
        return sess.result(FailureMode.HANDLE_NOT_FOUND)
    surface, _, span = aligned
    sess.learned["surface"] = surface
    n, t = surface.normal, surface.tangent
    on = point - float((point - surface.point) @ n) * n
    arm = sess.arm = _DoorArm(robot, surface, cfg, sess.rng)
    # 2. touch the door above the point
    sess.phase = "touch"
    pre = on + 0.14 * n - 0.14 * up  # below the lever: its own reach is better there
    if not arm.go(pre):
        return _fail(sess, FailureMode.IK_FAILURE)
    contact = _touch_along(arm, pre, -n, 0.2, n, cfg.contact_n)
    if contact is None:
        return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
    face = on + float((contact - on) @ n) * n  # the door surface at the point, by touch
    arm.line(face + 0.12 * n - 0.14 * up)
    # 3. search the lever by touch
    sess.phase = "find_lever"
    depth = face + cfg.lever_depth_m * n
    found: FloatArray | None = None
    k = round(cfg.search_half_width_m / cfg.search_step_m)
    for j in sorted(range(-k, k + 1), key=abs):
        top = depth + j * cfg.search_step_m * t + cfg.search_above_m * up
        arm.line(top + 0.06 * n)
        arm.line(top)
        found = _touch_along(
            arm, top, -up, cfg.search_above_m + cfg.search_below_m, up, cfg.contact_n
        )
        arm.line(top)
        arm.line(top + 0.06 * n)
        if found is not None:
            break
    if found is None:
        return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
    _log.info("lever found by touch at %s", np.round(found, 3))
    arm.line(found + 0.04 * up + 0.06 * n)
    arm.line(found + 0.04 * up)
    # 4. which end moves
    sess.phase = "probe"
    ends: dict[int, tuple[str, float]] = {}
    for sd in (-1, 1):
        ends[sd] = _press(arm, found + sd * cfg.probe_offset_m * t, cfg)
        if ends[sd][0] == "none":  # beyond the bar's end: probe half as far out
            ends[sd] = _press(arm, found + sd * cfg.probe_offset_m / 2 * t, cfg)
    sess.notes.append(
        f"lever ends: left {ends[-1][0]} ({ends[-1][1]:.1f} N), "
        f"right {ends[1][0]} ({ends[1][1]:.1f} N)"
    )
    moving = [sd for sd, r in ends.items() if r[0] == "moves"]
    if len(moving) == 2:
        # both go down: a lever needs clearly less force at its free end than near its spindle
        lo_side = min(moving, key=lambda sd: ends[sd][1])
        hi_side = -lo_side
        if ends[hi_side][1] < cfg.lever_force_ratio * ends[lo_side][1]:
            sess.notes.append("both ends move alike: not a lever")
            return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
        moving = [lo_side]
    if not moving:
        if any(r[0] == "rigid" for r in ends.values()):
            sess.learned["locked"] = True
            return _fail(sess, FailureMode.LOCKED)
        return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
    side = moving[0]
    sess.learned["lever_direction"] = "clockwise" if side > 0 else "counter_clockwise"
    sess.learned["X_world_handle"] = Pose(found - 0.01 * up, arm.quat)
    if span is not None:
        lo, hi = span
        sess.learned["doorway_width_m"] = hi - lo
        u_found = float((found - point) @ t)
        # the free edge is the end of the leaf next to the lever
        sess.learned["hinge"] = "left" if abs(hi - u_found) < abs(u_found - lo) else "right"
    # 5. twist
    sess.phase = "twist"
    how, travel = _twist(arm, found + side * cfg.probe_offset_m * t, surface, cfg)
    sess.notes.append(f"twist {how} after {travel:.3f} m")
    if how != "done":
        return _fail(sess, FailureMode.CONTACT_LOST if how == "lost" else FailureMode.LOCKED)
    # 6. push test, holding the lever down
    sess.phase = "push_test"
    held = arm.position()
    look = face + 0.3 * up
    span_u = (-0.35, 0.35)
    _, before = _depth_change(robot, look, None, surface, span_u)
    pushed: list[float] = []

    def push_stop(f: FloatArray) -> bool:
        pushed.append(float(-(f @ n)))
        return float(f @ n) > cfg.limit_n

    arm.line(
        held - (cfg.lever_depth_m + cfg.push_test_m) * n - 0.01 * up, stop=push_stop, speed=0.03
    )
    _, after = _depth_change(robot, look, None, surface, span_u)
    moved = after - before
    sess.notes.append(f"push test: door surface moved {moved:.3f} m")
    if moved < cfg.door_moved_m:
        sess.learned["pushable"] = False
        return _fail(sess, FailureMode.NOT_PUSHABLE)
    sess.learned["pushable"] = True
    sess.learned["opens"] = "push"
    # 7. push the leaf open with the hand (above the lever), then drive through
    sess.phase = "push"
    here = arm.position()
    arm.line(here + 0.06 * n + 0.02 * up)
    arm.line(here + 0.06 * n - 0.12 * up)
    blocked: list[bool] = []

    def leaf_stop(f: FloatArray) -> bool:
        if float(f @ n) > cfg.limit_n:
            blocked.append(True)
            return True
        return False

    reach = here - 0.28 * n - 0.12 * up
    arm.line(reach, stop=leaf_stop, speed=0.05)
    if blocked:
        return _fail(sess, FailureMode.BLOCKED)
    if not traverse:
        sess.phase = "done"
        return _succeed(sess)
    sess.phase = "traverse"
    return _traverse(sess, face, span, point)


def _traverse(
    sess: _Session, face: FloatArray, span: tuple[float, float] | None, point: FloatArray
) -> DoorResult:
    robot, cfg, arm = sess.robot, sess.cfg, sess.arm
    assert arm is not None
    surface: DoorSurface = sess.learned["surface"]  # type: ignore[assignment]
    n, t = surface.normal, surface.tangent
    lo, hi = span if span is not None else (-0.45, 0.45)
    # the swung leaf fills the hinge side of the doorway: pass a little towards the free edge
    free_side = -1.0 if sess.learned.get("hinge") == "right" else 1.0
    centre = face + ((lo + hi) / 2 + free_side * cfg.pass_offset_m) * t
    centre = centre - float((centre - face) @ n) * n
    yaw = math.atan2(-n[1], -n[0])
    start = robot.base_pose()
    here = np.array([start.x, start.y, 0.0])
    lateral = float((centre - here) @ t)
    # slide sideways to the doorway's centre line, holding the arm (it keeps the leaf pushed)
    steps = max(1, int(abs(lateral) / 0.05))
    for i in range(1, steps + 1):
        p = here + (i / steps) * lateral * t
        if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw)):
            return _fail(sess, FailureMode.BLOCKED)
        if float(arm.force_world() @ n) > cfg.limit_n:
            return _fail(sess, FailureMode.BLOCKED)
    # drive through in steps; the arm, stiff in the base frame, pushes the leaf aside
    base0 = robot.base_pose()
    b0 = np.array([base0.x, base0.y, 0.0])
    distance = float((b0 - centre) @ n) + cfg.traverse_beyond_m
    steps = max(1, int(distance / 0.05))
    for i in range(1, steps + 1):
        p = b0 - (i / steps) * distance * n
        ok = robot.move_base(BasePose(float(p[0]), float(p[1]), yaw))
        if float(arm.force_world() @ n) > cfg.limit_n or not ok:
            sess.notes.append(f"stopped after {i * distance / steps:.2f} m of {distance:.2f} m")
            return _fail(sess, FailureMode.BLOCKED)
    sess.phase = "done"
    sess.learned["traversed"] = True
    arm.motion.controller.reset()
    return _succeed(sess)


def _fail(sess: _Session, mode: FailureMode) -> DoorResult:
    sess.safe_stop()
    return sess.result(mode)


def _succeed(sess: _Session) -> DoorResult:
    return sess.result(None)
