"""Model selection by BIC with a posterior over the models."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from articulation._likelihood import Data, Evaluation, make_data
from articulation._models import (
    MAX_RADIUS_M,
    MODEL_CLASSES,
    ArticulationModel,
)
from articulation._trajectory import NoiseModel, validate_trajectory
from articulation.errors import InvalidInputError

KINDS = ("rigid", "prismatic", "revolute")
#: select_model needs at least this many poses (the revolute model's minimal sample).
MIN_POSES = 3


@dataclass(frozen=True, slots=True, eq=False)
class ModelSelection:
    """The result of fitting every model to one trajectory and comparing them.

    Attributes
    ----------
    best : the model with the lowest BIC (highest posterior).
    models : dict kind -> fitted model, for every kind.
    bic : dict kind -> ``-2 ln L + k ln n`` (k = ``model.n_parameters``).
    posterior : dict kind -> probability (uniform prior over kinds; sums to 1).
    log_likelihood : dict kind -> ln L (natural log).
    configuration_range : (q_min, q_max) of the best model's inliers (metres or radians).
    inlier_ratio : fraction of poses inside the best model's chi-square bound.
    n_poses : number of poses used.
    """

    best: ArticulationModel
    models: dict[str, ArticulationModel]
    bic: dict[str, float]
    posterior: dict[str, float]
    log_likelihood: dict[str, float]
    configuration_range: tuple[float, float]
    inlier_ratio: float
    n_poses: int

    @property
    def confidence(self) -> float:
        """Posterior probability of the best model."""
        return self.posterior[self.best.kind]

    def to_json(self) -> dict[str, Any]:
        """The JSON object printed by ``artimap learn --json``."""
        return {
            "model": self.best.kind,
            "posterior": dict(self.posterior),
            "bic": dict(self.bic),
            "parameters": self.best.parameters(),
            "configuration_range": list(self.configuration_range),
            "inlier_ratio": self.inlier_ratio,
            "n_poses": self.n_poses,
        }


def posterior_from_bic(bic: dict[str, float]) -> dict[str, float]:
    """Posterior over models, ``p_k`` proportional to ``exp(-BIC_k / 2)``."""
    low = min(bic.values())
    weights = {k: math.exp(-0.5 * (v - low)) for k, v in bic.items()}
    total = sum(weights.values())
    return {k: w / total for k, w in weights.items()}


def compare(
    models: dict[str, ArticulationModel],
    data: Data,
    *,
    evaluations: dict[str, Evaluation] | None = None,
) -> ModelSelection:
    """Score fitted models on the same data and build the selection (``evaluations``:
    the models' evaluations on ``data`` when the caller already has them)."""
    n = data.n
    lls: dict[str, float] = {}
    bic: dict[str, float] = {}
    evals = {}
    for kind, model in models.items():
        ev = evaluations[kind] if evaluations is not None else model._evaluate(data)
        evals[kind] = ev
        lls[kind] = ev.log_likelihood
        k = model.n_parameters + ev.prior_parameters
        bic[kind] = -2.0 * ev.log_likelihood + k * math.log(n)
    posterior = posterior_from_bic(bic)
    best_kind = max(posterior, key=lambda k: (posterior[k], -KINDS.index(k)))
    ev = evals[best_kind]
    q = ev.q[ev.inliers] if ev.inliers.any() else ev.q
    return ModelSelection(
        best=models[best_kind],
        models=dict(models),
        bic=bic,
        posterior=posterior,
        log_likelihood=lls,
        configuration_range=(float(q.min()), float(q.max())),
        inlier_ratio=float(np.mean(ev.inliers)),
        n_poses=n,
    )


def fit_all(
    data: Data,
    *,
    noise: NoiseModel,
    rng: np.random.Generator,
    max_radius_m: float = MAX_RADIUS_M,
) -> dict[str, ArticulationModel]:
    """Fit every model kind to ``data`` (MLESAC then refinement), in ``KINDS`` order."""
    ori = data.quaternions is not None
    return {
        kind: MODEL_CLASSES[kind]._fit_data(
            data, noise=noise, rng=rng, has_orientation=ori, max_radius_m=max_radius_m
        )
        for kind in KINDS
    }


def select_model(
    trajectory: npt.ArrayLike,
    *,
    noise: NoiseModel | None = None,
    rng: np.random.Generator,
    max_radius_m: float = MAX_RADIUS_M,
) -> ModelSelection:
    """Fit the rigid, prismatic and revolute models and select one by BIC.

    Each model is fitted by MLESAC over minimal samples drawn with ``rng``, then refined
    (EM for the outlier ratio alternating with the maximum-likelihood parameters). Models
    are compared by ``BIC = -2 ln L + k ln n``; the posterior assumes a uniform prior.

    Parameters
    ----------
    trajectory : (N, 7) ``x y z qx qy qz qw`` or (N, 3) ``x y z``, metres; N >= 3. Never
        modified. Orientations, when present, are strong evidence for a door early on.
    noise : the observation noise (default ``NoiseModel()``: 5 mm, 2 degrees).
    rng : the seeded generator for the minimal samples.
    max_radius_m : largest revolute radius considered (metres).

    Returns
    -------
    ModelSelection

    Raises
    ------
    InvalidInputError
        Wrong shape, NaN/inf, non-unit quaternions.
    DegenerateDataError
        Fewer than 3 poses.

    Examples
    --------
    >>> import numpy as np
    >>> from articulation import RevoluteModel
    >>> door = RevoluteModel(np.zeros(3), (0, 0, 1), 0.4)
    >>> sel = select_model(door.sample(0.0, 1.0, 0.02), rng=np.random.default_rng(0))
    >>> sel.best.kind, round(sel.best.radius, 3)
    ('revolute', 0.4)
    """
    noise = noise or NoiseModel()
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(f"rng must be a numpy Generator (got {type(rng).__name__})")
    traj = validate_trajectory(trajectory, min_poses=MIN_POSES)
    data = make_data(traj, noise)
    models = fit_all(data, noise=noise, rng=rng, max_radius_m=max_radius_m)
    return compare(models, data)
