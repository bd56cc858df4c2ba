"""Lens realism: the simulator's blur and veiling glare (simulator.optics) and the pipeline's measurement of
them on the lens chart (pipeline.mosaic.lens), which must recover what the simulator drew without reading it."""

import numpy as np
import pytest

from common.errors import ConfigError
from pipeline.mosaic.lens import measure_lens, remove_glare
from simulator.config import LensConfig, RigConfig
from simulator.optics import LensOptics, apply_optics
from simulator.rig import Rig, build_rig


def _chart(shape=(240, 320), square=70, pitch=110, tilt_deg=5.0, supersample=4) -> np.ndarray:
    """The lens chart's bright pattern (1 off the squares, 0 on them) as scene ``lens-chart`` lays it out: squares
    on an upright lattice, each turned by ``tilt_deg`` about its centre; box-filtered from a finer grid."""
    h, w = shape
    y, x = (np.mgrid[0:h * supersample, 0:w * supersample] + 0.5) / supersample
    dx, dy = (x % pitch) - pitch / 2, (y % pitch) - pitch / 2  # from the nearest lattice centre
    t = np.deg2rad(tilt_deg)
    u, v = np.cos(t) * dx + np.sin(t) * dy, -np.sin(t) * dx + np.cos(t) * dy
    on = (np.abs(u) < square / 2) & (np.abs(v) < square / 2)
    return (~on).astype(np.float64).reshape(h, supersample, w, supersample).mean((1, 3))


def test_ideal_lens_changes_nothing_and_glare_conserves_light():
    img = np.random.default_rng(0).uniform(0, 1, (60, 80, 3)).astype(np.float32)
    assert apply_optics(img, LensOptics()) is img
    spot = np.zeros((120, 160, 3), np.float32)
    spot[60, 80] = 1.0
    out = apply_optics(spot, LensOptics(0.0, 0.1, 5.0))
    assert out.dtype == np.float32
    assert out[60, 80, 0] == pytest.approx(0.9, abs=0.01)  # 90 % stays put
    assert 0.97 < out.sum() / spot.sum() <= 1.0  # the veil's far tail falls outside the frame
    assert out[60, 120, 0] > out[60, 140, 0] > 0  # a long tail, falling with distance


def test_lens_quality_is_validated():
    with pytest.raises(ConfigError, match="glare_fraction"):
        LensConfig(glare_fraction=1.2)
    with pytest.raises(ConfigError, match="glare_scale_m"):
        LensConfig(glare_fraction=0.03)


def test_rig_draws_each_lens_into_its_truth_and_leaves_ideal_rigs_alone():
    mosaic = build_rig(RigConfig(preset="sig05-mosaic"), np.random.default_rng(1))
    sigmas = [c.optics.blur_sigma_px for c in mosaic.cameras]
    glares = [c.optics.glare_fraction for c in mosaic.cameras]
    assert 0.6 < np.median(sigmas) < 1.0 and np.std(sigmas) > 0.03  # 0.8 px, 10 % lens to lens
    assert 0.02 < np.median(glares) < 0.04 and np.std(glares) > 0.003
    assert 1.7 < np.median([c.optics.radial_k1 for c in mosaic.cameras]) < 2.3  # a 0.5 % pincushion
    again = Rig.from_json(mosaic.to_json())
    assert [c.optics for c in again.cameras] == [c.optics for c in mosaic.cameras]
    ideal = build_rig(RigConfig(preset="sig05-mosaic", lens=LensConfig("ideal", 0.05)), np.random.default_rng(1))
    assert all(c.optics.ideal for c in ideal.cameras)
    assert all("optics" not in c for c in ideal.to_json()["cameras"])
    for a, b in zip(ideal.cameras, mosaic.cameras, strict=True):  # the geometry is drawn first, unchanged
        np.testing.assert_array_equal(a.R, b.R)


@pytest.mark.parametrize(("sigma", "glare", "scale"), [(0.8, 0.03, 30.0), (1.4, 0.06, 12.0)])
def test_chart_measurement_recovers_the_lens(sigma, glare, scale):
    light = np.repeat(_chart()[..., None], 3, -1).astype(np.float32)
    seen = apply_optics(light, LensOptics(sigma, glare, scale))[..., 1]
    noise = np.random.default_rng(2).normal(0, 0.002, seen.shape)
    long = np.minimum(40 * (seen + noise), 4.0) / 40  # the long exposure: clipped off the squares
    m = measure_lens(seen + noise, long)
    assert m.glare_fraction == pytest.approx(glare, rel=0.1)
    assert m.glare_scale_px == pytest.approx(scale, rel=0.25)
    assert m.blur_sigma_px == pytest.approx(np.hypot(sigma, np.sqrt(1 / 12)), rel=0.12)  # lens and pixel
    assert m.edges >= 4


def test_glare_removal_restores_the_squares_black():
    light = np.repeat(_chart()[..., None], 3, -1).astype(np.float32)
    seen = apply_optics(light, LensOptics(0.0, 0.04, 20.0))
    inside = _chart() < 0.01
    assert seen[inside].mean() > 0.01
    fixed = remove_glare(seen, light, 0.04, 20.0)
    assert fixed[inside].mean() < 0.1 * seen[inside].mean()
    assert np.abs(fixed[~inside] - light[~inside]).mean() < 0.003


def test_a_chart_without_whole_squares_is_refused():
    with pytest.raises(ValueError, match="no whole square"):
        measure_lens(np.ones((100, 100)), np.ones((100, 100)))


def test_distortion_is_measured_on_the_chart_and_undone():
    """A pincushion (Brown's k1 = 2 at f = 4000 px: 1 px at a 320×240 view's corners) bends the chart's
    lattice; the chart's corners give k1 back, and undistorting the frame restores the pinhole's image."""
    from pipeline.mosaic.lens import ChartLayout, undistort
    from simulator.optics import distort

    K = np.array([[4000.0, 0, 160], [0, 4000.0, 120], [0, 0, 1]])
    light = np.repeat(_chart()[..., None], 3, -1).astype(np.float32)
    layout = ChartLayout(70 / 110, 5.0)
    found = {}
    for k1 in (0.0, 2.0):
        seen = apply_optics(light, LensOptics(0.8, 0.03, 30.0, k1), K)[..., 1]
        noise = np.random.default_rng(2).normal(0, 0.002, seen.shape)
        found[k1] = measure_lens(seen + noise, np.minimum(40 * (seen + noise), 4.0) / 40, layout, 4000.0)
    assert abs(found[0.0].radial_k1) < 0.4 and found[2.0].radial_k1 == pytest.approx(2.0, abs=0.4)
    assert found[2.0].corner_residual_px < 0.1
    smooth = np.fromfunction(lambda y, x: np.sin(x / 9.0) + np.cos(y / 7.0) + 2, (240, 320))
    bent = distort(smooth, 2.0, K)
    back = undistort(bent, 2.0, 4000.0)
    inner = (slice(10, -10), slice(10, -10))
    assert np.abs(bent - smooth)[inner].max() > 0.05  # the bend is real
    assert np.abs(back - smooth)[inner].max() < 0.01  # and undone
