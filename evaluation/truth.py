"""Reading the truth: the one module that opens what only the simulator knows.

A render capture holds the true rig (``rig.json``), the rendered radiance (``cameras/``), the ground truth
(``ground_truth/``: the reference view with a global shutter, depth and object ids) and the true timing (its
``manifest.json``); a sensor pass keeps each camera's drawn parameters in ``truth/<pass>/sensors.json``.
Everything in ``evaluation/`` reads them through here; nothing in ``pipeline/`` does.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from common.errors import CaptureError
from common.jsonio import read_json
from simulator.capture import load_render
from simulator.config import CaptureConfig, capture_config_from_dict
from simulator.exr import read_exr
from simulator.rig import Rig

__all__ = ["GroundTruth", "load_rig", "load_config", "load_ground_truth", "reference_depth", "camera_radiance",
           "load_sensor_truth"]


@dataclass(frozen=True)
class GroundTruth:
    """A capture's ground-truth frames: ``rgb`` (J, H, W, 3) mean radiance, ``depth_m`` (J, H, W), ``ids``
    (J, H, W) object ids, ``times_s`` (J,) the middle of each frame's exposure; ``manifest`` the render's."""

    rgb: np.ndarray
    depth_m: np.ndarray
    ids: np.ndarray
    times_s: np.ndarray
    manifest: dict


def load_rig(capture_dir: str) -> Rig:
    """The true rig of a render capture."""
    return load_render(capture_dir)[1]


def load_config(capture_dir: str) -> CaptureConfig:
    """The config a capture was rendered with."""
    return capture_config_from_dict(load_render(capture_dir)[0]["config"])


def load_ground_truth(capture_dir: str) -> GroundTruth:
    """Every ground-truth frame of a render capture, in time order."""
    manifest, _ = load_render(capture_dir)
    if not manifest["ground_truth"]:
        raise CaptureError(f"capture {capture_dir} has no ground truth (a calibration target or a "
                           "retimed capture is rendered without it); score a capture made by camarray render")
    frames = [read_exr(os.path.join(capture_dir, g["path"])) for g in manifest["ground_truth"]]
    times = _truth_times(manifest)
    return GroundTruth(np.stack([f[0] for f in frames]), np.stack([f[1]["Z"] for f in frames]),
                       np.stack([f[1]["id"] for f in frames]), times, manifest)


def reference_depth(capture_dir: str, time_s: float) -> tuple[np.ndarray, float] | None:
    """The reference view's ground-truth z-depth (H, W), m, at the ground-truth instant nearest ``time_s``,
    and that instant, s; None when the capture was rendered without ground truth."""
    manifest, _ = load_render(capture_dir)
    if not manifest["ground_truth"]:
        return None
    times = _truth_times(manifest)
    i = int(np.argmin(np.abs(times - time_s)))  # that frame only is read
    return read_exr(os.path.join(capture_dir, manifest["ground_truth"][i]["path"]))[1]["Z"], float(times[i])


def _truth_times(manifest: dict) -> np.ndarray:
    """The middle of each ground-truth frame's exposure, s."""
    return np.array([g["time_s"] + g["exposure_s"] / 2 for g in manifest["ground_truth"]])


def camera_radiance(capture_dir: str, camera: int, frame: int = 0) -> np.ndarray:
    """(H, W, 3) the light that reached one camera in one frame (the mean radiance over each row's exposure)."""
    manifest, _ = load_render(capture_dir)
    entry = next(f for f in manifest["frames"] if f["camera"] == camera and f["frame"] == frame)
    return read_exr(os.path.join(capture_dir, entry["path"]))[0]


def load_sensor_truth(capture_dir: str, sensor_pass: str) -> dict:
    """The drawn sensor parameters of one sensor pass over a capture (``truth/<pass>/sensors.json``)."""
    path = os.path.join(capture_dir, "truth", sensor_pass, "sensors.json")
    return read_json(path, CaptureError, f"{path} is missing; run camarray capture on {capture_dir} again")
