"""Depth as a benchmark: the HCI metrics on known values, the plane-sweep baseline on the suite's small run
(better than the object plane everywhere; with every truth file deleted it still runs), a user's map scored
beside it (the truth itself scores zero), and bad maps refused in one line."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import host_side_only, run_main

from evaluation.depth import disparity_px, regions, score_depth


def test_disparity_is_zero_on_the_object_plane_and_the_benchmarks_formula():
    d = disparity_px(np.array([3.0, 2.0, np.inf, -1.0]), baseline_m=0.03, focal_px=500.0, z0_m=3.0)
    assert d[0] == 0 and d[1] == pytest.approx(0.03 * 500 * (1 / 2 - 1 / 3)) and np.isnan(d[2:]).all()


def test_badpix_and_mse_on_known_errors():
    truth = np.zeros((10, 10))
    estimate = truth.copy()
    estimate[:5] += 0.05  # half the pixels off by 0.05 px
    estimate[9, 9] = np.nan  # one pixel unknown
    masks = {"all": np.ones((10, 10), bool)}
    r = score_depth(estimate, truth, masks)["all"]
    assert r["badpix_0.01"] == pytest.approx(51.0) and r["badpix_0.03"] == pytest.approx(51.0)
    assert r["badpix_0.07"] == pytest.approx(1.0)  # only the unknown one
    assert r["mse_x100"] == pytest.approx(100 * 50 * 0.05**2 / 99) and r["unknown_percent"] == pytest.approx(1.0)


def test_regions_put_a_depth_step_in_the_discontinuities_and_texture_where_the_image_varies():
    truth = np.zeros((20, 20))
    truth[:, 10:] = 1.0  # a 1 px step between columns 9 and 10
    luma = np.zeros((20, 20))
    luma[:, :5] = np.indices((20, 5)).sum(0) % 2 * 40  # a checker on the left only
    m = regions(truth, luma)
    cols = np.nonzero(m["discontinuities"].any(0))[0]
    assert cols.min() == 7 and cols.max() == 12  # within 2 px of the step's two pixels (9, 10)
    assert not (m["smooth"] & m["discontinuities"]).any() and m["textured"][:, :3].all()
    assert not m["textured"][:, 13:].any()


@pytest.fixture(scope="module")
def depth_run(small_run, module_tmp):
    """camarray depth on the shared small run, with the truth itself given as a user's map."""
    import subprocess

    from conftest import CAMARRAY_CLI

    from camarray.export.source import read_source

    base = module_tmp("depth")
    src = read_source(str(small_run[0]), truth=True)
    mine = base / "truth-as-mine"
    mine.mkdir()
    np.save(mine / "depth_m.npy", src.reference_depth_m()[0])
    out = base / "out"
    p = subprocess.run([*CAMARRAY_CLI, "depth", str(small_run[0]), "--out", str(out), "--method", f"mine={mine}",
                        "--planes", "32", "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    return out, p.stdout


@pytest.mark.slow
def test_the_plane_sweep_finds_depth_and_the_truth_scores_zero(depth_run):
    import json

    out, stdout = depth_run
    scores = json.loads((out / "scores.json").read_text())
    mine, base = scores["methods"]["mine"]["all"], scores["methods"]["planesweep"]["all"]
    assert mine["badpix_0.01"] == 0 and mine["mse_x100"] == pytest.approx(0, abs=1e-12)
    from common.pfm import read_pfm

    depth, estimate = np.load(out / "planesweep" / "depth_m.npy"), read_pfm(str(out / "planesweep" / "disparity.pfm"))
    assert depth.shape == estimate.shape == (240, 320) and np.isfinite(estimate).mean() > 0.95
    sweep = scores["methods"]["planesweep"]
    assert base["badpix_0.07"] < 95 and sweep["smooth"]["mse_x100"] < sweep["discontinuities"]["mse_x100"]
    assert "| mine † | all |" in stdout and "| planesweep | all |" in stdout and (out / "depth.png").exists()
    from common.outputs import file_sha256

    made = scores["provenance"]  # every file traced to the render's seed and config
    assert made["seed"] == 0 and len(made["config_sha256"]) == 64 and made["methods"] == ["mine", "planesweep"]
    assert made["files"]["depth.png"] == file_sha256(str(out / "depth.png")) and len(made["files"]) == 4


@pytest.mark.slow
def test_the_sweep_beats_the_object_plane_prior(depth_run, small_run):
    import json

    from camarray.export.source import read_source
    from evaluation.depth import regions as regions_of

    out, _ = depth_run
    scores = json.loads((out / "scores.json").read_text())
    src = read_source(str(small_run[0]), truth=True)
    true_d = disparity_px(src.reference_depth_m()[0], scores["camera_step_m"], scores["focal_length_px"],
                          scores["object_distance_m"])
    prior = score_depth(np.zeros_like(true_d), true_d, regions_of(true_d, np.zeros_like(true_d)))["all"]
    assert scores["methods"]["planesweep"]["all"]["mse_x100"] < 0.75 * prior["mse_x100"]  # measured 0.53×
    from common.pfm import read_pfm

    estimate = read_pfm(str(out / "planesweep" / "disparity.pfm"))
    known = np.isfinite(true_d)
    sweep_error = np.nanmedian(np.abs(estimate - true_d)[known])
    assert sweep_error < 0.25 * np.median(np.abs(true_d[known])), sweep_error  # the prior's error: |d|


@pytest.mark.slow
def test_the_baseline_runs_with_every_truth_file_deleted(small_run, tmp_path):
    from camarray.apps.common import load_views
    from pipeline.depth.planesweep import SweepConfig, plane_sweep

    host = host_side_only(small_run[0], tmp_path / "host")
    views, cal, _ = load_views(str(host))
    depth, cost = plane_sweep(views, cal, SweepConfig(planes=8))
    assert depth.shape == cost.shape == (240, 320) and np.isfinite(depth).mean() > 0.95


@pytest.mark.slow
def test_a_bad_depth_map_is_one_line(small_run, tmp_path, capfd):
    wrong, empty = tmp_path / "wrong", tmp_path / "empty"
    wrong.mkdir()
    empty.mkdir()
    np.save(wrong / "depth_m.npy", np.ones((10, 10)))
    cases = [(["depth", str(small_run[0]), "--method", f"w={wrong}"], "is 10x10, the reference view is 240x320"),
             (["depth", str(small_run[0]), "--method", f"e={empty}"], "must hold one of depth_m.npy"),
             (["depth", str(small_run[0]), "--method", f"planesweep={wrong}"], "is the baseline's name"),
             (["evaluate", str(small_run[0]), "--depth", f"w={wrong}", "--method", f"m={empty}"], "give one of them")]
    for argv, needle in cases:
        out = tmp_path / "out"
        p = run_main([*argv, *(["--out", str(out)] if argv[0] == "depth" else [])], capfd)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr
        assert not (out / "scores.json").exists()
