"""Procedural reflectance textures with detail at every scale: what a feature matcher needs to find on a
surface wherever a camera looks (the vista's grass and foliage, the registration wall)."""

from __future__ import annotations

import numpy as np

__all__ = ["fractal_noise", "scatter_spots", "ROUGHNESS"]

ROUGHNESS = 0.8  #: each finer octave of the fractal keeps this share of the coarser one's contrast


def fractal_noise(shape: tuple[int, int], rng: np.random.Generator, roughness: float = ROUGHNESS) -> np.ndarray:
    """Noise with detail at every scale down to two texels, in [0, 1]: random grids from 4 cells across up,
    doubling, resized and summed (each octave ``roughness`` of the one before)."""
    import cv2  # noqa: PLC0415

    h, w = shape
    out = np.zeros(shape, np.float32)
    n, amplitude = 4, 1.0
    while n <= max(h, w) // 2:
        grid = rng.uniform(-1, 1, (max(2, n * h // max(h, w)), max(2, n * w // max(h, w)))).astype(np.float32)
        out += cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC) * amplitude
        n, amplitude = 2 * n, amplitude * roughness
    return (out - out.min()) / (out.max() - out.min())


def scatter_spots(img: np.ndarray, rng: np.random.Generator, radius_m: float, texels_per_m: float,
                  area_per_spot_m2: float = 0.3) -> None:
    """Scatter dark and pale spots of up to ``radius_m`` over ``img`` (H, W, C; ``texels_per_m``), in place, one
    per ``area_per_spot_m2``: blobs a few pixels across in a camera's view (stones and tufts, clumps of
    leaves), what features are found on."""
    import cv2  # noqa: PLC0415

    h, w = img.shape[:2]
    count = int(h * w / texels_per_m**2 / area_per_spot_m2)
    xs, ys = rng.uniform(0, w, count).astype(int), rng.uniform(0, h, count).astype(int)
    radii = (rng.uniform(0.25, 1.0, count) * radius_m * texels_per_m).astype(int) + 1
    shades = rng.choice([0.25, 2.2], count) * rng.uniform(0.8, 1.2, count)
    for x, y, r, g in zip(xs, ys, radii, shades, strict=True):
        y0, y1, x0, x1 = max(y - r, 0), min(y + r + 1, h), max(x - r, 0), min(x + r + 1, w)
        patch = img[y0:y1, x0:x1]
        disc = np.zeros(patch.shape[:2], np.uint8)
        cv2.circle(disc, (x - x0, y - y0), r, 1, -1)
        patch[disc.astype(bool)] *= g
