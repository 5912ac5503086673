"""Conformance suite run over every model class, plus model-specific geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from articulation import (
    NoiseModel,
    Pose,
    PrismaticModel,
    RevoluteModel,
    RigidModel,
    axis_angle_error,
    reprojection_error,
)
from articulation.errors import DegenerateDataError, InvalidInputError
from tests.articulation._synth import DOOR, DRAWER, HANDLE, MODELS, opening

CLASSES = {"rigid": RigidModel, "prismatic": PrismaticModel, "revolute": RevoluteModel}
KINDS = list(CLASSES)


@pytest.mark.parametrize("kind", KINDS)
def test_fit_recovers_own_noisy_samples(kind: str, rng: np.random.Generator) -> None:
    truth = MODELS[kind]
    traj = opening(kind, 120, rng, slips=0.05)
    model = CLASSES[kind].fit(traj, rng=rng)
    assert model.kind == kind
    # Tolerances: a few sigma of the mean over 120 poses at 5 mm / 2 degrees.
    pos_err, rot_err = reprojection_error(model, traj, inliers_only=True)
    assert pos_err < 0.008
    assert rot_err < 0.07
    # The fitted model's poses at the true configurations are within a few mm of the truth.
    q_true = np.linspace(*{"rigid": (0, 0), "prismatic": (0, 0.4), "revolute": (0, 1.4)}[kind], 10)
    q_fit = model.configurations(truth.forward_many(q_true))
    dist = np.linalg.norm(
        model.forward_many(q_fit)[:, :3] - truth.forward_many(q_true)[:, :3], axis=1
    )
    assert dist.max() < 0.006
    if kind != "rigid":
        assert math.degrees(axis_angle_error(model, truth)) < 2.0
    if isinstance(model, RevoluteModel):
        assert model.radius == pytest.approx(DOOR.radius, rel=0.02)
    assert 0.02 <= model.outlier_ratio <= 0.12


@pytest.mark.parametrize("kind", KINDS)
def test_fit_never_mutates_input(kind: str, rng: np.random.Generator) -> None:
    traj = opening(kind, 40, rng)
    before = traj.copy()
    CLASSES[kind].fit(traj, rng=rng)
    CLASSES[kind].fit(traj[:, :3], rng=rng)
    np.testing.assert_array_equal(traj, before)


@pytest.mark.parametrize("kind", KINDS)
def test_log_likelihood_highest_on_own_data(kind: str, rng: np.random.Generator) -> None:
    fitted = {k: CLASSES[k].fit(opening(k, 60, rng), rng=rng) for k in KINDS}
    own = opening(kind, 60, rng)
    scores = {k: m.log_likelihood(own) for k, m in fitted.items()}
    assert max(scores, key=scores.__getitem__) == kind


@pytest.mark.parametrize("kind", KINDS)
def test_fit_is_deterministic_for_a_seed(kind: str, rng: np.random.Generator) -> None:
    traj = opening(kind, 50, rng, slips=0.1)
    a = CLASSES[kind].fit(traj, rng=np.random.default_rng(3)).parameters()
    b = CLASSES[kind].fit(traj, rng=np.random.default_rng(3)).parameters()
    assert a == b


@pytest.mark.parametrize("kind", KINDS)
def test_position_only_fit(kind: str, rng: np.random.Generator) -> None:
    traj = opening(kind, 80, rng)[:, :3]
    model = CLASSES[kind].fit(traj, rng=rng)
    assert not model.has_orientation
    assert model.n_parameters < CLASSES[kind].fit(opening(kind, 80, rng), rng=rng).n_parameters
    pos_err, rot_err = reprojection_error(model, traj)
    assert pos_err < 0.008
    assert math.isnan(rot_err)


@pytest.mark.parametrize("kind", KINDS)
def test_sample_covers_range_and_returns_poses(kind: str) -> None:
    model = MODELS[kind]
    traj = model.sample(0.0, 0.3, 0.1)
    assert traj.shape == (4, 7)
    np.testing.assert_allclose(np.linalg.norm(traj[:, 3:], axis=1), 1.0)
    assert Pose.from_array(traj[-1]).isclose(model.forward(0.3), atol_m=1e-12, atol_rad=1e-7)
    assert model.sample(0.0, 0.25, 0.1).shape == (4, 7)  # the end is always included
    with pytest.raises(InvalidInputError, match="step must be > 0"):
        model.sample(0.0, 1.0, 0.0)
    with pytest.raises(InvalidInputError, match="q_min <= q_max"):
        model.sample(1.0, 0.0, 0.1)


@pytest.mark.parametrize("kind", KINDS)
def test_tangent_is_derivative_of_forward(kind: str) -> None:
    model = MODELS[kind]
    q, h = 0.3, 1e-6
    a, b = model.forward(q - h), model.forward(q + h)
    lin = (b.position - a.position) / (2 * h)
    rel = (b @ a.inverse()).rotation.as_rotvec() / (2 * h)
    np.testing.assert_allclose(model.tangent(q), np.concatenate([lin, rel]), atol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_parameters_are_json_ready(kind: str) -> None:
    import json

    params = MODELS[kind].parameters()
    assert json.loads(json.dumps(params)) == params


def test_parameter_names_match_the_cli_contract() -> None:
    assert {"origin", "direction"} <= set(DRAWER.parameters())
    assert {"axis_point", "axis_direction", "radius"} <= set(DOOR.parameters())


@given(q=st.floats(-0.5, 0.5, allow_nan=False))
@settings(max_examples=60, deadline=None)
def test_prismatic_inverse_undoes_forward(q: float) -> None:
    assert DRAWER.inverse(DRAWER.forward(q)) == pytest.approx(q, abs=1e-9)


@given(q=st.floats(-3.0, 3.0, allow_nan=False))
@settings(max_examples=60, deadline=None)
def test_revolute_inverse_undoes_forward(q: float) -> None:
    assert DOOR.inverse(DOOR.forward(q)) == pytest.approx(q, abs=1e-9)
    assert DOOR.inverse(DOOR.forward(q).position) == pytest.approx(q, abs=1e-9)


@given(q=st.floats(-3.0, 3.0, allow_nan=False))
@settings(max_examples=20, deadline=None)
def test_rigid_forward_ignores_q(q: float) -> None:
    assert HANDLE.forward(q).isclose(HANDLE.pose())
    assert HANDLE.inverse(HANDLE.forward(q)) == 0.0


def test_configuration_grows_in_the_direction_of_motion(rng: np.random.Generator) -> None:
    for kind in ("prismatic", "revolute"):
        traj = opening(kind, 60, rng)
        model = CLASSES[kind].fit(traj[::-1], rng=rng)
        q = model.configurations(traj[::-1])
        assert q[0] == pytest.approx(0.0, abs=0.03)
        assert q[-1] > q[0]


def test_revolute_constructor_orthogonalises_reference() -> None:
    m = RevoluteModel((0, 0, 0), (0, 0, 2.0), 0.3, (1.0, 0.0, 0.5))
    np.testing.assert_allclose(m.axis_direction, [0, 0, 1])
    np.testing.assert_allclose(m.reference_direction, [1, 0, 0], atol=1e-12)
    assert m.centre().isclose(Pose((0, 0, 0)), atol_rad=1e-9)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros((5, 4)), "shape"),
        (np.full((5, 3), np.nan), "finite"),
        (np.array([[0, 0, 0, 0, 0, 0, 1.01]] * 5), "unit norm"),
        ("not numbers", "numeric"),
    ],
)
def test_fit_rejects_bad_input(bad: object, match: str, rng: np.random.Generator) -> None:
    with pytest.raises(InvalidInputError, match=match):
        PrismaticModel.fit(bad, rng=rng)  # type: ignore[arg-type]


def test_fit_renormalises_nearly_unit_quaternions(rng: np.random.Generator) -> None:
    traj = opening("prismatic", 30, rng)
    traj[:, 3:] *= 1.0005
    model = PrismaticModel.fit(traj, rng=rng)
    assert np.linalg.norm(model.rotation) == pytest.approx(1.0)


def test_too_few_poses_is_degenerate(rng: np.random.Generator) -> None:
    with pytest.raises(DegenerateDataError, match="at least 3 poses"):
        RevoluteModel.fit(np.zeros((2, 3)), rng=rng)
    with pytest.raises(DegenerateDataError, match="at least 2 poses"):
        PrismaticModel.fit(np.array([[0.0, 0, 0, 0, 0, 0, 1]]), rng=rng)


def test_model_constructors_validate() -> None:
    with pytest.raises(InvalidInputError, match="non-zero"):
        PrismaticModel((0, 0, 0), (0, 0, 0))
    with pytest.raises(InvalidInputError, match="radius"):
        RevoluteModel((0, 0, 0), (0, 0, 1), -1.0)
    with pytest.raises(InvalidInputError, match="sigma_position_m"):
        NoiseModel(sigma_position_m=0.0)
    with pytest.raises(InvalidInputError, match="finite"):
        DOOR.forward(math.nan)


def test_models_are_frozen() -> None:
    with pytest.raises(AttributeError):
        DOOR.radius = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        DOOR.axis_point[0] = 1.0
