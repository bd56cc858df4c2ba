"""Evaluation against ground truth — the one place that holds both (``shared/ARCHITECTURE.md``).

Everything here takes the truth as an explicit argument (the rig's true
cameras, true homographies); reconstruction code never imports this module.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometric import apply_homography

__all__ = ["homography_error_px", "central_grid"]


def central_grid(resolution: tuple[int, int], fraction: float = 1 / 3, n: int = 15) -> np.ndarray:
    """(n², 2) pixel positions on a grid over the central ``fraction`` of the image (the paper's
    'centre third', CVPR04 §4)."""
    w, h = resolution
    xs = np.linspace(w * (1 - fraction) / 2, w * (1 + fraction) / 2, n)
    ys = np.linspace(h * (1 - fraction) / 2, h * (1 + fraction) / 2, n)
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)


def homography_error_px(H_est: np.ndarray, H_true: np.ndarray, points: np.ndarray) -> dict:
    """RMS and max distance (reference pixels) between the estimated and true mappings of ``points``."""
    d = np.linalg.norm(apply_homography(H_est, points) - apply_homography(H_true, points), axis=1)
    return {"rms_px": float(np.sqrt(np.mean(d**2))), "max_px": float(d.max())}
