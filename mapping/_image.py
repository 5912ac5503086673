"""Small image-processing and 2-D fitting helpers (scipy.ndimage based).

Canny edges, an axis-restricted Hough search and a 2-D RANSAC line fit; kept here so the
detectors need no image library beyond scipy.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from articulation import FloatArray
from articulation.errors import InvalidInputError

BoolArray = npt.NDArray[np.bool_]


def to_gray(rgb: npt.NDArray[np.uint8]) -> FloatArray:
    """Luma (H, W) float64 in [0, 255] of an (H, W, 3) uint8 image (ITU-R BT.601)."""
    gray: FloatArray = np.asarray(rgb[..., :3], dtype=np.float64) @ np.array([0.299, 0.587, 0.114])
    return gray


def canny(
    gray: FloatArray,
    *,
    sigma: float = 1.0,
    low: float = 3.0,
    high: float = 8.0,
    mask: BoolArray | None = None,
) -> BoolArray:
    """Canny edges of a grey image.

    Parameters
    ----------
    gray : (H, W) float, grey levels (0..255).
    sigma : Gaussian smoothing, pixels.
    low, high : hysteresis thresholds on the gradient magnitude, grey levels per pixel.
    mask : (H, W) bool; edges are kept only inside it.

    Returns
    -------
    (H, W) bool edge map (one pixel wide after non-maximum suppression).
    """
    gx, gy = _gradient(np.asarray(gray, dtype=np.float64), sigma)
    return _non_max_hysteresis(gx, gy, low=low, high=high, mask=mask)


def canny_colour(
    rgb: npt.NDArray[np.uint8],
    *,
    sigma: float = 1.0,
    low: float = 3.0,
    high: float = 8.0,
    mask: BoolArray | None = None,
) -> BoolArray:
    """Canny edges of a colour image: per pixel the gradient of its strongest channel.

    Two surfaces of equal luma but different colour (a beige front in shade beside a grey
    panel) have no luma edge; one of the R, G, B channels still steps. Each channel is
    smoothed and differentiated as in :func:`canny`; at every pixel the channel with the
    largest gradient magnitude gives the gradient, then non-maximum suppression and
    hysteresis as in :func:`canny` (thresholds in channel levels per pixel).

    Parameters
    ----------
    rgb : (H, W, 3) uint8.
    sigma, low, high, mask : as in :func:`canny`.

    Returns
    -------
    (H, W) bool edge map.
    """
    img = np.asarray(rgb)
    gx, gy = _gradient(img[..., 0].astype(np.float64), sigma)
    mag = np.hypot(gx, gy)
    for c in (1, 2):
        cx, cy = _gradient(img[..., c].astype(np.float64), sigma)
        cm = np.hypot(cx, cy)
        stronger = cm > mag
        gx = np.where(stronger, cx, gx)
        gy = np.where(stronger, cy, gy)
        mag = np.where(stronger, cm, mag)
    return _non_max_hysteresis(gx, gy, low=low, high=high, mask=mask)


def _gradient(gray: FloatArray, sigma: float) -> tuple[FloatArray, FloatArray]:
    """Gaussian-smoothed Sobel gradient (x along columns, y along rows), levels per pixel."""
    g = ndimage.gaussian_filter(gray, sigma)
    # Sobel weights sum to 8 per unit gradient: divide so thresholds read in levels/pixel
    gx: FloatArray = ndimage.sobel(g, axis=1) / 8.0
    gy: FloatArray = ndimage.sobel(g, axis=0) / 8.0
    return gx, gy


def _non_max_hysteresis(
    gx: FloatArray, gy: FloatArray, *, low: float, high: float, mask: BoolArray | None
) -> BoolArray:
    """Non-maximum suppression along the gradient, then hysteresis (``low``, ``high``)."""
    mag = np.hypot(gx, gy)
    angle = (np.rad2deg(np.arctan2(gy, gx)) + 180.0) % 180.0
    sector = np.round(angle / 45.0).astype(np.int64) % 4
    pad = np.pad(mag, 1)
    h, w = mag.shape
    offsets = {0: (0, 1), 1: (1, 1), 2: (1, 0), 3: (1, -1)}
    nms = np.zeros_like(mag, dtype=bool)
    for s, (dv, du) in offsets.items():
        a = pad[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
        b = pad[1 - dv : 1 - dv + h, 1 - du : 1 - du + w]
        sel = sector == s
        nms |= sel & (mag >= a) & (mag >= b)
    weak = nms & (mag >= low)
    if mask is not None:
        weak &= mask
    strong = weak & (mag >= high)
    labels, count = ndimage.label(weak, structure=np.ones((3, 3)))
    if count == 0:
        return np.asarray(weak, dtype=bool)
    keep = np.zeros(count + 1, dtype=bool)
    keep[np.unique(labels[strong])] = True
    keep[0] = False
    return np.asarray(keep[labels])


def box_max(mask: BoolArray, radius: int) -> BoolArray:
    """Binary dilation of an (H, W) mask by a (2 r + 1) square, outside the image False.

    The same as ``ndimage.maximum_filter(mask, 2 r + 1, mode="constant", cval=0)``, done
    with shifted ORs along each axis (a few times faster on a 640 x 480 mask).
    """
    out = np.asarray(mask, dtype=bool)
    for axis in (0, 1):
        src = out
        out = src.copy()
        a, b = np.moveaxis(out, axis, 0), np.moveaxis(src, axis, 0)
        for k in range(1, radius + 1):
            a[k:] |= b[:-k]
            a[:-k] |= b[k:]
    return out


def box_min(mask: BoolArray, radius: int) -> BoolArray:
    """Binary erosion of an (H, W) mask by a (2 r + 1) square, outside the image False.

    The same as ``ndimage.minimum_filter(mask, 2 r + 1, mode="constant", cval=0)``.
    """
    out = np.asarray(mask, dtype=bool)
    for axis in (0, 1):
        src = out
        out = src.copy()
        a, b = np.moveaxis(out, axis, 0), np.moveaxis(src, axis, 0)
        for k in range(1, radius + 1):
            a[k:] &= b[:-k]
            a[:-k] &= b[k:]
        if radius > 0:
            a[:radius] = False
            a[-radius:] = False
    return out


def sample_pairs(rng: np.random.Generator, n: int, count: int) -> npt.NDArray[np.int64]:
    """(count, 2) int64: ``count`` draws of ``rng.choice(n, 2, replace=False)``, at once.

    The same pairs, and the generator left in the same state, as the draws one by one
    (``n`` >= 3): numpy draws each pair from three 32-bit words (Lemire's bounded integers
    for the first in [0, n - 2] and the second in [0, n - 1], replaced by n - 1 when they
    collide (Floyd's algorithm), then a fair swap), which are taken here in one call. In
    the rare case where Lemire's method would reject a word (probability about n / 2**32
    per word), the generator is rewound and the pairs are drawn one by one.
    """
    if n < 3 or n >= 2**32 - 1:
        raise InvalidInputError(f"sample_pairs needs 3 <= n < 2**32 - 1 (got {n})")
    state = rng.bit_generator.state
    words = rng.integers(0, 2**32, size=(count, 3), dtype=np.uint32).astype(np.uint64)
    low = np.uint64(0xFFFFFFFF)
    span_a, span_b = np.uint64(n - 1), np.uint64(n)
    m_a, m_b = words[:, 0] * span_a, words[:, 1] * span_b
    if np.any((m_a & low) < span_a) or np.any((m_b & low) < span_b):
        rng.bit_generator.state = state
        return np.array([rng.choice(n, 2, replace=False) for _ in range(count)], dtype=np.int64)
    a = (m_a >> np.uint64(32)).astype(np.int64)
    b = (m_b >> np.uint64(32)).astype(np.int64)
    b = np.where(b == a, n - 1, b)
    swap = (words[:, 2] >> np.uint64(31)) == 0
    return np.column_stack([np.where(swap, b, a), np.where(swap, a, b)])


def fit_line_ransac(
    points_2d: FloatArray,
    *,
    tolerance: float,
    rng: np.random.Generator,
    iterations: int = 100,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """RANSAC line through 2-D points, refined by PCA of the inliers.

    Parameters
    ----------
    points_2d : (N, 2) float, N >= 2.
    tolerance : inlier distance to the line, same unit as the points.
    rng : generator for the minimal samples.

    Returns
    -------
    centre : (2,) mean of the inliers;  direction : (2,) unit vector;
    inliers : (N,) bool.
    """
    pts = np.asarray(points_2d, dtype=np.float64)
    n = len(pts)
    best = np.ones(n, dtype=bool)
    if n > 2:
        # the minimal samples are those of rng.choice one by one (the generator's stream as
        # before, drawn at once), the hypotheses scored together; the first best one wins,
        # as in a sequential loop
        pairs = sample_pairs(rng, n, iterations)
        d = pts[pairs[:, 1]] - pts[pairs[:, 0]]  # (I, 2)
        length = np.hypot(d[:, 0], d[:, 1])
        usable = length >= 1e-9
        if np.any(usable):
            i0 = pairs[usable, 0]
            normals = np.column_stack([-d[usable, 1], d[usable, 0]]) / length[usable, None]
            # distance of every point to every hypothesis' line: one (N, 2) x (2, I) product
            offsets = np.einsum("ij,ij->i", pts[i0], normals)  # (I,)
            dist = np.abs(pts @ normals.T - offsets)  # (N, I)
            counts = np.count_nonzero(dist < tolerance, axis=0)
            k = int(np.argmax(counts))
            best = dist[:, k] < tolerance
    centre = pts[best].mean(axis=0)
    _, _, vt = np.linalg.svd(pts[best] - centre, full_matrices=False)
    return centre, vt[0], best


def runs_1d(line: BoolArray, *, max_gap: int, min_length: int) -> list[tuple[int, int]]:
    """Runs ``[start, end)`` of True in a 1-D mask, bridging gaps up to ``max_gap``."""
    idx = np.flatnonzero(line)
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True) if e - s >= min_length]
