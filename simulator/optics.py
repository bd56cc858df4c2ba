"""What a real lens does to the light the pinhole render gives: blur and veiling glare (SIG05 §4.1: one of the
array's cameras resolves "about 400 pixels horizontally, not 640", and the mosaic's contrast "is noticeably
worse" than a good camera's, "due to light leakage and aberrations in the lenses").

The render is an ideal pinhole; :func:`apply_optics` turns each camera frame into the irradiance on its sensor:

    E = (1 − g)·(L_d ⊛ PSF) + g·(L_d ⊛ G)

* **radial distortion** (Brown's model, first term): the lens images the pinhole's point x_u (normalised
  image coordinates, about the principal point) at x_d = x_u·(1 + k1·|x_u|²). L_d is the render resampled
  so (Lanczos); k1 ≥ 0, the pincushion of a telephoto lens, so every distorted pixel sees inside the render;

* the **PSF**, the lens's aberrations and defocus: a Gaussian of σ ``blur_sigma_px``;
* **veiling glare**, light scattered inside the lens and off its barrel: a share ``g`` (``glare_fraction``) of
  the light spread over the image by a long-tailed kernel G(r) ∝ (1 + (r/s)²)^(−3/2) of core radius s
  (``glare_scale_px``), whose r⁻³ tail is the classic shape of lens flare's veil (the point-spread tails that
  Talvala et al. 2007, "Veiling glare in high dynamic range imaging", measured). Only light inside the view
  scatters: the sun or a sky outside the frame adds no veil here (a documented limit).

Each camera's lens draws its own values around its model's (:class:`simulator.config.LensConfig`); they are the
rig's truth (``rig.json``), never read by the pipeline, which measures them on a chart
(:mod:`pipeline.mosaic.lens`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["LensOptics", "apply_optics", "distort", "glare_kernel"]

GLARE_TAIL_POWER = 1.5  #: G(r) ∝ (1 + (r/s)²)^(−1.5): a tail ∝ r⁻³ (Talvala et al. 2007, fig. 3's glare PSFs)


@dataclass(frozen=True)
class LensOptics:
    """One camera's lens, at the rig's resolution: blur σ (px), the glare's share of the light and its kernel's
    core radius (px), its radial distortion. All zero: an ideal lens."""

    blur_sigma_px: float = 0.0
    glare_fraction: float = 0.0
    glare_scale_px: float = 0.0
    radial_k1: float = 0.0  #: Brown's k1, normalised image coordinates (x / focal length)

    @property
    def ideal(self) -> bool:
        return self.blur_sigma_px == 0 and self.glare_fraction == 0 and self.radial_k1 == 0


def glare_kernel(shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """The glare kernel G on a (2H, 2W) grid of offsets, wrapped (offset 0 at [0, 0]), summing to 1: every
    offset a frame of (H, W) can scatter light over."""
    h, w = shape
    dy = np.fft.fftfreq(2 * h, 1.0 / (2 * h))[:, None]
    dx = np.fft.fftfreq(2 * w, 1.0 / (2 * w))[None, :]
    g = (1.0 + (dx**2 + dy**2) / scale_px**2) ** -GLARE_TAIL_POWER
    return g / g.sum()


@lru_cache(maxsize=8)
def _glare_otf(shape: tuple[int, int], scale_px: float) -> np.ndarray:
    from scipy import fft  # noqa: PLC0415

    return fft.rfft2(glare_kernel(shape, scale_px).astype(np.float32))


def veil(image: np.ndarray, scale_px: float) -> np.ndarray:
    """L ⊛ G (H, W[, C]): the frame's light spread by the glare kernel (zero outside the frame: no light from
    beyond it)."""
    from scipy import fft  # noqa: PLC0415

    h, w = image.shape[:2]
    otf = _glare_otf((h, w), float(scale_px))
    planes = np.asarray(image, np.float32)
    planes = planes[..., None] if planes.ndim == 2 else planes
    spectrum = fft.rfft2(planes, s=(2 * h, 2 * w), axes=(0, 1), workers=-1) * otf[..., None]
    out = fft.irfft2(spectrum, s=(2 * h, 2 * w), axes=(0, 1), workers=-1)[:h, :w]
    return out[..., 0] if image.ndim == 2 else out


def apply_optics(image: np.ndarray, optics: LensOptics, K: np.ndarray | None = None) -> np.ndarray:
    """The sensor's irradiance (H, W, C) behind ``optics`` from the pinhole render ``image``, same dtype; ``K``
    the camera's intrinsics (needed for distortion)."""
    if optics.ideal:
        return image
    import cv2  # noqa: PLC0415

    light = np.asarray(image, np.float64)
    if optics.radial_k1:
        if K is None:
            raise ValueError("radial distortion needs the camera's K")
        light = distort(light, optics.radial_k1, K)
    sharp = (cv2.GaussianBlur(light, (0, 0), optics.blur_sigma_px, borderType=cv2.BORDER_REFLECT)
             if optics.blur_sigma_px > 0 else light)
    g = optics.glare_fraction
    out = (1 - g) * sharp + g * veil(light, optics.glare_scale_px) if g > 0 else sharp
    return out.astype(image.dtype)


DISTORTION_ITERATIONS = 8  #: fixed-point steps inverting x_d = x_u·(1 + k1·r_u²) (each gains ~k1·r² ≈ 0.01)


def distort(image: np.ndarray, k1: float, K: np.ndarray) -> np.ndarray:
    """The pinhole ``image`` as a lens of radial distortion ``k1`` images it: each output pixel's centre x_d
    takes the render at x_u, the solution of x_d = x_u·(1 + k1·|x_u|²) (Lanczos-4 resampling, ≥ 0)."""
    import cv2  # noqa: PLC0415

    h, w = image.shape[:2]
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    xd, yd = (u - cx) / f, (v - cy) / f
    xu, yu = xd.copy(), yd.copy()
    for _ in range(DISTORTION_ITERATIONS):
        scale = 1.0 + k1 * (xu * xu + yu * yu)
        xu, yu = xd / scale, yd / scale
    map_x = (f * xu + cx - 0.5).astype(np.float32)
    map_y = (f * yu + cy - 0.5).astype(np.float32)
    out = cv2.remap(np.asarray(image, np.float32), map_x, map_y, cv2.INTER_LANCZOS4, borderMode=cv2.BORDER_REFLECT)
    return np.maximum(out, 0).astype(np.float64)
