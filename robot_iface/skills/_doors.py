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
4. ``probe_lever_ends``: press down on either side of the contact (the fingers closed);
   the end that goes down before the force exceeds ``probe_rigid_n`` is the free end
   (the lever direction). Both rigid: locked. Both move alike: not a lever.
5. ``twist_lever``: find the bar's free end by touch, press the bar down inside it along
   the direction opposite the contact force, re-estimated every ``direction_step_m``;
   done when the hand is held at ``twist_done_n`` (the lever's end stop), failed when the
   force falls below ``lost_n`` (contact lost).
6. ``push_test``: keep the lever down and push ``push_test_m`` into the door. Pushable if
   the door surface moves away in the depth data and the force stays under ``stop_n``.
7. ``push_through``: push the leaf open along its arc about the hinge (a stall at
   ``stop_n`` short of ``push_open_rad``: blocked), then drive through the doorway in
   short base steps while the arm holds the leaf aside; the force guard stops (blocked)
   above ``traverse_stop_n``.
8. ``pull``: not pushable: twist again and drag the pressed lever along the hinge arc,
   pulling the leaf open to ``pull_open_rad``.
9. ``swing``: from a base pose out of the leaf's sweep, grasp the pulled leaf's free edge
   and swing it aside by turning the whole robot about the hinge (base steps, the arm
   held), then drive through the passage left between the leaf and the strike jamb.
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
from robot_iface.skills._geometry import Box, CollisionWorld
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
    limit_n : the contact force the behaviours must stay under (the seed's 20 N
        success/stop force); the peaks are reported per phase.
    stop_n : force at which a press counts as rigid and a push stops (blocked); contact
        motions stop advancing above it, so overshoot stays under ``limit_n``.
    traverse_stop_n : the drive through stops (blocked) above this force on the hand: a
        base step adds force in one go, so it lies further below ``limit_n``.
    stall_s : a contact motion held at ``stop_n`` this long ends where it is.
    filter_cycles : the wrist force is averaged over this many control cycles (a
        sensor's low-pass filter); decisions and the reported peaks use it, except the end
        probes, which tell the free end by the unfiltered force 1 cm down.
    lost_n : below this the contact is lost while twisting (seed: 2 N).
    twist_done_n : the twisting hand does not press harder than this (in the door plane);
        held there for ``stall_s`` the lever is at its end stop and the twist is done.
    contact_n : force that counts as touching a surface.
    standoff_m : distance of the base centre from the door surface after alignment.
    search_half_width_m, search_step_m : the touch search grid along the door around the point.
    search_above_m, search_below_m : the vertical sweep of the search, from above the point.
    lever_depth_m : distance in front of the door surface at which the search sweeps
        (the bar of a lever stands off the leaf by 4-7 cm).
    probe_touch_n : a probe's first touch of the bar (light: a free end gives way at ~2.5 N).
    probe_slip_n : a press that went down with less than this pushing back 1 cm down slid
        off the bar's end (a free end pushes back 2-5 N): nothing there.
    probe_offset_m : how far either side of the contact the ends are probed.
    probe_travel_m, probe_rigid_n : a probed end that goes down this far before the force
        exceeds ``probe_rigid_n`` moves, else it is rigid (a free end goes down under
        ~2-5 N; a light rigid press does not make a locked lever's hold creep).
    lever_force_ratio : when both probed points go down, the free end is the one that took
        less force at 1 cm down; if the other took less than this ratio
        times more, the part is not a lever.
    drift_m : when both probed points go down, the hand's summed drift along the door
        (it slides down the turning bar's slope) names the free end if it exceeds this.
    direction_step_m : the twist direction is re-estimated every this much motion.
    twist_travel_m : largest travel of a twist; twist_min_m : a twist is done only after
        this much travel; twist_speed_m_s : speed of the pressing hand; twist_offset_m :
        the hand presses this far from the lever's contact towards its free end.
    push_test_m : depth of the pushability test; door_moved_m : the surface must move away by
        at least this much in the depth data.
    push_open_rad : the hand pushes the leaf this far along its arc about the hinge (from
        the hinge side and the leaf's extent); stalled (no progress at ``stop_n``) more than
        0.05 rad short: blocked; at the arm's reach the drive through goes on.
    traverse_beyond_m : the base ends this far beyond the door plane.
    base_step_m, base_contact_step_m : base steps of the drive through (and the slide to
        the doorway's centre line) in free space and while the hand feels the leaf; the
        force guard checks the hand after each.
    pass_offset_m : the base passes this far off the doorway's centre line, towards the
        free edge (the open leaf fills the hinge side).
    torso_height_m : torso lift while working at the handle.
    speed_m_s : speed of the equilibrium point during contact motions.
    touch_speed_m_s : speed of a motion that ends at first contact, and of the probing
        presses (the impact's force grows with it: the equilibrium leads the hand).
    sweep_speed_m_s : speed of the downward sweeps that search the lever (it gives way).
    probe_speed_m_s, press_speed_m_s : speeds of the end probes' touch and press (the
        free end is told by the force 1 cm down, which depends on them).
    push_speed_m_s : speed of the hand pushing the leaf open; push_cap_n : the push along
        the hinge arc does not advance while the force exceeds this (a free leaf needs a
        few newtons; against a blocked one the fingertip contact chatters, so the cap sits
        well below ``limit_n``), and it slows down as the force approaches it.
    finger_close_n : the fingers are closed with this force before any contact (the
        closed fingertips are the probe).
    tip_search_m, twist_inset_m : the bar's free end is searched by touch from this far
        beyond the contact; the twist presses this far inside it.
    pull_press_n : a door that is not pushable is pulled open by its lever: the hand keeps
        the twisted lever down with this force (friction drags the lever along) ...
    pull_speed_m_s : ... moving along the arc about the hinge (from the hinge side and the
        leaf's extent) at this speed; the pull stops above ``stop_n`` along the arc.
    pull_open_rad : the pull ends (opened) at this opening of the leaf, radians; it
        counts as opened from 0.05 rad less (the hand lags its equilibrium).
    pull_moved_rad : the leaf counts as pulled (a pull door) once it opened this far.
    swing_base_radius_m, swing_base_lead_rad : a pulled-open leaf is swung further by its
        grasped free edge, the base this far from the hinge, facing it, this far ahead of
        the leaf on its arc (out of the leaf's sweep: the base's nearest point stays
        ~0.17 m beyond a 0.9 m leaf).
    swing_open_rad : the grasped edge is swung to this opening, radians; swing_min_rad :
        the drive through needs at least this much (and the passage left between the
        swung leaf and the strike jamb must clear the base).
    swing_step_rad : the swing turns the whole robot about the hinge (base steps, the arm
        held in the base frame) by this much per step, the force guard after each.
    edge_grasp_below_m : the free edge is grasped this far below the lever's height;
        edge_grasp_in_m : the finger pads overlap the edge by this much.
    base_half_width_m : half the base's width (the passage it needs, with
        ``pass_clearance_m`` on either side).
    """

    limit_n: float = 20.0
    stop_n: float = 14.0
    traverse_stop_n: float = 10.0
    stall_s: float = 0.4
    filter_cycles: int = 3
    lost_n: float = 2.0
    twist_done_n: float = 10.0
    contact_n: float = 4.0
    standoff_m: float = 0.72
    search_half_width_m: float = 0.06
    search_step_m: float = 0.03
    search_above_m: float = 0.06
    search_below_m: float = 0.12
    lever_depth_m: float = 0.06
    probe_touch_n: float = 1.5
    probe_slip_n: float = 1.0
    probe_offset_m: float = 0.06
    probe_travel_m: float = 0.025
    probe_rigid_n: float = 9.0
    lever_force_ratio: float = 1.15
    drift_m: float = 0.005
    direction_step_m: float = 0.02
    twist_travel_m: float = 0.12
    twist_min_m: float = 0.02
    twist_offset_m: float = 0.05
    twist_speed_m_s: float = 0.02
    push_test_m: float = 0.05
    door_moved_m: float = 0.02
    push_open_rad: float = 0.3
    traverse_beyond_m: float = 0.6
    pass_offset_m: float = 0.08
    base_step_m: float = 0.005
    base_contact_step_m: float = 0.0025
    torso_height_m: float = 0.45
    speed_m_s: float = 0.06
    touch_speed_m_s: float = 0.01
    sweep_speed_m_s: float = 0.02
    probe_speed_m_s: float = 0.03
    press_speed_m_s: float = 0.02
    push_speed_m_s: float = 0.025
    push_cap_n: float = 10.0
    finger_close_n: float = 20.0
    tip_search_m: float = 0.12
    twist_inset_m: float = 0.045
    pull_press_n: float = 8.0
    pull_speed_m_s: float = 0.02
    pull_open_rad: float = 0.35
    pull_moved_rad: float = 0.05
    swing_base_radius_m: float = 1.35
    swing_base_lead_rad: float = 0.45
    swing_open_rad: float = 1.5
    swing_min_rad: float = 1.3
    swing_step_rad: float = 0.01
    edge_grasp_below_m: float = 0.05
    edge_grasp_in_m: float = 0.025
    base_half_width_m: float = 0.28
    pass_clearance_m: float = 0.05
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
    outcome : succeeded (a push door: through the doorway, or open without ``traverse``;
        a pull door: pulled open), or failed with ``failure_mode``.
    phase : the last phase reached (align, touch, find_lever, probe, twist, push_test, pull,
        swing, push, traverse, done).
    lever_direction : ``"clockwise"`` | ``"counter_clockwise"`` seen from the robot, or None.
    locked : True if both lever ends were rigid, or the lever did not turn under the
        twisting hand (held at ``twist_done_n`` before ``twist_min_m``).
    pushable : True / False once tested, else None.
    opens : ``"push"`` once the push test moved the door, ``"pull"`` once pulling by the
        lever opened it, else None.
    hinge : ``"left"`` | ``"right"`` as seen from the robot, or None.
    doorway_width_m : the leaf's width measured in the depth data, or None.
    X_world_handle : the lever's grasp frame found by touch (x out of the door), or None.
    surface : the fitted door surface.
    max_force_n : largest contact force seen (sampled every control cycle of a contact motion).
    phase_peaks_n : the largest contact force per phase, (phase, newtons) in phase order.
    raw_peak_n : the largest unfiltered force sample (a contact's first-impact impulse).
    phase_times_s : robot-clock time spent per phase (phase, seconds), the safe stop
        counted in the phase that failed.
    traversed : the base ended beyond the door plane.
    opening_rad : a pulled door's opening reached by the pull (and the swing, if it ran),
        measured from the hand on the hinge arc (radians), or None.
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
    phase_peaks_n: tuple[tuple[str, float], ...] = ()
    raw_peak_n: float = 0.0
    phase_times_s: tuple[tuple[str, float], ...] = ()
    traversed: bool = False
    opening_rad: float | None = None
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
    """Cartesian contact motions of the gripper in front of a door (world frame).

    Every control cycle of a contact motion samples the wrist force, so ``peaks`` (the
    largest force per phase) is what the hand really felt, not only what a stop test saw.
    """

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
        self.phase = "touch"
        self.peaks: dict[str, float] = {}
        self.stalled = False
        self.raw_peak = 0.0
        self.raw_force = np.zeros(3)
        self._recent: list[FloatArray] = []

    def pose(self, point: FloatArray) -> Pose:
        return Pose(np.asarray(point, dtype=np.float64), self.quat)

    def position(self) -> FloatArray:
        return np.asarray(self.motion.X_world_gripper().position)

    def force_world(self) -> FloatArray:
        """The contact force on the hand now (world), low-passed over ``filter_cycles``.

        Decisions and the reported peaks use it (a wrist sensor's filter: a simulated
        contact's first impact is a one-step impulse); ``raw_force`` is the last unfiltered
        sample and ``raw_peak`` the largest one.
        """
        w = self.robot.wrist_wrench()
        R = self.motion.X_world_gripper().rotation_matrix()
        raw = np.asarray(R @ np.asarray(w.force))
        self.raw_peak = max(self.raw_peak, float(np.linalg.norm(raw)))
        self._recent.append(raw)
        del self._recent[: -self.cfg.filter_cycles * _SAMPLES_PER_CYCLE]
        f = np.mean(self._recent, axis=0)
        self.raw_force = raw
        mag = float(np.linalg.norm(f))
        self.max_force = max(self.max_force, mag)
        self.peaks[self.phase] = max(self.peaks.get(self.phase, 0.0), mag)
        return np.asarray(f)

    def go(
        self, point: FloatArray, world: CollisionWorld | None = None, *, roomy: bool = False
    ) -> bool:
        """Planned joint move to a free-space pose (no contact expected), clear of
        ``world`` if given. ``roomy``: of the IK solutions from a few fixed seeds, the one
        farthest from the joint limits (contact motions follow from there)."""
        X_base = self.motion.to_base(self.pose(point))
        q = self.robot.inverse_kinematics(X_base)
        if roomy:
            lo, hi = (np.asarray(v, dtype=np.float64) for v in self.robot.arm_joint_limits())
            mid = (lo + hi) / 2

            def room(x: FloatArray | None) -> float:
                return -1.0 if x is None else float(np.min(np.minimum(x - lo, hi - x)))

            for k in range(6):
                seed = mid + 0.25 * (hi - lo) * np.sin(np.arange(1, len(mid) + 1) * (k + 1.0))
                alt = self.robot.inverse_kinematics(X_base, q_seed=seed)
                if room(alt) > room(q):
                    q = alt
        if q is None:
            return False
        return self.motion.move_joints(q, world=world)

    def straight(
        self, target: FloatArray, *, stop: Callable[[FloatArray], bool], speed: float
    ) -> bool:
        """A plain straight equilibrium move; ``stop(raw force)`` each cycle. True if it
        ended at the force cap: the filtered force above ``stop_n``, in any direction (the
        cap of every contact motion, so an impact stays under ``limit_n``).

        The end probes use it: the free end is told by the unfiltered force 1 cm down.
        """
        capped: list[bool] = []

        def check() -> bool:
            f = self.force_world()
            if float(np.linalg.norm(f)) > self.cfg.stop_n:
                capped.append(True)
                return True
            return stop(self.raw_force)

        self.motion.move_straight(self.pose(target), speed_m_s=speed, stop=check)
        return bool(capped)

    def cycle(self) -> None:
        """One control cycle of physics, the wrist force sampled in its middle too (the
        filter sees ``_SAMPLES_PER_CYCLE`` samples per cycle: a chattering contact's
        one-step impulses are averaged over the filter's time, not taken as its value)."""
        dt = self.cfg.motion.dt_s / _SAMPLES_PER_CYCLE
        for k in range(_SAMPLES_PER_CYCLE):
            self.robot.step(dt)
            if k < _SAMPLES_PER_CYCLE - 1:
                self.force_world()

    def step(self, seconds: float | None = None) -> None:
        """One control cycle (or ``seconds`` of them) holding the equilibrium, force sampled."""
        dt = self.cfg.motion.dt_s
        t_end = self.robot.now() + (seconds if seconds is not None else dt)
        while True:
            self.motion.controller.hold()
            self.robot.step(dt)
            self.force_world()
            if self.robot.now() >= t_end - 1e-9:
                return

    def line(
        self,
        target: FloatArray,
        *,
        stop: Callable[[FloatArray], bool] | None = None,
        speed: float | None = None,
        cap_n: float | None = None,
        settle_s: float | None = None,
        guard_n: float | None = None,
    ) -> tuple[bool, bool]:
        """Straight equilibrium move; ``stop(force_world)`` ends it early. (reached, stopped).

        ``guard_n``: the move also ends (stopped) when the whole force exceeds it, in any
        direction (the cap only holds the force against the motion: a hand moving over a
        bar may be pushed across it).

        The equilibrium advances by ``speed * dt`` per control cycle; while the force against
        the motion exceeds ``cap_n`` (default ``stop_n``) it does not advance (and backs off
        by one step), so a stiff contact cannot build up much more force than the cap. If it
        stays above the cap for ``stall_s`` the move ends there (``stalled`` is set). The
        force is sampled every cycle.
        """
        cfg = self.cfg
        dt = cfg.motion.dt_s
        v = speed or cfg.speed_m_s
        cap = cfg.stop_n if cap_n is None else cap_n
        self.stalled = False
        goal = np.asarray(target, dtype=np.float64)
        ctrl = self.motion.controller
        ctrl.reset()
        if guard_n is not None:
            stop = _guarded(stop, guard_n)
        start = self.position()
        path = goal - start
        dist = float(np.linalg.norm(path))
        u = path / dist if dist > 1e-9 else np.zeros(3)
        s = 0.0
        step = v * dt
        stalled, stall_limit = 0, round(cfg.stall_s / dt)
        t_end = self.robot.now() + 2.0 * dist / v + 2.0
        while s < dist:
            if self.robot.now() > t_end:  # pushed back and forth at the cap: end here
                self.stalled = True
                return False, False
            f = self.force_world()
            if stop is not None and stop(f):
                return False, True
            if -float(f @ u) > cap:
                s = max(0.0, s - step)
                stalled += 1
                if stalled > stall_limit:  # the contact does not give: end here, not reached
                    self.stalled = True
                    return False, False
            else:
                stalled = 0
                s = min(dist, s + step)
            if not ctrl.command(self.motion.to_base(self.pose(start + s * u))):
                return False, False
            self.cycle()
        end = start + s * u
        t_settle = self.robot.now() + (cfg.motion.settle_s if settle_s is None else settle_s)
        while self.robot.now() < t_settle:
            ctrl.command(self.motion.to_base(self.pose(end)))
            self.robot.step(dt)
            f = self.force_world()
            if stop is not None and stop(f):
                return False, True
        err = float(np.linalg.norm(self.position() - goal))
        return err < 0.02, False


def _guarded(
    stop: Callable[[FloatArray], bool] | None, limit_n: float
) -> Callable[[FloatArray], bool]:
    """``stop``, and also true when the whole force exceeds ``limit_n``."""

    def check(f: FloatArray) -> bool:
        if float(np.linalg.norm(f)) > limit_n:
            return True
        return stop is not None and stop(f)

    return check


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
        self._phase = "align"
        self.times: dict[str, float] = {}
        self.on_phase: Callable[[str], None] | None = None
        self._phase_start = robot.now()
        self.notes: list[str] = []
        self.learned: dict[str, object] = {}
        self.arm: _DoorArm | None = None
        self.start_s = robot.now()
        self.learned_twist_at = np.zeros(3)

    @property
    def phase(self) -> str:
        return self._phase

    @phase.setter
    def phase(self, value: str) -> None:
        now = self.robot.now()
        self.times[self._phase] = self.times.get(self._phase, 0.0) + now - self._phase_start
        self._phase_start = now
        self._phase = value
        if self.on_phase is not None:
            self.on_phase(value)
        if self.arm is not None:
            self.arm.phase = value

    def _times(self) -> tuple[tuple[str, float], ...]:
        times = dict(self.times)
        times[self._phase] = times.get(self._phase, 0.0) + self.robot.now() - self._phase_start
        return tuple(times.items())

    def result(self, mode: FailureMode | None, **extra: object) -> DoorResult:
        values = {**self.learned, **extra}
        return DoorResult(
            outcome=SkillOutcome.SUCCEEDED if mode is None else SkillOutcome.FAILED,
            failure_mode=mode,
            phase=self.phase,
            max_force_n=self.arm.max_force if self.arm else 0.0,
            phase_peaks_n=tuple(self.arm.peaks.items()) if self.arm else (),
            raw_peak_n=self.arm.raw_peak if self.arm else 0.0,
            phase_times_s=self._times(),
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
    speed: float | None = None,
) -> FloatArray | None:
    """Move from ``start`` along ``direction`` until the force along ``axis`` exceeds
    ``threshold``; the gripper position at contact, or None."""
    hit: list[bool] = []
    if float(np.linalg.norm(arm.position() - start)) > 0.005:
        arm.line(start)  # to the start first: a diagonal approach would touch elsewhere

    def stop(f: FloatArray) -> bool:
        if float(f @ axis) > threshold:
            hit.append(True)
            return True
        return False

    arm.line(start + travel * direction, stop=stop, speed=speed or arm.cfg.touch_speed_m_s)
    return arm.position() if hit else None


def _press(
    arm: _DoorArm, at: FloatArray, cfg: DoorConfig, t: FloatArray
) -> tuple[str, float, float]:
    """Press down at ``at`` (above a bar): (``"none"`` | ``"rigid"`` | ``"moves"``, the
    unfiltered force when the contact had gone 1 cm down, or inf, and how far the hand
    drifted along ``t`` while pressing).

    Every motion of a probe ends at the force cap (``stop_n``, in any direction). A press
    that went down without the bar pushing back 1 cm down (under ``probe_slip_n``) slid
    off the bar's end: ``"none"``, as if nothing were there.
    """
    up = np.array([0.0, 0.0, 1.0])
    n = np.array([t[1], -t[0], 0.0])
    cap = cfg.stop_n
    arm.line(at + 0.03 * up, guard_n=cap)
    hit: list[bool] = []

    def touch(f: FloatArray) -> bool:
        if float(f[2]) > cfg.probe_touch_n:
            hit.append(True)
            return True
        return False

    capped = arm.straight(at - 0.05 * up, stop=touch, speed=cfg.probe_speed_m_s)
    if not hit:
        # out first, then up: a hand that went down beside the bar's end would catch under
        # the bar going straight up
        _log.info("pressed at %s: no bar (%s)", np.round(at, 3), "capped" if capped else "free")
        arm.line(arm.position() + 0.05 * n, guard_n=cap)
        arm.line(at + 0.03 * up + 0.05 * n, guard_n=cap)
        return "none", math.inf, 0.0
    contact = arm.position()
    z0 = float(contact[2])
    samples: list[float] = []
    went: list[bool] = []

    def stop(f: FloatArray) -> bool:
        down = z0 - float(arm.position()[2])
        if not samples and down >= 0.01:
            samples.append(float(f[2]))
        # gone down far enough (it moves; pressing on would drive a free end into its
        # stop), or rigid
        if down >= cfg.probe_travel_m:
            went.append(True)
            return True
        return float(np.linalg.norm(f)) > cfg.probe_rigid_n

    arm.straight(contact - (cfg.probe_travel_m + 0.02) * up, stop=stop, speed=cfg.press_speed_m_s)
    travel = z0 - float(arm.position()[2])
    drift = float((arm.position() - contact) @ t)
    force = samples[0] if samples else math.inf
    _log.info(
        "pressed at %s: contact z %.3f, travel %.3f m, force at 1 cm %.1f N, drift %.3f m",
        np.round(at, 3),
        z0,
        travel,
        force,
        drift,
    )
    # out first, then up: a press near the free end may have slipped off the bar's tip,
    # and the returning lever is then above the hand
    arm.line(arm.position() + 0.005 * up, guard_n=cap)  # off the bar (a pressed lever stays put)
    arm.line(arm.position() + 0.05 * n, guard_n=cap)
    arm.line(contact + 0.04 * up + 0.05 * n, guard_n=cap)
    moved = bool(went) or travel >= cfg.probe_travel_m
    if moved and force < cfg.probe_slip_n:  # went down on nothing: slid off the bar's end
        return "none", math.inf, 0.0
    return ("moves" if moved else "rigid"), force, drift


def _bar_tip(
    arm: _DoorArm, found: FloatArray, side: int, surface: DoorSurface, cfg: DoorConfig
) -> FloatArray | None:
    """The lever bar's free end by touch: from ``tip_search_m`` beyond the contact on the
    free side, 1 cm below the bar's top, move along the door towards the contact until the
    bar's end face pushes back (along the bar: the lever does not turn). The end's position
    (world), or None."""
    n, t = surface.normal, surface.tangent
    up = np.array([0.0, 0.0, 1.0])
    d = float(side) * t
    start = found + cfg.tip_search_m * d - 0.01 * up
    arm.line(arm.position() + 0.06 * n)
    arm.line(start + 0.06 * n + 0.04 * up)
    arm.line(start + 0.04 * up)
    hit = _touch_along(arm, start, -d, cfg.tip_search_m, d, cfg.contact_n)
    arm.line(arm.position() + 0.03 * d)
    arm.line(arm.position() + 0.04 * up)
    if hit is None:
        return None
    return np.asarray(hit - _PAD_HALF_WIDTH_M * d)


#: Wrist force samples per control cycle in contact motions (the filter's window holds
#: ``filter_cycles`` times as many).
_SAMPLES_PER_CYCLE = 2

#: Half the width of the closed fingertips along the door (the pads), metres.
_PAD_HALF_WIDTH_M = 0.009


def _twist(
    arm: _DoorArm, start: FloatArray, surface: DoorSurface, cfg: DoorConfig
) -> tuple[str, float]:
    """Twist the lever down from ``start`` with force feedback: (how, travel).

    The hand presses along the direction opposite the contact force in the door plane,
    re-estimated every ``direction_step_m``. The equilibrium does not advance while that
    force exceeds ``twist_done_n``; held there for ``stall_s`` (the lever at its end stop)
    after at least ``twist_min_m`` of travel, the twist is ``"done"``; held there before
    (the lever does not turn) it ``"stalled"``. Below ``lost_n`` for 10 cycles the contact
    is ``"lost"``; ``twist_travel_m`` without an end stop is ``"short"``.
    """
    up = np.array([0.0, 0.0, 1.0])
    contact = _touch_along(arm, start + 0.03 * up, -up, 0.08, up, cfg.contact_n)
    if contact is None:
        return "lost", 0.0
    t = surface.tangent
    direction = -up
    travelled = 0.0
    low = [0]

    def lost(f: FloatArray) -> bool:
        mag = float(np.hypot(f @ t, f[2]))
        low[0] = low[0] + 1 if mag < cfg.lost_n else 0
        return low[0] > 10

    while travelled < cfg.twist_travel_m:
        here = arm.position()
        _, stopped = arm.line(
            here + (cfg.direction_step_m + 0.005) * direction,
            stop=lost,
            speed=cfg.twist_speed_m_s,
            cap_n=cfg.twist_done_n,
            settle_s=0.0,
        )
        travelled = float(np.linalg.norm(arm.position() - contact))
        _log.info(
            "twist: at %s travel %.3f force %s stalled %s",
            np.round(arm.position(), 3),
            travelled,
            np.round(arm.force_world(), 1),
            arm.stalled,
        )
        if stopped:
            return "lost", travelled
        if arm.stalled:
            return ("done" if travelled >= cfg.twist_min_m else "stalled"), travelled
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


def _leaf_depth(
    robot: Robot, look_at: FloatArray, surface: DoorSurface, span_u: tuple[float, float]
) -> tuple[float, int]:
    """Median depth (metres, along -normal) behind the closed face of the leaf's points
    around ``look_at`` above the lever (those up to 0.4 m behind), and how many there are
    (few: the leaf swung out of view)."""
    pts, _ = _band_points(robot, look_at, lateral_m=0.8)
    n, t = surface.normal, surface.tangent
    u = (pts - look_at) @ t
    s = -((pts - surface.point) @ n)
    sel = (
        (u > span_u[0])
        & (u < span_u[1])
        & (s > -0.03)
        & (s < 0.4)
        & (pts[:, 2] > look_at[2] + 0.15)
    )
    if sel.sum() == 0:
        return math.inf, 0
    return float(np.median(s[sel])), int(sel.sum())


def open_room_door(
    robot: Robot,
    point_world: FloatArray,
    *,
    config: DoorConfig | None = None,
    rng: np.random.Generator,
    traverse: bool = True,
    on_phase: Callable[[str], None] | None = None,
) -> DoorResult:
    """Open a room door from a coarse point near its lever and (optionally) drive through.

    Parameters
    ----------
    robot : the robot (``Robot`` protocol only).
    point_world : (3,) metres, world frame: a coarse point near the handle (a click).
    config : thresholds and distances (documented defaults).
    rng : seeded generator (joint-space planner).
    traverse : after opening, drive through the doorway.
    on_phase : called with the name of each phase as it starts (progress, timing).

    Returns
    -------
    DoorResult : outcome, failure mode and what was learned. Every failure ends with the
    hand backed off the door, the arm folded and the base still.
    """
    cfg = config or DoorConfig()
    point = np.asarray(point_world, dtype=np.float64).reshape(3)
    sess = _Session(robot, cfg, rng)
    sess.on_phase = on_phase
    if on_phase is not None:
        on_phase(sess.phase)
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
    # 2. touch the door above the point, the fingers closed: an open gripper's fingers
    # stand 4 cm either side of the hand's centre and would touch the bar there
    sess.phase = "touch"
    robot.close_gripper(force_n=cfg.finger_close_n)
    pre = on + 0.14 * n - 0.14 * up  # below the lever: its own reach is better there
    if not arm.go(pre, roomy=True):
        return _fail(sess, FailureMode.IK_FAILURE)
    near = on + 0.04 * n - 0.14 * up  # quickly to 4 cm in front of the fitted surface
    arm.line(near)
    contact = _touch_along(arm, near, -n, 0.2, n, cfg.contact_n)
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
        travel = cfg.search_above_m + cfg.search_below_m
        found = _touch_along(arm, top, -up, travel, up, cfg.contact_n, cfg.sweep_speed_m_s)
        arm.line(top)
        arm.line(top + 0.06 * n)
        if found is not None:
            break
    if found is None:
        return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
    # the sweep's contact_n may have pressed a free end down (it gives way at ~2.5 N):
    # touch the bar's top again from above, lightly (probe_touch_n), the lever at rest; a
    # hand moved in over a bar found too low would strike its front
    arm.line(top, guard_n=cfg.stop_n)
    rest: list[bool] = []

    def light(f: FloatArray) -> bool:
        if float(f[2]) > cfg.probe_touch_n:
            rest.append(True)
            return True
        return False

    arm.straight(found - 0.01 * up, stop=light, speed=cfg.probe_speed_m_s)
    if rest:
        found = arm.position()
    _log.info("lever found by touch at %s", np.round(found, 3))
    arm.line(found + 0.04 * up, guard_n=cfg.stop_n)
    # 4. which end moves
    sess.phase = "probe"
    sess.learned["X_world_handle"] = Pose(found - 0.01 * up, arm.quat)
    ends: dict[int, tuple[str, float, float]] = {}
    offsets: dict[int, float] = {}
    for sd in (-1, 1):
        offsets[sd] = cfg.probe_offset_m
        ends[sd] = _press(arm, found + sd * cfg.probe_offset_m * t, cfg, t)
        for part in (2, 4):  # beyond the bar's end: probe half as far out, then a quarter
            if ends[sd][0] != "none":
                break
            offsets[sd] = cfg.probe_offset_m / part
            ends[sd] = _press(arm, found + sd * offsets[sd] * t, cfg, t)
    for sd in (-1, 1):
        if ends[sd][0] == "none" and ends[-sd][0] == "rigid":
            # no bar that way beyond a quarter of probe_offset_m: the contact is near that
            # end of the bar. Pressed there, a free end goes down; a spindle's end or a
            # locked lever does not
            at_contact = _press(arm, found, cfg, t)
            sess.notes.append(f"at the contact: {at_contact[0]} ({at_contact[1]:.1f} N)")
            if at_contact[0] == "moves":
                ends[sd], offsets[sd] = at_contact, 0.01
            break
    sess.notes.append(
        f"lever ends: left {ends[-1][0]} ({ends[-1][1]:.1f} N, drift {ends[-1][2]:+.3f} m), "
        f"right {ends[1][0]} ({ends[1][1]:.1f} N, drift {ends[1][2]:+.3f} m)"
    )
    moving = [sd for sd, r in ends.items() if r[0] == "moves"]
    if len(moving) == 2:
        # both went down: the hand slid towards the free end on both (the bar's top slopes
        # down that way); without a clear drift, a lever needs clearly less force at its
        # free end than near its spindle
        drift = ends[-1][2] + ends[1][2]
        if abs(drift) >= cfg.drift_m:
            moving = [1 if drift > 0 else -1]
        else:
            lo_side = min(moving, key=lambda sd: ends[sd][1])
            if ends[-lo_side][1] < cfg.lever_force_ratio * ends[lo_side][1]:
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
    if span is not None:
        lo, hi = span
        sess.learned["doorway_width_m"] = hi - lo
        u_found = float((found - point) @ t)
        # the free edge is the end of the leaf next to the lever
        sess.learned["hinge"] = "left" if abs(hi - u_found) < abs(u_found - lo) else "right"
    # 5. twist
    sess.phase = "twist"
    arm.line(arm.position() + 0.03 * up)
    # press on the bar ``twist_inset_m`` inside its free end, found by touch (the turned bar
    # reaches less far out); without the end, at most 1 cm inside the free end's probe
    tip = _bar_tip(arm, found, side, surface, cfg)
    if tip is not None:
        sess.notes.append(f"lever tip {float((tip - found) @ t):+.3f} m from the contact")
        twist_at = found + (float((tip - found) @ t) - side * cfg.twist_inset_m) * t
    else:
        twist_at = found + side * min(cfg.twist_offset_m, offsets[side] - 0.01) * t
    sess.learned_twist_at = twist_at
    how, travel = _twist(arm, twist_at, surface, cfg)
    sess.notes.append(f"twist {how} after {travel:.3f} m")
    if how == "stalled":
        # the lever did not turn under the twisting hand: locked (the probes took a rigid
        # end for a free one), reported as such and stopped, nothing forced
        sess.learned["locked"] = True
        sess.learned["lever_direction"] = None  # from the mistaken end
        return _fail(sess, FailureMode.LOCKED)
    if how == "short":  # no end stop within twist_travel_m: not a lever
        return _fail(sess, FailureMode.HANDLE_NOT_FOUND)
    if how != "done":
        return _fail(sess, FailureMode.CONTACT_LOST)
    # 6. push test, holding the lever down
    sess.phase = "push_test"
    held = arm.position()
    look = face + 0.3 * up
    span_u = (-0.35, 0.35)
    _, before = _depth_change(robot, look, None, surface, span_u)
    pushed: list[float] = []

    def push_stop(f: FloatArray) -> bool:  # the whole force: the hand also holds the lever
        pushed.append(float(-(f @ n)))
        return float(np.linalg.norm(f)) > cfg.stop_n

    arm.line(
        held - (cfg.lever_depth_m + cfg.push_test_m) * n - 0.01 * up,
        stop=push_stop,
        speed=cfg.touch_speed_m_s,
    )
    _, after = _depth_change(robot, look, None, surface, span_u)
    moved = after - before
    sess.notes.append(f"push test: door surface moved {moved:.3f} m")
    if moved < cfg.door_moved_m:
        sess.learned["pushable"] = False
        return _pull(sess, face, span, point, traverse=traverse)
    sess.learned["pushable"] = True
    sess.learned["opens"] = "push"
    # 7. push the leaf open with the hand (above the lever), then drive through
    sess.phase = "push"
    here = arm.position()
    # let the lever return slowly under the hand (above its rest), then out and below it
    arm.line(here + 0.09 * up, speed=cfg.touch_speed_m_s)
    arm.line(here + 0.12 * n + 0.09 * up)
    arm.line(here + 0.12 * n - 0.12 * up)
    blocked: list[bool] = []

    def leaf_stop(f: FloatArray) -> bool:
        if float(f @ n) > cfg.stop_n or float(np.linalg.norm(f)) > cfg.stop_n:
            blocked.append(True)
            return True
        return False

    # below the twist point (where the hand was on the bar, not where the push test let it
    # slide to), 12 cm in front of the closed face
    below = sess.learned_twist_at - 0.12 * up
    start = below + (float((face - below) @ n) + 0.12) * n
    axis = _hinge_axis(sess, surface, span, point)
    arm.line(start)
    contact = _touch_along(arm, start, -n, 0.4, n, cfg.probe_touch_n)
    if contact is not None and axis is not None:
        # push the leaf along its arc about the hinge: a leaf that stops early (blocked)
        # stalls the hand at stop_n instead of letting it slide off its free edge
        turned, how = _arc(
            arm, axis, surface, cfg, out=-1.0, target_rad=cfg.push_open_rad,
            speed=cfg.push_speed_m_s, press_n=None,
        )  # fmt: skip
        sess.notes.append(f"push: leaf turned {turned:.3f} rad more by the hand ({how})")
        # held back at the cap short of the goal: blocked (at the arm's reach the drive
        # through pushes on, its force guard watching)
        if how == "stalled" and turned < cfg.push_open_rad - 0.05:
            return _fail(sess, FailureMode.BLOCKED)
    elif contact is None:
        sess.notes.append("push: the leaf is not in front of the hand (swung open)")
    else:
        arm.line(start - 0.34 * n, stop=leaf_stop, speed=cfg.push_speed_m_s)
        if blocked or arm.stalled:  # the leaf needs more than stop_n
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
    steps = max(1, math.ceil(abs(lateral) / cfg.base_step_m))
    for i in range(1, steps + 1):
        p = here + (i / steps) * lateral * t
        if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw)):
            return _fail(sess, FailureMode.BLOCKED)
        arm.step(0.05)
        if float(np.linalg.norm(arm.force_world())) > cfg.traverse_stop_n:
            return _fail(sess, FailureMode.BLOCKED)
    # drive through in steps; the arm, stiff in the base frame, pushes the leaf aside
    base0 = robot.base_pose()
    b0 = np.array([base0.x, base0.y, 0.0])
    distance = float((b0 - centre) @ n) + cfg.traverse_beyond_m
    # short steps in free space, shorter ones while the hand feels the leaf (the stiff arm
    # turns each step into force, ~8 N per cm against a blocked leaf): the force guard
    # stops the base before one step can carry the force past the limit
    done_m = 0.0
    force = arm.force_world()
    while done_m < distance - 1e-9:
        step = cfg.base_step_m
        if float(np.linalg.norm(force)) >= cfg.contact_n:
            step = cfg.base_contact_step_m
        done_m = min(distance, done_m + step)
        p = b0 - done_m * n
        ok = robot.move_base(BasePose(float(p[0]), float(p[1]), yaw))
        arm.step(0.05)
        force = arm.force_world()
        if float(np.linalg.norm(force)) > cfg.traverse_stop_n or not ok:
            sess.notes.append(f"stopped after {done_m:.2f} m of {distance:.2f} m")
            return _fail(sess, FailureMode.BLOCKED)
    sess.phase = "done"
    sess.learned["traversed"] = True
    arm.motion.controller.reset()
    return _succeed(sess)


def _hinge_axis(
    sess: _Session, surface: DoorSurface, span: tuple[float, float] | None, point: FloatArray
) -> FloatArray | None:
    """The hinge on the door's face line (world), from the leaf's extent and the hinge
    side, or None if either is unknown."""
    hinge = sess.learned.get("hinge")
    if span is None or hinge is None:
        return None
    lo, hi = span
    n, t = surface.normal, surface.tangent
    on = point - float((point - surface.point) @ n) * n
    return np.asarray(on + (lo if hinge == "left" else hi) * t)


def _pull(
    sess: _Session,
    face: FloatArray,
    span: tuple[float, float] | None,
    point: FloatArray,
    *,
    traverse: bool,
) -> DoorResult:
    """A door that did not move when pushed: twist the lever again and pull the leaf open
    by it, the hand pressing the lever down (friction drags it) along the arc about the
    hinge from the hinge side and the leaf's extent. Opened past ``pull_open_rad``: the
    door opens by pulling (``opens = "pull"``); not moved: ``not_pushable``."""
    cfg, arm = sess.cfg, sess.arm
    assert arm is not None
    surface: DoorSurface = sess.learned["surface"]  # type: ignore[assignment]
    n = surface.normal
    up = np.array([0.0, 0.0, 1.0])
    if _hinge_axis(sess, surface, span, point) is None:
        return _fail(sess, FailureMode.NOT_PUSHABLE)
    sess.phase = "pull"
    # back out of the push test slowly (the lever returns under the hand), then twist again
    here = arm.position()
    arm.line(here + 0.06 * up, speed=cfg.touch_speed_m_s)
    arm.line(here + 0.06 * up + (float((face - here) @ n) + 0.12) * n)
    how, travel = _twist(arm, sess.learned_twist_at, surface, cfg)
    sess.notes.append(f"pull: twist {how} after {travel:.3f} m")
    if how != "done":
        return _fail(sess, FailureMode.NOT_PUSHABLE)
    axis = _hinge_axis(sess, surface, span, point)
    if axis is None:
        return _fail(sess, FailureMode.NOT_PUSHABLE)
    opened, how = _arc(
        arm, axis, surface, cfg, out=1.0, target_rad=cfg.pull_open_rad,
        speed=cfg.pull_speed_m_s, press_n=cfg.pull_press_n,
    )  # fmt: skip
    sess.notes.append(f"pull: leaf opened {opened:.3f} rad by the lever ({how})")
    sess.learned["opening_rad"] = opened
    if opened < cfg.pull_moved_rad:
        return _fail(sess, FailureMode.NOT_PUSHABLE)
    sess.learned["opens"] = "pull"
    # let the lever go: lift slowly (it returns under the hand), then back off square to
    # the turned leaf and aside towards its free edge, clear of the leaf's sweep
    here = arm.position()
    arm.line(here + 0.06 * up, speed=cfg.touch_speed_m_s)
    along = here - axis  # along the turned leaf, hinge to lever
    along[2] = 0.0
    along = along / max(float(np.linalg.norm(along)), 1e-6)
    n_leaf = n - float(n @ along) * along  # the turned leaf's front normal
    n_leaf = n_leaf / max(float(np.linalg.norm(n_leaf)), 1e-6)
    arm.line(arm.position() + 0.12 * n_leaf + 0.02 * up)
    arm.line(arm.position() + 0.08 * along)
    if opened < cfg.pull_open_rad - 0.05:  # the hand lags its equilibrium a little
        return _fail(sess, FailureMode.BLOCKED)
    if traverse and span is not None:
        return _swing_through(sess, axis, span, face, opened)
    sess.phase = "done"
    sess.safe_stop()
    return _succeed(sess)


def _quat(z_g: FloatArray, y_g: FloatArray, *, up: bool = True) -> FloatArray:
    """The gripper orientation (x, y, z, w) with approach ``z_g`` and finger axis ``y_g``
    (flipped so that the hand's x axis points up, as in front of the door, or down)."""
    z_g = z_g / float(np.linalg.norm(z_g))
    y_g = y_g - float(y_g @ z_g) * z_g
    y_g = y_g / float(np.linalg.norm(y_g))
    x_g = np.cross(y_g, z_g)
    if (x_g[2] < 0) == up:
        y_g, x_g = -y_g, -x_g
    return np.asarray(Rotation.from_matrix(np.column_stack([x_g, y_g, z_g])).as_quat())


def _carry_point(robot: Robot) -> tuple[FloatArray, FloatArray]:
    """Where the hand is carried during base motions: 0.42 m in front of the base centre,
    0.95 m up, pointing forward (world position, orientation)."""
    b = robot.base_pose()
    fwd = np.array([math.cos(b.yaw), math.sin(b.yaw), 0.0])
    right = np.array([fwd[1], -fwd[0], 0.0])
    return np.array([b.x, b.y, 0.95]) + 0.42 * fwd, _quat(fwd, right)


def _carry(arm: _DoorArm, world: CollisionWorld | None = None) -> bool:
    """Tuck the hand in front of the base, inside its width (before a base motion); the
    planned motion keeps clear of ``world`` if given."""
    point, q = _carry_point(arm.robot)
    quat = arm.quat
    arm.quat = q
    try:
        return arm.go(point, world)
    finally:
        arm.quat = quat


def _swing_through(
    sess: _Session,
    axis: FloatArray,
    span: tuple[float, float],
    face: FloatArray,
    opened: float,
) -> DoorResult:
    """Swing a pulled-open leaf further by its free edge and drive through the doorway.

    The leaf stays where the pull left it (its hinge friction holds it). The base backs off,
    the arm tucked, to ``swing_base_radius_m`` from the hinge, ``swing_base_lead_rad`` ahead
    of the leaf on its arc and facing the hinge (out of the leaf's sweep); the depth data
    give the leaf's opening; the hand goes round the free edge and grasps it; then the
    whole robot turns about the hinge in ``swing_step_rad`` base steps, the arm held in the
    base frame, so the edge follows its arc to ``swing_open_rad`` (the force guard after
    each step). Released, the hand tucked, the base drives through the passage between the
    swung leaf and the strike jamb.
    """
    robot, cfg, arm = sess.robot, sess.cfg, sess.arm
    assert arm is not None
    surface: DoorSurface = sess.learned["surface"]  # type: ignore[assignment]
    n, t = surface.normal, surface.tangent
    lo, hi = span
    width = hi - lo
    d0 = t if sess.learned.get("hinge") == "left" else -t  # hinge -> free edge, closed
    hinge = np.array([axis[0], axis[1], axis[2] - cfg.edge_grasp_below_m])
    # the leaf opens about +z (sigma 1) or -z; the hand's x axis up for -z (a mirror image)
    sigma = 1.0 if float(np.cross(d0, n)[2]) > 0 else -1.0
    hand_up = sigma < 0

    def along(th: float) -> FloatArray:  # hinge -> free edge at opening th
        return np.asarray(math.cos(th) * d0 + math.sin(th) * n)

    def front(th: float) -> FloatArray:  # the leaf's front normal at opening th
        return np.asarray(math.cos(th) * n - math.sin(th) * d0)

    def angle_of(p: FloatArray) -> float:
        r = p - hinge
        return math.atan2(float(r @ n), float(r @ d0))

    def base_at(phi: float) -> BasePose:  # on the circle about the hinge, facing it
        p = hinge + cfg.swing_base_radius_m * along(phi)
        u = along(phi)
        return BasePose(float(p[0]), float(p[1]), math.atan2(-u[1], -u[0]))

    sess.phase = "swing"
    # 1. back off square to the wall, tuck the arm, to the swing pose ahead of the leaf
    here = robot.base_pose()
    out = np.array([here.x, here.y, 0.0]) + 0.3 * n
    if not robot.move_base(BasePose(float(out[0]), float(out[1]), here.yaw)):
        return _fail(sess, FailureMode.BLOCKED)
    if not _carry(arm):
        sess.notes.append("swing: no arm motion to the carry pose")
        return _fail(sess, FailureMode.IK_FAILURE)
    if not robot.move_base(base_at(opened + cfg.swing_base_lead_rad)):
        return _fail(sess, FailureMode.BLOCKED)
    # 2. the leaf in the depth data (a nearly free leaf gives way to a touch before it
    # pushes back): its front face's angle about the hinge
    seen = _leaf_angle_seen(robot, np.asarray(axis), d0, n, width, opened)
    if seen is None:
        sess.notes.append("swing: the pulled leaf is not seen where it was left")
        return _fail(sess, FailureMode.CONTACT_LOST)
    th = seen
    sess.notes.append(f"swing: leaf seen at {th:.3f} rad (pulled {opened:.3f})")
    # 3. round the edge (the fingers open) and grasp it: the pads overlap it by
    # edge_grasp_in_m
    robot.open_gripper()
    half = robot.gripper_width() / 2 + _PAD_THICK_M
    arm.quat = _quat(-along(th), front(th), up=hand_up)
    beyond = hinge + (width + 0.045) * along(th)
    pre = beyond + (half + 0.03) * front(th)
    world = _leaf_world(hinge, along(th), front(th), width)
    if not arm.go(pre + 0.1 * front(th), world, roomy=True):
        sess.notes.append("swing: the leaf's edge is out of reach")
        return _fail(sess, FailureMode.IK_FAILURE)
    arm.line(pre)
    arm.line(beyond - 0.02 * front(th))
    arm.line(
        hinge + (width - cfg.edge_grasp_in_m) * along(th) - 0.02 * front(th),
        stop=lambda f: float(f @ along(th)) > cfg.contact_n,
        speed=cfg.touch_speed_m_s * 2,
    )
    robot.close_gripper(force_n=cfg.finger_close_n)
    held_w = robot.gripper_width()
    if not 0.015 < held_w < 0.07:
        sess.notes.append(f"swing: the edge was not grasped (fingers at {held_w:.3f} m)")
        return _fail(sess, FailureMode.GRASP_FAILED)
    # 4. turn the robot about the hinge, the arm held: the edge follows its arc
    off = math.atan2(0.02, width - cfg.edge_grasp_in_m)  # the hand 2 cm behind the face
    b0 = robot.base_pose()
    phi0 = angle_of(np.array([b0.x, b0.y, hinge[2]]))
    reached, how = _swing(sess, base_at, phi0, lambda: angle_of(arm.position()) + off)
    sess.notes.append(f"swing: leaf swung to {reached:.3f} rad ({how})")
    sess.learned["opening_rad"] = reached
    # the hand turned with the robot: its line moves keep the orientation it has now
    arm.quat = np.asarray(arm.motion.X_world_gripper().quaternion)
    robot.open_gripper()
    arm.line(arm.position() + 0.08 * along(reached))
    arm.line(arm.position() + 0.1 * front(reached))
    arm.line(_carry_point(robot)[0])  # straight away from the leaf, then turned
    if reached < cfg.swing_min_rad:
        return _fail(sess, FailureMode.BLOCKED)
    # 5. the passage between the swung leaf (its thickness: the grasp) and the strike jamb
    leaf_reach = width * math.cos(reached) + held_w * math.sin(reached)
    room = (width - leaf_reach) / 2 - cfg.base_half_width_m
    sess.notes.append(f"swing: passage clearance {room:.3f} m either side")
    if room < cfg.pass_clearance_m:
        return _fail(sess, FailureMode.BLOCKED)
    if not _carry(arm, _leaf_world(hinge, along(reached), front(reached), width)):
        sess.notes.append("swing: no arm motion to the carry pose")
        return _fail(sess, FailureMode.IK_FAILURE)
    sess.phase = "traverse"
    # back out of the swung leaf's reach (the carried hand 0.3 m clear of its tip), then
    # over to the passage, square to the wall, and through
    centre = hinge + (leaf_reach + width) / 2 * d0
    here = robot.base_pose()
    b = np.array([here.x, here.y, 0.0])
    clear = max(float((b - hinge) @ n), width + 0.72)
    back = b + (clear - float((b - hinge) @ n)) * n
    start = centre + (clear - float((centre - hinge) @ n)) * n
    yaw = math.atan2(-n[1], -n[0])
    for p in (back, start):
        yaw_p = here.yaw if p is back else yaw
        if not robot.move_base(BasePose(float(p[0]), float(p[1]), yaw_p)):
            return _fail(sess, FailureMode.BLOCKED)
    return _drive_through(sess, face)


def _swing(
    sess: _Session,
    base_at: Callable[[float], BasePose],
    phi0: float,
    opening: Callable[[], float],
) -> tuple[float, str]:
    """Turn the robot about the hinge (base poses ``base_at(phi)`` from ``phi0``) in
    ``swing_step_rad`` steps, the arm held in the base frame, until ``opening()`` (the
    grasped edge's angle) reaches ``swing_open_rad``: (the opening reached; how it ended:
    ``"done"``, ``"blocked"`` (the force on the hand above ``stop_n``, or the base
    stopped), ``"lost"`` (the fingers closed on nothing) or ``"stalled"``)."""
    robot, cfg, arm = sess.robot, sess.cfg, sess.arm
    assert arm is not None
    arm.motion.controller.reset()
    arm.motion.controller.hold()
    th0 = opening()
    phi = phi0
    steps = math.ceil((cfg.swing_open_rad - th0) / cfg.swing_step_rad) + 20
    for _ in range(steps):
        if opening() >= cfg.swing_open_rad:
            return opening(), "done"
        phi += cfg.swing_step_rad
        if not robot.move_base(base_at(phi)):
            return opening(), "blocked"
        arm.step(0.03)
        f = arm.force_world()
        if float(np.linalg.norm(f)) > cfg.stop_n:
            return opening(), "blocked"
        if robot.gripper_width() < 0.01:
            return opening(), "lost"
    return opening(), "stalled"


def _leaf_angle_seen(  # noqa: PLR0917
    robot: Robot,
    axis: FloatArray,
    d0: FloatArray,
    n: FloatArray,
    width: float,
    guess: float,
) -> float | None:
    """The opening of a swung leaf seen in the depth data: the median angle about the hinge
    (``axis``, on the closed face line at the lever's height) of the points within 0.15 rad
    of ``guess`` on the leaf's inner part (0.25 m from the hinge to 3 cm short of its free
    edge), in the bands above and below the lever. None if fewer than 20 points."""
    look = axis + 0.6 * width * (math.cos(guess) * d0 + math.sin(guess) * n)
    pts, _ = _band_points(robot, look)
    r = pts - axis
    a, b = r @ d0, r @ n
    rad = np.hypot(a, b)
    ang = np.arctan2(b, a)
    sel = (rad > 0.25) & (rad < width - 0.03) & (np.abs(ang - guess) < 0.15)
    if int(sel.sum()) < 20:
        return None
    return float(np.median(ang[sel]))


def _leaf_world(
    hinge: FloatArray, along: FloatArray, front: FloatArray, width: float
) -> CollisionWorld:
    """The planner's obstacles near a swung leaf: the leaf ``width`` wide (5 cm thick, its
    front face on the line from the hinge along ``along``, 2 m tall) and the lever's zone
    in front of it near the free edge (at the height of ``hinge``)."""
    R = np.column_stack([along, front, np.cross(along, front)])
    if R[2, 2] < 0:
        R[:, 1] = -R[:, 1]
        R[:, 2] = -R[:, 2]
    centre = hinge + 0.5 * width * along - 0.025 * front
    centre[2] = 1.0
    quat = Rotation.from_matrix(R).as_quat()
    # the lever on the front face near the free edge (around the hinge point's height)
    lever = hinge + (width - 0.15) * along + 0.05 * front
    return CollisionWorld(
        [
            Box(Pose(centre, quat), np.array([width / 2, 0.025, 1.0])),
            Box(Pose(lever, quat), np.array([0.15, 0.05, 0.12])),
        ]
    )


#: Thickness of a finger pad across the fingers, metres (its outer face beyond the width).
_PAD_THICK_M = 0.009


def _drive_through(sess: _Session, face: FloatArray) -> DoorResult:
    """Drive the base through the doorway along -normal in ``base_step_m`` steps, beyond
    the door plane by ``traverse_beyond_m``; the force guard (hand) and the base's own
    contact stop it (blocked)."""
    robot, cfg, arm = sess.robot, sess.cfg, sess.arm
    assert arm is not None
    surface: DoorSurface = sess.learned["surface"]  # type: ignore[assignment]
    n = surface.normal
    yaw = math.atan2(-n[1], -n[0])
    base0 = robot.base_pose()
    b0 = np.array([base0.x, base0.y, 0.0])
    distance = float((b0 - face) @ n) + cfg.traverse_beyond_m
    done_m = 0.0
    while done_m < distance - 1e-9:
        done_m = min(distance, done_m + 4 * cfg.base_step_m)
        p = b0 - done_m * n
        ok = robot.move_base(BasePose(float(p[0]), float(p[1]), yaw))
        arm.step(0.02)
        if float(np.linalg.norm(arm.force_world())) > cfg.traverse_stop_n or not ok:
            sess.notes.append(f"stopped after {done_m:.2f} m of {distance:.2f} m")
            return _fail(sess, FailureMode.BLOCKED)
    sess.phase = "done"
    sess.learned["traversed"] = True
    arm.motion.controller.reset()
    return _succeed(sess)


def _arc(
    arm: _DoorArm,
    axis: FloatArray,
    surface: DoorSurface,
    cfg: DoorConfig,
    *,
    out: float,
    target_rad: float,
    speed: float,
    press_n: float | None,
) -> tuple[float, str]:
    """Move the hand along the arc about ``axis`` (a vertical hinge through it), the leaf
    with it, until it turned ``target_rad``: (the angle reached, radians from the hand;
    how it ended: ``"done"``, ``"stalled"``, ``"lost"``, ``"reach"`` (no IK solution for
    the next point) or ``"timeout"``).

    ``out`` = +1 swings the hand out of the door (a pull), -1 into it (a push). Each
    control cycle the equilibrium advances along the arc at ``speed`` unless the force
    against the motion, or the horizontal force, exceeds ``stop_n`` (then it goes back to
    3 mm behind the hand); no progress for ``stall_s`` + 0.6 s ends the motion (a hand
    pressed at the cap chatters around it, so the stall is told by progress, not force). With ``press_n`` the hand also keeps pressing a twisted lever down
    with that force (it sinks or rises), and contact lost (below ``lost_n`` for 10
    cycles) ends the motion.
    """
    robot, ctrl = arm.robot, arm.motion.controller
    dt = cfg.motion.dt_s
    n = surface.normal
    z = np.array([0.0, 0.0, 1.0])
    p0 = arm.position()
    r0 = p0 - axis
    r0[2] = 0.0
    radius = float(np.linalg.norm(r0))
    if radius < 0.2:
        return 0.0, "reach"
    # the sign of the turn that moves the hand along out * n
    sign = 1.0 if out * float(np.cross(z, r0) @ n) > 0 else -1.0
    d_theta = speed * dt / radius
    theta, press = 0.0, 0.005
    low = 0
    back = 0.003 / radius  # over the cap the equilibrium goes 3 mm behind the hand
    best, t_best = 0.0, robot.now()
    ctrl.reset()
    t_end = robot.now() + 2.0 * target_rad * radius / speed + 5.0
    height = float(p0[2])

    def turned() -> float:
        r = arm.position() - axis
        return math.atan2(float(np.cross(r0, r)[2]) * sign, float(r[:2] @ r0[:2]))

    how = "done"
    while theta < target_rad:
        if robot.now() > t_end:
            how = "timeout"
            break
        f = arm.force_world()
        c, s_ = math.cos(sign * theta), math.sin(sign * theta)
        tangent = sign * np.array([-s_ * r0[0] - c * r0[1], c * r0[0] - s_ * r0[1], 0.0]) / radius
        if press_n is not None:
            if float(f[2]) < cfg.lost_n:
                low += 1
                if low > 10:
                    how = "lost"
                    break
            else:
                low = 0
            press = float(np.clip(press + 1e-4 * (press_n - float(f[2])), 0.0, 0.012))
        # the force guard: the leaf (or the lever) pushing back harder than stop_n in the
        # horizontal puts the equilibrium back where the hand is (a step behind it), so the
        # force cannot build up while the hand waits for the stall
        now = robot.now()
        here = turned()
        if here > best + 0.005:  # progress: the hand turned on
            best, t_best = here, now
        elif now - t_best > cfg.stall_s + 0.6:  # no progress (pressed at the cap): end here
            how = "stalled"
            break
        cap = cfg.stop_n if press_n is not None else cfg.push_cap_n
        if -float(f @ tangent) > cap or float(np.hypot(f[0], f[1])) > cap:
            # a push holds the equilibrium at the hand (backing off would part the hand
            # from a blocked leaf, and the next approach strike it); a pull backs off
            theta = max(0.0, min(theta, here) - (back if press_n is not None else 0.0))
        elif press_n is None:
            # a push: out of contact at touch speed (a leaf that ran ahead may have stopped
            # at an obstacle), in contact ramped down towards the cap
            mag = float(np.linalg.norm(f))
            if mag < cfg.lost_n:
                theta += cfg.touch_speed_m_s * dt / radius
            else:
                theta += d_theta * max(0.2, 1.0 - mag / cap)
        else:
            theta += d_theta
        c, s_ = math.cos(sign * theta), math.sin(sign * theta)
        r = np.array([c * r0[0] - s_ * r0[1], s_ * r0[0] + c * r0[1], 0.0])
        eq = axis + r
        eq[2] = float(arm.position()[2]) - press if press_n is not None else height
        if not ctrl.command(arm.motion.to_base(arm.pose(eq))):
            how = "reach"
            break
        arm.cycle()
    return max(0.0, turned()), how


def _fail(sess: _Session, mode: FailureMode) -> DoorResult:
    sess.safe_stop()
    return sess.result(mode)


def _succeed(sess: _Session) -> DoorResult:
    return sess.result(None)
