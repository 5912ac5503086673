"""Online articulation estimation for the opening controller (one update per control cycle)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Final, cast

import numpy as np
import numpy.typing as npt

from articulation._likelihood import Data, Evaluation, make_data
from articulation._models import (
    MAX_RADIUS_M,
    MODEL_CLASSES,
    ArticulationModel,
    _subsample,
)
from articulation._pose import Pose
from articulation._quat import qconj, qlog, qmean, qmul
from articulation._select import KINDS, MIN_POSES, compare
from articulation._trajectory import NoiseModel, pose_row
from articulation._types import FloatArray, Trajectory
from articulation.errors import InvalidInputError

_DONE: Final = object()


@dataclass(frozen=True, slots=True, eq=False)
class EstimatorState:
    """What the estimator believes after an update.

    Attributes
    ----------
    model : the best model, or None before ``min_poses`` poses arrived.
    posterior : dict kind -> probability (uniform before the first fit).
    confidence : posterior probability of ``model`` (0.0 without a model).
    q : configuration of the latest pose along ``model`` (metres or radians; 0.0 without).
    q_range : (q_min, q_max) over the inliers (metres or radians).
    moving : bool; False once the recent displacement is within the noise (motion stopped).
    n_poses : poses received so far.
    bic : dict kind -> BIC of the latest comparison (empty before the first fit).
    predicted : the pose ``step`` beyond ``q`` in the direction of motion when ``update``
        was given a ``step`` (see ``OnlineEstimator.predict``); None otherwise.
    """

    model: ArticulationModel | None
    posterior: dict[str, float]
    confidence: float
    q: float
    q_range: tuple[float, float]
    moving: bool
    n_poses: int
    bic: dict[str, float] = field(default_factory=dict)
    predicted: Pose | None = None


#: Cost of scoring one hypothesis of each kind, in revolute scorings (the search's budget
#: unit); measured on the 60-pose refinement subset.
_HYPOTHESIS_COST = {"rigid": 0.25, "prismatic": 0.35, "revolute": 1.0}
#: Cost of one warm refinement round of a challenger, and of one duel at 1000 poses (it
#: grows with the trajectory), in the same unit.
_ROUND_COST = {"rigid": 0.5, "prismatic": 0.6, "revolute": 3.0}
_DUEL_COST = {"rigid": 0.3, "prismatic": 0.4, "revolute": 1.0}
SEARCH_ORDER = ("revolute", "prismatic", "rigid")


class OnlineEstimator:
    """Incremental model selection over a growing trajectory, at a bounded cost per update.

    Every ``update`` appends one pose, does one bounded piece of work and re-scores, so no
    control cycle pays for a whole refit. The pieces follow a fixed plan of four updates:

    1. the revolute model is refined warm: one damped Gauss-Newton step (the Jacobian and
       the damping trials are two vectorised calls) on at most ``refine_subsample`` poses,
       the newest 20 and an even spread of the rest;
    2. the prismatic and rigid models get their closed-form EM step on the same poses, and
       the MLESAC search advances by half a budget;
    3. and 4. the search advances by ``search_budget``.

    The search runs continuously, one MLESAC restart after another, spread over updates.
    Its work is counted in units of scoring one revolute hypothesis (a rigid one costs a
    quarter); it pauses when the update's budget is spent and resumes at the next search
    update. A restart draws ``search_scale`` times the minimal samples of ``select_model``
    for each kind, scores them on the subset as it was when the restart began, refines the
    best of each kind warm on the newest data (one Gauss-Newton round per search update,
    ``challenger_rounds`` rounds for revolute) and swaps it in when it explains the current
    subset better than the model in use. A poor warm start therefore cannot hold the
    posterior on the wrong model for long.

    Every update ends by scoring all three models on the whole trajectory (BIC and
    posterior). A pose's configuration and residual depend on that pose alone, so a model
    that did not change since the previous update only computes them for the new pose; EM
    for the outlier ratio starts from the previous ratio.

    The schedule depends only on the number of updates and the seeded ``rng``, so a run is
    reproducible pose for pose.

    Parameters
    ----------
    noise : observation noise (default ``NoiseModel()``).
    rng : seeded generator for the MLESAC samples.
    min_poses : poses needed before the first model is reported (>= 3).
    stop_window : poses over which motion is judged (the last ``stop_window`` poses, >= 4).
    refine_subsample : most poses the per-update refinement and the search look at (>= 20).
    max_radius_m : largest revolute radius considered (metres).
    search_budget : search work per update (> 0; units of one revolute hypothesis scoring).
    search_scale : minimal samples per search relative to ``select_model`` (0 < s <= 1).
    challenger_rounds : warm refinement rounds of a search's best revolute hypothesis (>= 1).
    """

    def __init__(
        self,
        *,
        noise: NoiseModel | None = None,
        rng: np.random.Generator,
        min_poses: int = 10,
        stop_window: int = 20,
        refine_subsample: int = 60,
        max_radius_m: float = MAX_RADIUS_M,
        search_budget: float = 3.0,
        search_scale: float = 0.25,
        challenger_rounds: int = 6,
    ) -> None:
        if min_poses < MIN_POSES:
            raise InvalidInputError(f"min_poses must be >= {MIN_POSES} (got {min_poses})")
        if stop_window < 4:
            raise InvalidInputError(f"stop_window must be >= 4 (got {stop_window})")
        if refine_subsample < 20:
            raise InvalidInputError(f"refine_subsample must be >= 20 (got {refine_subsample})")
        if not (math.isfinite(search_budget) and search_budget > 0):
            raise InvalidInputError(f"search_budget must be > 0 (got {search_budget})")
        if not 0 < search_scale <= 1:
            raise InvalidInputError(f"search_scale must be in (0, 1] (got {search_scale})")
        if challenger_rounds < 1:
            raise InvalidInputError(f"challenger_rounds must be >= 1 (got {challenger_rounds})")
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(f"rng must be a numpy Generator (got {type(rng).__name__})")
        self.noise = noise or NoiseModel()
        self.rng = rng
        self.min_poses = int(min_poses)
        self.stop_window = int(stop_window)
        self.refine_subsample = int(refine_subsample)
        self.max_radius_m = float(max_radius_m)
        self.search_budget = float(search_budget)
        self.search_scale = float(search_scale)
        self.challenger_rounds = int(challenger_rounds)
        self._buf = np.zeros((64, 7))
        self._n = 0
        self._width = 0
        self._models: dict[str, ArticulationModel] | None = None
        self._sub: Data | None = None
        self._data: Data | None = None
        self._search: Iterator[None] | None = None
        self._searches = 0
        self._phase = 0
        self._budget = 0.0
        self._cache: dict[str, tuple[ArticulationModel, FloatArray, FloatArray]] = {}
        self._fresh: dict[str, tuple[ArticulationModel, Evaluation]] = {}
        self._state = self._empty_state()

    # ------------------------------------------------------------------------------------
    def _empty_state(self) -> EstimatorState:
        uniform = {k: 1.0 / len(KINDS) for k in KINDS}
        return EstimatorState(None, uniform, 0.0, 0.0, (0.0, 0.0), self._moving(), self._n)

    @property
    def state(self) -> EstimatorState:
        """The state after the latest update."""
        return self._state

    @property
    def searches_completed(self) -> int:
        """How many amortised MLESAC searches have finished so far."""
        return self._searches

    def trajectory(self) -> Trajectory:
        """The poses received so far, (N, 7) (or (N, 3) if positions were given)."""
        out = np.array(self._buf[: self._n, : self._width or 7])
        out.setflags(write=False)
        return out

    def reset(self) -> None:
        """Forget every pose and model (the generator ``rng`` keeps its state)."""
        self._n = 0
        self._width = 0
        self._models = None
        self._sub = None
        self._data = None
        self._search = None
        self._searches = 0
        self._phase = 0
        self._cache.clear()
        self._fresh.clear()
        self._state = self._empty_state()

    def update(self, pose: Pose | npt.ArrayLike, *, step: float | None = None) -> EstimatorState:
        """Add the latest observed grasp pose and return the new state.

        Parameters
        ----------
        pose : ``Pose`` (or a (7,) row ``x y z qx qy qz qw``, or a (3,) position; the first
            pose fixes which) of the grasp in the world frame.
        step : when given, the state's ``predicted`` is ``predict(step)`` (metres or
            radians beyond the current configuration).

        Raises
        ------
        InvalidInputError
            NaN/inf, non-unit quaternion, a different width than earlier poses, or a
            non-finite ``step``.
        """
        if step is not None and not math.isfinite(step):
            raise InvalidInputError(f"step must be finite (got {step})")
        state = self._update(pose)
        if step is None or state.model is None:
            return state
        self._state = replace(state, predicted=self.predict(step))
        return self._state

    def _update(self, pose: Pose | npt.ArrayLike) -> EstimatorState:
        row = pose_row(pose)
        width = len(row)
        if self._width and width != self._width:
            raise InvalidInputError(
                f"pose must have {self._width} values like the earlier ones (got {width})"
            )
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self._buf[self._n, :width] = row
        self._n += 1
        self._width = width
        if self._n < self.min_poses:
            self._state = self._empty_state()
            return self._state
        data = make_data(self._buf[: self._n, :width], self.noise)
        idx = self._subset_index(data.n)
        sub = self._sub = data.subset(idx)
        self._data = data
        self._fresh.clear()
        if self._models is None:
            self._models = self._initial_models(sub)
            self._phase = 0
        else:
            # A fixed plan of four updates, each about the same cost: track revolute;
            # track prismatic and rigid and search half a budget; search a budget, twice.
            phase, self._phase = self._phase, (self._phase + 1) % 4
            if phase == 0:
                self._models["revolute"] = self._track_on_all(
                    "revolute", self._models["revolute"], data, idx
                )
            elif phase == 1:
                for kind in ("prismatic", "rigid"):
                    # Their closed-form step is cheap enough for the whole trajectory.
                    self._models[kind] = self._track_on_all(kind, self._models[kind], data, None)
                self._advance_search(0.5 * self.search_budget)
            else:
                self._advance_search(self.search_budget)
        sel = compare(self._models, data, evaluations=self._evaluations(data))
        best = sel.best
        q_now = float(best._configurations(data.subset(slice(self._n - 1, self._n)))[0])
        self._state = EstimatorState(
            model=best,
            posterior=sel.posterior,
            confidence=sel.confidence,
            q=q_now,
            q_range=sel.configuration_range,
            moving=self._moving(),
            n_poses=self._n,
            bic=sel.bic,
        )
        return self._state

    # -- the work of one update ---------------------------------------------------------------
    def _subset_index(self, n: int) -> npt.NDArray[np.intp]:
        # The newest poses matter most for a controller; keep them all, thin the rest.
        recent = np.arange(max(0, n - 20), n)
        older = _subsample(max(0, n - 20), max(1, self.refine_subsample - len(recent)))
        return np.unique(np.concatenate([older, recent])).astype(np.intp)

    def _round(self, model: ArticulationModel, data: Data) -> tuple[ArticulationModel, Evaluation]:
        """One warm EM round (weights, then one refinement step), kept only if it helps."""
        ev = model._evaluate(data, warm=True)
        cand = model._refine(data, ev.weights, one_step=True, max_radius_m=self.max_radius_m)
        cand_ev = cand._evaluate(data, warm=True)
        if cand_ev.log_likelihood + 1e-9 < ev.log_likelihood:
            return model, ev
        return cand, cand_ev

    def _track(self, model: ArticulationModel, data: Data) -> ArticulationModel:
        """The warm refinement every update gives the model in use (canonical q = 0)."""
        m, ev = self._round(model, data)
        return m._canonical(data, ev.inliers, ev.q, ev.gamma)

    def _initial_models(self, data: Data) -> dict[str, ArticulationModel]:
        """First models from the deterministic hypotheses (principal line, widest tangent
        circles, median pose), refined once; the searches take it from there."""
        models: dict[str, ArticulationModel] = {}
        for kind in KINDS:
            cls = MODEL_CLASSES[kind]
            first = itertools.islice(
                cls._hypotheses(data, self.noise, self.rng, max_radius_m=self.max_radius_m),
                2 if kind == "revolute" else 1,
            )
            best = cast(
                ArticulationModel, max(first, key=lambda h: h._evaluate(data).log_likelihood)
            )
            models[kind] = self._track(best, data)
        return models

    def _evaluations(self, data: Data) -> dict[str, Evaluation]:
        """Every model's evaluation on the whole trajectory."""
        assert self._models is not None
        return {kind: self._on_all(kind, model, data) for kind, model in self._models.items()}

    def _on_all(self, kind: str, model: ArticulationModel, data: Data) -> Evaluation:
        """``model``'s evaluation on the whole trajectory, remembered for this update.

        A pose's configuration and residual depend on that pose alone, so for the model
        evaluated last time (per kind) only the new poses are computed.
        """
        fresh = self._fresh.get(kind)
        if fresh is not None and fresh[0] is model:
            return fresh[1]
        cached = self._cache.get(kind)
        if cached is not None and cached[0] is model and len(cached[1]) <= data.n:
            q_new, e_new = model._q_and_e(data.subset(slice(len(cached[1]), data.n)))
            q = np.concatenate([cached[1], q_new])
            e = np.concatenate([cached[2], e_new])
        else:
            q, e = model._q_and_e(data)
        self._cache[kind] = (model, q, e)
        ev = model._evaluation(q, e, data.dim, warm=True)
        self._fresh[kind] = (model, ev)
        return ev

    def _track_on_all(
        self,
        kind: str,
        model: ArticulationModel,
        data: Data,
        idx: npt.NDArray[np.intp] | None,
    ) -> ArticulationModel:
        """One warm step on the subset ``idx`` (None: every pose) with the weights of the
        whole trajectory, kept when it explains the whole trajectory at least as well (the
        evaluations are the ones the posterior needs anyway, so the check costs little)."""
        ev = self._on_all(kind, model, data)
        if idx is None:
            sub, weights, inliers = data, ev.weights, ev.inliers
        else:
            sub, weights, inliers = data.subset(idx), ev.weights[idx], ev.inliers[idx]
        cand = model._refine(sub, weights, one_step=True, max_radius_m=self.max_radius_m)
        cand = cand._canonical(sub, inliers, cand._configurations(sub), ev.gamma)
        kept = (self._cache[kind], self._fresh[kind])
        if self._on_all(kind, cand, data).log_likelihood + 1e-9 < ev.log_likelihood:
            self._cache[kind], self._fresh[kind] = kept
            return model
        return cand

    def _advance_search(self, budget: float) -> None:
        self._budget = budget
        if self._search is None:
            self._search = self._search_steps()
        if next(self._search, _DONE) is _DONE:
            self._search = None
            self._searches += 1

    def _search_steps(self) -> Iterator[None]:
        """One MLESAC restart for every kind, yielding whenever ``search_budget`` is spent
        (each resumption is a later update, on more data)."""
        assert self._sub is not None
        snapshot = self._sub
        spent = 0.0
        # Revolute first: the closed-form rigid and prismatic steps find their optimum from
        # almost any start, the revolute step does not. The first restarts are small, so a
        # first challenger arrives within a few centimetres of motion.
        scale = min(self.search_scale, 0.1 * 2.0**self._searches)
        for kind in SEARCH_ORDER:
            cls = MODEL_CLASSES[kind]
            best: ArticulationModel | None = None
            best_ll = -math.inf
            hyps = cls._hypotheses(
                snapshot,
                self.noise,
                self.rng,
                hyp_scale=scale,
                max_radius_m=self.max_radius_m,
            )
            for hyp in hyps:
                if spent and spent + _HYPOTHESIS_COST[kind] > self._budget:
                    yield
                    spent = 0.0
                spent += _HYPOTHESIS_COST[kind]
                ll = hyp._evaluate(snapshot).log_likelihood
                if ll > best_ll:
                    best, best_ll = hyp, ll
            if best is None:
                continue
            # Refine the challenger warm on the data of each later update, then let it
            # duel the model in use on the same data.
            challenger: ArticulationModel = best
            rounds = self.challenger_rounds if kind == "revolute" else 3
            prev = -math.inf
            for _ in range(rounds):
                if spent and spent + _ROUND_COST[kind] > self._budget:
                    yield
                    spent = 0.0
                spent += _ROUND_COST[kind]
                # The closed-form kinds are cheap enough to refine on every pose.
                on = self._sub if kind == "revolute" else self._data
                assert on is not None
                challenger, ev = self._round(challenger, on)
                if ev.log_likelihood - prev < 1e-3:
                    break
                prev = ev.log_likelihood
            # The duel scores the challenger on the whole trajectory: its cost grows with N.
            assert self._data is not None
            cost = _DUEL_COST[kind] * (1.0 + self._data.n / 1000.0)
            if spent and spent + cost > self._budget:
                yield
                spent = 0.0
            spent += cost
            self._duel(kind, challenger)

    def _duel(self, kind: str, challenger: ArticulationModel) -> None:
        """Swap ``challenger`` in when it explains the whole trajectory better (the same
        likelihood the posterior uses; the model in use is evaluated there anyway)."""
        assert self._sub is not None and self._models is not None and self._data is not None
        sub, data = self._sub, self._data
        ev = challenger._evaluate(sub)
        cand = challenger._canonical(sub, ev.inliers, ev.q, ev.gamma)
        incumbent = self._models[kind]
        ll = self._on_all(kind, incumbent, data).log_likelihood
        kept = (self._cache[kind], self._fresh[kind])
        if self._on_all(kind, cand, data).log_likelihood > ll:
            self._models[kind] = cand
        else:
            self._cache[kind], self._fresh[kind] = kept

    def _moving(self) -> bool:
        """Is the grasp still moving? Compares the means of the two halves of the window.

        The difference of two means of ``h`` noisy positions has standard deviation
        ``sigma * sqrt(2 / h)`` per axis; motion is declared when its squared norm exceeds
        the 99 % chi-square bound (3 dof), or the same for the orientation.
        """
        w = self.stop_window
        if self._n < w:
            return True
        h = w // 2
        recent = self._buf[self._n - w : self._n]
        a, b = recent[:h], recent[h:]
        var = 2.0 / h
        bound = 11.345  # chi2.ppf(0.99, 3)
        dp = b[:, :3].mean(axis=0) - a[:, :3].mean(axis=0)
        if float(dp @ dp) / (self.noise.sigma_position_m**2 * var) > bound:
            return True
        if self._width == 7 and self.noise.orientation:
            rel = qlog(qmul(qconj(qmean(a[:, 3:])), qmean(b[:, 3:])))
            return float(rel @ rel) / (self.noise.sigma_orientation_rad**2 * var) > bound
        return False

    def predict(self, step: float) -> Pose | None:
        """The model pose ``step`` beyond the current configuration, in the direction of
        motion (the opening direction while not moving). None before a model exists.

        Parameters
        ----------
        step : float >= 0, metres (prismatic) or radians (revolute).
        """
        if not math.isfinite(step):
            raise InvalidInputError(f"step must be finite (got {step})")
        state = self._state
        if state.model is None:
            return None
        sign = self._direction()
        return state.model.forward(state.q + sign * float(step))

    def _direction(self) -> float:
        state = self._state
        assert state.model is not None
        k = min(self._n, self.stop_window)
        if k < 2 or not state.moving:
            return 1.0
        data = make_data(self._buf[self._n - k : self._n, : self._width], self.noise)
        q = np.unwrap(state.model._configurations(data))
        dq = float(q[-k // 2 :].mean() - q[: k // 2].mean())
        return -1.0 if dq < 0 else 1.0
