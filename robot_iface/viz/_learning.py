"""Replaying a learning trajectory into a recording: observed vs model, posterior."""

from __future__ import annotations

from typing import Any

import numpy as np

from articulation import FloatArray, select_model
from articulation.errors import ArtimapError

__all__ = ["replay_learning"]


def replay_learning(
    recorder: Any,
    object_iri: str,
    trajectory: FloatArray,
    *,
    t0_s: float = 0.0,
    dt_s: float = 0.01,
    every: int = 5,
    fits: int = 4,
    seed: int = 0,
) -> int:
    """Log how the articulation estimate grew along an observed gripper trajectory.

    The observed positions so far are logged every ``every`` poses at ``t0_s + i * dt_s``
    on the ``sim_time`` time line (``dt_s``: the control cycle, seconds). At ``fits``
    evenly spaced prefixes (the last one is the whole trajectory) the models are fitted
    (``select_model``) and the best one, sampled over its range, and the posterior over
    models are logged too. A fit costs about a second, so callers run this off the robot's
    critical path.

    Parameters
    ----------
    trajectory : (N, 7) or (N, 3) float64, metres (and x y z w), world frame.

    Returns
    -------
    The number of steps logged.
    """
    traj = np.asarray(trajectory, dtype=float)
    if traj.ndim != 2 or traj.shape[0] == 0 or traj.shape[1] not in (3, 7):
        return 0
    n = len(traj)
    fit_at = (
        {max(3, round(n * k / max(1, fits))) - 1 for k in range(1, fits + 1)} if n >= 3 else set()
    )
    logged = 0
    for i in range(n):
        if i % every and i != n - 1 and i not in fit_at:
            continue
        model_points = None
        posterior = None
        if i in fit_at:
            try:
                sel = select_model(traj[: i + 1], rng=np.random.default_rng(seed))
            except ArtimapError:
                sel = None
            if sel is not None:
                posterior = sel.posterior
                lo, hi = sel.configuration_range
                if hi > lo:
                    model_points = np.asarray(sel.best.forward_many(np.linspace(lo, hi, 24)))[:, :3]
        recorder.set_time(t0_s + i * dt_s)
        recorder.log_learning(
            object_iri, traj[: i + 1, :3], model_points=model_points, posterior=posterior
        )
        logged += 1
    return logged
