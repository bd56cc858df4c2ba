"""Each calibrated camera's pinhole geometry, as the host can know it: the lens's nominal focal length (its
datasheet), the principal point at the image centre, and the pose that the calibration's plane + parallax
measurements imply (Vaish et al. 2004, as the SIG05 array uses it, §3).

The world frame is the reference camera's (OpenCV axes: x right, y down, z along its axis; origin at its centre
of projection). Camera k sits at ``(x_k, y_k, 0)``, its plane + parallax offset (``Calibration.positions_m``),
and maps reference pixels of the object plane ``z = d`` to its own by ``H_k⁻¹`` (its calibrated homography,
camera → reference). For a pinhole K R_k (X − c_k), points of that plane satisfy
``K⁻¹ H_k⁻¹ K ∝ R_k (I − c_k e_zᵀ / d)``, so ``R_k`` is the rotation nearest ``K⁻¹ H_k⁻¹ K (I + c_k e_zᵀ / d)``.
Lens distortion is not calibrated here: a host-side camera has none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.calibration.file import Calibration

__all__ = ["PinholeCamera", "host_cameras", "nearest_rotation"]


@dataclass(frozen=True)
class PinholeCamera:
    """One camera's geometry: ``K`` (3×3, pixels, pixel (0, 0)'s centre at (0.5, 0.5)), ``R`` world → camera,
    ``center_m`` its centre of projection (world, m), ``k1`` its radial distortion (Brown's k1, normalised
    coordinates: x_d = x_u (1 + k1 r²))."""

    index: int
    K: np.ndarray
    R: np.ndarray
    center_m: np.ndarray
    k1: float = 0.0

    @property
    def t(self) -> np.ndarray:
        """World → camera translation: x_cam = R x_world + t."""
        return -self.R @ self.center_m

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """World points (N, 3) → pixel coordinates (N, 2), without distortion."""
        uvw = (np.asarray(points_m, float) @ self.R.T + self.t) @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation nearest ``M`` in the Frobenius norm (SVD; a reflection turned into a rotation)."""
    U, _, Vt = np.linalg.svd(M)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    return R


def host_cameras(cal: Calibration, focal_length_px: float, resolution: tuple[int, int]) -> dict[int, PinholeCamera]:
    """Every calibrated camera's :class:`PinholeCamera` in the reference camera's frame, from the calibration's
    homographies and plane + parallax positions and the lens's nominal focal length (pixels at
    ``resolution``); a :class:`SensorError` when the calibration has no plane + parallax or object distance."""
    if not cal.positions_m or not cal.object_distance_m:
        raise SensorError("the calibration has no plane + parallax positions or object distance: the cameras' "
                          "poses cannot be known; calibrate again with camarray calibrate DIR --new")
    w, h = resolution
    K = np.array([[focal_length_px, 0.0, w / 2], [0.0, focal_length_px, h / 2], [0.0, 0.0, 1.0]])
    K_inv, d = np.linalg.inv(K), float(cal.object_distance_m)
    cameras = {}
    for k, H in sorted(cal.homographies.items()):
        if k not in cal.positions_m and k != cal.reference:
            continue
        c = np.zeros(3) if k == cal.reference else np.array([*cal.positions_m[k], 0.0])
        M = K_inv @ np.linalg.inv(H) @ K @ (np.eye(3) + np.outer(c, [0.0, 0.0, 1.0]) / d)
        cameras[k] = PinholeCamera(k, K, nearest_rotation(M / np.cbrt(np.linalg.det(M))), c)
    return cameras
