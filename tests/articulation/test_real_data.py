"""Model selection on the real recordings of Sturm's articulation stack (../shared/data)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from articulation import NoiseModel, OnlineEstimator, RevoluteModel, load_trajectory, select_model

FOLDER = "sturm_articulation"
#: The marker-less stereo tracks are far noisier than a gripper: ~2 cm jitter between
#: frames and several degrees in orientation (see the folder's README). Their noise model
#: says so; every other file uses the default (5 mm / 2 degrees).
STEREO_NOISE = NoiseModel(sigma_position_m=0.02, sigma_orientation_rad=0.2)


def _manifest() -> list[dict[str, str]]:
    path = Path(__file__).resolve().parents[2].parent / "shared" / "data" / FOLDER / "manifest.csv"
    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


ROWS = _manifest()
LABELLED = [r for r in ROWS if r["label"].rstrip("?") in ("rigid", "prismatic", "revolute")]
UNLABELLED = [r for r in ROWS if r not in LABELLED]


def _noise(row: dict[str, str]) -> NoiseModel:
    return STEREO_NOISE if "stereo" in row["label_source"] else NoiseModel()


@pytest.mark.parametrize("row", LABELLED, ids=[r["path"] for r in LABELLED])
def test_labelled_file_is_classified_right(row: dict[str, str], shared_data: Path) -> None:
    traj = load_trajectory(shared_data / FOLDER / row["path"])
    assert len(traj) == int(row["n_poses"])
    sel = select_model(traj, noise=_noise(row), rng=np.random.default_rng(0))
    assert sel.best.kind == row["label"].rstrip("?"), sel.posterior
    assert sel.posterior[sel.best.kind] > 0.9
    assert sel.inlier_ratio > 0.5


@pytest.mark.parametrize("row", UNLABELLED, ids=[r["path"] for r in UNLABELLED])
def test_synthetic_files_run(row: dict[str, str], shared_data: Path) -> None:
    # The cosine tracks are no rigid/prismatic/revolute mechanism and the window tracks
    # carry no mechanism label: they must run and return a valid selection, nothing more.
    traj = load_trajectory(shared_data / FOLDER / row["path"])
    sel = select_model(traj, rng=np.random.default_rng(0))
    assert sel.n_poses == int(row["n_poses"])
    assert sum(sel.posterior.values()) == pytest.approx(1.0)


def test_cabinet_radius_is_consistent_across_runs(shared_data: Path) -> None:
    radii = []
    for i in range(1, 11):
        traj = load_trajectory(shared_data / FOLDER / "cabinet_one" / f"{i:03d}.log")
        best = select_model(traj, rng=np.random.default_rng(0)).best
        assert isinstance(best, RevoluteModel)
        radii.append(best.radius)
    r = np.array(radii)
    # Ten pulls of one door by a robot: the radius agrees within a few centimetres.
    assert 0.33 < r.mean() < 0.42
    assert r.std() / r.mean() < 0.05, r
    assert (np.abs(r - np.median(r)) < 0.04).all(), r


def test_drawer_stroke_is_consistent_across_runs(shared_data: Path) -> None:
    strokes = []
    for i in range(1, 11):
        traj = load_trajectory(shared_data / FOLDER / "drawer_one" / f"{i:03d}.log")
        lo, hi = select_model(traj, rng=np.random.default_rng(0)).configuration_range
        strokes.append(hi - lo)
    s = np.array(strokes)
    # Nine runs agree within 1 cm. In run 004 the first 12 cm are offset 2 cm sideways (the
    # grasp slipped) and fall outside the chi-square bound, so its inlier range is shorter.
    close = np.abs(s - np.median(s)) < 0.01
    assert close.sum() == 9, s
    assert not close[3]


#: Fed pose by pose, the online estimator needs a few dozen updates before its first
#: revolute search is done, so the sparse short recordings (23 and 31 poses) are left to
#: select_model; drawer_one/004 is the slipped run (see below), where it ends on revolute.
ONLINE = [r for r in LABELLED if int(r["n_poses"]) >= 50 and r["path"] != "drawer_one/004.log"]


@pytest.mark.parametrize("row", ONLINE, ids=[r["path"] for r in ONLINE])
def test_online_estimator_ends_on_the_label(row: dict[str, str], shared_data: Path) -> None:
    traj = load_trajectory(shared_data / FOLDER / row["path"])
    est = OnlineEstimator(noise=_noise(row), rng=np.random.default_rng(0))
    for pose in traj:
        state = est.update(pose)
    assert state.model is not None and state.model.kind == row["label"].rstrip("?")
    assert state.confidence > 0.9
