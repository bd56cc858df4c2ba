"""What an export reads: a capture or a run's cameras — their geometry, one frame of images, each frame's timing
— host-side by default (the calibration, the streamed frames), or the rig's truth with ``truth=True``.

Host side: :func:`pipeline.calibration.poses.host_cameras` (the lens's nominal focal length, the calibrated
homographies and plane + parallax positions; world = the reference camera's frame) and the calibrated,
colour-corrected streamed frames. Truth: the rendered rig (world = the rig frame: x right, y down, z forward)
and the rendered radiance, read through :mod:`evaluation.truth`. Ground-truth depth (the reference view's) is
truth either way, and marked as such wherever it is written.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from camarray.apps.common import host_capture_dir, load_views
from camarray.apps.common import provenance as common_provenance
from camarray.apps.pictures import to_srgb8
from common.errors import ConfigError, SensorError
from evaluation.truth import camera_radiance, load_rig, reference_depth
from pipeline.calibration.poses import PinholeCamera, host_cameras
from pipeline.streams import HostCapture, HostFrame, load_host_capture

__all__ = ["ExportSource", "read_source", "provenance"]


@dataclass
class ExportSource:
    """One frame of every exported camera: geometry, 8-bit RGB image, timing; and where it came from."""

    directory: str  #: what was exported (a capture or a run)
    render_dir: str  #: its render capture (truth, config)
    truth: bool  #: True: the rig's true cameras and the rendered radiance; False: the host's
    frame: int
    resolution: tuple[int, int]
    reference: int
    cameras: dict[int, PinholeCamera]
    images: dict[int, np.ndarray]  #: (H, W, 3) uint8 RGB
    timing: dict[int, HostFrame]  #: each camera's frame as the host commanded it
    homographies: dict[int, np.ndarray]  #: camera → reference pixels for the object plane (calibrated, or true)
    object_distance_m: float  #: the object plane's distance, m
    pixel_pitch_m: float  #: the sensor's pixel pitch at this resolution (the datasheet's), m

    @property
    def world(self) -> str:
        return ("the rig frame (x right, y down, z forward; m)" if self.truth else
                f"camera {self.reference}'s frame (the reference; x right, y down, z along its axis; m)")

    def reference_depth_m(self) -> tuple[np.ndarray, float] | None:
        """The reference view's ground-truth z-depth (H, W), m, nearest the reference camera's frame (mid
        exposure of its centre row), and that instant, s; None when the capture has no ground truth."""
        return reference_depth(self.render_dir, self.timing[self.reference].mid_exposure_s(self.resolution[1] / 2))


def _host_capture(directory: str, capture: str | None) -> tuple[str, HostCapture]:
    """The render directory and host-side capture of ``directory`` (a run: its naive capture; ``capture``: the
    sub-directory to use when it holds several)."""
    host = load_host_capture(host_capture_dir(directory, capture))
    return os.path.dirname(host.directory), host


def read_source(directory: str, truth: bool = False, frame: int = 0, capture: str | None = None) -> ExportSource:
    """Frame ``frame`` of every camera of the capture, run or dataset sample ``directory`` (``capture``: which
    host-side capture, when it holds several); host-side unless ``truth``.
    One-line errors (:class:`ConfigError` / :class:`SensorError`) name what is missing and how to make it."""
    if not os.path.isdir(directory):
        raise ConfigError(f"{directory} is not a directory; export a capture (camarray capture) or a run "
                          "(camarray run)")
    cal_path = os.path.join(directory, "calibration.json")
    if not truth and not os.path.exists(cal_path):
        raise SensorError(f"{directory} has no calibration.json: a host-side export needs the calibrated cameras; "
                          f"run camarray calibrate {directory}, or export the rig's true cameras with --truth")
    render_dir, host = _host_capture(directory, capture)
    timing = {f.camera: f for f in host.frames if f.frame == frame}
    if not timing:
        raise ConfigError(f"the capture has no frame {frame}; use --frame 0 … {host.frames_per_camera - 1}")
    w, h = host.resolution
    pitch = float(host.manifest["lens"]["pixel_pitch_m"])
    if truth:
        rig = load_rig(render_dir)
        cameras = {c.index: PinholeCamera(c.index, c.K, c.R, c.center_m, c.optics.radial_k1) for c in rig.cameras
                   if c.index in timing}
        _check_reference(rig.reference, cameras, frame, directory)
        images = {k: to_srgb8(camera_radiance(render_dir, k, frame)) for k in cameras}
        return ExportSource(directory, render_dir, True, frame, (w, h), rig.reference, cameras, images,
                            {k: timing[k] for k in cameras}, {k: rig.homography_to_reference(k) for k in cameras},
                            rig.config.object_distance_m, pitch)
    views, cal, _ = load_views(directory, frame, capture)
    cameras = {k: c for k, c in host_cameras(cal, host.focal_length_px, (w, h)).items() if k in views}
    _check_reference(cal.reference, cameras, frame, directory)
    images = {k: np.clip(np.round(views[k]), 0, 255).astype(np.uint8) for k in cameras}
    return ExportSource(directory, render_dir, False, frame, (w, h), cal.reference, cameras, images,
                        {k: timing[k] for k in cameras}, {k: cal.homographies[k] for k in cameras},
                        float(cal.object_distance_m), pitch)


def _check_reference(reference: int, cameras: dict, frame: int, directory: str) -> None:
    if reference not in cameras:
        raise ConfigError(f"the reference camera {reference} has no frame {frame} in {directory} (a --duration too "
                          "short for every camera to fire?); export another --frame, or a capture of a frame period")


def provenance(src: ExportSource, fmt: str, out: str, files: list[str]) -> dict:
    """``export.json``: what made every file of the export (:func:`camarray.apps.common.provenance`) — the
    format, the directory, host side or truth, the world frame, the frame."""
    return {"kind": "camarray-export", **common_provenance(
        src.render_dir, out, files, format=fmt, source=os.path.abspath(src.directory),
        cameras_from="truth: the rig's true cameras" if src.truth else "host: the calibration",
        images_from="truth: the rendered radiance (sRGB)" if src.truth else "host: the streamed frames, calibrated colour",
        depth_from="truth: the reference view's ground truth", world=src.world, frame=src.frame)}
