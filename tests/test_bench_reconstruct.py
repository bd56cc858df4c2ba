"""The OpenCV peer of `camarray bench reconstruct` does the slicer's work: colour correction, warp and a blend
weighted by each pixel's sample time (issue 28, item 5)."""

import numpy as np

from camarray.benchmarks.reconstruct import CAMERAS, EXPOSURE_S, FPS, ROW_TIME_S, _opencv_chain
from pipeline.calibration.file import Calibration


def test_the_opencv_chain_corrects_warps_and_blends_in_time():
    w, h = 64, 48
    ramp = np.tile(np.arange(w, dtype=np.uint8)[None, :, None] * 3, (h, 1, 3))
    lut = np.tile(np.sqrt(np.arange(256.0) / 255) * 255, (3, 1))  # a nonlinear response
    ccm = np.array([[1.2, -0.1, 0.0], [0.0, 0.8, 0.1], [0.05, 0.0, 0.9]])  # rows not summing to 1: grey changes
    shift = np.array([[1.0, 0, 2.0], [0, 1.0, 0], [0, 0, 1.0]])  # camera → reference: 2 px to the right
    H = {k: shift for k in range(CAMERAS)}
    cal = Calibration(0, H, {k: {} for k in range(CAMERAS)}, {k: lut for k in range(CAMERAS)},
                      {k: ccm for k in range(CAMERAS)}, {})
    bright = {k: ramp if k % 2 else np.minimum(ramp.astype(int) + 40, 255).astype(np.uint8) for k in range(CAMERAS)}
    frames = [({"camera": k, "frame": 0, "slot": k, "registers": {"phase_s": 0.0}}, bright[k]) for k in range(CAMERAS)]
    # halfway between the centre-row sample times of cameras 10 and 11 (consecutive slots)
    t = 10.5 / (CAMERAS * FPS) + (h // 2 + 0.5) * ROW_TIME_S + EXPOSURE_S / 2
    kept = []
    stats = _opencv_chain(frames, cal, np.array([t]), (w, h), keep=kept)
    assert stats["output_frames_per_s"] > 0
    out = kept[0]
    expected = 0.5 * (cal.correct_colour(10, bright[10]) + cal.correct_colour(11, bright[11]))
    expected = np.roll(expected, 2, axis=1)  # warped 2 px right
    centre = out[h // 2, 4:-2]
    assert np.allclose(centre, expected[h // 2, 4:-2], atol=0.6), np.abs(centre - expected[h // 2, 4:-2]).max()
    # weights follow each row's sample time: rows read earlier lean to the later camera's frame
    assert not np.allclose(out[2, 4:-2], out[h - 3, 4:-2], atol=0.5)
