"""Articulation learning: learning curve and latency.

Run: ``.venv/bin/python benchmarks/articulation.py`` (``--quick`` for a smoke run).

1. Learning curve (the seed paper's figure): probability that ``select_model`` picks the
   right model against the distance opened, over many simulated noisy openings of drawers
   and doors at a gripper-tracking noise of 5 mm / 2 degrees with occasional slips. The
   baseline measured in the same run is the same selector fed positions only (what the
   classic implementation used); the ratio column is distance-to-95 % of the baseline over
   ours. Targets: 95 % by 3 cm (drawers) and 10 cm (doors).
2. Latency (run first, while the process is small): full ``select_model`` for N = 50,
   200, 500, 2000 poses, and the distribution of ``OnlineEstimator.update`` (median, p95,
   p99, max; CPU and wall time) over the 100 updates up to N = 100, 500, 1000, 2000 poses
   of one opening, against a baseline measured in the same run: a full ``select_model``
   refit per update. The opening is run 5 times; the per-update minimum over the runs is
   the load-robust estimate. The load average is printed with it. A control runs beside
   the first run: a fixed piece of work (scoring one 2000-pose door three times, about one
   update's cost) timed after every update, so a tail that the fixed work shows too is
   told apart from one of the estimator's own. ``--latency-only`` skips 1.

A PNG of the learning curve is written to ``benchmarks/out/`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

from articulation import (  # noqa: E402
    NoiseModel,
    OnlineEstimator,
    Pose,
    PrismaticModel,
    RevoluteModel,
    select_model,
)
from articulation._quat import qexp, qmul  # noqa: E402

SIGMA_P = 0.005
SIGMA_O = math.radians(2.0)
SLIP_PROBABILITY = 0.03
SPACING_M = 0.001  # one pose per mm of handle travel: a 100 Hz loop opening at 10 cm/s
#: Scorings of a fixed 2000-pose door per reference measurement (about one update's cost).
REFERENCE_REPEATS = 3


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_mechanism(kind: str, rng: np.random.Generator) -> PrismaticModel | RevoluteModel:
    """A drawer (horizontal stroke) or a door (vertical axis, either hinge side)."""
    yaw = rng.uniform(-np.pi, np.pi)
    grasp = random_rotation(rng)
    base = rng.uniform(-1.0, 1.0, size=3)
    if kind == "prismatic":
        direction = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return PrismaticModel(base, direction, grasp)
    radius = rng.uniform(0.25, 0.9)
    axis = np.array([0.0, 0.0, 1.0 if rng.random() < 0.5 else -1.0])
    ref = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return RevoluteModel(base, axis, radius, ref, grasp)


def simulate(
    model: PrismaticModel | RevoluteModel,
    distance_m: float,
    rng: np.random.Generator,
    *,
    spacing_m: float = SPACING_M,
) -> np.ndarray:
    """Noisy grasp poses over ``distance_m`` of handle travel, with occasional slips."""
    scale = model.radius if isinstance(model, RevoluteModel) else 1.0
    n = max(3, round(distance_m / spacing_m) + 1)
    q = np.linspace(0.0, distance_m / scale, n)
    traj = model.forward_many(q)
    traj[:, :3] += rng.normal(0.0, SIGMA_P, size=(n, 3))
    traj[:, 3:] = qmul(traj[:, 3:], qexp(rng.normal(0.0, SIGMA_O, size=(n, 3))))
    slips = rng.random(n) < SLIP_PROBABILITY
    for i in np.flatnonzero(slips):
        d = rng.normal(size=3)
        traj[i, :3] += d / np.linalg.norm(d) * rng.uniform(0.02, 0.06)
        v = rng.normal(size=3)
        traj[i, 3:] = qmul(
            traj[i, 3:], qexp(v / np.linalg.norm(v) * math.radians(rng.uniform(5, 20)))
        )
    return traj


def learning_curve(
    distances_cm: list[float], trials: int, seed: int, spacing_m: float = SPACING_M
) -> dict[tuple[str, str], list[float]]:
    """P(correct) per (kind, variant) and distance; variant 'full' or 'positions'."""
    out: dict[tuple[str, str], list[float]] = {}
    noise = NoiseModel(SIGMA_P, SIGMA_O)
    for kind in ("prismatic", "revolute"):
        hits = {"full": np.zeros(len(distances_cm)), "positions": np.zeros(len(distances_cm))}
        for t in range(trials):
            rng = np.random.default_rng([seed, t, 0 if kind == "prismatic" else 1])
            mech = random_mechanism(kind, rng)
            full = simulate(mech, max(distances_cm) / 100.0, rng, spacing_m=spacing_m)
            for j, d in enumerate(distances_cm):
                # Poses are evenly spaced in handle travel, so a prefix is a shorter opening.
                n = max(3, round(d / 100.0 / spacing_m) + 1)
                prefix = full[:n]
                for variant, data in (("full", prefix), ("positions", prefix[:, :3])):
                    sel = select_model(data, noise=noise, rng=np.random.default_rng([seed, t, j]))
                    hits[variant][j] += sel.best.kind == kind
        for variant, h in hits.items():
            out[(kind, variant)] = list(h / trials)
    return out


def distance_to(curve: list[float], distances: list[float], level: float = 0.95) -> float:
    """Smallest distance from which the curve stays at or above ``level`` (inf if never)."""
    for i in range(len(curve)):
        if all(c >= level for c in curve[i:]):
            return distances[i]
    return math.inf


def door_track(n: int, seed: int = 7) -> np.ndarray:
    """A noisy door opening of ``n`` poses (0.45 m radius, 1.4 rad), 5 mm / 2 degrees."""
    rng = np.random.default_rng(seed)
    door = RevoluteModel(np.zeros(3), (0, 0, 1), 0.45, (1, 0, 0))
    traj = door.forward_many(np.linspace(0.0, 1.4, n))
    traj[:, :3] += rng.normal(0, SIGMA_P, size=(n, 3))
    traj[:, 3:] = qmul(traj[:, 3:], qexp(rng.normal(0, SIGMA_O, size=(n, 3))))
    return traj


def full_fit_latency(sizes: list[int], repeats: int) -> list[tuple[int, float]]:
    """(N, median ms CPU) of one ``select_model`` on N poses of a door."""
    rows = []
    for n in sizes:
        traj = door_track(n)
        times = []
        for r in range(repeats):
            t0 = time.process_time()
            select_model(traj, rng=np.random.default_rng(r))
            times.append(time.process_time() - t0)
        rows.append((n, float(np.median(times)) * 1e3))
    return rows


def stats_ms(seconds: list[float]) -> tuple[float, float, float, float]:
    """(median, p95, p99, max) in milliseconds."""
    a = np.asarray(seconds) * 1e3
    return (
        float(np.median(a)),
        float(np.percentile(a, 95)),
        float(np.percentile(a, 99)),
        float(a.max()),
    )


def update_latency(
    sizes: list[int], window: int, baseline_updates: int, runs: int
) -> list[tuple[int, dict[str, tuple[float, float, float, float]]]]:
    """Per N: statistics of ``OnlineEstimator.update`` over the ``window`` updates up to N
    poses, and of the baseline (a full ``select_model`` refit per update, over the last
    ``baseline_updates`` updates up to N), in ms.

    One estimator runs over the whole opening, as a controller would use it, ``runs``
    times. The estimator is deterministic, so every run does the same work pose for pose:
    besides the first run's CPU and wall time, the per-update minimum over the runs
    estimates the cost on an idle machine (on a shared one, other processes only ever add
    time). CPU time is ``time.process_time`` of this process.
    """
    traj = door_track(max(sizes))
    ref_traj = door_track(2000, seed=11)
    ref_door = RevoluteModel(np.zeros(3), (0, 0, 1), 0.45, (1, 0, 0))
    cpu_runs = []
    wall: list[float] = []
    reference: list[float] = []
    for r in range(runs):
        est = OnlineEstimator(rng=np.random.default_rng(0))
        cpu: list[float] = []
        for row in traj:
            pose = Pose.from_array(row)
            t0, w0 = time.process_time(), time.perf_counter()
            est.update(pose)
            cpu.append(time.process_time() - t0)
            if r == 0:
                wall.append(time.perf_counter() - w0)
                # The control: the same fixed work after every update (about one update's
                # cost). Its tail is the machine's, since its work never changes.
                t0 = time.process_time()
                for _ in range(REFERENCE_REPEATS):
                    ref_door.log_likelihood(ref_traj)
                reference.append(time.process_time() - t0)
        cpu_runs.append(cpu)
    cpu_min = np.min(np.asarray(cpu_runs), axis=0)
    rows = []
    for n in sizes:
        lo = max(0, n - window)
        base = []
        for i in range(n - baseline_updates, n):
            t0 = time.process_time()
            select_model(traj[: i + 1], rng=np.random.default_rng(i))
            base.append(time.process_time() - t0)
        rows.append(
            (
                n,
                {
                    "online CPU": stats_ms(cpu_runs[0][lo:n]),
                    f"online min{runs}": stats_ms(list(cpu_min[lo:n])),
                    "online wall": stats_ms(wall[lo:n]),
                    "reference CPU": stats_ms(reference[lo:n]),
                    "refit CPU": stats_ms(base),
                },
            )
        )
    return rows


def plot(curves: dict[tuple[str, str], list[float]], distances: list[float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {
        ("prismatic", "full"): ("tab:blue", "-"),
        ("revolute", "full"): ("tab:red", "-"),
        ("prismatic", "positions"): ("tab:blue", ":"),
        ("revolute", "positions"): ("tab:red", ":"),
    }
    names = {"prismatic": "drawers", "revolute": "doors"}
    for key, curve in curves.items():
        colour, ls = styles[key]
        label = f"{names[key[0]]}, {'poses' if key[1] == 'full' else 'positions only'}"
        ax.plot(distances, curve, ls, color=colour, marker="o", ms=3, label=label)
    ax.axhline(0.95, color="grey", lw=0.8)
    ax.axvline(3, color="tab:blue", lw=0.6, ls="--")
    ax.axvline(10, color="tab:red", lw=0.6, ls="--")
    ax.set_xlabel("distance opened (cm of handle travel)")
    ax.set_ylabel("P(correct model)")
    ax.set_ylim(0, 1.02)
    ax.set_title("Model selection learning curve (5 mm / 2 deg noise, 3 % slips)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small smoke run")
    parser.add_argument("--trials", type=int, default=None)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument(
        "--spacing",
        type=float,
        default=SPACING_M,
        help="handle travel between poses, metres (default 0.001)",
    )
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "out")
    parser.add_argument(
        "--latency-only", action="store_true", help="only the latency tables (no learning curve)"
    )
    args = parser.parse_args(argv)
    if args.quick:
        distances = [1.0, 3.0, 10.0]
        trials = args.trials or 6
        sizes, repeats = [50, 200], 1
        online_sizes, window, base_updates, runs = [100, 500], 100, 3, 2
    else:
        distances = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 15.0, 20.0, 25.0]
        trials = args.trials or 100
        sizes, repeats = [50, 200, 500, 2000], 3
        online_sizes, window, base_updates, runs = [100, 500, 1000, 2000], 100, 10, 5

    print(f"# load average (1, 5, 15 min) at start: {os.getloadavg()}, {os.cpu_count()} CPUs")
    print("\n# latency (ms CPU): one full select_model on N door poses (median)")
    print("     N  select_model")
    for n, ms in full_fit_latency(sizes, repeats):
        print(f"{n:6d}  {ms:12.1f}")
    print(
        f"\n# OnlineEstimator.update latency over the {window} updates up to N poses (one "
        "estimator over the whole opening), against the baseline measured here: a full "
        f"select_model refit per update (last {base_updates} updates up to N); ms"
    )
    print("     N  what            median     p95     p99     max  refit/online (median)")
    for n, table in update_latency(online_sizes, window, base_updates, runs):
        base = table["refit CPU"][0]
        for name, st in table.items():
            ratio = (
                f"{base / st[0]:8.0f}" if name.startswith("online") and "wall" not in name else ""
            )
            print(
                f"{n:6d}  {name:13s} {st[0]:7.2f} {st[1]:7.2f} {st[2]:7.2f} {st[3]:7.2f}  {ratio}"
            )
    print(f"# load average at the end of the latency runs: {os.getloadavg()}")
    print(
        f"# 'online min{runs}' is the per-update minimum over the runs: the estimator does the same\n"
        "# work pose for pose, so this is the cost of the work itself (target: max < 10 ms at\n"
        "# 500 poses). 'reference CPU' is a fixed piece of work timed after every update of\n"
        "# the first run: a single run's rare slow updates that the reference shows too are\n"
        "# the machine's (a shared virtual machine), not the estimator's."
    )
    if args.latency_only:
        return 0

    t0 = time.perf_counter()
    curves = learning_curve(distances, trials, args.seed, args.spacing)
    print(
        f"# learning curve: {trials} openings per kind, pose every {SPACING_M * 1e3:.0f} mm, "
        f"noise {SIGMA_P * 1e3:.0f} mm / {math.degrees(SIGMA_O):.0f} deg, "
        f"{SLIP_PROBABILITY:.0%} slips ({time.perf_counter() - t0:.0f} s)"
    )
    header = "distance_cm  drawers  drawers_pos_only  doors  doors_pos_only"
    print(header)
    for j, d in enumerate(distances):
        print(
            f"{d:11.1f}  {curves[('prismatic', 'full')][j]:7.2f}  "
            f"{curves[('prismatic', 'positions')][j]:16.2f}  "
            f"{curves[('revolute', 'full')][j]:5.2f}  {curves[('revolute', 'positions')][j]:14.2f}"
        )
    print("\n# distance to 95 % (cm); baseline = positions only; ratio = baseline / ours")
    print("kind       ours   baseline  ratio  target  met")
    for kind, target in (("prismatic", 3.0), ("revolute", 10.0)):
        ours = distance_to(curves[(kind, "full")], distances)
        base = distance_to(curves[(kind, "positions")], distances)
        ratio = base / ours if math.isfinite(ours) and ours > 0 else math.nan
        print(
            f"{kind:9s}  {ours:5.1f}  {base:8.1f}  {ratio:5.2f}  {target:6.1f}  "
            f"{'yes' if ours <= target else 'NO'}"
        )
    png = args.out / "articulation_learning_curve.png"
    plot(curves, distances, png)
    print(f"\nplot: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
