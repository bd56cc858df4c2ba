"""`camarray calibrate` end to end on a small rig: rendered targets, closed-loop registers, evaluation."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import run_main

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


def _render_rig(directory, grid: str, resolution: str) -> None:
    """A one-instant render of a small grid rig: the capture whose rig calibrate works on."""
    p = subprocess.run([*CAMARRAY, "render", "white", "--rig", "grid", "--grid", grid, "--resolution", resolution,
                        "--spp", "1", "--gt-spp", "1", "--duration", "0.001", "--quiet", "--out", str(directory)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


@pytest.fixture(scope="module")
def calibrated(calibrated_rig):
    """The suite's calibrated small rig (tests/conftest.py: 2×3 at 320×240, targets rendered and calibrated
    once with ``camarray calibrate``). Read-only: tests that change it work on a copy."""
    scene_dir, stdout = calibrated_rig
    return scene_dir, json.loads((scene_dir / "calibration.json").read_text()), stdout


def test_homographies_match_the_rig(calibrated):
    scene_dir, cal, _ = calibrated
    scores = json.loads((scene_dir / "calibration_eval.json").read_text())["cameras"]
    ok = {k: c for k, c in cal["cameras"].items() if c["status"] == "ok"}
    assert len(ok) == 6
    for k, c in ok.items():
        assert np.shape(c["homography"]) == (3, 3)
        assert scores[k]["true_homography_error_rms_px"] < 0.1  # the target at 640×480
        assert scores[k]["homography_position_error_m"] < 0.1  # the shortcut: biased by the cameras' tilts
    # the calibration holds estimates only; the truth comparison lives in calibration_eval.json
    assert not any(key.startswith("true_") or key.endswith("_error_m") for c in ok.values() for key in c)
    est = np.array([c["position_from_homography_m"] for c in ok.values()])
    true = np.array([scores[k]["true_position_m"] for k in ok])
    assert np.corrcoef(est[:, 0], true[:, 0])[0, 1] > 0.9  # the mount's layout is recovered
    # plane + parallax (Vaish et al. 2004) from the second, nearer board: the issue's ≤ 1 mm median, ≤ 3 mm max
    errors = [scores[k]["position_error_m"] for k in ok]
    assert np.median(errors) <= 1e-3 and max(errors) <= 3e-3, errors
    pp = cal["summary"]["plane_parallax"]
    # plane + parallax: the parallax of every corner is rank one to 0.2 % (0.9989 measured at 320×240, where
    # each corner is located on half the pixels of 640×480's 0.999+)
    assert pp["rank1_energy"] > 0.998 and pp["cameras"] == 6 and pp["spacing_m"] == 0.033


def test_registers_converge_and_colours_agree(calibrated):
    _, cal, stdout = calibrated
    s = cal["summary"]
    # every camera's closed loop ended on its own, before the loop's cap of 8 captures, with its six greys on
    # the common target line to within 1.5 DN RMS (1.16 DN the worst measured on this rig)
    assert all(c["iterations"] < 8 and c["grey_fit_residual_dn"] < 1.5 for c in cal["cameras"].values()), \
        {k: (c["iterations"], c["grey_fit_residual_dn"]) for k, c in cal["cameras"].items()}
    assert s["register_iterations_max"] == max(c["iterations"] for c in cal["cameras"].values())
    de = s["delta_e00"]
    assert de["before"]["mean"] > 2.0  # uncalibrated cameras disagree
    assert de["after_step2"]["mean"] <= 1.0 and de["after_step2"]["max"] <= 3.0
    assert de["after_step2"]["mean"] < de["after_step1"]["mean"] < de["before"]["mean"]
    assert "ΔE00" in stdout
    for c in cal["cameras"].values():
        assert len(c["lut"]) == 3 and len(c["lut"][0]) == 256 and np.shape(c["ccm"]) == (3, 3)
        assert 0 <= min(c["registers"]["gain"]) and max(c["registers"]["gain"]) <= 63
    assert len(cal["white_card"]["slopes_dn_per_s"]) == 6


def test_pictures_written(calibrated):
    """The colour picture shows every camera's chart before and after; the error picture is a plot: both are
    real images (decoded, not blank), not files of some size."""
    import cv2

    scene_dir, cal, _ = calibrated
    for name in ("calibration_colour.png", "calibration_errors.png"):
        img = cv2.imread(str(scene_dir / name))
        assert img is not None and min(img.shape[:2]) >= 100, name
        assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 50, name  # drawn, not blank


def test_camera_without_target_is_excluded(calibrated, tmp_path):
    """A camera that sees no checkerboard (here: its frame blacked out) is reported; the rest calibrate."""
    from simulator.exr import read_exr, write_exr

    scene_dir, _, _ = calibrated
    copy = tmp_path / "rig"
    shutil.copytree(scene_dir, copy)
    m = json.loads((copy / "targets" / "checkerboard" / "manifest.json").read_text())
    frame = next(f for f in m["frames"] if f["camera"] == 2)
    rgb, _, header = read_exr(str(copy / "targets" / "checkerboard" / frame["path"]))
    write_exr(str(copy / "targets" / "checkerboard" / frame["path"]), rgb * 0.0,
              attrs={k: v for k, v in header.items() if k in ("trigger_s", "row_time_s", "exposure_s")})
    p = subprocess.run([*CAMARRAY, "calibrate", str(copy), "--use-existing", "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    cal = json.loads((copy / "calibration.json").read_text())
    assert cal["cameras"]["2"]["status"].startswith("excluded: checkerboard not found")
    assert "2" in cal["summary"]["excluded"]
    assert sum(c["status"] == "ok" for c in cal["cameras"].values()) == 5


def test_capture_without_targets(tmp_path, capfd):  # refusals, in-process (camarray.cli.main)
    empty = tmp_path / "nothing"
    p = run_main(["calibrate", str(empty), "--new", "--use-existing"], capfd)
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "no complete checkerboard target capture" in lines[0]
    for state, path in (("does not exist", tmp_path / "typo"), ("is empty", tmp_path / "empty")):
        if state == "is empty":
            path.mkdir()
        p = run_main(["calibrate", str(path)], capfd)
        lines = [x for x in p.stderr.splitlines() if x.strip()]  # refused at once: nothing rendered
        assert p.returncode == 2 and len(lines) == 1 and state in lines[0] and "add --new" in lines[0], p.stderr
        assert not os.path.exists(path / "targets")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("x")
    p = run_main(["calibrate", str(tmp_path / "junk")], capfd)
    assert p.returncode == 2 and "neither a camarray capture nor empty" in p.stderr
    assert not os.path.exists(tmp_path / "junk" / "calibration.json")


def test_calibration_is_reusable(calibrated, tmp_path):
    """A later capture with the same rig uses the calibration's registers and colour correction."""
    from pipeline.calibration.file import load_calibration

    shared, cal, _ = calibrated
    scene_dir = tmp_path / "rig"  # the render and its calibration, without the targets
    shutil.copytree(shared, scene_dir, ignore=shutil.ignore_patterns("targets"))
    p = subprocess.run([*CAMARRAY, "capture", str(scene_dir), "--registers", str(scene_dir / "calibration.json"),
                        "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    m = json.loads((scene_dir / "sensor-ov8610-raw-s0" / "manifest.json").read_text())
    assert m["registers"]["1"]["gain"] == cal["cameras"]["1"]["registers"]["gain"]
    c = load_calibration(str(scene_dir / "calibration.json"))
    assert set(c.homographies) == set(range(6)) and not c.excluded
    out = c.correct_colour(1, np.full((2, 2, 3), 128, np.uint8))
    assert out.shape == (2, 2, 3) and np.isfinite(out).all()


def test_the_flat_field_switch_divides_out_the_vignetting_and_refuses_a_calibration_without_flat_fields(
        calibrated, tmp_path, monkeypatch):
    """On by default, every calibrated frame is flat-fielded (brighter at the corners than colour correction
    alone, as the Sunex lens vignettes); CAMARRAY_FLAT_FIELDS=0 (camarray --no-flat-fields) leaves it in; a
    calibration with no flat fields is refused while the switch is on, in one line."""
    from common.errors import SensorError
    from pipeline.calibration.file import FLAT_FIELDS_ENV, flat_fields_on, load_calibration

    shared, cal, _ = calibrated
    path = os.path.join(shared, "calibration.json")
    monkeypatch.delenv(FLAT_FIELDS_ENV, raising=False)
    on = load_calibration(path)
    assert on.apply_flat_fields and flat_fields_on()
    grey = np.full((24, 32, 3), 120, np.uint8)
    k = sorted(on.flat_fields)[1]
    flat, plain = on.correct(k, grey), on.correct_colour(k, grey)
    assert flat[0, 0].mean() > plain[0, 0].mean() + 1  # the corner, raised by 1 / its relative illumination
    monkeypatch.setenv(FLAT_FIELDS_ENV, "0")
    off = load_calibration(path)
    assert not off.apply_flat_fields and not flat_fields_on()
    np.testing.assert_array_equal(off.correct(k, grey), plain.astype(np.float32))
    monkeypatch.setenv(FLAT_FIELDS_ENV, "maybe")
    with pytest.raises(SensorError, match="use 1"):
        flat_fields_on()
    monkeypatch.delenv(FLAT_FIELDS_ENV)
    old = json.loads(pathlib.Path(path).read_text())
    for c in old["cameras"].values():
        c.pop("flat_field", None)
    (tmp_path / "old.json").write_text(json.dumps(old))
    with pytest.raises(SensorError, match="no flat field for camera .*--no-flat-fields"):
        load_calibration(str(tmp_path / "old.json"))
    assert not load_calibration(str(tmp_path / "old.json"), flat_fields=False).apply_flat_fields


def test_chart_too_small_to_find_is_a_clear_error(tmp_path):
    """At 192×145 (no whole number of rows at 640 px wide, so it calibrates at its own resolution; 192×144 would
    calibrate at 640×480: tests/test_lowres.py) the checkerboard is still found but the ColorChecker is not:
    one line naming the fix, exit 2, no calibration.json that looks complete."""
    d = tmp_path / "rig"
    _render_rig(d, "2x2", "192x145")
    p = subprocess.run([*CAMARRAY, "calibrate", str(d), "--quiet"], capture_output=True, text=True)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert "ColorChecker" in p.stderr and "--resolution" in p.stderr
    assert not (d / "calibration.json").exists()


GRID_3X4 = {"preset": "grid", "grid_rows": 3, "grid_cols": 4, "resolution": (320, 240)}  #: twelve cameras


@pytest.fixture(scope="module")
def block_calibration(module_tmp):
    """A quick look's calibration (``camarray interpolate --block 2x3``): the 2×3 block at the centre of a 3×4
    grid rig at 320×240, calibrated through the intact rig. (directory, calibration.json, the block)"""
    from camarray.apps.calibration.run import calibrate
    from camarray.apps.viewinterp.run import centre_block
    from simulator.config import CaptureConfig, RigConfig

    block = centre_block((3, 4), (2, 3))
    d = module_tmp("block") / "calibration"
    calibrate(str(d), base=CaptureConfig(rig=RigConfig(**GRID_3X4), only_cameras=block), progress=False)
    return d, json.loads((d / "calibration.json").read_text()), block


@pytest.mark.slow
def test_a_block_calibrates_only_its_cameras(block_calibration, tmp_path):
    """Only the block's target frames are rendered; its cameras calibrate exactly as in a calibration of the
    whole rig (the same frames: each camera keeps its own drawn variation); the others are listed as outside the
    block and nothing else, and every reader of calibration.json leaves them out, as it does excluded cameras."""
    from camarray.apps.calibration.run import target_captures
    from camarray.cameras.host import ArrayHost
    from pipeline.calibration.calibrate import geometric_calibration
    from pipeline.calibration.file import NOT_CALIBRATED, load_calibration
    from simulator.capture import render_capture
    from simulator.config import CaptureConfig, RigConfig

    d, cal, block = block_calibration
    assert len(block) == 6 and cal["only_cameras"] == list(block)
    for name in cal["targets"]:  # rendered through the rig of 12: the block's frames only
        m = json.loads((d / "targets" / name / "manifest.json").read_text())
        assert sorted(f["camera"] for f in m["frames"]) == list(block), name
        assert len(list((d / "targets" / name).rglob("*.exr"))) == len(block), name
    assert sorted(cal["cameras"], key=int) == [str(k) for k in range(12)]  # every camera keeps its entry
    for k, c in cal["cameras"].items():
        assert c["status"] == ("ok" if int(k) in block else NOT_CALIBRATED), (k, c["status"])
        if int(k) not in block:
            assert c == {"status": NOT_CALIBRATED}
    assert cal["summary"]["excluded"] == {} and cal["summary"]["cameras"] == 12
    assert len(cal["white_card"]["slopes_dn_per_s"]) == len(block)
    # the whole rig's checkerboard, rendered and fitted: the block's homographies are the whole rig's, to the bit
    board = tmp_path / "whole-board"
    render_capture(target_captures(CaptureConfig(rig=RigConfig(**GRID_3X4)))["checkerboard"], str(board),
                   progress=False, ground_truth=False)
    whole, _ = geometric_calibration(ArrayHost(str(board)))
    assert len(whole) == 12 and all(g["status"] == "ok" for g in whole.values())
    for k in block:
        np.testing.assert_array_equal(cal["cameras"][str(k)]["homography"], whole[k]["homography"])
    # and within the whole-rig tests' bounds above: < 0.1 px each; plane + parallax ≤ 1 mm median, ≤ 3 mm max
    scores = json.loads((d / "calibration_eval.json").read_text())["cameras"]
    assert sorted(scores, key=int) == [str(k) for k in block]
    assert max(scores[str(k)]["true_homography_error_rms_px"] for k in block) < 0.1
    positions = [scores[str(k)]["position_error_m"] for k in block]
    assert np.median(positions) <= 1e-3 and max(positions) <= 3e-3, positions
    de = cal["summary"]["delta_e00"]
    assert de["after_step2"]["mean"] <= 1.0 and de["after_step2"]["mean"] < de["before"]["mean"]
    c = load_calibration(str(d / "calibration.json"))
    assert set(c.homographies) == set(c.positions_m) == set(c.luts) == set(c.flat_fields) == set(block)
    assert set(c.register_overrides()) == {str(k) for k in block}
    assert c.excluded == {k: NOT_CALIBRATED for k in range(12) if k not in block}


@pytest.mark.slow
def test_a_block_calibration_is_not_reused_for_more_cameras(block_calibration, tmp_path, monkeypatch):
    """A block's calibration serves a run of its block (or a smaller one); a run needing other cameras calibrates
    again, its target captures rendered again, and never silently uses the block's."""
    import camarray.apps.common as common
    from camarray.apps.calibration.run import calibrate, missing_cameras
    from common.errors import SensorError
    from sensors.presets import DEFAULT_SENSOR
    from simulator.config import CaptureConfig, RigConfig

    d, cal, block = block_calibration
    rig = RigConfig(**GRID_3X4)
    whole, same, smaller = (CaptureConfig(rig=rig, only_cameras=o) for o in ((), block, block[:4]))
    assert missing_cameras(str(d), same, cal) == missing_cameras(str(d), smaller, cal) == []
    assert missing_cameras(str(d), whole, cal) == [k for k in range(12) if k not in block]
    calls = []
    monkeypatch.setattr(common, "calibrate", lambda *a, **kw: calls.append(kw["base"]))
    common.ensure_calibration(str(d), DEFAULT_SENSOR, 0, False, same)
    assert calls == []  # reused
    common.ensure_calibration(str(d), DEFAULT_SENSOR, 0, False, whole)
    assert calls == [whole]  # made again, for every camera
    copy = tmp_path / "calibration"
    shutil.copytree(d, copy)
    with pytest.raises(SensorError, match="lacks 6 of the 12 cameras"):  # the block's targets are not reused
        calibrate(str(copy), base=whole, use_existing=True, progress=False)


def test_a_block_without_the_reference_is_refused_in_one_line(tmp_path):
    """The reference camera, to which every camera is calibrated, must be in the block: refused before anything
    is rendered, in one line naming --block."""
    from camarray.apps.calibration.placement import reference_camera
    from camarray.apps.calibration.run import calibrate
    from common.errors import ConfigError
    from simulator.config import CaptureConfig, RigConfig

    rig = RigConfig(**GRID_3X4)
    ref = reference_camera(rig)
    d = tmp_path / "calibration"
    with pytest.raises(ConfigError) as refused:
        calibrate(str(d), base=CaptureConfig(rig=rig, only_cameras=tuple(k for k in range(12) if k != ref)),
                  progress=False)
    message = str(refused.value)
    assert "\n" not in message and "--block" in message and f"reference camera {ref}" in message, message
    assert not (d / "targets").exists()
