"""The ``cabinets`` protocol (Rühr et al. 2012): detect, grasp, open while learning, close,
re-open in joint space, over the five seed kitchens.

104 trials over the 29 objects (41 on the 13 drawers, 63 on the 16 doors incl. fridges and
dishwashers). Each trial builds a fresh world with its own seed (so the prior map's errors
and the camera noise differ), places the robot 1 m in front of the object's prior handle
pose, looks, detects the handle with the combined detector (verifying it against the prior
pose) and writes it into a fresh map holding the prior map, and runs ``robot_iface.tasks.explore``
(the skills' whole loop, writing the model and episodes into the map). The simulator's
ground truth is read only to judge: the opening reached in each phase (sampled while the
skills run, through a recording wrapper around the robot), the true joint, the handle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from articulation import Pose
from robot_iface.eval._handles import grid_base_pose, match_detection, observe_handles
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

__all__ = ["CabinetsProtocol", "cabinet_trials"]

KITCHENS = ("kitchen1", "kitchen2", "kitchen3", "kitchen4", "kitchen5")
N_DRAWER_TRIALS = 41
N_DOOR_TRIALS = 63
#: The paper's success bars: a drawer opened further than this (m), a door (rad).
DRAWER_SUCCESS_M = 0.4
DOOR_SUCCESS_RAD = math.radians(60.0)
#: Distance in front of the prior handle of the start pose, metres.
START_DISTANCE_M = 1.0
#: Opening distances (m, along the handle's path) at which the learning curve re-fits.
CURVE_DISTANCES_M = (0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)
#: Failure modes of the paper's Table IV, in its order, and how the skills' modes map.
TABLE_IV = (
    "handle_detection",
    "slippage",
    "too_weak_at_start",
    "too_weak_during_motion",
    "other_control_failures",
    "learning_failures",
)
_MODE_TO_ROW = {
    "handle_not_found": "handle_detection",
    "slipped_at_start": "slippage",
    "slipped_during_motion": "slippage",
    "too_heavy_at_start": "too_weak_at_start",
    "too_heavy_during_motion": "too_weak_during_motion",
}
_TRUE_KIND = {"prismatic": "prismatic", "revolute": "revolute"}


def cabinet_trials(seed: int) -> list[TrialSpec]:
    """The 104 trials: each drawer and each door repeated until 41 and 63 trials.

    Objects are taken in kitchen order; the first objects of each group get one trial more
    than the rest when the counts do not divide evenly.
    """
    from robot_iface.sim import load_kitchen

    drawers: list[tuple[str, str, str]] = []
    doors: list[tuple[str, str, str]] = []
    for k in KITCHENS:
        for obj in load_kitchen(k).objects:
            (drawers if obj.kind == "drawer" else doors).append((k, obj.object_id, obj.kind))
    plan: list[tuple[str, str, str, int]] = []
    for group, total in ((drawers, N_DRAWER_TRIALS), (doors, N_DOOR_TRIALS)):
        base, extra = divmod(total, len(group))
        for i, (k, oid, kind) in enumerate(group):
            plan.extend((k, oid, kind, rep) for rep in range(base + (1 if i < extra else 0)))
    plan.sort(key=lambda t: (KITCHENS.index(t[0]), t[3], t[1]))
    return [
        TrialSpec(
            f"{oid}#{rep}",
            i,
            trial_seed(seed, i),
            {"kitchen": k, "object": oid, "kind": kind, "repetition": rep},
        )
        for i, (k, oid, kind, rep) in enumerate(plan)
    ]


class _Recording:
    """A ``Robot`` that forwards everything and samples the true opening of one object at
    every control step (evaluation only; the skills see just the ``Robot`` methods)."""

    def __init__(self, robot: Any, object_id: str, *, every: int = 5) -> None:
        self._robot = robot
        self._object = object_id
        self._every = every
        self._n = 0
        self.trace: list[tuple[float, float]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def step(self, dt_s: float) -> None:
        self._robot.step(dt_s)
        self._n += 1
        if self._n % self._every == 0:
            self.sample()

    def sample(self) -> None:
        self.trace.append((self._robot.now(), self._robot.world.opening(self._object)))

    def max_opening(self, t0: float, t1: float) -> float | None:
        qs = [q for t, q in self.trace if t0 - 1e-9 <= t <= t1 + 1e-9]
        return max(qs) if qs else None


def _collision_world(priors: Sequence[Any]) -> Any:
    """The kitchen as the map knows it: one box per object body behind its front."""
    from robot_iface.skills import Box, CollisionWorld

    boxes = []
    for p in priors:
        w, h, d = p.size
        X = p.X_world_object @ Pose(np.array([-d / 2 - 0.01, 0.0, 0.0]))
        boxes.append(Box(X, np.array([d / 2, w / 2, h / 2]), name=p.object_id))
    return CollisionWorld(boxes)


def _handle_pose_from_detection(det: Any, prior_handle: Pose) -> Pose:
    """The detected handle as a handle frame (x out of the front, y along the bar), with
    the line direction's sign and a knob's orientation taken from the prior."""
    R_det = det.X_world_handle.rotation_matrix()
    R_prior = prior_handle.rotation_matrix()
    x = R_det[:, 0]
    y = R_det[:, 2] if det.kind != "knob" else R_prior[:, 1] - (R_prior[:, 1] @ x) * x
    y = y / np.linalg.norm(y)
    if y @ R_prior[:, 1] < 0:
        y = -y
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    M[:3, 3] = det.position
    return Pose.from_matrix(M)


def _path_length(traj: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(traj[:, :3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d)])


def _learning_curve(traj: np.ndarray, truth: str, noise: Any, seed: int) -> list[list[Any]]:
    """[distance, model chosen] for prefixes of the observed trajectory."""
    from articulation import select_model

    out: list[list[Any]] = []
    if len(traj) < 5:
        return out
    s = _path_length(traj)
    start = np.linalg.norm(traj[:, :3] - traj[0, :3], axis=1)
    for dist in CURVE_DISTANCES_M:
        n = int(np.searchsorted(start, dist)) + 1
        if n > len(traj) or start.max() < dist:
            break
        prefix = traj[: max(n, 5)]
        try:
            sel = select_model(prefix, noise=noise, rng=np.random.default_rng([seed, 11]))
            out.append([dist, sel.best.kind, float(s[n - 1])])
        except Exception:
            out.append([dist, None, float(s[n - 1])])
    return out


def rotation_reprojection_rad(
    trajectory: Sequence[Sequence[float]], kind: str, parameters: Mapping[str, Any]
) -> float | None:
    """Mean rotation (rad) of the observed gripper orientations from the learned model's.

    The model's orientation is constant for a prismatic model and turns about the learned
    axis by the configuration for a revolute one; the constant grasp offset is the mean
    over each grasp (the trajectory is split where the observed orientation jumps by more
    than 0.5 rad between poses: a re-grasp). The skills' models may be fitted from
    positions alone, so this needs only a trial's record: the (N, 7) trajectory and the
    model's parameters.
    """
    from scipy.spatial.transform import Rotation

    traj = np.asarray(trajectory, dtype=np.float64)
    if traj.ndim != 2 or traj.shape[1] != 7 or len(traj) < 3:
        return None
    if kind not in ("prismatic", "revolute"):
        return None
    R_obs = Rotation.from_quat(traj[:, 3:7])
    if kind == "revolute":
        a = np.asarray(parameters["axis_point"], dtype=np.float64)
        u = np.asarray(parameters["axis_direction"], dtype=np.float64)
        u = u / np.linalg.norm(u)
        v = traj[:, :3] - a
        v = v - np.outer(v @ u, u)
        theta = np.arctan2(np.cross(v[0], v) @ u, v @ v[0])
        R_q = Rotation.from_rotvec(np.outer(theta, u))
    else:
        R_q = Rotation.identity(len(traj))
    # a re-grasp after a base re-placement may hold the handle another way round: one
    # grasp offset per stretch between jumps of the observed orientation
    jumps = np.flatnonzero((R_obs[:-1].inv() * R_obs[1:]).magnitude() > 0.5) + 1
    errors = []
    for seg in np.split(np.arange(len(traj)), jumps):
        offset = (R_q[seg].inv() * R_obs[seg]).mean()
        errors.append(((R_q[seg] * offset).inv() * R_obs[seg]).magnitude())
    return float(np.mean(np.concatenate(errors)))


def _stage_failure(r: TrialRecord, stage: str) -> tuple[str, str] | None:
    """Why a trial failed at one stage of Table III, and how far it had opened (None if it
    passed or never got there)."""
    res = r.result or {}
    if r.crashed:
        return ("crashed", "") if stage == "handle_detection" else None
    if stage == "handle_detection":
        if not res.get("handle_detected"):
            return ("no detection near the map's handle", "")
        if res.get("handle_correct"):
            return None
        return ("the detection chosen is not the handle", "")
    if not res.get("handle_correct"):
        return None
    bar = DRAWER_SUCCESS_M if str(r.params.get("kind")) == "drawer" else DOOR_SUCCESS_RAD
    unit = "m" if str(r.params.get("kind")) == "drawer" else "deg"
    phases = {ph["name"]: ph for ph in res.get("phases", [])}

    def passed(name: str) -> bool:
        ph = phases.get(name)
        return bool(
            ph is not None
            and ph["outcome"] == "succeeded"
            and ph["true_max_opening"] is not None
            and ph["true_max_opening"] > bar
        )

    def opened(name: str) -> str:
        q = (phases.get(name) or {}).get("true_max_opening")
        if q is None:
            return ""
        return f" at {q:.2f} m" if unit == "m" else f" at {math.degrees(q):.0f} deg"

    explore_ok = passed("explore")
    if stage == "operate_and_learn":
        if explore_ok:
            return None
        ph = phases.get("explore")
        if ph is None:
            return (str(res.get("failure_mode") or "no exploration").replace("_", " "), "")
        if ph["failure"]:
            return (ph["failure"].replace("_", " "), opened("explore"))
        return ("opened too little", opened("explore"))
    if not explore_ok or passed("reopen"):
        return None
    for name in ("close", "reopen"):
        ph = phases.get(name)
        if ph is None:
            return (f"no {name}", "")
        if ph["failure"]:
            return (f"{name}: {ph['failure'].replace('_', ' ')}", opened(name))
    return ("re-opened too little", opened("reopen"))


class CabinetsProtocol(EvalProtocol):
    """Rühr et al. 2012, Sec. VI: 104 trials over 29 objects in five kitchens."""

    name = "cabinets"
    title = "Opening drawers, doors and appliances in five kitchens"
    description = (
        "The seed experiment of Rühr et al. 2012 replayed in the simulator: the five seed "
        "kitchens' 29 objects (13 drawers, 12 cabinet doors, 2 fridges, 2 dishwashers), 104 "
        "trials (41 on drawers, 63 on doors). Each trial starts in a fresh world with its own "
        f"seed, the robot {START_DISTANCE_M:g} m in front of the object's prior handle pose "
        "(centimetres of error), and runs: detect the handle (combined detector, verified "
        "against the prior), grasp, open while learning, close along the learned model, "
        "re-open in joint space from the learned model, close. Success as in the paper: a "
        f"drawer opened further than {DRAWER_SUCCESS_M} m, a door more than 60 degrees "
        "(measured in the simulator). Objects beyond the robot's strength or reach count as "
        "failures, as in the paper, and are listed separately."
    )
    targets = (
        Target("overall", ("overall", "rate"), ">=", 0.90, "51.9 %"),
        Target("handle detection", ("handle_detection", "rate"), ">=", 0.98, "93.3 %"),
        Target("operate and learn", ("operate_and_learn", "rate"), ">=", 0.92, "56.2 %"),
        Target("re-execute", ("re_execute", "rate"), ">=", 1.0, "100 %"),
        Target(
            "door radius error (mean)", ("size_error", "door_radius_pct", "mean"), "abs<=", 3.0,
            "-16.7 % +- 12.1 %", unit="% of radius",
        ),
        Target(
            "reprojection, translation", ("reprojection", "all", "position_cm", "mean"), "<=",
            0.3, "0.567 cm", unit="cm",
        ),
        Target(
            "reprojection, rotation", ("reprojection", "all", "rotation_deg", "mean"), "<=", 5.0,
            "25.6 deg", unit="deg",
        ),
    )  # fmt: skip
    trial_timeout_s = 1500.0
    preload = (
        "mapping",
        "knowledge",
        "robot_iface.sim",
        "robot_iface.tasks",
        "robot_iface._cli_demo",
    )

    def prepare(self) -> None:
        """Build the reachability map cache once, before workers start (they load it)."""
        from robot_iface.sim import SimConfig, SimRobot
        from robot_iface.skills import load_or_build_reachability_map

        with SimRobot(SimConfig(kitchen="kitchen1", seed=0)) as robot:
            load_or_build_reachability_map(robot)

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        return cabinet_trials(seed)

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        from articulation import reprojection_error
        from articulation.errors import NotFoundError
        from knowledge import HandleRecord, SemanticMap
        from mapping import closest_to
        from robot_iface import tasks
        from robot_iface._cli_demo import object_iri, write_prior_map
        from robot_iface.robot import BasePose
        from robot_iface.sim import SimConfig, SimRobot

        p = spec.params
        oid = str(p["object"])
        with SimRobot(SimConfig(kitchen=str(p["kitchen"]), seed=spec.seed)) as sim:
            world = sim.world
            priors = world.prior_map()
            prior = next(o for o in priors if o.object_id == oid)
            gt0 = world.ground_truth(oid)
            x, y, yaw = grid_base_pose(prior.X_world_handle, START_DISTANCE_M, 0.0)
            sim.reset_base(BasePose(x, y, yaw))
            robot = _Recording(sim, oid)
            out: dict[str, Any] = {
                "object": oid,
                "kind": prior.kind,
                "kitchen": p["kitchen"],
                "true_model": gt0.joint_type,
                "specular": bool(gt0.specular),
                "handle_kind": gt0.handle_kind,
                "breakaway_force_n": gt0.breakaway_force_n,
                "limits": list(gt0.limits),
                "driver": "robot_iface.tasks.explore",
            }
            # the prior map (coarse poses, a few cm of error) in a fresh map
            smap = SemanticMap.open("memory:")
            write_prior_map(smap, sim)
            iri = object_iri(oid)
            # 1. handle detection (perception on the robot's frame, verified against the map)
            _, dets, _ = observe_handles(
                robot, priors, prior.X_world_handle.position, seed=spec.seed
            )
            try:
                chosen = closest_to(dets, prior.X_world_handle)
            except NotFoundError as exc:
                out.update(
                    handle_detected=False, handle_correct=False, detail=str(exc),
                    failure_mode="handle_not_found", phases=[],
                )  # fmt: skip
                return out
            ok, e_plane, _, _ = match_detection(gt0.X_world_handle, chosen.position)
            out.update(
                handle_detected=True,
                handle_correct=bool(ok),
                handle_error_plane_m=e_plane,
                handle_specular_detector=bool(chosen.specular),
            )
            X_handle = _handle_pose_from_detection(chosen, prior.X_world_handle)
            h = smap.handle_of(iri)
            smap.put(
                HandleRecord(h.iri, iri, h.kind, X_handle, h.specular, h.length, h.frame),
                robot="perception",
            )
            # 2-6. the task: grasp, open while learning, close, re-open in joint space, close
            robot.sample()
            cfg = tasks.TaskConfig(seed=spec.seed)
            res = tasks.explore(smap, robot, iri, config=cfg)
            robot.sample()
            q0 = float(gt0.opening)
            phases: list[dict[str, Any]] = []
            for ph in res.phases:
                q_max = robot.max_opening(ph.start_s, ph.end_s)
                phases.append(
                    {
                        "name": ph.name,
                        "outcome": str(ph.outcome),
                        "failure": None if ph.failure is None else str(ph.failure),
                        "q_reached": ph.q_reached,
                        "true_max_opening": None if q_max is None else q_max - q0,
                        "seconds": ph.end_s - ph.start_s,
                        "detail": ph.detail,
                    }
                )
            out["phases"] = phases
            out["failure_mode"] = next((ph["failure"] for ph in phases if ph["failure"]), None)
            out["reachable"] = bool(res.reachable)
            out["final_opening"] = world.opening(oid) - q0
            out["episodes"] = len(res.episodes)
            traj = np.asarray(res.trajectory, dtype=np.float64)
            out["n_poses"] = len(traj)
            if res.model is not None:
                model = tasks.record_to_model(res.model)
                out["learned_model"] = model.kind
                out["parameters"] = model.parameters()
                out["range"] = None if res.model.range is None else list(res.model.range)
                if res.model.quality is not None:
                    out["confidence"] = res.model.quality.posterior
                if len(traj):
                    out["reprojection_m"] = reprojection_error(model, traj)[0]
                    step_r = max(1, len(traj) // 300)
                    out["reprojection_rad"] = rotation_reprojection_rad(
                        np.round(traj[::step_r], 4).tolist(), model.kind, model.parameters()
                    )
                if model.kind == "revolute" and gt0.joint_type == "revolute" and len(traj):
                    a = np.asarray(gt0.axis_point_world)
                    u = np.asarray(gt0.axis_direction_world)
                    r = traj[0, :3] - a
                    true_r = float(np.linalg.norm(r - (r @ u) * u))
                    out["true_radius_m"] = true_r
                    out["radius_error"] = (float(model.parameters()["radius"]) - true_r) / true_r
                if model.kind == "prismatic" and gt0.joint_type == "prismatic":
                    explore = next((ph for ph in phases if ph["name"] == "explore"), None)
                    true_stroke = None if explore is None else explore["true_max_opening"]
                    if res.model.range is not None and true_stroke:
                        stroke = abs(res.model.range[1] - res.model.range[0])
                        out["stroke_m"], out["true_stroke_m"] = stroke, true_stroke
                        out["stroke_error"] = (stroke - true_stroke) / true_stroke
            elif len(traj) >= 5:
                from articulation import select_model

                sel = select_model(
                    traj, noise=cfg.episode.noise, rng=np.random.default_rng([spec.seed, 5])
                )
                out["learned_model"] = sel.best.kind  # e.g. rigid: nothing stored
            if len(traj):
                out["learning_curve"] = _learning_curve(
                    traj, gt0.joint_type, cfg.episode.noise, spec.seed
                )
            step = max(1, len(traj) // 300)
            out["trajectory"] = np.round(traj[::step], 4).tolist()
            return out

    # tables ---------------------------------------------------------------------------------
    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        def res(r: TrialRecord) -> Mapping[str, Any]:
            return r.result or {}

        def is_drawer(r: TrialRecord) -> bool:
            return str(r.params.get("kind")) == "drawer"

        def bar(r: TrialRecord) -> float:
            return DRAWER_SUCCESS_M if is_drawer(r) else DOOR_SUCCESS_RAD

        def phase(r: TrialRecord, name: str) -> Mapping[str, Any] | None:
            return next((ph for ph in res(r).get("phases", []) if ph["name"] == name), None)

        def opened(r: TrialRecord, name: str) -> bool:
            ph = phase(r, name)
            if ph is None or ph["true_max_opening"] is None:
                return False
            return bool(ph["outcome"] == "succeeded" and ph["true_max_opening"] > bar(r))

        detected = [r for r in records if res(r).get("handle_correct")]
        learned = [r for r in detected if opened(r, "explore")]
        reexec = [r for r in learned if opened(r, "reopen")]
        n = len(records)
        out: dict[str, Any] = {
            "handle_detection": rate_row(n, len(detected)),
            "operate_and_learn": rate_row(len(detected), len(learned)),
            "re_execute": rate_row(len(learned), len(reexec)),
            "overall": rate_row(n, len(reexec)),
        }
        closed_ok = [r for r in learned if (phase(r, "close") or {}).get("outcome") == "succeeded"]
        out["close"] = rate_row(len(learned), len(closed_ok))
        out["by_kind"] = {
            kind: {
                "handle_detection": rate_row(len(g), sum(r in detected for r in g)),
                "operate_and_learn": rate_row(
                    sum(r in detected for r in g), sum(r in learned for r in g)
                ),
                "overall": rate_row(len(g), sum(r in reexec for r in g)),
            }
            for kind, g in (
                ("drawers", [r for r in records if is_drawer(r)]),
                ("doors", [r for r in records if not is_drawer(r)]),
            )
        }
        # Table IV: why the trials that did not succeed overall failed
        modes = dict.fromkeys((*TABLE_IV, "crashed"), 0)
        detail: dict[str, int] = {}
        for r in records:
            if r in reexec:
                continue
            if r.crashed:
                modes["crashed"] += 1
                detail["crashed"] = detail.get("crashed", 0) + 1
                continue
            res_r = res(r)
            if not res_r.get("handle_correct"):
                modes["handle_detection"] += 1
                key = "handle_not_found" if not res_r.get("handle_detected") else "wrong_handle"
                detail[key] = detail.get(key, 0) + 1
                continue
            fm = res_r.get("failure_mode")
            if fm is None:
                explore = phase(r, "explore")
                learned_kind = res_r.get("learned_model")
                if learned_kind is not None and learned_kind != res_r.get("true_model"):
                    key, row = "wrong_model", "learning_failures"
                elif r not in learned:
                    key, row = "opened_too_little", "other_control_failures"
                    if explore and explore.get("true_max_opening") is not None:
                        key = "opened_too_little"
                else:
                    key, row = "reopen_too_little", "other_control_failures"
            else:
                key = str(fm)
                row = _MODE_TO_ROW.get(key, "other_control_failures")
                if (
                    res_r.get("learned_model") not in (None, res_r.get("true_model"))
                    and r in learned
                ):
                    row = "learning_failures"
            modes[row] += 1
            detail[key] = detail.get(key, 0) + 1
        failed = n - len(reexec)
        out["failure_modes"] = {
            **{k: rate_row(failed, v) for k, v in modes.items()},
            "overall_control_failures": rate_row(
                failed,
                sum(
                    modes[k]
                    for k in ("slippage", "too_weak_at_start", "too_weak_during_motion",
                              "other_control_failures")
                ),
            ),
            "detail": dict(sorted(detail.items())),
        }  # fmt: skip
        # strength / reach: objects beyond the robot, reported separately
        weak = [
            r.trial_id
            for r in records
            if str(res(r).get("failure_mode")) in ("too_heavy_at_start", "too_heavy_during_motion")
        ]
        unreachable = [r.trial_id for r in records if res(r).get("reachable") is False]
        out["beyond_robot"] = {
            "too_heavy": rate_row(n, len(weak)),
            "unreachable": rate_row(n, len(unreachable)),
            "trials_too_heavy": weak,
            "trials_unreachable": unreachable,
        }

        # Table V: reprojection of the observed trajectory against the learned model
        def rot(r: TrialRecord) -> float | None:
            if res(r).get("reprojection_rad") is not None:
                return float(res(r)["reprojection_rad"])
            if not res(r).get("trajectory") or not res(r).get("parameters"):
                return None
            return rotation_reprojection_rad(
                res(r)["trajectory"], str(res(r).get("learned_model")), res(r)["parameters"]
            )

        def rep(group: Sequence[TrialRecord]) -> dict[str, Any]:
            g = [r for r in group if res(r).get("reprojection_m") is not None]
            return {
                "position_cm": stats_row((res(r)["reprojection_m"] for r in g), scale=100.0),
                "rotation_deg": stats_row((rot(r) for r in g), scale=180.0 / math.pi),
            }

        out["reprojection"] = {
            "drawers": rep([r for r in learned if is_drawer(r)]),
            "doors": rep([r for r in learned if not is_drawer(r)]),
            "all": rep(learned),
        }
        out["size_error"] = {
            "door_radius_pct": stats_row(
                (res(r).get("radius_error") for r in learned if not is_drawer(r)), scale=100.0
            ),
            "drawer_stroke_pct": stats_row(
                (res(r).get("stroke_error") for r in learned if is_drawer(r)), scale=100.0
            ),
        }
        # Fig. 10: rate of the right model vs distance opened, from prefix re-fits
        curve: dict[str, Any] = {}
        for label, group in (
            ("drawers", [r for r in records if is_drawer(r)]),
            ("doors", [r for r in records if not is_drawer(r)]),
        ):
            rows = {}
            for dist in CURVE_DISTANCES_M:
                hits = [
                    pt[1] == res(r).get("true_model")
                    for r in group
                    for pt in res(r).get("learning_curve", [])
                    if abs(float(pt[0]) - dist) < 1e-9
                ]
                rows[f"{100 * dist:g}cm"] = rate_row(len(hits), sum(hits))
            curve[label] = rows
        out["learning_curve"] = curve
        per_object: dict[str, list[int]] = {}
        for r in records:
            counts = per_object.setdefault(str(r.params.get("object")), [0, 0])
            counts[0] += 1
            counts[1] += int(r in reexec)
        out["per_object"] = {k: rate_row(*v) for k, v in sorted(per_object.items())}
        return out

    def report(self, summary: Mapping[str, Any], records: Sequence[TrialRecord]) -> str:
        paper = {
            "handle_detection": ("93.3 %", "104/97"),
            "operate_and_learn": ("56.2 %", "97/54"),
            "re_execute": ("100 %", "54/54"),
            "overall": ("51.9 %", "104/54"),
        }
        rows = []
        for key, label in (
            ("handle_detection", "handle detection"),
            ("operate_and_learn", "operate and learn"),
            ("re_execute", "re-execute"),
            ("overall", "overall"),
        ):
            row = summary[key]
            rows.append(
                [
                    label,
                    row["trials"],
                    row["successes"],
                    pct(row["rate"]),
                    paper[key][0],
                    paper[key][1],
                ]
            )
        out = [
            "## Table III: success per stage",
            "",
            markdown_table(
                ["stage", "trials", "successes", "rate", "paper", "paper trials/successes"], rows
            ),
            "",
            f"Closing along the learned model (not in the paper's table): {pct(summary['close']['rate'])} "
            f"of {summary['close']['trials']} learned trials.",
            "",
            markdown_table(
                ["objects", "handle detection", "operate and learn", "overall"],
                [
                    [
                        k,
                        pct(v["handle_detection"]["rate"]),
                        pct(v["operate_and_learn"]["rate"]),
                        f"{pct(v['overall']['rate'])} ({v['overall']['successes']}/{v['overall']['trials']})",
                    ]
                    for k, v in summary["by_kind"].items()
                ],
            ),
            "",
            "## Table IV: failure modes (of the trials that failed)",
            "",
        ]
        fm = summary["failure_modes"]
        labels = {
            "handle_detection": "handle detection",
            "slippage": "slippage",
            "too_weak_at_start": "too weak at start",
            "too_weak_during_motion": "too weak during motion",
            "other_control_failures": "other control failures",
            "overall_control_failures": "overall control failures",
            "learning_failures": "learning failures",
            "crashed": "crashed (software)",
        }
        out.append(
            markdown_table(
                ["failure mode", "trials", "share of failures"],
                [[labels[k], fm[k]["successes"], pct(fm[k]["rate"])] for k in labels],
            )
        )
        out += [
            "",
            "Detail: " + (", ".join(f"{k} {v}" for k, v in fm["detail"].items()) or "none") + ".",
            "",
        ]
        b = summary["beyond_robot"]
        out += [
            f"Beyond the robot (counted as failures, as in the paper): too heavy "
            f"{b['too_heavy']['successes']} trials ({', '.join(b['trials_too_heavy']) or 'none'}); "
            f"no base pose reaches the handle {b['unreachable']['successes']} trials "
            f"({', '.join(b['trials_unreachable']) or 'none'}).",
            "",
            "## Table V: trajectory reprojection error (learned trials)",
            "",
        ]
        rp = summary["reprojection"]
        out.append(
            markdown_table(
                [
                    "objects",
                    "n",
                    "translation cm (mean +- std)",
                    "rotation deg (mean +- std)",
                    "paper",
                ],
                [
                    [
                        k,
                        rp[k]["position_cm"]["n"],
                        f"{num(rp[k]['position_cm']['mean'])} +- {num(rp[k]['position_cm']['std'])}",
                        f"{num(rp[k]['rotation_deg']['mean'])} +- {num(rp[k]['rotation_deg']['std'])}",
                        "0.567 cm, 25.6 deg" if k == "all" else "",
                    ]
                    for k in ("drawers", "doors", "all")
                ],
            )
        )
        se = summary["size_error"]
        out += [
            "",
            "## Radius and stroke error",
            "",
            markdown_table(
                ["measure", "n", "mean %", "std %", "paper"],
                [
                    [
                        "door radius",
                        se["door_radius_pct"]["n"],
                        num(se["door_radius_pct"]["mean"]),
                        num(se["door_radius_pct"]["std"]),
                        "-16.7 +- 12.1 %",
                    ],
                    [
                        "drawer stroke",
                        se["drawer_stroke_pct"]["n"],
                        num(se["drawer_stroke_pct"]["mean"]),
                        num(se["drawer_stroke_pct"]["std"]),
                        "",
                    ],
                ],
            ),
            "",
            "Door radius: the learned radius against the true distance of the grasp point from "
            "the hinge axis. Drawer stroke: the learned configuration range against the true "
            "opening during the exploration.",
            "",
            "## Learning curve (Fig. 10): right model vs distance opened",
            "",
        ]
        lc = summary["learning_curve"]
        dists = list(lc["drawers"])
        out.append(
            markdown_table(
                ["distance", *dists],
                [[k, *[pct(lc[k][d]["rate"]) for d in dists]] for k in ("drawers", "doors")],
            )
        )
        out += [
            "",
            "Each trial's recorded opening trajectory re-fitted on its prefix up to that "
            "distance from the grasp (the paper needed about 6 cm for drawers and 25 cm for "
            "doors to reach 95 %).",
        ]
        return "\n".join(out)

    def failure_explanation(
        self, target: Target, summary: Mapping[str, Any], records: Sequence[TrialRecord]
    ) -> str:
        fm = summary["failure_modes"]
        top = sorted(fm["detail"].items(), key=lambda kv: -kv[1])[:5]
        causes = ", ".join(f"{k.replace('_', ' ')} ({v})" for k, v in top)
        stage = target.path[0]
        if stage == "overall":
            return f"Failure modes of the failed trials: {causes or 'none recorded'}."
        if stage in ("handle_detection", "operate_and_learn", "re_execute"):
            why: dict[str, list[str]] = {}
            for r in records:
                got = _stage_failure(r, stage)
                if got is not None:
                    why.setdefault(got[0], []).append(f"`{r.trial_id}`{got[1]}")
            parts = [
                f"{k} ({len(v)}: {', '.join(v[:4])}" + (", ..." if len(v) > 4 else "") + ")"
                for k, v in sorted(why.items(), key=lambda kv: -len(kv[1]))
            ]
            return "At this stage: " + ("; ".join(parts) or "no failures recorded") + "."
        if target.path[0] == "reprojection" and "rotation_deg" in target.path:
            from scipy.spatial.transform import Rotation

            ratios = []
            for r in records:
                res_r = r.result or {}
                traj = np.asarray(res_r.get("trajectory") or [], dtype=np.float64)
                explore = next(
                    (ph for ph in res_r.get("phases", []) if ph["name"] == "explore"), None
                )
                if (
                    res_r.get("true_model") != "revolute"
                    or traj.ndim != 2
                    or traj.shape[1] != 7
                    or len(traj) < 3
                    or not explore
                    or not explore.get("true_max_opening")
                ):
                    continue
                R = Rotation.from_quat(traj[:, 3:7])
                step = (R[:-1].inv() * R[1:]).magnitude()
                end = int(np.argmax(step > 0.5)) + 1 if np.any(step > 0.5) else len(traj)
                turned = float(np.max((R[0].inv() * R[:end]).magnitude()))
                ratios.append(turned / float(explore["true_max_opening"]))
            rp = summary["reprojection"]
            text = (
                f"Drawers {num(rp['drawers']['rotation_deg']['mean'])} deg, doors "
                f"{num(rp['doors']['rotation_deg']['mean'])} deg. The learned models are fitted "
                "from positions only and the wrist is compliant while pulling"
            )
            if ratios:
                text += (
                    f"; on doors the hand turned by a median {100 * float(np.median(ratios)):.0f} % "
                    "of the door's own rotation during the first grasp, so its orientation "
                    "lags the model's"
                )
            return text + "."
        return ""

    def plots(
        self, summary: Mapping[str, Any], records: Sequence[TrialRecord], out_dir: Path
    ) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        files = []
        lc = summary["learning_curve"]
        fig, ax = plt.subplots(figsize=(5, 3.2))
        for k, colour in (("drawers", "tab:blue"), ("doors", "tab:red")):
            xs = [100 * d for d in CURVE_DISTANCES_M if lc[k][f"{100 * d:g}cm"]["rate"] is not None]
            ys = [
                100 * lc[k][f"{100 * d:g}cm"]["rate"]
                for d in CURVE_DISTANCES_M
                if lc[k][f"{100 * d:g}cm"]["rate"] is not None
            ]
            ax.plot(xs, ys, "o-", color=colour, label=k)
        ax.axhline(95, color="grey", ls="--", lw=0.8)
        ax.set_xlabel("distance opened (cm)")
        ax.set_ylabel("right model (%)")
        ax.set_ylim(0, 105)
        ax.legend()
        fig.tight_layout()
        path = out_dir / "cabinets_learning_curve.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)

        fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
        for ax, key, label in (
            (axes[0], "radius_error", "door radius error (%)"),
            (axes[1], "reprojection_m", "reprojection error (cm)"),
        ):
            vals = [
                100 * float((r.result or {})[key])
                for r in records
                if (r.result or {}).get(key) is not None
            ]
            if vals:
                ax.hist(vals, bins=15, color="tab:gray")
            ax.set_xlabel(label)
            ax.set_ylabel("trials")
        fig.tight_layout()
        path = out_dir / "cabinets_errors.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)

        po = summary["per_object"]
        fig, ax = plt.subplots(figsize=(8, max(3.0, 0.22 * len(po))))
        names = list(po)
        ax.barh(range(len(names)), [100 * (po[k]["rate"] or 0) for k in names], color="tab:green")
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_xlabel("overall success (%)")
        ax.set_xlim(0, 100)
        fig.tight_layout()
        path = out_dir / "cabinets_per_object.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
        return files
