"""Find a ColorChecker 24 in an uncalibrated camera's image and measure its patches (CVPR04 §3.4).

The chart: 4 rows × 6 columns of square patches on a dark board, fronto-parallel,
roughly upright (a few degrees at most), in front of a brighter wall. Detection uses
only the image:

1. each channel is normalised between its dark level (minimum of a blurred copy:
   the board or the black patch) and its median (the wall), which removes colour casts and gain differences;
2. pixels brighter than the board in *any* channel are segmented at several
   levels (the board and its gaps separate the patches); the connected components
   that are square, solid and of a common size are patch candidates (the black
   patch and very dark ones may be missing: the grid does not need them);
3. the pitch and angle come from nearest-neighbour vectors between candidates;
   each candidate gets integer grid indices, and a least-squares affine map
   grid → image is fitted (outliers dropped);
4. the 6 × 4 grid is placed on the indices: a grid spanning fewer indices (chart
   partly out of view) is placed so that the missing patches fall outside the image.

Coordinates follow OpenCV: ``(x, y)`` = (column, row), pixel centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["ColorCheckerLocation", "find_colorchecker", "map_location", "measure_patches",
           "measure_patches_raw", "GRID_COLS", "GRID_ROWS", "GREY_PATCHES"]

GRID_COLS, GRID_ROWS = 6, 4
GREY_PATCHES = np.arange(18, 24)  #: indices of the greys, white → black
_MIN_CONTRAST_DN = 8.0  # wall − board in the brightest channel; below it there is no chart
_MIN_CANDIDATES = 8
_THRESHOLDS = (0.12, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8)  # patch levels, in units of wall − board


@dataclass(frozen=True)
class ColorCheckerLocation:
    """Where the chart is in one image.

    Attributes
    ----------
    centres : (24, 2) float array
        Patch centres ``(x, y)`` in px, row-major from the top-left as seen in the
        image ('dark skin' first, the greys white → black last). Patches out of view
        are extrapolated (they may lie outside the image).
    half_size : float
        Half side of the square sampled in each patch, px (35 % of the patch side).
    pitch_px : float
        Distance between neighbouring patch centres, px.
    angle_deg : float
        Rotation of the chart's rows against the image x axis, degrees.
    visible : (24,) bool array
        Whether each patch's sampling square lies inside the image.
    """

    centres: np.ndarray
    half_size: float
    pitch_px: float
    angle_deg: float
    visible: np.ndarray


def _candidates(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Centroids (n, 2) and sides (n,) of square, same-sized bright blobs; None without contrast."""
    img = cv2.GaussianBlur(np.asarray(rgb, np.float32), (0, 0), 1.0)
    lo = cv2.GaussianBlur(img, (0, 0), 2.0).min(axis=(0, 1))  # the board or the black patch
    mid = np.median(img, axis=(0, 1))
    span = mid - lo
    if span.max() < _MIN_CONTRAST_DN:
        return None
    norm = (img - lo) / np.maximum(span, 1.0)
    level = norm[..., span >= _MIN_CONTRAST_DN / 2].max(axis=2)
    h, w = level.shape
    keep: list[tuple[float, float, float]] = []
    for thr in _THRESHOLDS:  # low levels find dark patches, high ones split bright neighbours
        bright = cv2.morphologyEx((level > thr).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, _, stats, cents = cv2.connectedComponentsWithStats(bright, connectivity=4)
        for i in range(1, n):
            x, y, bw, bh, area = stats[i]
            side = np.sqrt(area)
            if not 5 <= side <= w / 7 or not 0.75 <= bw / bh <= 1.33 or area < 0.75 * bw * bh:
                continue
            if x == 0 or y == 0 or x + bw == w or y + bh == h:  # cut by the image border
                continue
            if any(np.hypot(cents[i][0] - a, cents[i][1] - b) < 0.5 * side for a, b, _ in keep):
                continue  # seen at a lower threshold
            keep.append((cents[i][0], cents[i][1], side))
    if len(keep) < _MIN_CANDIDATES:
        return None
    k = np.array(keep)
    med = np.median(k[:, 2])
    k = k[(k[:, 2] > 0.7 * med) & (k[:, 2] < 1.3 * med)]
    return (k[:, :2], k[:, 2]) if len(k) >= _MIN_CANDIDATES else None


def _grid_indices(pts: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """Integer (col, row) per point, pitch [px] and angle [rad] from nearest-neighbour vectors."""
    d = pts[:, None, :] - pts[None, :, :]
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    nn = dist.argmin(axis=1)
    pitch = float(np.median(dist[np.arange(len(pts)), nn]))
    vec = d[nn, np.arange(len(pts))]  # neighbour − point
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    theta = float(np.angle(np.mean(np.exp(4j * ang))) / 4)  # 90°-periodic mean
    if abs(np.degrees(theta)) > 20:
        return None
    c, s = np.cos(-theta), np.sin(-theta)
    uv = pts @ np.array([[c, s], [-s, c]]) / pitch  # rotate by −theta, in pitches
    origin = np.angle(np.mean(np.exp(2j * np.pi * uv), axis=0)) / (2 * np.pi)
    idx = np.round(uv - origin).astype(int)
    return idx - idx.min(axis=0), pitch, theta


def _fit_affine(idx: np.ndarray, pts: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray] | None:
    """LS affine (col, row) → (x, y) with points off by more than 0.25 pitch dropped; A (3, 2)."""
    keep = np.ones(len(pts), bool)
    for _ in range(3):
        if keep.sum() < _MIN_CANDIDATES or len(np.unique(idx[keep], axis=0)) < keep.sum():
            return None
        X = np.column_stack([idx[keep], np.ones(keep.sum())])
        A = np.linalg.lstsq(X, pts[keep], rcond=None)[0]
        err = np.hypot(*(np.column_stack([idx, np.ones(len(idx))]) @ A - pts).T)
        new = err < 0.25 * pitch
        if np.array_equal(new, keep):
            return A, keep
        keep = new
    return None


def find_colorchecker(rgb: np.ndarray) -> ColorCheckerLocation | None:
    """Locate a ColorChecker 24 in an RGB image.

    Parameters
    ----------
    rgb : (H, W, 3) array
        8-bit (or float, DN) RGB image from an uncalibrated camera.

    Returns
    -------
    ColorCheckerLocation or None
        Patch centres etc.; None when no 4 × 6 grid of patches is found (blank wall,
        white card, too dark or too little contrast, ambiguous placement).
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"need an (H, W, 3) RGB image, got shape {rgb.shape}")
    found = _candidates(rgb)
    if found is None:
        return None
    pts, sides = found
    grid = _grid_indices(pts)
    if grid is None:
        return None
    idx, pitch, theta = grid
    fit = _fit_affine(idx, pts, pitch)
    if fit is None:
        return None
    A, keep = fit
    idx = idx[keep] - idx[keep].min(axis=0)
    span = idx.max(axis=0) + 1
    if span[0] > GRID_COLS or span[1] > GRID_ROWS:
        return None
    h, w = rgb.shape[:2]
    rows, cols = np.divmod(np.arange(GRID_COLS * GRID_ROWS), GRID_COLS)
    half = 0.35 * float(np.median(sides[keep]))
    best, best_score, n_places = None, None, 0
    for oc in range(GRID_COLS - span[0] + 1):  # placements of the found indices in the grid
        for orow in range(GRID_ROWS - span[1] + 1):
            g = np.column_stack([cols - oc, rows - orow, np.ones(cols.size)])
            centres = g @ A
            inside = ((centres[:, 0] >= half) & (centres[:, 0] <= w - 1 - half)
                      & (centres[:, 1] >= half) & (centres[:, 1] <= h - 1 - half))
            hit = np.zeros(cols.size, bool)
            hit[(idx[:, 1] + orow) * GRID_COLS + idx[:, 0] + oc] = True
            score = int(np.sum(inside & ~hit))  # patches that should have been seen but were not
            n_places += 1
            if best_score is None or score < best_score:
                best, best_score, best_inside, n_best = centres, score, inside, 1
            elif score == best_score:
                n_best += 1
    if n_places > 1 and (n_best > 1 or best_score > 3):  # partial view: ambiguous placement
        return None
    return ColorCheckerLocation(best, half, pitch, float(np.degrees(theta)), best_inside)


def _square(shape: tuple[int, ...], centre: np.ndarray, half: float) -> tuple[slice, slice] | None:
    x0, x1 = int(np.ceil(centre[0] - half)), int(np.floor(centre[0] + half))
    y0, y1 = int(np.ceil(centre[1] - half)), int(np.floor(centre[1] + half))
    if x0 < 0 or y0 < 0 or x1 >= shape[1] or y1 >= shape[0] or x1 < x0 or y1 < y0:
        return None
    return slice(y0, y1 + 1), slice(x0, x1 + 1)


def measure_patches(rgb: np.ndarray, location: ColorCheckerLocation) -> np.ndarray:
    """(24, 3) mean RGB [DN, float] over each patch's central square; NaN where out of view."""
    out = np.full((len(location.centres), 3), np.nan)
    for k, c in enumerate(location.centres):
        sq = _square(rgb.shape, c, location.half_size)
        if sq is not None:
            out[k] = np.asarray(rgb[sq], float).reshape(-1, 3).mean(axis=0)
    return out


def measure_patches_raw(raw: np.ndarray, location: ColorCheckerLocation, cfa: str = "BGGR") -> np.ndarray:
    """(24, 3) mean of each CFA channel's own pixels (R, G, B) [DN] in each patch's central square.

    Measuring on the mosaic avoids demosaicing's mixing across patch edges; both
    greens are averaged. NaN where the square is out of view.
    """
    from sensors.cfa import cfa_channels  # noqa: PLC0415

    channels = cfa_channels(cfa, *raw.shape[:2])
    out = np.full((len(location.centres), 3), np.nan)
    for k, c in enumerate(location.centres):
        sq = _square(raw.shape, c, location.half_size)
        if sq is None:
            continue
        v, ch = np.asarray(raw[sq], float), channels[sq]
        out[k] = [v[ch == i].mean() if np.any(ch == i) else np.nan for i in range(3)]
    return out


def map_location(location: ColorCheckerLocation, H: np.ndarray, shape: tuple[int, int]) -> ColorCheckerLocation:
    """The chart's location in another camera, through a homography H (camarray pixel coordinates,
    e.g. from :func:`pipeline.geometric.fit_homography`) mapping *this* image to the other one.
    ``shape`` = (H, W) of the other image."""
    from pipeline.geometric import OPENCV_TO_CAMARRAY_PX, apply_homography  # noqa: PLC0415

    centres = apply_homography(H, location.centres + OPENCV_TO_CAMARRAY_PX) - OPENCV_TO_CAMARRAY_PX
    scale = float(np.sqrt(abs(np.linalg.det(H[:2, :2] / H[2, 2]))))
    half = location.half_size * scale
    h, w = shape
    visible = ((centres[:, 0] >= half) & (centres[:, 0] <= w - 1 - half)
               & (centres[:, 1] >= half) & (centres[:, 1] <= h - 1 - half))
    return ColorCheckerLocation(centres, half, location.pitch_px * scale, location.angle_deg, visible)
