"""High-speed videography from staggered rolling-shutter cameras (CVPR04 §3.2, §4).

Everything here uses only what the array gives the host: the streamed frames, each frame's nominal
trigger time (the trigger the host scheduled: frame/s + slot/h + the phase register — not the jittered
truth), the row time and exposure, and the calibration (homographies, colour corrections).

* :func:`aligned_frames` colour-corrects each frame and warps it into the reference view, one frame at a
  time; it also maps, for every reference pixel, the source row it came from, hence **when** that pixel was
  exposed (trigger + source row · row time + exposure/2). :func:`align` stacks them into a volume (the
  reference implementation; :mod:`pipeline.kernels` slices without one), :class:`Coverage` keeps what
  survives of them once streamed.
* :func:`retiming_phases`: a vertical alignment shift of x rows means the object plane is imaged x row
  times later; triggering each camera x row times earlier cancels it (CVPR04 §4, fig. 8).
* The interleave is the plain high-speed sequence: aligned frames in slot order (frame/s + slot/h, the
  evenly staggered instants the triggers were scheduled for; the phase registers shift a trigger, not its
  place in the sequence), each standing for the instant :func:`frame_times_s` gives it.
* :func:`slice_volume` resamples the aligned volume along planes of constant time — per pixel, linear
  interpolation in time between the two frames whose exposures bracket the instant (with the bilinear warp:
  trilinear) — so every row of an output frame shows one instant.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from common.errors import SensorError
from pipeline.geometric import OPENCV_TO_CAMARRAY_PX, apply_homography

__all__ = ["AlignedVolume", "AlignedFrame", "Coverage", "SNAP_PX", "taps_inside", "align", "aligned_frames", "usable_frames", "opencv_homography", "missing_frames", "retiming_phases", "slice_volume", "nominal_trigger_s",
           "slot_s", "frame_times_s", "vertical_shift_rows"]


@dataclass
class AlignedVolume:
    """Aligned frames in trigger order: ``images`` (K, H, W, 3) float32 DN, ``times_s`` (K, H, W) mid-exposure
    time of each reference pixel's sample, ``valid`` (K, H, W) inside the source image, ``cameras`` (K,),
    ``slots_s`` (K,) the evenly staggered instants the frames were scheduled for (:func:`slot_s`)."""

    #: bytes per sample and pixel: float32 RGB, float64 time, a validity flag
    BYTES_PER_SAMPLE_PIXEL = 3 * 4 + 8 + 1

    images: np.ndarray
    times_s: np.ndarray
    valid: np.ndarray
    cameras: np.ndarray
    slots_s: np.ndarray


def nominal_trigger_s(entry: dict, fps: float, n_cameras: int) -> float:
    """The trigger the host scheduled for a frame: frame/s + slot/h + phase register."""
    return entry["frame"] / fps + entry["slot"] / (n_cameras * fps) + float(entry["registers"].get("phase_s", 0.0))


def slot_s(entry: dict, fps: float, n_cameras: int) -> float:
    """The instant a frame was scheduled for in the high-speed sequence: frame/s + slot/h."""
    return entry["frame"] / fps + entry["slot"] / (n_cameras * fps)


def frame_times_s(coverage: Coverage) -> np.ndarray:
    """(K,) the instant each interleaved frame stands for: its slot plus the sequence's median delay from
    slot to the exposure of the reference image's centre. A constant delay is only a time origin; what
    the interleave gets wrong is each frame's deviation from it (CVPR04 §4: unretimed, "the fan appears
    to speed up and slow down")."""
    ok = coverage.centre_valid
    if not ok.any():
        raise SensorError("no aligned frame covers the reference image's centre; check the calibration's "
                          "homographies (camarray calibrate)")
    return coverage.slots_s + float(np.median(coverage.centre_times_s[ok] - coverage.slots_s[ok]))


def vertical_shift_rows(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """How many rows lower a reference-view point sits in the camera whose homography (camera → reference)
    is H: source row − reference row."""
    src = apply_homography(np.linalg.inv(H), points)
    return src[:, 1] - points[:, 1]


def retiming_phases(homographies: dict[int, np.ndarray], resolution: tuple[int, int], row_time_s: float,
                    lead_s: float = 0.0) -> dict[int, float]:
    """Trigger phase per camera that cancels its vertical shift at the image centre (CVPR04 §4)."""
    centre = np.array([[resolution[0] / 2, resolution[1] / 2]])
    return {k: float(lead_s - vertical_shift_rows(H, centre)[0] * row_time_s) for k, H in homographies.items()}


def opencv_homography(H: np.ndarray) -> np.ndarray:
    """A camera → reference homography (camarray pixels) in OpenCV's convention, pixel centres at integers."""
    s = OPENCV_TO_CAMARRAY_PX
    T = np.array([[1, 0, s], [0, 1, s], [0, 0, 1.0]])
    return np.linalg.inv(T) @ H @ T


SNAP_PX = 1e-9  #: a source position this close to a pixel centre is that centre (an identity up to rounding)


def taps_inside(H: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) whether the bilinear taps of each reference pixel's source position (camera → reference
    homography ``H``) lie in the source image. Decided here, not by OpenCV's border: positions are snapped
    to a pixel centre within :data:`SNAP_PX` (OpenCV treats a near-identity as exact, and the reference
    camera's homography is one), and a tap past the last column or row counts only with a nonzero weight.
    :class:`pipeline.kernels.SliceKernel` applies the same rule to the same float64 positions."""
    import cv2  # noqa: PLC0415

    w, h = size
    m = cv2.invert(opencv_homography(H), flags=cv2.DECOMP_LU)[1].ravel()  # as warpPerspective does
    x, y = np.arange(w, dtype=float)[None, :], np.arange(h, dtype=float)[:, None]  # OpenCV pixel centres
    wq = m[6] * x + m[7] * y + m[8]

    def ok(v, n):
        r = np.round(v)
        v = np.where(np.abs(v - r) <= SNAP_PX, r, v)
        v0 = np.floor(v)
        return (v0 >= 0) & ((v0 < n - 1) | (v0 == n - 1) & (v == v0))

    return ok((m[0] * x + m[1] * y + m[2]) / wq, w) & ok((m[3] * x + m[4] * y + m[5]) / wq, h)


def _warp(image: np.ndarray, H: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` warped into the reference view, NaN wherever :func:`taps_inside` says the taps leave it.
    OpenCV replicates the border (its own NaN border decides pixels within rounding of an edge by rules of
    its own, e.g. the reference camera's first column one way and its first row the other); the NaN
    comes from our rule only."""
    import cv2  # noqa: PLC0415

    out = cv2.warpPerspective(image, opencv_homography(H), size, flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
    out[~taps_inside(H, size)] = np.nan
    return out


def _source_pixels(H_inv: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) source x and y of every reference pixel centre: the homography by broadcasting, without
    building an (H·W, 3) point list."""
    den = H_inv[2, 0] * xs + H_inv[2, 1] * ys + H_inv[2, 2]
    return ((H_inv[0, 0] * xs + H_inv[0, 1] * ys + H_inv[0, 2]) / den,
            (H_inv[1, 0] * xs + H_inv[1, 1] * ys + H_inv[1, 2]) / den)


def usable_frames(frames: list[tuple[dict, np.ndarray]], calibration, fps: float,
                  n_cameras: int) -> list[tuple[dict, np.ndarray]]:
    """The frames of calibrated cameras, in slot order (excluded cameras are skipped)."""
    usable = [(e, rgb) for e, rgb in frames if e["camera"] in calibration.homographies]
    if not usable:
        raise SensorError("no frame comes from a calibrated camera (all excluded or none streamed); "
                          "calibrate the rig again with camarray calibrate")
    return sorted(usable, key=lambda x: slot_s(x[0], fps, n_cameras))


@dataclass
class AlignedFrame:
    """One frame in the reference view: ``image`` (H, W, 3) float32 DN (NaN where no sample), ``times_s``
    (H, W) each reference pixel's sample time, ``valid`` (H, W) inside the source image, its ``camera`` and
    ``slot_s``."""

    image: np.ndarray | None
    times_s: np.ndarray
    valid: np.ndarray
    camera: int
    slot_s: float


def aligned_frames(frames: list[tuple[dict, np.ndarray]], calibration, fps: float, n_cameras: int,
                   row_time_s: float, exposure_s: float, images: bool = True) -> Iterator[AlignedFrame]:
    """Colour-correct (and flat-field: ``Calibration.correct``) and warp every frame into the reference view, one at a time, in slot order; excluded
    cameras are skipped. Without ``images``, only the sample times and validity (no warp)."""
    usable = usable_frames(frames, calibration, fps, n_cameras)
    h, w = usable[0][1].shape[:2]
    xs, ys = np.arange(w)[None, :] + 0.5, np.arange(h)[:, None] + 0.5  # reference pixel centres
    for e, rgb in usable:
        k = e["camera"]
        H = calibration.homographies[k]
        src_x, src_y = _source_pixels(np.linalg.inv(H), xs, ys)
        valid = (src_x >= 0) & (src_x < w) & (src_y >= 0) & (src_y < h)
        times = nominal_trigger_s(e, fps, n_cameras) + (src_y - 0.5) * row_time_s + exposure_s / 2  # row r
        image = None  # starts at trigger + r·rt
        if images:
            image = _warp(calibration.correct(k, rgb), H, (w, h))
            image[~(valid[..., None] & np.isfinite(image))] = np.nan
        yield AlignedFrame(image, times, valid, k, slot_s(e, fps, n_cameras))


def align(frames: list[tuple[dict, np.ndarray]], calibration, fps: float, n_cameras: int,
          row_time_s: float, exposure_s: float) -> AlignedVolume:
    """Every frame of :func:`aligned_frames` in one volume (the NumPy reference; the deconvolution needs it)."""
    aligned = list(aligned_frames(frames, calibration, fps, n_cameras, row_time_s, exposure_s))
    return AlignedVolume(np.stack([a.image for a in aligned]), np.stack([a.times_s for a in aligned]),
                         np.stack([a.valid for a in aligned]), np.array([a.camera for a in aligned]),
                         np.array([a.slot_s for a in aligned]))


@dataclass
class Coverage:
    """What the host keeps of a capture's samples once they have been streamed through: per frame its slot
    and the reference centre's sample time and validity; per reference pixel the earliest and latest sample
    time and whether every frame saw it. :func:`frame_times_s` and the slicing instants need no more."""

    slots_s: np.ndarray
    centre_times_s: np.ndarray
    centre_valid: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray
    valid_all: np.ndarray

    @classmethod
    def of(cls, frames: Iterable[AlignedFrame]) -> Coverage:
        """The coverage of aligned frames as they stream past."""
        slots, centre_t, centre_ok = [], [], []
        t_min = t_max = valid_all = None
        for f in frames:
            h, w = f.times_s.shape
            slots.append(f.slot_s)
            centre_t.append(f.times_s[h // 2, w // 2])
            centre_ok.append(f.valid[h // 2, w // 2])
            if t_min is None:
                t_min, t_max, valid_all = f.times_s.copy(), f.times_s.copy(), f.valid.copy()
            else:
                np.minimum(t_min, f.times_s, out=t_min)
                np.maximum(t_max, f.times_s, out=t_max)
                valid_all &= f.valid
        return cls(np.array(slots), np.array(centre_t), np.array(centre_ok, bool), t_min, t_max, valid_all)

    @classmethod
    def of_volume(cls, volume: AlignedVolume) -> Coverage:
        return cls.of(AlignedFrame(None, t, v, c, s) for t, v, c, s in
                      zip(volume.times_s, volume.valid, volume.cameras, volume.slots_s, strict=True))


def missing_frames(frames: list[tuple[dict, np.ndarray]], cameras) -> list[tuple[int, int]]:
    """(camera, frame) pairs a complete capture would have and this one lacks — gaps are reported, the
    reconstruction goes on with what arrived (never silently re-ordering frames)."""
    have = {(e["camera"], e["frame"]) for e, _ in frames}
    if not have:
        return [(c, 0) for c in cameras]
    last = max(f for _, f in have)
    return sorted((c, f) for c in cameras for f in range(last + 1) if (c, f) not in have)


def slice_volume(volume: AlignedVolume, times_s: np.ndarray) -> np.ndarray:
    """(J, H, W, 3): for each output instant, every pixel interpolated in time between the two frames whose
    sample times bracket it (clamped at the ends of the capture).

    Each pixel's sample times are sorted once; the instants are visited in time order, so each pixel's
    count of samples at or before the instant only grows (a step or two per instant instead of a recount
    over the volume). Samples are gathered by flat index from the frame-major volume, where neighbouring
    pixels mostly read the same frame (a pixel-major layout was measured 2× slower)."""
    k = len(volume.times_s)
    n_pixels = volume.times_s[0].size
    index = np.int32 if (k + 1) * n_pixels < 2**31 else np.int64  # half the memory for the flat indices
    order = np.argsort(volume.times_s.reshape(k, -1), axis=0, kind="stable").astype(index)  # per pixel, in time
    pixels = np.arange(n_pixels, dtype=index)
    order *= index(n_pixels)
    order += pixels
    source = order.reshape(-1)  # sorted position (count·P + pixel) → flat (frame·P + pixel)
    t = np.empty((k + 1) * n_pixels)
    np.take(volume.times_s.reshape(-1), source, out=t[:k * n_pixels])
    t[k * n_pixels:] = np.inf  # never past the last sample
    images = volume.images.reshape(-1, volume.images.shape[-1])
    out = np.empty((len(times_s),) + volume.images.shape[1:], np.float32)
    ahead = pixels.astype(np.intp)  # per pixel: sorted position of its first sample after the instant
    first, last = n_pixels + ahead, (k - 1) * n_pixels + ahead
    # every per-instant array lives in a buffer allocated once: fresh ones cost a page fault per 4 KiB
    # (most of the time spent here was in the kernel); the arithmetic is the same, so are the results
    t_ahead, step, advance = np.empty(n_pixels), np.empty(n_pixels, bool), np.empty(n_pixels, np.intp)
    after, before = np.empty(n_pixels, np.intp), np.empty(n_pixels, np.intp)  # np.take indexes with intp
    sample = np.empty(n_pixels, index)
    t0, t1, a, gap = (np.empty(n_pixels) for _ in range(4))
    f0, f1 = (np.empty((n_pixels, images.shape[-1]), np.float32) for _ in range(2))
    w0, w1 = (np.empty((n_pixels, images.shape[-1])) for _ in range(2))
    missing = np.empty(f0.shape, bool)
    for j in np.argsort(times_s, kind="stable"):  # instants in time order: the counts only grow
        tj = times_s[j]
        while True:
            np.less_equal(np.take(t, ahead, out=t_ahead), tj, out=step)
            if not step.any():
                break
            ahead += np.multiply(step, n_pixels, out=advance)
        np.clip(ahead, first, last, out=after)  # clamped at the ends of the capture
        np.subtract(after, n_pixels, out=before)
        np.take(t, before, out=t0)
        np.take(t, after, out=t1)
        np.maximum(np.subtract(t1, t0, out=gap), 1e-12, out=gap)
        np.clip(np.divide(np.subtract(tj, t0, out=a), gap, out=a), 0.0, 1.0, out=a)
        np.take(images, np.take(source, before, out=sample), axis=0, out=f0)
        np.take(images, np.take(source, after, out=sample), axis=0, out=f1)
        np.copyto(f0, f1, where=np.isnan(f0, out=missing))  # a sample outside one camera's view: use the other
        np.copyto(f1, f0, where=np.isnan(f1, out=missing))
        np.multiply(np.subtract(1, a, out=gap)[:, None], f0, out=w0)
        np.multiply(a[:, None], f1, out=w1)
        out[j] = np.add(w0, w1, out=w0).reshape(out.shape[1:])
    return out
