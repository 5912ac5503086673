"""The ``teach-repeat`` protocol (Nagahama et al.): teach a door once by clicks, repeat it.

Six objects of the seed kitchens (two drawers, two left- and two right-hinged doors), each
trial in a fresh world: the object is taught through the operator page's backend
(``robot_iface.service._web.OperatorWeb``, the same calls the page makes) by clicks at the
pixels of its front's diagonal and its handle, computed from the simulator's ground truth
(evaluation only), with the right model; then, from one of two positions (in front, and
0.3 m to the side), it is closed and opened again from a handle click alone: the door is
recalled from its door features and the click, and operated along its stored model.

Measured per repetition: visual recall (the taught object recalled from door features),
grasp (no grasp failure), manipulation (the opening criterion in the simulator).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from robot_iface.eval._protocol import EvalProtocol, Target, markdown_table, pct, rate_row
from robot_iface.eval._records import TrialRecord, TrialSpec

__all__ = ["OBJECTS", "TeachRepeatProtocol"]

#: (kitchen, object, taught model, teaching distance in metres)
OBJECTS: tuple[tuple[str, str, str, float], ...] = (
    ("kitchen2", "drawer_pots", "drawer", 1.0),
    ("kitchen2", "drawer_top", "drawer", 1.1),
    ("kitchen2", "door_left_hinged", "left_hinge", 1.1),
    ("kitchen3", "door_left_hinged", "left_hinge", 1.1),
    ("kitchen2", "door_right_hinged", "right_hinge", 1.1),
    ("kitchen3", "door_right_hinged", "right_hinge", 1.1),
)
#: Repetition positions: (name, lateral offset in metres) at the teaching distance.
POSITIONS = (("front", 0.0), ("side", 0.3))
#: Success (the paper's bars about the taught opening): drawers opened to the taught stroke
#: within this (m) and closed within this (m); the paper's drawers ran 0.6 m, the seed
#: kitchens' run 0.44-0.48 m, so drawers are taught with 0.4 m.
DRAWER_OPEN_TOL_M, DRAWER_CLOSED_M = 0.05, 0.05
#: The taught openings (``robot_iface.skills._teach.DRAWER_STROKE_M`` and ``DOOR_ANGLE_RAD``,
#: repeated here so that this module imports without the skills).
TAUGHT_DRAWER_M, TAUGHT_DOOR_RAD = 0.4, float(np.pi / 2)
#: Success: doors opened to 90 degrees within this (rad, 10 deg), closed within this (rad).
DOOR_OPEN_TOL_RAD, DOOR_CLOSED_RAD = float(np.radians(10.0)), float(np.radians(10.0))
_GRASP_FAILURES = frozenset({"handle_not_found", "grasp_failed", "slipped_at_start"})


def _place(robot: Any, object_id: str, distance_m: float, side_m: float) -> None:
    """Stand in front of an object and look at it (trial set-up: ground truth)."""
    from robot_iface.robot import BasePose

    def place(r: Any) -> None:
        spec = r.world.kitchen.object(object_id)
        X = spec.X_world_object()
        R = X.rotation_matrix()
        handle = r.world.ground_truth(object_id).X_world_handle_closed.position
        pos = handle + R[:, 0] * distance_m + R[:, 1] * side_m
        yaw = float(np.arctan2(-R[1, 0], -R[0, 0]))
        r.reset_base(BasePose(float(pos[0]), float(pos[1]), yaw))
        r.set_torso_height(float(np.clip(handle[2] - 0.45, 0.0, 0.45)))
        r.point_head(X.position)

    robot.run(place)


def truth_clicks(robot: Any, frame: Mapping[str, Any], object_id: str) -> dict[str, Any]:
    """Pixels of an object's closed front's top-left and bottom-right corners and of its
    handle now, in a frame of ``OperatorWeb.capture`` (ground truth: evaluation only)."""
    from articulation import Pose
    from robot_iface.service._web import project_points

    def read(r: Any) -> tuple[Any, float, float, Any]:
        o = r.world.kitchen.object(object_id)
        return o.X_world_object(), o.width_m, o.height_m, r.world.handle_pose(object_id)

    X, w, h, X_handle = robot.run(read)
    R, c = X.rotation_matrix(), X.position
    corners = np.array(
        [c - R[:, 1] * w / 2 + R[:, 2] * h / 2, c + R[:, 1] * w / 2 - R[:, 2] * h / 2]
    )
    cam = frame["camera"]
    X_cam = Pose(
        np.array(cam["X_world_camera"]["position"]), np.array(cam["X_world_camera"]["quaternion"])
    )
    K = np.array(cam["K"])
    return {
        "corners": project_points(corners, K, X_cam).tolist(),
        "handle": project_points(X_handle.position, K, X_cam)[0].tolist(),
    }


def _success(kind: str, action: str, opening: float) -> bool:
    """The paper's bar: opened to the taught opening within a tolerance, or closed."""
    if kind == "drawer":
        if action == "open":
            return abs(opening - TAUGHT_DRAWER_M) <= DRAWER_OPEN_TOL_M
        return opening <= DRAWER_CLOSED_M
    if action == "open":
        return abs(opening - TAUGHT_DOOR_RAD) <= DOOR_OPEN_TOL_RAD
    return abs(opening) <= DOOR_CLOSED_RAD


def run_teach_repeat(
    kitchen: str,
    object_id: str,
    model: str,
    *,
    distance_m: float,
    side_m: float,
    seed: int,
    actions: Sequence[str] = ("close", "open"),
) -> dict[str, Any]:
    """One trial: teach ``object_id`` from in front, then each action from the position."""
    from knowledge import SemanticMap
    from robot_iface.service._config import ServiceConfig
    from robot_iface.service._serve import RobotThread
    from robot_iface.service._sparql import ServiceError
    from robot_iface.service._web import OperatorWeb
    from robot_iface.sim import SimConfig, SimRobot

    kind = "drawer" if model == "drawer" else "door"
    out: dict[str, Any] = {"object": f"{kitchen}/{object_id}", "kind": kind, "model": model}
    from robot_iface.eval._cabinets import _Recording

    # the true opening is sampled at every few control steps: a spring-loaded (self-closing)
    # drawer shuts again when the hand lets go, so an opening counts at its peak
    robot = RobotThread(
        lambda: _Recording(SimRobot(SimConfig(kitchen=kitchen, seed=seed)), object_id)
    )

    def now() -> float:
        return float(robot.run(lambda r: r.now()))

    def reached(action: str, t0: float) -> tuple[float, float]:
        """(final opening, the opening that counts: the peak while opening, else final)."""
        final = float(robot.run(lambda r: r.world.opening(object_id)))
        if action != "open":
            return final, final
        t1 = now()
        peak = robot.run(lambda r: (r.sample(), r.max_opening(t0, t1))[1])
        return final, final if peak is None else max(final, float(peak))

    smap = SemanticMap.open("memory:")
    web = OperatorWeb(smap, robot, ServiceConfig())
    try:
        _place(robot, object_id, distance_m, 0.0)
        frame = web.capture()
        clicks = truth_clicks(robot, frame, object_id)
        taught_iri = None
        t_teach = now()
        try:
            web.teach(
                {
                    "frame": frame["frame"],
                    "corners": clicks["corners"],
                    "handle": clicks["handle"],
                    "model": model,
                }
            )
            view = web.wait()
            assert view is not None
            taught_iri = view.object
            out["teach_state"] = view.state
            out["teach_message"] = view.message
            out["teach_failure"] = view.failure_mode
        except ServiceError as err:
            out["teach_state"] = "refused"
            out["teach_message"] = err.message
            out["teach_failure"] = err.code
        final, opening = reached("open", t_teach)
        out["teach_opening"] = opening
        out["teach_final_opening"] = final
        current = None if taught_iri is None else smap.current_model(taught_iri)
        out["model_source"] = None if current is None else current.source
        out["taught"] = out["teach_state"] == "succeeded" and _success(kind, "open", opening)
        reps = []
        for action in actions:
            if taught_iri is None:  # nothing to repeat: each repetition counts as failed
                reps.append(
                    {
                        "action": action,
                        "recalled": False,
                        "visual_recall": False,
                        "similarity": None,
                        "state": "not_taught",
                        "failure_mode": "not_taught",
                        "message": "the object was not taught",
                        "opening": opening,
                        "grasped": False,
                        "success": False,
                    }
                )
                continue
            rep: dict[str, Any] = {"action": action, "reset_closed": False}
            left_at = float(robot.run(lambda r: r.world.opening(object_id)))
            if action == "open" and not _success(kind, "close", left_at):
                # every OPEN starts from closed: a CLOSE that failed left the object open, and
                # it is shut by hand (evaluation), so the OPEN is tested and not given away
                robot.run(lambda r: r.world.set_opening(object_id, 0.0))
                rep["reset_closed"] = True
            _place(robot, object_id, distance_m, side_m)
            frame = web.capture()
            clicks = truth_clicks(robot, frame, object_id)
            t_rep = now()
            try:
                got = web.operate(
                    {"frame": frame["frame"], "handle": clicks["handle"], "action": action}
                )
                recalled = got["recalled"]
                rep["recalled"] = recalled["object"] == taught_iri
                rep["visual_recall"] = rep["recalled"] and recalled["similarity"] is not None
                rep["similarity"] = recalled["similarity"]
                rep["recall_note"] = recalled.get("note")
                rep["q_seen"] = recalled.get("q_seen")
                view = web.wait()
                assert view is not None
                rep["state"] = view.state
                rep["failure_mode"] = view.failure_mode
                rep["message"] = view.message
            except ServiceError as err:
                rep.update(
                    recalled=False,
                    visual_recall=False,
                    similarity=None,
                    state="refused",
                    failure_mode=err.code,
                    message=err.message,
                )
            final, q = reached(action, t_rep)
            rep["opening"] = q
            rep["final_opening"] = final
            rep["grasped"] = rep["recalled"] and rep["failure_mode"] not in _GRASP_FAILURES
            rep["success"] = (
                rep["recalled"] and rep["state"] == "succeeded" and _success(kind, action, q)
            )
            reps.append(rep)
        out["repetitions"] = reps
        return out
    finally:
        web.close()
        robot.close()
        smap.close()


class TeachRepeatProtocol(EvalProtocol):
    """Six objects taught once, 24 repetitions from two positions (Nagahama et al.)."""

    name = "teach-repeat"
    title = "Teach once, repeat from a handle click"
    description = (
        "Six objects (two drawers, two left- and two right-hinged doors) of the seed kitchens "
        "taught once by clicks on the camera image (the door chosen by its diagonal, the "
        "handle clicked, the model chosen) through the operator page's backend, then closed "
        "and opened again from a handle click alone from two positions (in front, and 0.3 m "
        "to the side): 12 trials in fresh worlds, 24 repetitions (Nagahama et al.). Success: "
        "drawers opened to the taught 0.4 m within 5 cm and closed within 5 cm; doors opened "
        "to the taught 90 deg within 10 deg and closed within 10 deg (the paper's bars; its "
        "drawers ran 0.6 m, the seed kitchens' run 0.44-0.48 m, so drawers are taught with "
        "0.4 m); an opening counts at its peak during the task (sampled in the simulator: "
        "spring-loaded drawers shut again when the hand lets go), a closing where the task "
        "left it; an OPEN after a failed CLOSE starts from closed (the evaluation shuts the "
        "object first, so no OPEN is given away by a door left open)."
    )
    targets = (
        Target("teaching", ("teaching", "rate"), ">=", 1.0, "100 %"),
        Target("repetition", ("repetition", "rate"), ">=", 0.95, "71 %"),
        Target("visual recall", ("recall", "rate"), ">=", 1.0, "100 %"),
    )
    trial_timeout_s = 900.0
    preload = ("robot_iface.service._web", "robot_iface.tasks", "mapping")

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        specs = []
        i = 0
        for kitchen, obj, model, dist in OBJECTS:
            for pos, side in POSITIONS:
                specs.append(
                    TrialSpec(
                        f"{kitchen}/{obj}@{pos}",
                        i,
                        seed * 1000 + i,
                        {
                            "kitchen": kitchen,
                            "object": obj,
                            "model": model,
                            "distance_m": dist,
                            "side_m": side,
                            "position": pos,
                        },
                    )
                )
                i += 1
        return specs

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        p = spec.params
        return run_teach_repeat(
            str(p["kitchen"]),
            str(p["object"]),
            str(p["model"]),
            distance_m=float(p["distance_m"]),
            side_m=float(p["side_m"]),
            seed=spec.seed,
        )

    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        done = [r for r in records if not r.crashed and r.result is not None]
        reps = [(r, x) for r in done for x in (r.result or {}).get("repetitions", [])]
        recalled = [x for _, x in reps if x["recalled"]]
        grasped = [x for x in recalled if x["grasped"]]
        per_object: dict[str, dict[str, Any]] = {}
        for r in done:
            res = r.result or {}
            row = per_object.setdefault(
                str(res.get("object")), {"taught": 0, "trials": 0, "repetitions": 0, "successes": 0}
            )
            row["trials"] += 1
            row["taught"] += int(bool(res.get("taught")))
            for x in res.get("repetitions", []):
                row["repetitions"] += 1
                row["successes"] += int(bool(x["success"]))
        by: dict[str, dict[str, Any]] = {}
        for key in ("front", "side", "open", "close"):
            sel = [x for r, x in reps if key in (r.params.get("position"), x["action"])]
            by[key] = rate_row(len(sel), sum(1 for x in sel if x["success"]))
        failures = Counter(
            str(x.get("failure_mode") or ("not_recalled" if not x["recalled"] else "criterion"))
            for _, x in reps
            if not x["success"]
        )
        return {
            "teaching": rate_row(
                len(records), sum(1 for r in done if (r.result or {}).get("taught"))
            ),
            # visual recall needs the closed front (an open door is no detected rectangle):
            # counted on the repetitions that open
            "recall": rate_row(
                sum(1 for _, x in reps if x["action"] == "open"),
                sum(1 for _, x in reps if x["action"] == "open" and x["visual_recall"]),
            ),
            "recall_any": rate_row(len(reps), len(recalled)),
            "grasp": rate_row(len(recalled), len(grasped)),
            "manipulation": rate_row(len(grasped), sum(1 for x in grasped if x["success"])),
            "repetition": rate_row(len(reps), sum(1 for _, x in reps if x["success"])),
            "by_position_and_action": by,
            "failure_modes": dict(sorted(failures.items())),
            "per_object": per_object,
            "crashed": sum(1 for r in records if r.crashed),
            "opens_from_reset": sum(1 for _, x in reps if x.get("reset_closed")),
        }

    def report(self, summary: Mapping[str, Any], records: Sequence[TrialRecord]) -> str:
        paper = {"teaching": "100 %", "recall": "100 %", "repetition": "71 %"}
        rows = [
            [name, s["trials"], s["successes"], pct(s["rate"]), paper.get(key, "n/a")]
            for key, name in (
                ("teaching", "teaching"),
                ("recall", "visual recall (door features + click; closed fronts: OPEN)"),
                ("recall_any", "recall (features, or the stored model for an open door)"),
                ("grasp", "grasp (of recalled)"),
                ("manipulation", "manipulation (of grasped)"),
                ("repetition", "repetition (overall)"),
            )
            for s in [summary[key]]
        ]
        out = [
            "## Sub-skills\n",
            markdown_table(["", "trials", "successes", "rate", "paper"], rows),
            "\n## By position and action\n",
            markdown_table(
                ["", "trials", "successes", "rate"],
                [
                    [k, v["trials"], v["successes"], pct(v["rate"])]
                    for k, v in summary["by_position_and_action"].items()
                ],
            ),
            "\n## Per object\n",
            markdown_table(
                ["object", "trials", "taught", "repetitions", "successes"],
                [
                    [k, v["trials"], v["taught"], v["repetitions"], v["successes"]]
                    for k, v in summary["per_object"].items()
                ],
            ),
        ]
        n_reset = summary.get("opens_from_reset", 0)
        out.append(
            f"\nOPEN repetitions started from closed after a failed CLOSE (shut by the "
            f"evaluation): {n_reset}."
        )
        if summary["failure_modes"]:
            out.append(
                "\nFailed repetitions by mode: "
                + ", ".join(f"{k} {v}" for k, v in summary["failure_modes"].items())
            )
        return "\n".join(out) + "\n"

    def failure_explanation(
        self, target: Target, summary: Mapping[str, Any], records: Sequence[TrialRecord]
    ) -> str:
        if target.path[0] == "teaching":
            bad = [
                f"{r.trial_id}: {r.result.get('teach_message')} (opened to "
                f"{float(r.result.get('teach_opening') or 0.0):.2f} in the simulator)"
                for r in records
                if r.result is not None and not r.result.get("taught")
            ]
            return "; ".join(bad[:6])
        modes = summary.get("failure_modes", {})
        return ", ".join(f"{k} ({v})" for k, v in modes.items())
