"""What every application shares, once: its log line, the session preamble (calibrate if missing, load the
calibration, pass a render through the calibrated sensors), the host-side frames of a capture, the ideal
camera that scores are taken in, and the markdown score table.

Each application (``camarray/apps/<name>/``) imports these; none imports another application for them.
"""

from __future__ import annotations

import glob
import json
import os
import sys
from collections.abc import Callable, Sequence

import numpy as np

from camarray.apps.calibration.run import calibrate, missing_cameras
from camarray.cameras.host import ArrayHost
from camarray.cameras.sensor_pass import apply_sensors
from common.errors import ConfigError, SensorError
from common.jsonio import read_json, read_json_object
from common.progress import progress_bar
from evaluation.highspeed.scores import ideal_camera
from evaluation.truth import camera_radiance
from pipeline.calibration.file import Calibration, load_calibration
from pipeline.regions import centre_third
from pipeline.streams import (
    SENSOR_MANIFEST_KIND,
    HostCapture,
    load_host_capture,
    read_streamed_frames,
)
from sensors.stream import DEFAULT_GOP
from simulator.config import CaptureConfig

__all__ = ["logger", "ensure_calibration", "sense", "ideal_colour_map", "host_capture_dir", "load_frames", "load_views",
           "provenance",
           "markdown_table"]


def logger(command: str) -> Callable[[str], None]:
    """A progress line writer for ``camarray <command>``: ``camarray <command>: …`` on stderr."""
    def log(msg: str) -> None:
        print(f"camarray {command}: {msg}", file=sys.stderr)

    return log


def ensure_calibration(cal_dir: str, preset: str, sensor_seed: int, progress: bool = True,
                       base: CaptureConfig | None = None, log: Callable[[str], None] | None = None,
                       what: str = "the rig") -> tuple[Calibration, dict]:
    """The calibration in ``cal_dir``, made first when it is missing (``camarray calibrate``'s closed loop,
    through the rig of ``base``; only its ``only_cameras`` when it names a block of the rig) — or made again
    when it is of a block that lacks a camera ``base`` needs: the loaded :class:`Calibration` and its JSON
    (sensor, seed, resolution, summary)."""
    path = os.path.join(cal_dir, "calibration.json")
    unreadable = f"{path} is unreadable; delete it and run again"
    record = read_json(path, ConfigError, unreadable) if os.path.exists(path) else None
    lacking = missing_cameras(cal_dir, base, record) if record is not None else None
    if lacking is None or lacking:
        if log:
            log(f"calibrating {what}" if lacking is None else f"calibrating {what} again: the calibration in "
                f"{cal_dir} is of a block that lacks {len(lacking)} of its cameras (e.g. camera {lacking[0]})")
        calibrate(cal_dir, preset, sensor_seed, progress=progress, base=base)
        record = read_json(path, ConfigError, unreadable)
    return load_calibration(path), record


def sense(render_dir: str, cal: Calibration, preset: str, seed: int, stream: str = "raw",
          phases: dict | None = None, gop: int = DEFAULT_GOP, bitrate_bps: int | None = None,
          progress: bool = False) -> str:
    """Pass a render through the array's sensors configured by the calibration (its gain and offset
    registers; ``phases``: trigger phases too); return the host-side capture's directory. MPEG-2 at
    ``bitrate_bps`` (None: the default for the frame size); ``progress``: a bar over the cameras."""
    return apply_sensors(render_dir, preset, stream, bitrate_bps, seed, cal.register_overrides(phases), gop=gop,
                         progress=lambda cameras: progress_bar("camarray sensors", "camera", cameras,
                                                               enabled=progress))["_dir"]


def _delivered_chart(cal_dir: str, cal: Calibration, calibration: dict) -> np.ndarray:
    """What the calibrated reference camera delivers of the ColorChecker target: four triggers, averaged
    (less sensor noise in the ideal camera's fit)."""
    host = ArrayHost(os.path.join(cal_dir, "targets", "colorchecker"), calibration["sensor"],
                     calibration["sensor_seed"], cameras_at=tuple(calibration["resolution"]))
    ref = cal.reference
    r = cal.registers[ref]
    host.set_registers(ref, host.registers(ref).with_(gain=tuple(r["gain"]), offset=tuple(r["offset"])))
    return np.mean([cal.correct(ref, host.capture_rgb(cameras=[ref])[ref]) for _ in range(4)], axis=0)


def ideal_colour_map(cal_dir: str, cal: Calibration, calibration: dict) -> np.ndarray:
    """The ideal camera (3×4 colour map, :func:`evaluation.highspeed.scores.ideal_camera`): the ColorChecker's
    radiance at the reference camera against what the calibrated reference camera delivers of it. Evaluation
    side: it reads the target's rendered radiance."""
    light = camera_radiance(os.path.join(cal_dir, "targets", "colorchecker"), cal.reference)  # at calibrated_at
    return ideal_camera(light, _delivered_chart(cal_dir, cal, calibration), centre_third(light.shape[1::-1]))


def host_capture_dir(directory: str, capture: str | None) -> str:
    """The host-side capture of ``directory``: a run's ``naive`` capture, ``capture`` (a sub-directory), or
    the one sensor capture found below it."""
    run = os.path.join(directory, "run.json")
    if capture is None and os.path.exists(run):
        with open(run) as f:
            return os.path.join(directory, json.load(f)["captures"]["naive"])
    pattern = os.path.join(directory, capture or "", "**", "manifest.json")
    found = sorted(os.path.dirname(p) for p in glob.glob(pattern, recursive=True)
                   if (read_json_object(p) or {}).get("kind") == SENSOR_MANIFEST_KIND)
    if not found:
        raise SensorError(f"no host-side capture in {directory}; make one with camarray capture {directory} "
                          f"--registers {directory}/calibration.json")
    if len(found) > 1:
        names = ", ".join(os.path.relpath(p, directory) for p in found)
        raise SensorError(f"{directory} holds several host-side captures ({names}); choose one with --capture")
    return found[0]


def load_frames(directory: str, frames=None, capture: str | None = None,
                cal_path: str | None = None) -> tuple[dict, Calibration, HostCapture]:
    """Every calibrated camera's frames (those in ``frames``, default all), colour-corrected and flat-fielded
    (float DN, :meth:`Calibration.correct`: the switch), as
    {frame: {camera: image}}, decoded once; the calibration (``cal_path``, default DIR/calibration.json) and
    the capture. Host side: streamed frames and the host's calibration only."""
    cal_path = cal_path or os.path.join(directory, "calibration.json")
    if not os.path.exists(cal_path):
        raise SensorError(f"{directory} has no calibration.json; run camarray calibrate {directory}")
    cal = load_calibration(cal_path)
    host = load_host_capture(host_capture_dir(directory, capture))
    out: dict[int, dict] = {}
    for e, rgb in read_streamed_frames(host):
        if (frames is None or e["frame"] in frames) and e["camera"] in cal.homographies:
            out.setdefault(e["frame"], {})[e["camera"]] = cal.correct(e["camera"], rgb)
    return out, cal, host


def load_views(directory: str, frame: int = 0, capture: str | None = None) -> tuple[dict, Calibration, HostCapture]:
    """Every calibrated camera's frame ``frame``, colour-corrected (float DN), the calibration and the capture."""
    frames, cal, host = load_frames(directory, {frame}, capture)
    if frame not in frames:
        raise SensorError(f"the capture has no frame {frame}; use --frame 0 … (its frames per camera - 1)")
    return frames[frame], cal, host


def provenance(render_dir: str, out: str, files: list[str], **what) -> dict:
    """What made the derived ``files`` (paths relative to ``out``; those not there are left out): the render
    (its path relative to ``out``, so that a moved tree still points at it), its seed and the SHA-256 of its
    config, camarray's version, ``what`` (the command's own terms: format, method, frame …) and each file's
    SHA-256, and whether the flat fields were divided out (the switch, :mod:`pipeline.calibration.file`) — the
    one place provenance is made, for every export and every application's scores (Kubric
    writes such metadata beside its outputs). Host-side data without its render (the truth firewall's copy)
    is traced as far as the host knows: its capture's manifest, by SHA-256; the render's seed and config are
    then null."""
    import hashlib  # noqa: PLC0415
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    from common.outputs import file_sha256  # noqa: PLC0415
    from evaluation.truth import load_config  # noqa: PLC0415
    from pipeline.calibration.file import flat_fields_on  # noqa: PLC0415
    from simulator.config import to_dict  # noqa: PLC0415

    try:
        camarray_version = version("camarray")
    except PackageNotFoundError:
        camarray_version = "unknown (not installed)"
    seed = config_sha = None
    if os.path.isfile(os.path.join(render_dir, "manifest.json")) and \
            (read_json_object(os.path.join(render_dir, "manifest.json")) or {}).get("kind") != SENSOR_MANIFEST_KIND:
        cfg = load_config(render_dir)
        seed, config_sha = cfg.seed, hashlib.sha256(json.dumps(to_dict(cfg), sort_keys=True).encode()).hexdigest()
    host = what.pop("host_capture", None)
    if host is not None:
        what["host_capture"] = {"path": os.path.relpath(host, out),
                                "manifest_sha256": file_sha256(os.path.join(host, "manifest.json"))}
    return {**what, "render": os.path.relpath(render_dir, out), "seed": seed, "config_sha256": config_sha,
            "camarray_version": camarray_version, "flat_fields": flat_fields_on(),
            "files": {rel: file_sha256(os.path.join(out, rel)) for rel in sorted(files)
                      if os.path.isfile(os.path.join(out, rel))}}


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A markdown score table's lines: ``header``, its rule and one line per row of formatted cells (each
    table formats its own numbers: their precision is the claim's)."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(r) + " |" for r in rows]
