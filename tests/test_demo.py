"""`camarray demo` — the README's first command — end to end at 320×240, checked for what it is for:
the paper's result on its own scores (CVPR04 §4: unretimed, the interleave's timing is off by many row
times; retimed, "the maximum error is typically under two row times"; slicing removes the rest and the
reconstruction gets closer to the truth), and pictures that are real images of the documented layout.

Seed 1 on purpose: the demo once read the sensor directory of seed 0 whatever seed it was given.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sensors.stream import DEFAULT_BITRATE_BPS, default_bitrate_bps

W, H = 320, 240
SEED = 1
N_CAMERAS = 52
THUMB_W = 200  #: the contact sheets' tile width (camarray.apps.demo._thumbnail)
PAD = 2  #: camarray.apps.pictures.contact_sheet's padding
METHODS = ("naive", "retimed", "retimed_sliced")
MEASURED_RATIO, MEASURED_PSNR_DB = 15.0, 26.4  #: the demo's streams at 1 Mb/s, 320×240 (seed 1, 1 spp; was 4.41:1, 28.7 dB at 4 Mb/s)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo(module_tmp):
    base = module_tmp("demo")
    out, run = base / "results", base / "run"
    p = subprocess.run([sys.executable, "-m", "camarray.cli", "demo", "--out", str(out), "--run-dir", str(run),
                        "--resolution", f"{W}x{H}", "--spp", "1", "--seed", str(SEED)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, run


def _json(path):
    with open(path) as f:
        return json.load(f)


def _read_png(path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, f"{path} does not decode"
    return img[..., ::-1]


def _tiles(sheet, tile_h, tile_w, cols=8):
    rows = (sheet.shape[0] - PAD) // (tile_h + PAD)
    return [sheet[PAD + r * (tile_h + PAD): PAD + r * (tile_h + PAD) + tile_h,
                  PAD + c * (tile_w + PAD): PAD + c * (tile_w + PAD) + tile_w]
            for r in range(rows) for c in range(cols)]


def test_timing_error_falls_from_naive_to_retimed_to_sliced(demo):
    out, _ = demo
    m = _json(out / "scores.json")["methods"]
    assert set(m) == set(METHODS)
    med = {k: m[k]["timing_error_rows_median"] for k in METHODS}
    mx = {k: m[k]["timing_error_rows_max"] for k in METHODS}
    assert med["naive"] > med["retimed"] > med["retimed_sliced"], med
    assert med["naive"] > 5.0  # unretimed: parallax puts the plane many row times off (CVPR04 §4, fig. 8)
    assert mx["retimed"] < 2.0  # "the maximum error is typically under two row times" (CVPR04 §4)
    assert mx["retimed_sliced"] < mx["retimed"] < mx["naive"]


def test_reconstruction_gets_closer_to_the_truth(demo):
    out, _ = demo
    m = _json(out / "scores.json")["methods"]
    for k in METHODS:
        assert m[k]["frames"] > 40
        assert len(m[k]["psnr_center_db_per_frame"]) == m[k]["frames"]
        assert 17 < m[k]["psnr_center_db"] < 23  # measured 19.1 / 19.3 / 20.6 dB (seed 1, 1 spp)
    assert m["naive"]["frames"] == m["retimed"]["frames"]  # scored on the same slots
    # centre third: slicing beats the plain interleave
    assert m["retimed_sliced"]["psnr_center_db"] > m["naive"]["psnr_center_db"] + 0.5
    # inside the alignment's depth of field, where timing (not parallax) sets the error: each step helps
    assert m["naive"]["psnr_dof_db"] < m["retimed"]["psnr_dof_db"] < m["retimed_sliced"]["psnr_dof_db"]
    assert m["retimed_sliced"]["psnr_dof_db"] > m["naive"]["psnr_dof_db"] + 3.0
    # the moving fan is where it should be more often once sliced
    assert m["retimed_sliced"]["moving_iou_center"] > m["naive"]["moving_iou_center"]


def test_summary_carries_the_seed_it_was_given_and_its_own_scores(demo):
    out, run = demo
    s = _json(out / "summary.json")
    assert s["seed"] == SEED
    assert s["cameras"] == s["camera_frames"] == N_CAMERAS
    assert s["resolution"] == [W, H] and s["high_speed_hz"] == pytest.approx(1560.0)
    scores = _json(out / "scores.json")["methods"]
    for k in METHODS:
        assert s["scores"][k]["psnr_center_db"] == pytest.approx(scores[k]["psnr_center_db"], abs=1e-3)
    for name in s["files"]:
        assert (out / name).stat().st_size > 0, name
    # every stage used seed 1: the render, the sensors, and no seed-0 sensor pass anywhere in the run
    assert _json(run / "naive" / "manifest.json")["seed"] == SEED
    assert _json(run / "run.json")["sensor_seed"] == SEED
    sensor_dirs = [d for sub in ("naive", "retimed") for d in os.listdir(run / sub) if d.startswith("sensor-")]
    assert sensor_dirs and all(d.endswith(f"-s{SEED}") for d in sensor_dirs), sensor_dirs


def test_compression_ratio_is_the_streams_own_and_fits_the_bit_rate(demo):
    out, run = demo
    s = _json(out / "summary.json")
    rate = default_bitrate_bps((W, H), 30)  # the paper's 4 Mb/s at 640×480, scaled with the pixels: 1 Mb/s
    assert rate == DEFAULT_BITRATE_BPS // 4 and s["bitrate_bps"] == rate
    sensor_dir = run / "naive" / f"sensor-ov8610-mpeg2-{rate // 1000}kbps-s{SEED}"
    host = _json(sensor_dir / "manifest.json")
    assert host["seed"] == SEED and host["bitrate_bps"] == rate
    streams = {e["stream"] for e in host["frames"]}
    stream_bytes = sum((sensor_dir / p).stat().st_size for p in streams)
    raw_bytes = len(host["frames"]) * W * H  # 8-bit raw Bayer, one byte per pixel
    assert s["compression_ratio"] == pytest.approx(raw_bytes / stream_bytes, abs=0.006)
    # a constant-rate stream (VBV buffer 1/8 s) over each camera's frames at 30 fps: between the rate alone
    # and the rate plus one full buffer. The raw rate at 320×240 is 18.4 Mb/s, so the ratio is at most 18.4:1
    # (the paper's ≈ 17.5:1 at 640×480: the same bits per pixel)
    seconds = len(host["frames"]) / N_CAMERAS / host["fps"]
    per_camera_bits = 8 * stream_bytes / N_CAMERAS
    assert rate * seconds * 0.95 < per_camera_bits
    assert per_camera_bits < rate * seconds + rate / 8 * 1.05
    assert MEASURED_RATIO - 1.5 < s["compression_ratio"] < W * H * 8 * host["fps"] / rate
    assert MEASURED_PSNR_DB - 2 < s["mpeg2_psnr_db_mean"] < MEASURED_PSNR_DB + 2


def test_contact_sheets_are_52_cameras_then_truth_depth_and_ids(demo):
    out, _ = demo
    th, tw = round(H * THUMB_W / W), THUMB_W
    sheet = _read_png(out / "contact_sheet.png")
    n = N_CAMERAS + 3
    rows = -(-n // 8)
    tiled = rows * (th + PAD) + PAD
    bar = sheet[tiled:]  # beneath the tiles: the depth's colour scale, m, and the ids' colours
    assert sheet.shape[1:] == (8 * (tw + PAD) + PAD, 3) and 40 <= len(bar) <= 80
    assert (bar.min(axis=-1) > 200).sum() > 100 and len(np.unique(bar.reshape(-1, 3), axis=0)) > 100  # text, ramp
    sheet = sheet[:tiled]
    tiles = _tiles(sheet, th, tw)
    for k in range(n):
        assert tiles[k].std() > 5, k  # a picture, not a blank tile
    assert (tiles[n].min(axis=-1) > 200).sum() > 20  # exactly 55 tiles; the empty slot holds the caption's words
    # the cameras see the scene from different places and instants: no two neighbours are identical
    cams = [t.astype(float) for t in tiles[:N_CAMERAS]]
    assert min(np.abs(a - b).mean() for a, b in zip(cams, cams[1:], strict=False)) > 1.0
    # the false-colour depth and id maps have a handful of flat regions, unlike a rendered frame
    assert len(np.unique(tiles[N_CAMERAS + 2].reshape(-1, 3), axis=0)) < len(
        np.unique(tiles[N_CAMERAS].reshape(-1, 3), axis=0)) / 5

    sensed = _read_png(out / "sensors_sheet.png")
    assert sensed.shape == sheet.shape  # 52 tiles also take 7 rows of 8
    stiles = _tiles(sensed, th, tw)
    assert all(stiles[k].std() > 5 for k in range(N_CAMERAS))
    assert (stiles[N_CAMERAS].min(axis=-1) > 200).sum() > 20  # the caption, in the first empty slot
    # the uncalibrated streams are not the renders
    assert np.abs(stiles[0].astype(float) - tiles[0]).mean() > 2.0


def test_comparison_is_four_columns_of_full_size_frames(demo):
    out, _ = demo
    from camarray.apps.pictures import UNMEASURED_RGB  # noqa: PLC0415

    img = _read_png(out / "comparison.png")
    assert img.shape[1] == 4 * (W + PAD) + PAD and img.shape[2] == 3
    rows = (img.shape[0] - PAD) // (H + PAD)
    sheet_h = rows * (H + PAD) + PAD
    assert 1 <= rows <= 4 and 22 <= img.shape[0] - sheet_h < H  # the sheet, then its legend strip
    assert (img[sheet_h:] == UNMEASURED_RGB).all(-1).sum() >= 100  # the legend's unmeasured swatch (12x12)
    tiles = _tiles(img[:sheet_h], H, W, cols=4)
    assert all(t.std() > 5 for t in tiles)
    truth, naive, sliced = (tiles[0].astype(float), tiles[1].astype(float), tiles[3].astype(float))
    assert np.abs(truth - naive).mean() > 1.0 and np.abs(truth - sliced).mean() > 1.0  # distinct columns
    assert _read_png(out / "scores_per_frame.png").std() > 5


def test_videos_hold_one_high_speed_frame_per_video_frame(demo):
    import av

    out, _ = demo
    m = _json(out / "scores.json")["methods"]
    for name, width, n in (("demo.mp4", 3 * W, N_CAMERAS), ("comparison.mp4", 4 * W, m["retimed_sliced"]["frames"])):
        with av.open(str(out / name)) as c:
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        assert len(frames) == n, name
        assert frames[0].shape == (H, width, 3), name
        # pictures, and moving ones: not black, and the fan turns from one high-speed frame to the next
        assert all(f.std() > 5 for f in frames), name
        assert np.mean([np.abs(a.astype(float) - b).mean() for a, b in zip(frames, frames[1:], strict=False)]) > 0.5, name
