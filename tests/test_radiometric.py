"""Radiometric calibration (CVPR04 §3.4, SIG05 §4.1) on synthetic ColorChecker captures.

Charts are drawn in numpy (no renderer) as linear radiance and exposed through
drawn OV8610-class sensors (noise on); different seeds are different cameras.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.colorchecker import (
    GREY_PATCHES,
    find_colorchecker,
    measure_patches,
    measure_patches_raw,
)
from pipeline.colorcorrect import (
    apply_ccm,
    apply_lut,
    calibrate_colour,
    delta_e_table,
    fit_ccms,
    fit_luts,
    flag_outliers,
)
from pipeline.radiometric import configure_sensors
from pipeline.whitecard import match_response, white_card_response
from scenes.targets import (
    BOARD_REFLECTANCE,
    TARGET_WHITE_LEVEL,
    WALL_RGB,
    ColorCheckerConfig,
    colorchecker_patches,
)
from sensors.camera import draw_sensor
from sensors.cfa import cfa_channels, demosaic
from sensors.model import expose, mean_electrons
from sensors.presets import sensor_preset
from sensors.registers import EXPOSURE_STEP_S, Registers
from simulator.constants import OBJECT_DISTANCE_M

RES = (320, 240)
K = np.array([[484.0, 0, 160], [0, 484.0, 120], [0, 0, 1]])  # f of the 640×480 rig, halved
N_CAM = 7
REFL = np.array([p[1] for p in colorchecker_patches(ColorCheckerConfig(distance_m=OBJECT_DISTANCE_M))])


def chart(centre=(160.0, 120.0), angle_deg=0.0, patch=22.0, gap=4.0, level=TARGET_WHITE_LEVEL, ss=3):
    """(H, W, 3) linear radiance of a ColorChecker on its board before the wall; (24, 2) true centres."""
    w, h = RES
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    pitch = patch + gap
    u, v = (np.arange(24) % 6 - 2.5) * pitch, (np.arange(24) // 6 - 1.5) * pitch
    truth = np.column_stack([centre[0] + c * u - s * v, centre[1] + s * u + c * v])
    off = (np.arange(ss) + 0.5) / ss - 0.5  # supersamples of pixel (x, y) = [x ± 0.5] × [y ± 0.5]
    X, Y = np.meshgrid((np.arange(w)[:, None] + off).ravel(), (np.arange(h)[:, None] + off).ravel())
    dx, dy = X - centre[0], Y - centre[1]
    uu, vv = c * dx + s * dy, -s * dx + c * dy
    img = np.empty(X.shape + (3,))
    img[:] = WALL_RGB
    img[(np.abs(uu) <= (6 * patch + 7 * gap) / 2) & (np.abs(vv) <= (4 * patch + 5 * gap) / 2)] = BOARD_REFLECTANCE
    pu, pv = uu / pitch + 3, vv / pitch + 2
    ci, ri = np.floor(pu).astype(int), np.floor(pv).astype(int)
    m = gap / 2 / pitch
    inside = ((ci >= 0) & (ci < 6) & (ri >= 0) & (ri < 4) & (pu - ci >= m) & (pu - ci < 1 - m)
              & (pv - ri >= m) & (pv - ri < 1 - m))
    img[inside] = REFL[(ri * 6 + ci)[inside]]
    return img.reshape(h, ss, w, ss, 3).mean(axis=(1, 3)) * level, truth


def sensor(seed, preset="ov8610"):
    return draw_sensor(sensor_preset(preset), K, RES, np.random.default_rng(seed))


@pytest.fixture(scope="module")
def rig():
    """Seven cameras, one chart (1° rotation), step 1 from gain codes 0 / 40."""
    cams = [sensor(s) for s in range(N_CAM)]
    radiance, truth = chart(angle_deg=1.0, centre=(158.0, 121.0))
    rng = np.random.default_rng(2024)

    def capture(regs):
        return {k: expose(cams[k], radiance, r, rng).raw for k, r in regs.items()}

    init = {k: cams[k].factory_registers.with_(gain=(40, 40, 40) if k % 2 else (0, 0, 0))
            for k in range(N_CAM)}
    result = configure_sensors(capture, N_CAM, init, max_iterations=8)
    return cams, radiance, truth, capture, result


def measure(capture, registers, result):
    raws = capture(registers)
    return np.stack([measure_patches_raw(raws[k], result.cameras[k].location) for k in sorted(raws)])


@pytest.mark.parametrize("seed, angle, centre, gain", [
    (0, 0.0, (160, 120), 8), (1, 2.0, (150, 125), 0), (2, -2.0, (170, 110), 40), (4, 0.5, (160, 120), 63)])
def test_detection_finds_the_chart(seed, angle, centre, gain):
    radiance, truth = chart(angle_deg=angle, centre=centre)
    cam = sensor(seed)
    raw = expose(cam, radiance, cam.factory_registers.with_(gain=(gain,) * 3), np.random.default_rng(seed)).raw
    loc = find_colorchecker(demosaic(raw, "BGGR"))
    assert loc is not None
    assert np.abs(loc.centres - truth).max() < 2.0
    assert loc.visible.all() and abs(loc.angle_deg - angle) < 0.5
    assert 0.3 * 22 < loc.half_size < 0.4 * 22
    rgb = measure_patches(demosaic(raw, "BGGR"), loc)
    assert np.all(np.diff(rgb[GREY_PATCHES, 1]) <= 0)  # greys ordered white → black (or clipped)


def test_detection_partly_out_of_view():
    radiance, truth = chart(centre=(58.0, 120.0))  # the left column is cut by the image edge
    cam = sensor(3)
    raw = expose(cam, radiance, cam.factory_registers, np.random.default_rng(3)).raw
    loc = find_colorchecker(demosaic(raw, "BGGR"))
    assert loc is not None
    assert np.abs(loc.centres - truth)[loc.visible].max() < 2.0
    assert not loc.visible[::6].any() and loc.visible.sum() == 20
    assert np.isnan(measure_patches_raw(raw, loc)[~loc.visible]).all()


def test_no_chart_gives_none():
    cam = sensor(9)
    x = np.arange(RES[0])[None, :, None]
    scenes = {
        "wall": np.full((RES[1], RES[0], 3), WALL_RGB[0] * TARGET_WHITE_LEVEL),
        "white card": np.where(np.abs(x - 160) < 90, 0.54, 0.18) * np.ones((RES[1], 1, 3)),
        "too dark": chart(level=0.01)[0],
    }
    for name, radiance in scenes.items():
        raw = expose(cam, radiance, cam.factory_registers, np.random.default_rng(5)).raw
        assert find_colorchecker(demosaic(raw, "BGGR")) is None, name


def test_register_loop_converges(rig):
    cams, _, _, capture, result = rig
    print("\niterations per camera:", {k: c.iterations for k, c in result.cameras.items()})
    for k, c in result.cameras.items():
        assert c.status == "ok" and c.converged, (k, c.status)
        assert c.iterations <= 5
        assert np.abs(c.history[-1][1]).max() <= 2.0  # end greys of the last capture, all channels
        assert c.residual_dn < 3.0
    again = measure(capture, result.registers, result)[:, GREY_PATCHES]  # fresh noise
    assert np.abs(again[:, 0] - 220).max() < 3.0 and np.abs(again[:, -1] - 20).max() < 3.0


def test_luts_and_ccms_match_the_cameras(rig):
    cams, _, _, capture, result = rig
    loc_regs = {k: cams[k].factory_registers for k in range(N_CAM)}
    before = delta_e_table(measure(capture, loc_regs, result))
    step1 = measure(capture, result.registers, result)
    after1 = delta_e_table(step1)
    cal = calibrate_colour(step1)
    assert not cal.flagged
    fresh = measure(capture, result.registers, result)  # judge on an independent capture
    after2 = delta_e_table(np.stack([cal.apply(k, fresh[k]) for k in range(N_CAM)]))
    print(f"\nmean/max ΔE00: before {before['mean']:.2f}/{before['max']:.2f}, "
          f"step 1 {after1['mean']:.2f}/{after1['max']:.2f}, step 2 {after2['mean']:.2f}/{after2['max']:.2f}")
    assert before["mean"] > 2.5
    assert after1["mean"] < before["mean"]
    assert after2["mean"] <= 1.0 and after2["max"] <= 3.0
    assert np.all(after2["per_camera_mean"] <= 1.0)


def test_ccm_generalises_to_held_out_patches(rig):
    _, _, _, capture, result = rig
    patches = measure(capture, result.registers, result)
    held = np.zeros(24, bool)
    held[[1, 5, 9, 13, 16, 20]] = True
    lut = fit_luts(patches[:, GREY_PATCHES])
    linear = np.stack([apply_lut(patches[k], lut.luts[k]) for k in range(N_CAM)])
    ccms = fit_ccms(linear, use=~held)
    corrected = np.stack([apply_ccm(linear[k], ccms[k]) for k in range(N_CAM)])
    de_ccm = delta_e_table(corrected)["per_patch"][:, held].mean()
    de_identity = delta_e_table(linear)["per_patch"][:, held].mean()
    print(f"\nheld-out mean ΔE00: CCM {de_ccm:.2f}, identity {de_identity:.2f}")
    assert de_ccm < 0.7 * de_identity


def test_luts_map_greys_onto_the_line(rig):
    _, _, _, capture, result = rig
    greys = measure(capture, result.registers, result)[:, GREY_PATCHES]
    lut = fit_luts(greys)
    assert lut.monotone.all() and lut.targets[0] == 220 and lut.targets[-1] == 20
    for k in range(N_CAM):
        assert np.allclose(apply_lut(greys[k], lut.luts[k]), lut.targets[:, None], atol=0.05)  # table: 1 DN steps
        assert np.all(np.diff(lut.luts[k], axis=1) >= 0)


def test_broken_camera_is_flagged_and_excluded(rig):
    cams, radiance, _, capture, result = rig
    bad = 3

    def gamma_capture(regs):  # camera 3's output goes through a strong gamma
        raws = capture(regs)
        if bad in raws:
            raws[bad] = np.round(255 * (raws[bad] / 255.0) ** (1 / 2.2)).astype(np.uint8)
        return raws

    init = {k: cams[k].factory_registers for k in range(N_CAM)}
    res = configure_sensors(gamma_capture, N_CAM, init)
    residuals = {k: round(c.residual_dn, 2) for k, c in res.cameras.items()}
    patches = measure(gamma_capture, res.registers, res)
    cal = calibrate_colour(patches)
    print("\ngrey-line residuals [DN]:", residuals, "flagged:", cal.flagged)
    assert set(cal.flagged) == {bad} and "nonlinear" in cal.flagged[bad]
    assert not cal.included[bad] and cal.included.sum() == N_CAM - 1
    fresh = measure(gamma_capture, res.registers, res)
    de = delta_e_table(np.stack([cal.apply(k, fresh[k]) for k in range(N_CAM)]), cal.included)
    assert de["mean"] <= 1.0 and de["max"] <= 3.0


def test_swapped_channels_are_flagged(rig):
    _, _, _, capture, result = rig
    patches = measure(capture, result.registers, result)
    patches[5] = patches[5][:, ::-1]  # R and B wires swapped after step 1
    cal = calibrate_colour(patches)
    assert set(cal.flagged) == {5} and "matrix" in cal.flagged[5]
    de = delta_e_table(cal.corrected, cal.included)
    assert de["mean"] <= 1.0
    assert flag_outliers(patches[:, GREY_PATCHES], patches, fit_ccms(patches), ~np.eye(N_CAM, dtype=bool)[5])


def test_white_card_response_and_matching():
    cams = [sensor(s, "ov8610-linear") for s in (11, 12, 13)]
    card = np.full((RES[1], RES[0], 3), 0.9 * TARGET_WHITE_LEVEL)
    steps = np.arange(1, 9)
    exposure = steps * EXPOSURE_STEP_S
    crop = (slice(100, 140), slice(140, 180))
    rng = np.random.default_rng(8)

    def values(regs):
        out = np.empty((len(cams), len(steps), 3))
        for k, cam in enumerate(cams):
            ch = cfa_channels(cam.cfg.cfa, RES[1], RES[0])[crop]
            for i, n in enumerate(steps):
                raw = expose(cam, card, regs[k].with_(exposure=int(n)), rng).raw[crop].astype(float)
                out[k, i] = [raw[ch == c].mean() for c in range(3)]
        return out

    regs = [cam.factory_registers for cam in cams]
    slopes, offsets = white_card_response(exposure, values(regs))
    for k, cam in enumerate(cams):  # truth from the model: K · gain · electrons per second
        ch = cfa_channels(cam.cfg.cfa, RES[1], RES[0])[crop]
        rate = mean_electrons(cam, card, 1.0)[crop]
        for c in range(3):
            true_slope = cam.conversion_gain_dn_per_e * regs[k].gains()[c] * rate[ch == c].mean()
            assert slopes[k, c] == pytest.approx(true_slope, rel=0.02)
            assert offsets[k, c] == pytest.approx(regs[k].offset[c], abs=1.5)
    match = match_response(slopes, offsets, exposure, regs, target="median")
    new_slopes, new_offsets = white_card_response(exposure, values(match.registers))
    assert np.allclose(new_slopes, match.target_slope, rtol=0.04)
    assert np.allclose(new_offsets, match.target_offset, atol=1.5)
    assert np.ptp(new_slopes) < 0.3 * np.ptp(slopes)


def test_no_chart_camera_is_excluded():
    cam = sensor(0)
    wall = np.full((RES[1], RES[0], 3), 0.18)
    res = configure_sensors(lambda regs: {k: expose(cam, wall, r, None).raw for k, r in regs.items()},
                            1, {0: Registers()})
    assert res.cameras[0].status.startswith("excluded") and res.cameras[0].iterations == 1


def test_loop_stops_at_the_quantisation_limit(rig):
    cams, _, _, capture, _ = rig
    res = configure_sensors(lambda regs: {k: capture(regs)[k] for k in regs}, 1,
                            {0: cams[0].factory_registers}, tolerance_dn=0.05, max_iterations=8)
    cam = res.cameras[0]
    assert cam.status == "ok" and not cam.converged and "quantisation" in cam.note
    assert cam.iterations < 8
    best = min(np.abs(e).max() for _, e in cam.history)
    assert best < 3.0 and any(r == cam.registers and np.abs(e).max() == best for r, e in cam.history)


def test_unmeasured_camera_is_reported_not_averaged(rig):
    _, _, _, capture, result = rig
    patches = measure(capture, result.registers, result)
    patches[2] = np.nan  # e.g. excluded in step 1: nothing measured
    patches[4, :6] = np.nan  # the top row out of view: the CCM uses the other 18 patches
    cal = calibrate_colour(patches)
    assert set(cal.flagged) == {2} and "not measured" in cal.flagged[2]
    de = delta_e_table(cal.corrected, cal.included)
    assert np.isfinite(cal.ccms[4]).all() and de["mean"] <= 1.0 and de["max"] <= 3.0
