"""Geometric calibration: each camera's homography to the reference view (CVPR04 §3.3).

From images of a planar checkerboard at the object plane, as the paper's
array did: detect the inner corners (OpenCV's sector-based detector,
``findChessboardCornersSB`` with ``EXHAUSTIVE | ACCURACY``: 0.016 px RMS in
``docs/notes/libraries.md``), fit a robust homography from each camera's
corners to the reference camera's (USAC_ACCURATE, then a least-squares
refinement on the inliers), and report the reprojection RMS.

Pixel convention: camarray's (pixel (0, 0) covers [0, 1)², centre (0.5, 0.5));
OpenCV reports corners with pixel centres at integers, so 0.5 is added on the
way in. Getting this wrong costs 0.2–0.3 px of homography error.

Plane + parallax (Vaish et al. 2004, used by SIG05 §6 for synthetic
apertures): for near-parallel cameras the homographies to the reference differ
mainly by a translation proportional to each camera's offset in the mount;
:func:`relative_positions` turns the translations at the image centre into
positions in metres, given the nominal focal length and the plane's distance.
"""

from __future__ import annotations

import numpy as np

__all__ = ["detect_corners", "fit_homography", "apply_homography", "scale_homography", "reprojection_rms",
           "relative_positions", "OPENCV_TO_CAMARRAY_PX"]

OPENCV_TO_CAMARRAY_PX = 0.5  #: OpenCV puts pixel centres at integers; camarray at half-integers


def detect_corners(rgb8: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """(N, 2) inner-corner positions in camarray pixel coordinates, row-major from the top-left, or
    ``None`` when the board is not (fully) visible. ``pattern`` = inner corners (columns, rows)."""
    import cv2  # noqa: PLC0415

    gray = cv2.cvtColor(np.ascontiguousarray(rgb8), cv2.COLOR_RGB2GRAY) if rgb8.ndim == 3 else rgb8
    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    found, corners = cv2.findChessboardCornersSB(gray, tuple(pattern), flags=flags)
    if not found:
        return None
    pts = corners.reshape(-1, 2).astype(np.float64) + OPENCV_TO_CAMARRAY_PX
    grid = pts.reshape(pattern[1], pattern[0], 2)
    # a canonical order whatever the detector chose: rows top to bottom, columns left to right
    if grid[0, :, 1].mean() > grid[-1, :, 1].mean():
        grid = grid[::-1]
    if grid[:, 0, 0].mean() > grid[:, -1, 0].mean():
        grid = grid[:, ::-1]
    return grid.reshape(-1, 2)


def fit_homography(src: np.ndarray, dst: np.ndarray, threshold_px: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Homography H (3×3, H[2,2] = 1) with dst ≈ H·src, and the inlier mask; robust then refined."""
    import cv2  # noqa: PLC0415

    H, mask = cv2.findHomography(src, dst, cv2.USAC_ACCURATE, threshold_px)
    if H is None:
        raise ValueError("no homography found (degenerate or too few correspondences)")
    inliers = mask.ravel().astype(bool)
    H, _ = cv2.findHomography(src[inliers], dst[inliers], 0)  # least squares + LM on the inliers
    return H / H[2, 2], inliers


def apply_homography(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map (N, 2) points through H."""
    q = np.c_[pts, np.ones(len(pts))] @ np.asarray(H).T
    return q[:, :2] / q[:, 2:3]


def scale_homography(H: np.ndarray, s: float) -> np.ndarray:
    """``H`` (pixels → pixels) for the same cameras binned by ``s`` (new width / old width, same field of
    view): ``S·H·S⁻¹`` with ``S = diag(s, s, 1)``. Exact in camarray's convention — pixel (0, 0) covers
    [0, 1)², so a binned pixel coordinate is ``s`` times the unbinned one, edges and centres alike."""
    S = np.diag([s, s, 1.0])
    out = S @ np.asarray(H, float) @ np.diag([1.0 / s, 1.0 / s, 1.0])
    return out / out[2, 2]


def reprojection_rms(H: np.ndarray, src: np.ndarray, dst: np.ndarray) -> float:
    """RMS distance, in destination pixels, between H·src and dst."""
    return float(np.sqrt(np.mean(np.sum((apply_homography(H, src) - dst) ** 2, axis=1))))


def relative_positions(homographies: dict[int, np.ndarray], image_centre: tuple[float, float],
                       focal_length_px: float, plane_distance_m: float) -> dict[int, np.ndarray]:
    """Each camera's (x, y) offset from the reference, metres, from its homography's translation.

    A point on the plane at the image centre of camera i appears in the reference shifted by
    f·(c_i − c_ref)/D (plane-induced parallax), so c_i − c_ref = shift·D/f.
    """
    c = np.array([image_centre])
    return {k: (apply_homography(H, c)[0] - c[0]) * plane_distance_m / focal_length_px
            for k, H in homographies.items()}
