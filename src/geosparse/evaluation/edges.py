"""Depth-edge metrics: how well a completion keeps the truth's edges and discontinuities.

Two families, both on the pixels of an evaluation mask (the MAE's pixels):

- iBims-1 depth-boundary errors (Koch et al. 2018), :func:`depth_boundary_errors`: edges of the
  truth and of the prediction by a Canny detector (:func:`canny_edges`) on the depth normalised
  to [0, 1] by the truth's range over the mask (:func:`normalise_depth`); ``eps_acc`` is the mean
  distance (pixels) from a predicted edge pixel to the nearest true edge pixel, ``eps_comp`` that
  from a true edge pixel to the nearest predicted one, both truncated at :data:`MAX_EDGE_DISTANCE_PX`.
- Band errors, :func:`band_errors`: MAE and RMSE (metres) inside a band of
  :data:`BAND_RADIUS_PX` around the truth's depth discontinuities (:func:`discontinuities`,
  :func:`edge_band`) and outside it.

:func:`edge_metrics` gives all the fields of :data:`EDGE_NAMES`; undefined ones are NaN (``null``
in a record). What depends on the truth and the mask alone (the fill of the normalisation, the
true edges and the distance to them, the band) is computed once for the units of a frame and
kept for the last (truth, mask) seen (:mod:`geosparse.memo`).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from ..errors import ShapeMismatchError
from ..memo import LastFrameCache, content_key

__all__ = [
    "edge_metrics",
    "EDGE_NAMES",
    "normalise_depth",
    "canny_edges",
    "depth_boundary_errors",
    "discontinuities",
    "edge_band",
    "band_errors",
    "truncated_distances",
    "CANNY_SIGMA_PX",
    "CANNY_LOW",
    "CANNY_HIGH",
    "MAX_EDGE_DISTANCE_PX",
    "DISCONTINUITY_REL",
    "BAND_RADIUS_PX",
]

#: The fields of :func:`edge_metrics`.
EDGE_NAMES = ("eps_acc", "eps_comp", "mae_edge_band", "rmse_edge_band", "mae_off_band", "rmse_off_band")
#: Gaussian smoothing of the Canny detector, pixels (iBims-1 uses √2).
CANNY_SIGMA_PX = float(np.sqrt(2.0))
#: Hysteresis thresholds on the gradient magnitude of the smoothed normalised depth, in units of the
#: truth's depth range per pixel. They equal iBims-1's 0.1 and 0.2 on scikit-image's Sobel scale
#: (its Sobel magnitude is 8× the per-pixel slope).
CANNY_LOW, CANNY_HIGH = 0.1 / 8.0, 0.2 / 8.0
#: θ of iBims-1: distances are truncated here, pixels.
MAX_EDGE_DISTANCE_PX = 10.0
#: A 4-neighbour pair is a discontinuity where |Δz| / min(z) exceeds this.
DISCONTINUITY_REL = 0.05
#: The band holds the pixels within this Euclidean distance of a discontinuity pixel, pixels.
BAND_RADIUS_PX = 3.0


def edge_metrics(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """All of :data:`EDGE_NAMES` for ``pred`` against ``gt`` on the pixels of ``mask``.

    Parameters
    ----------
    pred, gt : (H, W) float arrays, metres (GT ≤ 0 is invalid).
    mask : (H, W) bool, the pixels that count (those with GT ≤ 0 are dropped).

    Returns
    -------
    dict of float; NaN where a field is undefined (see :func:`depth_boundary_errors`,
    :func:`band_errors`).
    """
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape or np.shape(mask) != gt.shape:
        raise ShapeMismatchError(
            f"prediction {pred.shape}, GT {gt.shape} and mask {np.shape(mask)} differ in size"
        )
    mask = np.asarray(mask, dtype=bool) & (gt > 0)
    key = content_key(gt, mask)  # the truth's side is shared by the units of a frame
    eps_acc, eps_comp = depth_boundary_errors(pred, gt, mask, key=key)
    fields = {"eps_acc": eps_acc, "eps_comp": eps_comp}
    fields.update(band_errors(pred, gt, mask, key=key))
    return fields


# ----------------------------------------------------------------------------- iBims-1 boundary errors
def normalise_depth(
    depth: np.ndarray, gt: np.ndarray, mask: np.ndarray, fill_index: np.ndarray | None = None
) -> np.ndarray | None:
    """``depth`` mapped by the truth's range over ``mask`` (its min to 0, its max to 1), with the
    pixels outside ``mask`` filled by the value of the nearest pixel inside.

    The fill keeps holes and the mask's border from reading as edges to the detector; the same
    map for prediction and truth makes the Canny thresholds the same physical slope for both.

    Parameters
    ----------
    depth, gt : (H, W) float, metres.
    mask : (H, W) bool, at least one pixel.
    fill_index : (2, H, W) int, the nearest pixel on ``mask`` of every pixel (:func:`_fill_index`);
        computed when left out.

    Returns
    -------
    (H, W) float64, or None when the truth is constant over ``mask`` (no range to normalise by).
    """
    lo, hi = gt[mask].min(), gt[mask].max()
    if not hi > lo:
        return None
    scaled = (depth - lo) / (hi - lo)
    if fill_index is None:
        fill_index = _fill_index(mask)
    return scaled if fill_index is None else scaled[tuple(fill_index)]


def _fill_index(mask: np.ndarray) -> np.ndarray | None:
    """(2, H, W) int: (row, col) of the nearest pixel on ``mask`` of every pixel; None when ``mask`` is "
    "full."""
    if mask.all():
        return None
    return ndimage.distance_transform_edt(~mask, return_distances=False, return_indices=True)


def canny_edges(
    image: np.ndarray, sigma: float = CANNY_SIGMA_PX, low: float = CANNY_LOW, high: float = CANNY_HIGH
) -> np.ndarray:
    """Canny edges of ``image``: Gaussian smoothing, Sobel gradients, non-maximum suppression in four
    directions, hysteresis (8-connected).

    Parameters
    ----------
    image : (H, W) float, e.g. a normalised depth (:func:`normalise_depth`).
    sigma : Gaussian standard deviation, pixels.
    low, high : hysteresis thresholds on the gradient magnitude, image units per pixel: a pixel with
        magnitude ≥ ``high`` is an edge, one ≥ ``low`` is when connected to such a pixel.

    Returns
    -------
    (H, W) bool, one-pixel-wide edges.
    """
    smooth = ndimage.gaussian_filter(np.asarray(image, dtype=np.float64), sigma, mode="nearest")
    # a Sobel kernel is 8× the central slope (weights 1, 2, 1 times a difference over 2 px)
    gy = ndimage.sobel(smooth, axis=0, mode="nearest") / 8.0
    gx = ndimage.sobel(smooth, axis=1, mode="nearest") / 8.0
    magnitude = np.hypot(gx, gy)
    weak = _non_maximum(magnitude, gx, gy, low)
    strong = weak & (magnitude >= high)
    labels, _ = ndimage.label(weak, structure=np.ones((3, 3), bool))
    keep = np.zeros(labels.max() + 1, bool)
    keep[labels[strong]] = True
    keep[0] = False
    return keep[labels]


# The neighbour offsets (row, col) along the gradient for the direction bins 0°, 45°, 90°, 135°
# (angle of (gx, gy) with rows growing downwards).
_NMS_OFFSETS = np.array([(0, 1), (1, 1), (1, 0), (1, -1)])
_TAN_22_5, _TAN_67_5 = np.tan(np.deg2rad(22.5)), np.tan(np.deg2rad(67.5))


def _non_maximum(magnitude: np.ndarray, gx: np.ndarray, gy: np.ndarray, low: float) -> np.ndarray:
    """(H, W) bool: the pixels with magnitude ≥ ``low`` that are a maximum along their gradient.

    Ahead (along +gradient) the pixel must be ≥ its neighbour, behind strictly >: of two equal
    maxima (a step between pixels, smoothed symmetrically) exactly the one behind is kept. Only the
    pixels above ``low`` are looked at, since hysteresis drops the others anyway; that is most of a
    depth map, and the cost of the detector.
    """
    rows, cols = np.nonzero(magnitude >= low)
    ax, ay = np.abs(gx[rows, cols]), np.abs(gy[rows, cols])
    # the direction bin by slope comparisons, without an arctangent per pixel
    direction = np.where(gx[rows, cols] * gy[rows, cols] > 0, 1, 3)  # diagonals: 45° where the signs agree
    direction[ay <= _TAN_22_5 * ax] = 0
    direction[ay > _TAN_67_5 * ax] = 2
    dr, dc = _NMS_OFFSETS[direction].T
    padded = np.pad(magnitude, 1, mode="constant")
    here = magnitude[rows, cols]
    ahead = padded[rows + 1 + dr, cols + 1 + dc]
    behind = padded[rows + 1 - dr, cols + 1 - dc]
    keep = np.zeros(magnitude.shape, bool)
    peak = (here >= ahead) & (here > behind) & (here > 0)
    keep[rows[peak], cols[peak]] = True
    return keep


def depth_boundary_errors(
    pred: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray,
    max_distance: float = MAX_EDGE_DISTANCE_PX,
    *,
    key: tuple | None = None,
) -> tuple[float, float]:
    """iBims-1 depth-boundary errors ``(eps_acc, eps_comp)``, pixels.

    Edges: :func:`canny_edges` of :func:`normalise_depth` of each map (both by the truth's range),
    kept only on ``mask``. With D_true (D_pred) the Euclidean distance to the nearest true
    (predicted) edge pixel and θ = ``max_distance``:

    - ``eps_acc``: mean D_true over the predicted edge pixels with D_true < θ (the others are not
      counted, as in iBims-1); θ when there are predicted edges but none is that close, or none at all
      (iBims-1's value for a prediction with no edge).
    - ``eps_comp``: mean min(D_pred, θ) over all the true edge pixels (a missed edge costs θ).
      iBims-1's completeness averages the truncated distances of both edge sets together; this is the
      directed one, from truth to prediction.

    Both NaN when the truth has no edge on ``mask`` (or ``mask`` is empty).

    Parameters
    ----------
    pred, gt : (H, W) float, metres.
    mask : (H, W) bool.
    max_distance : θ, pixels.
    key : :func:`geosparse.memo.content_key` of (gt, mask), when the caller has it.
    """
    mask = np.asarray(mask, dtype=bool)
    truth = _TRUTH.get((gt, mask), "boundaries", lambda: _true_boundaries(gt, mask), key)
    if truth is None:
        return float("nan"), float("nan")
    fill_index, to_true, true_edges = truth
    pred_edges = canny_edges(normalise_depth(pred, gt, mask, fill_index)) & mask
    if not pred_edges.any():
        return float(max_distance), float(max_distance)
    to_true = to_true[pred_edges]
    near = to_true[to_true < max_distance]
    eps_acc = float(near.mean()) if near.size else float(max_distance)
    rows, cols = np.nonzero(true_edges)
    eps_comp = float(truncated_distances(pred_edges, rows, cols, float(max_distance)).mean())
    return eps_acc, eps_comp


@numba.njit(cache=True)
def truncated_distances(features, rows, cols, limit):
    """(N,) float64 min(Euclidean distance from pixel (rows[i], cols[i]) to the nearest True of
    ``features``, ``limit``): the truncated distance transform at N pixels, by searching the
    (2⌈limit⌉ + 1)² window around each (the same values as
    ``np.minimum(distance_transform_edt(~features), limit)`` there, at a cost set by the window
    rather than by the image)."""
    h, w = features.shape
    reach = int(np.ceil(limit))
    out = np.empty(rows.size)
    for i in range(rows.size):
        r, c = rows[i], cols[i]
        best = reach * reach * 2 + 1
        for y in range(max(0, r - reach), min(h, r + reach + 1)):
            for x in range(max(0, c - reach), min(w, c + reach + 1)):
                if features[y, x]:
                    d = (y - r) * (y - r) + (x - c) * (x - c)
                    if d < best:
                        best = d
        out[i] = min(np.sqrt(best), limit)
    return out


#: What the edge metrics of a frame's units share (:mod:`geosparse.memo`).
_TRUTH = LastFrameCache()


def _true_boundaries(gt: np.ndarray, mask: np.ndarray):
    """(fill index, distance to the nearest true edge pixel, true edges) of the truth on
    ``mask``; None where the boundary errors are undefined (empty mask, constant truth, no edge)."""
    if not mask.any():
        return None
    fill_index = _fill_index(mask)  # shared: the one costly step of the normalisation
    gt_norm = normalise_depth(gt, gt, mask, fill_index)
    if gt_norm is None:
        return None
    true_edges = canny_edges(gt_norm) & mask
    if not true_edges.any():
        return None
    return fill_index, ndimage.distance_transform_edt(~true_edges), true_edges


# ----------------------------------------------------------------------------- band errors
def discontinuities(gt: np.ndarray, mask: np.ndarray, threshold: float = DISCONTINUITY_REL) -> np.ndarray:
    """(H, W) bool: both pixels of every 4-neighbour pair on ``mask`` with |Δz| / min(z) > ``threshold``.

    Relative to the nearer depth, so that a step reads the same from either side.

    Parameters
    ----------
    gt : (H, W) float, metres (> 0 on ``mask``).
    mask : (H, W) bool.
    threshold : relative depth jump, dimensionless.
    """
    out = np.zeros(gt.shape, bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        a, b = tuple(a), tuple(b)
        both = mask[a] & mask[b]
        nearer = np.where(both, np.minimum(gt[a], gt[b]), 1.0)  # 1: no division by an invalid 0
        jump = both & (np.abs(gt[a] - gt[b]) > threshold * nearer)
        out[a] |= jump
        out[b] |= jump
    return out


def edge_band(edges: np.ndarray, radius: float = BAND_RADIUS_PX) -> np.ndarray:
    """(H, W) bool: the pixels within Euclidean distance ``radius`` (pixels) of an ``edges`` pixel."""
    if not edges.any():
        return np.zeros(edges.shape, bool)
    # The disk is the union of the rectangles |Δrow| ≤ r, |Δcol| ≤ ⌊√(radius² − r²)⌋; each is a
    # separable maximum filter, a few times cheaper than a dilation by the disk or a distance transform.
    reach = int(np.floor(radius))
    rectangles = {int(np.floor(np.sqrt(radius**2 - r**2))): r for r in range(reach + 1)}  # widest r per width
    flags = edges.astype(np.uint8)
    band = np.zeros(edges.shape, bool)
    for half_width, half_height in rectangles.items():
        band |= (
            ndimage.maximum_filter(flags, size=(2 * half_height + 1, 2 * half_width + 1), mode="constant") > 0
        )
    return band


def band_errors(
    pred: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray,
    threshold: float = DISCONTINUITY_REL,
    radius: float = BAND_RADIUS_PX,
    *,
    key: tuple | None = None,
) -> dict[str, float]:
    """MAE and RMSE (metres) of ``pred`` on the pixels of ``mask`` inside the band around the truth's
    discontinuities (:func:`discontinuities`, :func:`edge_band`) and outside it. ``key``: as in
    :func:`depth_boundary_errors`.

    Returns
    -------
    ``mae_edge_band``, ``rmse_edge_band``, ``mae_off_band``, ``rmse_off_band``; all NaN when the
    truth has no discontinuity on ``mask`` (the split is then meaningless), an off-band pair NaN
    when the band covers the whole mask.
    """
    mask = np.asarray(mask, dtype=bool)
    band = _TRUTH.get(
        (gt, mask),
        f"band {threshold!r} {radius!r}",
        lambda: edge_band(discontinuities(gt, mask, threshold), radius) & mask,
        key,
    )
    nan = float("nan")
    if not band.any():
        return {"mae_edge_band": nan, "rmse_edge_band": nan, "mae_off_band": nan, "rmse_off_band": nan}
    error = pred - gt
    inside, outside = error[band], error[mask & ~band]
    return {
        "mae_edge_band": _mae(inside),
        "rmse_edge_band": _rmse(inside),
        "mae_off_band": _mae(outside),
        "rmse_off_band": _rmse(outside),
    }


def _mae(error: np.ndarray) -> float:
    return float(np.mean(np.abs(error))) if error.size else float("nan")


def _rmse(error: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2))) if error.size else float("nan")
