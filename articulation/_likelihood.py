"""The observation model shared by every articulation model.

An observed grasp pose ``z_i`` is, with probability ``1 - gamma``, the model's pose at an
unknown configuration ``q_i`` plus Gaussian noise (``sigma_position_m`` per position axis,
``sigma_orientation_rad`` per axis of the rotation vector of the orientation error), and
with probability ``gamma`` an outlier (a slip, a tracking glitch). ``gamma`` is estimated by
EM for every data set.

The configuration ``q_i`` of each pose is a latent variable. It is integrated out (Laplace's
method, exact for a locally linear model) under a uniform prior over the observed range
``dq``: the moving models pay ``ln(sqrt(2 pi) s_q / (dq + sqrt(2 pi) s_q))`` per pose, where
``s_q`` is the standard deviation of ``q`` given one pose. Without this term a prismatic or
revolute model explains one dimension of the noise for free and beats the rigid model on a
static object; with it the comparison by BIC is fair.

The outlier density is the inlier density at the 99.9 % chi-square bound of the data's
dimension (3 for positions, 6 with orientations): a pose further out than that costs the
same whichever model explains it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from scipy.special import gammaincinv

from articulation._trajectory import NoiseModel
from articulation._types import FloatArray

IndexArray = npt.NDArray[np.intp]
BoolArray = npt.NDArray[np.bool_]

#: Tail probability of the chi-square outlier bound.
OUTLIER_QUANTILE = 0.99
#: The outlier ratio estimated by EM stays inside these bounds (at most half the data may be
#: declared outliers, or every model could explain any data by discarding it).
GAMMA_MIN = 1e-4
GAMMA_MAX = 0.5
SQRT_2PI = math.sqrt(2.0 * math.pi)


@lru_cache(maxsize=16)
def chi2_bound(dof: int) -> float:
    """The chi-square quantile ``OUTLIER_QUANTILE`` with ``dof`` degrees of freedom.

    Computed as ``2 P^-1(dof / 2, q)`` (inverse regularised incomplete gamma), which equals
    ``scipy.stats.chi2.ppf`` without importing scipy.stats (seconds of CLI start-up).
    """
    return float(2.0 * gammaincinv(dof / 2.0, OUTLIER_QUANTILE))


@dataclass(frozen=True, slots=True)
class Data:
    """Positions (N, 3) metres and, when used, unit quaternions (N, 4) x y z w."""

    positions: FloatArray
    quaternions: FloatArray | None

    @property
    def n(self) -> int:
        return len(self.positions)

    @property
    def dim(self) -> int:
        """Dimension of one observation: 3 (position only) or 6."""
        return 3 if self.quaternions is None else 6

    def subset(self, index: IndexArray | slice) -> Data:
        q = None if self.quaternions is None else self.quaternions[index]
        return Data(self.positions[index], q)


def make_data(trajectory: FloatArray, noise: NoiseModel, *, model_orientation: bool = True) -> Data:
    """Split a validated trajectory; orientations only when data, noise and model have them."""
    use = noise.orientation and model_orientation and trajectory.shape[1] == 7
    return Data(
        np.ascontiguousarray(trajectory[:, :3]),
        np.ascontiguousarray(trajectory[:, 3:7]) if use else None,
    )


def log_norm(noise: NoiseModel, dim: int) -> float:
    """Log normaliser of the isotropic Gaussian observation density in ``dim`` dimensions."""
    out = -0.5 * dim * math.log(2.0 * math.pi) - 3.0 * math.log(noise.sigma_position_m)
    if dim == 6:
        out -= 3.0 * math.log(noise.sigma_orientation_rad)
    return out


#: Most bins of the histogram prior over the latent configuration.
PRIOR_BINS = 32


def latent_prior(q: FloatArray, inliers: BoolArray, sigma_q: float) -> tuple[FloatArray, int]:
    """Per-pose log of the integral over the latent configuration, and the prior's size.

    Laplace's method gives, per pose, ``ln(sqrt(2 pi) s_q p(q_i))`` for a prior ``p`` over
    the configuration and the noise ``s_q`` of one pose's configuration. A robot dwells
    before, during and after it pulls, so ``p`` can be far from uniform: it is a histogram
    over the inliers' range with ``K`` equal bins, each at least ``sqrt(2 pi) s_q`` wide,
    and ``K`` is itself chosen by BIC among 1, 2, 4, ... ``PRIOR_BINS`` (so a steady
    opening keeps the uniform prior, ``K = 1``, and only a real dwell buys more bins).
    The ``K - 1`` free weights count as parameters in the model's BIC.
    """
    qi = q[inliers] if inliers.any() else q
    m = len(qi)
    lo = float(qi.min())
    dq = float(qi.max()) - lo
    width = SQRT_2PI * sigma_q
    uniform = np.full(len(q), math.log(width / (dq + width)))
    best, best_k = uniform, 1
    best_score = float(uniform[inliers].sum() if inliers.any() else uniform.sum())
    k = 2
    log_m = math.log(max(m, 2))
    while k <= PRIOR_BINS and dq / k >= width:
        b = dq / k
        idx = np.clip(((q - lo) / b).astype(np.intp), 0, k - 1)
        counts = np.bincount(idx[inliers] if inliers.any() else idx, minlength=k)
        dens = (counts + 0.5) / ((m + 0.5 * k) * b)  # half a pose per bin: no empty bin
        corr = np.log(np.minimum(width * dens[idx], 1.0))
        score = float(corr[inliers].sum() if inliers.any() else corr.sum())
        score -= 0.5 * (k - 1) * log_m
        if score > best_score:
            best, best_k, best_score = corr, k, score
        k *= 2
    return best, best_k - 1


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Per-pose results of a model on data."""

    log_likelihood: float
    gamma: float
    weights: FloatArray  # (N,) posterior probability of being an inlier
    q: FloatArray  # (N,) configurations
    e: FloatArray  # (N,) normalised squared residuals
    inliers: BoolArray  # (N,) bool, inside the chi-square bound
    prior_parameters: int = 0  # free weights of the configuration prior


def mixture(
    e: FloatArray,
    correction: FloatArray | float,
    noise: NoiseModel,
    dim: int,
    *,
    gamma: float | None = None,
    iterations: int = 30,
    start: float | None = None,
) -> tuple[float, float, FloatArray]:
    """Log-likelihood, outlier ratio (by EM unless given) and inlier weights.

    EM starts from ``start`` (clipped to the bounds) when given, else from 0.1: a warm
    start near the fixed point converges in a few iterations.
    """
    ln_norm = log_norm(noise, dim)
    ln_in = ln_norm + correction - 0.5 * e
    ln_out = ln_norm - 0.5 * chi2_bound(dim)
    # Work relative to the outlier density: ratio = p_in / p_out.
    log_ratio = np.minimum(ln_in - ln_out, 700.0)
    ratio = np.exp(log_ratio)
    if gamma is not None:
        g = gamma
    elif start is not None:
        g = min(GAMMA_MAX, max(GAMMA_MIN, start))
    else:
        g = 0.1
    n_iter = iterations if gamma is None else 0
    for _ in range(n_iter):
        w = (1.0 - g) * ratio / ((1.0 - g) * ratio + g)
        g_new = min(GAMMA_MAX, max(GAMMA_MIN, 1.0 - float(np.mean(w))))
        if abs(g_new - g) < 1e-6:
            g = g_new
            break
        g = g_new
    mix = (1.0 - g) * ratio + g
    w = (1.0 - g) * ratio / mix
    ll = float(len(e) * ln_out + np.sum(np.log(mix)))
    return ll, g, w
