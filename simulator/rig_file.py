"""Rig files: any camera array, in TOML (or the same structure in JSON), given with ``--rig FILE``.

A rig is more than a grid of holes: each camera has its own position, aim, lens, exposure and trigger
phase. A rig file lists them; what it leaves out takes the defaults below. The rig frame is the world's:
metres, x right, y down, z forward (``simulator/rig.py``).

.. code-block:: toml

    name = "my-array"             # optional
    converge_m = 3.0              # aim every camera at (0, 0, converge_m); leave out: straight forward
    reference = 4                 # the reference camera's index (default: the one nearest the centroid)
    object_distance_m = 3.0       # the plane homographies align (default: the command line's --distance)

    [lens]                        # every camera's lens unless it names its own (default: 6 mm, no F-number)
    name = "Sunex DSL841B"
    focal_length_m = 0.0061
    f_number = 2.6
    diagonal_fov_deg = 57.0       # the lens's rated field (its image circle; the sensor crops it)
    blur_sigma_m = 5e-6           # image quality (default: ideal; simulator.optics): the PSF's σ on the sensor,
    blur_sigma_rel = 0.1          #   its lens-to-lens variation (relative σ),
    glare_fraction = 0.03         #   the share of light scattered into veiling glare,
    glare_fraction_rel = 0.25     #   its variation,
    glare_scale_m = 1.9e-4        #   the glare kernel's core radius on the sensor,
    radial_k1 = 2.0               #   radial distortion (Brown's k1, ≥ 0: pincushion)
    radial_k1_rel = 0.1           #   and its variation

    [[camera]]                    # one table per camera, in index order
    position_m = [-0.0381, 0.0, 0.0]
    yaw_deg = 0.0                 # splay from the aim: + turns right (about the camera's y axis)
    pitch_deg = 0.0               # + turns down (about its x axis)
    roll_deg = 0.0
    exposure_s = 0.000615         # a multiple of 205 µs (default: --exposure)
    phase_s = 0.0                 # trigger phase, |phase| < 1/30 s (default 0)

    [[camera]]
    position_m = [0.0381, 0.0, 0.0]
    lens = { name = "Marshall V-4350-2.5", focal_length_m = 0.050, f_number = 2.5, diagonal_fov_deg = 6.0 }

Refused with a one-line error: an unknown key (a typo must not silently fall back to a default), a
missing or malformed position, two cameras closer than one camera tile (30 mm, SIG05 §3: they would
overlap), a value out of range.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import tomllib

from common.errors import ConfigError
from common.tables import number, reject_unknown
from simulator.config import CameraSpec, LensConfig, RigConfig, TimingConfig
from simulator.constants import CAMERA_TILE_M

__all__ = ["load_rig_file", "is_rig_file", "timing_from_specs", "rig_timing", "RIG_FILE_KEYS", "CAMERA_KEYS", "LENS_KEYS"]

RIG_FILE_KEYS = ("name", "converge_m", "reference", "object_distance_m", "lens", "camera")
CAMERA_KEYS = ("position_m", "yaw_deg", "pitch_deg", "roll_deg", "lens", "exposure_s", "phase_s")
LENS_KEYS = tuple(f.name for f in dataclasses.fields(LensConfig))  #: a lens table's keys: LensConfig's fields
PHASE_MAX_S = 1 / 30  #: as the phase register (sensors.registers): beyond a frame period it means nothing


def is_rig_file(value: str) -> bool:
    """Whether a ``--rig`` value names a file rather than a preset."""
    return value.endswith((".toml", ".json")) or os.sep in value


def _lens(table, where: str, path: str) -> LensConfig:
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: {where} must be a table of {', '.join(LENS_KEYS)}")
    reject_unknown(table, LENS_KEYS, f"{path}: {where}")
    if "focal_length_m" not in table:
        raise ConfigError(f"{path}: {where} needs focal_length_m (metres, e.g. 0.0061)")
    values = {k: (number(v, f"{where}.{k}", path) if k != "name" else str(v)) for k, v in table.items()}
    try:
        return LensConfig(**{"name": "lens", **values})
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _camera(i: int, table, path: str) -> CameraSpec:
    where = f"camera {i}"
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: {where} must be a table ([[camera]] with position_m = [x, y, z])")
    reject_unknown(table, CAMERA_KEYS, f"{path}: {where}")
    pos = table.get("position_m")
    if not (isinstance(pos, list) and len(pos) == 3):
        raise ConfigError(f"{path}: {where} needs position_m = [x, y, z] in metres, got {pos!r}")
    values = {k: number(table[k], f"{where}.{k}", path)
              for k in ("yaw_deg", "pitch_deg", "roll_deg", "exposure_s", "phase_s") if k in table}
    if "phase_s" in values and not abs(values["phase_s"]) < PHASE_MAX_S:
        raise ConfigError(f"{path}: {where}.phase_s {values['phase_s']:g} s is not within ±1/30 s")
    lens = _lens(table["lens"], f"{where}.lens", path) if "lens" in table else None
    return CameraSpec(tuple(number(v, f"{where}.position_m", path) for v in pos), lens=lens, **values)


def _check_spacing(specs: list[CameraSpec], path: str) -> None:
    p = np.array([s.position_m for s in specs])
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.diag(np.full(len(p), np.inf))
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] < CAMERA_TILE_M:
        raise ConfigError(f"{path}: cameras {min(i, j)} and {max(i, j)} are {d[i, j] * 1e3:.1f} mm apart: closer "
                          f"than one {CAMERA_TILE_M * 1e3:.0f} mm camera tile (SIG05 §3), they would overlap; move "
                          "them apart")


def load_rig_file(path: str, **fields) -> RigConfig:
    """The :class:`RigConfig` a rig file describes (``fields``: the command line's resolution, distance,
    variation…; the file's own values win)."""
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as exc:
        raise ConfigError(f"cannot read rig file {path}: {exc.strerror}; give a .toml or .json rig file "
                          "(format: simulator/rig_file.py) or a preset name") from None
    try:
        data = json.loads(text) if path.endswith(".json") else tomllib.loads(text.decode())
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"rig file {path} is not valid {'JSON' if path.endswith('.json') else 'TOML'}: "
                          f"{str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a rig file is a table of {', '.join(RIG_FILE_KEYS)}")
    reject_unknown(data, RIG_FILE_KEYS, f"{path}: the rig file")
    cameras = data.get("camera")
    if not isinstance(cameras, list) or not cameras:
        raise ConfigError(f"{path}: a rig file needs at least one [[camera]] table with position_m = [x, y, z]")
    specs = [_camera(i, c, path) for i, c in enumerate(cameras)]
    if len(specs) > 1:
        _check_spacing(specs, path)
    own = {"preset": "file", "specs": tuple(specs)}
    if "lens" in data:
        own["lens"] = _lens(data["lens"], "lens", path)
    if "converge_m" in data:
        own["converge_m"] = number(data["converge_m"], "converge_m", path)
    if "object_distance_m" in data:
        own["object_distance_m"] = number(data["object_distance_m"], "object_distance_m", path)
    if "reference" in data:
        ref = data["reference"]
        if isinstance(ref, bool) or not isinstance(ref, int):
            raise ConfigError(f"{path}: reference must be a camera index, got {ref!r}")
        own["reference_camera"] = ref
    if "name" in data:
        own["name"] = str(data["name"])
    try:
        return RigConfig(**{**fields, **own})
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def timing_from_specs(rig: RigConfig, exposure_s: float) -> dict:
    """The per-camera exposures and trigger phases a rig file sets, as :class:`TimingConfig` fields (empty
    where no camera sets one)."""
    from simulator.rig import camera_specs  # noqa: PLC0415 — the rig module builds on this one's configs

    specs = camera_specs(rig)  # in camera index order (a --cameras subset renumbers them)
    out = {}
    if any(s.exposure_s is not None for s in specs):
        out["exposures_s"] = tuple(s.exposure_s if s.exposure_s is not None else exposure_s for s in specs)
    if any(s.phase_s is not None for s in specs):
        out["phase_offsets_s"] = tuple(s.phase_s or 0.0 for s in specs)
    return out


def rig_timing(rig: RigConfig, **fields) -> TimingConfig:
    """The capture's :class:`TimingConfig` from ``fields``, with a rig file's own per-camera exposures and
    trigger phases (cameras that set none take ``fields``' ``exposure_s``): the one place a command line or a
    dataset config turns a rig and its timing options into a timing."""
    exposure_s = fields.get("exposure_s", TimingConfig().exposure_s)
    return TimingConfig(**fields, **(timing_from_specs(rig, exposure_s) if rig.preset == "file" else {}))
