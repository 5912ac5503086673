"""Perception benchmark: milliseconds per 640 x 480 frame, and the seed's handle grid test.

Run: ``.venv/bin/python benchmarks/perception.py`` (``--quick`` for a smoke run).

All scenes are the synthetic ray-cast kitchens of the mapping tests (``tests/mapping/
synthetic.py``: boxes in front of a wall and floor, pinhole 640 x 480, fx = fy = 525,
depth noise 0.0012 z^2 quantised, NaN on shiny handles). Rendering is not timed.

1. Latency (median over frames) of: the geometric handle detector (including the frame's
   back-projection), the specular detector, both merged (``detect_handles``), door
   candidates, reconstruction of a part from 12 clouds, and opening estimation from one
   cloud, splitting the scan's front into its fronts, and recording one frame for the
   reconstruction hook, as wall-clock and process-CPU time (median, p95 and the fastest
   repeat) (on a shared, loaded machine the CPU time is the better estimate of the
   unloaded wall time, the fastest repeat the least disturbed; targets are checked against
   the CPU median and against the fastest repeat). The
   baseline measured in the same run is the bare back-projection of one depth frame
   (``depth_to_points_world``): every per-frame method touches every pixel at least once,
   so "x baseline" (CPU) says how many such passes a method costs. Targets: each handle
   detector under 50 ms a frame, reconstruction under 1 s.
2. The seed paper's handle detection test: two handles seen from the 9 vertices of a
   0.7 m x 0.5 m grid in front of them, 3 measurements per vertex (54 trials), specular
   and non-specular: true-positive rate and mean position error. The paper's specular
   detector reached 83.3 %; target 98 %.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

# One BLAS / OpenMP thread (unless set): on a shared 2-core machine BLAS worker threads
# spin against the other processes, which inflated every per-frame time 2-5 x (the
# baseline back-projection: 80 ms CPU median with the default threads, 18 ms with one).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

from mapping import (  # noqa: E402
    PartRecorder,
    depth_to_points_world,
    detect_door_candidates,
    detect_handles,
    detect_handles_geometric,
    detect_handles_specular,
    estimate_opening,
    link_shape_filter,
    reconstruct_part,
    split_fronts,
)
from tests.mapping.conftest import scan  # noqa: E402
from tests.mapping.synthetic import kitchen, look_at, render  # noqa: E402
from tests.mapping.test_reconstruct import (  # noqa: E402
    DRAWER_QS,
    drawer_gripper,
    record,
)

TARGETS_MS = {
    "geometric handles": 50.0,
    "specular handles": 50.0,
    "handles (both, merged)": 50.0,
    "reconstruction (12 clouds)": 1000.0,
}


def median_ms(
    fn: Callable[[], object], repeats: int
) -> tuple[float, float, float, float, float, float]:
    """Wall-clock and process-CPU milliseconds of ``fn`` after one warm-up call.

    Returns (wall median, wall p95, CPU median, CPU p95, wall min, CPU min). On a loaded
    machine the CPU time is the better estimate of the unloaded wall time, and the fastest
    repeat (min) the least disturbed one.
    """
    fn()  # warm-up (caches, lazy imports)
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t) * 1000.0)
        cpu.append((time.process_time() - c) * 1000.0)
    return (
        statistics.median(wall),
        float(np.percentile(wall, 95)),
        statistics.median(cpu),
        float(np.percentile(cpu, 95)),
        min(wall),
        min(cpu),
    )


def grid_test(fronts, measurements: int) -> list[tuple[str, int, int, float]]:
    rows = []
    for specular in (True, False):
        scene = kitchen(specular=specular)
        targets = [h for h in scene.handles if h.name in ("door_left", "drawer_1")]
        gen = np.random.default_rng(2012)
        hits, trials, errors = 0, 0, []
        for dist in (0.95, 1.2, 1.45):
            for lateral in (-0.5, -0.15, 0.2):
                eye = np.array([2.4 - dist, lateral, 1.25])
                for _ in range(measurements):
                    f = render(scene, look_at(eye, (2.4, -0.45, 0.5)), rng=gen)
                    dets = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, fronts)
                    for h in targets:
                        trials += 1
                        near = [
                            d for d in dets if np.linalg.norm(d.position - h.position_world) < 0.03
                        ]
                        if near and near[0].specular == specular:
                            hits += 1
                            errors.append(
                                float(np.linalg.norm(near[0].position - h.position_world))
                            )
        label = "specular" if specular else "non-specular"
        rows.append((label, trials, hits, float(np.mean(errors)) if errors else float("nan")))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few frames, 1 measurement/vertex")
    parser.add_argument("--no-grid", action="store_true", help="latency table only")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 20
    measurements = 1 if args.quick else 3
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")

    scanned = scan(kitchen(), 7)
    layout = scanned.layout
    scan_frames = [(f.depth, f.rgb, f.K, f.X_world_camera) for f in scanned.frames]
    fronts = layout.fronts
    view = look_at((1.1, -0.2, 1.3), (2.4, -0.2, 0.5))
    plain = render(kitchen(), view, rng=np.random.default_rng(1))
    shiny = render(kitchen(specular=True), view, rng=np.random.default_rng(2))
    doors = render(
        kitchen(door_angle=0.6, drawer_open=0.2),
        look_at((1.0, 0.1, 1.3), (2.4, -0.25, 0.5)),
        rng=np.random.default_rng(3),
    )
    rec = record("drawer", DRAWER_QS, (1.35, -0.3, 1.45), (2.4, -0.85, 0.45), 51)
    self_filter = link_shape_filter(rec.shapes)
    part = reconstruct_part(rec.clouds, rec.grippers, self_filter=self_filter).part
    opened = render(
        kitchen(drawer_open=0.137),
        look_at((1.1, -0.5, 1.3), (2.4, -0.85, 0.45)),
        rng=np.random.default_rng(4),
    )
    opened_cloud = depth_to_points_world(opened.depth, opened.K, opened.X_world_camera)

    def frame_args(f):
        return f.depth, f.rgb, f.K, f.X_world_camera

    baseline = median_ms(
        lambda: depth_to_points_world(plain.depth, plain.K, plain.X_world_camera), repeats
    )
    rows: list[tuple[str, tuple[float, float, float, float, float, float]]] = [
        (
            "geometric handles",
            median_ms(
                lambda: detect_handles_geometric(
                    depth_to_points_world(plain.depth, plain.K, plain.X_world_camera), fronts
                ),
                repeats,
            ),
        ),
        (
            "specular handles",
            median_ms(lambda: detect_handles_specular(*frame_args(shiny), fronts), repeats),
        ),
        (
            "handles (both, merged)",
            median_ms(lambda: detect_handles(*frame_args(shiny), fronts), repeats),
        ),
        (
            "door candidates",
            median_ms(lambda: detect_door_candidates(*frame_args(doors)), max(1, repeats // 2)),
        ),
        (
            f"front split ({len(scan_frames)} frames)",
            median_ms(lambda: split_fronts(layout, scan_frames), max(1, repeats // 4)),
        ),
        (
            "part recorder (1 frame)",
            median_ms(
                lambda: PartRecorder().record(
                    plain.depth, plain.K, plain.X_world_camera, drawer_gripper(0.0)
                ),
                repeats,
            ),
        ),
        (
            "reconstruction (12 clouds)",
            median_ms(
                lambda: reconstruct_part(rec.clouds, rec.grippers, self_filter=self_filter),
                max(1, repeats // 2),
            ),
        ),
        (
            "opening estimate (1 cloud)",
            median_ms(
                lambda: estimate_opening(opened_cloud, part, drawer_gripper, (0.0, 0.4)),
                max(1, repeats // 2),
            ),
        ),
    ]
    print(f"perception latency, 640 x 480 frames ({'quick' if args.quick else 'full'} run)")
    print(
        f"baseline: back-projection of one depth frame = {baseline[0]:.1f} ms wall "
        f"(p95 {baseline[1]:.1f}, min {baseline[4]:.1f}), {baseline[2]:.1f} ms CPU "
        f"(p95 {baseline[3]:.1f}, min {baseline[5]:.1f})"
    )
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"BLAS threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    print(
        f"machine: {os.cpu_count()} cores, load average {load_before:.1f} at start, "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min) now "
        "(wall ms scale with load)"
    )
    print(
        f"{'method':<30}{'wall med':>10}{'wall p95':>10}{'wall min':>10}{'CPU med':>10}"
        f"{'CPU p95':>10}{'CPU min':>10}{'x baseline':>12}{'target ms':>11}"
        f"{'met (CPU med)':>15}{'met (min)':>11}"
    )
    for name, (wall, wall95, cpu, cpu95, wall_min, cpu_min) in rows:
        target = TARGETS_MS.get(name)
        met = "" if target is None else ("yes" if cpu <= target else "NO")
        met_min = "" if target is None else ("yes" if min(wall_min, cpu_min) <= target else "NO")
        tgt = "" if target is None else f"{target:.0f}"
        ratio = cpu / max(baseline[2], 1e-3)
        print(
            f"{name:<30}{wall:>10.1f}{wall95:>10.1f}{wall_min:>10.1f}{cpu:>10.1f}{cpu95:>10.1f}"
            f"{cpu_min:>10.1f}{ratio:>12.1f}{tgt:>11}{met:>15}{met_min:>11}"
        )
    if args.no_grid:
        return 0

    print()
    print(f"handle grid test: 9 vertices x {measurements} measurements x 2 handles")
    print(f"{'handles':<16}{'trials':>8}{'hits':>6}{'TP rate':>9}{'mean err mm':>13}{'paper':>8}")
    paper = {"specular": "83.3%", "non-specular": "-"}
    for label, trials, hits, err in grid_test(fronts, measurements):
        print(
            f"{label:<16}{trials:>8}{hits:>6}{hits / trials:>9.1%}{err * 1000:>13.1f}"
            f"{paper[label]:>8}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
