"""Shared background: a large procedural brick wall (or plain wall) facing the array."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .base import Material, SceneObject
from .geometry import rectangle

__all__ = ["cover_size_m", "brick_texture", "make_backdrop", "BACKDROP_ID"]

BACKDROP_ID = 2

# Field of view to cover — a property of the intended viewer, used only to size
# walls: 640 × 480 px of 6.2 µm behind a 6 mm lens (Wilburn et al. 2005)
# → 2·atan(640·6.2e-6 / 2 / 6e-3) = 36.6° × 27.9°.
COVER_HFOV_RAD = 2 * np.arctan(640 * 6.2e-6 / 2 / 6e-3)
COVER_VFOV_RAD = 2 * np.arctan(480 * 6.2e-6 / 2 / 6e-3)
COVER_ARRAY_HALF_SPAN_M = 0.13  # m; the array's cameras lie within ±0.13 m of its centre
COVER_MARGIN = 1.25  # safety factor on the covered size (dimensionless)

BRICK_M = (0.215, 0.065)  # m; standard UK/EU brick face 215 × 65 mm
MORTAR_M = 0.010  # m; standard 10 mm mortar joint
TEXELS_PER_M = 256  # ≈ 4 mm texels: a camera pixel covers 6.2 µm·4.5 m/6 mm ≈ 4.7 mm at 4.5 m
TEXTURE_SEED = 20050701  # fixed seed: the wall is the same in every run


def cover_size_m(distance_m: float, margin: float = COVER_MARGIN) -> tuple[float, float]:
    """(width, height) in metres a plane at ``distance_m`` needs to fill every view."""
    half_w = distance_m * np.tan(COVER_HFOV_RAD / 2) + COVER_ARRAY_HALF_SPAN_M
    half_h = distance_m * np.tan(COVER_VFOV_RAD / 2) + COVER_ARRAY_HALF_SPAN_M
    return float(2 * half_w * margin), float(2 * half_h * margin)


@lru_cache(maxsize=4)
def brick_texture(width_m: float, height_m: float) -> np.ndarray:
    """Deterministic (H, W, 3) float32 linear-sRGB reflectance of a brick wall.

    Running bond, per-brick colour variation, fine per-texel grain and light
    grey mortar: detail at every scale from 4 mm to 0.2 m for visible parallax.
    Row 0 is the top of the wall (v = 0), column 0 its left (u = 0). Read-only.
    """
    rng = np.random.default_rng(TEXTURE_SEED)
    w, h = round(width_m * TEXELS_PER_M), round(height_m * TEXELS_PER_M)
    x = (np.arange(w) + 0.5)[None, :] / TEXELS_PER_M
    y = (np.arange(h) + 0.5)[:, None] / TEXELS_PER_M
    pitch_x, pitch_y = BRICK_M[0] + MORTAR_M, BRICK_M[1] + MORTAR_M
    row = np.floor(y / pitch_y).astype(int)
    xs = x + 0.5 * pitch_x * (row % 2)  # running bond: alternate rows shifted half a brick
    col = np.floor(xs / pitch_x).astype(int)
    mortar = ((xs % pitch_x) < MORTAR_M) | ((y % pitch_y) < MORTAR_M)
    n_rows, n_cols = row.max() + 1, col.max() + 1
    brick_rgb = np.array([0.55, 0.27, 0.17]) * rng.uniform(0.6, 1.4, (n_rows, n_cols, 1))
    brick_rgb += rng.uniform(-0.05, 0.05, (n_rows, n_cols, 3))
    img = brick_rgb[row, col] * rng.uniform(0.85, 1.15, (h, w, 1))
    img[mortar] = 0.55 * rng.uniform(0.9, 1.1, (int(mortar.sum()), 1))
    out = np.clip(img, 0.02, 0.9).astype(np.float32)
    out.setflags(write=False)
    return out


def make_backdrop(
    distance_m: float,
    textured: bool = True,
    rgb: tuple[float, float, float] = (0.3, 0.3, 0.3),
    object_id: int = BACKDROP_ID,
    name: str = "backdrop",
) -> SceneObject:
    """Static wall at z = ``distance_m`` facing the array, sized by :func:`cover_size_m`.

    ``textured``: the brick wall (bilinear); otherwise plain diffuse ``rgb``.
    """
    w, h = cover_size_m(distance_m)
    mesh = rectangle(w, h, (0.0, 0.0, distance_m))
    tex = brick_texture(round(w, 3), round(h, 3)) if textured else None
    mat = Material(kind="diffuse", rgb=rgb, texture=tex)
    return SceneObject(name, object_id, mesh.vertices, mesh.faces, mat, uv=mesh.uv)
