"""``camarray capture``: pass a rendered capture through every camera's sensor model.

Reads ``DIR/manifest.json`` (a complete render) and writes, beside it,
``DIR/sensor-<preset>-<stream>[-<rate>kbps]-s<seed>/``::

    manifest.json          kind "camarray-sensor-capture", complete, seed, preset, stream, bitrate,
                           registers per camera, frames[] (camera, frame, trigger_s, exposure_s,
                           registers, raw, stream), compression ratio, round-trip PSNR
    sensors.json           each camera's drawn sensor parameters (evaluation side only)
    raw/cam_CC/frame_FFFF.png   8-bit Bayer mosaics, lossless (all frames with --stream raw; the
                                first RAW_KEPT per camera with --stream mpeg2, as the boards kept)
    mpeg2/cam_CC.mpg       each camera's MPEG-2 stream (--stream mpeg2)

Each camera's sensor is drawn from ``SeedSequence(seed)`` spawned per camera,
and each frame's noise from its own generator: the same seed gives identical
files; another preset or seed writes another directory, never over this one.
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np

from sensors.camera import draw_sensor
from sensors.model import expose
from sensors.presets import SensorError, sensor_preset
from sensors.registers import Registers
from sensors.stream import DEFAULT_BITRATE_BPS, board_rgb, decode_mpeg2, encode_mpeg2, psnr_db
from simulator.capture import MANIFEST_KIND, read_json, write_json
from simulator.exr import read_exr

__all__ = ["apply_sensors", "draw_array_sensors", "SENSOR_MANIFEST_KIND", "RAW_KEPT", "load_capture_manifest", "sensor_dir_name",
           "read_streamed_frames"]

SENSOR_MANIFEST_KIND = "camarray-sensor-capture"
RAW_KEPT = 20  #: raw frames kept per camera beside the MPEG-2 stream (SIG05 §3: "about 20")


def load_capture_manifest(directory: str) -> dict:
    """The manifest of a complete render capture, or a :class:`SensorError` naming the problem."""
    manifest = read_json(os.path.join(directory, "manifest.json"), SensorError,
                         f"{directory} is not a camarray capture (no readable manifest.json); "
                         "render one with camarray render --out DIR")
    if not isinstance(manifest, dict) or manifest.get("kind") != MANIFEST_KIND:
        raise SensorError(f"{directory} is not a camarray capture (manifest kind is not {MANIFEST_KIND})")
    if not manifest.get("complete"):
        raise SensorError(f"capture {directory} is incomplete (interrupted render?); render it again")
    missing = [f["path"] for f in manifest["frames"] if not os.path.exists(os.path.join(directory, f["path"]))]
    if missing:
        raise SensorError(f"capture {directory} is missing {len(missing)} frame files (e.g. {missing[0]})")
    return manifest


def draw_array_sensors(directory: str, manifest: dict, cfg, seed: int) -> list:
    """Every camera's sensor for a capture: drawn from ``SeedSequence(seed)`` spawned per camera, so the
    same seed is the same physical array in every capture of the same rig."""
    with open(os.path.join(directory, "rig.json")) as f:
        rig = json.load(f)
    resolution = tuple(manifest["config"]["rig"]["resolution"])
    seqs = np.random.SeedSequence(seed).spawn(len(rig["cameras"]))
    return [draw_sensor(cfg, np.array(c["K"]), resolution, np.random.default_rng(s))
            for c, s in zip(rig["cameras"], seqs, strict=True)]


def sensor_dir_name(preset: str, stream: str, bitrate_bps: int, seed: int) -> str:
    """Where one sensor pass goes: every setting that changes the files is in the name."""
    rate = f"-{bitrate_bps // 1000}kbps" if stream == "mpeg2" else ""
    return f"sensor-{preset}-{stream}{rate}-s{seed}"


def _registers_for(cams, manifest, overrides: dict | None) -> dict[int, Registers]:
    out = {}
    for k, cam in enumerate(cams):
        reg = cam.factory_registers
        if overrides and str(k) in overrides:
            o = dict(overrides[str(k)])
            if "exposure_s" in o:  # seconds: must be a positive multiple of 205 µs
                o["exposure"] = Registers.exposure_steps(float(o.pop("exposure_s")))
            reg = Registers(tuple(o.get("gain", reg.gain)), tuple(o.get("offset", reg.offset)),
                            o.get("exposure", reg.exposure), float(o.get("phase_s", reg.phase_s)))
        out[k] = reg
    exposures = {f["camera"]: f["exposure_s"] for f in manifest["frames"]}
    for k, exposure_s in exposures.items():
        steps = Registers.exposure_steps(exposure_s)
        if overrides and str(k) in overrides and "exposure" in overrides[str(k)] and out[k].exposure != steps:
            raise SensorError(f"camera {k}: exposure register {out[k].exposure} steps does not match the "
                              f"rendered exposure {exposure_s:g} s; re-render with --exposure")
        out[k] = out[k].with_(exposure=steps)
    return out


def apply_sensors(directory: str, preset: str = "ov8610", stream: str = "raw",
                  bitrate_bps: int = DEFAULT_BITRATE_BPS, seed: int = 0,
                  registers: dict | None = None, progress=lambda it: it) -> dict:
    """Run the sensor model over a render capture; return the sensor manifest."""
    if stream not in ("raw", "mpeg2"):
        raise SensorError(f"unknown stream {stream!r}; choose raw or mpeg2")
    if bitrate_bps <= 0:
        raise SensorError(f"--bitrate {bitrate_bps} must be positive (bits per second)")
    cfg = sensor_preset(preset)
    manifest = load_capture_manifest(directory)
    cams = draw_array_sensors(directory, manifest, cfg, seed)
    regs = _registers_for(cams, manifest, registers)

    out = os.path.join(directory, sensor_dir_name(preset, stream, bitrate_bps, seed))
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    sensor_manifest = {"kind": SENSOR_MANIFEST_KIND, "complete": False, "seed": seed, "preset": preset,
                       "sensor_config": _config_json(cfg), "stream": stream, "bitrate_bps": bitrate_bps,
                       "cfa": cfg.cfa, "bits": cfg.bits, "render": os.path.basename(os.path.abspath(directory)),
                       "registers": {str(k): r.to_json() for k, r in regs.items()}, "frames": []}
    write_json(os.path.join(out, "manifest.json"), sensor_manifest)
    write_json(os.path.join(out, "sensors.json"), {str(k): c.summary() for k, c in enumerate(cams)})

    by_camera: dict[int, list[dict]] = {}
    for f in sorted(manifest["frames"], key=lambda f: (f["camera"], f["frame"])):
        by_camera.setdefault(f["camera"], []).append(f)
    frames, sizes = [], {"raw_bytes": 0, "stream_bytes": 0, "psnr": []}
    for k, cam_frames in progress(sorted(by_camera.items())):
        board = []
        for i, f in enumerate(cam_frames):
            radiance = read_exr(os.path.join(directory, f["path"]))[0]
            rng = np.random.default_rng(np.random.SeedSequence([seed, 1 + k, f["frame"]]))
            raw = expose(cams[k], radiance, regs[k], rng).raw
            entry = {"camera": k, "frame": f["frame"], "slot": f["slot"], "trigger_s": f["trigger_s"],
                     "row_time_s": f["row_time_s"], "exposure_s": f["exposure_s"], "registers": regs[k].to_json()}
            if stream == "raw" or i < RAW_KEPT:
                entry["raw"] = f"raw/cam_{k:02d}/frame_{f['frame']:04d}.png"
                _write_png(os.path.join(out, entry["raw"]), raw)
            board.append(board_rgb(raw, cfg.cfa))
            sizes["raw_bytes"] += raw.size
            frames.append(entry)
        if stream == "mpeg2":
            rel = f"mpeg2/cam_{k:02d}.mpg"
            data = encode_mpeg2(board, manifest["config"]["timing"]["fps"], bitrate_bps)
            os.makedirs(os.path.join(out, "mpeg2"), exist_ok=True)
            with open(os.path.join(out, rel), "wb") as fh:
                fh.write(data)
            sizes["stream_bytes"] += len(data)
            decoded = decode_mpeg2(data)
            sizes["psnr"] += [psnr_db(a, b) for a, b in zip(board, decoded, strict=True)]
            for entry in frames[-len(cam_frames):]:
                entry["stream"] = rel
    sensor_manifest["frames"] = sorted(frames, key=lambda e: (e["trigger_s"], e["camera"]))
    if stream == "mpeg2":
        sensor_manifest["compression_ratio"] = sizes["raw_bytes"] / sizes["stream_bytes"]
        sensor_manifest["mpeg2_psnr_db_mean"] = float(np.mean(sizes["psnr"]))
        sensor_manifest["mpeg2_psnr_db_min"] = float(np.min(sizes["psnr"]))
    sensor_manifest["complete"] = True
    write_json(os.path.join(out, "manifest.json"), sensor_manifest)
    sensor_manifest["_dir"] = out
    return sensor_manifest


def _config_json(cfg) -> dict:
    import dataclasses  # noqa: PLC0415

    return dataclasses.asdict(cfg)


def _write_png(path: str, image: np.ndarray) -> None:
    import cv2  # noqa: PLC0415

    os.makedirs(os.path.dirname(path), exist_ok=True)
    if not cv2.imwrite(path, image):
        raise OSError(f"could not write {path}")


def read_streamed_frames(sensor_dir: str) -> list[tuple[dict, np.ndarray]]:
    """What the host receives: (frame entry, 8-bit RGB) for every frame, in trigger order —
    decoded from the MPEG-2 streams, or the board's demosaiced raw frames for ``--stream raw``."""
    import cv2  # noqa: PLC0415

    with open(os.path.join(sensor_dir, "manifest.json")) as f:
        m = json.load(f)
    if m.get("kind") != SENSOR_MANIFEST_KIND or not m.get("complete"):
        raise SensorError(f"{sensor_dir} is not a complete camarray sensor capture; run camarray capture")
    decoded: dict[str, list[np.ndarray]] = {}
    out = []
    by_camera = sorted(m["frames"], key=lambda e: (e["camera"], e["frame"]))
    for e in by_camera:
        if m["stream"] == "mpeg2":
            if e["stream"] not in decoded:
                with open(os.path.join(sensor_dir, e["stream"]), "rb") as fh:
                    decoded[e["stream"]] = decode_mpeg2(fh.read())
            index = sum(1 for x in by_camera if x["camera"] == e["camera"] and x["frame"] < e["frame"])
            rgb = decoded[e["stream"]][index]
        else:
            rgb = board_rgb(cv2.imread(os.path.join(sensor_dir, e["raw"]), cv2.IMREAD_UNCHANGED), m["cfa"])
        out.append((e, rgb))
    return sorted(out, key=lambda x: (x[0]["trigger_s"], x[0]["camera"]))
