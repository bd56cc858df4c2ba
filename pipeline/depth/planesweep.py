"""Plane-sweep stereo over the calibrated array (Collins 1996; as synthetic-aperture focusing, Vaish et al.
2006): the baseline depth method of ``camarray depth``.

For each of ``planes`` fronto-parallel depths, evenly spaced in 1/Z between ``near_m`` and ``far_m``, every
camera's frame is warped into the reference view by the plane + parallax homography that focuses the array on
that depth (:func:`pipeline.aperture.refocus.refocus_homographies`). Where the scene lies at that depth the
views agree; the cost is their per-pixel variance (mean over the colour channels, over the cameras that see
the pixel), averaged over a ``window`` × ``window`` box. Each pixel takes the depth of least cost, refined to a
fraction of a plane step by a parabola through its neighbours (in 1/Z). Host data only: the calibration and the
streamed frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.aperture.refocus import FocalPlane, refocus_homographies, warp_views
from pipeline.calibration.file import Calibration

__all__ = ["SweepConfig", "DEFAULT_SWEEP", "plane_sweep"]


@dataclass(frozen=True)
class SweepConfig:
    """The sweep: depths as multiples of the object plane's distance Z0 (``near`` · Z0 … ``far`` · Z0), the
    number of planes, the cost window (pixels, odd) and the fewest cameras that must see a pixel."""

    near: float = 0.5
    far: float = 4.0
    planes: int = 64
    window: int = 7
    min_views: int = 2

    def __post_init__(self) -> None:
        if not (0 < self.near < self.far) or self.planes < 3 or self.window < 1 or self.window % 2 == 0:
            raise SensorError(f"a plane sweep needs 0 < near < far, 3 or more planes and an odd window; got "
                              f"near {self.near}, far {self.far}, {self.planes} planes, window {self.window}")


DEFAULT_SWEEP = SweepConfig()


def plane_sweep(images: dict[int, np.ndarray], cal: Calibration, cfg: SweepConfig = DEFAULT_SWEEP,
                progress=lambda planes: planes) -> tuple[np.ndarray, np.ndarray]:
    """The reference view's depth (H, W), m (NaN where fewer than ``min_views`` cameras see a pixel at the
    best plane), and its cost (H, W), from one colour-corrected frame per calibrated camera (float DN).
    ``progress`` wraps the loop over the planes."""
    import cv2  # noqa: PLC0415

    h, w = next(iter(images.values())).shape[:2]
    z0 = float(cal.object_distance_m)
    inverse = np.linspace(1 / (cfg.near * z0), 1 / (cfg.far * z0), cfg.planes)  # near → far, even in 1/Z
    cost = np.empty((cfg.planes, h, w), np.float32)
    seen = np.empty((cfg.planes, h, w), bool)
    for i in progress(range(cfg.planes)):
        views, valid = warp_views(images, refocus_homographies(cal, FocalPlane(1 / inverse[i]), (w, h)), (w, h))
        n = valid.sum(0)
        with np.errstate(invalid="ignore"):
            variance = np.nanvar(views, axis=0).mean(-1)
        variance = np.where(n >= cfg.min_views, variance, np.nan).astype(np.float32)
        known = np.isfinite(variance)
        total = cv2.boxFilter(np.where(known, variance, 0).astype(np.float32), -1, (cfg.window,) * 2,
                              normalize=False, borderType=cv2.BORDER_REPLICATE)
        count = cv2.boxFilter(known.astype(np.float32), -1, (cfg.window,) * 2, normalize=False,
                              borderType=cv2.BORDER_REPLICATE)
        with np.errstate(invalid="ignore", divide="ignore"):
            cost[i] = np.where(count > 0, total / count, np.inf)
        seen[i] = known
    best = np.argmin(cost, axis=0)
    rows, cols = np.indices(best.shape)
    inner = np.clip(best, 1, cfg.planes - 2)
    c0, c1, c2 = (cost[inner + o, rows, cols] for o in (-1, 0, 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.where((best == inner) & np.isfinite(c0 + c1 + c2) & (c0 - 2 * c1 + c2 > 0),
                          0.5 * (c0 - c2) / (c0 - 2 * c1 + c2), 0.0)
    step = inverse[1] - inverse[0]
    inv_depth = inverse[best] + np.clip(offset, -0.5, 0.5) * step
    depth = np.where(seen[best, rows, cols], 1 / inv_depth, np.nan)
    return depth.astype(np.float32), cost[best, rows, cols]
