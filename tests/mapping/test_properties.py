"""Property tests of the geometric helpers (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from articulation import Pose
from mapping import DoorFeatures, door_similarity, pixel_to_point
from tests.mapping.synthetic import K
from tests.strategies import poses

features = st.builds(
    DoorFeatures,
    st.floats(0.1, 2.5),
    st.floats(0.1, 1.5),
    st.floats(0.05, 2.0),
    st.floats(-0.8, 0.8),
    st.floats(-1.2, 1.2),
)


@given(a=features, b=features)
def test_similarity_is_symmetric_and_bounded(a: DoorFeatures, b: DoorFeatures) -> None:
    s = door_similarity(a, b)
    assert s == door_similarity(b, a)
    assert 0.01 - 1e-12 <= s <= 0.25 + 1e-12
    assert door_similarity(a, a) >= s


@settings(max_examples=50, deadline=None)  # timing varies on a loaded machine
@given(
    X_world_camera=poses(),
    u=st.floats(0, 639),
    v=st.floats(0, 479),
    z=st.floats(0.5, 4.0),
)
def test_pixel_to_point_inverts_the_projection(
    X_world_camera: Pose, u: float, v: float, z: float
) -> None:
    depth = np.full((480, 640), np.float32(z))
    p = pixel_to_point(u, v, depth, K, X_world_camera)
    cam = X_world_camera.inverse().transform_points(p[None])[0]
    assert cam[2] > 0
    np.testing.assert_allclose(
        [K[0, 0] * cam[0] / cam[2] + K[0, 2], K[1, 1] * cam[1] / cam[2] + K[1, 2]],
        [u, v],
        atol=1e-6,
    )
