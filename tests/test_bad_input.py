"""Bad input, as a new user would type it: one line on stderr, ``camarray: error: …``, exit status 2, no
traceback, and nothing left behind: no new ``manifest.json``, no output directory.

Every case fails during validation, before anything is rendered; the few that need a capture share one
trivial render (one camera, 8×6 px, one frame).
"""

import json
import os
import subprocess
import sys

import pytest
from conftest import run_main

CAMARRAY = [sys.executable, "-m", "camarray.cli"]
OUT = "{tmp}/out"  # where an output would go: it must not end up looking like a capture

# id: (arguments, a fragment the one error line must contain). {tmp} is the test's own directory, {capture}
# a complete trivial render, {file} a plain file, {run} a directory whose run.json says it is a run.
CASES = {
    # outputs that cannot be written: refused before any work starts
    "render-out-in-proc": (["render", "fan", "--out", "/proc/x"], "cannot be written"),
    "run-out-under-a-file": (["run", "fan", "--out", "/etc/passwd/x"], "is a file, not a directory"),
    "render-out-under-a-file": (["render", "fan", "--out", "{file}/x"], "is a file, not a directory"),
    "reconstruct-out-in-proc": (["reconstruct", "{run}", "--out", "/proc/r"], "cannot be written"),
    "demo-out-in-proc": (["demo", "--out", "/proc/x"], "cannot be written"),
    # too large for memory: refused by the estimate, before anything is allocated
    "render-100000x100000": (["render", "fan", "--resolution", "100000x100000", "--out", OUT], "--resolution"),
    "render-spp-1e9": (["render", "fan", "--spp", "1000000000", "--out", OUT], "--spp"),
    "render-duration-1e9": (["render", "fan", "--duration", "1e9", "--out", OUT], "shorter --duration"),
    "render-light-reuse-without-reuse": (["render", "fan", "--no-static-reuse", "--static-light-reuse", "--out", OUT],
                                         "needs static-pixel reuse"),
    # the rig
    "cameras-1000-on-stanford-52": (["render", "fan", "--cameras", "1000", "--out", OUT], "more than the 52"),
    "cameras-0": (["render", "fan", "--cameras", "0", "--out", OUT], "--cameras 0"),
    "cameras-not-a-number": (["render", "fan", "--cameras", "many", "--out", OUT], "--cameras"),
    "unknown-rig": (["render", "fan", "--rig", "stanford-99", "--out", OUT], "unknown rig preset"),
    "grid-0x3": (["render", "fan", "--rig", "grid", "--grid", "0x3", "--out", OUT], "does not fit"),
    "grid-13x12": (["render", "fan", "--rig", "grid", "--grid", "13x12", "--out", OUT], "does not fit"),
    "grid-abc": (["render", "fan", "--rig", "grid", "--grid", "abc", "--out", OUT], "must look like"),
    "grid-without-rig-grid": (["render", "fan", "--grid", "4x4", "--out", OUT], "add --rig grid"),
    "resolution-0x0": (["render", "fan", "--resolution", "0x0", "--out", OUT], "positive"),
    "resolution-abc": (["render", "fan", "--resolution", "abc", "--out", OUT], "WIDTHxHEIGHT"),
    "distance-nan": (["render", "fan", "--distance", "nan", "--out", OUT], "distance"),
    # view interpolation
    "sap-frame-past-the-capture": (["sap", "foliage", "--duration", "0.1", "--frame", "3", "--out", OUT],
                                   "has frames 0..2"),
    "interpolate-fan": (["interpolate", "fan", "--out", OUT], "choose ball or top"),
    "interpolate-block-9x13": (["interpolate", "ball", "--block", "9x13", "--out", OUT], "does not fit"),
    "interpolate-block-abc": (["interpolate", "ball", "--block", "abc", "--out", OUT], "must look like ROWSxCOLS"),
    "interpolate-block-1x3": (["interpolate", "ball", "--block", "1x3", "--out", OUT], "at least 2x2"),
    "interpolate-short": (["interpolate", "ball", "--duration", "0.05", "--out", OUT], "three frame periods"),
    "interpolate-stanford-52": (["interpolate", "ball", "--rig", "stanford-52", "--out", OUT], "grid rig preset"),
    "interpolate-at-abc": (["interpolate", "ball", "--at", "1,2", "--out", OUT], "must look like X,Y,T"),
    "interpolate-set-unknown": (["interpolate", "top", "--set", "wobble=1", "--out", OUT], "unknown parameter"),
    "motion-to-without-truth": (["render", "ball", "--motion-to", "0.01", "--out", OUT], "add --camera-truth"),
    # scene, timing, rendering
    "unknown-scene": (["render", "windmill", "--out", OUT], "unknown scene"),
    "unknown-order": (["render", "fan", "--order", "spiral", "--out", OUT], "unknown firing order"),
    "unknown-shutter": (["render", "fan", "--shutter", "leaf", "--out", OUT], "unknown shutter"),
    "unknown-integrator": (["render", "fan", "--integrator", "bdpt", "--out", OUT], "--integrator"),
    "duration-negative": (["render", "fan", "--duration", "-1", "--out", OUT], "--duration"),
    "duration-zero": (["render", "fan", "--duration", "0", "--out", OUT], "--duration"),
    "duration-nan": (["render", "fan", "--duration", "nan", "--out", OUT], "--duration"),
    "spp-0": (["render", "fan", "--spp", "0", "--out", OUT], "--spp 0"),
    "gt-spp-0": (["render", "fan", "--gt-spp", "0", "--out", OUT], "--gt-spp 0"),
    "exposure-not-a-multiple": (["render", "fan", "--exposure", "0.001", "--out", OUT], "multiple of 205"),
    "exposure-nan": (["render", "fan", "--exposure", "nan", "--out", OUT], "exposure"),
    "exposure-inf": (["render", "fan", "--exposure", "inf", "--out", OUT], "exposure"),
    "set-unknown-key": (["render", "fan", "--set", "nonsense=1", "--out", OUT], "unknown parameter"),
    "set-wrong-type": (["render", "fan", "--set", "rev_per_s=abc", "--out", OUT], "must be a number"),
    "set-wrong-length": (["render", "fan", "--set", "blade_rgb=[1,2]", "--out", OUT], "list of 3 numbers"),
    "set-no-value": (["render", "fan", "--set", "rev_per_s", "--out", OUT], "KEY=VALUE"),
    "set-no-key": (["render", "fan", "--set", "=1", "--out", OUT], "KEY=VALUE"),
    "gt-times-outside": (["render", "fan", "--gt-times", "1", "--out", OUT], "outside the capture"),
    "seed-negative": (["render", "fan", "--seed", "-1", "--out", OUT], "--seed"),
    # the sensor pass after a render: checked before the render starts
    "render-capture-unknown-sensor": (["render", "fan", "--capture", "--sensor", "ov9999", "--out", OUT],
                                      "unknown sensor preset"),
    "render-capture-unknown-stream": (["render", "fan", "--capture", "--stream", "h264", "--out", OUT],
                                      "unknown stream"),
    "render-capture-bitrate-0": (["render", "fan", "--capture", "--bitrate", "0", "--out", OUT], "--bitrate"),
    "render-capture-gop-0": (["render", "fan", "--capture", "--stream", "mpeg2", "--gop", "0", "--out", OUT],
                             "--gop 0"),
    "render-capture-intra-only-raw": (["render", "fan", "--capture", "--intra-only", "--out", OUT],
                                      "add --stream mpeg2"),
    "render-capture-1x1": (["render", "white", "--capture", "--rig", "grid", "--grid", "1x1", "--resolution",
                            "1x1", "--out", OUT], "2x2 Bayer tile"),
    # camarray capture
    "capture-nonexistent": (["capture", "/nonexistent"], "is not a directory"),
    "capture-a-file": (["capture", "{file}"], "is a file"),
    "capture-not-a-capture": (["capture", "{tmp}"], "not a camarray capture"),
    "capture-unknown-sensor": (["capture", "{capture}", "--sensor", "ov9999"], "unknown sensor preset"),
    "capture-seed-negative": (["capture", "{capture}", "--seed", "-1"], "sensor seed -1"),
    "capture-gop-and-intra-only": (["capture", "{capture}", "--stream", "mpeg2", "--gop", "3", "--intra-only"],
                                   "not allowed with"),
    "capture-registers-missing": (["capture", "{capture}", "--registers", "{tmp}/none.json"], "cannot be read"),
    "capture-registers-not-json": (["capture", "{capture}", "--registers", "{file}"], "not valid JSON"),
    "capture-registers-a-list": (["capture", "{capture}", "--registers", "{tmp}/list.json"], "JSON object"),
    "capture-registers-entry-a-number": (["capture", "{capture}", "--registers", "{tmp}/entry.json"],
                                         "malformed"),
    "capture-registers-gain-a-number": (["capture", "{capture}", "--registers", "{tmp}/gain.json"], "malformed"),
    # the host's chain
    "reconstruct-nonexistent": (["reconstruct", "/nonexistent", "--out", OUT], "not a camarray run"),
    "evaluate-not-a-run": (["evaluate", "{tmp}"], "not a camarray run"),
    "calibrate-a-file": (["calibrate", "/etc/passwd"], "is a file, not a directory"),
    "calibrate-unknown-sensor": (["calibrate", OUT, "--sensor", "ov9999"], "unknown sensor preset"),
    "calibrate-sensor-seed-negative": (["calibrate", OUT, "--sensor-seed", "-1"], "sensor seed -1"),
    "run-unknown-sensor": (["run", "fan", "--sensor", "ov9999", "--out", OUT], "unknown sensor preset"),
    "run-unknown-stream": (["run", "fan", "--stream", "h264", "--out", OUT], "unknown stream"),
    "run-gop-0": (["run", "fan", "--gop", "0", "--out", OUT], "--gop 0"),
    "run-overlap-1": (["run", "fan", "--overlap", "1", "--out", OUT], "at least 2"),
    "run-overlap-negative": (["run", "fan", "--overlap", "-1", "--out", OUT], "at least 2"),
    "run-overlap-too-long": (["run", "fan", "--overlap", "60", "--out", OUT], "use --overlap 51 or less"),
    # sensor ptc
    "ptc-size-0x0": (["sensor", "ptc", "--size", "0x0", "--out", OUT], "positive"),
    "ptc-size-3x3": (["sensor", "ptc", "--size", "3x3", "--out", OUT], "even sides"),
    "ptc-size-2x2": (["sensor", "ptc", "--size", "2x2", "--out", OUT], "even sides"),
    "ptc-size-odd-width": (["sensor", "ptc", "--size", "65x64", "--out", OUT], "even sides"),
    "ptc-size-larger-than-the-sensor": (["sensor", "ptc", "--size", "100000x100000", "--out", OUT], "640"),
    "ptc-camera-5000": (["sensor", "ptc", "--camera", "5000", "--out", OUT], "not a camera of the array"),
    "ptc-camera-negative": (["sensor", "ptc", "--camera", "-1", "--out", OUT], "--camera -1"),
    "ptc-seed-negative": (["sensor", "ptc", "--seed", "-1", "--out", OUT], "--seed -1"),
    "ptc-unknown-sensor": (["sensor", "ptc", "--sensor", "ov9999", "--out", OUT], "unknown sensor preset"),
    # planning and benchmarks
    "bench-resolution-0x0": (["bench", "render", "--resolution", "0x0"], "--resolution"),
    "bench-unknown": (["bench", "everything"], "invalid choice"),
    "dof-baseline-negative": (["dof", "--baseline-m", "-1"], "--baseline-m"),
    "dof-adjacent-step-0": (["dof", "--adjacent-step-m", "0"], "--adjacent-step-m"),
    "dof-tolerance-nan": (["dof", "--tolerance-px", "nan"], "--tolerance-px"),
    "budget-cameras-0": (["budget", "--cameras", "0"], "--cameras"),
    "budget-fps-nan": (["budget", "--fps", "nan"], "--fps"),
    # the command line itself
    "no-command": ([], "required"),
    "unknown-command": (["paint"], "invalid choice"),
    "render-without-out": (["render", "fan"], "--out"),
}


#: run as real processes (``python -m camarray.cli``): an option error, an unwritable output, a command that
#: reads a capture, an unknown preset and a sensor check; every other case runs in-process through
#: :func:`camarray.cli.main`, the function ``python -m camarray.cli`` calls
SUBPROCESS_CASES = ("no-command", "render-out-in-proc", "capture-unknown-sensor", "unknown-rig", "ptc-size-3x3")


@pytest.fixture(scope="module")
def tiny_capture(module_tmp):
    """A complete, trivial render: one camera, 8×6 px, one frame."""
    out = module_tmp("tiny") / "cap"
    p = subprocess.run([*CAMARRAY, "render", "white", "--rig", "grid", "--grid", "1x1", "--resolution", "8x6",
                        "--spp", "1", "--gt-spp", "1", "--duration", "0.001", "--quiet", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return out


def _manifests(*roots) -> set[str]:
    return {os.path.join(d, f) for root in roots for d, _, files in os.walk(root) for f in files
            if f == "manifest.json"}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_exit_2(case, tmp_path, request, capfd):
    args, fragment = CASES[case]
    places = {"tmp": str(tmp_path), "file": str(tmp_path / "notes.txt"), "run": str(tmp_path / "run")}
    (tmp_path / "notes.txt").write_text("not a capture\n")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "run.json").write_text(json.dumps({"kind": "camarray-run"}))
    (tmp_path / "list.json").write_text("[1, 2, 3]")
    (tmp_path / "entry.json").write_text(json.dumps({"0": 5}))
    (tmp_path / "gain.json").write_text(json.dumps({"0": {"gain": 5}}))
    roots = [tmp_path]
    if any("{capture}" in a for a in args):
        places["capture"] = str(request.getfixturevalue("tiny_capture"))
        roots.append(places["capture"])
    before = _manifests(*roots)

    argv = [a.format(**places) for a in args]
    if case in SUBPROCESS_CASES:  # a few as a user runs them: a real process, its exit status and its stderr
        p = subprocess.run([*CAMARRAY, *argv], capture_output=True, text=True, timeout=60)
    else:  # the rest in-process, through the same entry point (no interpreter start-up per case)
        p = run_main(argv, capfd)
    assert p.returncode == 2, (p.returncode, p.stderr[-3000:])
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("camarray: error: ") and lines[0].strip() != "camarray: error:", \
        p.stderr
    assert fragment in lines[0], lines[0]
    assert _manifests(*roots) == before, "a refused command left something that looks like a capture"
    assert not (tmp_path / "out").exists(), "a refused command left its output directory behind"
    if "capture" in places:  # no sensor pass directory beside the render either
        assert not [d for d in os.listdir(places["capture"]) if d.startswith(("sensor-", "truth"))]


def test_a_reader_that_goes_away_is_no_error():
    """``camarray budget | head -1``: the pipe closes before the output is written; no traceback."""
    with subprocess.Popen([*CAMARRAY, "budget"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as p:
        p.stdout.close()
        stderr = p.stderr.read()
        assert p.wait(timeout=60) in (0, 1) and "Traceback" not in stderr, stderr


def test_a_reconstruction_that_would_not_fit_in_memory_stops_before_it_starts(monkeypatch):
    """A 640×480 run with overlapped exposures needs ≈ 9 GB to reconstruct (the deconvolution: the
    other methods stream); with less available it stops with
    one line naming the need and the fix, instead of being killed minutes later."""
    from camarray.apps.highspeed import run as highspeed_run
    from common.errors import ConfigError
    from pipeline.streams import HostCapture

    def capture(exposure_s):  # a host manifest's timing: the frames and the exposure registers it wrote
        frames = [{"row_time_s": 51.25e-6, "exposure_s": exposure_s}] * 104
        registers = {str(k): {"gain": [8, 8, 8], "offset": [16, 16, 16], "exposure": round(exposure_s / 205e-6),
                              "phase_s": 0.0} for k in range(52)}
        return HostCapture("x", {"fps": 30.0, "cameras": 52, "resolution": [640, 480], "frames": frames,
                                 "registers": registers})

    captures = {"naive": capture(205e-6), "retimed": capture(205e-6), "lowlight-k1": capture(615e-6),
                "lowlight-k4": capture(2665e-6)}
    monkeypatch.setattr(highspeed_run, "available_memory_bytes", lambda: 64 * 2**30)
    highspeed_run.check_reconstruction_fits(captures)  # fits in 64 GiB
    monkeypatch.setattr(highspeed_run, "available_memory_bytes", lambda: 2 * 2**30)
    with pytest.raises(ConfigError, match=r"needs about 4\.\d GB .* 2\.1 GB is available; free memory or run at a "
                                          r"lower resolution"):
        highspeed_run.check_reconstruction_fits(captures)
    del captures["lowlight-k1"]  # nothing to deconvolve: no deconvolution memory to check
    highspeed_run.check_reconstruction_fits(captures)


def test_a_run_whose_reconstruction_would_not_fit_stops_before_rendering(monkeypatch):
    from camarray.apps.highspeed import run as highspeed_run
    from common.errors import ConfigError
    from simulator.config import CaptureConfig, RigConfig

    base = CaptureConfig(scene="fan", rig=RigConfig(resolution=(640, 480)), duration_s=2 / 30)
    monkeypatch.setattr(highspeed_run, "available_memory_bytes", lambda: 2 * 2**30)
    with pytest.raises(ConfigError, match=r"needs about 4\.\d GB .*; nothing has been rendered yet"):
        highspeed_run.check_overlap(base, 4)
    highspeed_run.check_overlap(base, 0)  # no overlapped exposures: nothing to deconvolve
