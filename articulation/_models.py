"""The three articulation models: rigid, prismatic, revolute.

Every model is a frozen value with one shared interface (``fit``, ``log_likelihood``,
``forward``, ``inverse``, ``tangent``, ``sample``, ``parameters``). The configuration ``q``
is metres along a prismatic joint and radians about a revolute one, zero at the first
inlier of the fitted trajectory and increasing in the direction the object moved.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Self

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from articulation._likelihood import (
    BoolArray,
    Data,
    Evaluation,
    IndexArray,
    chi2_bound,
    latent_prior,
    make_data,
    mixture,
)
from articulation._pose import Pose, normalize_quaternion
from articulation._quat import (
    IDENTITY,
    frame_from_z,
    qangle,
    qconj,
    qexp,
    qlog,
    qmean,
    qmul,
    qrotate,
    qz,
    twist_about_z,
    wrap_angle,
)
from articulation._trajectory import NoiseModel, pose_row, validate_trajectory
from articulation._types import FloatArray, Trajectory, readonly
from articulation.errors import InvalidInputError

Kind = Literal["rigid", "prismatic", "revolute"]

#: Revolute joints wider than this are, for opening furniture, drawers: the widest room door
#: turns its handle on a radius of about 0.85 m. Bounding the radius keeps a slightly curved
#: drawer track (a robot's calibration error) from being called a 4 m door.
MAX_RADIUS_M = 1.0
#: MLESAC scores hypotheses on at most this many poses (evenly spread over the trajectory).
SCORE_SUBSAMPLE = 200
#: EM / refinement rounds after MLESAC.
REFINE_ROUNDS = 3


def _unit(v: npt.ArrayLike, name: str) -> FloatArray:
    arr = np.array(readonly(v, (3,), name=name))
    norm = float(np.linalg.norm(arr))
    if norm < 1e-9:
        raise InvalidInputError(f"{name} must be a non-zero 3-vector (got {arr.tolist()})")
    return readonly(arr / norm, (3,), name=name)


def _quat(v: npt.ArrayLike, name: str) -> FloatArray:
    return normalize_quaternion(v, name=name)


def _check_step(q_min: float, q_max: float, step: float) -> FloatArray:
    if not (math.isfinite(q_min) and math.isfinite(q_max) and math.isfinite(step)):
        raise InvalidInputError(
            f"sample range and step must be finite (got {q_min}, {q_max}, {step})"
        )
    if step <= 0:
        raise InvalidInputError(f"sample step must be > 0 (got {step})")
    if q_max < q_min:
        raise InvalidInputError(f"sample needs q_min <= q_max (got {q_min} > {q_max})")
    n = math.floor((q_max - q_min) / step + 1e-9) + 1
    q = q_min + step * np.arange(n)
    if q[-1] < q_max - 1e-12:
        q = np.append(q, q_max)
    return np.asarray(q, dtype=np.float64)


def _subsample(n: int, limit: int) -> IndexArray:
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(int))


def _inlier_index(inliers: BoolArray) -> IndexArray:
    """Indices of the inliers, or of every pose when there is none."""
    idx = np.flatnonzero(inliers)
    return idx if len(idx) else np.arange(len(inliers))


def _spread_samples(
    pos: FloatArray, k: int, count: int, noise: NoiseModel, rng: np.random.Generator
) -> Iterator[IndexArray]:
    """Minimal samples of ``k`` poses, each pair apart by a fifth of the data's extent.

    Uniform samples land mostly in the still parts of a track (a robot waits before and
    after pulling); spread samples span the motion, which is what a minimal fit needs.
    """
    n = len(pos)
    extent = float(np.linalg.norm(np.ptp(pos, axis=0)))
    thr = max(3.0 * noise.sigma_position_m, 0.2 * extent)
    for _ in range(count):
        idx = [int(rng.integers(n))]
        for _ in range(k - 1):
            d = np.min(np.linalg.norm(pos[:, None, :] - pos[idx][None, :, :], axis=2), axis=1)
            cand = np.flatnonzero(d >= thr)
            if len(cand) == 0:
                cand = np.flatnonzero(d > 0)
            if len(cand) == 0:
                break
            idx.append(int(cand[rng.integers(len(cand))]))
        if len(idx) == k:
            yield np.sort(np.asarray(idx, dtype=np.intp))


class _ModelBase:
    """Shared implementation; concrete models are frozen dataclasses below."""

    __slots__ = ()

    kind: ClassVar[Kind]
    min_poses: ClassVar[int]
    noise: NoiseModel
    outlier_ratio: float
    has_orientation: bool

    # -- to be provided by subclasses ------------------------------------------------------
    def _configurations(self, data: Data) -> FloatArray:
        raise NotImplementedError

    def _residual_e(self, data: Data, q: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _sigma_q(self, dim: int) -> float | None:
        """Std of q given one pose; None for the rigid model (no latent configuration)."""
        raise NotImplementedError

    def forward_many(self, q: npt.ArrayLike) -> Trajectory:
        raise NotImplementedError

    @property
    def n_parameters(self) -> int:
        raise NotImplementedError

    # -- shared ----------------------------------------------------------------------------
    def _data(self, trajectory: npt.ArrayLike, *, min_poses: int = 1) -> Data:
        traj = validate_trajectory(trajectory, min_poses=min_poses)
        return make_data(traj, self.noise, model_orientation=self.has_orientation)

    def _q_and_e(self, data: Data) -> tuple[FloatArray, FloatArray]:
        """Configurations (N,) and normalised squared residuals (N,) of the poses."""
        q = self._configurations(data)
        return q, self._residual_e(data, q)

    def _evaluate(
        self, data: Data, *, gamma: float | None = None, warm: bool = False
    ) -> Evaluation:
        """Per-pose results on ``data``; ``warm``: EM for the outlier ratio starts from
        this model's ``outlier_ratio`` (the online estimator's cheap re-evaluations)."""
        q, e = self._q_and_e(data)
        return self._evaluation(q, e, data.dim, gamma=gamma, warm=warm)

    def _evaluation(
        self,
        q: FloatArray,
        e: FloatArray,
        dim: int,
        *,
        gamma: float | None = None,
        warm: bool = False,
    ) -> Evaluation:
        """The evaluation from per-pose configurations and normalised squared residuals."""
        sigma_q = self._sigma_q(dim)
        dof = dim if sigma_q is None else dim - 1
        inliers = e <= chi2_bound(dof)
        corr: FloatArray | float = 0.0
        extra = 0
        if sigma_q is not None:
            corr, extra = latent_prior(q, inliers, sigma_q)
        start = self.outlier_ratio if warm else None
        ll, g, w = mixture(e, corr, self.noise, dim, gamma=gamma, start=start)
        return Evaluation(ll, g, w, q, e, inliers, extra)

    def log_likelihood(self, trajectory: npt.ArrayLike) -> float:
        """Log-likelihood (natural log) of a trajectory under this model and its noise model.

        Parameters
        ----------
        trajectory : (N, 7) or (N, 3), metres (orientations ignored for (N, 3) data, for
            models fitted without orientation, and when ``noise.orientation`` is False).

        Returns
        -------
        float; the configurations are integrated out, the outlier ratio estimated by EM.
        """
        return self._evaluate(self._data(trajectory)).log_likelihood

    def configurations(self, trajectory: npt.ArrayLike) -> FloatArray:
        """Configurations (N,) of the poses of a trajectory (metres or radians)."""
        return self._configurations(self._data(trajectory))

    def inliers(self, trajectory: npt.ArrayLike) -> BoolArray:
        """(N,) bool: the poses inside the chi-square outlier bound of this model."""
        return self._evaluate(self._data(trajectory)).inliers

    def configuration_range(self, trajectory: npt.ArrayLike) -> tuple[float, float]:
        """(q_min, q_max) over the inlier poses of a trajectory."""
        ev = self._evaluate(self._data(trajectory))
        q = ev.q[ev.inliers] if ev.inliers.any() else ev.q
        return float(q.min()), float(q.max())

    def inverse(self, pose: Pose | npt.ArrayLike) -> float:
        """Signed configuration (metres or radians) of the model pose closest to ``pose``.

        ``pose`` may be a ``Pose``, a (7,) row or a (3,) position.
        """
        row = pose_row(pose)
        return float(
            self._configurations(
                make_data(row[None, :], self.noise, model_orientation=self.has_orientation)
            )[0]
        )

    def forward(self, q: float) -> Pose:
        """The grasp pose ``X_world_grasp`` at configuration ``q``."""
        if not math.isfinite(q):
            raise InvalidInputError(f"configuration q must be finite (got {q})")
        return Pose.from_array(self.forward_many(np.array([q]))[0])

    def sample(self, q_min: float, q_max: float, step: float) -> Trajectory:
        """Poses (N, 7) at ``q_min, q_min + step, ..., q_max`` (q_max always included)."""
        return self.forward_many(_check_step(float(q_min), float(q_max), float(step)))

    def tangent(self, q: float) -> FloatArray:
        """(6,) derivative of the grasp pose by ``q``: linear (3,) then angular (3,) velocity,
        world frame (metres or radians per unit of q)."""
        if not math.isfinite(q):
            raise InvalidInputError(f"configuration q must be finite (got {q})")
        return self._tangent(float(q))

    def _tangent(self, q: float) -> FloatArray:
        raise NotImplementedError

    @classmethod
    def _hypotheses(
        cls, data: Data, noise: NoiseModel, rng: np.random.Generator, **kw: Any
    ) -> Iterator[Self]:
        raise NotImplementedError

    def _refine(self, data: Data, weights: FloatArray, **kw: Any) -> Self:
        raise NotImplementedError

    def _canonical(
        self,
        data: Data,
        inliers: BoolArray,
        q: FloatArray | None = None,
        gamma: float | None = None,
    ) -> Self:
        """The same model with q = 0 at the first inlier and q growing along the motion
        (``q``: the configurations of ``data`` when already known; ``gamma``: a new
        ``outlier_ratio``)."""
        return self if gamma is None else self._with_gamma(gamma)  # type: ignore[return-value]

    @classmethod
    def _fit_data(
        cls,
        data: Data,
        *,
        noise: NoiseModel,
        rng: np.random.Generator,
        warm: Self | None = None,
        rounds: int = REFINE_ROUNDS,
        mlesac: bool = True,
        **kw: Any,
    ) -> Self:
        """MLESAC over minimal samples, then EM + ML refinement."""
        best: Self | None = warm
        if mlesac or warm is None:
            sub = data.subset(_subsample(data.n, SCORE_SUBSAMPLE))
            best_ll = -math.inf
            if warm is not None:
                best_ll = warm._evaluate(sub).log_likelihood
            for hyp in cls._hypotheses(sub, noise, rng, **kw):
                ll = hyp._evaluate(sub, gamma=None).log_likelihood
                if ll > best_ll:
                    best, best_ll = hyp, ll
        if best is None:
            best = next(iter(cls._hypotheses(data, noise, rng, **kw)))
        # Refine the best hypothesis and, when it differs, the warm start too: a refined
        # warm start always beats a raw hypothesis, so comparing raw scores alone would
        # never let a better basin take over.
        starts = [best] if warm is None or best is warm else [best, warm]
        model, ev = starts[0], starts[0]._evaluate(data)
        first = True
        for start in starts:
            m, m_ev = start, start._evaluate(data)
            for _ in range(rounds):
                cand = m._refine(data, m_ev.weights, **kw)
                cand_ev = cand._evaluate(data)
                if cand_ev.log_likelihood + 1e-9 < m_ev.log_likelihood:
                    break
                m, m_ev = cand, cand_ev
            if first or m_ev.log_likelihood > ev.log_likelihood:
                model, ev, first = m, m_ev, False
        model = model._canonical(data, ev.inliers)
        ev = model._evaluate(data)
        return model._with_gamma(ev.gamma)

    def _with_gamma(self, gamma: float) -> Self:
        raise NotImplementedError


def _model_data(
    trajectory: npt.ArrayLike, noise: NoiseModel, min_poses: int, kind: str
) -> tuple[Data, bool]:
    traj = validate_trajectory(trajectory, min_poses=min_poses, name=f"{kind} fit trajectory")
    data = make_data(traj, noise)
    return data, data.quaternions is not None


# ============================================================================ rigid


@dataclass(frozen=True, slots=True, eq=False)
class RigidModel(_ModelBase):
    """A pose that does not move: ``forward(q)`` is the same pose for every ``q``.

    Attributes
    ----------
    position : (3,) float64, metres, world frame.
    quaternion : (4,) float64, x y z w, grasp orientation in the world frame.
    noise : the noise model used for fitting and the likelihood.
    outlier_ratio : float in [0, 0.5], the fitted mixture ratio.
    has_orientation : bool, False when fitted on positions only.
    """

    kind: ClassVar[Kind] = "rigid"
    min_poses: ClassVar[int] = 1

    position: FloatArray
    quaternion: FloatArray = field(default_factory=IDENTITY.copy)
    noise: NoiseModel = field(default_factory=NoiseModel)
    outlier_ratio: float = 0.0
    has_orientation: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", readonly(self.position, (3,), name="position"))
        object.__setattr__(self, "quaternion", _quat(self.quaternion, "quaternion"))

    @property
    def n_parameters(self) -> int:
        """Free parameters: 6 (3 with positions only)."""
        return 6 if self.has_orientation else 3

    def parameters(self) -> dict[str, Any]:
        """JSON-ready parameters: ``position`` (m), ``quaternion`` (x y z w)."""
        return {"position": self.position.tolist(), "quaternion": self.quaternion.tolist()}

    def _configurations(self, data: Data) -> FloatArray:
        return np.zeros(data.n)

    def _residual_e(self, data: Data, q: FloatArray) -> FloatArray:
        e = np.sum((data.positions - self.position) ** 2, axis=1) / self.noise.sigma_position_m**2
        if data.quaternions is not None:
            e = (
                e
                + (qangle(data.quaternions, self.quaternion) / self.noise.sigma_orientation_rad)
                ** 2
            )
        return np.asarray(e, dtype=np.float64)

    def _sigma_q(self, dim: int) -> float | None:
        return None

    def forward_many(self, q: npt.ArrayLike) -> Trajectory:
        n = len(np.atleast_1d(np.asarray(q)))
        return np.tile(np.concatenate([self.position, self.quaternion]), (n, 1))

    def _tangent(self, q: float) -> FloatArray:
        return np.zeros(6)

    @classmethod
    def fit(
        cls,
        trajectory: npt.ArrayLike,
        *,
        noise: NoiseModel | None = None,
        rng: np.random.Generator,
    ) -> RigidModel:
        """Fit by MLESAC over single poses, then the weighted ML mean (position and chordal
        quaternion mean).

        Parameters
        ----------
        trajectory : (N, 7) or (N, 3), metres; N >= 1. Never modified.
        noise : observation noise (default ``NoiseModel()``).
        rng : the seeded generator that draws the minimal samples.

        Raises
        ------
        InvalidInputError, DegenerateDataError
        """
        noise = noise or NoiseModel()
        data, ori = _model_data(trajectory, noise, cls.min_poses, cls.kind)
        return cls._fit_data(data, noise=noise, rng=rng, has_orientation=ori)

    @classmethod
    def _hypotheses(
        cls, data: Data, noise: NoiseModel, rng: np.random.Generator, **kw: Any
    ) -> Iterator[RigidModel]:
        ori = data.quaternions is not None
        yield cls(
            np.median(data.positions, axis=0),
            qmean(data.quaternions) if data.quaternions is not None else IDENTITY,
            noise,
            0.0,
            ori,
        )
        count = max(1, round(30 * float(kw.get("hyp_scale", 1.0))))
        for i in rng.integers(0, data.n, size=min(count, data.n)):
            quat = data.quaternions[i] if data.quaternions is not None else IDENTITY
            yield cls(data.positions[i], quat, noise, 0.0, ori)

    def _refine(self, data: Data, weights: FloatArray, **kw: Any) -> RigidModel:
        w = weights / max(float(weights.sum()), 1e-300)
        pos = w @ data.positions
        quat = qmean(data.quaternions, weights) if data.quaternions is not None else self.quaternion
        return RigidModel(pos, quat, self.noise, self.outlier_ratio, self.has_orientation)

    def _with_gamma(self, gamma: float) -> RigidModel:
        return RigidModel(self.position, self.quaternion, self.noise, gamma, self.has_orientation)

    def pose(self) -> Pose:
        """The one pose of this model."""
        return Pose(self.position, self.quaternion)


# ============================================================================ prismatic


@dataclass(frozen=True, slots=True, eq=False)
class PrismaticModel(_ModelBase):
    """A grasp that slides along a line with constant orientation (a drawer).

    ``forward(q) = Pose(origin + q * direction, rotation)``.

    Attributes
    ----------
    origin : (3,) float64, metres, world frame; the pose at q = 0.
    direction : (3,) float64, unit vector, world frame; q grows along it (opening).
    rotation : (4,) float64, x y z w, the constant grasp orientation in the world frame.
    noise, outlier_ratio, has_orientation : as in ``RigidModel``.
    """

    kind: ClassVar[Kind] = "prismatic"
    min_poses: ClassVar[int] = 2

    origin: FloatArray
    direction: FloatArray
    rotation: FloatArray = field(default_factory=IDENTITY.copy)
    noise: NoiseModel = field(default_factory=NoiseModel)
    outlier_ratio: float = 0.0
    has_orientation: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", readonly(self.origin, (3,), name="origin"))
        object.__setattr__(self, "direction", _unit(self.direction, "direction"))
        object.__setattr__(self, "rotation", _quat(self.rotation, "rotation"))

    @property
    def n_parameters(self) -> int:
        """Free parameters: a line (4) plus the orientation (3)."""
        return 7 if self.has_orientation else 4

    def parameters(self) -> dict[str, Any]:
        """JSON-ready parameters: ``origin`` (m), ``direction`` (unit), ``rotation`` (xyzw)."""
        return {
            "origin": self.origin.tolist(),
            "direction": self.direction.tolist(),
            "rotation": self.rotation.tolist(),
        }

    def _configurations(self, data: Data) -> FloatArray:
        return np.asarray((data.positions - self.origin) @ self.direction, dtype=np.float64)

    def _residual_e(self, data: Data, q: FloatArray) -> FloatArray:
        d = data.positions - self.origin - q[:, None] * self.direction
        e = np.sum(d * d, axis=1) / self.noise.sigma_position_m**2
        if data.quaternions is not None:
            e = (
                e
                + (qangle(data.quaternions, self.rotation) / self.noise.sigma_orientation_rad) ** 2
            )
        return np.asarray(e, dtype=np.float64)

    def _sigma_q(self, dim: int) -> float | None:
        return self.noise.sigma_position_m

    def forward_many(self, q: npt.ArrayLike) -> Trajectory:
        qa = np.atleast_1d(np.asarray(q, dtype=np.float64))
        pos = self.origin + qa[:, None] * self.direction
        return np.concatenate([pos, np.tile(self.rotation, (len(qa), 1))], axis=1)

    def _tangent(self, q: float) -> FloatArray:
        return np.concatenate([self.direction, np.zeros(3)])

    @classmethod
    def fit(
        cls,
        trajectory: npt.ArrayLike,
        *,
        noise: NoiseModel | None = None,
        rng: np.random.Generator,
    ) -> PrismaticModel:
        """Fit by MLESAC over pairs of poses, then weighted ML refinement.

        The ML line under isotropic noise is the weighted principal axis and the ML
        orientation the weighted chordal mean (both closed-form, so no iterative solver is
        needed); EM alternates them with the inlier weights.

        Parameters
        ----------
        trajectory : (N, 7) or (N, 3), metres; N >= 2. Never modified.
        noise, rng : as in ``RigidModel.fit``.
        """
        noise = noise or NoiseModel()
        data, ori = _model_data(trajectory, noise, cls.min_poses, cls.kind)
        return cls._fit_data(data, noise=noise, rng=rng, has_orientation=ori)

    @classmethod
    def _hypotheses(
        cls, data: Data, noise: NoiseModel, rng: np.random.Generator, **kw: Any
    ) -> Iterator[PrismaticModel]:
        ori = data.quaternions is not None
        mean_q = qmean(data.quaternions) if data.quaternions is not None else IDENTITY
        pos = data.positions
        centred = pos - pos.mean(axis=0)
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        yield cls(pos.mean(axis=0), vt[0], mean_q, noise, 0.0, ori)
        count = max(1, round(60 * float(kw.get("hyp_scale", 1.0))))
        for i, j in _spread_samples(pos, 2, count, noise, rng):
            d = pos[j] - pos[i]
            if np.linalg.norm(d) < 1e-9:
                continue
            quat = data.quaternions[i] if data.quaternions is not None else IDENTITY
            yield cls(pos[i], d, quat, noise, 0.0, ori)

    def _refine(self, data: Data, weights: FloatArray, **kw: Any) -> PrismaticModel:
        w = weights / max(float(weights.sum()), 1e-300)
        mean = w @ data.positions
        centred = data.positions - mean
        cov = (centred * w[:, None]).T @ centred
        vals, vecs = np.linalg.eigh(cov)
        d = vecs[:, int(np.argmax(vals))]
        if np.dot(d, self.direction) < 0:
            d = -d
        rot = qmean(data.quaternions, weights) if data.quaternions is not None else self.rotation
        return PrismaticModel(mean, d, rot, self.noise, self.outlier_ratio, self.has_orientation)

    def _canonical(
        self,
        data: Data,
        inliers: BoolArray,
        q: FloatArray | None = None,
        gamma: float | None = None,
    ) -> PrismaticModel:
        idx = _inlier_index(inliers)
        q = self._configurations(data) if q is None else q
        d = self.direction if q[idx[-1]] >= q[idx[0]] else -self.direction
        origin = self.origin + q[idx[0]] * self.direction
        ratio = self.outlier_ratio if gamma is None else gamma
        return PrismaticModel(origin, d, self.rotation, self.noise, ratio, self.has_orientation)

    def _with_gamma(self, gamma: float) -> PrismaticModel:
        return PrismaticModel(
            self.origin, self.direction, self.rotation, self.noise, gamma, self.has_orientation
        )


# ============================================================================ revolute


def _circle_through(
    p1: FloatArray, p2: FloatArray, p3: FloatArray
) -> tuple[FloatArray, FloatArray, float] | None:
    a = p1 - p3
    b = p2 - p3
    axb = np.cross(a, b)
    n2 = float(np.dot(axb, axb))
    if n2 < 1e-18:
        return None
    centre = p3 + np.cross(np.dot(a, a) * b - np.dot(b, b) * a, axb) / (2.0 * n2)
    return centre, axb / math.sqrt(n2), float(np.linalg.norm(p1 - centre))


def _damped_gauss_newton_step(
    residuals: Callable[[FloatArray], FloatArray], p0: FloatArray
) -> FloatArray:
    """One Levenberg-Marquardt step from ``p0`` (forward-difference Jacobian).

    ``residuals`` maps a batch of parameter vectors (K, P) to residuals (K, M), so the
    Jacobian's P + 1 evaluations and the four damping trials are two vectorised calls.
    The step is the least-damped trial that lowers the cost (``p0`` if none does).
    """
    n_par = len(p0)
    h = 1e-6 * np.maximum(1.0, np.abs(p0))
    res = residuals(np.vstack([p0, p0 + np.diag(h)]))
    r0 = res[0]
    cost = float(r0 @ r0)
    jac = ((res[1:] - r0) / h[:, None]).T
    a = jac.T @ jac
    g = jac.T @ r0
    damping = 1e-3 * 10.0 ** np.arange(4)
    lhs = a[None] + damping[:, None, None] * np.diag(np.diag(a))[None] + 1e-12 * np.eye(n_par)
    try:
        dp = -np.linalg.solve(lhs, np.broadcast_to(g[:, None], (len(damping), n_par, 1)))[..., 0]
    except np.linalg.LinAlgError:
        return p0
    trials = p0 + dp
    r1 = residuals(trials)
    better = np.flatnonzero(np.einsum("km,km->k", r1, r1) < cost)
    return trials[better[0]] if len(better) else p0


def _rev_eval(  # noqa: PLR0917
    c: FloatArray,
    rc: FloatArray,
    r: float | FloatArray,
    roff: FloatArray,
    data: Data,
    noise: NoiseModel,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Configurations (N,), position residuals (N, 3) and rotation residuals (N, 3) or empty.

    A batch of K models (``c`` (K, 3), ``rc`` (K, 4), ``r`` (K,), ``roff`` (K, 4)) gives
    (K, N), (K, N, 3) and (K, N, 3) (the online estimator's Jacobian in one call).
    """
    x = qrotate(rc, np.array([1.0, 0.0, 0.0]))
    y = qrotate(rc, np.array([0.0, 1.0, 0.0]))
    pos = data.positions
    if c.ndim == 1:
        v = pos - c
        vx = v @ x
        vy = v @ y
    else:
        v = pos - c[:, None, :]
        vx = np.einsum("kni,ki->kn", v, x)
        vy = np.einsum("kni,ki->kn", v, y)
    q = np.arctan2(vy, vx)
    quats = data.quaternions
    if quats is not None:
        m = qmul(qmul(qconj(rc)[..., None, :], quats), qconj(roff)[..., None, :])
        q_rot = twist_about_z(m)
        rho2 = vx * vx + vy * vy
        info_pos = rho2 / noise.sigma_position_m**2
        info_rot = 1.0 / noise.sigma_orientation_rad**2
        q = q + wrap_angle(q_rot - q) * (info_rot / (info_pos + info_rot))
        q = wrap_angle(q)
    cq = np.cos(q)
    sq = np.sin(q)
    radial = cq[..., None] * x[..., None, :] + sq[..., None] * y[..., None, :]
    pos_model = c[..., None, :] + np.asarray(r)[..., None, None] * radial
    res_p = pos - pos_model
    if quats is None:
        return q, res_p, np.zeros((*q.shape, 0))
    model_q = qmul(qmul(rc[..., None, :], qz(q)), roff[..., None, :])
    res_r = qlog(qmul(qconj(model_q), quats))
    return q, res_p, res_r


@dataclass(frozen=True, slots=True, eq=False)
class RevoluteModel(_ModelBase):
    """A grasp turning about a fixed axis (a door).

    The centre frame C has its origin at ``axis_point``, z along ``axis_direction`` and x
    along ``reference_direction``; ``X_world_grasp(q) = X_world_C @ Rz(q) @ X_radial_grasp``
    with ``X_radial_grasp = Pose((radius, 0, 0), rotation_offset)``.

    Attributes
    ----------
    axis_point : (3,) float64, metres, world frame; the centre of the grasp's circle.
    axis_direction : (3,) float64, unit; q grows counter-clockwise about it (opening).
    radius : float, metres; distance of the grasp from the axis.
    reference_direction : (3,) float64, unit, perpendicular to the axis; direction from the
        axis to the grasp at q = 0 (re-orthogonalised on creation).
    rotation_offset : (4,) float64, x y z w; grasp orientation in the radial frame.
    noise, outlier_ratio, has_orientation : as in ``RigidModel``.
    """

    kind: ClassVar[Kind] = "revolute"
    min_poses: ClassVar[int] = 3

    axis_point: FloatArray
    axis_direction: FloatArray
    radius: float
    reference_direction: FloatArray | None = None
    rotation_offset: FloatArray = field(default_factory=IDENTITY.copy)
    noise: NoiseModel = field(default_factory=NoiseModel)
    outlier_ratio: float = 0.0
    has_orientation: bool = True
    centre_rotation: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis_point", readonly(self.axis_point, (3,), name="axis_point"))
        z = _unit(self.axis_direction, "axis_direction")
        object.__setattr__(self, "axis_direction", z)
        r = float(self.radius)
        if not math.isfinite(r) or r < 0:
            raise InvalidInputError(f"radius must be finite and >= 0 metres (got {self.radius})")
        object.__setattr__(self, "radius", r)
        hint = (
            None
            if self.reference_direction is None
            else readonly(self.reference_direction, (3,), name="reference_direction")
        )
        rc = frame_from_z(z, hint)
        object.__setattr__(self, "centre_rotation", readonly(rc, (4,)))
        object.__setattr__(
            self, "reference_direction", readonly(qrotate(rc, np.array([1.0, 0.0, 0.0])), (3,))
        )
        object.__setattr__(self, "rotation_offset", _quat(self.rotation_offset, "rotation_offset"))

    @property
    def n_parameters(self) -> int:
        """Free parameters: the circle (centre 3, axis 2, radius 1) and the grasp rotation (3)."""
        return 9 if self.has_orientation else 6

    def centre(self) -> Pose:
        """``X_world_centre``: origin on the axis, z along it, x to the grasp at q = 0."""
        return Pose(self.axis_point, self.centre_rotation)

    def parameters(self) -> dict[str, Any]:
        """JSON-ready parameters: ``axis_point`` (m), ``axis_direction`` (unit), ``radius``
        (m), ``reference_direction`` (unit), ``rotation_offset`` (x y z w)."""
        assert self.reference_direction is not None  # set in __post_init__
        return {
            "axis_point": self.axis_point.tolist(),
            "axis_direction": self.axis_direction.tolist(),
            "radius": self.radius,
            "reference_direction": self.reference_direction.tolist(),
            "rotation_offset": self.rotation_offset.tolist(),
        }

    def _rev(self, data: Data) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _rev_eval(
            self.axis_point,
            self.centre_rotation,
            self.radius,
            self.rotation_offset,
            data,
            self.noise,
        )

    def _configurations(self, data: Data) -> FloatArray:
        return self._rev(data)[0]

    def _residual_e(self, data: Data, q: FloatArray) -> FloatArray:
        return self._q_and_e(data)[1]

    def _q_and_e(self, data: Data) -> tuple[FloatArray, FloatArray]:
        # One pass computes q and residuals together (the base class would do it twice).
        q, res_p, res_r = self._rev(data)
        e = np.sum(res_p**2, axis=-1) / self.noise.sigma_position_m**2
        if res_r.shape[-1]:
            e = e + np.sum(res_r**2, axis=-1) / self.noise.sigma_orientation_rad**2
        return q, np.asarray(e, dtype=np.float64)

    def _sigma_q(self, dim: int) -> float:
        info = self.radius**2 / self.noise.sigma_position_m**2
        if dim == 6:
            info += 1.0 / self.noise.sigma_orientation_rad**2
        return 1.0 / math.sqrt(max(info, 1e-12))

    def forward_many(self, q: npt.ArrayLike) -> Trajectory:
        qa = np.atleast_1d(np.asarray(q, dtype=np.float64))
        rc = self.centre_rotation
        x = qrotate(rc, np.array([1.0, 0.0, 0.0]))
        y = qrotate(rc, np.array([0.0, 1.0, 0.0]))
        pos = self.axis_point + self.radius * (np.cos(qa)[:, None] * x + np.sin(qa)[:, None] * y)
        quat = qmul(qmul(rc, qz(qa)), self.rotation_offset)
        return np.concatenate([pos, quat], axis=1)

    def _tangent(self, q: float) -> FloatArray:
        rc = self.centre_rotation
        x = qrotate(rc, np.array([1.0, 0.0, 0.0]))
        y = qrotate(rc, np.array([0.0, 1.0, 0.0]))
        lin = self.radius * (-math.sin(q) * x + math.cos(q) * y)
        return np.concatenate([lin, self.axis_direction])

    @classmethod
    def fit(
        cls,
        trajectory: npt.ArrayLike,
        *,
        noise: NoiseModel | None = None,
        rng: np.random.Generator,
        max_radius_m: float = MAX_RADIUS_M,
    ) -> RevoluteModel:
        """Fit by MLESAC over minimal samples, then EM + ``scipy.optimize.least_squares``.

        Minimal samples: circles through three positions and, with orientations, the axis
        of the relative rotation of two poses; plus the widest allowed circle tangent to the
        principal line (the hypothesis a nearly straight track needs).

        Parameters
        ----------
        trajectory : (N, 7) or (N, 3), metres; N >= 3. Never modified.
        noise, rng : as in ``RigidModel.fit``.
        max_radius_m : float, metres; the radius is bounded to (0, max_radius_m].
        """
        noise = noise or NoiseModel()
        if not (math.isfinite(max_radius_m) and max_radius_m > 0):
            raise InvalidInputError(f"max_radius_m must be > 0 (got {max_radius_m})")
        data, ori = _model_data(trajectory, noise, cls.min_poses, cls.kind)
        return cls._fit_data(
            data, noise=noise, rng=rng, has_orientation=ori, max_radius_m=max_radius_m
        )

    @classmethod
    def _from_circle(  # noqa: PLR0917
        cls,
        centre: FloatArray,
        axis: FloatArray,
        radius: float,
        data: Data,
        sample: IndexArray,
        noise: NoiseModel,
        ori: bool,
    ) -> RevoluteModel:
        ref = data.positions[sample[0]] - centre
        model = cls(centre, axis, radius, ref, IDENTITY, noise, 0.0, ori)
        if data.quaternions is None:
            return model
        sub = data.subset(sample)
        q = model._configurations(Data(sub.positions, None))
        assert sub.quaternions is not None
        offsets = qmul(qconj(qmul(model.centre_rotation, qz(q))), sub.quaternions)
        return cls(centre, axis, radius, model.reference_direction, qmean(offsets), noise, 0.0, ori)

    @classmethod
    def _hypotheses(
        cls, data: Data, noise: NoiseModel, rng: np.random.Generator, **kw: Any
    ) -> Iterator[RevoluteModel]:
        r_max = float(kw.get("max_radius_m", MAX_RADIUS_M))
        ori = data.quaternions is not None
        pos = data.positions
        # The widest allowed circles tangent to the principal line, bending either way.
        mean = pos.mean(axis=0)
        _, _, vt = np.linalg.svd(pos - mean, full_matrices=False)
        d, side = vt[0], vt[1]
        order = np.argsort((pos - mean) @ d)
        ends = np.array([order[0], order[len(order) // 2], order[-1]])
        for s in (1.0, -1.0):
            centre = mean + s * r_max * side
            yield cls._from_circle(centre, np.cross(d, side), r_max, data, ends, noise, ori)
        scale = float(kw.get("hyp_scale", 1.0))
        for sample in _spread_samples(pos, 3, max(1, round(100 * scale)), noise, rng):
            circ = _circle_through(pos[sample[0]], pos[sample[1]], pos[sample[2]])
            if circ is None:
                continue
            centre, axis, radius = circ
            if radius > r_max:
                # Keep the plane and the bending side, shrink the curvature to the bound.
                mid = pos[sample].mean(axis=0)
                toward = centre - mid
                toward -= np.dot(toward, axis) * axis
                toward /= max(np.linalg.norm(toward), 1e-12)
                centre = pos[sample[1]] + r_max * toward
                radius = r_max
            yield cls._from_circle(centre, axis, radius, data, sample, noise, ori)
        if data.quaternions is None:
            return
        quats = data.quaternions
        for i, j in _spread_samples(pos, 2, max(1, round(50 * scale)), noise, rng):
            rel = qlog(qmul(quats[j], qconj(quats[i])))
            angle = float(np.linalg.norm(rel))
            if angle < 3.0 * noise.sigma_orientation_rad:
                continue
            axis = rel / angle
            rot = qexp(rel)
            mat = np.stack([qrotate(rot, e) for e in np.eye(3)], axis=-1)
            rhs = pos[j] - mat @ pos[i]
            centre = np.linalg.lstsq(np.eye(3) - mat, rhs, rcond=1e-6)[0]
            centre = centre + np.dot(pos[i] - centre, axis) * axis
            radius = float(np.linalg.norm(pos[i] - centre))
            if not (0.0 < radius <= r_max):
                continue
            yield cls._from_circle(centre, axis, radius, data, np.array([i, j]), noise, ori)

    def _refine(self, data: Data, weights: FloatArray, **kw: Any) -> RevoluteModel:
        r_max = float(kw.get("max_radius_m", MAX_RADIUS_M))
        max_nfev = int(kw.get("max_nfev", 25))
        keep = weights > 1e-3
        if keep.sum() < 3:
            return self
        sub = data.subset(np.flatnonzero(keep))
        sw = np.sqrt(weights[keep])[:, None]
        c0 = self.axis_point
        rc0 = self.centre_rotation
        x0 = qrotate(rc0, np.array([1.0, 0.0, 0.0]))
        y0 = qrotate(rc0, np.array([0.0, 1.0, 0.0]))
        z0 = self.axis_direction
        off0 = self.rotation_offset
        ori = sub.quaternions is not None
        sp = self.noise.sigma_position_m
        so = self.noise.sigma_orientation_rad

        def unpack(p: FloatArray) -> tuple[FloatArray, FloatArray, float | FloatArray, FloatArray]:
            # p is one parameter vector (P,) or a batch (K, P).
            c = c0 + p[..., 0:1] * x0 + p[..., 1:2] * y0 + p[..., 2:3] * z0
            tilt = np.zeros((*p.shape[:-1], 3))
            tilt[..., :2] = p[..., 3:5]
            rc = qmul(rc0, qexp(tilt))
            off = qmul(qexp(p[..., 6:9]), off0) if ori else np.broadcast_to(off0, rc.shape)
            # r = r_max * sigmoid(s): bounded radius, unconstrained parameter, so the
            # fast MINPACK Levenberg-Marquardt applies.
            s = np.clip(p[..., 5], -700.0, 700.0)
            r = r_max / (1.0 + (math.exp(-float(s)) if p.ndim == 1 else np.exp(-s)))
            return c, rc, r, off

        def residuals(p: FloatArray) -> FloatArray:
            c, rc, r, off = unpack(p)
            _, res_p, res_r = _rev_eval(c, rc, r, off, sub, self.noise)
            parts = [(res_p / sp) * sw]
            if ori:
                parts.append((res_r / so) * sw)
            return np.concatenate(parts, axis=-1).reshape(*p.shape[:-1], -1)

        frac = min(max(self.radius / r_max, 1e-4), 0.999)
        n_par = 9 if ori else 6
        p0 = np.zeros(n_par)
        p0[5] = math.log(frac / (1.0 - frac))
        if kw.get("one_step"):
            # The online estimator's per-cycle warm refinement: one damped Gauss-Newton
            # step, without scipy's per-call set-up cost (about a millisecond).
            x = _damped_gauss_newton_step(residuals, p0)
        else:
            try:
                x = least_squares(residuals, p0, method="lm", x_scale="jac", max_nfev=max_nfev).x
            except (ValueError, np.linalg.LinAlgError):
                return self
        c, rc, r, off = unpack(x)
        z = qrotate(rc, np.array([0.0, 0.0, 1.0]))
        ref = qrotate(rc, np.array([1.0, 0.0, 0.0]))
        return RevoluteModel(
            c, z, float(r), ref, off, self.noise, self.outlier_ratio, self.has_orientation
        )

    def _canonical(
        self,
        data: Data,
        inliers: BoolArray,
        q: FloatArray | None = None,
        gamma: float | None = None,
    ) -> RevoluteModel:
        idx = _inlier_index(inliers)
        q = np.unwrap((self._configurations(data) if q is None else q)[idx])
        rc = self.centre_rotation
        off = self.rotation_offset
        # Zero at the first inlier: rotate the centre frame about its z by q[0].
        rc = qmul(rc, qz(np.array([q[0]]))[0])
        q = q - q[0]
        if q[-1] < 0:
            # Flip the axis (x stays, y and z flip): q -> -q, offset -> Rx(pi) offset.
            rx = np.array([1.0, 0.0, 0.0, 0.0])
            rc = qmul(rc, rx)
            off = qmul(rx, off)
        z = qrotate(rc, np.array([0.0, 0.0, 1.0]))
        ref = qrotate(rc, np.array([1.0, 0.0, 0.0]))
        return RevoluteModel(
            self.axis_point,
            z,
            self.radius,
            ref,
            off,
            self.noise,
            self.outlier_ratio if gamma is None else gamma,
            self.has_orientation,
        )

    def _with_gamma(self, gamma: float) -> RevoluteModel:
        return RevoluteModel(
            self.axis_point,
            self.axis_direction,
            self.radius,
            self.reference_direction,
            self.rotation_offset,
            self.noise,
            gamma,
            self.has_orientation,
        )


ArticulationModel = RigidModel | PrismaticModel | RevoluteModel
MODEL_CLASSES: dict[str, type[RigidModel] | type[PrismaticModel] | type[RevoluteModel]] = {
    "rigid": RigidModel,
    "prismatic": PrismaticModel,
    "revolute": RevoluteModel,
}
