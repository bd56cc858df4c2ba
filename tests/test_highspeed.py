"""High-speed reconstruction pieces on synthetic volumes: retiming phases, slicing along constant time."""

import numpy as np
import pytest

from pipeline.highspeed import AlignedVolume, retiming_phases, slice_volume, vertical_shift_rows


def test_vertical_shift_and_retiming_sign():
    # camera k sees the plane 10 rows lower than the reference: H (camera → reference) moves up by 10
    H = np.array([[1.0, 0, 0], [0, 1.0, -10.0], [0, 0, 1.0]])
    pts = np.array([[50.0, 40.0]])
    assert vertical_shift_rows(H, pts)[0] == pytest.approx(10.0)
    # imaged 10 row times later, so it must trigger 10 row times earlier (CVPR04 §4)
    phases = retiming_phases({3: H}, (100, 80), row_time_s=1e-4)
    assert phases[3] == pytest.approx(-1e-3)


def test_slicing_recovers_a_moving_edge_from_rolling_shutter_frames():
    """K staggered rolling-shutter frames of an edge moving right; slicing at time t gives the edge at x(t)
    on every row, while each raw frame shows it sheared."""
    h, w, k = 40, 200, 24
    v_px_per_s, row_time, dt = 20_000.0, 1e-4, 2e-4
    triggers = np.arange(k) * dt
    times = triggers[:, None, None] + (np.arange(h)[None, :, None] + 0.5) * row_time + np.zeros((1, 1, w))
    xs = np.arange(w)[None, None, :] + 0.5
    images = (xs < 20 + v_px_per_s * times).astype(np.float32)[..., None].repeat(3, axis=-1) * 200
    vol = AlignedVolume(images, times, np.ones((k, h, w), bool), np.arange(k), triggers)
    t = 0.0043  # bracketed on every row: row 39 is first exposed at 3.95 ms, the last frame starts at 4.6 ms
    out = slice_volume(vol, np.array([t]))[0, ..., 0]
    edge_rows = (out > 100).sum(axis=1)
    assert np.ptp(edge_rows) <= 2  # one instant on every row: no shear
    assert edge_rows.mean() == pytest.approx(20 + v_px_per_s * t, abs=1.5)
    raw_edges = (images[int(t / dt), ..., 0] > 100).sum(axis=1)
    assert np.ptp(raw_edges) > 50  # the rolling-shutter frame itself is sheared


def test_deconvolution_of_overlapped_box_exposures():
    """Samples that are box averages over 3.84 frame times (12 × 205 µs at 1560 fps), staggered by one:
    deconvolution makes a sharp temporal edge (an object boundary passing a pixel) sharp again (CVPR04
    fig. 11), where the blurred samples spread it over ~4 frames."""
    from pipeline.deconvolve import box_matrix, deconvolve_volume

    hz, k = 1560.0, 60
    e_frames = 12 * 205e-6 * hz
    n = box_matrix(k, e_frames).shape[1]
    truth = np.where(np.arange(n) >= 30, 200.0, 40.0)[:, None, None] * np.ones((1, 4, 4))
    rng = np.random.default_rng(0)
    samples = np.tensordot(box_matrix(k, e_frames), truth, axes=1) + rng.normal(0, 1.0, (k, 4, 4))
    times = (np.arange(k) / hz + e_frames / hz / 2)[:, None, None] + np.zeros((1, 4, 4))
    vol = AlignedVolume(samples[..., None].repeat(3, -1).astype(np.float32), times, np.ones((k, 4, 4), bool),
                        np.arange(k), times[:, 0, 0])
    out = deconvolve_volume(vol, hz, e_frames / hz, regularisation=0.002)  # noise σ = 1 DN: little needed

    def rise_frames(x):  # 10 %→90 % transition length, frames
        x = x.mean(axis=(1, 2))
        lo, hi = x[:20].mean(), x[-10:].mean()
        return np.argmax(x > lo + 0.9 * (hi - lo)) - np.argmax(x > lo + 0.1 * (hi - lo))

    assert rise_frames(samples) >= 3
    assert rise_frames(out.images[..., 0]) <= 1
    np.testing.assert_allclose(out.times_s[1] - out.times_s[0], 1 / hz)


def test_missing_frames_are_reported():
    from pipeline.highspeed import missing_frames

    frames = [({"camera": c, "frame": f}, None) for c in range(3) for f in range(2) if (c, f) != (1, 1)]
    assert missing_frames(frames, [0, 1, 2]) == [(1, 1)]
    assert missing_frames(frames, [0, 1, 2, 3]) == [(1, 1), (3, 0), (3, 1)]
