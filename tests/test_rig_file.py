"""Rigs beyond the mount's holes: the SIG05 presets, rig files (poses, lenses, per-camera exposure and phase),
and their bad input."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import run_main

from common.errors import ConfigError
from simulator.config import RigConfig, TimingConfig, capture_config_from_dict, to_dict
from simulator.constants import SIG05_WIDE_SPACING_M
from simulator.rig import build_rig
from simulator.rig_file import load_rig_file, timing_from_specs
from simulator.timing import frame_timings

CAMARRAY = [sys.executable, "-m", "camarray.cli"]

TWO = """
name = "two"
converge_m = 2.0
reference = 1
[lens]
name = "Sunex DSL841B"
focal_length_m = 0.0061
f_number = 2.6
diagonal_fov_deg = 57.0
[[camera]]
position_m = [-0.05, 0.01, 0.0]
exposure_s = 0.00041
[[camera]]
position_m = [0.05, 0.0, 0.0]
phase_s = 0.001
yaw_deg = 2.0
lens = { name = "tele", focal_length_m = 0.05, f_number = 2.5 }
"""


def _axis_point(cam, distance_m):
    """Where the camera's optical axis meets the plane z = distance_m (world metres)."""
    axis = cam.R[2]
    return cam.center_m + axis * (distance_m - cam.center_m[2]) / axis[2]


def test_sig05_wide_is_12_by_8_at_three_inches_aimed_at_one_point():
    rig = build_rig(RigConfig(preset="sig05-wide", variation=False, object_distance_m=4.0), np.random.default_rng(0))
    p = rig.positions_m
    assert len(rig.cameras) == 96
    assert len(np.unique(np.round(p[:, 0], 6))) == 12 and len(np.unique(np.round(p[:, 1], 6))) == 8
    assert np.allclose(np.diff(np.unique(np.round(p[:, 0], 9))), SIG05_WIDE_SPACING_M)
    for cam in rig.cameras:  # every optical axis passes through the common point, rows kept level
        np.testing.assert_allclose(_axis_point(cam, 4.0), [0, 0, 4.0], atol=1e-12)
        np.testing.assert_allclose(cam.project(np.array([[0, 0, 4.0]]))[0], [320, 240], atol=1e-9)
        assert abs(cam.R[0, 1]) < 1e-12  # the camera's x axis has no y component
    assert rig.config.default_lens.f_number == 2.6 and rig.config.default_lens.diagonal_fov_deg == 57.0
    K = rig.cameras[0].K
    assert K[0, 0] == pytest.approx(6.1e-3 / 6.2e-6)
    # --converge-m moves the common point; inf aims every camera straight forward
    far = build_rig(RigConfig(preset="sig05-wide", variation=False, converge_m=10.0), np.random.default_rng(0))
    np.testing.assert_allclose(_axis_point(far.cameras[5], 10.0), [0, 0, 10.0], atol=1e-12)
    straight = build_rig(RigConfig(preset="sig05-wide", variation=False, converge_m=np.inf), np.random.default_rng(0))
    assert all(np.array_equal(c.R, np.eye(3)) for c in straight.cameras)


def test_foliage_rig_has_90_cameras_spanning_at_least_0_7_m():
    rig = build_rig(RigConfig(preset="sig05-foliage-90"), np.random.default_rng(0))
    p = rig.positions_m
    assert len(rig.cameras) == 90 and np.ptp(p[:, 0]) >= 0.7
    tight = build_rig(RigConfig(preset="sig05-tight", variation=False), np.random.default_rng(0))
    assert len(tight.cameras) == 96 and np.ptp(tight.positions_m[:, 0]) == pytest.approx(11 * 0.033)


def test_the_stanford_rig_is_unchanged_by_the_new_layouts():
    """Positions and orientations as before rig files: the mount's holes at 33 mm, centred, R from variation."""
    rig = build_rig(RigConfig(), np.random.default_rng(5))
    holes = np.array([c.hole for c in rig.cameras], float)
    np.testing.assert_array_equal(rig.positions_m[:, :2], (holes - holes.mean(0))[:, ::-1] * 0.033)
    d = np.linalg.norm(holes - holes.mean(0), axis=1)
    assert len(rig.cameras) == 52 and rig.reference == int(np.argmin(d)) == 21  # the first of the four central


def test_a_rig_file_sets_poses_lenses_exposures_and_phases(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO)
    cfg = load_rig_file(str(path), resolution=(64, 48), variation=False)
    rig = build_rig(cfg, np.random.default_rng(0))
    assert rig.reference == 1 and cfg.name == "two"
    np.testing.assert_allclose(rig.positions_m, [[-0.05, 0.01, 0], [0.05, 0, 0]])
    np.testing.assert_allclose(_axis_point(rig.cameras[0], 2.0), [0, 0, 2.0], atol=1e-12)  # aimed
    aim = np.array([0, 0, 2.0]) - rig.cameras[1].center_m
    angle = np.degrees(np.arccos(rig.cameras[1].R[2] @ aim / np.linalg.norm(aim)))
    assert angle == pytest.approx(2.0)  # the splay turns it 2° off the common point
    assert rig.cameras[1].K[0, 0] == pytest.approx(0.05 / (6.2e-6 * 10))  # its own lens, at 64 px wide
    assert rig.cameras[0].K[0, 0] == pytest.approx(0.0061 / (6.2e-6 * 10))
    timing = TimingConfig(**timing_from_specs(cfg, 615e-6))
    frames = frame_timings(timing, [0, 1], 48, 1 / 30, np.random.default_rng(0))
    by_cam = {t.camera: t for t in frames}
    assert by_cam[0].exposure_s == pytest.approx(410e-6) and by_cam[1].exposure_s == pytest.approx(615e-6)
    assert by_cam[1].commanded_s - by_cam[0].commanded_s == pytest.approx(0.001 + 1 / 60)
    # the config survives the manifest (JSON) and replays identically
    from simulator.config import CaptureConfig

    capture = CaptureConfig(rig=cfg, timing=timing)
    assert capture_config_from_dict(json.loads(json.dumps(to_dict(capture)))) == capture


@pytest.mark.parametrize("text,needle", [
    ("[[camera]]\nposition_m = [0, 0, 0]\nyaw = 3\n", "camera 0: unknown key 'yaw'"),
    ("[[camera]]\nposition_m = [0, 0, 0]\n[[camera]]\nposition_m = [0.01, 0, 0]\n", "cameras 0 and 1 are 10.0 mm"),
    ("colour = 1\n[[camera]]\nposition_m = [0, 0, 0]\n", "the rig file: unknown key 'colour'"),
    ("[[camera]]\nposition_m = [0, 0]\n", "needs position_m = [x, y, z]"),
    ("reference = 3\n[[camera]]\nposition_m = [0, 0, 0]\n", "reference camera 3 is not one of the rig's 1"),
    ("[lens]\nf_number = 2\n[[camera]]\nposition_m = [0, 0, 0]\n", "lens needs focal_length_m"),
    ("[[camera]]\nposition_m = [0, 0, 0]\nexposure_s = 0.0003\n", "not a positive multiple of 205 µs"),
    ("[[camera]\n", "is not valid TOML"),
])
def test_bad_rig_files_get_one_line_errors(tmp_path, capfd, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    p = run_main(["render", "fan", "--rig", str(path), "--resolution", "32x24", "--out", str(tmp_path / "out")], capfd)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_synchronous_triggers_fire_every_camera_at_once_and_the_high_speed_chain_refuses_them(tmp_path, capfd):
    timing = TimingConfig(trigger="synchronous")
    frames = frame_timings(timing, list(range(6)), 48, 2 / 30, np.random.default_rng(0))
    for f in (0, 1):
        commanded = [t.commanded_s for t in frames if t.frame == f]
        assert len(commanded) == 6 and np.ptp(commanded) == 0 and commanded[0] == pytest.approx(f / 30)
    p = run_main(["run", "fan", "--trigger", "synchronous", "--out", str(tmp_path / "r")], capfd)
    assert p.returncode == 2 and "--trigger staggered" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_render_takes_exposure_and_phase_registers_per_camera(tmp_path):
    """camarray render --registers: the host's exposure and trigger phase registers set when each camera
    gathers light; --capture then passes them (and gain/offset) to the sensors, which agree."""
    regs = tmp_path / "regs.json"
    regs.write_text(json.dumps({"0": {"exposure": 2}, "1": {"phase_s": 0.001, "gain": [10, 10, 10]}}))
    out = tmp_path / "cap"
    p = subprocess.run([*CAMARRAY, "render", "white", "--rig", "grid", "--grid", "1x2", "--resolution", "32x24",
                        "--spp", "1", "--registers", str(regs), "--capture", "--stream", "raw", "--quiet",
                        "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    frames = json.loads((out / "manifest.json").read_text())["frames"]
    by = {f["camera"]: f for f in frames if f["frame"] == 0}
    assert by[0]["exposure_s"] == pytest.approx(410e-6) and by[1]["exposure_s"] == pytest.approx(615e-6)
    assert by[1]["commanded_trigger_s"] - by[0]["commanded_trigger_s"] == pytest.approx(0.001 + 1 / 60)
    host = json.loads(next(out.glob("sensor-*/manifest.json")).read_text())
    assert host["registers"]["0"]["exposure"] == 2 and host["registers"]["1"]["gain"] == [10, 10, 10]
    regs.write_text(json.dumps({"5": {"exposure": 2}}))
    p = subprocess.run([*CAMARRAY, "render", "white", "--rig", "grid", "--grid", "1x2", "--registers", str(regs),
                        "--out", str(tmp_path / "bad")], capture_output=True, text=True)
    assert p.returncode == 2 and "not a camera of this 2-camera rig" in p.stderr and "Traceback" not in p.stderr


def test_overlap_sets_every_cameras_exposure_even_from_a_rig_file(tmp_path):
    """``camarray run --overlap 4``'s low-light captures render every camera at the overlapped exposure, not
    at the rig file's own per-camera exposures (issue 24: the rig file's exposures used to survive)."""
    from camarray.apps.highspeed.run import check_overlap, low_light_configs  # noqa: PLC0415
    from simulator.capture import render_capture  # noqa: PLC0415
    from simulator.config import EXPOSURE_STEP_S, CaptureConfig, RenderConfig  # noqa: PLC0415

    own = (0.00041, 0.00082, 0.00123, 0.00041, 0.00205)  # five cameras, each with its own exposure
    path = tmp_path / "five.toml"
    path.write_text("".join(f"[[camera]]\nposition_m = [{0.03 * k}, 0, 0]\nexposure_s = {e}\n"
                            for k, e in enumerate(own)))
    rig = load_rig_file(str(path), resolution=(32, 24), variation=False)
    timing = TimingConfig(**timing_from_specs(rig, 615e-6))
    assert [timing.camera_exposure_s(k) for k in range(5)] == list(own)
    base = CaptureConfig(scene="fan", rig=rig, timing=timing, render=RenderConfig(spp=1, gt_spp=1), duration_s=1 / 30)
    # the high-speed chain itself aligns one exposure for all cameras: such a rig is refused before any work
    with pytest.raises(ConfigError, match="5 different exposures|4 different exposures"):
        check_overlap(base, 4)
    check_overlap(dataclasses.replace(base, timing=timing.with_exposure(615e-6)), 4)  # four frame times fit
    low = low_light_configs(base, 4)
    assert sorted(low) == ["lowlight-k1", "lowlight-k4"]
    hz = 5 * timing.fps
    for name, k in (("lowlight-k1", 1), ("lowlight-k4", 4)):
        want = round(k / hz / EXPOSURE_STEP_S) * EXPOSURE_STEP_S
        manifest = render_capture(low[name], str(tmp_path / name), progress=False, ground_truth=False)
        assert [t["exposure_s"] for t in manifest["camera_timing"]] == [pytest.approx(want)] * 5, name
        assert {f["camera"]: f["exposure_s"] for f in manifest["frames"]} == {k: pytest.approx(want)
                                                                               for k in range(5)}, name
