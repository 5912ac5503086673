"""Hypothesis strategies shared by the tests: unit quaternions, poses, angles."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from articulation import Pose

angles = st.floats(-np.pi, np.pi, allow_nan=False)
coordinates = st.floats(-5.0, 5.0, allow_nan=False)


@st.composite
def unit_quaternions(draw: st.DrawFn) -> np.ndarray:
    """Uniform-ish unit quaternions x y z w (drawn on the 4-sphere, away from zero)."""
    v = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
    if np.linalg.norm(v) < 1e-3:
        v = np.array([0.0, 0.0, 0.0, 1.0])
    return v / np.linalg.norm(v)


@st.composite
def poses(draw: st.DrawFn) -> Pose:
    """Poses within a 5 m box with any orientation."""
    position = np.array([draw(coordinates) for _ in range(3)])
    return Pose(position, draw(unit_quaternions()))
