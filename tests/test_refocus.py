"""Synthetic aperture refocusing (SIG05 §6): the refocus homographies against the true geometry, the
combiners, and bad input."""

import numpy as np
import pytest
from conftest import (
    SMALL_RIG,
    assert_traced,
    copy_calibration,
    host_side_only,
    require_chromium,
    run_main,
)

from common.errors import SensorError
from pipeline.aperture.refocus import FocalPlane, combine, refocus_homographies
from pipeline.calibration.file import Calibration
from pipeline.geometric import apply_homography, board_grid, fit_homography
from simulator.config import RigConfig
from simulator.rig import build_rig

SQUARE_M = 0.07


def _calibration(rig):
    """What a perfect calibration of ``rig`` would hold: true plane homographies, true offsets, the plane's
    own coordinates (a board of SQUARE_M squares centred on the axis at the object plane)."""
    z0 = rig.config.object_distance_m
    ref = rig.cameras[rig.reference]
    xs, ys = np.meshgrid(np.arange(11) - 5.0, np.arange(8) - 3.5)
    board = np.c_[xs.ravel() * SQUARE_M, ys.ravel() * SQUARE_M, np.full(xs.size, z0)]
    G, _ = fit_homography(ref.project(board), board_grid((11, 8)))
    H = {c.index: rig.homography_to_reference(c.index) for c in rig.cameras}
    positions = {c.index: (c.center_m - ref.center_m)[:2] for c in rig.cameras}
    return Calibration(rig.reference, H, {}, {}, {}, {}, positions, G, SQUARE_M, z0)


@pytest.mark.parametrize("preset,variation,plane", [
    ("sig05-wide", True, FocalPlane(1.7)), ("sig05-wide", True, FocalPlane(6.0)),
    ("stanford-52", False, FocalPlane(2.5, 20.0, -15.0))], ids=["near", "far", "tilted"])
def test_points_on_the_focal_plane_land_where_the_reference_sees_them(preset, variation, plane):
    """Every point of the focal plane, seen by camera k and mapped by its refocus homography, lands on the
    reference camera's image of it; off the plane it does not. Fronto-parallel planes: converged, varied
    cameras (sig05-wide), exactly. A tilted plane: exactly where the reference camera faces the plane
    (FocalPlane's docstring: otherwise the slope is off by tan θ·W0/Z0)."""
    rig = build_rig(RigConfig(preset=preset, resolution=(320, 240), variation=variation), np.random.default_rng(2))
    cal = _calibration(rig)
    Hs = refocus_homographies(cal, plane, (320, 240))
    ref = rig.cameras[rig.reference]
    # points on the plane: along the reference camera's rays through a grid of pixels
    px = np.stack(np.meshgrid(np.linspace(20, 300, 8), np.linspace(20, 220, 6)), -1).reshape(-1, 2)
    rays = (np.linalg.inv(ref.K) @ np.c_[px, np.ones(len(px))].T).T @ ref.R  # world directions
    n = np.array([0.0, -np.tan(np.radians(plane.tilt_x_deg)), 1.0])  # Z − x·tan θy − y·tan θx = Zp
    n[0] = -np.tan(np.radians(plane.tilt_y_deg))
    c_ray = (np.linalg.inv(ref.K) @ [160, 120, 1.0]) @ ref.R
    pivot = ref.center_m + c_ray * (plane.depth_m - ref.center_m[2]) / c_ray[2]
    t = ((pivot - ref.center_m) @ n) / (rays @ n)
    points = ref.center_m + rays * t[:, None]
    worst = 0.0
    for cam in rig.cameras:
        got = apply_homography(Hs[cam.index], cam.project(points))
        worst = max(worst, np.abs(got - ref.project(points)).max())
    assert worst < 1e-3  # pixels: exact up to the fitted plane homography
    off = points.copy()
    off[:, 2] *= 1.2  # 20 % farther: misregistered by parallax in the off-centre cameras
    spread = max(np.abs(apply_homography(Hs[c.index], c.project(off)) - ref.project(off)).max() for c in rig.cameras)
    assert spread > 1.0


def test_combiners_average_the_views_that_see_a_pixel():
    views = np.array([[[[1.0, 1, 1]]], [[[3.0, 3, 3]]], [[[np.nan] * 3]], [[[11.0, 11, 11]]]], np.float32)
    valid = ~np.isnan(views[..., 0])
    mean, weight = combine(views, valid, "mean")
    median, _ = combine(views, valid, "median")
    assert weight[0, 0] == 3 and mean[0, 0, 0] == pytest.approx(5.0) and median[0, 0, 0] == 3.0
    nobody = np.full((2, 1, 1, 3), np.nan, np.float32)
    image, w = combine(nobody, np.zeros((2, 1, 1), bool))
    assert np.isnan(image).all() and w[0, 0] == 0


@pytest.mark.parametrize("kw,needle", [({"depth_m": -1.0}, "in front of the cameras"),
                                       ({"depth_m": 3.0, "tilt_x_deg": 90.0}, "along the optical axes"),
                                       ({"depth_m": float("nan")}, "in front of the cameras")])
def test_bad_focal_planes_are_refused(kw, needle):
    with pytest.raises(SensorError, match=needle):
        FocalPlane(**kw)


def test_a_plane_passing_behind_the_cameras_in_view_is_refused():
    rig = build_rig(RigConfig(preset="sig05-wide", resolution=(320, 240)), np.random.default_rng(2))
    with pytest.raises(SensorError, match="passes behind the cameras"):
        refocus_homographies(_calibration(rig), FocalPlane(20.0, 0.0, 75.0), (320, 240))


CAMARRAY = [__import__("sys").executable, "-m", "camarray.cli"]


@pytest.fixture(scope="module")
def calibrated_capture(module_tmp, calibrated_rig):
    """The checkerboard at 3 m through a 2×3 grid, calibrated (plane + parallax) and captured through the
    sensors with the calibrated registers."""
    import subprocess

    d = module_tmp("sap") / "board"
    for cmd in (["render", "checkerboard", *SMALL_RIG, "--duration", "0.0333", "--spp", "4", "--quiet", "--out", str(d)],
                ["capture", str(d), "--registers", str(calibrated_rig[0] / "calibration.json"), "--stream", "raw",
                 "--quiet"]):
        p = subprocess.run([*CAMARRAY, *cmd], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
    copy_calibration(calibrated_rig[0], d)  # the suite's calibration of this rig (tests/conftest.py)
    return d


def _sharpness(image):
    """Mean squared horizontal gradient over the centre third (where the board is)."""
    h, w = image.shape[:2]
    g = np.nan_to_num(image.mean(-1))[h // 3: 2 * h // 3, w // 3: 2 * w // 3]
    return float(np.mean(np.diff(g, axis=1) ** 2))


def test_refocus_command_is_sharpest_at_the_targets_depth(calibrated_capture, tmp_path):
    import json
    import subprocess

    sharp = {}
    for z in (2.0, 3.0, 4.5):
        out = tmp_path / f"z{z}.png"
        p = subprocess.run([*CAMARRAY, "refocus", str(calibrated_capture), "--depth", str(z), "--out", str(out)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
        record = json.loads(out.with_suffix(".json").read_text())
        assert record["weight_max"] == 6 and out.exists()
        assert_traced(out.parent, record, out.name, out.with_suffix(".npy").name)
        sharp[z] = _sharpness(np.load(out.with_suffix(".npy")))
    assert sharp[3.0] > 1.3 * sharp[2.0] and sharp[3.0] > 1.3 * sharp[4.5], sharp  # the board is at 3 m
    p = subprocess.run([*CAMARRAY, "refocus", str(calibrated_capture), "--stack", "2,4.5,3", "--combine", "median",
                        "--out", str(tmp_path / "stack")], capture_output=True, text=True)
    assert p.returncode == 0 and (tmp_path / "stack" / "focal_stack.mp4").exists(), p.stderr[-2000:]
    assert len(list((tmp_path / "stack").glob("focus_*.png"))) == 3


def test_refocus_runs_with_every_truth_file_deleted(calibrated_capture, tmp_path):
    """The truth firewall for synthetic apertures: a copy holding only what the host has — its calibration
    and the streamed frames (``sensor-*/``), no render, no rig, no ground truth, no targets — refocuses to the
    same picture, bit for bit."""
    import subprocess

    bare = host_side_only(calibrated_capture, tmp_path / "bare")
    pictures = []
    for source in (calibrated_capture, bare):
        out = tmp_path / f"{source.name}.png"
        p = subprocess.run([*CAMARRAY, "refocus", str(source), "--depth", "3.0", "--out", str(out)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
        pictures.append(np.load(out.with_suffix(".npy")))
    np.testing.assert_array_equal(pictures[0], pictures[1])


@pytest.mark.parametrize("args,needle", [
    (["--depth", "-1"], "in front of the cameras"),
    (["--plane", "3,90,0"], "along the optical axes"),
    (["--plane", "3,0"], "must be 3 comma-separated numbers"),
    (["--depth", "3", "--stack", "2,4,3"], "exactly one of"),
    (["--depth", "3", "--combine", "max"], "choose one of mean, median"),
])
def test_refocus_bad_input_gets_one_line_errors(calibrated_capture, tmp_path, capfd, args, needle):
    p = run_main(["refocus", str(calibrated_capture), *args, "--out", str(tmp_path / "x.png")], capfd)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "x.png").exists()


def test_refocus_without_a_calibration_says_how_to_make_one(tmp_path, capfd):
    p = run_main(["refocus", str(tmp_path), "--depth", "3", "--out", str(tmp_path / "x.png")], capfd)
    assert p.returncode == 2 and "camarray calibrate" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_the_live_view_in_headless_chromium_refocuses_when_the_slider_moves(calibrated_capture, tmp_path):
    """camarray view's page in Debian's headless Chromium: it loads a picture, the depth slider is moved (an
    input event, as a hand would), the page asks for and shows the picture at the new depth — which differs
    from the first and matches camarray refocus at that depth."""
    import re
    import subprocess
    import urllib.parse
    import urllib.request

    import cv2

    from camarray.apps.aperture.live_view import RefocusService, start
    from camarray.report.browser import chromium
    from common.jit import prepare_llvm

    require_chromium()
    assert prepare_llvm() is not None
    server = start(RefocusService(str(calibrated_capture)))
    base = f"http://127.0.0.1:{server.server_address[1]}"
    try:
        p = chromium(["--dump-dom", f"{base}/?depth=3.0&move=2.0"])
        body = re.search(r"<body([^>]*)>", p.stdout)
        assert body, p.stdout[-2000:] + p.stderr[-2000:]
        attrs = dict(re.findall(r'data-([a-z]+)="([^"]*)"', body.group(1)))
        assert attrs.get("state") == "loaded", attrs
        src = attrs["src"].replace("&amp;", "&")
        moved = float(urllib.parse.parse_qs(urllib.parse.urlparse(src).query)["depth"][0])
        assert moved == pytest.approx(2.0, abs=0.01)  # the slider's step in 1/Z

        def fetch(path):
            with urllib.request.urlopen(base + path, timeout=60) as r:
                return cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]

        shown, first = fetch(src), fetch("/refocus.png?depth=3.0000&frame=0")
        assert np.abs(shown.astype(int) - first).mean() > 1.0  # the picture changed with the slider
    finally:
        server.shutdown()
        server.server_close()
    out = tmp_path / "cli.png"
    r = subprocess.run([*CAMARRAY, "refocus", str(calibrated_capture), "--depth", f"{moved:.4f}", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    cli = cv2.imread(str(out))[..., ::-1].astype(int)
    assert np.abs(shown - cli).max() <= 1  # the compiled kernel against the NumPy path: 8-bit rounding at most
    shot = tmp_path / "view.png"
    r = subprocess.run([*CAMARRAY, "view", str(calibrated_capture), "--screenshot", str(shot)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and shot.stat().st_size > 10_000, r.stderr[-2000:]


def test_temporal_mattes_find_a_moving_textured_patch_and_not_the_noise():
    """30 frames: a still background with brightness-dependent noise, and a striped patch sliding across
    it. The matte covers the patch's path and almost nothing else (the noise curve is measured from the
    frames themselves)."""
    from pipeline.aperture.matting import temporal_mattes

    rng = np.random.default_rng(0)
    h, w, t = 60, 80, 30
    background = np.tile(np.linspace(40, 200, w), (h, 1))
    frames = np.empty((t, h, w, 3))
    for i in range(t):
        img = background.copy()
        x0 = 20 + i // 3  # slides 10 px over the frames
        img[20:40, x0:x0 + 20] = np.where((np.arange(20) // 2) % 2 == 0, 230.0, 30.0)  # stripes move with it
        frames[i] = (img + rng.normal(0, 1, img.shape) * np.sqrt(1 + 0.05 * img))[..., None]
    matte = temporal_mattes({0: frames})[0]
    path = np.zeros((h, w), bool)
    path[21:39, 22:48] = True  # the patch's sweep, one pixel in from its edges
    assert matte[path].mean() > 0.9
    outside = np.ones((h, w), bool)
    outside[16:44, 16:54] = False
    assert matte[outside].mean() < 0.01


def test_a_windowed_matte_follows_a_moving_disc_where_the_whole_capture_covers_its_sweep():
    """A textured disc crossing a still, noisy background at 1 px per frame: the matte over every frame
    covers its 30 px sweep (the paper's, SIG05 §6.1), the matte over ±2 frames around frame 15 its place at
    that frame, scored against the disc's true matte there (precision and recall)."""
    from pipeline.aperture.matting import temporal_mattes

    rng = np.random.default_rng(3)
    h, w, t, r = 48, 96, 30, 9
    background = rng.uniform(60, 180, (h, w))
    texture = rng.uniform(20, 240, (2 * r + 1, 2 * r + 1))  # moves with the disc
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    disc = xx ** 2 + yy ** 2 <= r ** 2
    frames, truth = np.empty((t, h, w, 3)), np.zeros((t, h, w), bool)
    for i in range(t):
        img = background.copy()
        cx = 20 + i
        patch = img[24 - r:24 + r + 1, cx - r:cx + r + 1]
        patch[disc] = texture[disc]
        truth[i, 24 - r:24 + r + 1, cx - r:cx + r + 1] = disc
        frames[i] = (img + rng.normal(0, 1, img.shape) * np.sqrt(1 + 0.05 * img))[..., None]

    def scores(matte, k):
        m = matte > 0
        return (m & truth[k]).sum() / max(m.sum(), 1), (m & truth[k]).sum() / truth[k].sum()

    p_whole, r_whole = scores(temporal_mattes({0: frames})[0], 15)
    p_win, r_win = scores(temporal_mattes({0: frames}, at=15, window=2)[0], 15)
    assert r_whole > 0.95 and p_whole < 0.45  # the sweep: about (2r + 1) × 48 px for a disc of π r²
    assert r_win > 0.9 and p_win > 0.75, (p_win, r_win)
    # at the capture's first frame the window is shifted inwards (frames 0..4), not cut short
    p0, r0 = scores(temporal_mattes({0: frames}, at=0, window=2)[0], 0)
    assert r0 > 0.85 and p0 > 0.6, (p0, r0)


def test_a_matte_drops_a_flickering_speck_and_keeps_a_moving_surface():
    """A trembling leaf's edge leaves a small flickering speck; a subject, a surface. At 320×240 the matte
    keeps the 20×20 striped patch sliding across the frame and drops a 5×5 speck flickering by 40 DN
    (25 px < MIN_REGION_SHARE of the frame: 38 px), which the 3×3 opening alone would keep."""
    import cv2

    from pipeline.aperture.matting import MIN_REGION_SHARE, temporal_mattes

    rng = np.random.default_rng(5)
    h, w, t = 240, 320, 20
    assert 25 < MIN_REGION_SHARE * h * w < 400
    frames = np.empty((t, h, w, 3))
    for i in range(t):
        img = np.full((h, w), 100.0)
        img[100:120, 50 + i:70 + i] = np.where((np.arange(20) // 2) % 2 == 0, 220.0, 40.0)
        img[30:35, 200:205] += 40.0 * (i % 2)  # the speck
        frames[i] = (img + rng.normal(0, 1, img.shape) * np.sqrt(1 + 0.05 * img))[..., None]
    matte = temporal_mattes({0: frames})[0]
    assert matte[102:118, 55:85].mean() > 0.95 and matte[28:37, 198:207].max() == 0
    s = frames.mean(-1)  # without the region test, the opening alone keeps the speck: the test's mutation
    assert cv2.morphologyEx((s.var(0) > 200).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))[30:35, 200:205].all()


def test_a_matte_window_the_capture_cannot_hold_is_refused_in_one_line():
    from common.errors import SensorError
    from pipeline.aperture.matting import window_frames

    assert window_frames(30, 0, 2) == slice(0, 5) and window_frames(30, 29, 2) == slice(25, 30)
    assert window_frames(30, 10, None) == slice(0, 30) and window_frames(30, 10, 3) == slice(7, 14)
    for frames, at, window in ((30, 0, 1), (10, 0, 5), (30, 30, 2), (30, None, 2)):
        with pytest.raises(SensorError) as e:
            window_frames(frames, at, window)
        assert "\n" not in str(e.value)


def test_matted_refocus_with_every_matte_one_is_the_plain_mean():
    from pipeline.aperture.matting import matted_refocus
    from pipeline.aperture.refocus import refocus

    rig = build_rig(RigConfig(preset="grid", grid_rows=2, grid_cols=2, resolution=(64, 48)), np.random.default_rng(1))
    cal = _calibration(rig)
    rng = np.random.default_rng(2)
    images = {k: rng.uniform(0, 255, (48, 64, 3)).astype(np.float32) for k in cal.homographies}
    ones = {k: np.ones((48, 64), np.float32) for k in images}
    plain, w = refocus(images, cal, FocalPlane(2.5))
    matted, mw = matted_refocus(images, ones, cal, FocalPlane(2.5))
    seen = w > 0
    np.testing.assert_allclose(matted[seen], plain[seen], atol=1e-3)
    np.testing.assert_allclose(mw[seen], w[seen], atol=1e-4)
    none = {k: np.zeros((48, 64), np.float32) for k in images}
    assert np.isnan(matted_refocus(images, none, cal, FocalPlane(2.5))[0]).all()  # no ray passes: black


@pytest.mark.slow
def test_camarray_sap_foliage_end_to_end_on_a_small_rig(tmp_path, capfd):
    """The whole matted-aperture chain on 6 cameras and 6 frames: renders, calibration, sensors, mattes,
    pictures and scores; more of the hidden subject is reached by the matted aperture than one camera sees."""
    import json
    import subprocess

    out = tmp_path / "sap"
    p = subprocess.run([*CAMARRAY, "sap", "foliage", "--rig", "grid", "--grid", "2x3", "--resolution", "320x240",
                        "--duration", "0.2", "--spp", "2", "--quiet", "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"single_camera", "plain_sap", "matted_sap"} and scores["frames"] == 6
    assert_traced(out, scores, "scores.md", "foliage.png")
    assert m["single_camera"]["visible_fraction"] < m["matted_sap"]["visible_fraction"]
    # SIG05 §6.1's mechanism: the plain aperture keeps about K/N of the hidden subject's contrast (the cameras
    # that see it over all of them), the matted one more (measured here 0.55 against K/N = 0.37, matted 0.74;
    # K counted from the mattes, which drop the subject's specks seen through small gaps: MIN_REGION_SHARE)
    # Six cameras are too few for fig. 11's PSNR ordering single < plain < matted: matted is lowest here
    # (16.2 / 17.0 / 15.5 dB: K is one or two cameras at most pixels); results/foliage shows it on 90 cameras
    sig = scores["signal"]
    assert sig["matted"]["measured_gain"] > sig["plain"]["measured_gain"], sig
    assert 0.7 < sig["plain"]["measured_gain"] / sig["plain"]["predicted_k_over_n"] < 1.6, sig
    assert m["single_camera"]["psnr_subject_db"] < m["plain_sap"]["psnr_subject_db"]
    # the reference camera's matte is mostly subject, not backdrop (measured precision 0.80, recall 0.59)
    mv = scores["matte_vs_true_reference"]["all_pixels"]
    assert mv["precision"] > 0.6 and mv["recall"] > 0.4, mv
    snr = scores["snr"]  # averaging lowers the sensor's noise by about √N (plain) and √K (matted), §6.1
    for name, key in (("plain", "predicted_gain_sqrt_n"), ("matted", "predicted_gain_sqrt_k")):
        assert snr[name]["measured_gain"] > 1 and 0.5 < snr[name]["measured_gain"] / snr[name][key] < 2, snr
    assert (out / "foliage.png").stat().st_size > 10_000 and (out / "focal_stack.mp4").exists()
    # the truth firewall: the pipeline's part, from a copy holding only the host's data (its calibration and
    # the streamed frames), gives the same mattes and pictures as from the full run directory
    from camarray.apps.aperture.foliage import host_pictures

    capture = out / "capture"
    sensor = next(capture.glob("sensor-*"))
    bare = host_side_only(capture, tmp_path / "bare")
    full, host_only = host_pictures(str(capture), sensor.name), host_pictures(str(bare), sensor.name)
    for k in full["mattes"]:
        np.testing.assert_array_equal(full["mattes"][k], host_only["mattes"][k])
    for name in ("plain_sap", "matted_sap"):
        np.testing.assert_array_equal(full[name][0], host_only[name][0])
    bad = run_main(["sap", "fan", "--out", str(tmp_path / "x")], capfd)  # in-process
    assert bad.returncode == 2 and "only the foliage scene" in bad.stderr and "Traceback" not in bad.stderr


def test_stripes_survive_a_shift_and_add_whose_step_is_their_period_and_cancel_at_half_of_it():
    """The refocused wall's stripes (camarray.apps.aperture.aliasing): copies of a striped wall shifted by
    whole periods from camera to camera add up to the stripes again; by half a period, they cancel. The
    predicted depths are those where the wall's parallax per camera step is a whole number of courses."""
    from camarray.apps.aperture.aliasing import aliasing_depths_m, main, stripe_amplitude

    period, rows = 8.0, np.arange(240, dtype=float)[:, None, None]

    def wall(shift):  # luma 100 ± 20 in horizontal stripes, shifted down by ``shift`` px
        return np.broadcast_to(100 + 20 * np.cos(2 * np.pi * (rows - shift) / period), (240, 64, 3))

    assert stripe_amplitude(wall(0), period) == pytest.approx(0.2, rel=0.02)  # 20 / 100
    assert stripe_amplitude(np.full((240, 64, 3), 100.0), period) < 1e-9
    whole = np.mean([wall(k * period) for k in range(6)], 0)
    half = np.mean([wall(k * period / 2) for k in range(6)], 0)
    assert stripe_amplitude(whole, period) == pytest.approx(0.2, rel=0.02) and stripe_amplitude(half, period) < 0.01
    wall_m, pitch_m, step_m, f = 4.5, 0.075, 0.0762, 490.0
    (z1,) = aliasing_depths_m(wall_m, pitch_m, step_m, (1.8, 3.2))
    assert f * step_m * (1 / z1 - 1 / wall_m) == pytest.approx(pitch_m * f / wall_m)  # one course per step
    assert aliasing_depths_m(wall_m, pitch_m, 2 * step_m, (1.8, 3.2)) == pytest.approx(
        [1 / ((1 / wall_m) * (1 + n * pitch_m / (2 * step_m))) for n in (1, 2, 3)])
    assert main(["/nonexistent", "/tmp/x"]) == 2 and main([]) == 2  # one line, no traceback
