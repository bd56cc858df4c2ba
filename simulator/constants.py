"""The papers' constants, each with its unit and source — the one home of every number the virtual world
takes from CVPR04 or SIG05 or a datasheet.

"CVPR04" is Wilburn et al., *High-Speed Videography Using a Dense Camera Array*, CVPR 2004; "SIG05" is
Wilburn et al., *High Performance Imaging Using Large Camera Arrays*, SIGGRAPH 2005. The sensor-side copies
(:data:`sensors.registers.EXPOSURE_STEP_S`) cannot import this module (``sensors/`` imports nothing of ours);
``tests/test_rig_timing.py`` checks that they agree.
"""

from __future__ import annotations

__all__ = [
    "MOUNT_GRID",
    "MOUNT_PITCH_M",
    "FOCAL_LENGTH_M",
    "PIXEL_PITCH_M",
    "NATIVE_RESOLUTION",
    "FRAME_RATE_HZ",
    "EXPOSURE_STEP_S",
    "NATIVE_ROW_TIME_S",
    "TRIGGER_ACCURACY_S",
    "TRIGGER_JITTER_S",
    "OBJECT_DISTANCE_M",
    "HIGH_SPEED_EXPOSURE_S",
    "SIG05_GRID",
    "SIG05_WIDE_SPACING_M",
    "SUNEX_DSL841B",
    "MARSHALL_V4350",
    "MARSHALL_V4350_QUALITY",
    "SIG05_MOSAIC_SPACING_M",
    "SIG05_MOSAIC_OVERLAP",
    "SIG05_MOSAIC_WIDE_OVERLAP",
    "SIG05_MOSAIC_MARGIN_OVERLAP",
    "CAMERA_TILE_M",
    "FOLIAGE_CAMERAS",
]

MOUNT_GRID = (12, 12)  #: rows × columns of holes in the acrylic mount (CVPR04 §3.1: "a 12×12 grid")
MOUNT_PITCH_M = 0.033  #: hole pitch of the acrylic mount, m (CVPR04 §3.1: 12×12 grid of holes, 33 mm apart)
FOCAL_LENGTH_M = 0.006  #: lens focal length, m (SIG05 §3: 6 mm lenses)
PIXEL_PITCH_M = 6.2e-6  #: OV8610 pixel pitch, m (OmniVision OV8610 datasheet; 640×480 VGA)
NATIVE_RESOLUTION = (640, 480)  #: sensor width × height, px (CVPR04 §3.1, SIG05 §3)
FRAME_RATE_HZ = 30.0  #: per-camera frame rate s, frames/s (CVPR04 §3.2)
EXPOSURE_STEP_S = 205e-6  #: exposure granularity and minimum, s (CVPR04 §3.1: "increments of 205µs")
NATIVE_ROW_TIME_S = EXPOSURE_STEP_S / 4  #: 51.25 µs: 205 µs is "four scanlines" (CVPR04 §3.1)
TRIGGER_ACCURACY_S = 200e-9  #: timing accurate to 200 ns across the array (CVPR04 §3.1): the most two boards'
#: triggers may differ from what was commanded, relative to each other, s
TRIGGER_JITTER_S = 2e-9  #: per-trigger jitter bound of a frequency-locked board, s. Our assumption, not from the
#: papers: the boards share one distributed clock ("frequency-locked", CVPR04 §3.1), so what varies from trigger
#: to trigger is only clock-edge jitter (PLL / clock buffer / CAT5 receiver), typically well under a nanosecond;
#: ±2 ns bounds it with margin and stays 100× below :data:`TRIGGER_ACCURACY_S`
OBJECT_DISTANCE_M = 3.0  #: object (alignment) plane distance, m (CVPR04 §3.3 analysis uses 3 m)
HIGH_SPEED_EXPOSURE_S = 3 * EXPOSURE_STEP_S  #: 615 µs: "three times the minimum" at 1560 fps (CVPR04 §6)

# SIG05 (the 100-camera array and its configurations, fig. 1)
SIG05_GRID = (8, 12)  #: rows × columns of the SIG05 arrays (SIG05 §5.2: "a 12-by-8 array"; fig. 1)
SIG05_WIDE_SPACING_M = 3 * 0.0254  #: 76.2 mm, the widely spaced array (SIG05 §5.2: "three inch camera spacing")
#: the wide-angle lens of the SIG05 tiles (SIG05 §3: "Sunex DSL841B lenses with a 6.1mm focal length, an F/# of
#: 2.6, and relatively wide diagonal field of view of 57°"): (name, focal length m, F-number, rated diagonal
#: field of view °). The rating is the lens's image circle; a 640×480 sensor of 6.2 µm pixels sees 44° of it.
SUNEX_DSL841B = ("Sunex DSL841B", 6.1e-3, 2.6, 57.0)
#: the telephoto lens of the mosaic (SIG05 §3: "Marshall Electronics V-4350-2.5 lenses with a 50mm fixed focal
#: length, an F/# of 2.5, and a diagonal field of view of 6°"): (name, focal length m, F-number, diagonal °).
#: On a 640×480 sensor of 6.2 µm pixels it sees 4.55° × 3.41° (5.7° diagonal).
MARSHALL_V4350 = ("Marshall V-4350-2.5", 0.050, 2.5, 6.0)
#: its image quality (:mod:`simulator.optics`), our assumption, set by what SIG05 §4.1 measured of these cameras:
#: "resolution chart measurements ... indicate that their effective resolution is about 400 pixels
#: horizontally, not 640" (with the Bayer demosaic: ``camarray mosaic`` measures it, results/mosaic), and a
#: contrast "noticeably worse" than a good camera's "due to light leakage and aberrations in the lenses" (a
#: few per cent of veiling glare is typical of cheap uncoated lenses), and the pincushion of a telephoto lens:
#: Brown's k1 = 2 moves a 640×480 view's corners 2 px out (0.5 %). Lens to lens: 10 % in blur and distortion,
#: 25 % in glare.
MARSHALL_V4350_QUALITY = {"blur_sigma_m": 0.8 * 6.2e-6, "blur_sigma_rel": 0.1, "glare_fraction": 0.03,
                          "glare_fraction_rel": 0.25, "glare_scale_m": 30 * 6.2e-6, "radial_k1": 2.0,
                          "radial_k1_rel": 0.1}
SIG05_MOSAIC_SPACING_M = 0.034  #: the mosaic's camera separation, m (SIG05 §4.1: "the 34mm separation of our cameras")
SIG05_MOSAIC_OVERLAP = 0.5  #: adjacent views overlap by half (SIG05 §4.1: "approximately 50% overlapping fields of view")
#: the same cameras splayed with a margin (ours): at exactly 50 % the edges of cameras of one exposure meet, and each
#: camera's placement errors (simulator.config.RigConfig: its aim, σ 0.12° per axis, ≈ 17 px at 640×480; its
#: principal point, σ 4 px) open gaps between them, seen at fewer than four exposures; 55 % overlaps the views by
#: 0.23° × 0.17° more (32 px × 24 px at 640×480: about 2σ and 1.4σ of the aim).
#: ``camarray mosaic`` reports what is left (scores.json ``four_exposure_tiling_gaps``)
SIG05_MOSAIC_MARGIN_OVERLAP = 0.55
SIG05_MOSAIC_WIDE_OVERLAP = 0.1  #: the larger mosaic's overlap (SIG05 §4.1: "reducing the camera overlap to 10%")
CAMERA_TILE_M = 0.030  #: a camera tile's side, m (SIG05 §3: "The camera tiles measure 30mm on a side"): two
#: cameras closer than this overlap
FOLIAGE_CAMERAS = 90  #: cameras of the foliage experiment (SIG05 §6.1, fig. 11: "one of 90 cameras")
