"""Truth at cameras outside the rig (simulator.views): a virtual camera placed where the reference camera is
renders what the capture's own ground truth shows, within the Monte Carlo noise."""

import numpy as np
import pytest
from conftest import tiny_config

import scenes
from evaluation.truth import load_ground_truth, load_rig
from simulator.capture import render_capture
from simulator.config import RenderConfig
from simulator.views import render_views


def test_a_virtual_camera_at_the_reference_renders_the_capture_truth(tmp_path):
    cfg = tiny_config(scene="ball", render=RenderConfig(spp=4, gt_spp=16), gt_times_s=(0.01,))
    render_capture(cfg, str(tmp_path), progress=False)
    gt, rig = load_ground_truth(str(tmp_path)), load_rig(str(tmp_path))
    j = int(np.argmin(np.abs(gt.times_s - 0.01)))
    t = gt.times_s[j]
    scene = scenes.make_scene(cfg.scene, cfg.rig.object_distance_m)
    exposure = gt.manifest["ground_truth"][j]["exposure_s"]
    ref = rig.cameras[rig.reference]
    (view,) = render_views(scene, [ref], [t], cfg.rig.resolution, exposure, cfg.render, seed=5)
    assert view.time_s == t
    np.testing.assert_array_equal(view.ids, gt.ids[j])
    np.testing.assert_allclose(view.depth_m, gt.depth_m[j], rtol=1e-5)
    diff = view.rgb - gt.rgb[j]  # two independent 16-spp renders of the same exposure: noise only
    assert abs(diff.mean()) < 4 * diff.std() / np.sqrt(diff.size)  # unbiased
    assert np.abs(diff).mean() < 0.1 * gt.rgb[j].mean()
    with pytest.raises(ValueError, match="one instant per camera"):
        render_views(scene, [ref, ref], [t], cfg.rig.resolution, exposure, cfg.render, seed=5)
