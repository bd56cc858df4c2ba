"""``camarray bench reconstruct``: alignment + slicing of 52 streams against plain ``cv2.warpPerspective``.

52 cameras × 2 frames of 640×480 8-bit RGB (synthetic texture; near-translation homographies like the
calibrated rig's), a calibration with identity LUTs and CCMs, as many output frames as input frames, three
ways in the same run:

* the compiled kernel, :class:`pipeline.kernels.SliceKernel` (colour correction, warp, per-pixel exposure
  times and slicing fused; one output frame at a time, no volume) — measured first, so that the peak
  resident memory it reports is its own (target < 1 GB);
* the NumPy reference, :func:`pipeline.highspeed.volume.align` then :func:`slice_volume`, and the largest difference
  between the two (≤ 1e-3 DN);
* plain ``cv2.warpPerspective`` of the same 8-bit frames.

Reports output frames/s and the ratios to the plain warps (target ≥ 0.5).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.calibration.file import Calibration
from pipeline.highspeed.volume import align, slice_volume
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
    checked_times, checked = kernel.pop("_checked")
    reference = slice_volume(volume, checked_times)
    diff = max(float(np.nanmax(np.abs(a - b))) for a, b in zip(checked, reference, strict=True))
    same_missing = all(np.array_equal(np.isnan(a), np.isnan(b)) for a, b in zip(checked, reference, strict=True))
    return {"streams": CAMERAS, "frames": n, "resolution": f"{w}x{h}",
            "warpPerspective_frames_per_s": round(plain, 2),
            "kernel": {**kernel, "ratio": round(kernel["output_frames_per_s"] / plain, 4), "target_ratio": 0.5,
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

