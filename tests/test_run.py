"""`camarray run` end to end on a small non-default rig (6 cameras, row-major order, 320×240); `camarray
reconstruct` on the same run with every truth file deleted (the truth firewall)."""

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import assert_traced, host_side_only

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


@pytest.fixture(scope="module")
def run(small_run):
    """The shared small run (tests/conftest.py: ``camarray run fan`` on the calibrated 2×3 rig at 320×240)."""
    return small_run


def test_methods_are_ordered_as_in_the_paper(run):
    out, stdout = run
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"naive", "retimed", "retimed_sliced"}
    assert_traced(out, scores, "scores.md", "comparison.png", "comparison.mp4")
    # seeds 0, 1, 2 of this run, flat fields divided out: PSNR 22.34–22.69 dB, SSIM 0.464–0.488, 7 frames (8
    # sliced; without the flat fields 20.77–21.27 dB, 0.472–0.496); the bands are as wide as they were then
    for s in m.values():
        assert s["frames"] >= 7 and 21.0 < s["psnr_db"] < 24.0 and 0.42 < s["ssim"] < 0.55, s
    # CVPR04 §4: retiming cancels the vertical shifts at the centre, slicing per pixel — in the timing error
    # and in what it buys in the picture: PSNR over the centre third and over the aligned depth of field
    order = ("naive", "retimed", "retimed_sliced")
    timing = [m[k]["timing_error_rows_median"] for k in order]
    assert timing[0] > timing[1] > timing[2]
    assert m["retimed_sliced"]["timing_error_rows_max"] < m["retimed"]["timing_error_rows_max"] < 2.0
    centre = [m[k]["psnr_center_db"] for k in order]
    assert centre[0] < centre[1] < centre[2]
    dof = [m[k]["psnr_dof_db"] for k in order]
    assert dof[0] < dof[2] and dof[1] < dof[2]
    # off the plane parallax, not timing, sets the error: slicing cannot help there (CVPR04 §5). Seeds 0, 1, 2:
    # slicing gains 2.2–3.0 dB over naive in the depth of field, 0.03–0.13 dB off the plane
    off = [m[k]["psnr_off_plane_db"] for k in order]
    assert off[2] - off[0] < 0.5 < 1.5 < dof[2] - dof[0], (off, dof)
    assert scores["depth_of_field_m"]["near_m"] < 3.0 < scores["depth_of_field_m"]["far_m"]
    assert len(scores["retiming_phases_s"]) == 6
    assert (out / "comparison.png").exists() and (out / "comparison.mp4").exists()
    assert scores["missing_frames"] == {"naive": [], "retimed": []}
    recon = json.loads((out / "reconstruction.json").read_text())
    for name, r in recon["methods"].items():
        assert len(list((out / "frames" / name).glob("frame_*.png"))) == r["frames"] >= m[name]["frames"]
    assert "retimed_sliced" in stdout and "in DoF" in stdout


def test_evaluate_reproduces_the_scores(run, tmp_path):
    out, _ = run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    p = subprocess.run([*CAMARRAY, "evaluate", str(copy)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads((copy / "scores.json").read_text()) == json.loads((out / "scores.json").read_text())
    # a run without its calibration cannot be aligned: a one-line error naming it, no traceback
    (copy / "calibration.json").rename(copy / "calibration.moved")
    p = subprocess.run([*CAMARRAY, "evaluate", str(copy)], capture_output=True, text=True)
    assert p.returncode == 2 and "calibration.json" in p.stderr and "Traceback" not in p.stderr


def test_reconstruct_runs_with_the_truth_deleted(run, tmp_path):
    out, _ = run
    bare = host_side_only(out, tmp_path / "bare")
    p = subprocess.run([*CAMARRAY, "reconstruct", str(bare), "--out", str(tmp_path / "recon")],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    frames = sorted((out / "frames").rglob("*.png"))
    assert len(frames) > 20
    for f in frames:  # bit-identical to the frames the scored run reconstructed
        assert (tmp_path / "recon" / f.relative_to(out)).read_bytes() == f.read_bytes(), f
    assert json.loads((tmp_path / "recon" / "reconstruction.json").read_text())["methods"] == \
        json.loads((out / "reconstruction.json").read_text())["methods"]


def test_the_streamed_kernel_reconstruction_equals_the_numpy_reference(run, tmp_path):
    """What ``camarray run`` wrote to ``frames/<method>.npy`` (frames streamed to disk, sliced by the compiled
    kernel) against the NumPy reference (whole aligned volumes in memory), on the run's host-side data."""
    import numpy as np

    from camarray.apps.highspeed.run import _load_run
    from common.jit import prepare_llvm
    from pipeline.highspeed.reconstruct import reconstruct_run

    out, _ = run
    assert prepare_llvm() is not None  # the set-up installs libllvm19
    _, cal, captures = _load_run(str(out))
    reference = reconstruct_run(captures, cal, kernel=False)
    recorded = json.loads((out / "reconstruction.json").read_text())["methods"]
    assert set(recorded) == set(reference.sequences)
    for name, seq in reference.sequences.items():
        streamed = np.load(out / recorded[name]["float_frames"], mmap_mode="r")
        assert streamed.shape == seq.frames.shape and streamed.dtype == np.float32
        np.testing.assert_array_equal(np.isnan(streamed), np.isnan(seq.frames))
        assert np.nanmax(np.abs(streamed - seq.frames)) <= 1e-3, name
        np.testing.assert_allclose(recorded[name]["times_s"], seq.times_s, rtol=0, atol=1e-12)


GOLDEN = os.path.join(os.path.dirname(__file__), "golden", "small_run_scores.json")


def test_scores_agree_with_the_committed_ones_to_the_tables_precision(run):
    """Reproducibility across machines (README "Reproducibility"): the small run's scores, recomputed here,
    agree with those committed from another machine to the precision the score tables print — ±0.01 dB
    PSNR, ±0.001 SSIM. (Same machine, same seed: identical bytes; across CPUs Dr.Jit's LLVM back end
    compiles for the host, so the last bits of a render may differ.)"""
    out, _ = run
    m = json.loads((out / "scores.json").read_text())["methods"]
    with open(GOLDEN) as f:
        golden = json.load(f)
    if os.environ.get("CAMARRAY_UPDATE_GOLDEN") == "1":  # the one way the committed values are made
        golden["methods"] = {k: {f: round(v[f], 4) for f in golden["methods"][k]} for k, v in m.items()}
        with open(GOLDEN, "w") as f:
            json.dump(golden, f, indent=1)
    assert set(m) == set(golden["methods"])
    for name, values in golden["methods"].items():
        for key, want in values.items():
            tol = golden["tolerance"]["ssim" if key.startswith("ssim") else "db"]
            assert abs(m[name][key] - want) <= tol + 1e-9, (name, key, m[name][key], want)
