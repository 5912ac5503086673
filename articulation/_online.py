"""Online articulation estimation for the opening controller (one update per control cycle)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from articulation._likelihood import Data, make_data
from articulation._models import MAX_RADIUS_M, ArticulationModel, _subsample
from articulation._pose import Pose
from articulation._quat import qconj, qlog, qmean, qmul
from articulation._select import KINDS, MIN_POSES, compare, fit_all
from articulation._trajectory import NoiseModel, pose_row
from articulation._types import Trajectory
from articulation.errors import InvalidInputError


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
    """

    model: ArticulationModel | None
    posterior: dict[str, float]
    confidence: float
    q: float
    q_range: tuple[float, float]
    moving: bool
    n_poses: int
    bic: dict[str, float] = field(default_factory=dict)


class OnlineEstimator:
    """Incremental model selection over a growing trajectory.

    Every ``update`` appends one pose and re-scores all models on the whole trajectory.
    The models themselves are refined cheaply each cycle, warm-started, on at most
    ``refine_subsample`` poses (the newest 20 and an even spread of the rest): one EM step,
    closed form for rigid and prismatic and one damped Gauss-Newton step for revolute.
    Every ``sample_every`` updates a few fresh minimal samples are tried too, and a full
    MLESAC with scipy least squares runs when the trajectory has grown by ``growth`` since
    the last one (and when ``min_poses`` poses first arrive), so a poor warm start cannot
    hold the posterior on the wrong model while the cost stays low on most cycles.

    Parameters
    ----------
    noise : observation noise (default ``NoiseModel()``).
    rng : seeded generator for the MLESAC samples.
    min_poses : poses needed before the first model is reported (>= 3).
    stop_window : poses over which motion is judged (the last ``stop_window`` poses).
    growth : a full MLESAC refit runs when the pose count reaches ``growth`` times the count
        at the previous one.
    refine_subsample : most poses the per-cycle refinement looks at.
    max_radius_m : largest revolute radius considered (metres).
    sample_every : every this many updates a few fresh minimal samples are tried.
    """

    def __init__(
        self,
        *,
        noise: NoiseModel | None = None,
        rng: np.random.Generator,
        min_poses: int = 10,
        stop_window: int = 20,
        growth: float = 1.25,
        refine_subsample: int = 60,
        max_radius_m: float = MAX_RADIUS_M,
        sample_every: int = 10,
    ) -> None:
        if min_poses < MIN_POSES:
            raise InvalidInputError(f"min_poses must be >= {MIN_POSES} (got {min_poses})")
        if stop_window < 4:
            raise InvalidInputError(f"stop_window must be >= 4 (got {stop_window})")
        if not growth > 1.0:
            raise InvalidInputError(f"growth must be > 1 (got {growth})")
        self.noise = noise or NoiseModel()
        self.rng = rng
        self.min_poses = int(min_poses)
        self.stop_window = int(stop_window)
        self.growth = float(growth)
        self.refine_subsample = int(refine_subsample)
        self.max_radius_m = float(max_radius_m)
        self.sample_every = int(sample_every)
        self._buf = np.zeros((64, 7))
        self._n = 0
        self._width = 0
        self._models: dict[str, ArticulationModel] | None = None
        self._next_full = self.min_poses
        self._state = self._empty_state()

    # ------------------------------------------------------------------------------------
    def _empty_state(self) -> EstimatorState:
        uniform = {k: 1.0 / len(KINDS) for k in KINDS}
        return EstimatorState(None, uniform, 0.0, 0.0, (0.0, 0.0), self._moving(), self._n)

    @property
    def state(self) -> EstimatorState:
        """The state after the latest update."""
        return self._state

    def trajectory(self) -> Trajectory:
        """The poses received so far, (N, 7) (or (N, 3) if positions were given)."""
        out = np.array(self._buf[: self._n, : self._width or 7])
        out.setflags(write=False)
        return out

    def reset(self) -> None:
        """Forget every pose and model."""
        self._n = 0
        self._width = 0
        self._models = None
        self._next_full = self.min_poses
        self._state = self._empty_state()

    def update(self, pose: Pose | npt.ArrayLike) -> EstimatorState:
        """Add the latest observed grasp pose and return the new state.

        Parameters
        ----------
        pose : ``Pose`` (or a (7,) row ``x y z qx qy qz qw``, or a (3,) position; the first
            pose fixes which) of the grasp in the world frame.

        Raises
        ------
        InvalidInputError
            NaN/inf, non-unit quaternion, or a different width than earlier poses.
        """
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
        if self._models is None or self._n >= self._next_full:
            self._models = self._refine(data, hyp_scale=1.0, rounds=3, max_nfev=30)
            self._next_full = max(self._n + 1, math.ceil(self._n * self.growth))
        elif self._n % self.sample_every == 0:
            # A few fresh minimal samples now and then let the posterior switch as soon as
            # the data allow, even when the warm start sits in a poor local optimum.
            self._models = self._refine(data, hyp_scale=0.05, rounds=1, max_nfev=1, one_step=True)
        else:
            self._models = self._refine(data, hyp_scale=0.0, rounds=1, max_nfev=1, one_step=True)
        sel = compare(self._models, data)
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

    def _refine(
        self, data: Data, *, hyp_scale: float, rounds: int, max_nfev: int, one_step: bool = False
    ) -> dict[str, ArticulationModel]:
        n = data.n
        # The newest poses matter most for a controller; keep them all, thin the rest.
        recent = np.arange(max(0, n - 20), n)
        older = _subsample(max(0, n - 20), max(1, self.refine_subsample - len(recent)))
        idx = np.unique(np.concatenate([older, recent])).astype(int)
        sub = data.subset(idx)
        return fit_all(
            sub,
            noise=self.noise,
            rng=self.rng,
            warm=self._models,
            mlesac=hyp_scale > 0,
            max_radius_m=self.max_radius_m,
            rounds=rounds,
            max_nfev=max_nfev,
            hyp_scale=hyp_scale,
            one_step=one_step,
        )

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
