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

Camera positions:

* :func:`parallax_positions` — plane + parallax (Vaish et al. 2004, cited by SIG05 §5.2 and §6): after
  alignment to the reference plane, a point off it still moves between views by its **parallax**, camera
  offset × relative depth. For cameras whose centres share a plane parallel to the reference plane (every
  rig here) that is exact whatever the cameras' orientations and intrinsics (the homographies absorb
  them): over the corners of a second checkerboard, nearer than the plane, the parallax matrix (cameras ×
  points) has rank 1. Its factorisation gives every camera's offset from the reference up to one scale,
  which the mount's known spacing fixes.
* :func:`relative_positions` — the older shortcut: the homography's translation at the image centre × D/f
  with the lens's nominal focal length (wrong by the focal-length spread and the cameras' rotations: 16 mm
  median, 37 mm max on the 52-camera rig).
"""

from __future__ import annotations

import numpy as np

__all__ = ["detect_corners", "fit_homography", "apply_homography", "scale_homography", "reprojection_rms",
           "relative_positions", "parallax_positions", "adjacent_spacing", "board_grid", "OPENCV_TO_CAMARRAY_PX"]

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


def adjacent_spacing(points: np.ndarray) -> float:
    """The spacing of a layout of camera positions (N, 2): the median distance between adjacent cameras —
    pairs closer than 1.25× the median nearest-neighbour distance (a grid's rows and columns, not its
    diagonals). Over all adjacent pairs rather than each camera's nearest: the nearest of several noisy
    neighbours is biased short, which made the scale of plane + parallax too large and its error grow with
    the distance from the reference (3.8 mm at the corners of the 96-camera rig)."""
    points = np.asarray(points, float)
    if len(points) < 2:
        return float("nan")
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    near = d < 1.25 * np.median(d.min(1))
    return float(np.median(d[near]))


def board_grid(pattern: tuple[int, int]) -> np.ndarray:
    """(N, 2) a checkerboard's inner corners in board units (squares), in :func:`detect_corners`' order."""
    xs, ys = np.meshgrid(np.arange(pattern[0], dtype=float), np.arange(pattern[1], dtype=float))
    return np.c_[xs.ravel(), ys.ravel()]


def parallax_positions(homographies: dict[int, np.ndarray], near_corners: dict[int, np.ndarray], reference: int,
                       spacing_m: float, to_plane: np.ndarray) -> tuple[dict[int, np.ndarray], dict]:
    """Each camera's (x, y) offset from the reference camera, metres, by plane + parallax.

    ``homographies``: camera → reference on the reference plane; ``near_corners``: each camera's corners of a
    target **nearer** than that plane (the same corners in the same order in every camera; ``None`` where
    not found); ``spacing_m``: the mount's camera spacing (:func:`adjacent_spacing` of its nominal layout),
    which fixes the scale: the recovered layout's :func:`adjacent_spacing` is made equal to it.

    The parallax is measured on the reference plane itself: ``to_plane`` maps the reference image to the
    plane's own coordinates (the board's squares, from its corners: :func:`board_grid`). There camera k's ray
    to corner j meets the plane (C_k − C_ref)·(1 − Z0/Z_j) away from the reference camera's ray — exactly,
    whatever the cameras' rotations and intrinsics, because their centres share a plane parallel to it
    (measured in the reference *image* instead, a tilted reference camera adds a term that is not rank 1:
    4 mm at the corners of the 52-camera rig with 1° tilts). So p_kj = Δ_k·d_j with Δ_k the camera's offset
    and d_j = 1 − Z0/Z_j < 0 for a nearer corner. Stacking the x and y parallaxes of every camera gives a
    (2K × J) matrix of rank 1, Δ·dᵀ: its leading singular pair is (Δ, d) up to a scale, whose sign makes d
    negative and whose size the spacing fixes. Also returns the fit's quality: the share of the matrix's
    energy in rank 1 and the RMS residual of the rank-1 fit, in plane units."""
    cams = sorted(k for k in homographies if near_corners.get(k) is not None)
    if reference not in cams or len(cams) < 3:
        raise ValueError("plane + parallax needs the near target in the reference camera and two others")
    ref = apply_homography(to_plane, near_corners[reference])
    p = np.stack([apply_homography(to_plane @ homographies[k], near_corners[k]) - ref for k in cams])  # (K, J, 2)
    M = np.concatenate([p[..., 0], p[..., 1]])  # (2K, J)
    u, s, vt = np.linalg.svd(M, full_matrices=False)
    delta, depth = u[:, 0] * s[0], vt[0]
    if depth.sum() > 0:  # nearer corners: d = 1 − Z0/Z < 0
        delta, depth = -delta, -depth
    offsets = np.stack([delta[: len(cams)], delta[len(cams):]], 1)
    scale = spacing_m / adjacent_spacing(offsets)
    residual = M - np.outer(u[:, 0] * s[0], vt[0])
    quality = {"rank1_energy": float(s[0] ** 2 / np.sum(s**2)), "residual_rms_plane_units": float(np.sqrt(np.mean(residual**2))),
               "cameras": len(cams), "points": int(M.shape[1])}
    ref_offset = offsets[cams.index(reference)]
    return {k: (offsets[i] - ref_offset) * scale for i, k in enumerate(cams)}, quality


def median_neighbour_distance(points: np.ndarray) -> float:
    """The median over ``points`` (N, D) of each one's distance to its nearest other: an array's camera step."""
    p = np.asarray(points, float)
    if len(p) < 2:
        return 0.0
    gaps = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.diag(np.full(len(p), np.inf))
    return float(np.median(gaps.min(axis=1)))
