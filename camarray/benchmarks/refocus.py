"""``camarray bench refocus``: synthetic aperture refocusing, 90 cameras at 320×240 (the live view's load).

The foliage rig's layout (10 × 9 cameras at 80 mm, SIG05 §6.1) as a calibration would give it — plane
homographies near translations, plane + parallax offsets, the reference plane's coordinates — and 90
random-texture colour-corrected frames; a sweep of focal depths from 2 to 6 m, each refocused

* by the compiled kernel (:class:`pipeline.kernels.RefocusKernel`, warp and mean in one pass) — target
  ≥ 10 refocused frames/s on 2 cores (the issue's live-view rate);
* by the NumPy reference (:func:`pipeline.aperture.refocus.warp_views` + :func:`combine`), and the largest difference
  between the two.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.aperture.refocus import FocalPlane, combine, refocus_homographies, warp_views
from pipeline.calibration.file import Calibration

__all__ = ["run_refocus_benchmark"]

ROWS, COLS, SPACING_M = 9, 10, 0.080  #: the sig05-foliage-90 layout
FOCAL_PX_AT_640 = 6.1e-3 / 6.2e-6  #: the Sunex lens on the OV8610's pixels
Z0_M, SQUARE_M = 3.0, 0.07
TARGET_FPS = 10.0


def _calibration(w: int, h: int, rng) -> Calibration:
    f = FOCAL_PX_AT_640 * w / 640
    gy, gx = np.mgrid[0:ROWS, 0:COLS]
    pos = np.c_[(gx.ravel() - (COLS - 1) / 2) * SPACING_M, (gy.ravel() - (ROWS - 1) / 2) * SPACING_M]
    ref = int(np.argmin(np.linalg.norm(pos, axis=1)))
    rel = pos - pos[ref]
    H = {}
    for k, d in enumerate(rel):  # near-translations: the plane-induced shift plus small tilts
        H[k] = np.array([[1 + 1e-3 * rng.standard_normal(), 1e-3 * rng.standard_normal(), f * d[0] / Z0_M],
                         [1e-3 * rng.standard_normal(), 1 + 1e-3 * rng.standard_normal(), f * d[1] / Z0_M],
                         [0, 0, 1.0]])
    s = Z0_M / (f * SQUARE_M)  # reference pixels → board squares on the plane
    G = np.array([[s, 0, -s * w / 2], [0, s, -s * h / 2], [0, 0, 1.0]])
    return Calibration(ref, H, {}, {}, {}, {}, {k: rel[k] for k in H}, G, SQUARE_M, Z0_M)


def run_refocus_benchmark(resolution=(320, 240), depths: int = 24) -> dict:
    import cv2  # noqa: PLC0415

    from simulator.mitsuba_env import load_mitsuba  # noqa: PLC0415

    load_mitsuba()  # Dr.Jit's LLVM backend: DRJIT_LIBLLVM_PATH first
    from pipeline.kernels import RefocusKernel  # noqa: PLC0415

    w, h = resolution
    rng = np.random.default_rng(0)
    cal = _calibration(w, h, rng)
    texture = (rng.random((max(1, h // 6), max(1, w // 6), 3)) * 255).astype(np.float32)
    images = {k: cv2.resize(texture, (w, h), interpolation=cv2.INTER_CUBIC) for k in cal.homographies}
    planes = [refocus_homographies(cal, FocalPlane(float(z)), (w, h)) for z in np.linspace(2.0, 6.0, depths)]
    t0 = time.perf_counter()
    kernel = RefocusKernel(images)
    setup_s = time.perf_counter() - t0
    kernel.frame(planes[0])  # compile once, outside the timing
    t0 = time.perf_counter()
    outs = [kernel.frame(H) for H in planes]
    kernel_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    refs = [combine(*warp_views(images, H, (w, h)), "mean") for H in planes[:4]]
    numpy_s = (time.perf_counter() - t0) / 4
    diff = max(float(np.nanmax(np.abs(a[0] - b[0]))) for a, b in zip(outs, refs, strict=False))
    fps = depths / kernel_s
    return {"cameras": len(images), "resolution": f"{w}x{h}", "depths": depths,
            "kernel": {"setup_s": round(setup_s, 3), "frames_per_s": round(fps, 2), "target_frames_per_s": TARGET_FPS,
                       "met": bool(fps >= TARGET_FPS), "max_abs_diff_vs_reference_dn": diff},
            "numpy_reference": {"frames_per_s": round(1 / numpy_s, 2)}}
