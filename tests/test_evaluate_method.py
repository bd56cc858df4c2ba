"""Your own method, scored: `camarray evaluate RUN --method NAME=DIR` and `score_method` on the suite's shared
small run (tests/conftest.py: fan, 2×3 cameras at 320×240, two frame periods). The naive
frames, copied, score exactly as naive; a worse copy scores worse; every bad input is one line, exit 2, and the
previous scores untouched."""

import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

CAMARRAY = [sys.executable, "-m", "camarray.cli"]
NOT_FROM_FRAMES = ("timing_error_rows_median", "timing_error_rows_max")  #: the geometry's, not the frames'
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(small_run):
    """The shared small run (tests/conftest.py): read-only; each test evaluates into a copy (``fresh``)."""
    return small_run[0]


@pytest.fixture
def fresh(run, tmp_path):
    """A copy of the run, to evaluate into."""
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    return copy


def _evaluate(run_dir, *methods):
    args = [a for name, d in methods for a in ("--method", f"{name}={d}")]
    return subprocess.run([*CAMARRAY, "evaluate", str(run_dir), *args], capture_output=True, text=True)


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, through nested dicts and lists."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _assert_scores_as(scores, name, builtin):
    mine, ref = scores["methods"][name], scores["methods"][builtin]
    assert mine["user_method"]["frames_given"] > 0
    assert set(mine) - {"user_method"} == set(ref)
    for key, value in ref.items():
        if key in NOT_FROM_FRAMES:
            assert mine[key] is None
        else:
            assert _same(mine[key], value), key


def test_a_copy_of_the_naive_frames_scores_exactly_as_naive(run, fresh, tmp_path):
    recon = json.loads((run / "reconstruction.json").read_text())["methods"]
    assert recon["naive"]["dir"] == "frames/naive" and recon["naive"]["float_frames"] == "frames/naive/frames.npy"
    mine = tmp_path / "mine"
    shutil.copytree(run / "frames" / "naive", mine)  # the documented copy: cp -r OUT/frames/naive DIR
    times = json.loads((mine / "times.json").read_text())
    assert times["times_s"] == recon["naive"]["times_s"] and times["frames"] == recon["naive"]["frames"]
    p = _evaluate(fresh, ("mine", mine))
    assert p.returncode == 0, p.stderr[-3000:]
    assert "reusing the run's reconstruction" in p.stderr  # one row added: the built-in methods not rebuilt
    assert "reusing the built-in methods' scores (naive, retimed, retimed_sliced" in p.stderr  # nor scored again
    scores = json.loads((fresh / "scores.json").read_text())
    _assert_scores_as(scores, "mine", "naive")
    assert scores["methods"]["mine"]["user_method"]["dir"] == str(mine)
    # the built-in methods score as they did without a user's method beside them
    before = json.loads((run / "scores.json").read_text())
    assert _same(before["methods"], {k: v for k, v in scores["methods"].items() if k != "mine"})
    table = (fresh / "scores.md").read_text()
    n = before["methods"]["naive"]["frames"]  # the ground-truth frames naive is scored on
    assert f"| mine † | {n} |" in table and "† mine: your method" in table and "mine †" in p.stdout
    assert (fresh / "scores_per_frame.png").exists()


def test_a_stored_reconstruction_is_reused_only_for_the_inputs_it_was_made_from(fresh):
    """``evaluate --method`` reuses the run's reconstruction only while the run record, the calibration and the
    captures' manifests are the ones it was made from, and its files are all there."""
    from camarray.apps.highspeed.run import _stored_reconstruction, read_run_record

    record = read_run_record(str(fresh))
    stored = _stored_reconstruction(str(fresh), record)
    assert stored is not None and set(stored.sequences) >= {"naive", "retimed", "retimed_sliced"}
    assert set(stored.coverage) >= {"naive", "retimed"}
    cal = fresh / "calibration.json"
    cal.write_text(cal.read_text() + " ")  # a calibration changed since
    assert _stored_reconstruction(str(fresh), record) is None
    cal.write_text(cal.read_text()[:-1])
    (fresh / "frames" / "naive" / "coverage.npz").unlink()  # a file gone
    assert _stored_reconstruction(str(fresh), record) is None


def test_worse_frames_score_worse_and_every_format_is_read(run, fresh, tmp_path):
    naive = run / "frames" / "naive"
    frames = np.load(naive / "frames.npy")
    rng = np.random.default_rng(7)
    noisy, shifted, exr, png = (tmp_path / d for d in ("noisy", "shifted", "exr", "png"))
    for d in (noisy, shifted, exr, png):
        d.mkdir()
        shutil.copy(naive / "times.json", d)
    np.save(noisy / "frames.npy", (frames + rng.normal(0, 20, frames.shape)).astype(np.float64))  # float64 too
    # 8 px to the right (at the default 1 Mb/s of 320×240 the streams are soft enough that 4 px cost the centre
    # only 0.49 dB)
    np.save(shifted / "frames.npy", np.roll(frames, 8, axis=2))
    from simulator.exr import write_exr

    for i, frame in enumerate(frames):
        write_exr(str(exr / f"frame_{i:04d}.exr"), frame)
        shutil.copy(naive / f"frame_{i:04d}.png", png)
    p = _evaluate(fresh, ("noisy", noisy), ("shifted", shifted), ("exr", exr), ("png", png),
                  ("sliced", run / "frames" / "retimed_sliced"))
    assert p.returncode == 0, p.stderr[-3000:]
    m = json.loads((fresh / "scores.json").read_text())["methods"]
    for name in ("noisy", "shifted"):
        assert m[name]["frames"] == m["naive"]["frames"] == len(json.loads((run / "scores.json").read_text())[
            "methods"]["naive"]["psnr_center_db_per_frame"])
        for key, by in (("psnr_db", 0.5), ("psnr_center_db", 0.5), ("psnr_dof_db", 0.5), ("ssim", 0.01),
                        ("ssim_center", 0.01)):
            assert m[name][key] < m["naive"][key] - by, (name, key)
    assert m["shifted"]["timing_error_rows_max"] is None
    _assert_scores_as({"methods": m}, "exr", "naive")  # float EXR frames: exactly the same
    # 8-bit PNGs: rounded, and NaN (no camera saw) became 0, so the common field grows: close, not equal
    assert m["png"]["frames"] == m["naive"]["frames"] and abs(m["png"]["psnr_center_db"] - m["naive"]["psnr_center_db"]) < 0.2
    assert m["png"]["user_method"]["source"].endswith("frame_NNNN.png")
    # the sliced frames, on the ground-truth frames naive is scored on (retimed_sliced is scored at all its
    # instants inside the common span)
    assert 0 < m["sliced"]["frames"] <= m["retimed_sliced"]["frames"]


def test_score_method_from_python_writes_nothing(run):
    from camarray.apps.highspeed.run import score_method

    naive = run / "frames" / "naive"
    before = {p: p.read_bytes() for p in (run / "scores.json", run / "scores.md", naive / "frames.npy")}
    times = json.loads((naive / "times.json").read_text())["times_s"]
    scores = score_method(str(run), np.load(naive / "frames.npy"), times, name="api")
    _assert_scores_as(scores, "api", "naive")
    assert scores["methods"]["api"]["user_method"]["source"] == "python"
    assert {p: p.read_bytes() for p in before} == before
    from common.errors import ConfigError

    with pytest.raises(ConfigError, match="frames but"):
        score_method(str(run), np.load(naive / "frames.npy")[:-1], times)
    with pytest.raises(ConfigError, match="built-in"):
        score_method(str(run), np.load(naive / "frames.npy"), times, name="retimed")


def _bad(d, frames, times, naive):
    """Write a bad method directory ``d``; ``frames`` / ``times`` None: leave that file out."""
    d.mkdir()
    if isinstance(frames, np.ndarray):
        np.save(d / "frames.npy", frames)
    elif frames == "garbage":
        (d / "frames.npy").write_text("not an array")
    elif frames == "png-gap":
        shutil.copy(naive / "frame_0000.png", d / "frame_0000.png")
        shutil.copy(naive / "frame_0002.png", d / "frame_0002.png")
    elif frames == "png-garbage":
        (d / "frame_0000.png").write_text("not a picture")
    if isinstance(times, str):
        (d / "times.json").write_text(times)
    elif times is not None:
        (d / "times.json").write_text(json.dumps({"times_s": times}))
    return d


# id: (frames, times, a fragment the one error line must contain); frames/times: f the naive frames, t their
# instants (callables of them), or what to write instead
BAD_DIRS = {
    "wrong-size": (lambda f: f[:, :60], lambda t: t, "this run's frames are (T, 240, 320, 3)"),
    "wrong-shape": (lambda f: f[..., 0], lambda t: t, "has shape"),
    "wrong-dtype": (lambda f: np.nan_to_num(f).astype(np.uint8), lambda t: t, "floating point"),
    "count-not-instants": (lambda f: f[:-1], lambda t: t, "{n_less} frames but {n} instants"),
    "instants-in-ms": (lambda f: f, lambda t: [x * 1e3 for x in t], "outside the capture"),
    "instants-negative": (lambda f: f, lambda t: [x - 0.1 for x in t], "outside the capture"),
    "instants-not-increasing": (lambda f: f, lambda t: t[::-1], "strictly increasing"),
    "instants-not-numbers": (lambda f: f, lambda t: ["a"] * len(t), "list of numbers"),
    "infinite-values": (lambda f: np.where(np.isnan(f), np.inf, f).astype(np.float32), lambda t: t, "infinite"),
    "no-times": (lambda f: f, lambda t: None, "times.json is missing"),
    "unreadable-times": (lambda f: f, lambda t: "{not json", "times.json is unreadable"),
    "unreadable-frames": (lambda f: "garbage", lambda t: t, "not a readable NumPy array"),
    "no-frames": (lambda f: None, lambda t: t, "holds no frames"),
    "png-missing-one": (lambda f: "png-gap", lambda t: t[:3], "frame_0001.png is missing"),
    "unreadable-png": (lambda f: "png-garbage", lambda t: t[:1], "unreadable as PNG"),
    "no-instant-near-the-truth": (lambda f: f[:1], lambda t: [0.075], "within half a frame time"),
    # near a ground-truth instant, but not one that is scored: known once the built-ins are reconstructed
    "not-in-the-scored-span": (lambda f: f[:1], lambda t: [0.0005], "ground-truth instants scored"),
}
BAD_ARGS = {  # id: (--method argument, fragment); {dir} a good method directory, {tmp} the test's directory
    "not-an-identifier": ("1st={dir}", "plain identifier"),
    "dashes": ("my-method={dir}", "plain identifier"),
    "built-in-name": ("naive={dir}", "built-in method"),
    "built-in-sliced": ("retimed_sliced={dir}", "built-in method"),
    "no-equals": ("{dir}", "NAME=DIR"),
    "dir-missing": ("mine={tmp}/nowhere", "does not exist"),
    "dir-a-file": ("mine={dir}/times.json", "is not a directory"),
}


def _assert_refused(p, fragment, run_dir, before, after_work=False):
    """Exit 2, one line ``camarray: error: …`` with ``fragment`` (after the progress lines, ``after_work``),
    no traceback, the files ``before`` as they were."""
    lines = p.stderr.strip().splitlines()
    if after_work:
        assert all(line.startswith("camarray evaluate: ") for line in lines[:-1]), p.stderr[-2000:]
        lines = lines[-1:]
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("camarray: error:"), p.stderr[-2000:]
    assert fragment in lines[0], lines[0]
    assert "Traceback" not in p.stderr
    assert {f: (run_dir / f).read_bytes() for f in before} == before  # the previous scores, untouched


@pytest.mark.parametrize("case", sorted(BAD_DIRS))
def test_bad_method_directories_are_refused(case, run, fresh, tmp_path):
    naive = run / "frames" / "naive"
    frames, times, fragment = BAD_DIRS[case]
    f, t = np.load(naive / "frames.npy"), json.loads((naive / "times.json").read_text())["times_s"]
    d = _bad(tmp_path / case, frames(f), times(t), naive)
    before = {f: (fresh / f).read_bytes() for f in ("scores.json", "scores.md")}
    fragment = fragment.format(n=len(t), n_less=len(t) - 1)  # the naive frames' count, where the message has it
    _assert_refused(_evaluate(fresh, ("mine", d)), fragment, fresh, before, after_work=case == "not-in-the-scored-span")


@pytest.mark.parametrize("case", sorted(BAD_ARGS))
def test_bad_method_arguments_are_refused(case, run, tmp_path):
    arg, fragment = BAD_ARGS[case]
    before = {f: (run / f).read_bytes() for f in ("scores.json", "scores.md")}
    arg = arg.format(dir=run / "frames" / "naive", tmp=tmp_path)
    p = subprocess.run([*CAMARRAY, "evaluate", str(run), "--method", arg], capture_output=True, text=True)
    _assert_refused(p, fragment, run, before)


def test_a_name_given_twice_is_refused(run):
    before = {f: (run / f).read_bytes() for f in ("scores.json", "scores.md")}
    d = run / "frames" / "naive"
    _assert_refused(_evaluate(run, ("mine", d), ("mine", d)), "given twice", run, before)
