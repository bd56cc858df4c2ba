"""docs/examples/dataset-stages.toml as written: every [pipeline] stage but the high-speed chain on the
samples it can run on (its own file, so that pytest-xdist runs it beside the other dataset tests)."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
from conftest import dataset_cli

STAGES_EXAMPLE = pathlib.Path(__file__).parent.parent / "docs" / "examples" / "dataset-stages.toml"


@pytest.mark.slow
def test_the_stages_example_scores_every_stage_where_it_can_run(tmp_path):
    """docs/examples/dataset-stages.toml as written: the foliage, the ball and the vista, each through its own
    rig, with depth, refocus, sap, mosaic and interpolate; each stage scores the samples it can run on and
    says why not on the others; the report has a table per stage."""
    out = tmp_path / "stages"
    proc = dataset_cli(str(STAGES_EXAMPLE), "--out", str(out), "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    samples = {s["scene"]: s for s in (json.loads((out / "samples" / f"s000{k}" / "sample.json").read_text())
                                       for k in range(3))}
    ran = {scene: {name for name, st in s["stages"].items() if "dir" in st} for scene, s in samples.items()}
    assert ran == {"foliage": {"depth", "refocus", "sap"}, "ball": {"depth", "refocus", "interpolate"},
                   "vista": {"mosaic"}}
    assert "foliage scene, not ball" in samples["ball"]["stages"]["sap"]["note"]
    assert "splayed" in samples["vista"]["stages"]["depth"]["note"]
    for scene, s in samples.items():  # each stage's own output, whose methods are the sample's scores
        for name, st in s["stages"].items():
            if "dir" in st:
                assert (out / "samples" / s["id"] / st["dir"] / "scores.json").exists(), (scene, name)
                assert set(st["methods"]) <= set(s["scores"]), (scene, name)
    folia, ball, vista = (samples[k]["scores"] for k in ("foliage", "ball", "vista"))
    # a focal stack is sharpest where the scene is at its depth: on the ball's pixels in focus at 3 m and the
    # wall's at 4.5 m, that picture beats the same pixels in the stack's other pictures (measured 27.4 against
    # 21.7 dB and 22.4 against 20.7). Not asserted on the foliage's wall at 4.5 m, which the leaves in front of
    # it blur into (measured 16.6 against 17.7 dB there)
    for depth in ("3.00 m", "4.50 m"):
        slice_ = ball[f"refocus {depth}"]
        assert slice_["in_focus_fraction"] > 0.01
        assert slice_["psnr_in_focus_db"] > slice_["psnr_same_pixels_elsewhere_db"] + 1.0, slice_
    # one camera sees part of the hidden figures; every pixel of them is reached by some camera's ray
    assert folia["sap single_camera"]["visible_fraction"] < folia["sap plain_sap"]["visible_fraction"]
    # flow warps the rolling ball where blending ghosts it (measured 8.3 against 22.1 DN on the subject)
    assert ball["interpolate flow"]["ie_subject_dn"] < ball["interpolate blend"]["ie_subject_dn"]
    assert vista["mosaic metered"]["log2_error_median_abs_stops"] < 0.1
    assert all(np.isfinite(ball["depth planesweep"][k]) for k in ("badpix_0.07", "mse_x100"))
    text = (out / "scores.md").read_text()  # the same, for people
    assert "## refocus" in text and "| s0001 (ball × grid-2x2) | refocus 3.00 m |" in text and "## Stages not run" in text
    from camarray.report.page import write_report

    page = pathlib.Path(write_report(str(out), str(tmp_path / "report.html"))).read_text()
    for title in ("Scores: depth", "Scores: refocus", "Scores: sap", "Scores: mosaic", "Scores: interpolate",
                  "Stages not run"):
        assert title in page, title
