"""`camarray dof` and `camarray budget` reproduce the papers' numbers."""

import json
import subprocess
import sys

import pytest

from pipeline.highspeed.planning import alignment_depth_of_field, data_budget

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


def test_depth_of_field_lab_numbers():
    """CVPR04 §3.3: 2.963 m and 3.036 m (7.3 cm) for ±1 px; ~40 cm frame to frame with a 47 mm step."""
    d = alignment_depth_of_field(3.0, 0.251, 0.006, 6.2e-6, 1.0)
    assert d["near_m"] == pytest.approx(2.963, abs=0.0005)
    assert d["far_m"] == pytest.approx(3.036, abs=0.002)  # exact: 3.0375 (the paper rounds down)
    assert d["depth_of_field_m"] == pytest.approx(0.073, abs=0.0015)
    step = alignment_depth_of_field(3.0, 0.047, 0.006, 6.2e-6, 1.0)
    assert step["depth_of_field_m"] == pytest.approx(0.40, abs=0.01)


def test_budget_lab_numbers():
    """CVPR04 §3.1: 1560 fps, 457 MB/s raw, 26 MB/s compressed, 18:1, one PC per 26 cameras."""
    b = data_budget(52, 30.0, 4e6)
    assert b["high_speed_fps"] == 1560
    assert b["raw_MiB_per_s"] == pytest.approx(457, abs=0.5)
    assert b["compressed_MB_per_s"] == pytest.approx(26.0)
    assert b["compression_ratio"] == pytest.approx(18.4, abs=0.1)
    assert b["host_pcs"] == 2 and b["ieee1394_buses"] == 2


def test_cli_json_and_bad_input():
    p = subprocess.run([*CAMARRAY, "dof", "--adjacent-step-m", "0.047", "--json"], capture_output=True, text=True)
    assert p.returncode == 0 and json.loads(p.stdout)["frame_to_frame"]["depth_of_field_m"] > 0.39
    p = subprocess.run([*CAMARRAY, "budget", "--cameras", "100", "--json"], capture_output=True, text=True)
    assert p.returncode == 0 and json.loads(p.stdout)["host_pcs"] == 4  # SIG05: four host PCs for 100
    p = subprocess.run([*CAMARRAY, "dof", "--baseline-m", "0"], capture_output=True, text=True)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "baseline" in p.stderr
