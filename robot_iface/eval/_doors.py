"""The ``doors`` protocol (Jain & Kemp): the room doors of ``rooms1``, five trials each.

Each trial starts the robot in front of one door (a seeded start pose 1.0-1.2 m from the
lever, up to 0.1 m to either side, heading within 0.1 rad) with a coarse point near the
lever (a click, a few centimetres off), runs the room-door behaviour (locate the lever by
touch, decide locked, twist, decide pushable, open and traverse; ``traverse_door``) and
records what the robot did. Ground truth decides, after the behaviour returned: the lever
found within 5 cm of the true bar, locked decided right, the latch released (the leaf
moved off its latch), the side decided right, the base beyond the door plane.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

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

__all__ = [
    "DOORS_KITCHEN",
    "TRIALS_PER_DOOR",
    "RoomDoorsProtocol",
    "room_doors_available",
]

#: The kitchen spec whose ``[[doors]]`` the protocol runs on.
DOORS_KITCHEN = "rooms1"
#: Trials per door (Jain & Kemp: five).
TRIALS_PER_DOOR = 5
#: A lever found by touch within this of the true bar centre counts as located, metres.
LOCATE_TOLERANCE_M = 0.05
#: The base counts as through the doorway this far beyond the door plane, metres.
THROUGH_M = 0.3
#: A pull door counts as opened at this true opening, radians (the behaviour pulls it to
#: ``DoorConfig.pull_open_rad``, 0.35 rad, by its lever, then swings it aside by its edge).
PULL_OPEN_RAD = 0.3
#: The sub-skills, in order, as summary keys.
SUB_SKILLS = ("locate_handle", "decide_locked", "twist", "decide_pushable", "open_and_traverse")
#: The behaviour's phases in the order they run (``DoorResult.phase_peaks_n`` keys).
PHASES = (
    "align", "touch", "find_lever", "probe", "twist", "push_test", "push", "pull", "swing",
    "traverse",
)  # fmt: skip


def room_doors_available() -> bool:
    """True if the simulator's ``rooms1`` spec has room doors."""
    from robot_iface.sim import load_kitchen

    return bool(load_kitchen(DOORS_KITCHEN).doors)


def _doors() -> list[Any]:
    """The door specs of the protocol's kitchen, the locked ones first (the quickest trials)."""
    from robot_iface.sim import load_kitchen

    doors = list(load_kitchen(DOORS_KITCHEN).doors)
    return sorted(doors, key=lambda d: (not d.locked, doors.index(d)))


class RoomDoorsProtocol(EvalProtocol):
    """Room doors of ``rooms1``, five trials each, one locked (Jain & Kemp 2009)."""

    name = "doors"
    title = "Room doors: locate, twist, push, traverse"
    description = (
        "Room doors with spring-loaded lever handles (Jain & Kemp), replayed in the simulator "
        f"on the six doors of `{DOORS_KITCHEN}` (push and pull side, left and right hinges, "
        "both lever directions, one locked, one blocked), "
        f"{TRIALS_PER_DOOR} trials each from seeded start poses 1.0-1.2 m in front of the "
        "lever with a coarse point a few cm off it. The behaviour locates the lever by touch, "
        "decides whether it is locked, twists it down with force feedback, decides whether "
        "the door can be pushed, opens it and drives through. Ground truth decides each "
        "sub-skill after the behaviour returned."
    )
    targets = (
        Target("locked door detected", ("locked_detected", "rate"), ">=", 1.0, "6/6"),
        Target("unlocked doors traversed", ("traversed", "rate"), ">=", 23 / 24, "21/24"),
        Target("contact force within the limit", ("force_within_limit", "rate"), ">=", 1.0, "n/a"),
    )
    trial_timeout_s = 900.0
    preload = ("robot_iface.sim", "robot_iface.skills._door_tasks")

    def check_available(self) -> None:
        from robot_iface.eval._protocol import ProtocolUnavailableError

        if not room_doors_available():
            raise ProtocolUnavailableError(
                f"the doors protocol needs room doors in the {DOORS_KITCHEN!r} kitchen spec "
                "([[doors]] tables); it has none"
            )

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        self.check_available()
        specs: list[TrialSpec] = []
        doors = _doors()
        for k in range(TRIALS_PER_DOOR):
            for door in doors:
                idx = len(specs)
                s = trial_seed(seed, idx)
                gen = np.random.default_rng(s)
                specs.append(
                    TrialSpec(
                        f"{DOORS_KITCHEN}/{door.name}#{k}",
                        idx,
                        s,
                        {
                            "kitchen": DOORS_KITCHEN,
                            "door": door.name,
                            "locked": door.locked,
                            "blocked": door.blocked,
                            "opens": door.opens,
                            "distance_m": float(gen.uniform(1.0, 1.2)),
                            "lateral_m": float(gen.uniform(-0.1, 0.1)),
                            "yaw_rad": float(gen.uniform(-0.1, 0.1)),
                            "click_error_m": [float(v) for v in gen.normal(0.0, 0.015, 3)],
                        },
                    )
                )
        return specs

    def run_trial(self, spec: TrialSpec) -> dict[str, Any]:
        from knowledge import SemanticMap
        from robot_iface.robot import BasePose
        from robot_iface.sim import SimConfig, SimRobot
        from robot_iface.skills._door_tasks import traverse_door
        from robot_iface.skills._doors import DoorConfig

        p = spec.params
        name = str(p["door"])
        cfg = DoorConfig()
        with SimRobot(
            SimConfig(kitchen=str(p["kitchen"]), seed=spec.seed, renderer="tiny")
        ) as robot:
            d = robot.world.doors.spec(name)
            # the start pose and the click: from the spec (the protocol's setup, not the skill)
            X_door = d.X_world_door()
            h = d.X_world_handle().position
            front = X_door.rotation_matrix()[:, 0]
            right = X_door.rotation_matrix()[:, 1]
            base = h + float(p["distance_m"]) * front + float(p["lateral_m"]) * right
            yaw = math.atan2(-front[1], -front[0]) + float(p["yaw_rad"])
            robot.reset_base(BasePose(float(base[0]), float(base[1]), yaw))
            click = h + np.asarray(p["click_error_m"], dtype=np.float64)
            with SemanticMap.open("memory:") as smap:
                door_iri = f"https://w3id.org/artimap/data/{d.door_id}"
                result, episode = traverse_door(
                    smap,
                    robot,
                    door_iri,
                    point_world=click,
                    rng=np.random.default_rng(spec.seed),
                    config=cfg,
                )
                facts_written = any(ep.iri == episode.iri for ep in smap.episodes(door_iri))
            # --- evaluation only from here: ground truth -------------------------------------
            st = robot.world.doors.state(name)
            X_door_world = X_door.inverse()
            bx = X_door_world.transform_points([robot.base_pose().as_pose().position])[0][0]
            found = result.X_world_handle
            locate_err = (
                None if found is None else float(np.linalg.norm(np.asarray(found.position) - h))
            )
            released = bool(st.opening > 0.03) or result.pushable is not None
            return {
                "door": name,
                "locked_true": d.locked,
                "blocked_true": d.blocked,
                "opens_true": d.opens,
                "lever_true": d.lever,
                "hinge_true": d.hinge,
                "outcome": result.outcome.value,
                "failure_mode": None if result.failure_mode is None else result.failure_mode.value,
                "phase": result.phase,
                "located": locate_err is not None and locate_err < LOCATE_TOLERANCE_M,
                "locate_error_m": locate_err,
                "locked_decided": bool(result.locked),
                "lever_direction": result.lever_direction,
                "hinge": result.hinge,
                "doorway_width_m": result.doorway_width_m,
                "width_true_m": d.width_m,
                "released": released,
                "pushable": result.pushable,
                "opens": result.opens,
                "traversed": bool(result.traversed and bx < -THROUGH_M),
                "base_beyond_m": float(-bx),
                "opening_rad": float(st.opening),
                "pull_opened": bool(
                    d.opens == "pull" and result.opens == "pull" and st.opening >= PULL_OPEN_RAD
                ),
                "max_force_n": float(result.max_force_n),
                "raw_peak_n": float(result.raw_peak_n),
                "limit_n": float(cfg.limit_n),
                "phase_peaks_n": {k: float(v) for k, v in result.phase_peaks_n},
                "phase_times_s": {k: float(v) for k, v in result.phase_times_s},
                "episode_recorded": facts_written,
            }

    # tables -----------------------------------------------------------------------------------
    def tables(self, records: Sequence[TrialRecord]) -> dict[str, Any]:
        def res(r: TrialRecord) -> Mapping[str, Any]:
            return r.result or {}

        done = [r for r in records if not r.crashed]
        locked = [r for r in records if r.params.get("locked")]
        unlocked = [r for r in records if not r.params.get("locked")]
        free = [r for r in unlocked if not r.params.get("blocked")]
        blocked = [r for r in unlocked if r.params.get("blocked")]
        located = [r for r in records if res(r).get("located")]

        def decided_locked_right(r: TrialRecord) -> bool:
            x = res(r)
            return bool(x) and bool(x.get("locked_decided")) == bool(r.params.get("locked"))

        sub = {
            "locate_handle": rate_row(len(records), len(located)),
            "decide_locked": rate_row(len(located), sum(decided_locked_right(r) for r in located)),
            "twist": rate_row(
                sum(bool(res(r).get("located")) for r in unlocked),
                sum(bool(res(r).get("located")) and bool(res(r).get("released")) for r in unlocked),
            ),
            "decide_pushable": rate_row(
                sum(res(r).get("pushable") is not None for r in unlocked),
                sum(
                    res(r).get("pushable") is not None
                    and bool(res(r).get("pushable")) == (r.params.get("opens") == "push")
                    for r in unlocked
                ),
            ),
            "open_and_traverse": rate_row(
                sum(res(r).get("pushable") is not None for r in free),
                sum(bool(res(r).get("traversed")) for r in free),
            ),
        }
        modes: dict[str, int] = {}
        for r in records:
            key = _mode(r)
            modes[key] = modes.get(key, 0) + 1
        per_door: dict[str, Any] = {}
        for r in records:
            name = str(r.params.get("door"))
            row = per_door.setdefault(name, {"trials": 0, "successes": 0, "modes": {}})
            row["trials"] += 1
            row["successes"] += int(_trial_succeeded(r))
            m = _mode(r)
            row["modes"][m] = row["modes"].get(m, 0) + 1
        pull = [r for r in free if r.params.get("opens") == "pull"]
        within = [
            r
            for r in done
            if float(res(r).get("max_force_n", math.inf)) < float(res(r).get("limit_n", 20.0))
        ]
        return {
            "sub_skills": sub,
            "locked_detected": rate_row(
                len(locked), sum(bool(res(r).get("locked_decided")) for r in locked)
            ),
            "traversed": rate_row(len(free), sum(bool(res(r).get("traversed")) for r in free)),
            "pull_opened": rate_row(len(pull), sum(bool(res(r).get("pull_opened")) for r in pull)),
            "blocked_stopped": rate_row(
                len(blocked), sum(res(r).get("failure_mode") == "blocked" for r in blocked)
            ),
            "overall": rate_row(len(records), sum(_trial_succeeded(r) for r in records)),
            "failure_modes": dict(sorted(modes.items())),
            "force_within_limit": rate_row(len(done), len(within)),
            "peak_force_n": stats_row(res(r).get("max_force_n") for r in done),
            "phase_peak_force_n": _phase_peaks(done),
            "raw_peak_force_n": stats_row(res(r).get("raw_peak_n") for r in done),
            "lever_direction": rate_row(
                sum(res(r).get("lever_direction") is not None for r in done),
                sum(
                    res(r).get("lever_direction") is not None
                    and res(r).get("lever_direction") == res(r).get("lever_true")
                    for r in done
                ),
            ),
            "hinge": rate_row(
                sum(res(r).get("hinge") is not None for r in done),
                sum(
                    res(r).get("hinge") is not None
                    and res(r).get("hinge") == res(r).get("hinge_true")
                    for r in done
                ),
            ),
            "width_error_cm": stats_row(
                (
                    None
                    if res(r).get("doorway_width_m") is None
                    else 100.0 * (float(res(r)["doorway_width_m"]) - float(res(r)["width_true_m"]))
                )
                for r in done
            ),
            "per_door": {
                k: {
                    **rate_row(v["trials"], v["successes"]),
                    "modes": dict(sorted(v["modes"].items())),
                }
                for k, v in sorted(per_door.items())
            },
        }

    def report(self, summary: Mapping[str, Any], records: Sequence[TrialRecord]) -> str:
        sub = summary["sub_skills"]
        rows = [
            [k.replace("_", " "), sub[k]["trials"], sub[k]["successes"], pct(sub[k]["rate"])]
            for k in SUB_SKILLS
        ]
        pf = summary["peak_force_n"]
        out = [
            "## Sub-skills",
            "",
            markdown_table(["sub-skill", "trials", "successes", "rate"], rows),
            "",
            "Each sub-skill counts the trials that reached it: *decide locked* those whose "
            "lever was located, *twist* the located unlocked doors (released: the leaf left "
            "its latch or the push test ran), *decide pushable* the push tests, *open and "
            "traverse* the unblocked doors whose push test ran.",
            "",
            "## Seed targets",
            "",
            markdown_table(
                ["measure", "trials", "successes", "rate", "paper"],
                [
                    ["locked door detected", *_row(summary["locked_detected"]), "6/6"],
                    ["unlocked doors traversed", *_row(summary["traversed"]), "21/24"],
                    [
                        f"pull doors opened >= {PULL_OPEN_RAD} rad",
                        *_row(summary["pull_opened"]),
                        "n/a",
                    ],
                    ["blocked door stopped (blocked)", *_row(summary["blocked_stopped"]), "n/a"],
                    ["overall (expected outcome)", *_row(summary["overall"]), "n/a"],
                ],
            ),
            "",
            "## Failure modes",
            "",
            markdown_table(
                ["mode", "trials"], [[f"`{k}`", v] for k, v in summary["failure_modes"].items()]
            ),
            "",
            "## Contact force",
            "",
            f"Peak contact force per trial (wrist force low-passed over 3 control cycles): "
            f"mean {num(pf['mean'])} N, max {num(pf['max'])} N; "
            f"{pct(summary['force_within_limit']['rate'])} of trials stayed under the limit. "
            f"Largest unfiltered sample: {num(summary['raw_peak_force_n']['max'])} N.",
            "",
            "Peak contact force per phase (filtered), over the trials that reached the phase:",
            "",
            markdown_table(
                ["phase", "trials", "mean (N)", "max (N)", "over the limit"],
                [
                    [f"`{k}`", v["n"], num(v["mean"]), num(v["max"]), v["over_limit"]]
                    for k, v in summary.get("phase_peak_force_n", {}).items()
                ],
            ),
            "",
            "## Per door",
            "",
            markdown_table(
                ["door", "trials", "expected outcome", "rate", "modes"],
                [
                    [
                        f"`{k}`",
                        v["trials"],
                        v["successes"],
                        pct(v["rate"]),
                        ", ".join(f"{m} {c}" for m, c in v["modes"].items()),
                    ]
                    for k, v in summary["per_door"].items()
                ],
            ),
        ]
        return "\n".join(out)

    def plots(
        self, summary: Mapping[str, Any], records: Sequence[TrialRecord], out_dir: Path
    ) -> list[Path]:
        """Per-door outcomes and the peak contact force of every trial against the limit."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        files = []
        per = summary["per_door"]
        names = list(per)
        fig, ax = plt.subplots(figsize=(6, 3.2))
        ax.barh(range(len(names)), [100 * (per[k]["rate"] or 0) for k in names], color="tab:green")
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_xlabel("expected outcome (%)")
        ax.set_xlim(0, 100)
        fig.tight_layout()
        path = out_dir / "doors_per_door.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)

        done = [r for r in records if not r.crashed and r.result]
        fig, ax = plt.subplots(figsize=(6, 3.2))
        index = {k: i for i, k in enumerate(names)}
        for r in done:
            x = r.result or {}
            i = index.get(str(r.params.get("door")), 0)
            ax.plot(float(x.get("max_force_n", 0.0)), i, "o", color="tab:blue", alpha=0.7)
        limit = float((done[0].result or {}).get("limit_n", 20.0)) if done else 20.0
        ax.axvline(limit, color="tab:red", ls="--", lw=0.8, label="limit")
        ax.set_yticks(range(len(names)), names, fontsize=8)
        ax.set_xlabel("peak contact force, filtered (N)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out_dir / "doors_peak_force.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
        return files

    def failure_explanation(
        self, target: Target, summary: Mapping[str, Any], records: Sequence[TrialRecord]
    ) -> str:
        modes = ", ".join(
            f"{k} {v}" for k, v in summary["failure_modes"].items() if k not in ("none",)
        )
        text = f"failure modes over all trials: {modes or 'none'}"
        pulled = summary.get("pull_opened", {})
        stuck = summary["failure_modes"].get("opened_not_traversed", 0)
        if target.path[0] == "traversed" and pulled.get("trials") and stuck:
            text += (
                f"; {stuck} pull-door trials opened but not driven through "
                f"(`opened_not_traversed`; {pulled['successes']} of {pulled['trials']} "
                f"pull-door trials opened past {PULL_OPEN_RAD} rad)"
            )
        if target.path[0] == "force_within_limit":
            over: dict[str, list[str]] = {}
            for r in records:
                x = r.result or {}
                if r.crashed or float(x.get("max_force_n", 0.0)) < float(x.get("limit_n", 20.0)):
                    continue
                peaks = x.get("phase_peaks_n") or {}
                phase = max(peaks, key=lambda k: peaks[k]) if peaks else "?"
                over.setdefault(str(r.params.get("door")), []).append(
                    f"{float(x['max_force_n']):.1f} N in {phase}"
                )
            if over:
                text = "over the limit: " + "; ".join(
                    f"`{door}` {len(v)} ({', '.join(v)})" for door, v in sorted(over.items())
                )
        return text


def _phase_peaks(records: Sequence[TrialRecord]) -> dict[str, dict[str, Any]]:
    """Per phase (in the order they run): the stats of the trials' filtered peaks in it and
    how many were at or over the trial's limit."""
    out: dict[str, dict[str, Any]] = {}
    extra = sorted(
        {k for r in records for k in ((r.result or {}).get("phase_peaks_n") or {})} - set(PHASES)
    )
    for phase in (*PHASES, *extra):
        peaks = [
            (float(x["phase_peaks_n"][phase]), float(x.get("limit_n", 20.0)))
            for r in records
            if phase in ((x := r.result or {}).get("phase_peaks_n") or {})
        ]
        if peaks:
            out[phase] = {
                **stats_row(p for p, _ in peaks),
                "over_limit": sum(p >= lim for p, lim in peaks),
            }
    return out


def _row(r: Mapping[str, Any]) -> list[Any]:
    return [r["trials"], r["successes"], pct(r["rate"])]


def _mode(r: TrialRecord) -> str:
    """A trial's failure mode for the tables; a pull door opened but not driven through is
    ``opened_not_traversed``."""
    if r.crashed:
        return "crashed"
    x = r.result or {}
    mode = x.get("failure_mode")
    if mode:
        return str(mode)
    if x.get("opens") == "pull" and not x.get("traversed"):
        return "opened_not_traversed"
    return "none"


def _trial_succeeded(r: TrialRecord) -> bool:
    """The expected outcome: locked reported for a locked door, a blocked stop for a blocked
    one, the base through the doorway for the others."""
    x = r.result
    if not x:
        return False
    if r.params.get("locked"):
        return bool(x.get("locked_decided")) and x.get("failure_mode") == "locked"
    if r.params.get("blocked"):
        return x.get("failure_mode") == "blocked"
    return bool(x.get("traversed"))
