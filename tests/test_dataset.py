"""camarray dataset: samples of scene × rig × sensor × variation on Dask, resumable after SIGKILL with the same
bytes as an uninterrupted run; the ArrayDataset loader; one-line refusals of bad configs and schedulers."""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import dataset_cli, run_main, tree_bytes

from camarray.dataset.config import load_dataset_config
from common.errors import ConfigError, SensorError

CONFIG = """
[dataset]
seed = 7
duration_s = 0.034
cameras_per_task = 2

[render]
spp = 1

[[scene]]
name = "fan"
[[scene]]
name = "balloon"

[[rig]]
preset = "stanford-52"
cameras = 4
resolution = [32, 24]

[[sensor]]
preset = "ov8610"
stream = "raw"
"""


def _write(tmp_path, text: str, name: str = "ds.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_samples_are_every_combination_with_seeds_drawn_from_the_root_and_their_content(tmp_path):
    text = CONFIG.replace("[[sensor]]", '[[rig]]\npreset = "grid"\ngrid = [2, 2]\nresolution = [32, 24]\n\n[[sensor]]')
    spec = load_dataset_config(_write(tmp_path, text + '\n[vary]\n"render.spp" = [1, 2]\n'))
    assert len(spec.samples) == 2 * 2 * 2
    assert [s.id for s in spec.samples] == [f"s{k:04d}" for k in range(8)]
    assert {(s.describe["scene"], s.describe["rig"], s.config.render.spp) for s in spec.samples} == {
        (sc, rig, spp) for sc in ("fan", "balloon") for rig in ("stanford-52", "grid-2x2") for spp in (1, 2)}
    assert len({s.seed for s in spec.samples}) == 8
    fewer = load_dataset_config(_write(tmp_path, text.replace('[[scene]]\nname = "balloon"\n', "")
                                       + '\n[vary]\n"render.spp" = [1, 2]\n', "fewer.toml"))
    by_content = {(s.describe["scene"], s.describe["rig"], s.config.render.spp): s.seed for s in spec.samples}
    assert all(by_content[(s.describe["scene"], s.describe["rig"], s.config.render.spp)] == s.seed
               for s in fewer.samples)  # dropping a scene leaves the others' seeds alone


@pytest.mark.parametrize("text, needle", [
    ("[dataset\nseed = 1\n", "is not valid TOML"),
    (CONFIG + "\n[vary]\nspp = [1]\n", "[vary] key 'spp'"),
    (CONFIG.replace("cameras = 4", "camras = 4"), "[[rig]]: unknown key 'camras'"),
    (CONFIG.replace('name = "balloon"', 'name = "baloon"'), "unknown scene 'baloon'"),
    (CONFIG.replace('stream = "raw"', 'stream = "mp4"'), "unknown stream 'mp4'"),
    (CONFIG + "\n[pipeline]\nrefocuss = true\n", "[pipeline] (its stages): unknown key 'refocuss'"),
    (CONFIG + "\n[pipeline]\nrefocus = [2.0, -1.0]\n", "refocus is true or a list of focal depths > 0 m"),
    (CONFIG + "\n[pipeline]\ninterpolate = [[0.5, 0.5]]\n", "a list of views [x, y, t]"),
    (CONFIG + "\n[pipeline]\nsap = 1\n", "[pipeline] sap = 1: give true or false"),
    (CONFIG.replace('name = "fan"', 'name = "fan"\nrigs = ["grid-2x2"]'), "no [[rig]] is labelled 'grid-2x2'"),
])
def test_a_bad_config_is_refused_in_one_line_before_anything_is_written(tmp_path, capfd, text, needle):
    out = tmp_path / "out"
    proc = run_main(["dataset", _write(tmp_path, text), "--out", str(out), "--quiet"], capfd)  # in-process
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("camarray: error:") and needle in lines[0], proc.stderr
    assert not out.exists()
    with pytest.raises(ConfigError):
        load_dataset_config(_write(tmp_path, text, "again.toml"))


def test_a_scheduler_that_does_not_answer_is_refused_in_one_line(tmp_path):
    out = tmp_path / "out"
    proc = dataset_cli(_write(tmp_path, CONFIG), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9",
                    "--scheduler-timeout", "1")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler tcp://127.0.0.1:9 did not answer within 1 s" in lines[0], proc.stderr
    assert not out.exists()


@pytest.fixture(scope="module")
def whole(module_tmp):
    """The dataset of CONFIG, generated undisturbed."""
    tmp = module_tmp("whole")
    out = str(tmp / "whole")
    done = dataset_cli(_write(tmp, CONFIG), "--out", out, "--workers", "2")
    assert done.returncode == 0, done.stderr
    return out


def _processes() -> dict[int, tuple[int, str]]:
    """Every process: pid → (parent pid, command line)."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            out[int(entry)] = (ppid, cmd)
    return out


@pytest.mark.slow
def test_a_killed_dask_worker_is_replaced_and_the_dataset_matches(tmp_path, whole):
    """SIGKILL one Dask worker while it runs a task: the task runs again on another worker (Dask's
    allowed-failures), its orphaned render dies with it (PR_SET_PDEATHSIG), and the dataset completes with the
    undisturbed run's bytes."""
    config, out = _write(tmp_path, CONFIG), str(tmp_path / "out")
    proc = subprocess.Popen([sys.executable, "-m", "camarray.cli", "dataset", config, "--out", out, "--workers", "2",
                             "--quiet"], start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline, task = time.monotonic() + 300, None
    while time.monotonic() < deadline and proc.poll() is None and task is None:
        task = next((pid for pid, (_, cmd) in _processes().items() if "camarray.dataset.task part" in cmd), None)
        time.sleep(0.05)
    assert task is not None, "no task was seen running"
    worker = _processes()[task][0]
    os.kill(worker, signal.SIGKILL)  # the worker, mid-task
    gone = time.monotonic() + 2
    while time.monotonic() < gone and task in _processes():
        time.sleep(0.02)
    assert task not in _processes(), "the killed worker's task process went on rendering"
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    a, b = tree_bytes(whole), tree_bytes(out)
    assert sorted(a) == sorted(b) and [k for k in a if a[k] != b[k]] == []


@pytest.mark.slow
def test_a_task_that_always_fails_is_named_after_its_retries_and_the_other_samples_complete(tmp_path, whole):
    """A part that can never be written (a file where its directory must go): its task fails, runs twice more
    (Dask's retries), and the dataset ends in one line naming the sample; the other sample is complete, with
    the undisturbed run's bytes."""
    from camarray.dataset.build import TASK_RETRIES, _index, sample_dir
    from common.jsonio import write_json
    from simulator.parts import part_dir, plan_parts, start

    config, out = _write(tmp_path, CONFIG), str(tmp_path / "out")
    spec = load_dataset_config(config)
    os.makedirs(out)
    write_json(os.path.join(out, "dataset.json"), _index(spec, set()))  # a dataset begun: nothing done yet
    bad = spec.samples[1]
    capture = os.path.join(sample_dir(out, bad), "capture")
    parts = plan_parts(bad.config, spec.cameras_per_task, spec.frames_per_task)
    start(capture, bad.config, parts)
    with open(part_dir(capture, bad.config, parts[0]), "w") as f:  # where the part's directory must go
        f.write("not a directory\n")
    proc = dataset_cli(config, "--out", out, "--workers", "2")
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert f"1 of 2 samples failed after {1 + TASK_RETRIES} tries" in lines[0] and bad.id in lines[0], lines[0]
    good = os.path.relpath(sample_dir(out, spec.samples[0]), out)
    a, b = tree_bytes(os.path.join(whole, good)), tree_bytes(os.path.join(out, good))
    assert sorted(a) == sorted(b) and [k for k in a if a[k] != b[k]] == []
    with open(os.path.join(out, "dataset.json")) as f:
        index = json.load(f)
    assert index["complete"] is False and [s["complete"] for s in index["samples"]] == [True, False]


@pytest.mark.slow
def test_a_killed_dataset_resumes_to_the_same_bytes_and_the_loader_reads_it(tmp_path, whole):
    config = _write(tmp_path, CONFIG)
    killed = str(tmp_path / "killed")

    proc = subprocess.Popen([sys.executable, "-m", "camarray.cli", "dataset", config, "--out", killed,
                             "--workers", "2", "--quiet"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    parts = [os.path.join(killed, "samples", s, "capture", ".parts") for s in ("s0000", "s0001")]
    while time.monotonic() < deadline and proc.poll() is None:
        if any(os.path.isdir(p) and any(not e.count(".partial") for e in os.listdir(p)) for p in parts):
            break  # a part is finished: kill it now, in the middle
        time.sleep(0.05)
    assert proc.poll() is None, "the dataset finished before it could be killed: give it more work"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {}  # the files of every part finished before the kill: their inodes, to see them kept
    for p in parts:
        for key in (os.listdir(p) if os.path.isdir(p) else []):
            part = os.path.join(p, key)
            if ".partial" in key or not os.path.exists(os.path.join(part, "manifest.json")):
                continue
            for d, _, names in os.walk(part):
                for n in names:
                    if n.endswith(".exr"):
                        rel = os.path.relpath(os.path.join(d, n), part)
                        finished[os.path.join(os.path.dirname(p), rel)] = os.stat(os.path.join(d, n)).st_ino
    assert finished, "no part had finished when the dataset was killed"
    with open(os.path.join(killed, "dataset.json")) as f:
        assert json.load(f)["complete"] is False  # nothing half-written claims to be complete

    again = dataset_cli(config, "--out", killed, "--workers", "2")
    assert again.returncode == 0, again.stderr
    a, b = tree_bytes(whole), tree_bytes(killed)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k] != b[k]] == []
    # the resume skipped the finished parts: their files are the very ones written before the kill (same
    # inodes, linked into the capture), not a re-render that happens to match
    assert {path: os.stat(path).st_ino for path in finished} == finished
    rerun = dataset_cli(config, "--out", killed)  # complete: nothing to do
    assert rerun.returncode == 0 and "2 were already complete" in rerun.stdout

    from camarray.dataset.loader import ArrayDataset

    ds = ArrayDataset(whole)
    assert len(ds) == 2 and ds.incomplete == []
    s = ds[1]
    assert s["scene"] == "balloon" and s["rig"] == "stanford-52"
    assert sorted(s["frames"]) == [0, 1, 2, 3]
    frames, timing = s["frames"][0], s["timing"][0]
    assert frames.dtype == np.uint8 and frames.shape[1:] == (24, 32, 3)
    assert timing["row_start_s"].shape == (len(frames), 24)
    np.testing.assert_allclose(np.diff(timing["row_start_s"], axis=1), timing["row_time_s"][:, None] * np.ones((1, 23)))
    assert s["calibration"]["K"].shape == (4, 3, 3)
    truth = s["truth"]
    assert truth["depth_m"].shape[1:] == (24, 32) and truth["rgb"].shape[-1] == 3
    assert set(np.unique(truth["ids"])) <= {int(k) for k in truth["object_ids"]}
    assert "balloon" in truth["object_ids"].values()


@pytest.mark.slow
def test_samples_are_reconstructed_and_scored_where_the_config_asks(tmp_path):
    config = _write(tmp_path, """
[dataset]
seed = 3
duration_s = 0.0667
cameras_per_task = 4
[render]
spp = 1
[[scene]]
name = "fan"
[[rig]]
preset = "grid"
grid = [2, 2]
resolution = [320, 240]
[[sensor]]
preset = "ov8610"
stream = "raw"
[vary]
"timing.trigger" = ["staggered", "synchronous"]
[pipeline]
highspeed = true
depth = true
""")
    out = tmp_path / "out"
    proc = dataset_cli(config, "--out", str(out), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    staggered = json.loads((out / "samples" / "s0000" / "sample.json").read_text())
    synchronous = json.loads((out / "samples" / "s0001" / "sample.json").read_text())
    scores = staggered["scores"]
    assert set(scores) == {"naive", "retimed", "retimed_sliced", "depth planesweep"}
    for sample in (staggered, synchronous):  # the depth stage scores both, the way camarray depth does
        depth = sample["scores"]["depth planesweep"]
        assert depth["pixels"] == 320 * 240 and 0 <= depth["badpix_0.07"] <= depth["badpix_0.01"] <= 100
        assert np.isfinite(depth["mse_x100"]) and sample["stages"]["depth"]["dir"] == "depth"
    sweep = json.loads((out / "samples" / "s0001" / "depth" / "scores.json").read_text())
    assert sweep["methods"]["planesweep"]["all"] == synchronous["scores"]["depth planesweep"]
    scores = {k: v for k, v in scores.items() if not k.startswith("depth ")}
    # retiming the triggers from the calibration brings the rows' timing error under the naive interleave's
    assert scores["retimed"]["timing_error_rows_max"] < scores["naive"]["timing_error_rows_max"]
    assert scores["retimed_sliced"]["timing_error_rows_max"] < scores["retimed"]["timing_error_rows_max"]
    assert all(np.isfinite(m["psnr_db"]) for m in scores.values())
    assert (out / "samples" / "s0000" / "run" / "scores.json").exists()
    assert set(synchronous["scores"]) == {"depth planesweep"}
    assert "staggered" in synchronous["stages"]["highspeed"]["note"]
    from camarray.report.page import write_report

    page = pathlib.Path(write_report(str(out), str(tmp_path / "report.html"))).read_text()
    assert "depth planesweep" in page and "badpix" in page.lower()


def test_a_scene_is_rendered_through_the_rigs_it_names_only(tmp_path):
    text = CONFIG.replace('name = "balloon"', 'name = "balloon"\nrigs = ["grid-2x2"]').replace(
        "[[sensor]]", '[[rig]]\npreset = "grid"\ngrid = [2, 2]\nresolution = [32, 24]\n\n[[sensor]]')
    spec = load_dataset_config(_write(tmp_path, text))
    assert [(s.id, s.describe["scene"], s.describe["rig"]) for s in spec.samples] == [
        ("s0000", "fan", "stanford-52"), ("s0001", "fan", "grid-2x2"), ("s0002", "balloon", "grid-2x2")]
    every = {(s.describe["scene"], s.describe["rig"]): s.seed for s in load_dataset_config(_write(
        tmp_path, text.replace('\nrigs = ["grid-2x2"]', ""), "every.toml")).samples}
    assert all(every[s.describe["scene"], s.describe["rig"]] == s.seed for s in spec.samples)  # seeds by content


def test_a_rig_file_is_a_rig_of_the_dataset_with_its_cameras_phases(tmp_path):
    (tmp_path / "pair.toml").write_text("""
name = "pair"
[[camera]]
position_m = [-0.05, 0.0, 0.0]
[[camera]]
position_m = [0.05, 0.0, 0.0]
phase_s = 0.001
""")
    text = CONFIG.replace("[[sensor]]", '[[rig]]\nfile = "pair.toml"\nresolution = [32, 24]\n\n[[sensor]]')
    spec = load_dataset_config(_write(tmp_path, text))
    pair = [s for s in spec.samples if s.describe["rig"] == "pair.toml"]
    assert len(pair) == 2 and all(s.config.rig.camera_count == 2 for s in pair)
    assert pair[0].config.timing.phase_offsets_s[1] == pytest.approx(0.001)
    missing = text.replace('file = "pair.toml"', 'file = "nowhere.toml"')
    with pytest.raises(ConfigError, match="nowhere.toml"):
        load_dataset_config(_write(tmp_path, missing, "missing.toml"))


def test_frames_are_read_one_at_a_time_and_batch_as_a_dataloader_would(whole, tmp_path):
    """ArrayFrames: every camera frame of the dataset, each equal to what the whole-sample loader gives, read
    alone (the other cameras' files deleted, it still reads); crops; the README's example runs as written."""
    import pickle
    import re
    import shutil

    from camarray.dataset.loader import ArrayDataset, ArrayFrames, batches

    ds, frames = ArrayDataset(whole, truth=False), ArrayFrames(whole)
    assert len(frames) == sum(len(f) for i in range(len(ds)) for f in ds[i]["frames"].values())
    for j in (0, len(frames) - 1):
        item = frames[j]
        sample = ds[item["sample"]]
        assert np.array_equal(item["image"], sample["frames"][item["camera"]][item["frame"]])
        assert np.allclose(item["row_start_s"], sample["timing"][item["camera"]]["row_start_s"][item["frame"]])
        assert item["K"].shape == (3, 3) and np.allclose(item["K"], sample["calibration"]["K"][item["camera"]])
    crop = (slice(4, 12), slice(8, 20))
    cropped = ArrayFrames(whole, crop=crop)[0]
    assert np.array_equal(cropped["image"], frames[0]["image"][crop]) and np.allclose(
        cropped["row_start_s"], frames[0]["row_start_s"][4:12])
    pickle.loads(pickle.dumps(frames))  # DataLoader workers take it
    lonely = tmp_path / "lonely"
    shutil.copytree(whole, lonely)
    first = ArrayFrames(str(lonely))
    capture = first.dataset.host_capture(0)
    for e in capture.manifest["frames"]:  # only camera 0's frame 0 is left
        if (e["camera"], e["frame"]) != (0, 0):
            os.remove(os.path.join(capture.directory, e["raw"]))
    assert np.array_equal(first[0]["image"], frames[0]["image"])
    with pytest.raises(SensorError, match="cannot read"):
        ArrayDataset(str(lonely))[0]  # the whole-sample read needs the files just deleted
    readme = (pathlib.Path(__file__).resolve().parents[1] / "README.md").read_text()
    example = re.search(r"```python\n(from camarray.dataset.loader import ArrayFrames.*?)```", readme, re.S).group(1)
    scope = {}
    exec(example.replace("out/datasets/dataset", whole), scope)
    n = len(frames) % 8 or 8  # the last batch
    assert scope["images"].shape == (n, 24, 32, 3) and scope["row_start_s"].shape == (n, 24)
    assert scope["R"].shape == (n, 3, 3)
    assert sum(len(b["camera"]) for b in batches(frames, 8)) == len(frames)


def test_a_dataset_of_another_config_is_refused_or_with_overwrite_deleted(whole, tmp_path, capfd):
    """--out holding a dataset of another config: one line naming --overwrite; with it, that dataset (and only a
    camarray dataset) is deleted before anything is generated."""
    import shutil

    from conftest import run_main

    from camarray.dataset.build import check_dataset_out

    other = tmp_path / "other"
    shutil.copytree(whole, other)
    changed = _write(tmp_path, CONFIG.replace("seed = 7", "seed = 8"), "changed.toml")
    p = run_main(["dataset", changed, "--out", str(other), "--quiet"], capfd)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and "another config" in lines[0] and "--overwrite" in lines[0]
    assert tree_bytes(other) == tree_bytes(whole)  # refused: nothing touched
    spec = load_dataset_config(changed)
    check_dataset_out(str(other), spec, overwrite=True)
    assert list(other.iterdir()) == []
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="is not a camarray dataset"):
        check_dataset_out(str(stranger), spec, overwrite=True)
    assert (stranger / "notes.txt").read_text() == "mine"


def test_a_dataset_sample_exports_with_its_true_cameras(whole, tmp_path, capfd):
    """camarray export reads a dataset sample too: --truth (a sample has no calibration; host-side is refused in
    one line naming --truth)."""
    from conftest import run_main

    sample, out = os.path.join(whole, "samples", "s0000"), tmp_path / "ns"
    p = run_main(["export", sample, "--format", "nerfstudio", "--truth", "--out", str(out)], capfd)
    assert p.returncode == 0, p.stderr
    frames = json.loads((out / "transforms.json").read_text())["frames"]
    assert sorted(f["camarray"]["camera"] for f in frames) == [0, 1, 2, 3]
    assert all((out / f["file_path"]).exists() for f in frames)
    p = run_main(["export", sample, "--format", "colmap", "--out", str(tmp_path / "c")], capfd)
    assert p.returncode == 2 and "--truth" in p.stderr and len(p.stderr.strip().splitlines()) == 1
