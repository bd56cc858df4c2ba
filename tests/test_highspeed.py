"""High-speed reconstruction pieces on synthetic volumes: retiming phases, slicing along constant time."""

import numpy as np
import pytest

from pipeline.highspeed.volume import (
    AlignedVolume,
    retiming_phases,
    slice_volume,
    vertical_shift_rows,
)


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


def _box_samples_of_step(times_s, exposure_s, t_step_s, lo=40.0, hi=200.0):
    """Exact box averages over [t − E/2, t + E/2) of a scene that steps from lo to hi DN at t_step."""
    after = np.clip((times_s + exposure_s / 2 - t_step_s) / exposure_s, 0.0, 1.0)
    return lo + (hi - lo) * after


def _volume(samples, times_s, valid=None):
    k = len(times_s)
    valid = np.ones(times_s.shape, bool) if valid is None else valid
    return AlignedVolume(samples[..., None].repeat(3, -1).astype(np.float32), times_s, valid, np.arange(k),
                         times_s.reshape(k, -1).mean(axis=1))


def _rise_frames(x):  # 10 %→90 % transition length of a pixel's series, frames
    lo, hi = x[:15].mean(), x[-10:].mean()
    return np.argmax(x > lo + 0.9 * (hi - lo)) - np.argmax(x > lo + 0.1 * (hi - lo))


def test_deconvolution_of_overlapped_box_exposures():
    """Samples that are box averages over 3.84 frame times (12 × 205 µs at 1560 fps), staggered by one:
    deconvolution makes a sharp temporal edge (an object boundary passing a pixel) sharp again (CVPR04
    fig. 11), where the blurred samples spread it over ~4 frames; λ by the L-curve rule."""
    from pipeline.highspeed.deconvolve import deconvolve_volume

    hz, k = 1560.0, 60
    exposure = 12 * 205e-6
    times = (np.arange(k) / hz + exposure / 2)[:, None, None] + np.zeros((1, 6, 6))
    rng = np.random.default_rng(0)
    samples = _box_samples_of_step(times, exposure, 30 / hz) + rng.normal(0, 1.0, times.shape)
    out = deconvolve_volume(_volume(samples, times), hz, exposure)
    assert _rise_frames(samples[:, 0, 0]) >= 3
    assert all(_rise_frames(out.volume.images[:, r, c, 0]) <= 1 for r in range(6) for c in range(6))
    np.testing.assert_allclose(out.volume.times_s[1] - out.volume.times_s[0], 1 / hz)
    # the L-curve found a corner inside its search grid, not at either end (a clipped search)
    from pipeline.highspeed.deconvolve import DeconvolutionSettings

    grid = DeconvolutionSettings().lambda_t_grid
    assert all(min(grid) < v < max(grid) for v in out.lambda_t), (out.lambda_t, grid)


def test_deconvolution_uses_each_pixels_own_times_and_skips_missing_samples():
    """Every row samples at its own times (a rolling-shutter offset of 0.45 frame per row, ±0.1 frame
    trigger jitter per sample) and a fifth of the samples are missing (NaN, outside the view): the step
    comes back at the right instant in every pixel. Solving as if the samples sat 1/h apart from the first
    one — the old solver's assumption — puts it up to 2.3 frames off."""
    from pipeline.highspeed.deconvolve import deconvolve_volume

    hz, k, size = 1560.0, 60, 6
    exposure = 12 * 205e-6
    rng = np.random.default_rng(1)
    row_offset = 0.45 * np.arange(size)[None, :, None] / hz
    times = (np.arange(k)[:, None, None] / hz + exposure / 2 + row_offset
             + rng.uniform(-0.1, 0.1, (k, size, size)) / hz)
    t_step = 31.3 / hz
    samples = _box_samples_of_step(times, exposure, t_step) + rng.normal(0, 1.0, times.shape)
    valid = rng.random(times.shape) > 0.2
    samples[~valid] = np.nan

    def crossing_errors_frames(times_told):
        out = deconvolve_volume(_volume(samples, times_told, valid), hz, exposure).volume
        assert np.isfinite(out.images).all()
        first_past_half = np.argmax(out.images[..., 0] > 120.0, axis=0)
        # each pixel's step instant, read on the times the samples really had
        crossing = np.take_along_axis(out.times_s, first_past_half[None], axis=0)[0]
        return (crossing - t_step) * hz, out

    own, out = crossing_errors_frames(times)
    assert np.abs(own).max() < 0.75, own
    assert _rise_frames(out.images[:, size - 1, 0, 0]) <= 2
    idealised = np.arange(k)[:, None, None] / hz + exposure / 2 + np.zeros((1, size, size))
    shifted, _ = crossing_errors_frames(idealised)
    assert np.abs(shifted).max() > 1.5  # the last row 2.25 frames early


def test_a_banded_deconvolution_matches_the_whole_frame_one():
    """Past its memory budget the solve runs in bands of rows with a halo (issue 28, item 6). On a moving slanted
    edge over texture, at a budget that cuts 48 rows into bands of 8: solved near convergence (30 CG steps), the bands give the
    whole frame's result (the halo covers the solve's reach; without it they do not); at the default two CG
    steps, whose inner products are per band, the error against the true scene stays within 2 % of the whole
    frame's."""
    import dataclasses

    from pipeline.highspeed.deconvolve import (
        DeconvolutionSettings,
        _bytes_per_row,
        _System,
        deconvolve_volume,
    )

    hz, k, h, w = 1560.0, 40, 48, 16
    exposure = 8 * 205e-6
    rng = np.random.default_rng(4)
    rows = np.arange(h)[None, :, None]
    times = (np.arange(k)[:, None, None] / hz + exposure / 2 + 0.3 * rows / hz + np.zeros((1, 1, w)))
    edge = (18 + 0.25 * rows + 0.5 * np.arange(w)[None, None, :]) / hz  # a slanted edge sweeping the frame
    texture = 30 * np.sin(np.arange(w)[None, None, :] * 1.3 + rows * 0.7)
    samples = _box_samples_of_step(times, exposure, edge) + texture + rng.normal(0, 1.0, times.shape)
    volume = _volume(samples, times)
    fixed = (0.5, 0.1)  # λ_t, λ_s: the spatial terms couple rows, which is what a band cuts
    t0, n_bins = _System.grid(times.reshape(k, -1), np.ones((k, h * w), bool), hz, exposure)
    per_row = _bytes_per_row(k, w, n_bins, hz, exposure)

    def solve(budget_rows=None, halo=16, cg=DeconvolutionSettings.cg_iterations):
        settings = DeconvolutionSettings(cg_iterations=cg, halo_rows=halo)
        if budget_rows is not None:
            settings = dataclasses.replace(settings, memory_budget_bytes=int(per_row * (budget_rows + 2 * halo)))
        said = []
        out = deconvolve_volume(volume, hz, exposure, fixed, settings, log=said.append).volume
        bands = [line for line in said if line.startswith("solving channel 1 ")]
        assert len(bands) == (1 if budget_rows is None else h // budget_rows), bands  # the budget cuts the frame
        return out

    converged = {name: solve(*args, cg=30).images for name, args in
                 (("whole", ()), ("bands", (8, 16)), ("bands without halo", (8, 0)))}
    gap = {name: float(np.abs(x - converged["whole"]).max()) for name, x in converged.items()}
    assert gap["bands"] < 0.5 and gap["bands without halo"] > 10 * gap["bands"], gap

    def rms_error(out):  # against the scene at each bin's time, away from the grid's ends
        true = 40 + 160 * (out.times_s >= edge) + texture
        d = (out.images[..., 0] - true)[5:-5][out.valid[5:-5]]
        return float(np.sqrt(np.mean(d * d)))

    whole, bands = rms_error(solve()), rms_error(solve(8, 16))
    assert bands <= 1.02 * whole, (bands, whole)


def test_l_curve_corner_is_the_knee():
    from pipeline.highspeed.deconvolve import l_curve_corner

    lambdas = 10.0 ** np.arange(-3, 3.01, 0.25)
    s = np.log(lambdas / 2.0)  # knee at λ = 2: residual flat then rising, penalty falling then flat
    residual = np.exp(np.logaddexp(0, 3 * s))
    penalty = np.exp(np.logaddexp(0, -3 * s))
    assert l_curve_corner(residual, penalty, lambdas) == pytest.approx(2.0, rel=0.5)


def test_colour_error_scroll_sees_sliding_bands_only():
    """Bands of colour error, one per camera, that move down 5 rows per frame (sliced frames) are found to
    scroll at +5; one colour offset per whole frame (interleaved frames) does not scroll."""
    from evaluation.highspeed.scores import colour_error_scroll

    rng = np.random.default_rng(3)
    frames, h, w = 12, 96, 8
    offsets = rng.normal(0, 4.0, (200, 3))  # each "camera's" colour offset, DN
    rows = np.arange(h)
    sliding = np.stack([offsets[(rows + 200 - 5 * f) // 6 % 200] for f in range(frames)])  # (F, H, 3)
    whole = np.stack([np.broadcast_to(offsets[f], (h, 3)) for f in range(frames)])
    ideal = np.full((frames, h, w, 3), 100.0)
    static = np.ones((h, w), bool)
    for pattern, expect in ((sliding, 5.0), (whole, None)):
        seq = ideal + pattern[:, :, None, :] + rng.normal(0, 0.5, ideal.shape)
        scroll = colour_error_scroll(seq, ideal, static)
        if expect is None:
            assert np.isnan(scroll["rows_per_frame"]) and scroll["correlation"] < 0.3
        else:
            assert scroll["rows_per_frame"] == expect and scroll["correlation"] > 0.6


def test_missing_frames_are_reported():
    from pipeline.highspeed.volume import missing_frames

    frames = [({"camera": c, "frame": f}, None) for c in range(3) for f in range(2) if (c, f) != (1, 1)]
    assert missing_frames(frames, [0, 1, 2]) == [(1, 1)]
    assert missing_frames(frames, [0, 1, 2, 3]) == [(1, 1), (3, 0), (3, 1)]
