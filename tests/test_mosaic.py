"""High-resolution and high-dynamic-range mosaics (SIG05 §4.1): the splayed telephoto rig and the vista."""

import numpy as np
import pytest
from conftest import assert_traced

from simulator.config import RigConfig
from simulator.rig import build_rig


def _view_angles(rig):
    axes = np.array([c.R[2] for c in rig.cameras])  # each camera's optical axis in the world
    return np.degrees(np.arctan2(axes[:, 0], axes[:, 2])), np.degrees(np.arctan2(axes[:, 1], axes[:, 2]))


@pytest.mark.parametrize("preset, overlap", [("sig05-mosaic", 0.5), ("sig05-mosaic-10", 0.1)])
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
    assert_traced(out, scores, "scores.md", "mosaic.png", "errors.png")
    assert scores["matched_pairs"] >= 15 and scores["alignment_deg"] < 0.3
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
    for name in ("mosaic.png", "errors.png", "metered.exr", "scores.md"):
        assert (out / name).stat().st_size > 500
    rig = tmp_path / "apart.toml"
    rig.write_text('lens = { name = "tele", focal_length_m = 0.05 }\n[[camera]]\nposition_m = [-0.02, 0, 0]\n'
                   'yaw_deg = -20.0\n[[camera]]\nposition_m = [0.02, 0, 0]\nyaw_deg = 20.0\n')
    bad = subprocess.run([*cli, "mosaic", "--rig", str(rig), "--resolution", "320x240", "--quiet", "--out",
                          str(tmp_path / "x")], capture_output=True, text=True)
    assert bad.returncode == 2 and "cameras [0, 1] share no view" in bad.stderr and "Traceback" not in bad.stderr, \
        bad.stderr
