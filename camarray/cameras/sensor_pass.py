"""``camarray capture``: pass a rendered capture through every camera's sensor model.

Reads a complete render in ``DIR`` (:func:`simulator.capture.load_render`) and writes, beside it, two things
kept apart by the truth firewall:

* ``DIR/sensor-<preset>-<stream>[-<rate>kbps[-intra|-gop<N>]]-s<seed>/`` — the **host side**: what the boards stream and
  what the host knows it commanded (layout in :mod:`pipeline.streams`; commanded triggers, registers, the
  lens's nominal datasheet values);
* ``DIR/truth/sensor-<…>/sensors.json`` — the **truth**: every camera's drawn sensor parameters and the
  preset's configuration (evaluation side only).

Each camera's sensor is drawn from ``SeedSequence(seed)`` spawned per camera, and each frame's noise from
its own generator: the same seed gives identical files; another preset or seed writes another directory,
never over this one.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import shutil
import threading

import numpy as np

from camarray.apps.pictures import write_png
from common.errors import CaptureError, SensorError
from common.jsonio import write_json
from common.parallel import ordered_map
from common.timing import CameraTiming
from evaluation.metrics import psnr_db
from pipeline.streams import SENSOR_MANIFEST_KIND
from sensors.camera import check_sensor_size, draw_sensor
from sensors.model import expose
from sensors.presets import DEFAULT_SENSOR, sensor_preset
from sensors.registers import Registers
from sensors.stream import (
    DEFAULT_GOP,
    board_rgb,
    decode_mpeg2,
    default_bitrate_bps,
    encode_mpeg2,
    stream_info,
)
from simulator.capture import load_render
from simulator.config import rig_config_from_dict, to_dict
from simulator.exr import read_exr

__all__ = ["apply_sensors", "check_sensor_options", "draw_array_sensors", "rendered_timing", "RAW_KEPT",
           "sensor_dir_name", "sensor_truth_dir"]

RAW_KEPT = 20  #: raw frames kept per camera beside the MPEG-2 stream (SIG05 §3: "about 20")


_DRAWN: collections.OrderedDict = collections.OrderedDict()  #: the last arrays drawn (draw_array_sensors)
_DRAWN_KEPT = 2  #: a host draws its rig at two resolutions (ArrayHost: the capture's and the binned one)
_DRAWN_LOCK = threading.Lock()


def draw_array_sensors(rig, resolution: tuple[int, int], cfg, seed: int) -> list:
    """Every camera's sensor for a rig: drawn from ``SeedSequence(seed)`` spawned per camera, so the same
    seed is the same physical array in every capture of the same rig (vignetting follows each camera's true
    intrinsics).

    The same array is drawn once per process: a calibration opens six hosts on its targets, each of which drew
    every camera twice (a fifth of a 52-camera calibration's time). Each caller gets its own sensor objects
    (their per-exposure caches apart) over the drawn patterns, which are read-only. The last
    :data:`_DRAWN_KEPT` arrays stay in memory after their hosts (about 10 MB per camera at 640×480)."""
    key = (cfg, tuple(resolution), int(seed),
           tuple((np.shape(c.K), np.asarray(c.K, np.float64).tobytes()) for c in rig.cameras))
    with _DRAWN_LOCK:
        drawn = _DRAWN.pop(key, None)
        if drawn is None:
            seqs = np.random.SeedSequence(seed).spawn(len(rig.cameras))
            drawn = [_read_only(draw_sensor(cfg, c.K, resolution, np.random.default_rng(s)))
                     for c, s in zip(rig.cameras, seqs, strict=True)]
        _DRAWN[key] = drawn  # the newest last
        while len(_DRAWN) > _DRAWN_KEPT:
            _DRAWN.popitem(last=False)
    return [dataclasses.replace(sensor) for sensor in drawn]


def _read_only(sensor):
    """``sensor`` holding read-only views of its arrays (the arrays themselves, some shared with module caches
    such as the QE tables' wavelengths, keep their flags)."""
    for f in dataclasses.fields(sensor):
        value = getattr(sensor, f.name)
        if isinstance(value, np.ndarray):
            view = value.view()
            view.setflags(write=False)
            setattr(sensor, f.name, view)
    return sensor


def sensor_dir_name(preset: str, stream: str, bitrate_bps: int, seed: int, gop: int = DEFAULT_GOP) -> str:
    """Where one sensor pass goes: every setting that changes the files is in the name (the default GOP
    adds nothing, I-frame only adds ``-intra``, another GOP ``-gop<N>``)."""
    rate = ""
    if stream == "mpeg2":
        rate = f"-{bitrate_bps // 1000}kbps" + ("" if gop == DEFAULT_GOP else "-intra" if gop == 1 else f"-gop{gop}")
    return f"sensor-{preset}-{stream}{rate}-s{seed}"


def sensor_truth_dir(directory: str, name: str) -> str:
    """Where a sensor pass's truth goes: ``DIR/truth/<sensor dir name>/``."""
    return os.path.join(directory, "truth", name)


def rendered_timing(manifest: dict) -> tuple[CameraTiming, ...]:
    """Each camera's exposure and trigger phase as rendered, by camera index: what the render recorded
    (:meth:`simulator.config.TimingConfig.camera_timing`), never derived again."""
    if "camera_timing" not in manifest:
        raise CaptureError("the capture was rendered by an older camarray (its manifest has no camera_timing); "
                           "render it again")
    return tuple(CameraTiming.from_json(t) for t in manifest["camera_timing"])


def _registers_for(cams, manifest, overrides: dict | None) -> dict[int, Registers]:
    """Each camera's registers: factory values, then ``overrides``; exposure and trigger phase are what the
    scene was rendered with (the light a camera gathered cannot change afterwards) — an override that
    disagrees is refused."""
    out = {}
    for k, cam in enumerate(cams):
        reg = cam.factory_registers
        if overrides and str(k) in overrides:
            try:
                reg = reg.updated(overrides[str(k)])
            except SensorError as exc:
                raise SensorError(f"camera {k}: {exc}") from None
        out[k] = reg
    timing = rendered_timing(manifest)
    for k in sorted({f["camera"] for f in manifest["frames"]}):
        exposure_s, phase_s = timing[k].exposure_s, timing[k].phase_s
        steps = Registers.exposure_steps(exposure_s)
        given = overrides.get(str(k), {}) if overrides else {}
        if "exposure" in given and out[k].exposure != steps:
            raise SensorError(f"camera {k}: exposure register {out[k].exposure} steps does not match the "
                              f"rendered exposure {exposure_s:g} s; re-render with --exposure")
        if "phase_s" in given and abs(out[k].phase_s - phase_s) > 1e-12:
            raise SensorError(f"camera {k}: phase register {out[k].phase_s:g} s does not match the rendered "
                              f"trigger phase {phase_s:g} s; re-render with those phase offsets")
        out[k] = out[k].with_(exposure=steps, phase_s=phase_s)
    return out


def _host_manifest(manifest: dict, cfg, preset: str, stream: str, bitrate_bps: int, seed: int, regs,
                   gop: int = DEFAULT_GOP) -> dict:
    """The host's record of a capture: what it configured and commanded, nothing it could not know."""
    rig_cfg, timing = manifest["config"]["rig"], manifest["config"]["timing"]
    w = rig_cfg["resolution"][0]
    return {"kind": SENSOR_MANIFEST_KIND, "complete": False, "seed": seed, "preset": preset, "stream": stream,
            "bitrate_bps": bitrate_bps, **({"gop": gop} if stream == "mpeg2" else {}), "cfa": cfg.cfa, "bits": cfg.bits,
            "render": os.path.basename(os.path.abspath(manifest["_dir"])),
            "fps": timing["fps"], "cameras": len(manifest["firing_order"]), "firing_order": manifest["firing_order"],
            "resolution": rig_cfg["resolution"],
            "lens": _host_lens(rig_cfg, w),
            "registers": {str(k): r.to_json() for k, r in regs.items()}, "frames": []}


def _host_lens(rig_dict: dict, width: int) -> dict:
    """The lens the host knows it mounted: the datasheet's values (focal length, F-number, rated field of
    view) and the sensor's pixel pitch at this resolution — nominal, not any camera's own; per camera where a
    rig file gives a camera another lens."""
    rig_cfg = rig_config_from_dict(rig_dict)
    lens = {**to_dict(rig_cfg.default_lens), "pixel_pitch_m": rig_cfg.pixel_pitch_m * 640 / width}
    own = {str(k): to_dict(spec.lens) for k, spec in enumerate(rig_cfg.specs)
           if spec.lens is not None and rig_cfg.cameras is None}  # (a subset renumbers the cameras)
    return {**lens, **({"per_camera": own} if own else {})}


def check_sensor_options(preset: str, stream: str = "raw", bitrate_bps: int | None = None, seed: int = 0,
                         resolution: tuple[int, int] | None = None, gop: int = DEFAULT_GOP):
    """Refuse, before any work starts, a sensor pass that cannot run (unknown preset or stream, a bit rate,
    GOP or seed out of range, an image too small for the CFA); return the preset's :class:`SensorConfig`."""
    if stream not in ("raw", "mpeg2"):
        raise SensorError(f"unknown stream {stream!r}; choose raw or mpeg2")
    if not isinstance(gop, int) or gop < 1:
        raise SensorError(f"--gop {gop} must be a whole number of frames, at least 1 (1: I-frame only)")
    if gop != DEFAULT_GOP and stream != "mpeg2":
        raise SensorError(f"--gop {gop} / --intra-only only apply to MPEG-2 streams; add --stream mpeg2")
    if bitrate_bps is not None and bitrate_bps <= 0:
        raise SensorError(f"--bitrate {bitrate_bps} must be positive (bits per second)")
    if seed < 0:
        raise SensorError(f"sensor seed {seed} must be non-negative")
    if resolution is not None:
        check_sensor_size(resolution)
    return sensor_preset(preset)


def _sense_camera(directory: str, out: str, cams, regs, cfg, stream: str, seed: int, encoding: tuple,
                  k: int, cam_frames: list[dict]) -> tuple[list[dict], int, tuple | None]:
    """One camera's frames through its sensor: its host-side frame entries, its raw bytes, and with MPEG-2 its
    stream's (info, per-frame PSNR, manifest statistics); writes its raw PNGs and its stream."""
    fps, bitrate_bps, gop = encoding
    board, entries, raw_bytes = [], [], 0
    for i, f in enumerate(cam_frames):
        radiance = read_exr(os.path.join(directory, f["path"]))[0]
        rng = np.random.default_rng(np.random.SeedSequence([seed, 1 + k, f["frame"]]))
        raw = expose(cams[k], radiance, regs[k], rng).raw
        entry = {"camera": k, "frame": f["frame"], "slot": f["slot"], "trigger_s": f["commanded_trigger_s"],
                 "row_time_s": f["row_time_s"], "exposure_s": regs[k].exposure_s, "registers": regs[k].to_json()}
        if stream == "raw" or i < RAW_KEPT:
            entry["raw"] = f"raw/cam_{k:02d}/frame_{f['frame']:04d}.png"
            os.makedirs(os.path.join(out, os.path.dirname(entry["raw"])), exist_ok=True)
            write_png(os.path.join(out, entry["raw"]), raw)
        board.append(board_rgb(raw, cfg.cfa))
        raw_bytes += raw.size
        entries.append(entry)
    if stream != "mpeg2":
        return entries, raw_bytes, None
    rel = f"mpeg2/cam_{k:02d}.mpg"
    data = encode_mpeg2(board, fps, bitrate_bps, gop)
    os.makedirs(os.path.join(out, "mpeg2"), exist_ok=True)
    with open(os.path.join(out, rel), "wb") as fh:
        fh.write(data)
    info = stream_info(data)
    decoded = decode_mpeg2(data)
    psnr = [psnr_db(a, b) for a, b in zip(board, decoded, strict=True)]
    board_bytes = sum(board_frame.shape[0] * board_frame.shape[1] for board_frame in board)
    stats = {"path": rel, "frames": info.frames, "picture_types": info.picture_types,
             "es_bytes": info.es_bytes, "stuffing_bytes": info.stuffing_bytes, "file_bytes": info.file_bytes,
             "es_bitrate_bps": info.bitrate_bps(fps, "es"), "file_bitrate_bps": info.bitrate_bps(fps, "file"),
             "compression_ratio_es": board_bytes / info.es_bytes,
             "compression_ratio_file": board_bytes / info.file_bytes,
             "psnr_db_mean": float(np.mean(psnr)), "psnr_db_min": float(np.min(psnr))}
    for entry in entries:
        entry["stream"] = rel
    return entries, raw_bytes, (info, psnr, stats)


def apply_sensors(directory: str, preset: str = DEFAULT_SENSOR, stream: str = "raw",
                  bitrate_bps: int | None = None, seed: int = 0,
                  registers: dict | None = None, progress=lambda it: it, gop: int = DEFAULT_GOP) -> dict:
    """Run the sensor model over a render capture; return the host-side manifest (``_dir``: where it is).
    MPEG-2 streams have an I-frame every ``gop`` frames (1: I-frame only), at ``bitrate_bps`` per camera
    (None: :func:`sensors.stream.default_bitrate_bps` for the capture's frame size and rate; the manifest
    records the rate used)."""
    cfg = check_sensor_options(preset, stream, bitrate_bps, seed, gop=gop)
    manifest, rig = load_render(directory)
    manifest["_dir"] = directory
    if bitrate_bps is None:
        bitrate_bps = default_bitrate_bps(manifest["config"]["rig"]["resolution"], manifest["config"]["timing"]["fps"])
    cams = draw_array_sensors(rig, tuple(manifest["config"]["rig"]["resolution"]), cfg, seed)
    regs = _registers_for(cams, manifest, registers)

    name = sensor_dir_name(preset, stream, bitrate_bps, seed, gop)
    out, truth = os.path.join(directory, name), sensor_truth_dir(directory, name)
    for d in (out, truth):
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
    host = _host_manifest(manifest, cfg, preset, stream, bitrate_bps, seed, regs, gop)
    write_json(os.path.join(out, "manifest.json"), host)
    write_json(os.path.join(truth, "sensors.json"), {
        "preset": preset, "seed": seed, "sensor_config": dataclasses.asdict(cfg),
        "cameras": {str(k): c.summary() for k, c in enumerate(cams)}})

    by_camera: dict[int, list[dict]] = {}
    for f in sorted(manifest["frames"], key=lambda f: (f["camera"], f["frame"])):
        by_camera.setdefault(f["camera"], []).append(f)
    frames, sizes = [], {"raw_bytes": 0, "es_bytes": 0, "file_bytes": 0, "psnr": [], "streams": {}}
    items = sorted(by_camera.items())
    encoding = (host["fps"], bitrate_bps, gop)
    # each camera its own seeded stream and its own files: sensed side by side, the same bytes as in turn
    sensed = ordered_map(lambda item: _sense_camera(directory, out, cams, regs, cfg, stream, seed, encoding, *item),
                         items)
    for (k, _), (entries, raw_bytes, streamed) in zip(progress(items), sensed, strict=True):
        frames += entries
        sizes["raw_bytes"] += raw_bytes
        if streamed is not None:
            info, psnr, stats = streamed
            sizes["es_bytes"] += info.es_bytes
            sizes["file_bytes"] += info.file_bytes
            sizes["psnr"] += psnr
            sizes["streams"][str(k)] = stats
    host["frames"] = sorted(frames, key=lambda e: (e["trigger_s"], e["camera"]))
    if stream == "mpeg2":  # against 8-bit raw Bayer: the elementary streams, and the whole .mpg files
        n_frames = len(frames)
        host["compression_ratio"] = host["compression_ratio_file"] = sizes["raw_bytes"] / sizes["file_bytes"]
        host["compression_ratio_es"] = sizes["raw_bytes"] / sizes["es_bytes"]
        host["mpeg2_es_bitrate_bps"] = 8.0 * sizes["es_bytes"] * host["fps"] / n_frames  # per camera, delivered
        host["mpeg2_file_bitrate_bps"] = 8.0 * sizes["file_bytes"] * host["fps"] / n_frames
        host["mpeg2_streams"] = sizes["streams"]
        host["mpeg2_psnr_db_mean"] = float(np.mean(sizes["psnr"]))
        host["mpeg2_psnr_db_min"] = float(np.min(sizes["psnr"]))
    host["complete"] = True
    write_json(os.path.join(out, "manifest.json"), host)
    host["_dir"] = out
    return host
