"""The online estimator the opening controller updates every control cycle."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import EstimatorState, OnlineEstimator, Pose
from articulation.errors import InvalidInputError
from tests.articulation._synth import DOOR, DRAWER, HANDLE, noisy


def _run(est: OnlineEstimator, traj: np.ndarray) -> list[EstimatorState]:
    return [est.update(Pose.from_array(row)) for row in traj]


def test_no_model_before_min_poses(rng: np.random.Generator) -> None:
    est = OnlineEstimator(rng=rng, min_poses=10)
    states = _run(est, noisy(DOOR.forward_many(np.linspace(0, 0.05, 9)), rng))
    assert all(s.model is None for s in states)
    assert states[-1].confidence == 0.0
    assert states[-1].n_poses == 9
    assert est.predict(0.01) is None
    assert sum(states[-1].posterior.values()) == pytest.approx(1.0)


def test_door_switches_to_revolute_and_stays(rng: np.random.Generator) -> None:
    # One pose per mm of handle travel, 5 mm / 2 degrees.
    q = np.linspace(0.0, 0.25 / DOOR.radius, 251)
    states = _run(OnlineEstimator(rng=rng), noisy(DOOR.forward_many(q), rng))
    kinds = [s.model.kind if s.model else None for s in states]
    first = kinds.index("revolute")
    assert first <= 100  # by 10 cm of travel
    assert kinds[120:].count("revolute") == len(kinds[120:])
    last = states[-1]
    assert last.confidence > 0.99
    assert last.q == pytest.approx(q[-1], abs=0.05)
    assert last.q_range[1] == pytest.approx(q[-1], abs=0.05)
    assert last.moving


def test_drawer_is_prismatic_and_motion_stop_is_seen(rng: np.random.Generator) -> None:
    q = np.concatenate([np.linspace(0.0, 0.2, 201), np.full(40, 0.2)])
    est = OnlineEstimator(rng=rng)
    states = _run(est, noisy(DRAWER.forward_many(q), rng))
    assert states[150].model is not None and states[150].model.kind == "prismatic"
    assert states[190].moving
    assert not states[-1].moving
    assert states[-1].q == pytest.approx(0.2, abs=0.02)
    np.testing.assert_allclose(
        est.trajectory()[:, :3].mean(axis=0), DRAWER.forward_many(q)[:, :3].mean(axis=0), atol=0.002
    )


def test_predict_continues_the_motion(rng: np.random.Generator) -> None:
    q = np.linspace(0.0, 0.8, 200)
    est = OnlineEstimator(rng=rng)
    _run(est, noisy(DOOR.forward_many(q), rng))
    ahead = est.predict(0.1)
    assert ahead is not None
    assert ahead.isclose(DOOR.forward(0.9), atol_m=0.02, atol_rad=0.08)
    # Closing: the direction of motion flips the prediction.
    back = OnlineEstimator(rng=np.random.default_rng(1))
    _run(back, noisy(DOOR.forward_many(q[::-1]), rng))
    pred = back.predict(0.1)
    assert pred is not None
    assert pred.isclose(DOOR.forward(-0.1), atol_m=0.02, atol_rad=0.08)


def test_position_only_updates(rng: np.random.Generator) -> None:
    est = OnlineEstimator(rng=rng)
    traj = noisy(DRAWER.forward_many(np.linspace(0, 0.2, 100)), rng)[:, :3]
    for row in traj:
        state = est.update(row)
    assert state.model is not None and state.model.kind == "prismatic"
    assert est.trajectory().shape == (100, 3)
    with pytest.raises(InvalidInputError, match="3 values"):
        est.update(Pose.identity())


def test_update_rejects_bad_poses(rng: np.random.Generator) -> None:
    est = OnlineEstimator(rng=rng)
    with pytest.raises(InvalidInputError, match="finite"):
        est.update(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InvalidInputError, match="unit norm"):
        est.update(np.array([0, 0, 0, 0, 0, 0, 2.0]))
    assert est.state.n_poses == 0  # a rejected pose changes nothing
    with pytest.raises(InvalidInputError, match="min_poses"):
        OnlineEstimator(rng=rng, min_poses=2)


def test_reset_forgets(rng: np.random.Generator) -> None:
    est = OnlineEstimator(rng=rng)
    _run(est, noisy(DRAWER.forward_many(np.linspace(0, 0.1, 30)), rng))
    est.reset()
    assert est.state.n_poses == 0
    assert est.trajectory().shape[0] == 0


def test_locked_handle_is_rigid_and_still(rng: np.random.Generator) -> None:
    est = OnlineEstimator(rng=rng)
    states = _run(est, noisy(HANDLE.forward_many(np.zeros(60)), rng))
    last = states[-1]
    assert last.model is not None and last.model.kind == "rigid"
    assert not last.moving
    assert last.q == 0.0
    ahead = est.predict(0.05)
    assert ahead is not None and ahead.isclose(HANDLE.pose(), atol_m=0.005, atol_rad=0.03)
