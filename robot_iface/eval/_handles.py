"""The ``handles`` protocol: the seed's handle detection grid test, in the simulator.

Two specular handles and two non-specular ones of the large seed kitchen are each looked
at from the 9 vertices of a 0.7 m (across) x 0.5 m (distance) grid of base poses in front of
them, 3 measurements per vertex: 54 measurements per condition, 108 trials. At each vertex
the robot (placed from the prior map, which has centimetres of error) looks at the handle's
prior position and takes one RGB-D frame; the combined detector of ``mapping`` runs on it
with the fronts of the prior map re-fitted to the frame's points. The simulator's ground
truth (evaluation only) decides true and false positives.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from articulation import FloatArray, Pose
from robot_iface.eval._fronts import refine_front
from robot_iface.eval._protocol import (
    EvalProtocol,
    Target,
    markdown_table,
    num,
    pct,
    rate_row,
    stats_row,
    trial_seed,
)
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = ["HandlesProtocol", "observe_handles"]

KITCHEN = "kitchen5"
SPECULAR_HANDLES = ("kitchen5/drawer_top", "kitchen5/dishwasher")
PLAIN_HANDLES = ("kitchen5/drawer_middle", "kitchen5/door_pair_right")
#: Base distances from the front (m) and lateral offsets (m): a 0.5 m x 0.7 m grid.
DISTANCES_M = (0.9, 1.15, 1.4)
LATERALS_M = (-0.35, 0.0, 0.35)
MEASUREMENTS = 3
#: A detection is the handle when its centre lies this close in the front plane (m) and
#: this close along the normal (m; a specular detection has only a nominal depth).
MATCH_PLANE_M = 0.03
MATCH_DEPTH_M = 0.06
_KIND = {"bar": "bar", "round_bar": "bar", "knob": "knob", "lever": "lever"}


def observe_handles(
    robot: Any,
    priors: Sequence[Any],
    look_at_world: FloatArray,
    *,
    seed: int,
    look_again: bool = True,
) -> tuple[Any, list[Any], Any]:
    """Look at a point, take one frame and run the combined handle detector on it.

    The fronts are the prior map's, re-fitted to the frame's points (:func:`refine_front`).
    Uses only the robot's camera and the map. With ``look_again`` (the default; the
    cabinets protocol's detection step), a frame without a detection within 0.15 m of the
    point is followed by better views (``robot_iface.skills._scan.look_for_handle``: the
    torso lowered, then the base backed off; both put back afterwards): the robot's own
    torso hides low handles from 1 m. The grid test takes one frame per measurement
    (``look_again=False``).

    Returns
    -------
    frame : the ``RGBDFrame`` the detections come from;  detections : ``HandleDetection``
    list, best first;  segmentation : (H, W) int32 of that frame (evaluation only, from the
    simulator's render).
    """
    from mapping import detect_handles
    from robot_iface.skills._scan import look_for_handle

    segs: dict[int, Any] = {}

    def capture() -> Any:
        frame, _, seg = robot.render()
        segs[id(frame)] = seg
        return frame

    def detect(frame: Any) -> list[Any]:
        points = frame.point_cloud()
        fronts = [refine_front(p.X_world_object, p.size, points) for p in priors]
        return detect_handles(
            frame.depth_m,
            frame.rgb,
            frame.intrinsics.matrix(),
            frame.X_world_camera,
            fronts,
            rng=np.random.default_rng([seed, 3]),
        )

    target = np.asarray(look_at_world, dtype=np.float64)
    if not look_again:
        robot.point_head(target)
        frame = capture()
        return frame, detect(frame), segs[id(frame)]
    view = look_for_handle(robot, target, detect, capture=capture)
    return view.frame, list(view.detections), segs[id(view.frame)]


def match_detection(
    X_world_true: Pose, position_world: FloatArray
) -> tuple[bool, float, float, float]:
    """(matches, in-plane error m, depth error m, 3D error m) of a detection against a true
    handle frame (x out of the front)."""
    R = X_world_true.rotation_matrix()
    d = np.asarray(position_world) - X_world_true.position
    along_normal = float(d @ R[:, 0])
    in_plane = float(np.linalg.norm(d - along_normal * R[:, 0]))
    ok = in_plane < MATCH_PLANE_M and abs(along_normal) < MATCH_DEPTH_M
    return ok, in_plane, along_normal, float(np.linalg.norm(d))


def grid_base_pose(X_world_handle: Pose, distance_m: float, lateral_m: float) -> tuple[float, ...]:
    """Base pose (x, y, yaw) at a grid vertex in front of a (prior) handle, facing it."""
    n = X_world_handle.rotation_matrix()[:, 0].copy()
    n[2] = 0.0
    n /= np.linalg.norm(n)
    side = np.array([-n[1], n[0], 0.0])
    p = X_world_handle.position + distance_m * n + lateral_m * side
    to = X_world_handle.position - p
    return float(p[0]), float(p[1]), math.atan2(float(to[1]), float(to[0]))


class HandlesProtocol(EvalProtocol):
    """Handle detection grid test (Rühr et al. 2012, Sec. VI-A)."""

    name = "handles"
    title = "Handle detection grid test"
    description = (
        "The seed experiment's handle detection test (Rühr et al. 2012), replayed in the "
        "simulator: two specular and two non-specular handles of the large kitchen, each seen "
        "from the 9 vertices of a 0.7 m x 0.5 m grid of base poses (base 0.9 to 1.4 m from the "
        "front, 0.35 m to either side), 3 measurements per vertex. The robot is placed and "
        "looks from the prior map (centimetres of error); the combined detector runs on one "
        "640 x 480 frame with the prior fronts re-fitted to it. Ground truth decides: a "
        f"detection is the handle when its centre lies within {100 * MATCH_PLANE_M:.0f} cm in "
        f"the front plane and {100 * MATCH_DEPTH_M:.0f} cm along the normal; a detection "
        "that is no handle of the kitchen is a false positive."
    )
    targets = (
        Target(
            "true-positive rate, specular handles", ("detection", "specular", "rate"), ">=",
            0.98, "83.3 %",
        ),
        Target(
            "true-positive rate, non-specular handles", ("detection", "non_specular", "rate"),
            ">=", 0.98, "n/a",
        ),
    )  # fmt: skip
    trial_timeout_s = 300.0
    preload = ("mapping", "robot_iface.sim")

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        specs: list[TrialSpec] = []
        for handle in (*SPECULAR_HANDLES, *PLAIN_HANDLES):
            for i, d in enumerate(DISTANCES_M):
                for j, lat in enumerate(LATERALS_M):
                    for m in range(MEASUREMENTS):
                        idx = len(specs)
                        specs.append(
                            TrialSpec(
                                f"{handle}@d{d:.2f}l{lat:+.2f}#{m}",
                                idx,
                                trial_seed(seed, idx),
                                {
                                    "kitchen": KITCHEN,
                                    "handle": handle,
                                    "vertex": [i, j],
                                    "distance_m": d,
                                    "lateral_m": lat,
                                    "measurement": m,
                                },
                            )
                        )
        return specs

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        from mapping import closest_to
        from robot_iface.robot import BasePose
        from robot_iface.sim import SimConfig, SimRobot
        from robot_iface.sim._urdf import HANDLE_LINK  # segmentation ids (evaluation only)

        p = spec.params
        target = str(p["handle"])
        with SimRobot(SimConfig(kitchen=str(p["kitchen"]), seed=spec.seed)) as robot:
            world = robot.world
            priors = world.prior_map()
            prior = next(o for o in priors if o.object_id == target)
            x, y, yaw = grid_base_pose(
                prior.X_world_handle, float(p["distance_m"]), float(p["lateral_m"])
            )
            robot.reset_base(BasePose(x, y, yaw))
            _, dets, seg = observe_handles(  # one frame per measurement, as in the seed
                robot, priors, prior.X_world_handle.position, seed=spec.seed, look_again=False
            )
            # --- evaluation only from here: ground truth ---------------------------------
            truths = {o.object_id: world.ground_truth(o.object_id) for o in priors}
            gt = truths[target]
            body = world.bodies[target]
            handle_pixels = int(np.count_nonzero(seg == body + ((HANDLE_LINK + 1) << 24)))
            false_pos = 0
            best: tuple[float, Any, tuple[bool, float, float, float]] | None = None
            for det in dets:
                hits = {
                    oid: match_detection(t.X_world_handle, det.position)
                    for oid, t in truths.items()
                }
                if not any(h[0] for h in hits.values()):
                    false_pos += 1
                h = hits[target]
                if h[0] and (best is None or h[1] < best[0]):
                    best = (h[1], det, h)
            verified = False
            try:
                chosen = closest_to(dets, prior.X_world_handle)
                verified = match_detection(gt.X_world_handle, chosen.position)[0]
            except Exception:
                verified = False
            det = best[1] if best else None
            return {
                "kitchen": p["kitchen"],
                "handle": target,
                "specular": bool(gt.specular),
                "kind_true": _KIND.get(gt.handle_kind, gt.handle_kind),
                "detected": best is not None,
                "detected_specular": None if det is None else bool(det.specular),
                "kind_detected": None if det is None else det.kind,
                "error_plane_m": None if best is None else best[2][1],
                "error_depth_m": None if best is None else best[2][2],
                "error_m": None if best is None else best[2][3],
                "verified": verified,
                "n_detections": len(dets),
                "false_positives": false_pos,
                "handle_pixels": handle_pixels,
                "base": [x, y, yaw],
            }

    # tables ---------------------------------------------------------------------------------
    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        def cond(r: TrialRecord) -> str:
            return "specular" if str(r.params.get("handle")) in SPECULAR_HANDLES else "non_specular"

        groups: dict[str, list[TrialRecord]] = {"specular": [], "non_specular": []}
        for r in records:
            groups[cond(r)].append(r)
        groups["all"] = list(records)

        def res(r: TrialRecord) -> Mapping[str, Any]:
            return r.result or {}

        detection = {
            k: rate_row(len(v), sum(bool(res(r).get("detected")) for r in v))
            for k, v in groups.items()
        }
        verification = {
            k: rate_row(len(v), sum(bool(res(r).get("verified")) for r in v))
            for k, v in groups.items()
        }
        confusion: dict[str, Any] = {}
        for k in ("specular", "non_specular"):
            v = groups[k]
            confusion[f"{k}_handles"] = {
                "found_by_specular_detector": sum(
                    res(r).get("detected") is True and res(r).get("detected_specular") is True
                    for r in v
                ),
                "found_by_geometric_detector": sum(
                    res(r).get("detected") is True and res(r).get("detected_specular") is False
                    for r in v
                ),
                "missed": sum(not res(r).get("detected") for r in v),
                "crashed": sum(r.crashed for r in v),
            }
        fp = [int(res(r).get("false_positives", 0)) for r in records if not r.crashed]
        confusion["false_positives"] = {
            "frames": len(fp),
            "detections": int(sum(fp)),
            "frames_with_false_positive": sum(x > 0 for x in fp),
        }
        position_error = {
            k: {
                "in_plane_cm": stats_row((res(r).get("error_plane_m") for r in v), scale=100.0),
                "three_d_cm": stats_row((res(r).get("error_m") for r in v), scale=100.0),
            }
            for k, v in groups.items()
        }
        kinds = {
            k: rate_row(
                sum(bool(res(r).get("detected")) for r in v),
                sum(
                    bool(res(r).get("detected"))
                    and res(r).get("kind_detected") == res(r).get("kind_true")
                    for r in v
                ),
            )
            for k, v in groups.items()
        }
        per_handle: dict[str, Any] = {}
        per_vertex: dict[str, Any] = {}
        for r in records:
            h = str(r.params.get("handle"))
            row = per_handle.setdefault(h, [0, 0])
            row[0] += 1
            row[1] += int(bool(res(r).get("detected")))
            key = f"{cond(r)}/d{float(r.params['distance_m']):.2f}/l{float(r.params['lateral_m']):+.2f}"
            vrow = per_vertex.setdefault(key, [0, 0])
            vrow[0] += 1
            vrow[1] += int(bool(res(r).get("detected")))
        return {
            "detection": detection,
            "verification": verification,
            "confusion": confusion,
            "position_error": position_error,
            "kind": kinds,
            "per_handle": {k: rate_row(*v) for k, v in sorted(per_handle.items())},
            "per_vertex": {k: rate_row(*v) for k, v in sorted(per_vertex.items())},
        }

    def report(self, summary: Mapping[str, Any], records: Sequence[TrialRecord]) -> str:
        det = summary["detection"]
        ver = summary["verification"]
        paper = {"specular": "83.3 %", "non_specular": "n/a", "all": "n/a"}
        rows = [
            [
                k.replace("_", "-"),
                det[k]["trials"],
                det[k]["successes"],
                pct(det[k]["rate"]),
                paper[k],
                pct(ver[k]["rate"]),
            ]
            for k in ("specular", "non_specular", "all")
        ]
        out = [
            "## True positives",
            "",
            markdown_table(
                [
                    "handles",
                    "trials",
                    "true positives",
                    "rate",
                    "paper",
                    "verified (closest to prior)",
                ],
                rows,
            ),
            "",
            "*Verified*: the detection closest to the prior handle pose (what the skills use) "
            "is the true handle.",
            "",
            "## Confusion matrix",
            "",
        ]
        c = summary["confusion"]
        out.append(
            markdown_table(
                [
                    "true handle",
                    "found by specular detector",
                    "found by geometric detector",
                    "missed",
                ],
                [
                    [
                        k.replace("_handles", "").replace("_", "-"),
                        c[k]["found_by_specular_detector"],
                        c[k]["found_by_geometric_detector"],
                        c[k]["missed"],
                    ]
                    for k in ("specular_handles", "non_specular_handles")
                ],
            )
        )
        fp = c["false_positives"]
        out += [
            "",
            f"False positives: {fp['detections']} detections that are no handle of the kitchen, "
            f"in {fp['frames_with_false_positive']} of {fp['frames']} frames. They are counted "
            "over the whole frame (every front of the prior map in view), not only near the "
            "measured handle; the skills pick the detection closest to the map's handle "
            "(*verified* above), so they do not act on them.",
            "",
            "## Position error of true positives (cm)",
            "",
        ]
        pe = summary["position_error"]
        out.append(
            markdown_table(
                [
                    "handles",
                    "n",
                    "in-plane mean",
                    "in-plane std",
                    "in-plane max",
                    "3D mean",
                    "3D max",
                ],
                [
                    [
                        k.replace("_", "-"),
                        pe[k]["in_plane_cm"]["n"],
                        num(pe[k]["in_plane_cm"]["mean"]),
                        num(pe[k]["in_plane_cm"]["std"]),
                        num(pe[k]["in_plane_cm"]["max"]),
                        num(pe[k]["three_d_cm"]["mean"]),
                        num(pe[k]["three_d_cm"]["max"]),
                    ]
                    for k in ("specular", "non_specular", "all")
                ],
            )
        )
        out += [
            "",
            "A specular detection has no depth of its own (it lies a nominal standoff in front "
            "of the front; touch gives the depth when grasping), so its 3D error includes that.",
            "",
            "## Per handle",
            "",
            markdown_table(
                ["handle", "trials", "true positives", "rate"],
                [
                    [f"`{k}`", v["trials"], v["successes"], pct(v["rate"])]
                    for k, v in summary["per_handle"].items()
                ],
            ),
            "",
            "Handle kind classified right (of the true positives): "
            + ", ".join(
                f"{k.replace('_', '-')} {pct(v['rate'])}" for k, v in summary["kind"].items()
            )
            + ".",
        ]
        return "\n".join(out)

    def failure_explanation(
        self, target: Target, summary: Mapping[str, Any], records: Sequence[TrialRecord]
    ) -> str:
        want = "specular" if target.path[1] == "specular" else "non_specular"
        missed = [
            r
            for r in records
            if (str(r.params.get("handle")) in SPECULAR_HANDLES) == (want == "specular")
            and (r.crashed or not (r.result or {}).get("detected"))
        ]
        if not missed:
            return ""
        crashed = sum(r.crashed for r in missed)
        unseen = sum(
            1
            for r in missed
            if not r.crashed and int((r.result or {}).get("handle_pixels", 0)) < 20
        )
        parts = [f"{len(missed)} measurements missed the handle"]
        if crashed:
            parts.append(f"{crashed} of them crashed")
        if unseen:
            parts.append(f"in {unseen} the handle was (almost) out of view")
        verts: dict[str, int] = {}
        for r in missed:
            k = f"{r.params.get('handle')} at {float(r.params['distance_m']):.2f} m / {float(r.params['lateral_m']):+.2f} m"
            verts[k] = verts.get(k, 0) + 1
        where = "; ".join(
            f"{k} ({v}x)" for k, v in sorted(verts.items(), key=lambda kv: -kv[1])[:5]
        )
        return ", ".join(parts) + f". Where: {where}."

    def plots(
        self, summary: Mapping[str, Any], records: Sequence[TrialRecord], out_dir: Path
    ) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        files = []
        fig, axes = plt.subplots(1, 2, figsize=(8, 3.4))
        for ax, cond in zip(axes, ("specular", "non_specular"), strict=True):
            grid = np.full((len(DISTANCES_M), len(LATERALS_M)), np.nan)
            for i, d in enumerate(DISTANCES_M):
                for j, lat in enumerate(LATERALS_M):
                    row = summary["per_vertex"].get(f"{cond}/d{d:.2f}/l{lat:+.2f}")
                    if row and row["rate"] is not None:
                        grid[i, j] = 100 * row["rate"]
            im = ax.imshow(grid, vmin=0, vmax=100, cmap="RdYlGn", origin="lower")
            for i in range(grid.shape[0]):
                for j in range(grid.shape[1]):
                    if np.isfinite(grid[i, j]):
                        ax.text(j, i, f"{grid[i, j]:.0f}", ha="center", va="center")
            ax.set_xticks(range(len(LATERALS_M)), [f"{v:+.2f}" for v in LATERALS_M])
            ax.set_yticks(range(len(DISTANCES_M)), [f"{v:.2f}" for v in DISTANCES_M])
            ax.set_xlabel("lateral offset (m)")
            if cond == "specular":
                ax.set_ylabel("distance from front (m)")
            ax.set_title(f"{cond.replace('_', '-')} handles: TPR %")
        fig.colorbar(im, ax=axes, shrink=0.8)
        path = out_dir / "handles_grid.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)

        fig, ax = plt.subplots(figsize=(5, 3.2))
        for cond, colour in (("specular", "tab:orange"), ("non_specular", "tab:blue")):
            errs = [
                100 * float((r.result or {})["error_plane_m"])
                for r in records
                if (r.result or {}).get("error_plane_m") is not None
                and (str(r.params.get("handle")) in SPECULAR_HANDLES) == (cond == "specular")
            ]
            if errs:
                ax.hist(errs, bins=15, alpha=0.6, color=colour, label=cond.replace("_", "-"))
        ax.set_xlabel("in-plane position error (cm)")
        ax.set_ylabel("measurements")
        ax.legend()
        fig.tight_layout()
        path = out_dir / "handles_error.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
        return files
