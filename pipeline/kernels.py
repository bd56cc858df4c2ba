"""Compiled reconstruction: colour correction, warp, per-pixel exposure times and slicing in one Dr.Jit kernel.

:func:`pipeline.highspeed.volume.align` + :func:`pipeline.highspeed.volume.slice_volume` (the NumPy reference) build an
aligned float volume of every frame — images, sample times, validity — and then resample it along planes of
constant time. :class:`SliceKernel` computes the same output frames one at a time from the 8-bit frames
themselves, never materialising that volume. For each output instant t and reference pixel p it

1. finds the two samples whose exposure times bracket t at p. A sample's time is its frame's nominal trigger +
   (source row − ½) · row time + exposure / 2, from the source position of p under the frame's homography.
   Frames are staggered in time, so only a few can bracket t anywhere in the image: the kernel scans the
   frames whose time range over the image lies within ``window_s`` of t, and a pixel whose bracket it cannot
   prove from them (t near the ends of the capture, a gap in the samples) is scanned again over every frame;
2. fetches each of the two samples by bilinear interpolation of the source frame at p's source position —
   every tap through the camera's LUTs and colour matrix first (and, with the flat-field switch, its flat
   field: ``Calibration.correct``), as the reference calibrates before it warps — missing (NaN) when the taps leave the source (:func:`pipeline.highspeed.volume.taps_inside`: the
   reference's own rule, not OpenCV's border) or p's source position lies outside the image;
3. blends them linearly in time (clamped at the ends), falling back to the other sample where one is missing.

Same arithmetic as the reference in the same precision (float64 positions, times and blends; float32
interpolation, as OpenCV's ``warpPerspective`` does on float32 images), so the frames agree to within
float32 rounding: ``tests/test_kernels.py`` checks the maximum absolute difference (≤ 1e-3 DN).

The kernels run on the Dr.Jit back end of the requested Mitsuba variant (:mod:`common.jit`): LLVM by default,
which needs a libLLVM ≥ 16 in ``DRJIT_LIBLLVM_PATH`` before Dr.Jit is imported (``docs/notes/mitsuba.md``);
CUDA with ``CAMARRAY_VARIANT=cuda_ad_rgb``. Without either, use the NumPy reference.
"""

from __future__ import annotations

import numpy as np

from common.jit import jit_arrays
from pipeline.calibration.flatfield import expand_flat_field
from pipeline.highspeed.volume import SNAP_PX, nominal_trigger_s, opencv_homography, usable_frames

__all__ = ["SliceKernel", "RefocusKernel", "WINDOW_FRAMES"]

WINDOW_FRAMES = 4.0  #: the candidate window either side of an instant, in high-speed frame times (1/h)


def _dr():
    """Dr.Jit and its arrays on the back end that :mod:`common.jit` chooses (LLVM unless asked for CUDA)."""
    return jit_arrays()


def _owned(array_type, values):
    """A Dr.Jit array holding its own copy of ``values``. Dr.Jit's LLVM arrays built from a NumPy array
    alias its buffer instead of copying it: once the NumPy array is freed, the kernel would read reused
    memory. One opaque operation, evaluated while ``values`` lives, makes Dr.Jit fill a buffer of its own."""
    dr, jit = _dr()
    x = array_type(np.ascontiguousarray(values))
    x = x & dr.opaque(array_type, True) if array_type is jit.Bool else x + dr.opaque(array_type, 0)
    dr.eval(x)
    return x


def _snapped(dr, v):
    """:data:`pipeline.highspeed.volume.SNAP_PX`: a position that close to a pixel centre is that centre."""
    r = dr.round(v)
    return dr.select(dr.abs(v - r) <= SNAP_PX, r, v)


def _taps(dr, jit, m, x, y, w: int, h: int):
    """The bilinear footprint of reference pixel (x, y) (OpenCV integers) in a source image of w × h pixels,
    under the reference → source map ``m`` (9 coefficients, OpenCV convention): the top-left tap's column
    and row, the float32 weights, and whether the taps lie in the source — :func:`pipeline.highspeed.volume.
    taps_inside`'s rule on the same float64 positions."""
    wq = m[6] * x + m[7] * y + m[8]
    fx = _snapped(dr, (m[0] * x + m[1] * y + m[2]) / wq)
    fy = _snapped(dr, (m[3] * x + m[4] * y + m[5]) / wq)
    x0, y0 = dr.floor(fx), dr.floor(fy)
    ax, ay = jit.Float(fx - x0), jit.Float(fy - y0)
    inside = ((x0 >= 0) & ((x0 < w - 1) | (x0 == w - 1) & (ax == 0))
              & (y0 >= 0) & ((y0 < h - 1) | (y0 == h - 1) & (ay == 0)))
    x0 = dr.minimum(x0, w - 2)  # a zero-weight tap past the last column or row: read its neighbour
    y0 = dr.minimum(y0, h - 2)
    ax = dr.select(fx - x0 == 1, 1.0, ax)
    ay = dr.select(fy - y0 == 1, 1.0, ay)
    xi = jit.UInt32(dr.select(inside, x0, 0))
    yi = jit.UInt32(dr.select(inside, y0, 0))
    return xi, yi, ax, ay, inside


class SliceKernel:
    """Output frames of the sliced high-speed video, one instant at a time.

    ``frames``, ``calibration``, ``fps``, ``n_cameras``, ``row_time_s``, ``exposure_s`` as for
    :func:`pipeline.highspeed.volume.align`. :meth:`frame` gives the (H, W, 3) float32 DN frame at an instant.
    """

    def __init__(self, frames, calibration, fps: float, n_cameras: int, row_time_s: float, exposure_s: float):
        import cv2  # noqa: PLC0415

        dr, jit = _dr()
        self.dr, self.jit = dr, jit
        usable = usable_frames(frames, calibration, fps, n_cameras)
        self.h, self.w = h, w = usable[0][1].shape[:2]
        self.k = len(usable)
        self.hs_frame_s = 1.0 / (n_cameras * fps)
        src = np.empty((self.k, h, w), np.uint32)
        m_cv, h_inv, trig, cam_table = [], [], [], []
        cams = sorted({e["camera"] for e, _ in usable})
        row = {c: i for i, c in enumerate(cams)}
        for i, (e, rgb) in enumerate(usable):
            v = np.clip(np.asarray(rgb), 0, 255).astype(np.uint32)
            src[i] = v[..., 0] | (v[..., 1] << 8) | (v[..., 2] << 16)
            H = calibration.homographies[e["camera"]]
            m_cv.append(cv2.invert(opencv_homography(H), flags=cv2.DECOMP_LU)[1])  # as warpPerspective does
            h_inv.append(np.linalg.inv(H))
            trig.append(nominal_trigger_s(e, fps, n_cameras))
            cam_table.append(row[e["camera"]])
        self.row_time_s, self.exposure_s = row_time_s, exposure_s
        # bands of rows read out in about one high-speed frame time: a band's samples span few frames
        self.band_rows = max(1, round(self.hs_frame_s / row_time_s)) if row_time_s > 0 else h
        self.bands = -(-h // self.band_rows)
        self.trig = np.array(trig)
        self.h_inv = np.array(h_inv)
        self.t_range = self._time_ranges()
        # per band, the frames that can be among a pixel's two first (or two last) samples: always scanned,
        # so that the ends of the capture (where the output holds the first or last two samples) are decided
        # in the window too. Frame i can be second at a pixel only if its earliest time there is ≤ the
        # second-earliest latest time of all frames over the band (order statistics are monotone).
        lo, hi = self.t_range[..., 0], self.t_range[..., 1]
        second = 1 if self.k > 1 else 0
        self.first_two_by = np.sort(hi, axis=0)[second]  # (B,): after it, every pixel has two samples before
        self.last_two_from = np.sort(lo, axis=0)[::-1][second]  # (B,): before it, two samples after
        self.firsts = lo <= self.first_two_by  # (K, B)
        self.lasts = hi >= self.last_two_from
        self.src = _owned(jit.UInt32, src.ravel())
        self.m_cv = _owned(jit.Float64, np.array(m_cv).ravel())
        self.h_inv_jit = _owned(jit.Float64, self.h_inv.ravel())
        self.trig_jit = _owned(jit.Float64, self.trig)
        self.cam = _owned(jit.UInt32, np.array(cam_table, np.uint32))
        self.luts = _owned(jit.Float64, np.array([np.asarray(calibration.luts[c], np.float64) for c in cams]).ravel())
        self.ccms = _owned(jit.Float64, np.array([np.asarray(calibration.ccms[c], np.float64) for c in cams]).ravel())
        self.flats = None  # with the flat-field switch on (Calibration.correct): each camera's, and its black
        if calibration.apply_flat_fields:
            self.flats = _owned(jit.Float32, np.array([expand_flat_field(calibration.flat_fields[c], (w, h))
                                                       for c in cams], np.float32).ravel())
            self.blacks = _owned(jit.Float64, np.array([calibration.black_dn(c) for c in cams], np.float64).ravel())
        self.all_frames = _owned(jit.UInt32, np.arange(self.k, dtype=np.uint32))
        idx = dr.arange(jit.UInt32, h * w)
        self.px, self.py = jit.Float64(idx % w), jit.Float64(idx // w)  # OpenCV pixel centres (integers)
        self.band = (idx // w) // self.band_rows

    def _time_ranges(self) -> np.ndarray:
        """(K, B, 2): each frame's earliest and latest sample time over each band of rows of the reference
        image, at the band's corners — a sample's source row is a ratio of affine functions of the pixel
        whose denominator keeps its sign, so it is monotone along rows and columns."""
        edges = np.minimum(np.arange(self.bands + 1) * self.band_rows, self.h).astype(float)
        xs = np.array([0.5, self.w - 0.5])
        ys = np.stack([edges[:-1] + 0.5, edges[1:] - 0.5], 1)  # (B, 2): first and last row centre of a band
        hi = self.h_inv[:, None, None, None]  # (K, 1, 1, 1, 3, 3)
        x, y = xs[None, None, :], ys[:, :, None]  # corners: (B, 2, 2)
        den = hi[..., 2, 0] * x + hi[..., 2, 1] * y + hi[..., 2, 2]
        if not ((den > 0).all(axis=(1, 2, 3)) | (den < 0).all(axis=(1, 2, 3))).all():
            raise ValueError("a homography maps the reference image across the line at infinity; "
                             "check the calibration (camarray calibrate)")
        sy = (hi[..., 1, 0] * x + hi[..., 1, 1] * y + hi[..., 1, 2]) / den
        t = self.trig[:, None, None, None] + (sy - 0.5) * self.row_time_s + self.exposure_s / 2
        t = t.reshape(self.k, self.bands, 4)
        return np.stack([t.min(2), t.max(2)], 2)

    # --- per-sample pieces (Dr.Jit expressions over lanes) -------------------------------------------------

    def _coeff(self, table, i, k, n):
        return self.dr.gather(type(table), table, i * n + k)

    def _time(self, i, x, y, with_valid: bool = False):
        """Sample time (float64) of frame i at reference pixel (x, y) (OpenCV integers) — and, with
        ``with_valid``, whether p's source position lies in the image: the reference's ``_source_pixels`` in
        the same order."""
        dr, jit = self.dr, self.jit
        c = {k: self._coeff(self.h_inv_jit, i, k, 9) for k in (range(9) if with_valid else range(3, 9))}
        xs, ys = x + 0.5, y + 0.5
        den = c[6] * xs + c[7] * ys + c[8]
        sy = (c[3] * xs + c[4] * ys + c[5]) / den
        t = dr.gather(jit.Float64, self.trig_jit, i) + (sy - 0.5) * self.row_time_s + self.exposure_s / 2
        if not with_valid:
            return t
        sx = (c[0] * xs + c[1] * ys + c[2]) / den
        return t, (sx >= 0) & (sx < self.w) & (sy >= 0) & (sy < self.h)

    def _sample(self, i, x, y, valid):
        """(r, g, b) float32 of frame i at reference pixel (x, y): bilinear over colour-corrected taps; NaN
        where the taps leave the source (:func:`pipeline.highspeed.volume.taps_inside`, the same rule) or the sample
        is not valid."""
        dr, jit = self.dr, self.jit
        m = [self._coeff(self.m_cv, i, k, 9) for k in range(9)]
        xi, yi, ax, ay, inside = _taps(dr, jit, m, x, y, self.w, self.h)
        inside &= valid
        base = i * (self.h * self.w) + yi * self.w + xi
        cam = dr.gather(jit.UInt32, self.cam, i)
        ccm = [self._coeff(self.ccms, cam, k, 9) for k in range(9)]
        black = [self._coeff(self.blacks, cam, ch, 3) for ch in range(3)] if self.flats is not None else None
        taps = []
        for off in (0, 1, self.w, self.w + 1):
            packed = dr.gather(jit.UInt32, self.src, base + off, inside)
            lut = [dr.gather(jit.Float64, self.luts, cam * 768 + ch * 256 + ((packed >> (8 * ch)) & 255), inside)
                   for ch in range(3)]
            tap = [jit.Float(ccm[3 * ch] * lut[0] + ccm[3 * ch + 1] * lut[1] + ccm[3 * ch + 2] * lut[2])
                   for ch in range(3)]
            if black is not None:  # the reference's flatten: black + (v − black) / flat, in float64
                flat = jit.Float64(dr.gather(jit.Float32, self.flats, cam * (self.h * self.w) + yi * self.w + xi + off,
                                             inside))
                tap = [jit.Float(black[ch] + (jit.Float64(tap[ch]) - black[ch]) / flat) for ch in range(3)]
            taps.append(tap)
        w00, w01 = (1 - ay) * (1 - ax), (1 - ay) * ax
        w10, w11 = ay * (1 - ax), ay * ax
        out = [((taps[0][ch] * w00 + taps[1][ch] * w01) + taps[2][ch] * w10) + taps[3][ch] * w11
               for ch in range(3)]
        return [dr.select(inside, v, dr.nan) for v in out]

    # --- the bracket ----------------------------------------------------------------------------------------

    def _bracket(self, table, counts, stride: int, band, t, x, y):
        """Scan, per lane, the frames ``table[band·stride + c]``, c < ``counts[band]`` (in slot order): the
        sorted-order neighbours of t — before = the last (time, frame) ≤ t, after = the first > t — and the
        two first and two last samples (for the ends of the capture), each as (time, frame)."""
        dr, jit = self.dr, self.jit
        inf = float("inf")
        n = dr.gather(jit.UInt32, counts, band)
        start = band * stride

        def pair(value):
            return jit.Float64(value), jit.UInt32(0)

        state = (jit.UInt32(0), jit.UInt32(0), *pair(-inf), *pair(inf), *pair(inf), *pair(inf),
                 *pair(-inf), *pair(-inf))

        def cond(c, *rest):
            return c < n

        def body(c, count, tb, ib, ta, ia, t1, i1, t2, i2, u1, j1, u2, j2):
            i = dr.gather(jit.UInt32, table, start + c)
            ti = self._time(i, x, y)
            le = ti <= t
            count = count + jit.UInt32(dr.select(le, 1, 0))
            later = le & (ti >= tb)  # ties: the later frame sorts last (a stable sort)
            tb, ib = dr.select(later, ti, tb), dr.select(later, i, ib)
            sooner = ~le & (ti < ta)
            ta, ia = dr.select(sooner, ti, ta), dr.select(sooner, i, ia)
            first = ti < t1  # two smallest by (time, frame): frames come in order, so strict < keeps ties
            second = ~first & (ti < t2)
            t2, i2 = dr.select(first, t1, dr.select(second, ti, t2)), dr.select(first, i1, dr.select(second, i, i2))
            t1, i1 = dr.select(first, ti, t1), dr.select(first, i, i1)
            last = ti >= u1  # two largest: a later frame with the same time sorts after
            second_last = ~last & (ti >= u2)
            u2, j2 = dr.select(last, u1, dr.select(second_last, ti, u2)), dr.select(last, j1, dr.select(second_last, i, j2))
            u1, j1 = dr.select(last, ti, u1), dr.select(last, i, j1)
            return c + 1, count, tb, ib, ta, ia, t1, i1, t2, i2, u1, j1, u2, j2

        return dr.while_loop(state, cond, body)

    def _pick(self, scan, none_before, none_after):
        """(t0, i0, t1, i1): the bracketing pair — the first two samples where there is none before the
        instant, the last two where there is none after it."""
        dr = self.dr
        _, tb, ib, ta, ia, t1, i1, t2, i2, u1, j1, u2, j2 = scan[1:]
        t0 = dr.select(none_before, t1, dr.select(none_after, u2, tb))
        k0 = dr.select(none_before, i1, dr.select(none_after, j2, ib))
        tt1 = dr.select(none_before, t2, dr.select(none_after, u1, ta))
        k1 = dr.select(none_before, i2, dr.select(none_after, j1, ia))
        return t0, k0, tt1, k1

    def _blend(self, t, t0, k0, t1, k1, x, y):
        dr, jit = self.dr, self.jit
        _, v0 = self._time(k0, x, y, with_valid=True)
        _, v1 = self._time(k1, x, y, with_valid=True)
        f0, f1 = self._sample(k0, x, y, v0), self._sample(k1, x, y, v1)
        f0, f1 = ([dr.select(dr.isnan(a), b, a) for a, b in zip(f0, f1, strict=True)],
                  [dr.select(dr.isnan(b), a, b) for a, b in zip(f0, f1, strict=True)])
        gap = dr.maximum(t1 - t0, 1e-12)
        a = dr.clip((t - t0) / gap, 0.0, 1.0)
        return [jit.Float((1 - a) * jit.Float64(u) + a * jit.Float64(v)) for u, v in zip(f0, f1, strict=True)]

    def frame(self, t_s: float) -> np.ndarray:
        """The (H, W, 3) float32 frame at instant ``t_s``."""
        dr, jit = self.dr, self.jit
        t = dr.opaque(jit.Float64, t_s)
        window = WINDOW_FRAMES * self.hs_frame_s
        near = ((self.t_range[..., 0] <= t_s + window) & (self.t_range[..., 1] >= t_s - window)
                | self.firsts & (t_s <= self.first_two_by) | self.lasts & (t_s >= self.last_two_from))  # (K, B)
        counts = near.sum(0)
        stride = max(1, int(counts.max()))
        table = np.zeros((self.bands, stride), np.uint32)
        for b in range(self.bands):
            table[b, : counts[b]] = np.flatnonzero(near[:, b])
        x, y = self.px, self.py
        n_band = _owned(jit.UInt32, counts.astype(np.uint32))
        scan = self._bracket(_owned(jit.UInt32, table.ravel()), n_band, dr.opaque(jit.UInt32, stride), self.band, t, x, y)
        count, tb, ta = scan[1], scan[2], scan[4]
        # what the scan proves: a before and an after inside the window (no frame outside can be nearer); or,
        # at the ends of the capture, no sample on one side at all (the first or last two are always scanned)
        nothing_before = _owned(jit.Bool, ~(self.t_range[..., 1] < t_s - window).any(0))  # per band: no frame wholly
        nothing_after = _owned(jit.Bool, ~(self.t_range[..., 0] > t_s + window).any(0))  # before / after the window
        mid = (count > 0) & (tb >= t - window) & (ta <= t + window)
        start = (count == 0) & dr.gather(jit.Bool, nothing_before, self.band)  # its first two are scanned
        end = (count == dr.gather(jit.UInt32, n_band, self.band)) & dr.gather(jit.Bool, nothing_after, self.band)
        t0, k0, tt1, k1 = self._pick(scan, start, end)
        proven = mid | start | end
        dr.eval(t0, k0, tt1, k1, proven)  # once: the blend and the compress below both read them
        out = self._blend(t, t0, k0, tt1, k1, x, y)
        rest = dr.compress(~proven)
        if dr.width(rest):  # the pixels the window did not decide (a long gap in the samples): every frame
            xr, yr = dr.gather(jit.Float64, x, rest), dr.gather(jit.Float64, y, rest)
            scan = self._bracket(self.all_frames, jit.UInt32([self.k]), 0, dr.zeros(jit.UInt32, dr.width(rest)),
                                 t, xr, yr)
            full = self._blend(t, *self._pick(scan, scan[1] == 0, scan[1] == self.k), xr, yr)
            for ch in range(3):
                dr.scatter(out[ch], full[ch], rest)
        dr.eval(out)
        return np.stack([np.asarray(v) for v in out], axis=-1).reshape(self.h, self.w, 3)


class RefocusKernel:
    """Warp-and-add for synthetic aperture refocusing, compiled: :func:`pipeline.aperture.refocus.warp_views` +
    :func:`pipeline.aperture.refocus.combine` (``mean``) in one pass over the cameras, no stack of warped views.

    ``images``: camera → colour-corrected (H, W, 3) float32 frame, uploaded once. :meth:`frame` takes one
    camera → reference homography per camera (a focal plane: :func:`pipeline.aperture.refocus.refocus_homographies`)
    and returns the mean image and the weight (how many cameras see each pixel), the reference's bilinear
    taps and border rule."""

    def __init__(self, images: dict[int, np.ndarray]):
        dr, jit = _dr()
        self.dr, self.jit = dr, jit
        self.cameras = sorted(images)
        self.h, self.w = images[self.cameras[0]].shape[:2]
        stack = np.stack([np.asarray(images[k], np.float32) for k in self.cameras])  # (K, H, W, 3)
        self.channels = [_owned(jit.Float, stack[..., c].ravel()) for c in range(3)]
        idx = dr.arange(jit.UInt32, self.h * self.w)
        self.px, self.py = jit.Float64(idx % self.w), jit.Float64(idx // self.w)

    def frame(self, homographies: dict[int, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        import cv2  # noqa: PLC0415

        dr, jit = self.dr, self.jit
        m = np.stack([cv2.invert(opencv_homography(homographies[k]), flags=cv2.DECOMP_LU)[1].ravel()
                      for k in self.cameras])
        coeffs = _owned(jit.Float64, m.ravel())
        n = len(self.cameras)
        x, y = self.px, self.py
        state = (jit.UInt32(0), *(dr.zeros(jit.Float, self.h * self.w) for _ in range(4)))  # r, g, b, weight

        def cond(i, *rest):
            return i < n

        def body(i, r, g, b, weight):
            mi = [dr.gather(jit.Float64, coeffs, i * 9 + k) for k in range(9)]
            xi, yi, ax, ay, inside = _taps(dr, jit, mi, x, y, self.w, self.h)
            base = i * (self.h * self.w) + yi * self.w + xi
            w00, w01, w10, w11 = (1 - ay) * (1 - ax), (1 - ay) * ax, ay * (1 - ax), ay * ax
            out = []
            for ch, acc in zip(self.channels, (r, g, b), strict=True):
                taps = [dr.gather(jit.Float, ch, base + off, inside) for off in (0, 1, self.w, self.w + 1)]
                v = ((taps[0] * w00 + taps[1] * w01) + taps[2] * w10) + taps[3] * w11
                out.append(acc + dr.select(inside, v, 0.0))
            return (i + 1, *out, weight + dr.select(inside, 1.0, 0.0))

        _, r, g, b, weight = dr.while_loop(state, cond, body)
        image = [dr.select(weight > 0, v / weight, dr.nan) for v in (r, g, b)]
        dr.eval(image, weight)
        rgb = np.stack([np.asarray(v) for v in image], axis=-1).reshape(self.h, self.w, 3)
        return rgb, np.asarray(weight).reshape(self.h, self.w).copy()
