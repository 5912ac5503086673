"""The tasks' model bookkeeping: canonical parametrisation, map records round trip, and
locating a known part from one cloud."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose, PrismaticModel, RevoluteModel
from mapping import ReconstructedPart
from robot_iface.tasks import (
    canonical_model,
    locate_part,
    model_to_record,
    part_pose,
    record_to_model,
)

OBJ = "https://w3id.org/artimap/data/test/drawer"


def test_canonical_prismatic_starts_closed_and_grows_while_opening() -> None:
    model = PrismaticModel(np.array([1.0, 2.0, 0.8]), np.array([0.0, 1.0, 0.0]))
    # the drawer was pulled towards -y: q went from 0.3 (closed) down to -0.1 (open)
    canon, q_open = canonical_model(model, 0.3, -0.1)
    assert q_open == pytest.approx(0.4)
    assert np.allclose(canon.forward(0.0).position, model.forward(0.3).position)
    assert np.allclose(canon.forward(0.4).position, model.forward(-0.1).position)


def test_canonical_revolute_starts_closed_and_grows_while_opening() -> None:
    model = RevoluteModel(np.array([0.9, 2.8, 0.5]), np.array([0.0, 0.0, 1.0]), 0.5)
    canon, q_open = canonical_model(model, 0.2, -0.9)
    assert q_open == pytest.approx(1.1)
    for q_c, q_m in ((0.0, 0.2), (0.5, -0.3), (1.1, -0.9)):
        assert np.allclose(canon.forward(q_c).position, model.forward(q_m).position, atol=1e-9)


@pytest.mark.parametrize("kind", ["prismatic", "revolute"])
def test_model_record_round_trip(kind: str) -> None:
    if kind == "prismatic":
        model = PrismaticModel(np.array([1.0, 2.0, 0.8]), np.array([0.6, 0.8, 0.0]))
    else:
        model = RevoluteModel(
            np.array([0.9, 2.8, 0.5]), np.array([0.0, 0.0, -1.0]), 0.54, np.array([1.0, 0.0, 0.0])
        )
    rec = model_to_record(model, OBJ + "/model/1", OBJ, range=(0.0, 0.4), source="learned")
    back = record_to_model(rec)
    for q in (0.0, 0.2, 0.4):
        assert back.forward(q).isclose(model.forward(q), atol_m=1e-9, atol_rad=1e-9)


def test_locate_part_finds_a_moved_drawer_from_one_cloud() -> None:
    rng = np.random.default_rng(4)
    # the drawer front as seen in the grasp frame: a 0.4 x 0.15 m plate 3 cm behind the tcp
    ys, xs = np.meshgrid(np.linspace(-0.2, 0.2, 41), np.linspace(-0.075, 0.075, 16))
    plate = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.03)])
    part = ReconstructedPart.from_points(plate)
    X_grasp = Pose.from_xyz_rpy((1.0, 0.0, 0.8), (0.0, -np.pi / 2, 0.0))
    model = PrismaticModel(X_grasp.position, (-1.0, 0.0, 0.0), has_orientation=False)
    seen = part_pose(model, 0.0, 0.22, X_grasp).transform_points(plate)
    clutter = rng.uniform((0.0, -1.0, 0.0), (2.0, 1.0, 1.5), (400, 3))
    cloud = np.concatenate([seen + rng.normal(0.0, 0.003, seen.shape), clutter])
    q = locate_part(cloud, part, model, (0.0, 0.45), X_grasp)
    assert q is not None and abs(q - 0.22) < 0.01
    # a cloud without the part: not found
    assert locate_part(clutter, part, model, (0.0, 0.45), X_grasp) is None
