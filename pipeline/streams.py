"""What the host receives from a capture: the boards' streams and the host's own record of it.

A host-side capture directory (written by ``camarray capture``, or by a real array's host) holds::

    manifest.json          kind "camarray-sensor-capture", complete, preset, cfa, bits, stream, bitrate_bps,
                           fps, cameras, firing_order, resolution, lens (nominal: focal_length_m, pixel_pitch_m),
                           registers per camera, frames[]: camera, frame, slot, trigger_s (the trigger the
                           host *commanded*), row_time_s, exposure_s, registers, raw, stream;
                           for MPEG-2 also gop (1: I-frame only), mpeg2_es_bitrate_bps and
                           mpeg2_file_bitrate_bps (delivered, per camera), compression_ratio_es and
                           compression_ratio_file (= compression_ratio) against 8-bit raw Bayer,
                           mpeg2_psnr_db_mean/min, and mpeg2_streams per camera (path, frames,
                           picture_types, es_bytes, stuffing_bytes, file_bytes, rates, ratios, PSNR)
    raw/cam_CC/frame_FFFF.png   8-bit Bayer mosaics, lossless
    mpeg2/cam_CC.mpg       each camera's MPEG-2 stream (an MPEG program stream around the elementary stream)

Nothing in it is simulator truth: no jittered trigger, no drawn sensor parameter, no rendered radiance.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from common.errors import SensorError
from common.timing import CameraTiming
from sensors.registers import Registers
from sensors.stream import board_rgb, decode_mpeg2

__all__ = ["SENSOR_MANIFEST_KIND", "HostCapture", "HostFrame", "load_host_capture", "read_streamed_frames",
           "read_streamed_frame"]

SENSOR_MANIFEST_KIND = "camarray-sensor-capture"


@dataclass(frozen=True)
class HostFrame:
    """One streamed frame as the host knows it: camera ``camera``'s frame ``frame``, fired in slot ``slot`` at
    the commanded ``trigger_s`` (s from the capture's start), its rows ``row_time_s`` apart, each exposed for
    ``exposure_s`` (the camera's exposure register)."""

    camera: int
    frame: int
    slot: int
    trigger_s: float
    row_time_s: float
    exposure_s: float

    def mid_exposure_s(self, row: float) -> float:
        """The middle of row ``row``'s exposure (rows from 0 at the top; ``h/2``: the frame's centre), s."""
        return self.trigger_s + self.row_time_s * row + self.exposure_s / 2

    @classmethod
    def from_entry(cls, e: dict) -> HostFrame:
        return cls(int(e["camera"]), int(e["frame"]), int(e["slot"]), float(e["trigger_s"]),
                   float(e["row_time_s"]), float(e["exposure_s"]))


@dataclass(frozen=True)
class HostCapture:
    """A host-side capture's manifest, with the timing every reconstruction needs."""

    directory: str
    manifest: dict

    @property
    def fps(self) -> float:
        """The commanded per-camera frame rate s, frames/s."""
        return float(self.manifest["fps"])

    @property
    def n_cameras(self) -> int:
        return int(self.manifest["cameras"])

    @property
    def resolution(self) -> tuple[int, int]:
        w, h = self.manifest["resolution"]
        return int(w), int(h)

    @property
    def row_time_s(self) -> float:
        """The sensor's row time at this resolution (rows binned below 480), s."""
        return float(self.manifest["frames"][0]["row_time_s"])

    @cached_property
    def frames(self) -> tuple[HostFrame, ...]:
        """Every streamed frame's host record, in the manifest's order (commanded trigger order)."""
        return tuple(HostFrame.from_entry(e) for e in self.manifest["frames"])

    def frame(self, camera: int, frame: int) -> HostFrame:
        """Camera ``camera``'s frame ``frame``, or a :class:`SensorError` when the capture has none."""
        for f in self.frames:
            if f.camera == camera and f.frame == frame:
                return f
        raise SensorError(f"{self.directory} has no frame {frame} of camera {camera}")

    @property
    def n_frames(self) -> int:
        """Frames streamed, all cameras together."""
        return len(self.manifest["frames"])

    @property
    def frames_per_camera(self) -> int:
        """Frames per camera (the most any camera streamed)."""
        return 1 + max(int(e["frame"]) for e in self.manifest["frames"])

    @cached_property
    def camera_timing(self) -> dict[int, CameraTiming]:
        """Each camera's exposure and trigger phase as the host commanded them (its registers), by index."""
        written = {int(k): Registers().updated(r) for k, r in self.manifest["registers"].items()}
        return {k: CameraTiming(r.exposure_s, r.phase_s) for k, r in written.items()}

    @property
    def exposure_s(self) -> float:
        """The one exposure every camera of the capture used, s; a :class:`SensorError` when they differ (read
        :attr:`camera_timing` then)."""
        exposures = {t.exposure_s for t in self.camera_timing.values()}
        if len(exposures) != 1:
            raise SensorError(f"{self.directory}: the cameras have {len(exposures)} different exposures; read "
                              "each camera's from camera_timing")
        return exposures.pop()

    @property
    def focal_length_px(self) -> float:
        """The lens's nominal focal length in pixels of this resolution (datasheet values, not a camera's own)."""
        lens = self.manifest["lens"]
        return float(lens["focal_length_m"]) / float(lens["pixel_pitch_m"])


def load_host_capture(directory: str) -> HostCapture:
    """The host-side capture in ``directory``, or a :class:`SensorError` naming the fix."""
    try:
        with open(os.path.join(directory, "manifest.json")) as f:
            m = json.load(f)
    except (OSError, ValueError):
        raise SensorError(f"{directory} has no readable manifest.json; run camarray capture on a render") from None
    if not isinstance(m, dict) or m.get("kind") != SENSOR_MANIFEST_KIND or not m.get("complete"):
        raise SensorError(f"{directory} is not a complete camarray sensor capture; run camarray capture")
    return HostCapture(directory, m)


def read_streamed_frames(capture: HostCapture | str) -> list[tuple[dict, np.ndarray]]:
    """What the host receives: (frame entry, 8-bit RGB) for every frame, in commanded-trigger order —
    decoded from the MPEG-2 streams, or the board's demosaiced raw frames for ``--stream raw``. ``capture``
    is a loaded :class:`HostCapture` or its directory."""
    if isinstance(capture, str):
        capture = load_host_capture(capture)
    decoded: dict[str, list[np.ndarray]] = {}
    out = [(e, _frame_rgb(capture, e, decoded)) for e in capture.manifest["frames"]]
    return sorted(out, key=lambda x: (x[0]["trigger_s"], x[0]["camera"]))


def read_streamed_frame(capture: HostCapture | str, camera: int, frame: int) -> tuple[dict, np.ndarray]:
    """One frame as the host receives it, (entry, 8-bit RGB), reading only what it needs: its raw file, or
    its own camera's MPEG-2 stream; a :class:`SensorError` when the capture has no such frame."""
    if isinstance(capture, str):
        capture = load_host_capture(capture)
    entry = next((e for e in capture.manifest["frames"] if e["camera"] == camera and e["frame"] == frame), None)
    if entry is None:
        raise SensorError(f"{capture.directory} has no frame {frame} of camera {camera}")
    return entry, _frame_rgb(capture, entry, {})


def _frame_rgb(capture: HostCapture, e: dict, decoded: dict[str, list[np.ndarray]]) -> np.ndarray:
    """Frame entry ``e``'s 8-bit RGB; ``decoded`` caches each MPEG-2 stream decoded so far."""
    import cv2  # noqa: PLC0415

    sensor_dir, m = capture.directory, capture.manifest
    if m["stream"] == "mpeg2":
        if e["stream"] not in decoded:
            with open(os.path.join(sensor_dir, e["stream"]), "rb") as fh:
                decoded[e["stream"]] = decode_mpeg2(fh.read())
        earlier = sum(1 for f in m["frames"] if f["camera"] == e["camera"] and f["frame"] < e["frame"])
        return decoded[e["stream"]][earlier]  # its place in its camera's stream
    raw = cv2.imread(os.path.join(sensor_dir, e["raw"]), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise SensorError(f"{sensor_dir}: cannot read {e['raw']}; run camarray capture again")
    return board_rgb(raw, m["cfa"])
