"""Shared fixtures: tiny rigs and captures so that the suite stays fast on 2 cores."""

import fcntl
import os
import pathlib
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

from common.jit import THREADS_ENV
from simulator.config import CaptureConfig, RenderConfig, RigConfig, TimingConfig

# pytest-xdist's workers share the cores: each worker, and every camarray process its tests start, gets its share
# of Dr.Jit threads instead of one per core, so that the thread pools do not spin against each other (measured on
# 2 cores, -n 2, test_refocus.py + test_interpolate.py: 103 s with one thread each, 115–125 s with two).
if os.environ.get("PYTEST_XDIST_WORKER") and not os.environ.get(THREADS_ENV):
    _workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    os.environ[THREADS_ENV] = str(max(1, len(os.sched_getaffinity(0)) // _workers))


def pytest_collection_modifyitems(config, items):
    """Files with a test marked slow (the end-to-end runs) first, each file's tests in their own order: with
    ``--dist loadfile --no-loadscope-reorder`` (make test) the long files start at once, and the many short ones
    fill both workers at the end, instead of one long file running alone after the rest."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)  # stable: file order and test order kept


def tree_bytes(root: str) -> dict[str, bytes]:
    """Every file under ``root`` (relative path → its bytes): to compare two outputs byte for byte."""
    out = {}
    for d, _, names in os.walk(root):
        for n in names:
            with open(os.path.join(d, n), "rb") as f:
                out[os.path.relpath(os.path.join(d, n), root)] = f.read()
    return out


def assert_traced(out: pathlib.Path, record: dict, *files: str) -> None:
    """``record["provenance"]`` (camarray.apps.common.provenance) traces ``files`` (relative to ``out``) to a
    render that is there, with its seed and config hash, each file's SHA-256 that of the file."""
    import hashlib
    import json

    made = record["provenance"]
    render = out / made["render"]
    manifest = json.loads((render / "manifest.json").read_text())
    assert made["seed"] == manifest["seed"] and len(made["config_sha256"]) == 64 and made["camarray_version"]
    for name in files:
        assert made["files"][name] == hashlib.sha256((out / name).read_bytes()).hexdigest(), name


def dataset_cli(*args: str, **kw) -> subprocess.CompletedProcess:
    """``camarray dataset ARGS --quiet`` in its own process (Dask workers, task processes), its output captured."""
    return subprocess.run([sys.executable, "-m", "camarray.cli", "dataset", *args, "--quiet"], capture_output=True,
                          text=True, timeout=900, **kw)


def run_main(argv: list[str], capfd, timeout_s: int = 120) -> subprocess.CompletedProcess:
    """``camarray ARGV`` in this process, through :func:`camarray.cli.main` — what ``python -m camarray.cli``
    runs — with its exit status and its captured stdout and stderr, as :func:`subprocess.run` reports them.
    A command that does not return within ``timeout_s`` (one that should have refused, but started work) fails
    the test instead of hanging it."""
    from camarray.cli import main  # noqa: PLC0415

    def expire(signum, frame):
        raise TimeoutError(f"camarray {' '.join(argv)} ran for more than {timeout_s} s")

    capfd.readouterr()
    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(timeout_s)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's --help and --version exit 0
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    out, err = capfd.readouterr()
    return subprocess.CompletedProcess(["camarray", *argv], code, out, err)


def require_chromium() -> str:
    """Headless Chromium for a browser test. Without it the test is skipped on a developer's machine, but in CI
    (``CI=true``, where scripts/setup.sh installs Debian's chromium) it fails: a browser test never passes by
    not running."""
    from camarray.report.browser import find_chromium  # noqa: PLC0415

    exe = find_chromium()
    if exe is None:
        message = "no chromium: scripts/setup.sh installs Debian's (needs root and apt)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{message}; CI must run the browser tests")
        pytest.skip(message)
    return exe


TRUTH_NAMES = {"rig.json", "sensors.json", "ground_truth", "cameras", "truth", "targets", "scores.json"}


def host_side_only(root: pathlib.Path, into: pathlib.Path) -> pathlib.Path:
    """A copy of ``root`` (a run, a capture, an application's run directory) with everything but the host's
    data deleted: only ``run.json``, every ``calibration.json`` and every capture's streamed frames
    (``sensor-*/``), at their relative paths — no render manifest, no rig, no rendered radiance, no ground
    truth, no sensor truth, no targets, no scores. For the truth firewall's tests."""
    keep = [p for p in (*root.rglob("run.json"), *root.rglob("calibration.json"), *root.rglob("sensor-*"))
            if not {"truth", "targets"} & set(p.relative_to(root).parts[:-1])]
    for path in keep:
        dest = into / path.relative_to(root)
        dest.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if path.is_dir() else shutil.copy)(path, dest)
    assert not {p.name for p in into.rglob("*")} & TRUTH_NAMES
    return into


def tiny_config(**kw) -> CaptureConfig:
    """A 2×2-camera rig at 48×36 px: enough to exercise every code path quickly."""
    rig = kw.pop("rig", RigConfig(preset="grid", grid_rows=2, grid_cols=2, resolution=(48, 36)))
    timing = kw.pop("timing", TimingConfig())
    render = kw.pop("render", RenderConfig(spp=2, gt_spp=2))
    kw.setdefault("duration_s", 1 / 30)  # one frame period: every camera fires once
    return CaptureConfig(rig=rig, timing=timing, render=render, **kw)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="module")
def module_tmp(tmp_path_factory, request):
    """``module_tmp(name)``: a fresh directory for a module's shared fixtures, deleted when the module's last
    test is done unless a test failed, as pyproject's ``tmp_path_retention_policy = "failed"`` does for each
    test's ``tmp_path`` (the rest pytest deletes only when a passing run ends). The suite writes gigabytes in
    all; kept to its end, they fill a small CI disk."""
    made, failed_before = [], request.session.testsfailed

    def make(name: str) -> pathlib.Path:
        made.append(tmp_path_factory.mktemp(name))
        return made[-1]

    yield make
    if request.session.testsfailed == failed_before:
        for d in made:
            shutil.rmtree(d, ignore_errors=True)


# --- built once per test run, shared by every test file and xdist worker ---------------------------------

CAMARRAY_CLI = [sys.executable, "-m", "camarray.cli"]
SMALL_RIG = ["--rig", "grid", "--grid", "2x3", "--resolution", "320x240"]  #: the calibrated small rig: six
#: cameras at 320×240 (calibrated at its own resolution: camarray.apps.calibration.run.MIN_CALIBRATION_WIDTH)


def _shared_root(tmp_path_factory, worker_id: str) -> pathlib.Path:
    """A directory every xdist worker of this test run sees (the base temp's parent under xdist)."""
    base = tmp_path_factory.getbasetemp()
    return base if worker_id == "master" else base.parent


def build_once(root: pathlib.Path, name: str, build) -> pathlib.Path:
    """``root/name``, made by ``build(path)`` by the first worker that asks (the others wait on a file lock);
    a build that fails leaves nothing that looks finished, and the next worker to ask tries again."""
    target, done = root / name, root / f"{name}.built"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(target, ignore_errors=True)
            build(target)
            done.touch()
    return target


def _cli(*args: str) -> subprocess.CompletedProcess:
    p = subprocess.run([*CAMARRAY_CLI, *args], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


@pytest.fixture(scope="session")
def calibrated_rig(tmp_path_factory, worker_id) -> tuple[pathlib.Path, str]:
    """The small rig (2×3 at 320×240), rendered once (the white card, one instant) and calibrated with
    ``camarray calibrate`` — targets, registers, colour and plane + parallax: every test that needs a
    calibration of this rig shares it. Read-only: copy it to change it. (directory, calibrate's stdout)"""
    def build(d: pathlib.Path) -> None:
        _cli("render", "white", *SMALL_RIG, "--spp", "1", "--gt-spp", "1", "--duration", "0.001", "--quiet",
             "--out", str(d))
        (d / "calibrate.stdout").write_text(_cli("calibrate", str(d), "--quiet").stdout)

    d = build_once(_shared_root(tmp_path_factory, worker_id), "calibrated-rig", build)
    return d, (d / "calibrate.stdout").read_text()


def copy_calibration(calibrated: pathlib.Path, into: pathlib.Path) -> None:
    """The shared calibration (``calibration.json`` and its ``targets/``, which scoring reads) into ``into``:
    a run or capture of the same rig there reuses it instead of calibrating again."""
    into.mkdir(parents=True, exist_ok=True)
    shutil.copy(calibrated / "calibration.json", into / "calibration.json")
    shutil.copytree(calibrated / "targets", into / "targets")


@pytest.fixture(scope="session")
def small_run(tmp_path_factory, worker_id, calibrated_rig) -> tuple[pathlib.Path, str]:
    """``camarray run fan`` on the calibrated small rig (row-major firing, 2 spp, two frame periods), once per
    test run. Read-only: copy it to evaluate into it. (run directory, the run's stdout)"""
    def build(d: pathlib.Path) -> None:
        copy_calibration(calibrated_rig[0], d)
        p = _cli("run", "fan", *SMALL_RIG, "--order", "row-major", "--spp", "2", "--out", str(d), "--quiet")
        (d / "run.stdout").write_text(p.stdout)

    d = build_once(_shared_root(tmp_path_factory, worker_id), "small-run", build)
    return d, (d / "run.stdout").read_text()
