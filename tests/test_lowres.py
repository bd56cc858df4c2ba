"""Small runs calibrate (issue 10): a rig binned below 320 px is calibrated at the sensor's native 640×480 —
the same physical cameras — and its homographies are scaled to the run's pixels, H_run = S·H_native·S⁻¹."""

import json
import subprocess
import sys

import numpy as np
import pytest

from camarray.apps.calibration.run import calibration_resolution, target_rig
from camarray.cameras.host import ArrayHost
from evaluation.metrics import homography_error_px
from evaluation.truth import load_rig
from pipeline.geometric import apply_homography, scale_homography
from pipeline.regions import central_grid
from simulator.config import RigConfig
from simulator.rig import build_rig

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


@pytest.mark.parametrize("resolution", [(160, 120), (320, 240), (64, 48)])
def test_scaled_homography_is_the_binned_rigs_true_homography(resolution):
    """The convention, against the truth: a rig built at the native resolution and one built at ``resolution``
    from the same draws (principal-point σ in the same physical units) have H_run = S·H_native·S⁻¹, and
    every projected point scales by s (pixel (0, 0) covers [0, 1)², centre (0.5, 0.5))."""
    run_cfg = RigConfig(preset="grid", grid_rows=3, grid_cols=3, resolution=resolution)
    native_cfg = RigConfig(preset="grid", grid_rows=3, grid_cols=3, resolution=(640, 480),
                           principal_point_sigma_px=4.0 * 640 / resolution[0])
    run, native = build_rig(run_cfg, np.random.default_rng(3)), build_rig(native_cfg, np.random.default_rng(3))
    s = resolution[0] / 640
    point = np.array([[0.2, -0.1, 3.0]])
    for k in range(len(run.cameras)):
        assert np.allclose(run.cameras[k].K, np.diag([s, s, 1.0]) @ native.cameras[k].K, rtol=0, atol=1e-9)
        assert np.allclose(run.cameras[k].project(point), s * native.cameras[k].project(point), atol=1e-9)
        H = scale_homography(native.homography_to_reference(k), s)
        assert np.allclose(H, run.homography_to_reference(k), rtol=1e-9, atol=1e-9)
        pts = central_grid(resolution)
        assert np.abs(apply_homography(H, pts) - apply_homography(run.homography_to_reference(k), pts)).max() < 1e-8


def test_target_rig_is_the_run_rig_unbinned():
    """Below 320 px the targets' rig is the run's at 640×480 (σ of the principal point scaled with the pixels);
    from 320 px up, and where no whole number of native rows fits, it is the run's own."""
    assert calibration_resolution((160, 120)) == (640, 480) and calibration_resolution((192, 144)) == (640, 480)
    assert calibration_resolution((320, 240)) == (320, 240) and calibration_resolution((640, 480)) == (640, 480)
    assert calibration_resolution((192, 145)) == (192, 145)
    cfg = RigConfig(resolution=(160, 120))
    t = target_rig(cfg)
    assert t.resolution == (640, 480) and t.principal_point_sigma_px == 16.0
    assert target_rig(RigConfig(resolution=(320, 240))) == RigConfig(resolution=(320, 240))
    run, native = build_rig(cfg, np.random.default_rng(0)), build_rig(t, np.random.default_rng(0))
    for a, b in zip(run.cameras, native.cameras, strict=True):
        assert np.allclose(a.K, np.diag([0.25, 0.25, 1]) @ b.K) and np.array_equal(a.R, b.R)


@pytest.fixture(scope="module")
def small(module_tmp):
    """A 2×2 rig rendered at 160×120, calibrated with `camarray calibrate` (targets at 640×480)."""
    d = module_tmp("lowres") / "rig"
    p = subprocess.run([*CAMARRAY, "render", "white", "--rig", "grid", "--grid", "2x2", "--resolution", "160x120",
                        "--spp", "1", "--gt-spp", "1", "--duration", "0.001", "--quiet", "--out", str(d)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    p = subprocess.run([*CAMARRAY, "calibrate", str(d), "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return d, json.loads((d / "calibration.json").read_text()), json.loads((d / "calibration_eval.json").read_text())


@pytest.mark.slow
def test_small_rig_calibrates_at_native_resolution(small):
    d, cal, scores = small
    assert cal["resolution"] == [160, 120] and cal["calibrated_at"] == [640, 480]
    assert not cal["summary"]["excluded"], cal["summary"]["excluded"]
    assert json.loads((d / "targets" / "colorchecker" / "rig.json").read_text())["config"]["resolution"] == [640, 480]
    # the homographies are in the run's pixels: against the true rig of the 160×120 render itself
    rig, grid = load_rig(str(d)), central_grid((160, 120))
    for k, c in cal["cameras"].items():
        err = homography_error_px(np.array(c["homography"]), rig.homography_to_reference(int(k)), grid)
        assert err["rms_px"] < 0.05, (k, err)
        assert np.allclose(c["homography"], scale_homography(np.array(c["homography_at_calibration"]), 0.25))
    assert scores["summary"]["true_homography_error_rms_px_max"] < 0.05
    assert cal["summary"]["delta_e00"]["after_step2"]["mean"] < 1.0


def test_targets_host_has_the_run_cameras(small):
    """The registers found on the 640×480 targets are for the run's cameras: every per-camera sensor value of
    the targets' host equals that of the 160×120 capture's host (only per-pixel patterns differ in size)."""
    d, cal, _ = small
    run = ArrayHost(str(d))
    targets = ArrayHost(str(d / "targets" / "white"), cameras_at=(160, 120))
    for a, b in zip(run._sensors, targets._sensors, strict=True):
        assert a.summary()["factory_registers"] == b.summary()["factory_registers"]
        assert a.conversion_gain_dn_per_e == b.conversion_gain_dn_per_e
        assert a.dark_current_e_per_s == b.dark_current_e_per_s and a.read_noise_e == b.read_noise_e
        assert np.array_equal(a.electron_rate, b.electron_rate) and b.prnu.shape == (480, 640)
    plain = ArrayHost(str(d / "targets" / "white"))  # without cameras_at the draw follows the render's size
    assert any(a.conversion_gain_dn_per_e != b.conversion_gain_dn_per_e
               for a, b in zip(run._sensors, plain._sensors, strict=True))
