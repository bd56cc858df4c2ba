"""Every application's defaults in one declarative table (nerfstudio's ``method_configs`` pattern): the scene,
rig, resolution, duration, triggers and samples each ``camarray`` command starts from. The command line's
defaults are derived from it (:func:`camarray.cli.options.add_capture_options` shows them in ``--help``), and
so is ``camarray demo``; nothing restates them.

=============  ==========================================================================================
application    what its defaults reproduce
=============  ==========================================================================================
``render``     one frame period of the fan through the 52-camera Stanford array at VGA (CVPR04 §3)
``run``        two frame periods: the high-speed chain needs a frame of every camera and the next (§4)
``demo``       ``run`` at 320×240, 4 spp: the README's main job, minutes on two cores
``sap``        a second of the foliage through the 90-camera SIG05 rig, synchronous (SIG05 §6.1)
``hybrid``     one frame of the fan in the room through the tight SIG05 rig, synchronous (§6.2)
``mosaic``     the vista at 120 m through the splayed telephoto rig, 4 spp (§4.1)
``interpolate`` 0.1 s of the rolling ball through the 12×8 wide rig, 320×240 (§5)
=============  ==========================================================================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sensors.presets import DEFAULT_SENSOR
from simulator.config import CaptureConfig, RenderConfig, RigConfig, TimingConfig
from simulator.constants import HIGH_SPEED_EXPOSURE_S

__all__ = ["AppPreset", "APP_PRESETS", "app_preset", "DEFAULT_SENSOR"]


@dataclass(frozen=True)
class AppPreset:
    """One application's defaults: its capture, the sensor preset its cameras use, and the exposures it sets
    on its own cameras (hybrid: the short and the long), s."""

    capture: CaptureConfig
    sensor: str = DEFAULT_SENSOR
    exposures_s: tuple[float, ...] = ()


_SYNCHRONOUS = TimingConfig(trigger="synchronous")  #: synthetic apertures and view interpolation: all at once

APP_PRESETS: dict[str, AppPreset] = {
    "render": AppPreset(CaptureConfig()),
    "run": AppPreset(CaptureConfig(duration_s=2 / 30)),
    "demo": AppPreset(CaptureConfig(scene="fan", duration_s=2 / 30, rig=RigConfig(resolution=(320, 240)),
                                    render=RenderConfig(spp=4))),
    "sap": AppPreset(CaptureConfig(scene="foliage", duration_s=1.0, timing=_SYNCHRONOUS,
                                   rig=RigConfig(preset="sig05-foliage-90", resolution=(320, 240)))),
    # the apertures' exposures (ours: SIG05 §6.2 gives none). Short: the high-speed exposure, 3 × 205 µs, where
    # the fan's blade tips move 1.7 px at 320×240; long: 48 times that (29.5 ms of the 33.3 ms frame: 0.6 of a
    # turn at 20 rev/s, the blades a disc), so that one short exposure gathers 1/48 of the light a long one does
    "hybrid": AppPreset(CaptureConfig(scene="room", timing=_SYNCHRONOUS,
                                      rig=RigConfig(preset="sig05-tight", resolution=(320, 240))),
                        exposures_s=(HIGH_SPEED_EXPOSURE_S, 48 * HIGH_SPEED_EXPOSURE_S)),
    "mosaic": AppPreset(CaptureConfig(scene="vista", rig=RigConfig(preset="sig05-mosaic", object_distance_m=120.0),
                                      render=RenderConfig(spp=4))),
    "interpolate": AppPreset(CaptureConfig(scene="ball", duration_s=0.1, timing=_SYNCHRONOUS,
                                           rig=RigConfig(preset="sig05-wide", resolution=(320, 240)))),
}


def app_preset(name: str, **capture) -> AppPreset:
    """Application ``name``'s preset, its capture with ``capture``'s fields replaced (``seed=…``)."""
    preset = APP_PRESETS[name]
    return dataclasses.replace(preset, capture=dataclasses.replace(preset.capture, **capture)) if capture else preset
