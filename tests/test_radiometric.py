"""Radiometric calibration (CVPR04 §3.4, SIG05 §4.1) on synthetic ColorChecker captures.

Charts are drawn in numpy (no renderer) as linear radiance and exposed through
drawn OV8610-class sensors (noise on); different seeds are different cameras.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.calibration.colorchecker import (
    GREY_PATCHES,
    find_colorchecker,
    measure_patches,
    measure_patches_raw,
)
from pipeline.calibration.colorcorrect import (
    apply_ccm,
    apply_lut,
    calibrate_colour,
    delta_e_table,
    fit_ccms,
    fit_luts,
    flag_outliers,
)
from pipeline.calibration.radiometric import (
    configure_sensors,
    grey_fit_residual,
    grey_line_error,
    solve_registers,
)
from pipeline.calibration.whitecard import match_response, white_card_response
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
    for k, c in result.cameras.items():  # converged, or stopped at the gain-code step ≈ 200/(16 + code) DN
        assert c.status == "ok" and (c.converged or "quantisation" in c.note), (k, c.status, c.note)
        assert c.iterations <= 5
        i = next(i for i, (r, _) in enumerate(c.history) if r == c.registers)
        limit = 2.0 if c.converged else 100.0 / (16 + min(c.registers.gain)) + 1.0
        assert np.abs(c.history[i][1]).max() <= limit  # line errors of the kept capture, all channels
        assert c.residual_dn < 3.0
    assert sum(c.converged for c in result.cameras.values()) >= N_CAM - 2
    again = measure(capture, result.registers, result)[:, GREY_PATCHES]  # fresh noise
    assert np.abs(again[:, 0] - 220).max() < 4.0 and np.abs(again[:, -1] - 20).max() < 4.0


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
    best = int(np.argmin(grey_fit_residual(np.stack(cam.grey_history), res.shape)))  # the best-fitting capture
    assert cam.registers == cam.history[best][0] and np.array_equal(cam.greys, cam.grey_history[best])
    assert np.abs(cam.history[best][1]).max() < 3.0


def test_unmeasured_camera_is_reported_not_averaged(rig):
    _, _, _, capture, result = rig
    patches = measure(capture, result.registers, result)
    patches[2] = np.nan  # e.g. excluded in step 1: nothing measured
    patches[4, :6] = np.nan  # the top row out of view: the CCM uses the other 18 patches
    cal = calibrate_colour(patches)
    assert set(cal.flagged) == {2} and "not measured" in cal.flagged[2]
    de = delta_e_table(cal.corrected, cal.included)
    assert np.isfinite(cal.ccms[4]).all() and de["mean"] <= 1.0 and de["max"] <= 3.0



# --- the six-grey least-squares fit (CVPR04 §3.4 step 1), on a fake capture: no sensor model ----------------

GREY_RADIANCE = REFL[GREY_PATCHES] * TARGET_WHITE_LEVEL  # (6, 3) linear radiance of the greys, white → black


def linear(y):
    return y


def bowed(y, beta=0.1):
    """A curved response: identity at 20 and 220 DN, up to 100·β DN above that line in between."""
    return y + beta * (y - 20.0) * (220.0 - y) / 100.0


def fake_rig(responses, seed=7):
    """Noise-free cameras: DN = response(offset + gain · scale_c · radiance), dithered, rounded to 8 bits.

    Returns ``capture`` for :func:`configure_sensors` and the (n, 3) scales [DN per unit radiance].
    """
    rng = np.random.default_rng(seed)
    scale = 280.0 * rng.uniform(0.8, 1.2, (len(responses), 3))
    radiance, _ = chart(angle_deg=0.5, centre=(160.0, 120.0))
    ch = cfa_channels("BGGR", RES[1], RES[0])
    rad = np.take_along_axis(radiance, ch[..., None], axis=2)[..., 0]
    dither = rng.uniform(-0.5, 0.5, rad.shape)

    def capture(regs):
        out = {}
        for k, r in regs.items():
            g, o = np.array(r.gains())[ch], np.array(r.offset, float)[ch]
            out[k] = np.clip(np.round(responses[k](o + g * scale[k][ch] * rad) + dither), 0, 255).astype(np.uint8)
        return out

    return capture, scale


def model_greys(response, scale, registers):
    """(6, 3) greys [DN] the fake camera gives with ``registers`` (no rounding)."""
    return response(np.array(registers.offset) + np.array(registers.gains()) * scale * GREY_RADIANCE)


def brute_force(response, scale, shape, criterion):
    """Best integer registers over every gain code × offset, per channel: 'ends' puts the end greys
    nearest 20 and 220 (the largest of the two errors), 'fit' minimises the six-grey squared misfit."""
    t = 20.0 + 200.0 * np.asarray(shape)
    gains = 1.0 + np.arange(64) / 16.0
    best = []
    for c in range(3):
        y = response(np.arange(128)[None, :, None] + gains[:, None, None] * scale[c] * GREY_RADIANCE[:, c])
        score = (np.maximum(np.abs(y[..., 0] - 220.0), np.abs(y[..., -1] - 20.0)) if criterion == "ends"
                 else np.sum((y - t) ** 2, axis=-1))
        best.append(np.unravel_index(np.argmin(score), score.shape))
    return Registers(gain=tuple(int(b[0]) for b in best), offset=tuple(int(b[1]) for b in best))


def test_solve_registers_linear_hits_the_ends():
    """Linear greys on their own positions: the least-squares fit is the end-grey solution, exactly."""
    shape = (GREY_RADIANCE.mean(axis=1) - GREY_RADIANCE.mean(axis=1)[-1]) / np.ptp(GREY_RADIANCE.mean(axis=1))
    greys = np.repeat((10.0 + 200.0 / 1.5 * shape)[:, None], 3, axis=1)  # white − black = 200 / 1.5 DN
    for sh in (shape, None):  # the rig's positions (here the camera's own) or none
        regs, predicted = solve_registers(greys, Registers(gain=(0, 0, 0), offset=(0, 0, 0)), 20.0, 220.0, sh)
        assert regs.gain == (8, 8, 8) and regs.offset == (5, 5, 5)  # gain 1.5, offset 20 − 1.5 · 10
        assert np.allclose(predicted, 0.0, atol=1e-6)
        assert np.allclose(grey_line_error(greys, sh), greys[[0, -1]] - np.array([[220.0], [20.0]]))


def test_solve_registers_least_squares_on_a_curved_response():
    """A bowed response: the solve spreads the misfit over the six greys and beats hitting the ends."""
    scale = np.array([260.0, 300.0, 240.0])
    shape = (GREY_RADIANCE.mean(axis=1) - GREY_RADIANCE.mean(axis=1)[-1]) / np.ptp(GREY_RADIANCE.mean(axis=1))
    regs = Registers()
    for _ in range(4):  # a few Newton steps on the bowed response
        regs, _ = solve_registers(model_greys(bowed, scale, regs), regs, 20.0, 220.0, shape)
    fit = float(grey_fit_residual(model_greys(bowed, scale, regs), shape))
    ends = float(grey_fit_residual(model_greys(bowed, scale, brute_force(bowed, scale, shape, "ends")), shape))
    best = float(grey_fit_residual(model_greys(bowed, scale, brute_force(bowed, scale, shape, "fit")), shape))
    print(f"\nsix-grey RMS misfit [DN]: least squares {fit:.2f}, end greys hit {ends:.2f}, optimum {best:.2f}")
    assert fit < 0.8 * ends and fit <= best + 0.3


@pytest.fixture(scope="module")
def curved_rig():
    """Six linear cameras and one with a bowed response (camera 6), from the default registers."""
    responses = [linear] * 6 + [bowed]
    capture, scale = fake_rig(responses)
    result = configure_sensors(capture, len(responses), {k: Registers() for k in range(len(responses))})
    return responses, scale, result


def test_six_grey_fit_beats_end_greys_on_a_nonlinear_camera(curved_rig):
    responses, scale, result = curved_rig
    shape = result.shape
    for k, c in result.cameras.items():  # converged, or at the gain-code step (≈ 200/(16 + code) DN)
        assert c.status == "ok" and (c.converged or "quantisation" in c.note) and c.iterations <= 5, (k, c.note)
        assert np.abs(c.history[-1][1]).max() <= (2.0 if c.converged else 100.0 / (16 + min(c.registers.gain)) + 1)
    misfit = {}
    for k in range(7):
        r = {"fit": result.cameras[k].registers,
             "ends": brute_force(responses[k], scale[k], shape, "ends"),
             "best": brute_force(responses[k], scale[k], shape, "fit")}
        misfit[k] = {n: float(grey_fit_residual(model_greys(responses[k], scale[k], v), shape)) for n, v in r.items()}
    print("\nsix-grey RMS misfit [DN] per camera:", {k: {n: round(v, 2) for n, v in m.items()} for k, m in misfit.items()})
    bent = misfit[6]
    assert bent["fit"] < 0.8 * bent["ends"] and bent["fit"] <= bent["best"] + 0.3
    assert abs(result.cameras[6].residual_dn - bent["fit"]) < 0.3  # measured = model
    for k in range(6):  # linear cameras: fitting the six greys and hitting the ends agree (up to the code step)
        m = misfit[k]
        assert m["fit"] <= m["best"] + 0.1 and 0 <= m["ends"] - m["fit"] + 0.1 < 1.0, (k, m)
        c = result.cameras[k]
        limit = 4.0 if c.converged else 100.0 / (16 + min(c.registers.gain)) + 3  # + the greys' tint per channel
        assert np.abs(c.greys[0] - 220).max() <= limit and np.abs(c.greys[-1] - 20).max() <= limit


def test_six_grey_fit_converges_from_far_registers():
    """From gain codes 0 and 63 (white clipped), the loop converges within its iteration bound."""
    responses = [linear, bowed, linear, bowed, linear]
    capture, _ = fake_rig(responses, seed=3)
    init = {k: Registers(gain=(63, 63, 63) if k % 2 else (0, 0, 0), offset=(16, 16, 16)) for k in range(5)}
    result = configure_sensors(capture, 5, init, max_iterations=8)
    print("\niterations:", {k: c.iterations for k, c in result.cameras.items()})
    for k, c in result.cameras.items():
        assert c.status == "ok" and (c.converged or "quantisation" in c.note), (k, c.note)
        assert c.iterations <= 6
        assert c.greys.max() < 240
