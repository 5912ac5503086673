"""Replaying a learning trajectory into a recording: observed vs model, posterior."""

from __future__ import annotations

from typing import Any

import numpy as np

from articulation import FloatArray, OnlineEstimator

__all__ = ["replay_learning"]


def replay_learning(
    recorder: Any,
    object_iri: str,
    trajectory: FloatArray,
    *,
    t0_s: float = 0.0,
    dt_s: float = 0.01,
    every: int = 5,
    seed: int = 0,
) -> int:
    """Log how the articulation estimate grew along an observed gripper trajectory.

    The online estimator is fed the trajectory pose by pose; every ``every`` poses the
    observed positions so far, the current best model sampled over its range and the
    posterior over models are logged at ``t0_s + i * dt_s`` on the ``sim_time`` time line
    (``dt_s``: the control cycle, seconds).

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
    if traj.shape[1] == 3:
        traj = np.hstack([traj, np.tile([0.0, 0.0, 0.0, 1.0], (len(traj), 1))])
    est = OnlineEstimator(rng=np.random.default_rng(seed))
    logged = 0
    for i, pose in enumerate(traj):
        state = est.update(pose)
        if i % every and i != len(traj) - 1:
            continue
        model_points = None
        if state.model is not None:
            lo, hi = state.q_range
            if hi > lo:
                model_points = np.asarray(state.model.forward_many(np.linspace(lo, hi, 24)))[:, :3]
        recorder.set_time(t0_s + i * dt_s)
        recorder.log_learning(
            object_iri, traj[: i + 1, :3], model_points=model_points, posterior=state.posterior
        )
        logged += 1
    return logged
