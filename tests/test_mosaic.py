"""High-resolution and high-dynamic-range mosaics (SIG05 §4.1): the splayed telephoto rig and the vista."""

import numpy as np
import pytest
from conftest import assert_traced

from simulator.config import RigConfig
from simulator.rig import build_rig


def _view_angles(rig):
    axes = np.array([c.R[2] for c in rig.cameras])  # each camera's optical axis in the world
    return np.degrees(np.arctan2(axes[:, 0], axes[:, 2])), np.degrees(np.arctan2(axes[:, 1], axes[:, 2]))


@pytest.mark.parametrize("preset, overlap", [("sig05-mosaic", 0.5), ("sig05-mosaic-55", 0.55), ("sig05-mosaic-10", 0.1)])
def test_mosaic_rig_splays_telephoto_views_to_overlap_by_its_fraction(preset, overlap):
    """12×8 cameras at 34 mm with 50 mm lenses (4.55° × 3.41° at 640×480 of 6.2 µm), turned so that adjacent
    views overlap by ``overlap``: the whole array sees ≈ 30° × 15° at 50 % (SIG05 §4.1)."""
    rig = build_rig(RigConfig(preset=preset, object_distance_m=120.0, variation=False), np.random.default_rng(0))
    assert len(rig.cameras) == 96
    assert rig.cameras[0].K[0, 0] == pytest.approx(0.050 / 6.2e-6)
    hfov = 2 * np.degrees(np.arctan(320 / rig.cameras[0].K[0, 0]))
    vfov = 2 * np.degrees(np.arctan(240 / rig.cameras[0].K[0, 0]))
    assert hfov == pytest.approx(4.55, abs=0.01) and vfov == pytest.approx(3.41, abs=0.01)
    axis = {c.hole: c.R[2] for c in rig.cameras}  # each camera's optical axis in the world

    def angle(a, b):
        return np.degrees(np.arccos(np.clip(axis[a] @ axis[b], -1, 1)))

    across = [angle((r, c), (r, c + 1)) for r, c in axis if (r, c + 1) in axis]
    down = [angle((r, c), (r + 1, c)) for r, c in axis if (r + 1, c) in axis]
    np.testing.assert_allclose(down, vfov * (1 - overlap), rtol=1e-6)  # adjacent views overlap by `overlap`
    tilt = 3.5 * vfov * (1 - overlap)  # pan, then tilt: a row tilted by θ pans by cos θ as much (more overlap)
    assert hfov * (1 - overlap) * np.cos(np.radians(tilt)) * (1 - 1e-3) <= min(across)
    assert max(across) <= hfov * (1 - overlap) * (1 + 1e-6)
    yaw, pitch = _view_angles(rig)
    total = (yaw.max() - yaw.min() + hfov, pitch.max() - pitch.min() + vfov)
    if overlap == 0.5:
        assert total == pytest.approx((30.0, 15.0), abs=1.0)  # SIG05: "30 degrees horizontally and 15 degrees vertically"
    positions = np.array([c.center_m for c in rig.cameras])
    assert np.ptp(positions[:, 0]) == pytest.approx(11 * 0.034) and np.ptp(positions[:, 1]) == pytest.approx(7 * 0.034)


def test_inverse_response_undoes_a_kneed_response_and_confidence_fades_at_the_ends():
    """A camera whose response bends at both ends (sensors.response's knee curve): a sweep of the light box
    at 1–8 steps gives the curve; inverting it recovers each exposure's light to 1 % between the knees and to
    1.5 % on the upper shoulder (PCHIP between sweep points), where the straight line of the linear part is off
    by more than 2 %."""
    from pipeline.mosaic.hdr import confidence, inverse_response
    from sensors.response import ResponseCurve, apply_response

    curve = ResponseCurve("ov8610-knee", 20.0, 200.0, 0.05, 255.0)
    rate = np.array([160e3, 190e3, 150e3])  # DN/s of linear signal on the light box, per channel
    offset = 12.0
    steps = np.arange(1, 9) * 205e-6
    values = apply_response(offset + rate[None] * steps[:, None], curve)
    inv = inverse_response(steps, values)
    t = np.array([0.3e-3, 0.6e-3, 1.2e-3])  # within the sweep; the last on the upper shoulder (green)
    rgb = apply_response(offset + rate * t[:, None], curve)  # (3 exposures, 3 channels)
    E = inv.irradiance(rgb[None], 1.0)[0]
    np.testing.assert_allclose(E[:2], np.repeat(t[:2, None], 3, 1), rtol=0.01)
    np.testing.assert_allclose(E[2], t[2], rtol=0.015)
    straight = (rgb[2] - offset) / rate  # the linear part's line, blind to the knee: 2.5 % short in green
    assert np.abs(straight / t[2] - 1).max() > 0.02
    w = confidence(np.array([[[10, 100, 100], [100, 120, 110], [250, 100, 100]]], np.uint8).repeat(100, 0)
                   .repeat(40, 1))
    assert w[50, :40].max() == 0 and w[50, 50:70].min() > 0.99 and w[50, 80:].max() == 0  # under, mid, clipped
    assert w[0, 60] < 0.1 and 0.4 < w[5, 60] < 0.6  # fading to the image's edge (10 px here)


def test_four_exposures_fuse_a_radiance_ramp_within_a_tenth_of_a_stop_over_a_wider_range_than_any_one():
    """SIG05 fig. 7's fusion on a synthetic ramp: four cameras seeing the same 12-stop radiance ramp at 1, 3, 7
    and 15 steps (a kneed response, 8-bit frames), each through its inverted response and confidence, then the
    confidence-weighted composite. Wherever all four exposures see it, the fused irradiance is the ramp within
    0.1 stops (measured 0.033), and the fusion measures more stops than any one exposure alone. Measured, not
    asserted: where three see it 0.082 stops, two 0.27, one 0.41 — the darkest camera's 16–40 DN, on the
    response's toe and below the light-box sweep's first point (≈ 45 DN), weighted in by the confidence ramp."""
    from pipeline.mosaic.hdr import inverse_response
    from pipeline.mosaic.stitch import (
        FOUR_EXPOSURE_STEPS,
        Registration,
        camera_irradiance,
        camera_matrix,
        composite,
    )
    from sensors.registers import EXPOSURE_STEP_S
    from sensors.response import ResponseCurve, apply_response

    curve = ResponseCurve("ov8610-knee", 20.0, 200.0, 0.05, 255.0)
    rate, offset = np.array([160e3, 190e3, 150e3]), 12.0  # DN/s on the light box (relative irradiance 1)
    sweep = np.arange(1, 9) * EXPOSURE_STEP_S
    response = inverse_response(sweep, apply_response(offset + rate[None] * sweep[:, None], curve))
    w, h = 480, 40
    ramp = 2.0 ** np.linspace(-6, 6, w)  # relative irradiance, 12 stops left to right
    steps = {k: s for k, s in enumerate(s for row in FOUR_EXPOSURE_STEPS for s in row)}
    frames = {k: np.round(np.clip(apply_response(offset + rate * ramp[:, None] * s * EXPOSURE_STEP_S, curve),
                                  0, 255)).astype(np.uint8)[None].repeat(h, 0) for k, s in steps.items()}
    E, weight = camera_irradiance(frames, {k: s * EXPOSURE_STEP_S for k, s in steps.items()}, dict.fromkeys(steps, response),
                                  dict.fromkeys(steps, np.ones((4, 4), np.float32)))
    K = camera_matrix(8000.0, w, h)
    reg = Registration(dict.fromkeys(steps, np.eye(3)), dict.fromkeys(steps, K), 0, 0, list(steps))
    fused = composite(E, weight, reg, K, (w, h)).irradiance[h // 2]
    error = np.abs(np.log2(fused / ramp[:, None])).max(-1)
    seen = np.array([weight[k][h // 2] > 0 for k in steps])  # (4, W): which exposures measured each pixel
    assert error[seen.all(0)].max() < 0.1, error[seen.all(0)].max()  # where all four see it
    measured = np.isfinite(fused).all(-1)
    stops = np.ptp(np.log2(ramp[measured]))
    alone = max(np.ptp(np.log2(ramp[row])) for row in seen)
    assert stops > alone + 2 and stops > 8, (stops, alone)


def test_to_mosaic_maps_a_point_of_the_plane_where_the_mosaic_camera_sees_it():
    """Registration.to_mosaic goes through the plane: a point of z = D seen by a camera off the origin lands
    where a camera at the origin sees it; the rotation-only map misses it by the camera's parallax."""
    from pipeline.mosaic.stitch import Registration, camera_matrix

    rig = build_rig(RigConfig(preset="sig05-mosaic", object_distance_m=120.0, cameras=6), np.random.default_rng(3))
    cam = rig.cameras[5]
    K = camera_matrix(8000.0, 4000.0, 2000.0)
    ray = cam.R.T @ np.linalg.inv(cam.K) @ [100.0, 200.0, 1.0]  # the pixel's ray in the world
    point = cam.center_m + ray * (120.0 - cam.center_m[2]) / ray[2]  # where it meets the plane
    seen = K @ point
    for centres, off in (({5: cam.center_m}, 0.0), (None, K[0, 0] * np.hypot(*cam.center_m[:2]) / 120.0)):
        reg = Registration({5: cam.R}, {5: cam.K}, 0, 0, [5], centres, 120.0)
        q = reg.to_mosaic(5, K) @ [100.0, 200.0, 1.0]
        assert np.hypot(*(q[:2] / q[2] - seen[:2] / seen[2])) == pytest.approx(off, abs=1e-6)
    assert off > 2.0  # the test has teeth: this camera's parallax at 120 m is px, not a rounding error


@pytest.fixture(scope="module")
def splayed_wall(module_tmp):
    """Six cameras of the mosaic rig (3 rows × 2 columns) at 320×240, ideal lenses, manufacturing variation
    (orientation, focal length, principal point), the registration wall at 120 m through them; their grey
    frames through the sensors."""
    import cv2

    from camarray.cameras.host import ArrayHost
    from simulator.capture import ensure_capture
    from simulator.config import CaptureConfig, LensConfig, RenderConfig

    rig = RigConfig(preset="sig05-mosaic", object_distance_m=120.0, cameras=6, resolution=(320, 240),
                    lens=LensConfig("ideal", 0.05))
    path = str(module_tmp("wall") / "capture")
    ensure_capture(CaptureConfig(scene="registration-wall", rig=rig, render=RenderConfig(spp=4)), path, False,
                   ground_truth=False)
    host = ArrayHost(path)
    for k in range(host.n_cameras):
        host.set_registers(k, host.registers(k).with_(exposure=3))
    return path, host, {k: cv2.cvtColor(v, cv2.COLOR_RGB2GRAY) for k, v in host.capture_rgb().items()}


def test_registration_on_the_wall_puts_every_cameras_rays_within_half_a_pixel(splayed_wall):
    """SIG05 §4.1's tolerance, on a small splayed rig registered on the textured wall: the ray error (registered
    against true pixel rays, mosaic pixels) ≤ 0.5 px median and ≤ 1.5 px max over every camera (measured: 0.08
    median, 0.14 max). Through the wall's plane from the designed centres: the rotation-only model, which hides
    each camera's parallax in its rotation, is 1.31 px off."""
    from evaluation.mosaic import score_registration
    from pipeline.mosaic.stitch import camera_matrix, mosaic_camera, register

    path, host, greys = splayed_wall
    reg = register(greys, dict(enumerate(host.nominal_rotations)), host.nominal_focal_length_px, host.resolution,
                   dict(enumerate(host.nominal_centres_m)), host.object_distance_m)
    assert reg.adjusted == list(range(6)) and reg.pairs >= 7
    K, _ = mosaic_camera(reg, host.resolution)
    err = score_registration(path, reg.rotations, reg.intrinsics, K[0, 0], reg.adjusted)["all"]
    assert err["cameras"] == 6 and err["median"] <= 0.5 and err["max"] <= 1.5, err
    flat = register(greys, dict(enumerate(host.nominal_rotations)), host.nominal_focal_length_px, host.resolution)
    at_infinity = score_registration(path, flat.rotations, flat.intrinsics, K[0, 0])["all"]
    assert at_infinity["median"] > 4 * err["median"], (at_infinity, err)
    design = {k: camera_matrix(host.nominal_focal_length_px, *host.resolution) for k in range(6)}
    start = score_registration(path, dict(enumerate(host.nominal_rotations)), design, K[0, 0])["all"]
    assert start["median"] > 4 * err["median"], (start, err)  # the design alone is pixels off: registration did it


def test_registration_on_the_wall_beats_opencvs_stitching_on_the_same_frames(splayed_wall):
    """The paper's peer, OpenCV's stitching, on the same grey frames: its expert configurations (the ray adjuster;
    the reprojection adjuster holding the known focal length) and the default stitcher, every camera scored by
    ray error. Measured: camarray 0.08 px median; OpenCV 85 px (its ray adjuster lets the focal lengths shrink
    30 %), 1.24 px (the known focal length held: no parallax, no lens's own focal length), the default 181 px."""
    import cv2

    from evaluation.mosaic import score_registration
    from pipeline.mosaic.opencv_peer import ADJUSTERS, register_detail, stitch_default
    from pipeline.mosaic.stitch import mosaic_camera, register

    path, host, greys = splayed_wall
    args = (dict(enumerate(host.nominal_rotations)), host.nominal_focal_length_px, host.resolution)
    ours = register(greys, *args, dict(enumerate(host.nominal_centres_m)), host.object_distance_m)
    K, _ = mosaic_camera(ours, host.resolution)
    theirs = register_detail(greys, *args)
    assert set(theirs) == set(ADJUSTERS)
    median = {name: score_registration(path, r.rotations, r.intrinsics, K[0, 0])["all"]["median"]
              for name, r in {"camarray": ours, **theirs}.items()}
    assert all(median["camarray"] < 0.5 * median[a] for a in ADJUSTERS), median
    default = stitch_default({k: cv2.cvtColor(g, cv2.COLOR_GRAY2RGB) for k, g in greys.items()})
    assert default.status == cv2.Stitcher_OK and default.kept, default.status
    d = score_registration(path, default.rotations, default.intrinsics, K[0, 0])["all"]["median"]
    assert d > 10 * median["camarray"], (d, median)


def test_exposures_seen_counts_four_inside_the_tiling_and_fewer_on_its_border():
    """The four-exposure tiling (SIG05 fig. 7a) on 4×4 splayed cameras at 50 % overlap, by design: the mosaic's
    centre is seen at all four exposures, its corners by one camera, its edges' middles at two."""
    from pipeline.mosaic.stitch import (
        FOUR_EXPOSURE_STEPS,
        Registration,
        camera_matrix,
        exposures_seen,
        mosaic_camera,
    )

    rig = build_rig(RigConfig(preset="sig05-mosaic", object_distance_m=120.0, cameras=16, resolution=(160, 120),
                              variation=False), np.random.default_rng(0))
    K = camera_matrix(rig.cameras[0].K[0, 0], 160, 120)
    reg = Registration({c.index: c.R for c in rig.cameras}, {c.index: K for c in rig.cameras}, 0, 0, [],
                       {c.index: c.center_m for c in rig.cameras}, 120.0)
    steps = {c.index: FOUR_EXPOSURE_STEPS[c.hole[0] % 2][c.hole[1] % 2] for c in rig.cameras}
    Km, size = mosaic_camera(reg, (160, 120))
    seen = exposures_seen(steps, reg, Km, size, (160, 120))
    h, w = seen.shape
    assert seen[h // 2, w // 2] == 4 and seen.max() == 4
    assert seen[3, 3] == 1 and seen[h - 4, w - 4] == 1  # a corner: one camera
    assert seen[h // 2, 3] == 2 and seen[3, w // 2] == 2  # an edge's middle: two
    assert 0.2 < (seen == 4).mean() < 0.6
    one = exposures_seen({k: 3 for k in steps}, reg, Km, size, (160, 120))  # distinct exposures, not cameras
    assert one.max() == 1 and (one == 1).mean() > 0.95


@pytest.mark.slow
def test_camarray_mosaic_end_to_end_on_16_cameras(tmp_path):
    """16 of the mosaic rig's cameras at 320×240: lenses measured on the chart, registered by features,
    composited three ways (and two ablations) and scored, resolution included; a rig whose views share nothing
    gets a one-line error naming the cameras."""
    import json
    import subprocess
    import sys

    out = tmp_path / "mosaic"
    cli = [sys.executable, "-m", "camarray.cli"]
    p = subprocess.run([*cli, "mosaic", "--cameras", "16", "--resolution", "320x240", "--quiet", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"uniform", "metered", "four-exposure", "four-exposure, single-band", "four-exposure, glare kept"}
    assert_traced(out, scores, "scores.md", "mosaic.png", "errors.png", "peers.png")
    assert scores["matched_pairs"] >= 15 and scores["alignment_deg"] < 0.3
    # registered on the wall: every camera's rays within SIG05's half pixel (measured 0.12 median, 0.21 max);
    # OpenCV's expert pipeline on the vista's features, 1.80 (the sky-only view keeps its design: 10.6 max)
    reg, peers = scores["registration_error_px"]["all"], scores["peers"]
    assert reg["cameras"] == 16 and reg["median"] <= 0.5 and reg["max"] <= 1.5, reg
    expert = next(v for k, v in peers.items() if "known focal length" in k)
    assert expert["all"]["median"] > 4 * reg["median"] and "hdr_flip" in expert["metered"], expert
    assert m["metered"]["log2_error_median_abs_stops"] < 0.1 and m["metered"]["unmeasured_fraction"] < 0.01
    # HDR-FLIP as measured on this 16-camera run (uniform 0.257, metered 0.256, the four-exposure mosaics 0.45–0.46,
    # issue 26's open claim), each with a quarter of its value as margin
    assert m["metered"]["hdr_flip"] < 0.32 and m["uniform"]["hdr_flip"] < 0.32, m
    assert all(s["hdr_flip"] < 0.58 for s in m.values()) and scores["flip_exposures"]["numExposures"] >= 2
    assert set(scores["exposure_steps"]["four-exposure"].values()) == {1, 3, 7, 15}
    res, cal = scores["resolution"], scores["lens_calibration"]
    one, metered = res["single_camera"], res["methods"]["metered"]
    assert res["truth"]["mtf50_cy_per_px"] > max(one["mtf50_cy_per_px"], metered["mtf50_cy_per_px"])
    # "not much worse" (SIG05 §4.1): the mosaic keeps 0.80 of one camera's MTF50 here (0.194 against 0.243)
    assert 0.65 < metered["mtf50_cy_per_px"] / one["mtf50_cy_per_px"] < 0.95
    assert one["mtf50_cy_per_px"] < 0.5 * res["truth"]["mtf50_cy_per_px"]  # the lens and the demosaic blur: 0.39×
    assert cal["glare_fraction_rel_error"]["median_abs"] < 0.15 and cal["blur_sigma_px"]["correlation"] > 0.5
    for name in ("mosaic.png", "errors.png", "peers.png", "metered.exr", "scores.md"):
        assert (out / name).stat().st_size > 500
    _check_video(cli, out)
    rig = tmp_path / "apart.toml"
    rig.write_text('lens = { name = "tele", focal_length_m = 0.05 }\n[[camera]]\nposition_m = [-0.02, 0, 0]\n'
                   'yaw_deg = -20.0\n[[camera]]\nposition_m = [0.02, 0, 0]\nyaw_deg = 20.0\n')
    bad = subprocess.run([*cli, "mosaic", "--rig", str(rig), "--resolution", "320x240", "--quiet", "--out",
                          str(tmp_path / "x")], capture_output=True, text=True)
    assert bad.returncode == 2 and "cameras [0, 1] share no view" in bad.stderr and "Traceback" not in bad.stderr, \
        bad.stderr


def _check_video(cli: list[str], out) -> None:
    """``camarray mosaic --video 2`` beside the stills (their light box, chart and wall reused): every frame
    scored; the exposures hold (no change a following AE would ask for) and so does the brightness; the car
    moves in the truth and in the video."""
    import json
    import subprocess

    import av

    from evaluation.truth import camera_radiance

    p = subprocess.run([*cli, "mosaic", "--video", "2", "--cameras", "16", "--resolution", "320x240", "--quiet",
                        "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    video = out / "video"
    scores = json.loads((video / "scores.json").read_text())
    assert_traced(video, scores, "scores.md", "video.mp4", "per_frame.png")
    assert [r["frame"] for r in scores["per_frame"]] == [0, 1]
    assert set(scores["exposure_steps"]["four-exposure"].values()) == {1, 3, 7, 15}
    for m, s in scores["summary"].items():
        # measured on a 16-camera run of this command: no change asked, brightness within 0.0004 stops (exposures
        # locked, so a drift means frames normalised differently), HDR-FLIP spreads 0.0006 and 0.0003
        assert s["exposure_changes_asked"] == 0 and s["brightness_drift_max_stops"] < 0.01, (m, s)
        assert s["hdr_flip_spread"] < 0.01, (m, s)
    assert scores["summary"]["metered"]["hdr_flip_mean"] < 0.32  # the stills' band above (that run: 0.248)
    first, last = camera_radiance(str(video / "truth"), 0, 0), camera_radiance(str(video / "truth"), 0, 1)
    moved = np.abs(first - last).max(-1) > 0.05 * first.max()
    assert 0 < moved.mean() < 0.05, moved.mean()  # the car, and only the car, moved
    with av.open(str(video / "video.mp4")) as c:
        frames = [f.to_ndarray(format="rgb24").astype(int) for f in c.decode(video=0)]
    assert len(frames) == 2 and all(f.mean() > 30 for f in frames)
    # the truth tile (bottom left, under its label band): only the car's pixels change between frames 0 and 1
    h, w = frames[0].shape[:2]
    tile = (slice(h // 2 + 24, h - 64), slice(4, w // 2 - 4))  # below the label, above the colour bar
    changed = (np.abs(frames[0][tile] - frames[1][tile]).max(-1) > 60).mean()
    assert 0 < changed < 0.05, changed


def test_a_video_of_fewer_than_two_frames_or_with_a_stills_option_is_refused_in_one_line(capfd, tmp_path):
    from conftest import run_main

    for argv, words in ((["--video", "1"], "--video 1: a video needs at least 2 frames"),
                        (["--video", "8", "--plan"], "--plan and --video"),
                        (["--video", "8", "--no-peers"], "--no-peers: the video has no comparison")):
        p = run_main(["mosaic", *argv, "--out", str(tmp_path / "v")], capfd)
        assert p.returncode == 2 and words in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert not (tmp_path / "v" / "video").exists()


def test_tiling_gaps_is_the_share_of_the_tilings_box_seen_at_fewer_exposures():
    from pipeline.mosaic.stitch import tiling_gaps

    seen = np.zeros((20, 30), np.int32)
    seen[2:18, 5:25] = 4
    seen[10, 5:25] = 2  # one gap line across the box
    seen[2:4, 5:7] = 3  # a corner of the rim
    assert tiling_gaps(seen, 4) == pytest.approx((20 + 4) / (16 * 20))
    assert tiling_gaps(np.ones((5, 5), np.int32), 4) == 0.0


def _seams(preset: str, variation: bool) -> float:
    from pipeline.mosaic.stitch import (
        FOUR_EXPOSURE_STEPS,
        Registration,
        exposures_seen,
        mosaic_camera,
        tiling_gaps,
    )

    rig = build_rig(RigConfig(preset=preset, object_distance_m=120.0, resolution=(160, 120), variation=variation),
                    np.random.default_rng(3))
    reg = Registration({c.index: c.R for c in rig.cameras}, {c.index: c.K for c in rig.cameras}, 0, 0, [],
                       {c.index: c.center_m for c in rig.cameras}, 120.0)
    steps = {c.index: FOUR_EXPOSURE_STEPS[c.hole[0] % 2][c.hole[1] % 2] for c in rig.cameras}
    K, size = mosaic_camera(reg, (160, 120))
    return tiling_gaps(exposures_seen(steps, reg, K, size, (160, 120)), 4)


def test_the_mounts_aiming_errors_open_seams_at_fifty_percent_overlap_and_a_margin_closes_them():
    """Why the four-exposure mosaic has seams (issue 26, item 3): at exactly 50 % overlap the edges of cameras of
    one exposure meet, and each camera's placement errors — its aim (σ 0.12°) and its principal point (σ 4 px) —
    open gaps between them, seen at fewer than four exposures; the 55 % rig (sig05-mosaic-55) overlaps them by a
    margin. (Seen failing with both errors set to 0.)"""
    design, aimed, margin = _seams("sig05-mosaic", False), _seams("sig05-mosaic", True), _seams("sig05-mosaic-55", True)
    assert aimed > 3 * design and aimed > 0.1
    assert margin < 0.5 * aimed


def test_following_auto_exposure_holds_inside_its_deadband_and_steps_outside_it():
    """The video's auto-exposure (pipeline.mosaic.stitch.follow_exposures): a camera within a third of a stop
    of the 110 DN target keeps its exposure (no flicker from noise or a passing car), and so does one whose
    next step would not bring it a third of a stop closer; one 0.6 stops dark steps up proportionally, a
    clipped one halves; "uniform" follows its median camera; the four-exposure tiling never changes."""
    from common.errors import SensorError
    from pipeline.mosaic.stitch import METER_DEADBAND_STOPS, METER_TARGET_DN, follow_exposures

    def frame(mean_dn):
        return np.full((4, 4, 3), mean_dn, np.float64)

    inside = METER_TARGET_DN * 2 ** (0.9 * METER_DEADBAND_STOPS)
    dark = METER_TARGET_DN * 2 ** -0.6
    steps = {0: 6, 1: 6, 2: 8}
    frames = {0: frame(inside), 1: frame(dark), 2: frame(255)}
    assert follow_exposures("metered", steps, frames) == {0: 6, 1: round(6 * 2 ** 0.6), 2: 4}
    assert follow_exposures("metered", steps, {k: frame(METER_TARGET_DN / inside * METER_TARGET_DN) for k in steps}) \
        == steps  # just inside, below the target too
    uniform = follow_exposures("uniform", {0: 6, 1: 6, 2: 6}, {0: frame(dark), 1: frame(dark), 2: frame(inside)})
    assert set(uniform.values()) == {round(6 * 2 ** 0.6)}
    # 0.42 stops over at 2 steps (a car entered the view, measured on the 96-camera video): 1 step would leave it
    # 0.58 under, so it holds — a plain deadband on the mean would flip it between 1 and 2 steps, frame to frame
    assert follow_exposures("metered", {0: 2}, {0: frame(147.0)}) == {0: 2}
    assert follow_exposures("four-exposure", {0: 1, 1: 15}, {0: frame(255), 1: frame(3)}) == {0: 1, 1: 15}
    with pytest.raises(SensorError, match="unknown metering"):
        follow_exposures("spot", steps, frames)


def test_brightness_drift_is_the_median_change_and_ignores_a_small_moving_patch():
    """evaluation.mosaic.brightness_drift_stops: a mosaic half a stop brighter reads +0.5; a car-sized bright
    patch moving over an unchanged mosaic reads 0; unmeasured pixels (NaN) are left out."""
    from evaluation.mosaic import brightness_drift_stops

    rng = np.random.default_rng(3)
    base = rng.uniform(0.1, 4.0, (60, 80))
    moved = base.copy()
    moved[10:16, 20:30] *= 8.0  # 1.25 % of the pixels
    brighter = base * 2**0.5
    brighter[:5] = np.nan
    drift = brightness_drift_stops([base, moved, brighter])
    assert drift[0] == 0.0 and drift[1] == 0.0 and drift[2] == pytest.approx(0.5)
