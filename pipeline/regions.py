"""Image regions the papers measure in: the one home of "the centre third" (CVPR04 §4).

CVPR04 §4 judges the alignment and the retiming "in the center third of the image"; calibration measures
its white card there, and scoring reports PSNR and timing errors there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CENTRE_FRACTION", "centre_third", "central_grid"]

CENTRE_FRACTION = 1 / 3  #: the central third of each image axis (CVPR04 §4)


def centre_third(resolution: tuple[int, int]) -> tuple[slice, slice]:
    """(rows, columns) slices of the centre third of a ``(width, height)`` image."""
    w, h = resolution
    return slice(h // 3, 2 * h // 3), slice(w // 3, 2 * w // 3)


def central_grid(resolution: tuple[int, int], fraction: float = CENTRE_FRACTION, n: int = 15) -> np.ndarray:
    """(n², 2) pixel positions on a grid over the central ``fraction`` of the image (the paper's
    'centre third', CVPR04 §4)."""
    w, h = resolution
    xs = np.linspace(w * (1 - fraction) / 2, w * (1 + fraction) / 2, n)
    ys = np.linspace(h * (1 - fraction) / 2, h * (1 + fraction) / 2, n)
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
