"""``camarray bench loader``: what reading one frame costs. One dataset sample of the fan through the 52-camera
array at 640×480 (one frame period, MPEG-2 as the boards stream it) is generated in a temporary directory;
then, each in a fresh Python process, :class:`camarray.dataset.loader.ArrayFrames` reads one camera frame and
:class:`~camarray.dataset.loader.ArrayDataset` reads the whole sample. Reported: the peak resident memory of the
read above the process's before it (the libraries loaded, Linux's peak reset through ``/proc/self/clear_refs``),
against the sample's size on disk and its frames' size decoded. The lazy read must stay far below both."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

from camarray.benchmarks.dataset import du_bytes

__all__ = ["run_loader_benchmark"]

_PROBE = """
import json, sys, time
import av, cv2, numpy  # the libraries a read uses, loaded before the measurement
from camarray.dataset.loader import ArrayDataset, ArrayFrames
from pipeline import streams

def status(key):
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith(key + ":"))

with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # Linux: reset the peak resident set (VmHWM) to the current one
before = status("VmRSS")
t0 = time.perf_counter()
if sys.argv[2] == "frame":
    item = ArrayFrames(sys.argv[1])[0]
    shape = list(item["image"].shape)
else:
    sample = ArrayDataset(sys.argv[1], truth=False)[0]
    shape = [len(sample["frames"]), *sample["frames"][0].shape]
print(json.dumps({"rss_before_bytes": before, "seconds": time.perf_counter() - t0, "shape": shape,
                  "peak_rss_bytes": status("VmHWM")}))
"""


def _config(resolution: tuple[int, int]) -> str:
    w, h = resolution
    return f"""
[dataset]
seed = 1
duration_s = 0.034
cameras_per_task = 26
[render]
spp = 1
gt_spp = 1
[[scene]]
name = "fan"
[[rig]]
preset = "stanford-52"
resolution = [{w}, {h}]
[[sensor]]
preset = "ov8610"
stream = "mpeg2"
"""


def _probe(root: str, what: str) -> dict:
    p = subprocess.run([sys.executable, "-c", _PROBE, root, what], capture_output=True, text=True, check=True)
    r = json.loads(p.stdout)
    r["peak_above_start_bytes"] = r["peak_rss_bytes"] - r["rss_before_bytes"]
    return r


def run_loader_benchmark(resolution: tuple[int, int]) -> dict:
    from camarray.dataset.build import run_dataset  # noqa: PLC0415
    from camarray.dataset.config import load_dataset_config  # noqa: PLC0415

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "loader.toml")
        with open(path, "w") as f:
            f.write(_config(resolution))
        out = os.path.join(tmp, "dataset")
        t0 = time.perf_counter()
        run_dataset(load_dataset_config(path), out, workers=1, progress=False)
        generated_s = time.perf_counter() - t0
        sample = os.path.join(out, "samples", "s0000")
        frame, whole = _probe(out, "frame"), _probe(out, "sample")
        on_disk = du_bytes(sample)
    cameras, frames = whole["shape"][0], whole["shape"][1]
    decoded = cameras * frames * resolution[0] * resolution[1] * 3
    return {"resolution": list(resolution), "cameras": cameras, "frames_per_camera": frames,
            "generate_s": generated_s, "sample_bytes_on_disk": on_disk, "sample_frames_decoded_bytes": decoded,
            "one_frame": frame, "whole_sample": whole, "one_frame_peak_mb": frame["peak_above_start_bytes"] / 1e6,
            "whole_sample_peak_mb": whole["peak_above_start_bytes"] / 1e6, "sample_mb_on_disk": on_disk / 1e6,
            "one_frame_over_sample_on_disk": frame["peak_above_start_bytes"] / on_disk,
            "one_frame_over_whole_sample_read": frame["peak_above_start_bytes"] / whole["peak_above_start_bytes"]}
