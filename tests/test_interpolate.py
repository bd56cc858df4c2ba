"""``camarray interpolate`` end to end on a small rig: the run's files, its scores, the flow against the
truth's correspondences, and the host side run again with every truth file deleted."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import assert_traced

CAMARRAY = [sys.executable, "-m", "camarray.cli"]


def _command(out, *extra):
    return CAMARRAY + ["interpolate", "ball", "--rig", "grid", "--grid", "3x3", "--block", "3x3",
                       "--resolution", "320x240", "--spp", "1", "--gt-spp", "4", "--views", "2", "--video-frames", "2",
                       "--quiet", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def run(module_tmp):
    out = module_tmp("interp") / "ball"
    done = subprocess.run(_command(out), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    return out, done.stdout


@pytest.mark.slow
def test_the_run_writes_its_pictures_videos_and_scores(run):
    out, stdout = run
    import av
    import cv2

    for name in ("scores.md", "scores.json", "run.json"):
        assert (out / name).stat().st_size > 0, name
    comparison = cv2.imread(str(out / "comparison.png"))
    assert comparison is not None and comparison.std() > 10  # a picture of the views, not a blank
    for name in ("time_dilation.mp4", "bullet_time.mp4"):  # two frames each (--video-frames 2), each a picture
        with av.open(str(out / name)) as c:
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        assert len(frames) == 2 and all(f.std() > 5 for f in frames), name
    assert "| flow |" in stdout  # the table is printed
    scores = json.loads((out / "scores.json").read_text())
    m = scores["methods"]
    assert set(m) == {"flow", "blend", "one-camera dissolve", "synchronous dissolve"}
    assert_traced(out, scores, "scores.md", "comparison.png")
    for s in m.values():
        assert np.isfinite([s["ie_dn"], s["nie"], s["flip"], s["ghost_ie_dn"]]).all() and s["covered"] > 0.5
    # every method is scored on the same pixels
    assert len({s["covered"] for s in m.values()}) == 1
    # the ghost IE reaches beyond the subject's pixels, so the subject's ghosts weigh in it
    assert all(s["ghost_ie_dn"] != s["ie_subject_dn"] for s in m.values())
    assert "Ordering on the subject's ghosting by ghost IE" in (out / "scores.md").read_text()
    # the flow finds the subject's correspondences: its error is well below that of not warping at all
    assert m["flow"]["endpoint_error_subject_px"] < 0.5 * m["blend"]["endpoint_error_subject_px"]
    assert m["flow"]["ie_subject_dn"] < m["blend"]["ie_subject_dn"]
    # and below the dissolves of one camera's frames (SIG05 fig. 10), on all pixels and on the subject's ghosting
    for dissolve in ("one-camera dissolve", "synchronous dissolve"):
        assert m["flow"]["ie_dn"] < m[dissolve]["ie_dn"] and m["flow"]["ghost_ie_dn"] < m[dissolve]["ghost_ie_dn"]
    # every camera frame of the tiled capture carries its truth: depth, ids and motion vectors
    manifest = json.loads((out / "tiled" / "manifest.json").read_text())
    assert all(os.path.exists(out / "tiled" / f["truth_path"]) for f in manifest["frames"])


@pytest.mark.slow
def test_the_host_interpolates_with_every_truth_file_deleted(run, tmp_path):
    from camarray.apps.viewinterp.run import load_host_views

    out, _ = run
    view = tuple(json.loads((out / "scores.json").read_text())["per_view"][0]["view"])
    images, views = load_host_views(str(out), "tiled")
    before = views.interpolate(images, view, "flow").image
    bare = tmp_path / "bare"
    shutil.copytree(out, bare)
    for root, dirs, files in os.walk(bare):
        for d in [d for d in dirs if d in ("ground_truth", "cameras", "truth")]:
            shutil.rmtree(os.path.join(root, d))
        for f in files:
            if f in ("rig.json",) or f.endswith(".exr"):
                os.remove(os.path.join(root, f))
    assert not list(bare.rglob("rig.json")) and not list(bare.rglob("*.exr"))
    images, views = load_host_views(str(bare), "tiled")
    np.testing.assert_array_equal(views.interpolate(images, view, "flow").image, before)


@pytest.mark.slow
def test_a_view_outside_the_samples_hull_is_refused_in_one_line(run):
    out, _ = run
    before = (out / "scores.json").read_bytes()
    done = subprocess.run(_command(out, "--at", "50,0,0.05"), capture_output=True, text=True)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    (line,) = [x for x in done.stderr.splitlines() if "error" in x]  # the progress lines aside
    assert "outside the captured views' convex hull" in line and "--at 50,0,0.05" in line
    assert (out / "scores.json").read_bytes() == before  # nothing rewritten
