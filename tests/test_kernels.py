"""The compiled slicing kernel against the NumPy reference (align + slice_volume): ≤ 1e-3 DN everywhere."""

import numpy as np
import pytest

from pipeline.calibration.file import Calibration
from pipeline.highspeed.volume import align, slice_volume

FPS, ROW_TIME, EXPOSURE = 30.0, 51.25e-6, 3 * 205e-6
MAX_ABS_DIFF_DN = 1e-3  #: the issue's bound on kernel vs reference


@pytest.fixture(scope="module")
def kernel_module():
    from simulator.mitsuba_env import load_mitsuba

    load_mitsuba()  # points Dr.Jit at a libLLVM ≥ 16 before it is imported (pipeline.kernels' docstring)
    import pipeline.kernels as kernels

    return kernels


def _capture(rng, cameras=6, frames=2, w=64, h=48, row_time=ROW_TIME):
    images = [(rng.random((h, w, 3)) * 255).astype(np.uint8) for _ in range(cameras)]
    H = {k: np.array([[1.0 + 0.01 * rng.standard_normal(), 0.01 * rng.standard_normal(), rng.normal(0, 3)],
                      [0.01 * rng.standard_normal(), 1.0, rng.normal(0, 3)],
                      [1e-4 * rng.standard_normal(), 1e-4 * rng.standard_normal(), 1.0]]) for k in range(cameras)}
    H[0] = np.eye(3) + 1e-14 * rng.standard_normal((3, 3))  # the reference camera: an identity up to rounding
    luts = {k: 255.0 * (np.tile(np.arange(256.0), (3, 1)) / 255) ** (1 + 0.1 * k) for k in range(cameras)}
    ccms = {k: np.eye(3) + 0.05 * rng.standard_normal((3, 3)) for k in range(cameras)}
    cal = Calibration(0, {k: v for k, v in H.items() if k != cameras - 1}, {}, luts, ccms,
                      {cameras - 1: "excluded"})  # one camera excluded: skipped by both
    entries = [({"camera": k, "frame": f, "slot": k, "registers": {"phase_s": 2e-4 * rng.standard_normal()}},
                images[(k + f) % cameras]) for f in range(frames) for k in range(cameras)]
    return entries, cal


@pytest.mark.parametrize("row_time", [ROW_TIME, 0.0], ids=["rolling", "global"])
def test_kernel_frames_equal_the_reference(kernel_module, row_time):
    rng = np.random.default_rng(7)
    entries, cal = _capture(rng, row_time=row_time)
    volume = align(entries, cal, FPS, 6, row_time, EXPOSURE)
    # instants before, across and after the samples: the clamped ends and the missing samples too
    times = np.linspace(volume.times_s.min() - 2e-3, volume.times_s.max() + 2e-3, 23)
    reference = slice_volume(volume, times)
    kernel = kernel_module.SliceKernel(entries, cal, FPS, 6, row_time, EXPOSURE)
    worst = 0.0
    for j, t in enumerate(times):
        frame = kernel.frame(t)
        assert frame.shape == reference[j].shape and frame.dtype == np.float32
        np.testing.assert_array_equal(np.isnan(frame), np.isnan(reference[j]))
        both = np.isfinite(frame)
        worst = max(worst, float(np.abs(frame[both] - reference[j][both]).max()))
    assert np.isnan(reference).any() and np.isfinite(reference).mean() > 0.5  # both cases are exercised
    # the identity camera keeps every pixel, its first and last rows and columns too (the taps' rule snaps
    # positions within rounding of a pixel centre, the same in both; OpenCV's own border would not)
    assert np.isfinite(volume.images[volume.cameras == 0]).all()
    assert worst <= MAX_ABS_DIFF_DN, f"kernel vs reference: max |Δ| = {worst:.2e} DN"


def test_kernel_refuses_a_homography_through_the_line_at_infinity(kernel_module):
    rng = np.random.default_rng(1)
    entries, cal = _capture(rng)
    cal.homographies[0] = np.array([[1.0, 0, 0], [0, 1.0, 0], [0.05, 0, 1.0]])  # its inverse: w = 0 at x = 20
    with pytest.raises(ValueError, match="line at infinity"):
        kernel_module.SliceKernel(entries, cal, FPS, 6, ROW_TIME, EXPOSURE)


def test_refocus_kernel_equals_the_numpy_warp_and_mean(kernel_module):
    """The compiled warp-and-add against pipeline.aperture.refocus (OpenCV warps, then the mean over the views that
    see each pixel): the same weights everywhere and ≤ 1e-3 DN."""
    from pipeline.aperture.refocus import combine, warp_views

    rng = np.random.default_rng(4)
    entries, cal = _capture(rng, cameras=8)
    images = {e["camera"]: cal.correct_colour(e["camera"], rgb).astype(np.float32)
              for e, rgb in entries[:8] if e["camera"] in cal.homographies}
    kernel = kernel_module.RefocusKernel(images)
    for shift in (0.0, 2.5):  # two focal planes: the calibration's, and one shifting every view
        H = {k: np.array([[1, 0, shift * (k - 3)], [0, 1, -shift], [0, 0, 1.0]]) @ h
             for k, h in cal.homographies.items()}
        views, valid = warp_views(images, H, (64, 48))
        want, want_w = combine(views, valid, "mean")
        got, got_w = kernel.frame(H)
        np.testing.assert_array_equal(got_w, want_w)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        assert np.nanmax(np.abs(got - want)) <= MAX_ABS_DIFF_DN
        assert (got_w < len(images)).any() and (got_w == len(images)).any()  # borders and full overlap
