"""Confidence-weighted multi-band blending of float images into a mosaic (SIG05 §4.1: "we modified Autostitch
... the output of the blending is a floating point image ... replacing the weights for the multi-band blend
with a confidence measure"). OpenCV's ``cv2.detail.MultiBandBlender`` takes 8- and 16-bit images only, hence
this one; the caller blends *log* irradiance, so that the bands of a 10⁵ dynamic range cannot ring negative.

The method is Burt & Adelson's multiresolution spline (1983, "A multiresolution spline with application to
image mosaics", ACM TOG 2(4)) in Brown & Lowe's form (2007, "Automatic panoramic image stitching using
invariant features", IJCV 74(1), §6): every image's Laplacian pyramid is blended band by band with its weight
blurred to that band's scale, B_l = Σ_k W_kl·L_kl / Σ_k W_kl, and the blended pyramid is collapsed. Low
frequencies thus cross a seam over ~2^(l+1) px, fine detail over ~2 px.

**The weights are the caller's.** Brown & Lowe make the level-0 weight winner-take-all (1 where an image has
the highest confidence, 0 elsewhere); that needs every image's confidence before the first is blended, so the
caller builds it (e.g. a first pass keeping the mosaic's per-pixel maximum confidence, a second feeding
``weight = confidence >= maximum``) or passes soft weights. :class:`MultiBandBlender` is one pass; it holds
per level only Σ W·L and Σ W over the (padded) mosaic in float32, never the images.

Per fed image (:meth:`MultiBandBlender.feed`):

1. **Alignment.** The image is placed on a canvas whose corners are multiples of 2^bands in the mosaic and
   which extends :data:`MARGIN_UNITS`·2^bands px beyond it, so that every image's level-l grid is the
   mosaic's level-l grid and no blurred weight reaches the canvas's (reflected) border. The accumulators are
   padded alike around the mosaic, so an image reaching past the mosaic's edge reconstructs exactly up to it.
2. **Filling.** Outside the mask the canvas takes the nearest known pixel's value, so the coarse bands near the
   image's edge do not pull toward 0, a constant offset between images stays a constant, and two crops of
   one scene fill alike along their common edges (of the fills tried it left the least error; push-pull, the
   normalised Gaussian pyramid pulled back up, is smoother but draws on the whole crop).
3. **Pyramids.** Gaussian pyramid of the weight (0 outside the mask; ``cv2.pyrDown``), Laplacian pyramid
   L_l = G_l − pyrUp(G_{l+1}) of the filled image, the last level the lowpass G_bands itself.
4. **Trust in the data (ours).** A band coefficient whose support (6·2^l − 2 px, chessboard, for a Laplacian
   level; 2^(l+1) − 2 for the lowpass) reaches outside the mask was made partly of the fill. Its weight is
   multiplied by :data:`FILL_FLOOR` (rising to 1 over 2^(l+1) px further inside), and further by
   ((depth + 1)/(support + 1))^:data:`DEPTH_POWER` the shallower it lies. Where another image's coefficient
   is made of data alone, that one is used: crops of one scene blend to that scene exactly, and a coarse band
   is not extrapolated across a seam. Where every image's coefficient is partly filled (overlaps narrower
   than ~12·2^l px, and within ~6·2^bands px of where the mosaic's coverage ends inside an overlap) the one
   lying deepest in its image counts most; there the fill shows (2×3 crops of 700×550 of a textured scene:
   0.14 % rms over the mosaic at 50 % overlap, 0.24 % at 10 %, 0.1 in log at worst, at the coverage's edge).
5. **Accumulation** of W_l·L_l and W_l into the mosaic's level l, at the corner scaled by 2^−l, clipped.

:meth:`MultiBandBlender.result` divides each level, fills the lowpass where no weight reached it (nearest),
collapses and crops. An image affects the result at most :func:`reach_px` = 2^(bands+2) − 4 px (chessboard)
from where its weight is positive. The result is NaN where no fed mask covered the pixel, and where no
positive weight was near enough for the lowpass (~2^(bands+1) px).

Cost (5 bands, 2 cores): a 4400×2300 mosaic holds 234 MiB of accumulators; feeding a 700×550 image takes
~70 ms and ~45 MiB more for the while; :meth:`~MultiBandBlender.result` ~1 s and ~300 MiB more.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MultiBandBlender", "multiband_blend", "reach_px", "BANDS", "FILL_FLOOR", "DEPTH_POWER", "MARGIN_UNITS",
           "WEIGHT_MIN"]

#: pyramid levels below full resolution (the lowpass is level BANDS): the finest band's seam is ~2 px wide, the
#: coarsest's 2^(BANDS+1) ≈ 64 px; Brown & Lowe used 5–7 bands, the narrowest 1 px (IJCV 2007 §6)
BANDS = 5
FILL_FLOOR = 1e-6  #: weight factor of a band coefficient made partly of filled (extrapolated) values
#: how steeply a partly filled coefficient's weight falls with the fill in its support (8: least error from
#: the fill of overlapping crops of one scene at 10 and 50 % overlap, among 0.5–32)
DEPTH_POWER = 8
MARGIN_UNITS = 2  #: canvas and mosaic padding, in units of 2^bands px: ≥ the lowpass's reach, 2^(bands+1) px
#: the least positive weight a coefficient gets (float32 stays normal: a single image's bands divide exactly)
WEIGHT_MIN = 1e-30


def reach_px(bands: int = BANDS) -> int:
    """How far (px, chessboard) beyond its positive weight an image can change the blend: its weight's spread
    at the coarsest level plus that level's spread in the collapse, 2·(2^(bands+1) − 2)."""
    return 2 ** (bands + 2) - 4


class MultiBandBlender:
    """Accumulates images into a ``size`` = (W, H) mosaic's ``bands`` + 1 pyramid levels; see the module."""

    def __init__(self, size: tuple[int, int], bands: int = BANDS):
        if bands < 0 or int(bands) != bands:
            raise ValueError(f"bands must be a non-negative integer, not {bands!r}")
        W, H = (int(v) for v in size)
        if W <= 0 or H <= 0:
            raise ValueError(f"the mosaic's size must be positive, not {size!r}")
        self.size, self.bands = (W, H), int(bands)
        self._unit = 2**self.bands
        self._pad = MARGIN_UNITS * self._unit  # the accumulators' origin is the mosaic's (-pad, -pad)
        wp = -(-W // self._unit) * self._unit + 2 * self._pad
        hp = -(-H // self._unit) * self._unit + 2 * self._pad
        shapes = [(hp >> lv, wp >> lv) for lv in range(self.bands + 1)]
        self._num = [np.zeros((*s, 3), np.float32) for s in shapes]
        self._den = [np.zeros(s, np.float32) for s in shapes]
        self._covered = np.zeros((H, W), bool)

    def feed(self, image: np.ndarray, weight: np.ndarray, mask: np.ndarray, corner: tuple[int, int]) -> None:
        """Adds ``image`` (h, w, 3) float (log irradiance) with ``weight`` (h, w) ≥ 0 (its confidence, relative:
        down to ~1e-16 of the largest), defined where ``mask`` (h, w) is true (and the image finite), its top-left
        pixel at mosaic pixel ``corner`` = (x0, y0); it may reach past the mosaic (the rest is clipped)."""
        import cv2  # noqa: PLC0415

        image = np.asarray(image, np.float32)
        h, w = image.shape[:2]
        if image.shape != (h, w, 3) or np.shape(weight) != (h, w) or np.shape(mask) != (h, w):
            raise ValueError(f"image {image.shape}, weight {np.shape(weight)} and mask {np.shape(mask)} must "
                             "be (h, w, 3), (h, w) and (h, w)")
        valid = np.asarray(mask).astype(bool) & np.isfinite(image).all(axis=2)
        weight = np.where(valid, np.asarray(weight, np.float32), np.float32(0))
        if not (np.isfinite(weight).all() and (weight >= 0).all()):
            raise ValueError("the weight must be finite and ≥ 0 inside the mask")
        if not valid.any():
            return
        x0, y0 = (int(v) for v in corner)
        u = self._unit
        ox, oy = (x0 // u - MARGIN_UNITS) * u, (y0 // u - MARGIN_UNITS) * u  # the canvas's corner in the mosaic
        cw = (-(-(x0 + w) // u) + MARGIN_UNITS) * u - ox
        ch = (-(-(y0 + h) // u) + MARGIN_UNITS) * u - oy
        inside = (slice(y0 - oy, y0 - oy + h), slice(x0 - ox, x0 - ox + w))
        canvas = np.zeros((ch, cw, 3), np.float32)
        canvas[inside] = np.where(valid[..., None], image, np.float32(0))
        known = np.zeros((ch, cw), np.float32)
        known[inside] = valid
        gauss = [_nearest_fill(canvas, known)]
        wts = [np.zeros((ch, cw), np.float32)]
        wts[0][inside] = weight
        for _ in range(self.bands):
            gauss.append(cv2.pyrDown(gauss[-1]))
            wts.append(cv2.pyrDown(wts[-1]))
        depth = cv2.distanceTransform(known.astype(np.uint8), cv2.DIST_C, 3)  # to the nearest unknown pixel
        for lv in range(self.bands + 1):
            s = 2**lv
            if lv < self.bands:
                band = gauss[lv] - cv2.pyrUp(gauss[lv + 1], dstsize=gauss[lv].shape[1::-1])
                support = 6 * s - 2
            else:
                band, support = gauss[lv], 2 * s - 2
            wl = wts[lv] * _trust(depth[::s, ::s], support, s)
            wl = np.where(wl > 0, np.maximum(wl, WEIGHT_MIN), 0).astype(np.float32)
            num, den = self._num[lv], self._den[lv]
            acc, own = _overlap((oy + self._pad) // s, (ox + self._pad) // s, wl.shape, den.shape)
            if acc is None:  # the canvas is outside the padded mosaic (at every level alike)
                continue
            num[acc] += wl[own][..., None] * band[own]
            den[acc] += wl[own]
        acc, own = _overlap(y0, x0, (h, w), self._covered.shape)
        if acc is not None:
            self._covered[acc] |= valid[own]

    def result(self) -> np.ndarray:
        """The blend: (H, W, 3) float32, NaN where no fed image's mask reached, or no positive weight came
        within the lowpass's reach."""
        import cv2  # noqa: PLC0415

        W, H = self.size
        lowpass = self._den[-1] > 0
        if not lowpass.any():
            return np.full((H, W, 3), np.nan, np.float32)
        out = _nearest_fill(_normalised(self._num[-1], self._den[-1]), lowpass)
        reached = lowpass.astype(np.float32)
        for num, den in zip(reversed(self._num[:-1]), reversed(self._den[:-1]), strict=True):
            out = cv2.pyrUp(out, dstsize=den.shape[::-1])
            out += _normalised(num, den)
            reached = cv2.pyrUp(reached, dstsize=den.shape[::-1])
        p = self._pad
        out, reached = out[p:p + H, p:p + W], reached[p:p + H, p:p + W]
        return np.where((self._covered & (reached > 0))[..., None], out, np.float32(np.nan))


def multiband_blend(images, weights, masks, corners, size: tuple[int, int], bands: int = BANDS) -> np.ndarray:
    """Feeds every (image, weight, mask, corner) to one :class:`MultiBandBlender` of ``size`` = (W, H) and
    returns its result."""
    blender = MultiBandBlender(size, bands)
    for args in zip(images, weights, masks, corners, strict=True):
        blender.feed(*args)
    return blender.result()


def _normalised(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Σ W·L / Σ W where Σ W > 0, else 0."""
    return np.divide(num, den[..., None], out=np.zeros_like(num), where=(den > 0)[..., None])


def _trust(depth: np.ndarray, support: int, s: int) -> np.ndarray:
    """The weight factor (float64) of band coefficients ``depth`` px (chessboard) inside the mask, ``support``
    px their radius, ``s`` px the level's spacing: made of data alone, from :data:`FILL_FLOOR` at the support up
    to 1 over 2·s px deeper; partly filled, FILL_FLOOR·((depth + 1)/(support + 1))^DEPTH_POWER."""
    inside = np.clip((depth - support) / (2 * s), 0, 1)
    return np.where(depth > support, FILL_FLOOR + (1 - FILL_FLOOR) * inside,
                    FILL_FLOOR * ((depth + 1.0) / (support + 1)) ** DEPTH_POWER)


def _overlap(y: int, x: int, shape: tuple[int, ...], limit: tuple[int, ...]):
    """The slices of an array of ``shape`` placed at (y, x) in one of ``limit``, and of itself, that overlap;
    (None, None) if none do."""
    y0, x0 = max(y, 0), max(x, 0)
    y1, x1 = min(y + shape[0], limit[0]), min(x + shape[1], limit[1])
    if y1 <= y0 or x1 <= x0:
        return None, None
    return (slice(y0, y1), slice(x0, x1)), (slice(y0 - y, y1 - y), slice(x0 - x, x1 - x))


def _nearest_fill(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``values`` (h, w, 3) where ``known`` (h, w), elsewhere the nearest known pixel's (Euclidean)."""
    from scipy.ndimage import distance_transform_edt  # noqa: PLC0415

    if known.all():
        return values
    iy, ix = distance_transform_edt(~known.astype(bool), return_distances=False, return_indices=True)
    return values[iy, ix]
