"""Capture directories and the command line: manifest, determinism, bad input, interruption."""

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import tiny_config

from camarray.cli import main
from simulator.capture import render_capture
from simulator.exr import read_exr

CAMARRAY = [sys.executable, "-m", "camarray.cli"]
TINY = ["--rig", "grid", "--grid", "2x2", "--resolution", "32x24", "--spp", "1", "--gt-spp", "1",
        "--duration", "0.0013", "--quiet"]


def digest(path):
    out = {}
    for root, _, files in os.walk(path):
        for f in sorted(files):
            p = os.path.join(root, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, path)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def test_capture_directory_and_manifest(tmp_path):
    out = tmp_path / "cap"
    m = render_capture(tiny_config(), str(out), progress=False)
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk["complete"] is True and on_disk["seed"] == 0
    assert on_disk["config"]["rig"]["grid_rows"] == 2 and "mitsuba" in on_disk["versions"]
    assert len(on_disk["frames"]) == len(m["frames"]) == 4  # 4 cameras, one frame period
    assert len(on_disk["ground_truth"]) == 4  # h = 4·30 = 120 fps over 1/30 s
    for f in on_disk["frames"]:
        rgb, _, header = read_exr(str(out / f["path"]))
        assert rgb.shape == (36, 48, 3) and np.isfinite(rgb).all()
        assert header["trigger_s"] == f["trigger_s"] and header["row_time_s"] == f["row_time_s"]
        assert {"camera", "frame", "trigger_s", "row_time_s", "exposure_s", "path"} <= f.keys()
    g = on_disk["ground_truth"][1]
    rgb, extra, header = read_exr(str(out / g["path"]))
    assert g["time_s"] == pytest.approx(1 / (4 * 30)) and g["exposure_s"] == pytest.approx(1 / 120)
    assert extra["Z"].dtype == np.float32 and extra["id"].dtype == np.uint32
    assert set(np.unique(extra["id"])) <= {0, 1, 2, 3}


def test_same_seed_bit_identical_other_seed_differs(tmp_path):
    """Same config + seed ⇒ identical files, from separate processes (as a user runs them)."""
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for d, seed in ((a, 5), (b, 5), (c, 6)):
        p = subprocess.run([*CAMARRAY, "render", "--out", str(d), *TINY, "--seed", str(seed)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
    assert digest(a) == digest(b)
    da, dc = digest(a), digest(c)
    assert da.keys() == dc.keys() and da["cameras/cam_00/frame_0000.exr"] != dc["cameras/cam_00/frame_0000.exr"]


def test_interrupted_render_is_marked_incomplete(tmp_path, monkeypatch):
    import simulator.capture as capture

    calls = []
    real = capture.write_exr

    def failing_write(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(capture, "write_exr", failing_write)
    out = tmp_path / "cap"
    with pytest.raises(KeyboardInterrupt):
        render_capture(tiny_config(), str(out), progress=False)
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] is False and m["frames"] == [] and m["ground_truth"] == []


def test_rerender_into_earlier_capture(tmp_path):
    """Rendering again into a finished capture of the same config is allowed and gives the same files."""
    out = tmp_path / "cap"
    assert main(["render", "--out", str(out), *TINY]) == 0
    first = digest(out)
    assert main(["render", "--out", str(out), *TINY]) == 0
    assert digest(out) == first
    assert json.loads((out / "manifest.json").read_text())["complete"] is True


@pytest.mark.parametrize("args,message", [
    (["bogus"], "unknown scene"),
    (["--rig", "nope"], "unknown rig preset"),
    (["--resolution", "0x10"], "resolution"),
    (["--resolution", "abc"], "resolution"),
    (["--duration", "0"], "duration"),
    (["--duration", "-1"], "duration"),
    (["--exposure", "0.0003"], "multiple of 205"),
    (["--exposure", "0.041"], "frame period"),
    (["--order", "spiral"], "firing order"),
    (["--set", "no_such_key=1"], "no_such_key"),
])
def test_bad_input_one_line_exit_2(tmp_path, args, message):
    out = tmp_path / "cap"
    p = subprocess.run([*CAMARRAY, "render", "--out", str(out), *TINY, *args], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("camarray: error:") and message in lines[0], p.stderr
    assert "Traceback" not in p.stderr
    assert not (out / "manifest.json").exists()


def test_out_that_is_not_a_capture(tmp_path):
    (tmp_path / "precious.txt").write_text("keep me")
    p = subprocess.run([*CAMARRAY, "render", "--out", str(tmp_path), *TINY], capture_output=True, text=True)
    assert p.returncode == 2 and "not a camarray capture" in p.stderr
    assert (tmp_path / "precious.txt").read_text() == "keep me" and not (tmp_path / "manifest.json").exists()


def test_help():
    p = subprocess.run([*CAMARRAY, "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "render" in p.stdout and "demo" in p.stdout


@pytest.fixture(scope="module")
def rendered(module_tmp):
    out = module_tmp("render") / "cap"
    assert main(["render", "--out", str(out), *TINY, "--duration", "0.07"]) == 0
    return out


def run_cli(*args):
    return subprocess.run([*CAMARRAY, *args], capture_output=True, text=True)


def test_sensor_capture_raw_and_mpeg2(rendered):
    from camarray.cameras.sensor_pass import RAW_KEPT, sensor_dir_name

    p = run_cli("capture", str(rendered), "--quiet")
    assert p.returncode == 0, p.stderr
    raw_dir = rendered / sensor_dir_name("ov8610", "raw", 4_000_000, 0)
    m = json.loads((raw_dir / "manifest.json").read_text())
    assert m["complete"] and m["seed"] == 0 and m["cfa"] == "BGGR" and len(m["registers"]) == 4
    render = json.loads((rendered / "manifest.json").read_text())
    assert len(m["frames"]) == len(render["frames"])
    import cv2
    for f in m["frames"]:
        raw = cv2.imread(str(raw_dir / f["raw"]), cv2.IMREAD_UNCHANGED)
        assert raw.shape == (24, 32) and raw.dtype == np.uint8
        assert f["registers"]["exposure"] == 3  # 615 µs = 3 × 205 µs, read from the rendered frame
    # the default rate scales with the pixels: 4 Mb/s × (32·24)/(640·480) = 10 kb/s, and it is recorded
    p = run_cli("capture", str(rendered), "--stream", "mpeg2", "--quiet")
    assert p.returncode == 0 and "MPEG-2 at 0.01 Mb/s" in p.stdout, p.stderr
    scaled = json.loads((rendered / sensor_dir_name("ov8610", "mpeg2", 10_000, 0) / "manifest.json").read_text())
    assert scaled["complete"] and scaled["bitrate_bps"] == 10_000
    # the paper's 4 Mb/s constant rate is more than 32×24 frames can carry: a one-line error naming the fix
    p = run_cli("capture", str(rendered), "--stream", "mpeg2", "--bitrate", "4000000", "--quiet")
    assert p.returncode == 2 and "--bitrate" in p.stderr and "Traceback" not in p.stderr, p.stderr
    failed = json.loads((rendered / sensor_dir_name("ov8610", "mpeg2", 4_000_000, 0) / "manifest.json").read_text())
    assert not failed["complete"]  # never a half-written output that looks complete
    p = run_cli("capture", str(rendered), "--stream", "mpeg2", "--bitrate", "500000", "--quiet")
    assert p.returncode == 0 and "compression" in p.stdout, p.stderr
    m2 = json.loads((rendered / sensor_dir_name("ov8610", "mpeg2", 500_000, 0) / "manifest.json").read_text())
    assert m2["compression_ratio"] > 0 and all("stream" in f for f in m2["frames"])
    assert sum("raw" in f for f in m2["frames"]) <= RAW_KEPT * 4
    # the delivered rate, elementary stream apart from the program stream around it, per camera and in all
    assert "elementary stream" in p.stdout and "GOP 12" in p.stdout
    assert m2["gop"] == 12 and m2["compression_ratio"] == m2["compression_ratio_file"] < m2["compression_ratio_es"]
    assert abs(m2["mpeg2_es_bitrate_bps"] / 500_000 - 1) < 0.05 < m2["mpeg2_file_bitrate_bps"] / 500_000 - 1
    streams = m2["mpeg2_streams"]
    assert sorted(streams) == ["0", "1", "2", "3"]
    for k, st in streams.items():
        assert st["path"] == f"mpeg2/cam_{int(k):02d}.mpg" and st["es_bytes"] < st["file_bytes"]
        assert st["file_bytes"] == (rendered / sensor_dir_name("ov8610", "mpeg2", 500_000, 0) / st["path"]).stat().st_size
        assert st["picture_types"].startswith("IP") and abs(st["es_bitrate_bps"] / 500_000 - 1) < 0.05


def test_sensor_capture_intra_only(rendered):
    """--intra-only (SIG05 §3.1: "I-frame only video"): I-frames only, in a directory of its own; the
    default GOP's directory keeps its name."""
    from camarray.cameras.sensor_pass import sensor_dir_name
    from pipeline.streams import read_streamed_frames

    assert sensor_dir_name("ov8610", "mpeg2", 500_000, 0) == "sensor-ov8610-mpeg2-500kbps-s0"
    p = run_cli("capture", str(rendered), "--stream", "mpeg2", "--bitrate", "500000", "--intra-only", "--quiet")
    assert p.returncode == 0 and "I-frame only" in p.stdout, p.stderr
    d = rendered / sensor_dir_name("ov8610", "mpeg2", 500_000, 0, gop=1)
    assert d.name == "sensor-ov8610-mpeg2-500kbps-intra-s0"
    m = json.loads((d / "manifest.json").read_text())
    assert m["gop"] == 1 and all(set(st["picture_types"]) == {"I"} for st in m["mpeg2_streams"].values())
    assert len(read_streamed_frames(str(d))) == len(m["frames"])
    first = digest(d)
    assert run_cli("capture", str(rendered), "--stream", "mpeg2", "--bitrate", "500000", "--intra-only",
                   "--quiet").returncode == 0
    assert digest(d) == first  # the same frames, the same bytes
    p = run_cli("capture", str(rendered), "--stream", "mpeg2", "--bitrate", "500000", "--gop", "2", "--quiet")
    assert p.returncode == 0, p.stderr
    m2 = json.loads((rendered / "sensor-ov8610-mpeg2-500kbps-gop2-s0" / "manifest.json").read_text())
    assert m2["gop"] == 2 and all(st["picture_types"] == "IPIPIP"[:st["frames"]]
                                  for st in m2["mpeg2_streams"].values())
    assert "IPI" in {st["picture_types"] for st in m2["mpeg2_streams"].values()}


def test_sensor_capture_deterministic_and_alongside(rendered):
    from camarray.cameras.sensor_pass import sensor_dir_name

    d = rendered / sensor_dir_name("ov8610", "raw", 4_000_000, 3)
    assert run_cli("capture", str(rendered), "--seed", "3", "--quiet").returncode == 0
    first = digest(d)
    assert run_cli("capture", str(rendered), "--seed", "3", "--quiet").returncode == 0
    assert digest(d) == first
    assert run_cli("capture", str(rendered), "--seed", "3", "--sensor", "ideal", "--quiet").returncode == 0
    assert digest(d) == first  # another preset writes alongside
    assert (rendered / sensor_dir_name("ideal", "raw", 4_000_000, 3)).is_dir()


def test_render_with_capture(tmp_path):
    out = tmp_path / "cap"
    p = run_cli("render", "--out", str(out), *TINY, "--capture", "--sensor", "ideal")
    assert p.returncode == 0, p.stderr
    host = json.loads((out / "sensor-ideal-raw-s0" / "manifest.json").read_text())
    render = json.loads((out / "manifest.json").read_text())
    assert host["complete"] is True and host["preset"] == "ideal" and len(host["frames"]) == len(render["frames"])
    import cv2

    for e in host["frames"]:  # every camera frame is there as a Bayer mosaic of the scene, not a blank
        raw = cv2.imread(str(out / "sensor-ideal-raw-s0" / e["raw"]), cv2.IMREAD_UNCHANGED)
        assert raw.shape == (24, 32) and raw.std() > 1.0, e["raw"]


@pytest.mark.parametrize("case,message", [
    ("not-a-capture", "not a camarray capture"),
    ("incomplete", "incomplete"),
    ("preset", "unknown sensor preset"),
    ("register", "outside 0..63"),
    ("exposure", "does not match the rendered exposure"),
    ("exposure_s", "multiple of 205"),
    ("stream", "unknown stream"),
])
def test_sensor_capture_bad_input(rendered, tmp_path, case, message):
    import shutil

    target, extra = str(rendered), []
    if case == "not-a-capture":
        target = str(tmp_path)
    elif case == "incomplete":
        broken = tmp_path / "broken"
        shutil.copytree(rendered, broken)
        m = json.loads((broken / "manifest.json").read_text())
        m["complete"] = False
        (broken / "manifest.json").write_text(json.dumps(m))
        target = str(broken)
    elif case == "preset":
        extra = ["--sensor", "ov9999"]
    elif case in ("register", "exposure", "exposure_s"):
        regs = {"register": {"0": {"gain": [99, 8, 8]}}, "exposure": {"1": {"exposure": 5}},
                "exposure_s": {"2": {"exposure_s": 3e-4}}}[case]
        (tmp_path / "regs.json").write_text(json.dumps(regs))
        extra = ["--registers", str(tmp_path / "regs.json")]
    elif case == "stream":
        extra = ["--stream", "h264"]
    p = run_cli("capture", target, "--quiet", *extra)
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1 and message in lines[0], p.stderr
