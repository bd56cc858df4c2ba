"""The two high-speed scores no end-to-end test reaches cheaply, on synthetic data with known answers:
where the balloon's burst first shows (CVPR04 figs. 9–10, :mod:`evaluation.highspeed.rupture`) and how
overlapped low-light exposures are scored (CVPR04 §6, :mod:`evaluation.highspeed.overlap`)."""

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d

from evaluation.highspeed.overlap import edge_contrast, score_overlap
from evaluation.highspeed.rupture import MOVING_ID, _first_cleared
from evaluation.truth import GroundTruth
from pipeline.highspeed.reconstruct import Reconstruction, Sequence

H, W = 48, 64


def _bursting_disc(origin_yx, frames: int = 24, start: int = 6, speed_px: float = 3.0) -> np.ndarray:
    """A bright disc on a dark background that vanishes from ``origin_yx`` outwards (a rubber skin torn from
    the tack), ``speed_px`` a frame from frame ``start``; (T, H, W, 3) DN."""
    yy, xx = np.mgrid[:H, :W]
    disc = (yy - 24) ** 2 + (xx - 32) ** 2 < 15**2
    dist = np.hypot(yy - origin_yx[0], xx - origin_yx[1])
    seq = np.full((frames, H, W, 3), 40.0)
    for t in range(frames):
        left = disc & (dist > (t - start) * speed_px) if t >= start else disc
        seq[t][left] = 200.0
    return seq


@pytest.mark.parametrize("origin", [(14, 32), (33, 30), (24, 22)])  # inside the disc, clear of its rim
def test_the_burst_is_found_where_the_skin_tore_first(origin):
    seq = _bursting_disc(origin)
    roi = seq[0, ..., 0] > 100
    yx, why = _first_cleared(seq, roi)
    assert yx is not None and why == "" and np.linalg.norm(yx - origin) < 5.0, (yx, origin)


def test_a_burst_seen_from_the_bottom_is_found_lower():
    """What unsliced rolling-shutter frames show (CVPR04 fig. 10): the same tear, seen first at the bottom."""
    roi = _bursting_disc((12, 32))[0, ..., 0] > 100
    (top, _), (bottom, _) = (_first_cleared(_bursting_disc(o), roi) for o in ((12, 32), (36, 32)))
    assert bottom[0] - top[0] > 15


def test_no_balloon_no_burst_and_it_says_why():
    yx, why = _first_cleared(np.full((12, H, W, 3), 40.0), np.ones((H, W), bool))
    assert yx is None and "0 balloon pixels stand out" in why
    yx, why = _first_cleared(np.full((6, H, W, 3), 40.0), np.ones((H, W), bool))  # too short a sequence
    assert yx is None and "6 frames, fewer than the 4 before and 8 after" in why


def _moving_square(frames: int = 8) -> np.ndarray:
    yy, xx = np.mgrid[:H, :W]
    return np.stack([np.where(((yy // 8) % 2 == 0)[..., None] | ((xx > 10 + 3 * t) & (xx < 30 + 3 * t))[..., None],
                              [0.8, 0.6, 0.4], [0.1, 0.1, 0.1]) for t in range(frames)])


def test_edge_contrast_is_one_when_as_sharp_and_falls_with_blur():
    ideal = _moving_square() * 200
    region = (slice(0, H), slice(0, W))
    assert edge_contrast(ideal, ideal, region) == pytest.approx(1.0)
    assert edge_contrast(0.5 * ideal + 30, ideal, region) == pytest.approx(0.5)  # half the contrast, any offset
    blurred = uniform_filter1d(uniform_filter1d(ideal, 7, axis=1), 7, axis=2)
    assert edge_contrast(blurred, ideal, region) < 0.8
    noisy = ideal + np.random.default_rng(0).normal(0, 10, ideal.shape)  # noise is not sharpness
    assert edge_contrast(noisy, ideal, region) == pytest.approx(1.0, abs=0.05)


def test_score_overlap_ranks_the_exact_reconstruction_above_a_blurred_one():
    """Two low-light sequences of the same truth: one as the ideal camera would deliver it at its exposure,
    one blurred in time (an overlapped exposure not deconvolved). The exact one scores infinite PSNR and full
    edge contrast; the blurred one less of both, in the units of the shortest exposure."""
    rgb = _moving_square()
    times = np.arange(len(rgb)) / 240.0
    ids = np.zeros(rgb.shape[:3], np.uint32)
    yy, xx = np.mgrid[:H, :W]
    for t in range(len(rgb)):
        ids[t][(xx > 10 + 3 * t) & (xx < 30 + 3 * t)] = MOVING_ID
    gt = GroundTruth(rgb, np.ones(rgb.shape[:3]), ids, times, {})
    colour_map = np.c_[np.eye(3) * 400.0, [16.0, 16.0, 16.0]]  # DN per unit radiance, + black level
    steps = 3  # the calibration's exposure, 615 µs

    def delivered(exposure_s):  # what the ideal camera delivers under 1/8 of the light at this exposure
        M = colour_map.copy()
        M[:, :3] *= (1 / 8) * exposure_s / (steps * 205e-6)
        return np.clip(rgb @ M[:, :3].T + M[:, 3], 0, 255)

    short_s, long_s = 205e-6 * 3, 205e-6 * 12
    exact = delivered(short_s).astype(np.float32)
    smeared = uniform_filter1d(delivered(long_s), 4, axis=0).astype(np.float32)  # four frame times, overlapped
    offset = (delivered(long_s) + 4.0).astype(np.float32)  # 4 DN too bright at the long exposure: 1 DN at the short
    recon = Reconstruction({"lowlight-k1": Sequence(exact, times), "lowlight-k4": Sequence(smeared, times),
                            "lowlight-k4b": Sequence(offset, times)}, {},
                           exposures_s={"lowlight-k1": short_s, "lowlight-k4": long_s, "lowlight-k4b": long_s})
    scores = score_overlap(recon, gt, colour_map, steps)
    k1, k4 = scores["k1"], scores["k4"]
    assert k1["frames"] == k4["frames"] == len(rgb)
    assert k1["psnr_center_db"] == float("inf") and k1["edge_contrast_subject"] == pytest.approx(1.0)
    assert k4["psnr_subject_db"] < 40 and k4["edge_contrast_subject"] < 0.9
    # errors are compared in the shortest exposure's DN: 4 DN at 4× the exposure is 1 DN, PSNR 20·log10(255)
    assert scores["k4b"]["psnr_center_db"] == pytest.approx(20 * np.log10(255.0), abs=0.01)


def test_the_burst_frames_are_those_where_the_true_balloon_is_breaking():
    from evaluation.highspeed.rupture import MOVING_ID, burst_frames

    ids = np.zeros((20, 10, 10), np.int32)
    for j in range(20):  # whole for 5 frames, then losing a row per frame, gone from frame 15
        ids[j, max(0, j - 5):, :] = MOVING_ID if j < 15 else 0
    ids[15:] = 0
    assert burst_frames(ids, list(range(20)), n=4) == [5, 6, 14, 15]  # whole, the first and last breaking, gone
    assert burst_frames(ids, list(range(20)), n=5) == [5, 6, 10, 14, 15]
    assert burst_frames(ids, [0, 4, 10, 16, 18]) == [1, 2, 3]  # one scored frame catches it: it and its neighbours
    assert burst_frames(ids, [0, 1, 2, 16, 17]) == []  # scored frames that miss the burst: none
    assert burst_frames(np.zeros((3, 4, 4), np.int32), [0, 1, 2]) == []  # no balloon at all


def test_burst_png_shows_the_balloon_close_up_pixel_for_pixel_with_the_tack_ringed(tmp_path):
    import cv2

    from camarray.apps.highspeed.report import CLOSE_UP_PX, write_burst
    from camarray.apps.pictures import u8

    rng = np.random.default_rng(0)
    frames = rng.uniform(0, 255, (6, 60, 80, 3)).astype(np.float32)
    sequences = {name: (frames, list(range(6))) for name in ("naive", "retimed", "retimed_sliced")}
    box = [20, 40, 30, 60]  # rows 20..39, columns 30..59
    burst = {"sliced_frame": [2, 3], "ground_truth_time_s": [0.0253, 0.0259], "balloon_box_rows_cols_px": box}
    write_burst(str(tmp_path), sequences, frames, burst, [22.0, 45.0])
    sheet = cv2.imread(str(tmp_path / "burst.png"))[..., ::-1]
    k = CLOSE_UP_PX // 20
    assert sheet.shape[1] == 4 * (30 * k + 2) + 2  # four close-ups a row, each 30 columns of k×k blocks
    tile = sheet[2 + 20 * k + 2:2 + 2 * (20 * k + 2) - 2, 2:2 + 30 * k]  # the second row's truth (frame 3)
    assert tile.shape[0] == 20 * k
    # a block far from the ring and below the label is the source pixel, repeated k×k (no smoothing)
    y, x = 15, 5
    np.testing.assert_array_equal(tile[y * k:(y + 1) * k, x * k:(x + 1) * k],
                                  np.broadcast_to(u8(frames[3, 20 + y, 30 + x]), (k, k, 3)))
    # the ring (white over black) is drawn around the tack: at (22, 45) → close-up (2.5 k, 15.5 k), radius 3 k
    cy, cx = round(2.5 * k), round(15.5 * k)
    ring = tile[cy + 3 * k - 1:cy + 3 * k + 2, cx - 1:cx + 2]
    grey = (ring.max(axis=-1) == ring.min(axis=-1))  # the ring's pixels are grey; the random picture's are not
    assert (grey & (ring[..., 0] > 200)).any() and (grey & (ring[..., 0] < 80)).any(), ring
