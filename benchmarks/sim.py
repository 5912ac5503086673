"""Simulator speed: physics steps per second with the robot in contact, camera frame rates.

Run: ``.venv/bin/python benchmarks/sim.py`` (``--quick`` for a smoke run).

1. Physics: steps per second (one step = 1/240 s of simulated time) of the robot holding a
   drawer handle and pulling on it (contacts at the fingers, impedance control, mechanism
   forces), in a small and in the large kitchen. Baseline in the same run: the same kitchen
   stepped without the robot. The ratio is robot / baseline; the real-time factor is
   steps/s / 240.
2. Camera: frames per second of ``capture`` (render + depth sensor model) at 640 x 480 and
   320 x 240 for each renderer available (TinyRenderer always, EGL when the plugin loads).
   Baseline: TinyRenderer at 640 x 480; the ratio is fps / baseline fps.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

from articulation import Pose  # noqa: E402
from robot_iface.robot import BasePose  # noqa: E402
from robot_iface.sim import SimConfig, SimRobot, SimWorld, load_kitchen  # noqa: E402

R_HANDLE_GRIPPER = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
STIFF = np.array([600.0, 600.0, 500.0, 500.0, 80.0, 80.0, 40.0])
DAMP = np.array([50.0, 50.0, 40.0, 40.0, 6.0, 6.0, 3.0])


def grasp_pose(X_world_handle: Pose, back_m: float) -> Pose:
    m = np.eye(4)
    m[:3, :3] = X_world_handle.rotation_matrix() @ R_HANDLE_GRIPPER
    m[:3, 3] = X_world_handle.position + X_world_handle.rotation_matrix()[:, 0] * back_m
    return Pose.from_matrix(m)


def move(robot: SimRobot, X_world_gripper: Pose) -> None:
    q = robot.inverse_kinematics(robot.base_pose().as_pose().inverse() @ X_world_gripper)
    if q is None:
        raise RuntimeError("benchmark pose out of reach")
    robot.command_arm(q, stiffness=STIFF, damping=DAMP)
    for _ in range(100):
        robot.step(0.1)
        if np.abs(robot.arm_state().positions - q).max() < 0.01:
            return


def robot_in_contact(kitchen: str, object_id: str) -> SimRobot:
    """A robot holding ``object_id``'s handle and pulling on it (the object locked)."""
    robot = SimRobot(SimConfig(kitchen=kitchen, renderer="tiny"))
    world = robot.world
    spec = world.kitchen.object(object_id)
    normal = spec.X_world_object().rotation_matrix()[:, 0]
    X = world.handle_pose(object_id)
    xy = X.position + normal * 0.8
    robot.reset_base(
        BasePose(float(xy[0]), float(xy[1]), float(np.arctan2(-normal[1], -normal[0])))
    )
    robot.set_torso_height(float(np.clip(X.position[2] - 0.45, 0.0, 0.45)))
    robot.open_gripper()
    move(robot, grasp_pose(X, 0.12))
    move(robot, grasp_pose(X, 0.0))
    robot.close_gripper(force_n=60.0)
    world.set_locked(object_id, True)
    q = robot.inverse_kinematics(robot.base_pose().as_pose().inverse() @ grasp_pose(X, 0.02))
    assert q is not None
    robot.command_arm(q, stiffness=STIFF, damping=DAMP)
    robot.step(0.5)
    return robot


def physics_rows(steps: int) -> list[tuple[str, float, float]]:
    rows = []
    for kitchen, oid in (
        ("kitchen1", "kitchen1/drawer_top_left"),
        ("kitchen5", "kitchen5/drawer_top"),
    ):
        with SimWorld(load_kitchen(kitchen)) as world:
            t0 = time.perf_counter()
            for _ in range(steps):
                world.step()
            base = steps / (time.perf_counter() - t0)
        with robot_in_contact(kitchen, oid) as robot:
            contact = robot.wrist_wrench().force[2]
            t0 = time.perf_counter()
            robot.step(steps * robot.world.time_step_s)
            rate = steps / (time.perf_counter() - t0)
        rows.append(
            (
                f"{kitchen} ({len(load_kitchen(kitchen).objects)} objects, pull {contact:.0f} N)",
                rate,
                base,
            )
        )
    return rows


def camera_rows(frames: int) -> list[tuple[str, str, float]]:
    rows = []
    for renderer in ("tiny", "egl"):
        try:
            robot = SimRobot(SimConfig(kitchen="kitchen1", renderer=renderer))
        except Exception as exc:  # the EGL plugin may be missing: report, do not fail
            rows.append((renderer, f"unavailable ({exc})", float("nan")))
            continue
        with robot:
            robot.point_head(np.array([1.5, 2.8, 0.6]))
            for low_res, label in ((False, "640x480"), (True, "320x240")):
                robot.capture(low_res=low_res)  # warm up
                t0 = time.perf_counter()
                for _ in range(frames):
                    robot.capture(low_res=low_res)
                rows.append((renderer, label, frames / (time.perf_counter() - t0)))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short smoke run")
    args = parser.parse_args(argv)
    steps = 240 if args.quick else 2400
    frames = 2 if args.quick else 20

    print("physics (1 step = 1/240 s simulated)")
    print(f"{'world':<42} {'steps/s':>9} {'no robot':>9} {'ratio':>6} {'x real time':>11}")
    for name, rate, base in physics_rows(steps):
        print(f"{name:<42} {rate:9.0f} {base:9.0f} {rate / base:6.2f} {rate / 240:11.1f}")

    print("\ncamera (capture = render + depth sensor model)")
    rows = camera_rows(frames)
    baseline = next(fps for r, label, fps in rows if r == "tiny" and label == "640x480")
    print(f"{'renderer':<9} {'mode':<10} {'fps':>7} {'ratio':>6}")
    for renderer, label, fps in rows:
        print(f"{renderer:<9} {label:<10} {fps:7.1f} {fps / baseline:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
