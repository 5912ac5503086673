"""Model selection by BIC, the posterior, and the early-door defect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from articulation import (
    ModelSelection,
    NoiseModel,
    RevoluteModel,
    extrapolate,
    posterior_from_bic,
    select_model,
    size_error,
)
from articulation.errors import DegenerateDataError, InvalidInputError
from tests.articulation._synth import DOOR, MODELS, noisy, opening


@pytest.mark.parametrize("kind", ["rigid", "prismatic", "revolute"])
@pytest.mark.parametrize("columns", [7, 3])
def test_selects_the_generating_model(kind: str, columns: int, rng: np.random.Generator) -> None:
    traj = opening(kind, 100, rng, slips=0.05)[:, :columns]
    sel = select_model(traj, rng=rng)
    assert isinstance(sel, ModelSelection)
    assert sel.best.kind == kind
    assert sel.posterior[kind] > 0.99
    assert math.isclose(sum(sel.posterior.values()), 1.0)
    assert set(sel.models) == set(sel.bic) == {"rigid", "prismatic", "revolute"}
    assert sel.n_poses == 100
    assert 0.9 <= sel.inlier_ratio <= 0.97
    for k, m in sel.models.items():
        assert m.kind == k
        n_k = m.n_parameters
        assert sel.bic[k] >= -2 * sel.log_likelihood[k] + n_k * math.log(100) - 1e-9


def test_configuration_range_from_inliers(rng: np.random.Generator) -> None:
    sel = select_model(opening("revolute", 100, rng, slips=0.05), rng=rng)
    lo, hi = sel.configuration_range
    assert lo == pytest.approx(0.0, abs=0.03)
    assert hi == pytest.approx(1.4, abs=0.03)
    assert isinstance(sel.best, RevoluteModel)
    assert abs(size_error(sel.best, DOOR)) < 0.02


def test_door_switches_to_revolute_early_with_orientation(rng: np.random.Generator) -> None:
    """The classic defect: prismatic wins on a door early because it is simpler."""
    # 10 cm of handle travel on a 0.42 m door, one pose per mm, 5 mm / 2 degrees.
    q = np.linspace(0.0, 0.10 / DOOR.radius, 101)
    wins = 0
    for seed in range(10):
        traj = noisy(DOOR.forward_many(q), np.random.default_rng(seed))
        sel = select_model(traj, rng=np.random.default_rng(seed))
        wins += sel.best.kind == "revolute"
        assert sel.posterior["revolute"] > sel.posterior["rigid"]
    assert wins == 10


def test_drawer_stays_prismatic_early(rng: np.random.Generator) -> None:
    drawer = MODELS["prismatic"]
    q = np.linspace(0.0, 0.05, 51)
    kinds = [
        select_model(
            noisy(drawer.forward_many(q), np.random.default_rng(s)), rng=np.random.default_rng(s)
        ).best.kind
        for s in range(10)
    ]
    assert kinds.count("prismatic") >= 9


def test_static_grasp_is_rigid(rng: np.random.Generator) -> None:
    # Many still poses: a moving model must not explain one axis of the noise for free.
    for seed in range(5):
        traj = opening("rigid", 200, np.random.default_rng(seed))
        assert select_model(traj, rng=np.random.default_rng(seed)).best.kind == "rigid"


def test_dwell_then_motion_is_not_rigid(rng: np.random.Generator) -> None:
    # 70 % of the poses wait at the start, then the door opens: the prior over q adapts.
    q = np.concatenate([np.zeros(350), np.linspace(0.0, 0.8, 150)])
    traj = noisy(DOOR.forward_many(q), rng)[:, :3]
    assert select_model(traj, rng=rng).best.kind == "revolute"


def test_posterior_from_bic() -> None:
    post = posterior_from_bic({"a": 0.0, "b": 2.0 * math.log(3.0)})
    assert post["a"] == pytest.approx(0.75)
    assert post["b"] == pytest.approx(0.25)
    huge = posterior_from_bic({"a": 0.0, "b": 1e6})
    assert huge == {"a": 1.0, "b": 0.0}


def test_to_json_shape(rng: np.random.Generator) -> None:
    out = select_model(opening("prismatic", 40, rng), rng=rng).to_json()
    assert set(out) == {
        "model",
        "posterior",
        "bic",
        "parameters",
        "configuration_range",
        "inlier_ratio",
        "n_poses",
    }
    assert out["model"] == "prismatic"
    assert len(out["configuration_range"]) == 2


def test_select_validates_input(rng: np.random.Generator) -> None:
    with pytest.raises(DegenerateDataError, match="at least 3 poses"):
        select_model(np.zeros((2, 3)), rng=rng)
    with pytest.raises(InvalidInputError, match="finite"):
        select_model(np.array([[0.0, 0.0, np.inf]] * 5), rng=rng)
    with pytest.raises(InvalidInputError, match="Generator"):
        select_model(np.zeros((5, 3)), rng=12345)  # type: ignore[arg-type]


def test_identical_positions_do_not_crash(rng: np.random.Generator) -> None:
    sel = select_model(np.zeros((10, 3)), rng=rng)
    assert sel.best.kind == "rigid"


def test_noise_model_matters(rng: np.random.Generator) -> None:
    # With a 10x too small noise model, the outliers' share grows; the kind stays.
    traj = opening("prismatic", 60, rng)
    tight = select_model(traj, noise=NoiseModel(0.0005, 0.0035), rng=rng)
    assert tight.inlier_ratio < select_model(traj, rng=rng).inlier_ratio


def test_extrapolate_beyond_both_ends() -> None:
    q_range = (0.0, 1.0)
    beyond = extrapolate(DOOR, q_range, 0.1)
    assert beyond.isclose(DOOR.forward(1.1), atol_m=1e-12, atol_rad=1e-9)
    before = extrapolate(DOOR, q_range, -0.1)
    assert before.isclose(DOOR.forward(-0.1), atol_m=1e-12, atol_rad=1e-9)
    with pytest.raises(InvalidInputError, match="q_min <= q_max"):
        extrapolate(DOOR, (1.0, 0.0), 0.1)
