"""A capture rendered in parts: killed with SIGKILL in the middle and run again, it resumes from its finished
parts and ends byte-identical to an uninterrupted render (simulator/parts.py, camarray render --part-cameras)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import tree_bytes

from camarray.cli import main
from simulator.config import CaptureConfig, RigConfig
from simulator.parts import PARTS_DIR, part_is_done, plan_parts

RENDER = ["render", "fan", "--cameras", "8", "--resolution", "32x24", "--spp", "1", "--duration", "0.05",
          "--part-cameras", "2", "--quiet"]


def test_parts_cover_every_frame_once_and_only_the_first_renders_the_truth():
    cfg = CaptureConfig(rig=RigConfig(cameras=6, resolution=(32, 24)), duration_s=0.1)
    parts = plan_parts(cfg, 4, 2)
    assert [p.ground_truth for p in parts].count(True) == 1 and parts[0].ground_truth
    from simulator.capture import plan_capture

    want = {(f.camera, f.frame) for f in plan_capture(cfg).frames}
    got = [(c, f.frame) for p in parts for f in plan_capture(p.config(cfg)).frames for c in [f.camera]]
    assert sorted(got) == sorted(want)  # every frame in exactly one part
    assert len({p.key(cfg) for p in parts}) == len(parts)


@pytest.mark.slow
def test_a_killed_render_resumes_and_matches_an_uninterrupted_one(tmp_path, capsys):
    whole, killed = str(tmp_path / "whole"), str(tmp_path / "killed")
    assert main([*RENDER, "--out", whole]) == 0
    proc = subprocess.Popen([sys.executable, "-m", "camarray.cli", *RENDER, "--out", killed],
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts_dir = os.path.join(killed, PARTS_DIR)
    deadline = time.monotonic() + 120  # until a part is renamed into place (a .partial- directory whose
    # manifest is written but not yet renamed looks done, and is dropped on resume: killing then resumes nothing)
    while time.monotonic() < deadline and proc.poll() is None:
        if os.path.isdir(parts_dir) and any(part_is_done(os.path.join(parts_dir, e))
                                             for e in os.listdir(parts_dir) if ".partial-" not in e):
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the render finished before it could be killed: give it more work"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    with open(os.path.join(killed, "manifest.json")) as f:
        assert json.load(f)["complete"] is False  # nothing claims to be complete
    capsys.readouterr()
    assert main([*RENDER, "--out", killed]) == 0
    assert "parts were already rendered" in capsys.readouterr().out
    assert not os.path.exists(parts_dir)
    a, b = tree_bytes(whole), tree_bytes(killed)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k] != b[k]] == []
