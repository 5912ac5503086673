"""Synthetic noisy trajectories for the articulation tests."""

from __future__ import annotations

import numpy as np

from articulation import PrismaticModel, RevoluteModel, RigidModel
from articulation._quat import qexp, qmul

SIGMA_P = 0.005
SIGMA_O = 0.035

DRAWER = PrismaticModel((0.8, 0.2, 0.6), (-1.0, 0.1, 0.0), (0.0, 0.0, 0.7071068, 0.7071068))
DOOR = RevoluteModel(
    (1.0, -0.3, 0.9), (0.0, 0.0, 1.0), 0.42, (0.0, 1.0, 0.0), (0.0, 0.0, 0.3826834, 0.9238795)
)
HANDLE = RigidModel((0.5, 0.5, 0.8), (0.1, 0.0, 0.0, 0.9949874))
MODELS = {"rigid": HANDLE, "prismatic": DRAWER, "revolute": DOOR}
#: The configuration range each model is opened over in the tests.
RANGES = {"rigid": (0.0, 0.0), "prismatic": (0.0, 0.4), "revolute": (0.0, 1.4)}


def noisy(
    traj: np.ndarray,
    rng: np.random.Generator,
    *,
    sigma_p: float = SIGMA_P,
    sigma_o: float = SIGMA_O,
    slips: float = 0.0,
) -> np.ndarray:
    """Gaussian noise on positions and orientations, and a fraction of gross outliers."""
    out = np.array(traj, dtype=np.float64)
    n = len(out)
    out[:, :3] += rng.normal(0.0, sigma_p, size=(n, 3))
    out[:, 3:] = qmul(out[:, 3:], qexp(rng.normal(0.0, sigma_o, size=(n, 3))))
    if slips:
        idx = rng.choice(n, size=round(slips * n), replace=False)
        d = rng.normal(size=(len(idx), 3))
        out[idx, :3] += 0.05 * d / np.linalg.norm(d, axis=1, keepdims=True)
        out[idx, 3:] = qmul(out[idx, 3:], qexp(rng.normal(0.0, 0.3, size=(len(idx), 3))))
    return out


def opening(kind: str, n: int, rng: np.random.Generator, **kw: float) -> np.ndarray:
    """A noisy opening of ``n`` poses of the test mechanism of ``kind``."""
    lo, hi = RANGES[kind]
    q = np.linspace(lo, hi, n)
    return noisy(MODELS[kind].forward_many(q), rng, **kw)
