"""`pipeline.highspeed.volume.align` and `frame_times_s` against hand-built frames with known homographies.

Everything here is analytic: a known camera → reference homography, identity colour correction, and the
README's conventions (pixel (0, 0) covers [0, 1)², its centre is (0.5, 0.5); row r is exposed over
[trigger + r·row_time, + exposure)). So reference pixel (x, y) — centre (x + 0.5, y + 0.5) — of a camera
translated by (dx, dy) comes from source point (x + 0.5 − dx, y + 0.5 − dy), i.e. source row
y_src = y + 0.5 − dy in continuous coordinates, exposed at mid-time
trigger + (y_src − 0.5)·row_time + exposure/2.
"""

import numpy as np
import pytest

from pipeline.calibration.file import Calibration
from pipeline.highspeed.volume import AlignedVolume, Coverage, align, frame_times_s

FPS = 30.0
W, H = 40, 30
ROW_TIME = 51.25e-6 * 480 / H  # rows binned to keep the 24.6 ms readout
EXPOSURE = 3 * 205e-6


def _identity_calibration(homographies: dict[int, np.ndarray], excluded=None, luts=None, ccms=None):
    cams = list(homographies)
    return Calibration(
        reference=cams[0],
        homographies=homographies,
        registers={k: {"gain": [8, 8, 8], "offset": [16, 16, 16]} for k in cams},
        luts=luts or {k: np.tile(np.arange(256.0), (3, 1)) for k in cams},
        ccms=ccms or {k: np.eye(3) for k in cams},
        excluded=excluded or {},
    )


def _entry(camera: int, frame: int, slot: int, phase_s: float) -> dict:
    return {"camera": camera, "frame": frame, "slot": slot,
            # a deliberately wrong "true" trigger: align must use the nominal one, never this
            "trigger_s": 99.0,
            "row_time_s": ROW_TIME, "exposure_s": EXPOSURE, "registers": {"phase_s": phase_s}}


def _translation(dx: float, dy: float) -> np.ndarray:
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def _rotation_about(theta: float, cx: float, cy: float, dx: float, dy: float) -> np.ndarray:
    """Rotate by theta about (cx, cy), then translate by (dx, dy): camera → reference."""
    c, s = np.cos(theta), np.sin(theta)
    to_c = _translation(-cx, -cy)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return _translation(cx + dx, cy + dy) @ rot @ to_c


def _ramp_image() -> np.ndarray:
    """8-bit RGB whose value at pixel (col i, row j) is linear in (i, j), a different plane per channel:
    bilinear interpolation reproduces a linear function exactly, so a warped ramp can be predicted."""
    j, i = np.mgrid[0:H, 0:W].astype(float)
    img = np.stack([2.0 * i + 3.0 * j + 10, 200 - 3.0 * i + 1.0 * j, 1.0 * i + 2.0 * j + 40], axis=-1)
    assert img.min() >= 0 and img.max() <= 255
    return img.astype(np.uint8)


def _ramp_at(x_centre: np.ndarray, y_centre: np.ndarray) -> np.ndarray:
    """The ramp's value at continuous camarray coordinates (pixel centre of (i, j) is (i + 0.5, j + 0.5))."""
    i, j = x_centre - 0.5, y_centre - 0.5
    return np.stack([2.0 * i + 3.0 * j + 10, 200 - 3.0 * i + 1.0 * j, 1.0 * i + 2.0 * j + 40], axis=-1)


def _nominal(frame: int, slot: int, phase: float, n: int) -> float:
    return frame / FPS + slot / (n * FPS) + phase


def test_integer_translation_shifts_the_image_and_times_follow_the_source_row():
    rng = np.random.default_rng(3)
    src = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    dx, dy = 5, -4  # reference = source moved 5 px right and 4 px up
    n, phase = 4, 2.5e-4
    cal = _identity_calibration({2: _translation(dx, dy)})
    vol = align([(_entry(2, 1, 3, phase), src)], cal, FPS, n, ROW_TIME, EXPOSURE)

    assert vol.images.shape == (1, H, W, 3) and vol.times_s.shape == (1, H, W)
    y, x = np.mgrid[0:H, 0:W]
    sx, sy = x - dx, y - dy  # integer source pixel of each reference pixel
    inside = (sx >= 0) & (sx < W) & (sy >= 0) & (sy < H)
    np.testing.assert_array_equal(vol.valid[0], inside)
    assert np.isnan(vol.images[0][~inside]).all()

    interior = (sx >= 1) & (sx < W - 1) & (sy >= 1) & (sy < H - 1)  # away from the source's borders
    assert interior.sum() > 0.5 * H * W
    np.testing.assert_allclose(vol.images[0][interior], src[sy[interior], sx[interior]].astype(np.float32),
                               atol=1e-3)

    # pixel (x, y) of the reference comes from source row y - dy (centre y + 0.5 - dy)
    y_src = y + 0.5 - dy
    want = _nominal(1, 3, phase, n) + (y_src - 0.5) * ROW_TIME + EXPOSURE / 2
    np.testing.assert_allclose(vol.times_s[0], want, rtol=0, atol=1e-12)
    # times depend on the source row only: constant along reference rows, one row time per row
    assert np.ptp(vol.times_s[0], axis=1).max() < 1e-15
    np.testing.assert_allclose(np.diff(vol.times_s[0, :, 0]), ROW_TIME, rtol=1e-9)
    assert vol.slots_s[0] == pytest.approx(1 / FPS + 3 / (n * FPS), abs=1e-15)
    assert list(vol.cameras) == [2]


def test_subpixel_translation_uses_the_pixel_centre_convention():
    """A fractional shift of a linear ramp: bilinear resampling is exact (OpenCV 5 interpolates at the float
    position; older versions quantised it to 1/32 px), so a half-pixel slip in the convention (≥ 1 DN here)
    would show."""
    dx, dy = 3.25, 2.75
    cal = _identity_calibration({0: _translation(dx, dy)})
    vol = align([(_entry(0, 0, 0, 0.0), _ramp_image())], cal, FPS, 1, ROW_TIME, EXPOSURE)
    y, x = np.mgrid[0:H, 0:W]
    xs, ys = x + 0.5 - dx, y + 0.5 - dy  # source point of each reference pixel centre
    inner = (xs >= 1.5) & (xs <= W - 1.5) & (ys >= 1.5) & (ys <= H - 1.5)
    np.testing.assert_allclose(vol.images[0][inner], _ramp_at(xs, ys)[inner], atol=0.15)
    np.testing.assert_array_equal(vol.valid[0], (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H))
    want = (ys - 0.5) * ROW_TIME + EXPOSURE / 2
    np.testing.assert_allclose(vol.times_s[0], want, rtol=0, atol=1e-12)


def test_a_pixel_whose_taps_leave_the_source_is_missing_in_every_channel():
    """Regression: the warp's border value was (NaN, 0, 0, 0), so green and blue were blended with 0 along a
    one-pixel rim of every warped frame while red was missing there."""
    cal = _identity_calibration({0: _translation(2.5, -1.25)})
    vol = align([(_entry(0, 0, 0, 0.0), _ramp_image())], cal, FPS, 1, ROW_TIME, EXPOSURE)
    missing = np.isnan(vol.images[0])
    assert missing.any()
    assert (missing == missing[..., :1]).all()  # all three channels missing together, or none
    assert np.nanmin(vol.images[0][..., 1]) >= _ramp_image()[..., 1].min() - 1e-3  # no value pulled toward 0


def test_small_rotation_warp_validity_and_row_time_map():
    theta, dx, dy = np.deg2rad(2.0), 1.5, -2.0
    Hm = _rotation_about(theta, W / 2, H / 2, dx, dy)
    n, phase = 3, -1.0e-4  # a negative phase: the nominal trigger moves earlier
    cal = _identity_calibration({1: Hm})
    vol = align([(_entry(1, 2, 1, phase), _ramp_image())], cal, FPS, n, ROW_TIME, EXPOSURE)

    # source point of each reference pixel centre, by undoing translation then rotation analytically
    y, x = np.mgrid[0:H, 0:W]
    u, v = x + 0.5 - dx - W / 2, y + 0.5 - dy - H / 2
    c, s = np.cos(theta), np.sin(theta)
    xs, ys = c * u + s * v + W / 2, -s * u + c * v + H / 2

    inside = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
    np.testing.assert_array_equal(vol.valid[0], inside)
    assert (~inside).any() and inside.mean() > 0.7
    assert np.isnan(vol.images[0][~inside]).all()
    inner = (xs >= 1.5) & (xs <= W - 1.5) & (ys >= 1.5) & (ys <= H - 1.5)
    np.testing.assert_allclose(vol.images[0][inner], _ramp_at(xs, ys)[inner], atol=0.2)

    want = _nominal(2, 1, phase, n) + (ys - 0.5) * ROW_TIME + EXPOSURE / 2
    np.testing.assert_allclose(vol.times_s[0], want, rtol=0, atol=1e-12)
    # rotated: the source row, hence the time, changes along a reference row (by sin θ rows per pixel)
    np.testing.assert_allclose(np.diff(vol.times_s[0], axis=1), -s * ROW_TIME, rtol=1e-9)


def test_strong_zoom_keeps_pixel_centres_on_pixel_centres():
    """Reference = the camera magnified 1.6× about the origin and rotated 10°: where the linear part is far
    from the identity, mixing up OpenCV's integer pixel centres with camarray's half-integer ones moves the
    sample by (A − I)·½ px — over 1 DN on this ramp — so this pins the warp's convention."""
    zoom, theta = 1.6, np.deg2rad(10.0)
    c, s = np.cos(theta), np.sin(theta)
    Hm = np.array([[zoom * c, -zoom * s, 4.0], [zoom * s, zoom * c, -3.0], [0.0, 0.0, 1.0]])
    cal = _identity_calibration({0: Hm})
    vol = align([(_entry(0, 0, 0, 0.0), _ramp_image())], cal, FPS, 1, ROW_TIME, EXPOSURE)
    y, x = np.mgrid[0:H, 0:W]
    u, v = (x + 0.5 - 4.0) / zoom, (y + 0.5 + 3.0) / zoom
    xs, ys = c * u + s * v, -s * u + c * v  # rotate back by −θ
    inside = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
    np.testing.assert_array_equal(vol.valid[0], inside)
    inner = (xs >= 1.5) & (xs <= W - 1.5) & (ys >= 1.5) & (ys <= H - 1.5)
    assert inner.sum() > 200
    np.testing.assert_allclose(vol.images[0][inner], _ramp_at(xs, ys)[inner], atol=0.25)
    np.testing.assert_allclose(vol.times_s[0], (ys - 0.5) * ROW_TIME + EXPOSURE / 2, rtol=0, atol=1e-12)


def test_excluded_cameras_are_skipped_and_frames_come_out_in_slot_order():
    rng = np.random.default_rng(11)
    n = 4
    order = {0: 2, 1: 0, 2: 3, 3: 1}  # camera → slot (firing order is not camera order)
    phases = {0: 3e-4, 1: 0.0, 2: 1e-4, 3: 2e-4}
    Hs = {k: _translation(k - 1.0, 0.5 * k) for k in (0, 1, 2)}  # camera 3 excluded: no homography
    cal = _identity_calibration(Hs, excluded={3: "response out of line"})
    frames = [(_entry(k, f, order[k], phases[k]), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
              for f in (1, 0) for k in (3, 2, 1, 0)]  # shuffled: later frames first, cameras reversed
    vol = align(frames, cal, FPS, n, ROW_TIME, EXPOSURE)

    want = sorted((f / FPS + order[k] / (n * FPS), k, f) for f in (0, 1) for k in (0, 1, 2))
    assert len(vol.images) == 6 and 3 not in vol.cameras
    assert list(vol.cameras) == [k for _, k, _ in want]
    np.testing.assert_allclose(vol.slots_s, [t for t, _, _ in want], rtol=0, atol=1e-15)
    assert np.all(np.diff(vol.slots_s) > 0)
    # each frame keeps its own image, homography and nominal trigger (phase included)
    by_key = {(e["camera"], e["frame"]): img for e, img in frames}
    y = np.arange(H)[:, None] + np.zeros((1, W))
    for i, (_, k, f) in enumerate(want):
        dx, dy = Hs[k][0, 2], Hs[k][1, 2]
        t0 = _nominal(f, order[k], phases[k], n)
        np.testing.assert_allclose(vol.times_s[i], t0 + (y + 0.5 - dy - 0.5) * ROW_TIME + EXPOSURE / 2,
                                   rtol=0, atol=1e-12)
        if dx == int(dx) and dy == int(dy):
            sx, sy = 10 - int(dx), 12 - int(dy)
            np.testing.assert_allclose(vol.images[i, 12, 10], by_key[(k, f)][sy, sx], atol=1e-3)


def test_colour_correction_is_applied_before_warping():
    """LUT then CCM (corrected = lut(v) @ ccm.T): a LUT halving every value and a CCM swapping R and B."""
    rng = np.random.default_rng(5)
    src = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    lut = np.tile(np.arange(256.0) / 2, (3, 1))
    swap = np.array([[0.0, 0, 1], [0, 1, 0], [1, 0, 0]])
    cal = _identity_calibration({0: _translation(0, 0)}, luts={0: lut}, ccms={0: swap})
    vol = align([(_entry(0, 0, 0, 0.0), src)], cal, FPS, 1, ROW_TIME, EXPOSURE)
    inner = (slice(1, H - 1), slice(1, W - 1))
    np.testing.assert_allclose(vol.images[0][inner], src[inner][..., ::-1] / 2.0, atol=1e-3)


def _volume(centre_times: np.ndarray, slots: np.ndarray, centre_valid: np.ndarray, h=5, w=7):
    """A hand-built volume whose only meaningful samples are at the centre pixel (h//2, w//2); every other
    pixel holds a time far away, so reading the wrong pixel would show."""
    k = len(slots)
    times = np.full((k, h, w), 10.0) + np.arange(h * w).reshape(1, h, w)
    times[:, h // 2, w // 2] = centre_times
    valid = np.ones((k, h, w), bool)
    valid[:, h // 2, w // 2] = centre_valid
    return AlignedVolume(np.zeros((k, h, w, 3), np.float32), times, valid, np.arange(k), slots)


def test_frame_times_are_slots_plus_the_median_delay_at_the_centre():
    slots = np.arange(5) / 1560.0
    delays = np.array([1.0e-3, 1.3e-3, 0.9e-3, 1.1e-3, 1.2e-3])  # median 1.1 ms
    vol = _volume(slots + delays, slots, np.ones(5, bool))
    np.testing.assert_allclose(frame_times_s(Coverage.of_volume(vol)), slots + 1.1e-3, rtol=0, atol=1e-15)
    # a constant delay only moves the time origin: the spacing stays the slots'
    np.testing.assert_allclose(np.diff(frame_times_s(Coverage.of_volume(vol))), np.diff(slots), rtol=1e-9)


def test_frame_times_ignore_frames_invalid_at_the_centre():
    slots = np.arange(6) / 1560.0
    delays = np.array([1.0e-3, 0.9e-3, 5.0e-3, 1.1e-3, 7.0e-3, 1.2e-3])
    ok = np.array([True, True, False, True, False, True])  # the two outliers are out of view there
    vol = _volume(slots + delays, slots, ok)
    want = np.median(delays[ok])  # 1.05 ms; with the invalid frames it would be 1.15 ms
    assert want == pytest.approx(1.05e-3)
    np.testing.assert_allclose(frame_times_s(Coverage.of_volume(vol)), slots + want, rtol=0, atol=1e-15)
