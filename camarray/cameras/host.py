"""The host PC's side of the virtual array: configure registers, trigger, read frames back.

As on the real array (CVPR04 §3.1), calibration drives the cameras through
their registers and reads only what they stream. :class:`ArrayHost` wraps one
rendered capture (the light that reached every camera) and the array's
sensors (drawn from the sensor seed, the same physical cameras in every
capture): each :meth:`capture` exposes the light anew with the given
registers — fresh temporal noise each time, like pressing the trigger again.
Registers that change *when* light is gathered (exposure, trigger phase)
need a new render and are checked against the rendered timing.

The render's manifest, the true rig and the drawn sensors stay private: what the host exposes is what a
real host has — the number of cameras, which of them streamed frames (every camera, or the block a quick
look uses), the reference camera it chose, the CFA layout, the lens's nominal datasheet values, where it
placed the target, and the registers it wrote.
"""

from __future__ import annotations

import dataclasses
import os
from types import SimpleNamespace

import numpy as np

from camarray.cameras.sensor_pass import draw_array_sensors, rendered_timing
from common.errors import SensorError
from common.parallel import ordered_map
from pipeline.geometric import adjacent_spacing
from sensors.model import expose
from sensors.presets import DEFAULT_SENSOR, sensor_preset
from sensors.registers import Registers
from sensors.stream import board_rgb
from simulator.capture import load_render
from simulator.exr import read_exr
from simulator.rig import camera_specs, design_rotations

__all__ = ["ArrayHost"]


class ArrayHost:
    """Register access and triggering for the cameras of one rendered capture."""

    def __init__(self, capture_dir: str, preset: str = DEFAULT_SENSOR, seed: int = 0,
                 cameras_at: tuple[int, int] | None = None, cameras=None):
        """``cameras_at``: the resolution of the run these cameras belong to, when the capture was rendered at
        another one (calibration targets at the native 640×480 for a binned run): the sensors are then the
        run's physical cameras — every per-camera value drawn as for the run, only the per-pixel patterns
        drawn at the capture's resolution. ``cameras``: the indices of the cameras to drive (default: every
        camera that streamed frames); each must have streamed."""
        self._dir = capture_dir
        self._manifest, rig = load_render(capture_dir)
        self._cfg = sensor_preset(preset)
        self._seed = seed
        rig_cfg = rig.config
        self.resolution: tuple[int, int] = tuple(rig_cfg.resolution)
        self._sensors = draw_array_sensors(rig, self.resolution, self._cfg, seed)
        if cameras_at is not None and tuple(cameras_at) != self.resolution:
            self._sensors = _as_cameras_of(self._sensors, rig, tuple(cameras_at), self._cfg, seed)
        self.n_cameras = len(self._sensors)  #: the rig's cameras, numbered 0 … n_cameras − 1
        streamed = sorted({int(f["camera"]) for f in self._manifest["frames"]})
        if cameras is not None and set(cameras) - set(streamed):
            raise SensorError(f"camera {min(set(cameras) - set(streamed))} streamed no frame in {capture_dir}")
        #: the cameras driven, by index: those that streamed frames (a capture of a block of the rig streams
        #: only the block's), or the ``cameras`` asked for; what :meth:`capture` triggers by default
        self.captured: tuple[int, ...] = tuple(streamed if cameras is None else sorted(set(cameras)))
        self.reference = int(self._manifest["reference_camera"])
        self.cfa = self._cfg.cfa
        self.object_distance_m = float(rig_cfg.object_distance_m)  #: where the host placed the target
        #: the lens's nominal focal length in pixels (6 mm on 6.2 µm pixels, binned below 640 px): datasheet
        #: values, not any camera's own
        self.nominal_focal_length_px = rig_cfg.focal_length_m / rig_cfg.pixel_pitch_at_resolution_m
        #: the spacing the mount was built with (the grid's, or the rig file's): nominal, as the lens
        self.nominal_spacing_m = (rig_cfg.spacing_m if rig_cfg.preset != "file" else
                                  adjacent_spacing(np.array([s.position_m for s in rig_cfg.specs])[:, :2]))
        #: the mount's design: each camera's world → camera rotation as aimed and splayed, not as built (by index)
        self.nominal_rotations: tuple[np.ndarray, ...] = tuple(design_rotations(rig_cfg))
        #: the mount's design: each camera's centre, m (by index)
        self.nominal_centres_m: tuple[np.ndarray, ...] = tuple(np.array(s.position_m, float)
                                                               for s in camera_specs(rig_cfg))
        self._light: dict[tuple[int, int], np.ndarray] = {}
        self._triggers = 0
        timing = rendered_timing(self._manifest)
        self._registers = {k: s.factory_registers.with_(exposure=Registers.exposure_steps(timing[k].exposure_s),
                                                        phase_s=timing[k].phase_s)
                           for k, s in enumerate(self._sensors)}

    def registers(self, camera: int) -> Registers:
        return self._registers[camera]

    @property
    def static(self) -> bool:
        """A static scene's light does not depend on when or how long a camera exposes."""
        return self._manifest.get("time_lattice_s") is None

    def set_registers(self, camera: int, registers: Registers) -> None:
        """Write a camera's registers (a moving scene's exposure and trigger phase must match the rendered
        light)."""
        now = self._registers[camera]
        if not self.static and registers.exposure != now.exposure:
            raise SensorError(f"camera {camera}: exposure {registers.exposure} steps differs from the rendered "
                              f"{now.exposure}; render the scene again with that exposure")
        if not self.static and abs(registers.phase_s - now.phase_s) > 1e-12:
            raise SensorError(f"camera {camera}: trigger phase {registers.phase_s:g} s differs from the rendered "
                              f"{now.phase_s:g} s; render the scene again with that phase offset")
        self._registers[camera] = registers

    def _radiance(self, camera: int, frame: int) -> np.ndarray:
        key = (camera, frame)
        if key not in self._light:
            entry = next((f for f in self._manifest["frames"] if f["camera"] == camera and f["frame"] == frame),
                         None)
            if entry is None:
                raise SensorError(f"camera {camera} has no frame {frame} in {self._dir}")
            self._light[key] = read_exr(os.path.join(self._dir, entry["path"]))[0]
        return self._light[key]

    def release(self, frame: int) -> None:
        """Drop the light of ``frame`` read for the captures (a video's frames need not stay in memory once
        captured: 96 cameras' VGA light is 350 MB a frame)."""
        for key in [k for k in self._light if k[1] == frame]:
            del self._light[key]

    def capture(self, frame: int = 0, cameras=None) -> dict[int, np.ndarray]:
        """Trigger once: the raw 8-bit Bayer frame of each of ``cameras`` (default :attr:`cameras`) with its
        current registers."""
        self._triggers += 1
        keys = list(self.captured if cameras is None else cameras)
        radiance = {k: self._radiance(k, frame) for k in keys}  # read here: the threads below only compute

        def one(k: int) -> np.ndarray:
            rng = np.random.default_rng(np.random.SeedSequence([self._seed, 7, self._triggers, k, frame]))
            return expose(self._sensors[k], radiance[k], self._registers[k], rng).raw

        # each camera its own seeded stream: exposed side by side (common.parallel), the same bytes as in turn
        return dict(zip(keys, ordered_map(one, keys), strict=True))

    def capture_rgb(self, frame: int = 0, cameras=None) -> dict[int, np.ndarray]:
        """Trigger once and return the boards' demosaiced 8-bit RGB frames."""
        return {k: board_rgb(raw, self.cfa) for k, raw in self.capture(frame, cameras).items()}


_PER_PIXEL = {"illumination", "dsnu_e", "prnu", "channels"}


def _as_cameras_of(sensors: list, rig, resolution: tuple[int, int], cfg, seed: int) -> list:
    """``sensors`` (drawn at the capture's resolution) made the same physical cameras as a capture of the same
    rig at ``resolution``: ``draw_sensor`` draws some per-camera values (conversion gain, dark current) after
    the per-pixel patterns, whose size depends on the resolution, so those are taken from a draw at
    ``resolution`` (binned intrinsics ``diag(s, s, 1)·K``); the per-pixel fields stay."""
    s = resolution[0] / rig.config.resolution[0]
    binned = SimpleNamespace(cameras=[SimpleNamespace(K=np.diag([s, s, 1.0]) @ c.K) for c in rig.cameras])
    run = draw_array_sensors(binned, resolution, cfg, seed)
    return [dataclasses.replace(a, **{f.name: getattr(b, f.name) for f in dataclasses.fields(b)
                                      if f.name not in _PER_PIXEL})
            for a, b in zip(sensors, run, strict=True)]
