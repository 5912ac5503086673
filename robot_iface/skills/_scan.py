"""Room scan skill: head sweep -> fronts and handles -> the prior map.

Uses only the ``Robot`` protocol (``base_pose``, ``point_head``, ``capture``) and ``mapping``;
never the simulator's ground truth. Imported by module path
(``robot_iface.skills._scan``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt

import mapping
from articulation._pose import Pose
from articulation.errors import InvalidInputError, NotFoundError
from knowledge import ArticulatedObjectRecord, HandleRecord, SemanticMap
from robot_iface.robot import BasePose, RGBDFrame, Robot

__all__ = [
    "HandleView",
    "ScanResult",
    "ScannedObject",
    "default_head_targets",
    "look_for_handle",
    "scan_room",
    "write_scan",
]

NOMINAL_DEPTH_M = 0.5
"""Body depth written for scanned objects (a scan sees only the front)."""


@dataclass(frozen=True, slots=True, eq=False)
class ScannedObject:
    """One scanned articulated object: its map records and how its front was found.

    Attributes
    ----------
    record : the object written to the map (kind guessed from the front's shape).
    handle : the handle written to the map.
    detection : the merged handle detection it came from.
    candidate : the door candidate that bounds its front, or ``None``.
    front : the individual front (``mapping.split_fronts``) around the handle, or ``None``.
        The record's front comes from the candidate, else this front, else it is a guess
        from the handle alone.
    """

    record: ArticulatedObjectRecord
    handle: HandleRecord
    detection: mapping.HandleDetection
    candidate: mapping.DoorCandidate | None
    front: mapping.FrontPlane | None = None


@dataclass(frozen=True, slots=True, eq=False)
class ScanResult:
    """Result of :func:`scan_room`.

    Attributes
    ----------
    layout : the fused room layout (floor, walls, fronts, ...), world frame.
    objects : one per distinct handle found, in map-write order.
    detections : every handle detection of every frame, before merging.
    candidates : every door candidate of every frame.
    frames : the captured RGB-D frames, one per head target.
    fronts : the individual fronts: the layout's fronts split along their seams
        (``mapping.split_fronts``); empty when ``split_fronts=False``.
    """

    layout: mapping.SceneLayout
    objects: tuple[ScannedObject, ...]
    detections: tuple[mapping.HandleDetection, ...]
    candidates: tuple[mapping.DoorCandidate, ...]
    frames: tuple[RGBDFrame, ...]
    fronts: tuple[mapping.FrontPlane, ...] = ()


def default_head_targets(
    robot: Robot, *, look_distance_m: float = 1.2, lateral_m: float = 0.8
) -> list[npt.NDArray[np.float64]]:
    """Head targets from the robot's own base pose: three low (0.5 m) across, one high (1.6 m).

    Returns
    -------
    list of (3,) float64, metres, world frame.
    """
    base = robot.base_pose()
    forward = np.array([np.cos(base.yaw), np.sin(base.yaw), 0.0])
    left = np.array([-forward[1], forward[0], 0.0])
    centre = np.array([base.x, base.y, 0.0]) + look_distance_m * forward
    targets = [centre + s * lateral_m * left + np.array([0.0, 0.0, 0.5]) for s in (1.0, 0.0, -1.0)]
    targets.append(centre + np.array([0.0, 0.0, 1.6]))
    return targets


def _same_handle(a: mapping.HandleDetection, b: mapping.HandleDetection, radius_m: float) -> bool:
    """Within ``radius_m``, or on the other's line within its half length + 3 cm.

    A long bar seen in part, or a post of a handle, is a short cluster on the same line.
    """
    d = b.X_world_handle.position - a.X_world_handle.position
    if float(np.linalg.norm(d)) <= radius_m:
        return True
    for h in (a, b):
        line = h.X_world_handle.rotation_matrix()[:, 2]
        along = abs(float(d @ line))
        across = float(np.linalg.norm(d - (d @ line) * line))
        if across <= 0.03 and along <= h.length_m / 2 + 0.03:
            return True
    return False


def _interior(det: mapping.HandleDetection, margin_m: float) -> bool:
    """The detection lies at least ``margin_m`` inside its front's border."""
    return bool(det.front.contains(det.X_world_handle.position[None, :], margin_m=margin_m)[0])


def _parallel(a: mapping.HandleDetection, b: mapping.HandleDetection) -> bool:
    """The two poses' lines point the same way (their end states then compare)."""
    za, zb = a.X_world_handle.rotation_matrix()[:, 2], b.X_world_handle.rotation_matrix()[:, 2]
    return float(za @ zb) > 0.9


def _merge(
    detections: Sequence[mapping.HandleDetection], radius_m: float
) -> list[mapping.HandleDetection]:
    """Greedy merge: best score (then longest) first; later detections of the same handle
    (:func:`_same_handle`) are dropped."""
    kept: list[mapping.HandleDetection] = []
    for det in sorted(detections, key=lambda d: (-d.score, -d.length_m)):
        if not any(_same_handle(det, k, radius_m) for k in kept):
            kept.append(det)
    return kept


def _grasp_pose(det: mapping.HandleDetection) -> Pose:
    """Detection frame (x normal, z along the line) -> map grasp frame (x normal, y along)."""
    R = det.X_world_handle.rotation_matrix()
    R_grasp = np.column_stack([R[:, 0], R[:, 2], -R[:, 1]])
    M = np.eye(4)
    M[:3, :3] = R_grasp
    M[:3, 3] = det.X_world_handle.position
    return Pose.from_matrix(M)


def _front_pose(normal: npt.NDArray[np.float64], position: npt.NDArray[np.float64]) -> Pose:
    x = np.array([normal[0], normal[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    M[:3, 3] = position
    return Pose.from_matrix(M)


def _bounding_candidate(
    det: mapping.HandleDetection, candidates: Sequence[mapping.DoorCandidate]
) -> mapping.DoorCandidate | None:
    """Largest candidate on the handle's front that contains the handle.

    Largest, because inner edges (a handle's shadow, a panel line) cut smaller rectangles
    out of a front, while a rectangle over two fronts is split by the gap between them and
    never becomes a candidate.
    """
    p = det.X_world_handle.position
    normal = det.front.normal
    inside = [
        c
        for c in candidates
        if c.contains(p)
        and float(np.dot(c.X_world_door.rotation_matrix()[:, 0], normal)) > 0.95
        and abs(float(det.front.signed_distance(c.X_world_door.position[None, :])[0])) < 0.05
    ]
    if not inside:
        return None
    return max(inside, key=lambda c: c.width_m * c.height_m)


def _own_front(
    det: mapping.HandleDetection, fronts: Sequence[mapping.FrontPlane]
) -> mapping.FrontPlane | None:
    """The individual front on the handle's plane whose polygon holds the handle."""
    p = det.X_world_handle.position[None, :]
    inside = [
        f
        for f in fronts
        if float(f.normal @ det.front.normal) > 0.99
        and abs(f.offset - det.front.offset) < 0.03
        and bool(f.contains(p)[0])
    ]
    return min(inside, key=lambda f: float(f.extent[0] * f.extent[1])) if inside else None


def scan_room(
    robot: Robot,
    smap: SemanticMap,
    kitchen_iri: str,
    *,
    head_targets: Sequence[npt.ArrayLike] | None = None,
    robot_name: str = "artimap",
    h_d: float = 0.1,
    merge_radius_m: float = 0.05,
    edge_margin_m: float = 0.03,
    write: bool = True,
    split_fronts: bool = True,
    look_up: bool = True,
    replace_prior: bool = False,
) -> ScanResult:
    """Scan the room from where the robot stands and write fronts and handles as the prior map.

    Points the head at each target, captures one frame each, fuses them
    (``mapping.scan_layout``), detects handles on every frame against the fused fronts
    (``mapping.detect_handles``) and door candidates (``mapping.detect_door_candidates``),
    merges detections of the same handle across frames (within ``merge_radius_m``, best
    score kept) and drops detections within ``edge_margin_m`` of a front's border (the
    edge of a counter top above a front looks like a bar). Each remaining handle becomes
    one object: its front is the largest door candidate around the handle when there is
    one, else a front of nominal size at the handle. The object kind is a guess from the
    front's shape: wider than tall -> ``"drawer"``, else ``"cabinet_door"``; without a
    candidate, a horizontal handle -> drawer, a vertical one -> cabinet door. All objects
    and handles are written in one transaction with ``smap.put`` (IRIs
    ``<kitchen_iri>/scan/object<i>`` and ``.../handle``).

    Parameters
    ----------
    robot : any ``Robot``; only ``base_pose``, ``point_head`` and ``capture`` are used.
    smap : the map to write into.
    kitchen_iri : the kitchen the objects belong to (created if missing).
    head_targets : (3,) points, metres, world frame; default :func:`default_head_targets`.
    robot_name : provenance of the write.
    h_d : handle depth bound passed to ``mapping.detect_handles``, metres.
    write : False to scan without writing to the map.
    split_fronts : split the layout's fronts along their seams (``mapping.split_fronts``);
        a handle without a bounding door candidate takes its front from them.
    look_up : when an individual front reaches the top border of a frame (a fridge or a
        tall unit continuing above the view), take one more frame looking above it and
        replace that front by the taller one the split finds with it
        (:func:`_look_above_cut_fronts`); the other fronts keep the first split.
    replace_prior : before writing, remove the kitchen's objects that no scan wrote (IRIs
        not under ``<kitchen_iri>/scan/``: a spec-written prior), with everything they own
        (``SemanticMap.remove``: handles, models, episodes), so the skills start from the
        scanned prior alone. Objects of an earlier scan are kept (and their IRIs may be
        written again). Off by default: learned models are not thrown away unasked.
    """
    targets = (
        default_head_targets(robot)
        if head_targets is None
        else [np.asarray(t, dtype=np.float64) for t in head_targets]
    )
    if len(targets) == 0:
        raise InvalidInputError("scan_room needs at least one head target (got none)")
    for t in targets:
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InvalidInputError(f"head targets must be finite (3,) points (got {t!r})")
    frames: list[RGBDFrame] = []
    for t in targets:
        robot.point_head(t)
        frames.append(robot.capture())
    layout = mapping.scan_layout(
        [(f.depth_m, f.intrinsics.matrix(), f.X_world_camera) for f in frames]
    )
    fronts = list(layout.fronts)
    detections: list[mapping.HandleDetection] = []
    candidates: list[mapping.DoorCandidate] = []
    for f in frames:
        K = f.intrinsics.matrix()
        if fronts:
            detections += mapping.detect_handles(
                f.depth_m, f.rgb, K, f.X_world_camera, fronts, h_d=h_d
            )
        candidates += mapping.detect_door_candidates(f.depth_m, f.rgb, K, f.X_world_camera)
    interior = [d for d in detections if _interior(d, edge_margin_m)]
    more_views: list[mapping.HandleDetection] = []
    merged = _merge(interior, merge_radius_m)
    merged.sort(key=lambda d: tuple(np.round(d.X_world_handle.position, 3)))
    single: tuple[mapping.FrontPlane, ...] = ()
    if split_fronts:
        # one handle per front: a region holding two handles is cut between them
        single = mapping.split_fronts(
            layout,
            [(f.depth_m, f.rgb, f.intrinsics.matrix(), f.X_world_camera) for f in frames],
            handles_world=np.array([d.X_world_handle.position for d in merged]).reshape(-1, 3),
        ).fronts
        if look_up:
            single, extra = _look_above_cut_fronts(robot, single, frames, merged)
            frames += extra
            # the extra frames are more views of the handles they show: for their kinds
            # only (the handles and their poses stay those of the scan's own frames)
            for f in extra if fronts else []:
                seen = mapping.detect_handles(
                    f.depth_m, f.rgb, f.intrinsics.matrix(), f.X_world_camera, fronts, h_d=h_d
                )
                more_views += [d for d in seen if _interior(d, edge_margin_m)]
    objects: list[ScannedObject] = []
    for i, det in enumerate(merged):
        # the kind from every view of this handle (a post is seen from some sides only)
        views = [det] + [
            d
            for d in [*interior, *more_views]
            if d is not det and _same_handle(det, d, merge_radius_m) and _parallel(det, d)
        ]
        handle_kind = mapping.combine_handle_kind(views)
        cand = _bounding_candidate(det, candidates)
        own = _own_front(det, single)
        normal = det.front.normal
        if cand is not None:
            width, height = cand.width_m, cand.height_m
            position = cand.X_world_door.position
            kind = "drawer" if width > height else "cabinet_door"
        elif own is not None:
            width, height = float(own.extent[0]), float(own.extent[1])
            position = own.X_world_plane.position
            kind = "drawer" if width > height else "cabinet_door"
        else:
            line = det.X_world_handle.rotation_matrix()[:, 2]
            vertical = abs(float(line[2])) > 0.7
            kind = "cabinet_door" if vertical else "drawer"
            width = max(det.length_m + 0.1, 0.3)
            height = 0.6 if vertical else 0.2
            p = det.X_world_handle.position
            position = p - float(det.front.signed_distance(p[None, :])[0]) * normal
        obj_iri = f"{kitchen_iri}/scan/object{i}"
        record = ArticulatedObjectRecord(
            obj_iri,
            kind,  # type: ignore[arg-type]
            kitchen_iri,
            _front_pose(normal, position),
            np.array([width, height, NOMINAL_DEPTH_M]),
            label=f"scanned {kind} {i}",
        )
        handle = HandleRecord(
            obj_iri + "/handle",
            obj_iri,
            handle_kind,
            _grasp_pose(det),
            specular=bool(det.specular),
            length=float(det.length_m),
        )
        objects.append(ScannedObject(record, handle, det, cand, own))
    if write:
        write_scan(smap, objects, kitchen_iri, robot_name=robot_name, replace_prior=replace_prior)
    return ScanResult(
        layout, tuple(objects), tuple(detections), tuple(candidates), tuple(frames), single
    )


def write_scan(
    smap: SemanticMap,
    objects: Sequence[ScannedObject],
    kitchen_iri: str,
    *,
    robot_name: str = "artimap",
    replace_prior: bool = False,
) -> list[str]:
    """Write scanned objects and their handles to the map (what :func:`scan_room` does
    with ``write=True``).

    With ``replace_prior``, the kitchen's objects no scan wrote (IRIs not under
    ``<kitchen_iri>/scan/``) are first removed with everything they own
    (``SemanticMap.remove``, its own transaction); then every object and handle is
    written in one ``smap.put``.

    Returns
    -------
    list of str : the IRIs of the removed spec-written objects (empty without
        ``replace_prior``).
    """
    prior: list[str] = []
    if replace_prior:
        scanned = f"{kitchen_iri}/scan/"
        try:
            old = [o.iri for o in smap.list_objects(kitchen=kitchen_iri)]
        except NotFoundError:
            old = []
        prior = [iri for iri in old if not iri.startswith(scanned)]
        if prior:
            smap.remove(*prior, robot=robot_name)
    if objects:
        smap.put(*[r for o in objects for r in (o.record, o.handle)], robot=robot_name)
    return prior


@dataclass(frozen=True, slots=True, eq=False)
class HandleView:
    """Result of :func:`look_for_handle`.

    Attributes
    ----------
    frame : the frame the detections come from.
    detections : every handle detection of that frame, best first.
    chosen : the detection nearest to the looked-at point, ``None`` if none lies within
        the search radius in any view.
    view : which view gave them: ``"as placed"``, ``"torso lowered"`` or ``"backed off"``
        (the first view when none found the handle).
    views_tried : how many frames were taken.
    """

    frame: RGBDFrame
    detections: tuple[mapping.HandleDetection, ...]
    chosen: mapping.HandleDetection | None
    view: str
    views_tried: int


def look_for_handle(
    robot: Robot,
    look_at_world: npt.ArrayLike,
    detect: Callable[[RGBDFrame], Sequence[mapping.HandleDetection]],
    *,
    capture: Callable[[], RGBDFrame] | None = None,
    max_distance_m: float = 0.15,
    back_off_m: float = 0.3,
) -> HandleView:
    """Look at an expected handle and detect it, looking again from a better view on a miss.

    The robot's own torso hides points far below its camera: from 1 m in front of a front,
    at the torso's default height, a handle lower than about 0.45 m lies behind the torso's
    top edge (the frame shows the torso, nearer than the sensor's range, as a band of
    missing depth where the handle should be). So when no detection lies within
    ``max_distance_m`` of ``look_at_world``, the robot looks again with the torso at its
    lowest (the camera 0.2 m lower looks at the handle less steeply), and then with the
    base backed off by ``back_off_m`` (straight away from the point, same heading). The
    torso and the base are put back where they were before returning, so a skill that
    follows starts from the same pose.

    Parameters
    ----------
    robot : any ``Robot`` (``base_pose``, ``move_base``, ``torso_height``,
        ``set_torso_height``, ``point_head``, ``capture``).
    look_at_world : (3,) the expected handle position, metres, world frame (from the map).
    detect : frame -> detections (e.g. ``mapping.detect_handles`` with the map's fronts).
    capture : takes one frame after the head is pointed (default ``robot.capture``).
    max_distance_m : a detection this close to ``look_at_world`` is the handle (as in
        ``mapping.closest_to``).
    back_off_m : how far the base backs off for the last view, metres (0: no such view).

    Returns
    -------
    HandleView : the first view with the handle, else the first view.
    """
    target = np.asarray(look_at_world, dtype=np.float64)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise InvalidInputError(f"look_at_world must be a finite (3,) point (got {target!r})")
    if not (max_distance_m > 0 and back_off_m >= 0):
        raise InvalidInputError(
            f"max_distance_m > 0 and back_off_m >= 0 must hold (got {max_distance_m}, {back_off_m})"
        )
    grab = robot.capture if capture is None else capture

    def look(view: str, tried: int) -> HandleView:
        robot.point_head(target)
        frame = grab()
        dets = tuple(detect(frame))
        chosen: mapping.HandleDetection | None = None
        if dets:
            dist = [float(np.linalg.norm(d.X_world_handle.position - target)) for d in dets]
            best = int(np.argmin(dist))
            if dist[best] <= max_distance_m:
                chosen = dets[best]
        return HandleView(frame, dets, chosen, view, tried)

    first = look("as placed", 1)
    if first.chosen is not None:
        return first
    torso0 = robot.torso_height()
    base0 = robot.base_pose()
    tried = 1
    try:
        robot.set_torso_height(0.0)
        if robot.torso_height() < torso0 - 0.01:
            tried += 1
            lowered = look("torso lowered", tried)
            if lowered.chosen is not None:
                return _with_tries(lowered, tried)
        if back_off_m > 0:
            away = np.array([base0.x - target[0], base0.y - target[1]])
            norm = float(np.hypot(*away))
            if norm > 1e-6:
                away /= norm
                goal = BasePose(
                    base0.x + back_off_m * float(away[0]),
                    base0.y + back_off_m * float(away[1]),
                    base0.yaw,
                )
                if robot.move_base(goal):
                    tried += 1
                    backed = look("backed off", tried)
                    if backed.chosen is not None:
                        return _with_tries(backed, tried)
        return _with_tries(first, tried)
    finally:
        now = robot.base_pose()
        turned = abs(math.remainder(now.yaw - base0.yaw, math.tau))
        if math.hypot(now.x - base0.x, now.y - base0.y) > 1e-3 or turned > 1e-3:
            robot.move_base(base0)
        if abs(robot.torso_height() - torso0) > 1e-4:
            robot.set_torso_height(torso0)


def _with_tries(view: HandleView, tried: int) -> HandleView:
    return HandleView(view.frame, view.detections, view.chosen, view.view, tried)


def _seen_at_top(front: mapping.FrontPlane, frames: Sequence[RGBDFrame], rows: int = 3) -> float:
    """Highest point (world z, m) of ``front`` seen in the top ``rows`` image rows of any
    frame (the front continues above that view), or NaN when no frame shows it there."""
    top = float("nan")
    for f in frames:
        pts = mapping.depth_to_points_world(
            f.depth_m[:rows], f.intrinsics.matrix(), f.X_world_camera
        )
        if len(pts) == 0:
            continue
        on = np.abs(front.signed_distance(pts)) < 0.02
        on &= front.contains(pts, margin_m=-0.03)
        if np.count_nonzero(on) >= 8:
            z = float(np.max(pts[on, 2]))
            top = z if not np.isfinite(top) or z > top else top
    return top


def _unseen_beyond(
    front: mapping.FrontPlane,
    frames: Sequence[RGBDFrame],
    side: str,
    *,
    beyond_m: float = 0.05,
    inset_m: float = 0.03,
    samples: int = 9,
) -> bool:
    """Whether no frame saw the front's plane just beyond one side of its polygon.

    ``side``: ``"low"`` / ``"high"`` (the -y / +y end in the front's plane frame) or
    ``"top"``. Points on the plane ``beyond_m`` past that side, spread along it (``inset_m``
    in from its ends), are seen by a frame that images them (inside the image, in front of
    the camera) with a depth there not nearer than they are by more than 3 cm (nothing in
    front of them). The side is unseen when most points are seen by no frame: the front
    may continue there.
    """
    yz = front.polygon_plane
    y0, y1 = float(yz[:, 0].min()), float(yz[:, 0].max())
    z0, z1 = float(yz[:, 1].min()), float(yz[:, 1].max())
    if side == "top":
        along = np.linspace(y0 + inset_m, y1 - inset_m, samples)
        local = np.column_stack([np.zeros(samples), along, np.full(samples, z1 + beyond_m)])
    else:
        y = y0 - beyond_m if side == "low" else y1 + beyond_m
        along = np.linspace(z0 + inset_m, z1 - inset_m, samples)
        local = np.column_stack([np.zeros(samples), np.full(samples, y), along])
    pts = front.from_plane(local)
    seen = np.zeros(samples, dtype=bool)
    for f in frames:
        h, w = f.depth_m.shape
        cam = f.X_world_camera.inverse().transform_points(pts)
        K = f.intrinsics.matrix()
        ahead = cam[:, 2] > 0.1
        z = np.where(ahead, cam[:, 2], 1.0)
        u = np.floor(K[0, 0] * cam[:, 0] / z + K[0, 2]).astype(np.int64)
        v = np.floor(K[1, 1] * cam[:, 1] / z + K[1, 2]).astype(np.int64)
        inside = ahead & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        d = np.full(samples, np.nan)
        d[inside] = f.depth_m[v[inside], u[inside]]
        with np.errstate(invalid="ignore"):
            seen |= inside & ~(d < cam[:, 2] - 0.03)
    return bool(np.count_nonzero(seen) < samples / 2)


def _look_above_cut_fronts(
    robot: Robot,
    fronts: Sequence[mapping.FrontPlane],
    frames: Sequence[RGBDFrame],
    handles: Sequence[mapping.HandleDetection],
    *,
    look_above_m: float = 0.35,
    look_beside_m: float = 0.3,
) -> tuple[tuple[mapping.FrontPlane, ...], list[RGBDFrame]]:
    """Fronts cut by the views, seen again from a frame looking where they continue.

    - Cut at a side: no frame saw the front's plane just beyond its left or right end
      (:func:`_unseen_beyond`; an upper cabinet seen in part from the one high frame). The
      head looks at the point ``look_beside_m`` beyond that end (both ends cut: the
      middle), at its middle height, or 15 cm above the highest point seen when it is cut
      at the top as well. The run planes are fused and split again with the scan's frames
      and these, and the front is replaced by the new front on its plane that continues it
      (:func:`_wider_front`).
    - Cut at the top only: the front is seen in the top rows of a frame (the scan's frames
      see a 1.85 m fridge only up to about 1.3 m). The head looks ``look_above_m`` above
      the highest point seen; the run planes are fused and split again with the scan's
      frames and these, and the front is replaced by the new front on its plane that
      continues it upwards (:func:`_taller_front`).

    Every other front keeps the first split (more frames, seen obliquely from the high
    view, add false seams elsewhere), and the two kinds of extra frames go to separate
    second splits.

    Returns
    -------
    (fronts, the extra frames taken).
    """
    top = [_seen_at_top(f, frames) for f in fronts]
    sides = [(_unseen_beyond(f, frames, "low"), _unseen_beyond(f, frames, "high")) for f in fronts]
    above: list[npt.NDArray[np.float64]] = []
    beside: list[npt.NDArray[np.float64]] = []

    def add(targets: list[npt.NDArray[np.float64]], t: npt.NDArray[np.float64]) -> None:
        if all(float(np.linalg.norm(t - o)) > 0.3 for o in [*above, *beside]):
            targets.append(t)

    for f, z_top, (low, high) in zip(fronts, top, sides, strict=True):
        yz = f.polygon_plane
        if low or high:
            y = 0.5 * float(yz[:, 0].min() + yz[:, 0].max())
            if low != high:
                y = (
                    float(yz[:, 0].min()) - look_beside_m
                    if low
                    else float(yz[:, 0].max()) + look_beside_m
                )
            z = 0.5 * float(yz[:, 1].min() + yz[:, 1].max())
            if np.isfinite(z_top):
                z = float(f.to_plane(np.array([[0.0, 0.0, z_top]]))[0, 2]) + 0.15
            add(beside, f.from_plane(np.array([[0.0, y, z]]))[0])
        elif np.isfinite(z_top):
            t = f.X_world_plane.position.copy()
            t[2] = z_top + look_above_m
            add(above, t)
    out = list(fronts)
    extra: list[RGBDFrame] = []
    for targets, grow in ((above, "top"), (beside, "side")):
        if not targets:
            continue
        taken = []
        for t in targets:
            robot.point_head(t)
            taken.append(robot.capture())
        extra += taken
        every = [*frames, *taken]
        layout = mapping.scan_layout(
            [(f.depth_m, f.intrinsics.matrix(), f.X_world_camera) for f in every]
        )
        again = mapping.split_fronts(
            layout,
            [(f.depth_m, f.rgb, f.intrinsics.matrix(), f.X_world_camera) for f in every],
            handles_world=np.array([d.X_world_handle.position for d in handles]).reshape(-1, 3),
        ).fronts
        for i, f in enumerate(fronts):
            low, high = sides[i]
            grown: mapping.FrontPlane | None = None
            if grow == "top" and not (low or high) and np.isfinite(top[i]):
                grown = _taller_front(f, again)
            elif grow == "side" and (low or high):
                grown = _wider_front(f, again, low, high, top=bool(np.isfinite(top[i])))
            if grown is not None:
                out[i] = grown
    return tuple(out), extra


def _wider_front(
    cut: mapping.FrontPlane,
    again: Sequence[mapping.FrontPlane],
    low: bool,
    high: bool,
    *,
    top: bool = False,
) -> mapping.FrontPlane | None:
    """The front of the second split that continues ``cut`` sideways, or ``None``.

    Candidates lie on ``cut``'s plane (within 3 cm at ``cut``'s centre: planes fused from
    other views tilt a little). Each cut side (``low``: -y, ``high``: +y of ``cut``'s
    plane frame) must reach at least 5 cm beyond ``cut``'s; each side not cut must lie
    within 10 cm of ``cut``'s; the bottom within 10 cm of ``cut``'s, and the top too
    unless ``top`` (cut at the top as well: then at least as high). Candidates stacked
    one above the other (80 % of either's width in common) and separated by a cut inside
    ``cut``'s height (a gap of at most 5 cm) count as one, their hull: the first split saw
    that part too and found no seam there (a shading edge seen from another view). The
    widest candidate.
    """
    y0, y1, z0, z1 = _span(cut, cut)
    centre = cut.X_world_plane.position[None, :]
    on_plane = [
        (g, _span(g, cut))
        for g in again
        # planes fused from other views tilt a little: compare them at the cut front
        if float(g.normal @ cut.normal) >= 0.99 and abs(float(g.signed_distance(centre)[0])) <= 0.03
    ]
    best: tuple[float, mapping.FrontPlane] | None = None
    for g, (gy0, gy1, _, _) in on_plane:
        ok = gy0 <= y0 - 0.05 if low else abs(gy0 - y0) <= 0.1
        ok &= gy1 >= y1 + 0.05 if high else abs(gy1 - y1) <= 0.1
        if not ok:
            continue
        column = sorted(
            (
                (hz0, hz1, h)
                for h, (hy0, hy1, hz0, hz1) in on_plane
                if min(gy1, hy1) - max(gy0, hy0) >= 0.8 * max(gy1 - gy0, hy1 - hy0)
            ),
            key=lambda c: c[0],
        )
        # the stack through g: neighbours joined across gaps inside cut's height
        k = next(i for i, c in enumerate(column) if c[2] is g)
        lo_i = hi_i = k
        while lo_i > 0 and column[lo_i][0] - column[lo_i - 1][1] <= 0.05 and column[lo_i][0] < z1:
            lo_i -= 1
        while (
            hi_i + 1 < len(column)
            and column[hi_i + 1][0] - column[hi_i][1] <= 0.05
            and column[hi_i + 1][0] < z1
        ):
            hi_i += 1
        stack = [c[2] for c in column[lo_i : hi_i + 1]]
        sz0 = min(c[0] for c in column[lo_i : hi_i + 1])
        sz1 = max(c[1] for c in column[lo_i : hi_i + 1])
        if abs(sz0 - z0) > 0.1 or not (sz1 >= z1 - 0.02 if top else abs(sz1 - z1) <= 0.1):
            continue
        if best is not None and gy1 - gy0 <= best[0]:
            continue
        if len(stack) == 1:
            best = (gy1 - gy0, g)
        else:
            polygon = np.vstack([h.polygon_world for h in stack])
            n_points = sum(h.n_points for h in stack)
            hull = mapping.ScenePlane.from_polygon("front", cut.normal, polygon, n_points)
            best = (gy1 - gy0, cast(mapping.FrontPlane, hull.with_kind("front")))
    return None if best is None else best[1]


def _taller_front(
    cut: mapping.FrontPlane, again: Sequence[mapping.FrontPlane]
) -> mapping.FrontPlane | None:
    """The front of the second split that continues ``cut`` upwards, or ``None``.

    Candidates lie on ``cut``'s plane and overlap it across (80 % of either's width).
    Stacked candidates separated by a cut *inside* ``cut`` (below its top, with a gap of
    at most 5 cm) are one front: the first split, which saw that part as well, found no
    seam there. The stack must start within 10 cm of ``cut``'s bottom and reach at least
    5 cm above its top.
    """
    y0, y1, z0, z1 = _span(cut, cut)
    column = []
    for g in again:
        if float(g.normal @ cut.normal) < 0.99 or abs(g.offset - cut.offset) > 0.03:
            continue
        gy0, gy1, gz0, gz1 = _span(g, cut)
        if min(y1, gy1) - max(y0, gy0) >= 0.8 * max(y1 - y0, gy1 - gy0):
            column.append((gz0, gz1, g))
    column.sort(key=lambda c: c[0])
    for i, (bottom, top, _) in enumerate(column):
        if abs(bottom - z0) > 0.1:
            continue
        stack = [column[i][2]]
        for nb, nt, g in column[i + 1 :]:
            if nb - top > 0.05 or nb > z1:
                break
            stack.append(g)
            top = max(top, nt)
        if top <= z1 + 0.05:
            continue
        if len(stack) == 1:
            return stack[0]
        polygon = np.vstack([g.polygon_world for g in stack])
        n_points = sum(g.n_points for g in stack)
        merged = mapping.ScenePlane.from_polygon("front", cut.normal, polygon, n_points)
        return cast(mapping.FrontPlane, merged.with_kind("front"))
    return None


def _span(front: mapping.FrontPlane, ref: mapping.FrontPlane) -> tuple[float, float, float, float]:
    """(y min, y max, z min, z max) of ``front``'s polygon in ``ref``'s plane frame, m."""
    yz = ref.to_plane(front.polygon_world)[:, 1:]
    return (
        float(yz[:, 0].min()),
        float(yz[:, 0].max()),
        float(yz[:, 1].min()),
        float(yz[:, 1].max()),
    )
