"""Hybrid aperture photography (SIG05 §6.2): the apertures' split, the flat field, exposure normalisation,
the alias matte, a take of some cameras, the room scene, and the whole chain on a small rig."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import assert_traced

import scenes
from common.errors import ConfigError
from pipeline.aperture.hybrid import alias_matte, checkerboard_roles, normalise_exposure
from pipeline.calibration.file import Calibration
from pipeline.calibration.flatfield import expand_flat_field, flat_field
from pipeline.regions import centre_third
from scenes.room import fan_disc
from simulator.capture import plan_capture
from simulator.config import CaptureConfig, RigConfig, TimingConfig

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


def test_checkerboard_roles_put_the_reference_alone_and_its_neighbours_short():
    positions = {4 * i + j: np.array([0.033 * (j - 1), 0.033 * (i - 1)]) for i in range(4) for j in range(4)}
    roles = checkerboard_roles(positions, 5, 0.033)  # camera 5 at (0, 0)
    assert roles[5] == "s" and [roles[k] for k in (1, 4, 6, 9)] == ["t"] * 4  # its four neighbours
    assert [roles[k] for k in (0, 2, 8, 10)] == ["w"] * 4  # its diagonals
    assert sorted(roles.values()).count("t") == 8 and sorted(roles.values()).count("w") == 7


def _vignetted(rng, h=240, w=320):
    y, x = np.mgrid[:h, :w]
    r2 = ((x + 0.5 - w / 2 - 7) ** 2 + (y + 0.5 - h / 2 + 4) ** 2) / (w / 2) ** 2  # off-centre, as a lens is
    return 1.0 / (1.0 + 0.35 * r2) ** 2


def test_flat_field_recovers_a_vignetting_from_noisy_light_box_frames():
    rng = np.random.default_rng(0)
    vig = _vignetted(rng)
    black = np.array([12.0, 13.0, 11.0])
    frames = [black + 140 * vig[..., None] * [1.0, 0.9, 1.1] + rng.normal(0, 3, (240, 320, 3)) for _ in range(4)]
    flat = expand_flat_field(flat_field(frames, black), (320, 240))
    truth = vig / vig[centre_third((320, 240))].mean()
    inner = (slice(8, -8), slice(8, -8))  # the outermost half block extrapolates flat
    assert np.abs(flat[inner] / truth[inner] - 1).max() < 0.015
    assert abs(flat[centre_third((320, 240))].mean() - 1) < 1e-3


def _calibration_with_flat(flat_grid):
    identity_lut = np.tile(np.arange(256.0), (3, 1))
    return Calibration(0, {0: np.eye(3)}, {0: {"gain": [8] * 3, "offset": [12, 12, 12], "exposure": 3}},
                       {0: identity_lut}, {0: np.eye(3)}, {}, flat_fields={0: flat_grid})


def test_normalise_exposure_scales_the_signal_above_black_and_correct_divides_out_the_flat_field():
    import dataclasses

    flat = np.full((24, 32), 0.5)
    cal = _calibration_with_flat(flat)
    image = np.full((24, 32, 3), 22.0, np.float32)  # 10 DN above the black of 12
    np.testing.assert_allclose(normalise_exposure(cal, 0, image, 4.0), 12 + 10 * 4, rtol=1e-6)
    raw = np.full((24, 32, 3), 22, np.uint8)
    np.testing.assert_allclose(cal.correct(0, raw), 22.0)  # the switch off: the vignetting stays
    flattened = dataclasses.replace(cal, apply_flat_fields=True).correct(0, raw)
    np.testing.assert_allclose(flattened, 12 + 10 / 0.5, rtol=1e-6)  # on: the signal above black / the flat field


def test_alias_matte_keeps_what_the_views_agree_on_and_drops_what_parallax_moves():
    """In focus (left half): the same texture in every view, plus noise; off focus (right half): a texture
    shifted by a different amount in each view, as parallax does. The matte passes the first, not the second."""
    rng = np.random.default_rng(1)
    h, w, k = 60, 120, 12
    texture = rng.uniform(40, 200, (h, 3 * w))
    views = np.empty((k, h, w, 3), np.float32)
    for i in range(k):
        shifted = np.roll(texture, 3 * i, axis=1)[:, :w]
        scene = np.where(np.arange(w) < w // 2, texture[:, :w], shifted)
        views[i] = (scene + rng.normal(0, 2, (h, w)))[..., None]
    matte, variance = alias_matte(views, np.ones((k, h, w), bool))
    assert matte[:, 5 : w // 2 - 8].mean() > 0.95
    assert matte[:, w // 2 + 8 : -5].mean() < 0.05
    assert np.isfinite(variance).all()


def test_a_take_of_one_camera_is_timed_as_in_the_whole_rig():
    cfg = CaptureConfig(rig=RigConfig(preset="grid", grid_rows=2, grid_cols=3, resolution=(64, 48)),
                        timing=TimingConfig(trigger="synchronous"))
    whole = plan_capture(cfg)
    take = plan_capture(CaptureConfig(rig=cfg.rig, timing=cfg.timing, only_cameras=(4,)))
    assert {f.camera for f in take.frames} == {4}
    assert [f.trigger_s for f in take.frames] == [f.trigger_s for f in whole.frames if f.camera == 4]
    assert [c.center_m.tolist() for c in take.rig.cameras] == [c.center_m.tolist() for c in whole.rig.cameras]
    with pytest.raises(ConfigError, match="camera 6 is not one of the rig's 6 cameras"):
        CaptureConfig(rig=cfg.rig, only_cameras=(6,))


def test_room_scene_has_its_subjects_at_their_depths():
    scene = scenes.make_scene("room", 3.0)
    names = {o.name: o for o in scene.objects}
    assert {"fan", "statue", "floor", "backdrop", "stand", "pedestal"} <= set(names)
    assert not names["fan"].is_static and names["statue"].is_static
    assert names["statue"].vertices[:, 2].mean() < 3.0 < names["backdrop"].vertices[:, 2].mean()
    centre, radius = fan_disc(scenes.scene_config("room", 3.0))
    assert centre == (0.0, 0.0, 3.0) and radius == pytest.approx(0.18)
    with pytest.raises(ValueError, match="between the array and the fan"):
        scenes.make_scene("room", 3.0, statue_distance_m=4.0)


@pytest.mark.slow
def test_camarray_hybrid_end_to_end_on_a_small_rig(tmp_path, capfd):
    """16 cameras: the hybrid keeps the single camera's background and the short aperture's sharp fan, so it
    beats the long single camera on the fan (motion blur), the short synthetic aperture on the background
    (defocus) and the short single camera on the background (noise)."""
    out = tmp_path / "hybrid"
    p = subprocess.run([*CAMARRAY, "hybrid", "--rig", "grid", "--grid", "4x4", "--spp", "2", "--quiet", "--out",
                        str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"single", "short_sap", "long_sap", "hybrid", "hybrid_matted", "single_short"}
    assert_traced(out, scores, "scores.md", "hybrid.png")
    assert m["hybrid_matted"]["psnr_fan_db"] > m["single"]["psnr_fan_db"] + 2
    assert m["hybrid_matted"]["psnr_background_db"] > m["short_sap"]["psnr_background_db"] + 1
    assert m["hybrid_matted"]["psnr_background_db"] > m["single_short"]["psnr_background_db"] + 1
    assert m["hybrid_matted"]["psnr_background_db"] >= m["hybrid"]["psnr_background_db"]
    assert scores["matte_in_focus_fraction_on_fan"] > 0.9 > scores["matte_in_focus_fraction"]
    assert len(scores["cameras"]["s"]) == 1 and len(scores["cameras"]["t"]) + len(scores["cameras"]["w"]) == 15
    assert (out / "hybrid.png").stat().st_size > 50_000
    # the truth firewall: the pipeline's part, from a copy holding only the host's data (the calibration and
    # both captures' streamed frames), makes the same pictures as from the full run directory
    from conftest import host_side_only, run_main

    from camarray.apps.aperture.hybrid import host_pictures

    bare = host_side_only(out, tmp_path / "bare")
    sensed = {name: next((out / name).glob("sensor-*")).name for name in ("capture", "take")}
    full, host_only = ({"capture": (str(d / "capture"), sensed["capture"]), "take": (str(d / "take"), sensed["take"]),
                        "cal_path": str(d / "calibration" / "calibration.json")} for d in (out, bare))
    a, b = host_pictures(**full), host_pictures(**host_only)
    for name, picture in a["pictures"].items():
        np.testing.assert_array_equal(picture, b["pictures"][name], err_msg=name)
    for args, message in ((["fan"], "scored on the room scene"), (["--trigger", "staggered"], "synchronous"),
                          (["--long", "0.05002"], "longer than the frame period")):
        bad = run_main(["hybrid", *args, "--out", str(tmp_path / "x")], capfd)  # in-process
        assert bad.returncode == 2 and message in bad.stderr and "Traceback" not in bad.stderr, bad.stderr


def test_alias_energy_sees_a_pairs_differing_aliases_and_not_their_shared_blur():
    """Two samplings of one defocused texture: the same smooth blur in both (their difference's low
    frequencies, which the hybrid cancels) plus each its own high-frequency alias — a fine grating shifted by
    half a period between them. The alias energy of the difference is the gratings' (4·A²/2 for amplitude A),
    that of a pair differing by a smooth ramp about 0, of an identical pair 0."""
    from evaluation.aperture import alias_energy
    from pipeline.aperture.hybrid import ALIAS_FILTER_SIGMA_PX

    h, w = 64, 96
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    blur = (100 + 40 * np.sin(2 * np.pi * x / 60))[..., None].repeat(3, -1)  # the shared defocus blur
    a = 6.0
    grating = a * np.sin(2 * np.pi * x / 3)[..., None]  # a period of 3 px: far above the filter's pass band
    i_t, i_w = blur + grating, blur - grating  # shifted by half a period
    inside = np.zeros((h, w), bool)
    inside[8:-8, 8:-8] = True  # away from the low-pass's borders
    aliased = alias_energy(i_t - i_w, inside, ALIAS_FILTER_SIGMA_PX)
    assert aliased == pytest.approx(4 * a ** 2 / 2, rel=0.05)
    ramp = alias_energy((blur + 0.2 * x[..., None]) - blur, inside, ALIAS_FILTER_SIGMA_PX)
    assert ramp < 0.01 * aliased
    assert alias_energy(i_t - i_t, inside, ALIAS_FILTER_SIGMA_PX) == 0.0
