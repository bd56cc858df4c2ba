"""``camarray bench reconstruct``: alignment + slicing of 52 streams against plain ``cv2.warpPerspective``.

52 cameras × 2 frames of 640×480 8-bit RGB (synthetic texture; near-translation homographies like the
calibrated rig's), a calibration with identity LUTs and CCMs: :func:`pipeline.highspeed.align` (colour
correction, warp into the reference view, per-pixel exposure times) then :func:`slice_volume` for as many
output frames as input frames, against warping the same frames with ``cv2.warpPerspective`` alone, in the same
run. Reports output frames/s and the ratio (target ≥ 0.5).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.calibration_file import Calibration
from pipeline.highspeed import align, slice_volume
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
    return {"streams": CAMERAS, "frames": n, "resolution": f"{w}x{h}", "align_s": round(align_s, 3),
            "slice_s": round(slice_s, 3), "output_frames_per_s": round(ours, 2),
            "warpPerspective_frames_per_s": round(plain, 2), "ratio": round(ours / plain, 4), "target_ratio": 0.5}
