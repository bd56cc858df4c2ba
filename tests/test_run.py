"""`camarray run` end to end on a small non-default rig (6 cameras, row-major order, 320×240)."""

import json
import subprocess
import sys

CAMARRAY = [sys.executable, "-m", "simulator.cli"]


def test_run_small_rig(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([*CAMARRAY, "run", "fan", "--rig", "grid", "--grid", "2x3", "--order", "row-major",
                        "--resolution", "320x240", "--spp", "2", "--out", str(out), "--quiet"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"naive", "retimed", "retimed_sliced"}
    for s in m.values():
        assert s["frames"] > 0 and 5 < s["psnr_db"] < 60 and 0 < s["ssim"] <= 1
    # retiming cancels the vertical shifts at the centre; slicing per pixel
    assert m["retimed"]["timing_error_rows_median"] < m["naive"]["timing_error_rows_median"]
    assert m["retimed_sliced"]["timing_error_rows_max"] < m["retimed"]["timing_error_rows_max"] + 1e-9
    assert len(scores["retiming_phases_s"]) == 6
    assert (out / "comparison.png").exists() and (out / "comparison.mp4").exists()
    assert scores["missing_frames"] == {"naive": [], "retimed": []}
    assert len(list((out / "frames" / "retimed_sliced").glob("frame_*.png"))) == m["retimed_sliced"]["frames"]
    assert "retimed_sliced" in p.stdout
    # camarray evaluate redoes reconstruction and scoring from the files alone: the same scores
    first = (out / "scores.json").read_text()
    p = subprocess.run([*CAMARRAY, "evaluate", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads((out / "scores.json").read_text()) == json.loads(first)
    assert (out / "scores_per_frame.png").exists()
    # a run without its calibration cannot be aligned: a one-line error naming it, no traceback
    (out / "calibration.json").rename(out / "calibration.moved")
    p = subprocess.run([*CAMARRAY, "evaluate", str(out)], capture_output=True, text=True)
    assert p.returncode == 2 and "calibration.json" in p.stderr and "Traceback" not in p.stderr
