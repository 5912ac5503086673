"""The image and sampling helpers are exact replacements of the slower calls they stand for."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from articulation.errors import InvalidInputError
from mapping._image import (
    box_max,
    box_min,
    canny,
    canny_colour,
    fit_line_ransac,
    sample_pairs,
    to_gray,
)
from mapping._planes import polygon_contains


@pytest.mark.parametrize("n", [3, 4, 7, 50, 999, 4211, 70_000])
@pytest.mark.parametrize("count", [1, 7, 100])
def test_sample_pairs_are_rng_choice_one_by_one(n: int, count: int) -> None:
    for seed in range(5):
        one, many = np.random.default_rng(seed), np.random.default_rng(seed)
        one.random(seed % 3)  # an odd number of 32-bit words drawn before, sometimes
        many.random(seed % 3)
        expected = np.array([one.choice(n, 2, replace=False) for _ in range(count)])
        np.testing.assert_array_equal(sample_pairs(many, n, count), expected)
        assert one.random() == many.random()  # the generator is left in the same state


def test_sample_pairs_falls_back_when_a_word_would_be_rejected() -> None:
    # with n near 2**31, about half the words are rejected by Lemire's method
    one, many = np.random.default_rng(3), np.random.default_rng(3)
    expected = np.array([one.choice(2**31 + 5, 2, replace=False) for _ in range(20)])
    np.testing.assert_array_equal(sample_pairs(many, 2**31 + 5, 20), expected)
    assert one.random() == many.random()


def test_sample_pairs_rejects_too_few_items() -> None:
    with pytest.raises(InvalidInputError, match="3 <= n"):
        sample_pairs(np.random.default_rng(0), 2, 5)


def test_ransac_line_with_batched_samples_finds_the_line(rng: np.random.Generator) -> None:
    t = rng.uniform(-0.2, 0.2, 300)
    pts = np.column_stack([t, 0.3 * t + rng.normal(0, 0.002, 300)])
    pts[:40] = rng.uniform(-0.2, 0.2, (40, 2))  # outliers
    _, direction, inliers = fit_line_ransac(pts, tolerance=0.006, rng=np.random.default_rng(1))
    assert abs(direction[1] / direction[0] - 0.3) < 0.02
    assert np.count_nonzero(inliers[40:]) >= 250


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 30),
    w=st.integers(1, 30),
    radius=st.integers(0, 3),
    fill=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_box_filters_match_scipy(h: int, w: int, radius: int, fill: float, seed: int) -> None:
    mask = np.random.default_rng(seed).random((h, w)) < fill
    size = 2 * radius + 1
    as_u8 = mask.astype(np.uint8)
    dilated = ndimage.maximum_filter(as_u8, size=size, mode="constant", cval=0).astype(bool)
    eroded = ndimage.minimum_filter(as_u8, size=size, mode="constant", cval=0).astype(bool)
    np.testing.assert_array_equal(box_max(mask, radius), dilated)
    np.testing.assert_array_equal(box_min(mask, radius), eroded)


def test_polygon_contains_gives_the_same_answer_from_its_cache(rng: np.random.Generator) -> None:
    angles = np.sort(rng.uniform(0, 2 * np.pi, 24))
    poly = np.column_stack([0.4 * np.cos(angles), 0.3 * np.sin(angles)])
    pts = rng.uniform(-0.5, 0.5, (5000, 2))
    for margin in (0.0, 0.015, -0.04):
        first = polygon_contains(poly, pts, margin_m=margin)
        again = polygon_contains(poly.copy(), pts, margin_m=margin)  # a cache hit
        np.testing.assert_array_equal(first, again)
        # the per-edge test alone (too few points for the inner box)
        for chunk in np.array_split(np.arange(len(pts)), 40):
            np.testing.assert_array_equal(
                polygon_contains(poly, pts[chunk], margin_m=margin), first[chunk]
            )


def test_colour_edges_see_a_step_of_equal_luma(rng: np.random.Generator) -> None:
    # a beige front in shade beside a grey-blue panel: the same luma, the blue channel steps
    img = np.zeros((60, 80, 3))
    img[:30] = (120.0, 106.0, 90.0)
    img[30:] = (100.0, 110.0, 126.0)
    img += rng.normal(0.0, 0.5, img.shape)
    rgb = np.clip(img, 0, 255).astype(np.uint8)
    luma = to_gray(rgb)
    assert abs(float(luma[:30].mean() - luma[30:].mean())) < 1.0
    assert not canny(luma, low=4.0, high=10.0)[25:35].any()
    edges = canny_colour(rgb, low=4.0, high=10.0)
    assert edges[29:31, 5:75].any(axis=0).all()  # the whole step, on its two rows
    assert not edges[:25].any() and not edges[36:].any()
    # a grey image gives the grey image's edges
    grey = np.repeat(rgb[..., :1], 3, axis=2)
    np.testing.assert_array_equal(
        canny_colour(grey, low=4.0, high=10.0),
        canny(grey[..., 0].astype(float), low=4.0, high=10.0),
    )
