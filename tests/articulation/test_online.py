"""The online estimator the opening controller updates every control cycle."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import (
    EstimatorState,
    ModelSelection,
    OnlineEstimator,
    Pose,
    PrismaticModel,
    RevoluteModel,
    RigidModel,
    axis_angle_error,
    select_model,
)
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


def test_update_returns_the_predicted_pose(rng: np.random.Generator) -> None:
    q = np.linspace(0.0, 0.8, 200)
    traj = noisy(DOOR.forward_many(q), rng)
    est = OnlineEstimator(rng=np.random.default_rng(3))
    assert est.update(traj[0], step=0.1).predicted is None  # no model yet
    for row in traj[1:-1]:
        est.update(row)
    state = est.update(traj[-1], step=0.1)
    ahead = est.predict(0.1)
    assert state.predicted is not None and ahead is not None and state is est.state
    assert state.predicted.isclose(ahead, atol_m=1e-12, atol_rad=1e-12)
    assert state.predicted.isclose(DOOR.forward(0.9), atol_m=0.02, atol_rad=0.08)
    with pytest.raises(InvalidInputError, match="finite"):
        est.update(traj[-1], step=float("nan"))
    assert est.state.n_poses == 200  # the rejected call added nothing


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


def _run_both(traj: np.ndarray, seed: int) -> tuple[OnlineEstimator, ModelSelection]:
    est = OnlineEstimator(rng=np.random.default_rng(seed))
    for row in traj:
        est.update(row)
    return est, select_model(traj, rng=np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_online_door_reaches_the_batch_fit(seed: int) -> None:
    rng = np.random.default_rng([seed, 3])
    traj = noisy(DOOR.forward_many(np.linspace(0.0, 1.2, 500)), rng, slips=0.02)
    est, batch = _run_both(traj, seed)
    state = est.state
    assert state.model is not None and state.model.kind == batch.best.kind == "revolute"
    assert isinstance(state.model, RevoluteModel) and isinstance(batch.best, RevoluteModel)
    assert state.model.radius == pytest.approx(batch.best.radius, abs=0.01)
    assert axis_angle_error(state.model, batch.best) < np.radians(2.0)
    # The axes are the same line: the centres differ only along it.
    d = state.model.axis_point - batch.best.axis_point
    d -= (d @ batch.best.axis_direction) * batch.best.axis_direction
    assert np.linalg.norm(d) < 0.01
    assert state.q_range[1] - state.q_range[0] == pytest.approx(
        batch.configuration_range[1] - batch.configuration_range[0], abs=0.03
    )
    assert state.confidence == pytest.approx(batch.confidence, abs=1e-6)
    assert est.searches_completed >= 5  # the amortised MLESAC ran again and again


@pytest.mark.parametrize("seed", [0, 1])
def test_online_drawer_and_still_handle_reach_the_batch_fit(seed: int) -> None:
    rng = np.random.default_rng([seed, 4])
    traj = noisy(DRAWER.forward_many(np.linspace(0.0, 0.35, 400)), rng, slips=0.02)
    est, batch = _run_both(traj, seed)
    model = est.state.model
    assert model is not None and model.kind == batch.best.kind == "prismatic"
    assert isinstance(model, PrismaticModel) and isinstance(batch.best, PrismaticModel)
    assert axis_angle_error(model, batch.best) < np.radians(1.0)
    assert float(model.direction @ batch.best.direction) > 0  # both point the way it opened
    lo, hi = est.state.q_range
    assert hi - lo == pytest.approx(np.ptp(batch.configuration_range), abs=0.01)
    still = noisy(HANDLE.forward_many(np.zeros(150)), rng)
    est, batch = _run_both(still, seed)
    model = est.state.model
    assert model is not None and model.kind == batch.best.kind == "rigid"
    assert isinstance(model, RigidModel) and isinstance(batch.best, RigidModel)
    assert np.linalg.norm(model.position - batch.best.position) < 0.002


def test_online_is_deterministic_pose_for_pose(rng: np.random.Generator) -> None:
    traj = noisy(DOOR.forward_many(np.linspace(0.0, 0.6, 150)), rng, slips=0.03)
    a = _run(OnlineEstimator(rng=np.random.default_rng(5)), traj)
    b = _run(OnlineEstimator(rng=np.random.default_rng(5)), traj)
    assert [s.posterior for s in a] == [s.posterior for s in b]
    assert [s.q for s in a] == [s.q for s in b]


def test_search_replaces_a_wrong_warm_start(rng: np.random.Generator) -> None:
    # Ten still poses make the first revolute model a wide guess; when the door then turns,
    # the searches (not the warm steps alone) must bring the right circle in.
    q = np.concatenate([np.zeros(10), np.linspace(0.0, 0.6, 150)])
    traj = noisy(DOOR.forward_many(q), rng)
    est = OnlineEstimator(rng=np.random.default_rng(2))
    states = _run(est, traj)
    model = states[-1].model
    assert isinstance(model, RevoluteModel)
    assert model.radius == pytest.approx(DOOR.radius, abs=0.02)
    assert states[-1].confidence > 0.99
    assert est.searches_completed >= 2


def test_options_are_validated(rng: np.random.Generator) -> None:
    for kw, word in (
        ({"search_budget": 0.0}, "search_budget"),
        ({"search_scale": 1.5}, "search_scale"),
        ({"challenger_rounds": 0}, "challenger_rounds"),
        ({"refine_subsample": 5}, "refine_subsample"),
        ({"stop_window": 3}, "stop_window"),
    ):
        with pytest.raises(InvalidInputError, match=word):
            OnlineEstimator(rng=rng, **kw)  # type: ignore[arg-type]


def test_update_work_is_bounded_as_the_trajectory_grows(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The latency target is about work: every update must do a bounded number of model
    # scorings (each vectorised, linear in the poses) and a bounded amount of search and
    # refinement work on the subset, however long the opening. Counted, not timed, so the
    # test is deterministic; benchmarks/articulation.py reports the times.
    from articulation import _models

    work = {"scorings": 0, "whole": 0, "subset_poses": 0, "refines": 0, "refine_poses": 0}
    n_now = [0]

    def counting(original):  # type: ignore[no-untyped-def]
        def wrapper(self, data):  # type: ignore[no-untyped-def]
            work["scorings"] += 1
            if data.n >= n_now[0] - 1:
                work["whole"] += 1
            else:
                work["subset_poses"] += data.n
            return original(self, data)

        return wrapper

    def counting_refine(original):  # type: ignore[no-untyped-def]
        def wrapper(self, data, weights, **kw):  # type: ignore[no-untyped-def]
            work["refines"] += 1
            work["refine_poses"] += data.n
            return original(self, data, weights, **kw)

        return wrapper

    for cls in (_models._ModelBase, _models.RevoluteModel):
        monkeypatch.setattr(cls, "_q_and_e", counting(cls.__dict__["_q_and_e"]))
    for cls in (_models.RigidModel, _models.PrismaticModel, _models.RevoluteModel):
        monkeypatch.setattr(cls, "_refine", counting_refine(cls.__dict__["_refine"]))

    traj = noisy(DOOR.forward_many(np.linspace(0.0, 1.4, 1500)), rng, slips=0.03)
    est = OnlineEstimator(rng=np.random.default_rng(3))
    per_update = []
    for i, row in enumerate(traj):
        n_now[0] = i + 1
        for key in work:
            work[key] = 0
        est.update(Pose.from_array(row))
        per_update.append(dict(work))
    assert est.state.model is not None and est.state.model.kind == "revolute"

    def worst(lo: int, hi: int, key: str) -> int:
        return max(w[key] for w in per_update[lo:hi])

    for key in ("scorings", "whole", "refines"):
        assert worst(20, 1500, key) <= 16, (key, worst(20, 1500, key))
    # Search and refinement on the bounded subset: no more at 1500 poses than at 500.
    assert worst(1400, 1500, "subset_poses") <= 1.25 * worst(400, 500, "subset_poses")
    assert worst(1400, 1500, "subset_poses") < 2000
    # Only the closed-form prismatic/rigid steps see every pose: a few such steps at most.
    assert worst(1400, 1500, "refine_poses") <= 5 * 1500
