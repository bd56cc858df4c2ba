"""``camarray bench reconstruct``: alignment + slicing of 52 streams against plain ``cv2.warpPerspective``.

52 cameras × 2 frames of 640×480 8-bit RGB (synthetic texture; near-translation homographies like the
calibrated rig's), a calibration with identity LUTs and CCMs, as many output frames as input frames, three
ways in the same run:

* the compiled kernel, :class:`pipeline.kernels.SliceKernel` (colour correction, warp, per-pixel exposure
  times and slicing fused; one output frame at a time, no volume) — measured first, so that the peak
  resident memory it reports is its own (target < 1 GB);
* the NumPy reference, :func:`pipeline.highspeed.volume.align` then :func:`slice_volume`, and the largest difference
  between the two (≤ 1e-3 DN);
* the same chain written as a user would with OpenCV (:func:`_opencv_chain`, the fair peer of issue 28): per
  output frame, the two source frames that bracket it, each through ``cv2.LUT`` (the three channels' tables),
  ``cv2.transform`` (the 3×3 colour matrix) and ``cv2.warpPerspective``, blended by ``cv2.blendLinear`` with
  per-pixel time weights from a per-camera map of sample times precomputed once;
* plain ``cv2.warpPerspective`` of the same 8-bit frames (the old peer, kept for history).

Reports output frames/s and the kernel's ratios to the OpenCV chain (target ≥ 1) and to the plain warps
(target ≥ 0.5).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.calibration.file import Calibration
from pipeline.highspeed.volume import align, nominal_trigger_s, opencv_homography, slice_volume
from simulator.constants import FRAME_RATE_HZ, HIGH_SPEED_EXPOSURE_S, NATIVE_ROW_TIME_S

__all__ = ["run_reconstruct_benchmark"]

CAMERAS, FRAMES = 52, 2  #: the stanford-52 layout, two frames each
FPS, ROW_TIME_S, EXPOSURE_S = FRAME_RATE_HZ, NATIVE_ROW_TIME_S, HIGH_SPEED_EXPOSURE_S


def run_reconstruct_benchmark(resolution=(640, 480)) -> dict:
    import cv2  # noqa: PLC0415

    w, h = resolution
    rng = np.random.default_rng(0)
    texture = (rng.random((max(1, h // 8), max(1, w // 8), 3)) * 255).astype(np.uint8)
    try:
        base = cv2.resize(texture, (w, h), interpolation=cv2.INTER_CUBIC)
    except cv2.error as exc:  # OpenCV reports a failed allocation as its own error
        if "Insufficient memory" in str(exc):
            raise MemoryError from None
        raise
    H = {k: np.array([[1.0, 0.002 * rng.standard_normal(), rng.normal(0, 20)],
                      [0.002 * rng.standard_normal(), 1.0, rng.normal(0, 20)], [0, 0, 1.0]]) for k in range(CAMERAS)}
    identity_lut = np.tile(np.arange(256.0), (3, 1))
    cal = Calibration(0, H, {k: {} for k in range(CAMERAS)}, {k: identity_lut for k in range(CAMERAS)},
                      {k: np.eye(3) for k in range(CAMERAS)}, {})
    frames = [({"camera": k, "frame": f, "slot": k, "registers": {"phase_s": 0.0}}, base)
              for f in range(FRAMES) for k in range(CAMERAS)]
    n = len(frames)
    kernel = _kernel(frames, cal, n)
    t0 = time.perf_counter()
    for e, rgb in frames:
        cv2.warpPerspective(rgb, H[e["camera"]], (w, h), flags=cv2.INTER_LINEAR)
    warp_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    volume = align(frames, cal, FPS, CAMERAS, ROW_TIME_S, EXPOSURE_S)
    align_s = time.perf_counter() - t0
    times = np.linspace(volume.times_s.min(), volume.times_s.max(), n)
    t0 = time.perf_counter()
    slice_volume(volume, times)
    slice_s = time.perf_counter() - t0
    ours = n / (align_s + slice_s)
    plain = n / warp_s
    chain = _opencv_chain(frames, cal, np.linspace(volume.times_s.min(), volume.times_s.max(), n), (w, h))
    checked_times, checked = kernel.pop("_checked")
    reference = slice_volume(volume, checked_times)
    diff = max(float(np.nanmax(np.abs(a - b))) for a, b in zip(checked, reference, strict=True))
    same_missing = all(np.array_equal(np.isnan(a), np.isnan(b)) for a, b in zip(checked, reference, strict=True))
    return {"streams": CAMERAS, "frames": n, "resolution": f"{w}x{h}",
            "warpPerspective_frames_per_s": round(plain, 2),
            "opencv_chain": chain,
            "kernel": {**kernel, "ratio_to_opencv_chain": round(kernel["output_frames_per_s"]
                                                                / chain["output_frames_per_s"], 3),
                       "target_ratio_to_opencv_chain": 1.0,
                       "ratio": round(kernel["output_frames_per_s"] / plain, 4), "target_ratio": 0.5,
                       "max_abs_diff_vs_reference_dn": diff, "target_max_abs_diff_dn": 1e-3,
                       "same_missing_pixels_as_reference": same_missing},
            "numpy_reference": {"align_s": round(align_s, 3), "slice_s": round(slice_s, 3),
                                "output_frames_per_s": round(ours, 2), "ratio": round(ours / plain, 4)}}


def _kernel(frames, cal, n: int) -> dict:
    """The compiled kernel's figures (and a few of its frames, to check against the reference)."""
    import resource  # noqa: PLC0415

    from simulator.mitsuba_env import load_mitsuba  # noqa: PLC0415

    load_mitsuba()  # Dr.Jit's LLVM backend: DRJIT_LIBLLVM_PATH first
    from pipeline.kernels import SliceKernel  # noqa: PLC0415

    t0 = time.perf_counter()
    kernel = SliceKernel(frames, cal, FPS, CAMERAS, ROW_TIME_S, EXPOSURE_S)
    setup_s = time.perf_counter() - t0
    times = np.linspace(kernel.t_range.min(), kernel.t_range.max(), n)
    kernel.frame(times[n // 2])  # compile once, outside the timing
    checked = {0, n // 3, n // 2, n - 1}  # frames kept to compare with the reference
    kept = []
    t0 = time.perf_counter()
    for j, t in enumerate(times):
        frame = kernel.frame(t)  # a real run writes it out here: nothing accumulates
        if j in checked:
            kept.append(frame)
    frames_s = time.perf_counter() - t0
    rss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
    return {"setup_s": round(setup_s, 3), "frames_s": round(frames_s, 3),
            "output_frames_per_s": round(n / (setup_s + frames_s), 2), "peak_memory_gb": round(rss_gb, 3),
            "target_peak_memory_gb": 1.0, "_checked": (times[sorted(checked)], kept)}



def _opencv_chain(frames, cal, times_s: np.ndarray, size: tuple[int, int], keep: list | None = None) -> dict:
    """The slicer's chain as a user would write it with OpenCV: output frames/s, set-up included.

    Set-up, once: per camera, the LUT as a (1, 256, 3) float32 table, the colour matrix, the OpenCV homography,
    and the map of each reference pixel's sample-time offset in that camera (its source row × row time +
    exposure / 2). Per output instant t: the two frames whose sample times at the image centre bracket t, each
    colour-corrected (``cv2.LUT``, ``cv2.transform``) and warped (``cv2.warpPerspective``), blended by
    ``cv2.blendLinear`` with the per-pixel weight (t − t_a) / (t_b − t_a), clamped to [0, 1]. Simpler than the
    kernel (one pair per frame, not per pixel; no missing samples), so it is a lower bound on a user's cost.
    ``keep``: a list that receives every output frame (tests)."""
    import cv2  # noqa: PLC0415

    w, h = size
    t0 = time.perf_counter()
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    grid = np.dstack([xs, ys]).reshape(-1, 1, 2)
    per_camera = {}
    for k in sorted({e["camera"] for e, _ in frames}):
        m = opencv_homography(cal.homographies[k])
        source = cv2.perspectiveTransform(grid, np.linalg.inv(m)).reshape(h, w, 2)  # reference → source pixels
        offset = (source[..., 1] + 0.5) * ROW_TIME_S + EXPOSURE_S / 2
        table = np.ascontiguousarray(np.asarray(cal.luts[k], np.float32).T[None])
        per_camera[k] = (table, np.asarray(cal.ccms[k], np.float32), m, offset.astype(np.float32))
    starts = np.array([nominal_trigger_s(e, FPS, CAMERAS) for e, _ in frames])
    centre = starts + np.array([per_camera[e["camera"]][3][h // 2, w // 2] for e, _ in frames])
    order = np.argsort(centre)

    def corrected(i: int):
        e, rgb = frames[i]
        table, ccm, m, offset = per_camera[e["camera"]]
        image = cv2.transform(cv2.LUT(rgb, table), ccm)
        return cv2.warpPerspective(image, m, (w, h), flags=cv2.INTER_LINEAR), np.float32(starts[i]) + offset

    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for t in times_s:
        j = int(np.clip(np.searchsorted(centre[order], t), 1, len(order) - 1))
        (a, ta), (b, tb) = corrected(order[j - 1]), corrected(order[j])
        weight = np.clip((np.float32(t) - ta) / np.maximum(tb - ta, np.float32(1e-9)), 0, 1, dtype=np.float32)
        out = cv2.blendLinear(a, b, np.float32(1) - weight, weight)  # a real run writes it out here
        if keep is not None:
            keep.append(out)
    frames_s = time.perf_counter() - t0
    return {"setup_s": round(setup_s, 3), "frames_s": round(frames_s, 3),
            "output_frames_per_s": round(len(times_s) / (setup_s + frames_s), 2)}
