"""Configuration: frozen dataclasses with the paper's values as defaults.

The defaults come from :mod:`simulator.constants` (each with its unit and
source in CVPR04 / SIG05). Configs are validated on construction: a bad value
raises :class:`ConfigError` with a one-line message naming the fix.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from common.errors import ConfigError
from common.jit import DEFAULT_VARIANT
from common.timing import CameraTiming
from simulator.constants import (
    EXPOSURE_STEP_S,
    FOCAL_LENGTH_M,
    FRAME_RATE_HZ,
    HIGH_SPEED_EXPOSURE_S,
    MARSHALL_V4350,
    MARSHALL_V4350_QUALITY,
    MOUNT_GRID,
    MOUNT_PITCH_M,
    NATIVE_RESOLUTION,
    NATIVE_ROW_TIME_S,
    OBJECT_DISTANCE_M,
    PIXEL_PITCH_M,
    SIG05_GRID,
    SIG05_MOSAIC_MARGIN_OVERLAP,
    SIG05_MOSAIC_OVERLAP,
    SIG05_MOSAIC_SPACING_M,
    SIG05_MOSAIC_WIDE_OVERLAP,
    SIG05_WIDE_SPACING_M,
    SUNEX_DSL841B,
    TRIGGER_ACCURACY_S,
    TRIGGER_JITTER_S,
)
from simulator.layouts import FIRING_ORDERS, RIG_PRESETS

__all__ = [
    "RigConfig",
    "LensConfig",
    "CameraSpec",
    "RigPreset",
    "RIG_PRESET_TABLE",
    "TimingConfig",
    "RenderConfig",
    "CaptureConfig",
    "to_dict",
    "capture_config_from_dict",
    "rig_config_from_dict",
]

MAX_LANES = 2**32  #: Dr.Jit's array size limit: the lanes (pixels × samples) of one render call
TRIGGERS = ("staggered", "synchronous")  #: evenly staggered over the frame time (high speed), or all at once
INTEGRATORS = ("direct", "path")  #: simulator.integrator's all-emitter direct lighting; Mitsuba's path tracer


@dataclass(frozen=True)
class LensConfig:
    """A lens as its datasheet gives it: focal length, F-number and rated diagonal field of view (the image
    circle it is rated for; the sensor crops it). Geometry stays pinhole: the focal length sets each camera's
    K. ``None``: not on the datasheet.

    Its image quality (:mod:`simulator.optics`; zero: ideal): ``blur_sigma_m`` the PSF's Gaussian σ on the
    sensor [m]; ``glare_fraction`` the share of the light scattered into veiling glare and ``glare_scale_m``
    the glare kernel's core radius on the sensor [m]; ``radial_k1`` its radial distortion (Brown's k1 in
    normalised image coordinates, ≥ 0: pincushion); ``*_rel`` their lens-to-lens variation (relative σ), each
    camera's drawn into the rig's truth."""

    name: str = "6 mm M12"
    focal_length_m: float = FOCAL_LENGTH_M
    f_number: float | None = None
    diagonal_fov_deg: float | None = None
    blur_sigma_m: float = 0.0
    blur_sigma_rel: float = 0.0
    glare_fraction: float = 0.0
    glare_fraction_rel: float = 0.0
    glare_scale_m: float = 0.0
    radial_k1: float = 0.0
    radial_k1_rel: float = 0.0

    def __post_init__(self) -> None:
        if not (self.focal_length_m > 0 and math.isfinite(self.focal_length_m)):
            raise ConfigError(f"lens {self.name!r}: focal_length_m {self.focal_length_m!r} must be a positive "
                              "length in metres, e.g. 0.0061")
        if self.f_number is not None and not (self.f_number > 0 and math.isfinite(self.f_number)):
            raise ConfigError(f"lens {self.name!r}: f_number {self.f_number!r} must be positive, e.g. 2.6")
        if self.diagonal_fov_deg is not None and not 0 < self.diagonal_fov_deg < 180:
            raise ConfigError(f"lens {self.name!r}: diagonal_fov_deg {self.diagonal_fov_deg!r} must lie in (0, 180)")
        for key in ("blur_sigma_m", "blur_sigma_rel", "glare_fraction_rel", "glare_scale_m", "radial_k1", "radial_k1_rel"):
            if not (getattr(self, key) >= 0 and math.isfinite(getattr(self, key))):
                raise ConfigError(f"lens {self.name!r}: {key} {getattr(self, key)!r} must be zero or positive")
        if not 0 <= self.glare_fraction < 1:
            raise ConfigError(f"lens {self.name!r}: glare_fraction {self.glare_fraction!r} must lie in [0, 1), "
                              "e.g. 0.03")
        if self.glare_fraction > 0 and not self.glare_scale_m > 0:
            raise ConfigError(f"lens {self.name!r}: a glare_fraction needs a positive glare_scale_m (the glare "
                              "kernel's core radius on the sensor, m), e.g. 2e-4")

    @property
    def ideal(self) -> bool:
        """No blur and no glare: the pinhole render is the sensor's image."""
        return self.blur_sigma_m == 0 and self.glare_fraction == 0 and self.radial_k1 == 0


SUNEX_LENS = LensConfig(*SUNEX_DSL841B)
MARSHALL_LENS = LensConfig(*MARSHALL_V4350, **MARSHALL_V4350_QUALITY)


@dataclass(frozen=True)
class CameraSpec:
    """One camera of a rig file: where it sits (rig frame, metres), how it is turned from its aim (yaw about
    its y axis, positive to the right; pitch about its x axis, positive down; roll about its axis, degrees),
    and what differs from the rig's defaults: its lens, exposure and trigger phase."""

    position_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    lens: LensConfig | None = None
    exposure_s: float | None = None
    phase_s: float | None = None


@dataclass(frozen=True)
class RigPreset:
    """A named rig: its holes (rows × columns of a grid, or a layout of :mod:`simulator.layouts`), their
    spacing, the lens and whether the cameras are aimed at a common point on the axis (at the object plane
    unless ``converge_m`` says otherwise) or straight forward."""

    holes: str  # a layout of simulator.layouts, or "grid" (grid_rows × grid_cols of the config)
    spacing_m: float
    lens: LensConfig
    converge: bool
    grid: tuple[int, int] | None = None
    cameras: int | None = None  # the N holes nearest the centre
    about: str = ""
    #: splayed: each camera turned from straight ahead by its column × (1 − overlap) × the lens's horizontal
    #: field of view (yaw) and its row × that of the vertical (pitch), so adjacent views overlap by this much
    splay_overlap: float | None = None


#: The rig presets; a rig file (:mod:`simulator.rig_file`) describes any other.
RIG_PRESET_TABLE = {
    "stanford-52": RigPreset("stanford-52", MOUNT_PITCH_M, LensConfig(), False,
                             about="CVPR04 fig. 1: 8×8 holes of the 33 mm mount minus three per corner"),
    "grid": RigPreset("grid", MOUNT_PITCH_M, LensConfig(), False, about="--grid ROWSxCOLS holes of the 33 mm mount"),
    "sig05-wide": RigPreset("grid", SIG05_WIDE_SPACING_M, SUNEX_LENS, True, SIG05_GRID,
                            about="SIG05 fig. 1c, §5.2: 12×8 cameras at 3 in, aimed at a common point"),
    "sig05-tight": RigPreset("grid", MOUNT_PITCH_M, SUNEX_LENS, True, SIG05_GRID,
                             about="SIG05 fig. 1b, §6.2: 12×8 tightly packed (33 mm) wide-angle cameras aimed to "
                                   "share one field of view (the hybrid-aperture rig)"),
    # SIG05 §6.1 gives only "90 cameras" and "widely spaced": 10×9 at 80 mm spans 0.72 m × 0.64 m (≥ 0.7 m)
    "sig05-foliage-90": RigPreset("grid", 0.080, SUNEX_LENS, True, (9, 10),
                                  about="SIG05 fig. 11: 90 cameras, 10×9 at 80 mm (our spacing: the paper "
                                        "gives none), aimed at a common point"),
    "sig05-mosaic": RigPreset("grid", SIG05_MOSAIC_SPACING_M, MARSHALL_LENS, False, SIG05_GRID,
                              about="SIG05 fig. 1a, §4.1: 12×8 telephoto cameras at 34 mm, splayed so that adjacent "
                                    "views overlap by 50 % (≈ 30° × 15° in all)", splay_overlap=SIG05_MOSAIC_OVERLAP),
    "sig05-mosaic-55": RigPreset("grid", SIG05_MOSAIC_SPACING_M, MARSHALL_LENS, False, SIG05_GRID,
                                 about="the SIG05 mosaic rig splayed to overlap by 55 % (ours): a margin for the "
                                       "mount's aiming error, which opens seams between abutting views at 50 %",
                                 splay_overlap=SIG05_MOSAIC_MARGIN_OVERLAP),
    "sig05-mosaic-10": RigPreset("grid", SIG05_MOSAIC_SPACING_M, MARSHALL_LENS, False, SIG05_GRID,
                                 about="SIG05 §4.1's larger mosaic: the same cameras splayed to overlap by 10 %",
                                 splay_overlap=SIG05_MOSAIC_WIDE_OVERLAP),
}


@dataclass(frozen=True)
class RigConfig:
    """The camera array's geometry, lenses and per-camera manufacturing variation.

    ``preset`` names a rig of :data:`RIG_PRESET_TABLE` (``'stanford-52'``: CVPR04 figure 1, 8×8 minus three
    holes per corner; ``'grid'``: ``grid_rows × grid_cols`` holes; the SIG05 arrays) or is ``'file'``: the
    cameras of a rig file (``specs``, :mod:`simulator.rig_file`). ``cameras`` keeps only the N cameras nearest
    the layout's centre. ``pitch_m``, ``lens`` and ``converge_m`` default (None) to the preset's;
    ``converge_m`` is where on the axis the cameras aim (``inf``: straight forward).

    Variation defaults are this project's estimates for hand-adjusted spring-screw mounts and cheap M12
    lenses (not from the papers), constrained by what the paper measured: after retiming, "the maximum error
    is typically under two row times" in the centre third (CVPR04 §4; row time 51.25 µs). Roll and focal
    differences set that error (a roll of δ rad shifts rows by δ·x across the centre third); σ = 0.12° per
    axis and 0.3 % give a maximum of 0.8–1.75 row times over rig seeds 0–9 at 640×480
    (``tests/test_rig_timing.py``). Principal-point offsets only translate.
    """

    preset: str = "stanford-52"
    grid_rows: int = 8
    grid_cols: int = 8
    cameras: int | None = None
    pitch_m: float | None = None
    lens: LensConfig | None = None
    converge_m: float | None = None
    specs: tuple[CameraSpec, ...] = ()
    reference_camera: int | None = None
    name: str | None = None
    pixel_pitch_m: float = PIXEL_PITCH_M
    resolution: tuple[int, int] = NATIVE_RESOLUTION
    object_distance_m: float = OBJECT_DISTANCE_M
    variation: bool = True
    orientation_sigma_deg: float = 0.12
    focal_sigma_rel: float = 0.003
    principal_point_sigma_px: float = 4.0

    def __post_init__(self) -> None:
        if self.preset != "file" and self.preset not in RIG_PRESET_TABLE:
            names = ", ".join(RIG_PRESET_TABLE)
            raise ConfigError(f"unknown rig preset {self.preset!r}; choose one of: {names}, or give a rig file "
                              "(--rig my-rig.toml)")
        if self.preset == "file" and not self.specs:
            raise ConfigError("a rig file must list at least one camera ([[camera]] with position_m)")
        w, h = self.resolution
        if w <= 0 or h <= 0:
            raise ConfigError(f"resolution {w}x{h} must be positive, e.g. --resolution 160x120")
        rows, cols = MOUNT_GRID
        if not (1 <= self.grid_rows <= rows and 1 <= self.grid_cols <= cols):
            raise ConfigError(f"--grid {self.grid_rows}x{self.grid_cols} does not fit the {rows}×{cols} mount; "
                              f"use 1..{rows} rows and 1..{cols} columns, e.g. --grid 4x4")
        if self.cameras is not None and self.cameras < 1:
            raise ConfigError(f"--cameras {self.cameras} must be at least 1")
        holes = self._holes()
        if self.cameras is not None and self.cameras > holes:
            raise ConfigError(f"--cameras {self.cameras} is more than the {holes} cameras of rig {self.preset!r}; "
                              f"use --cameras {holes} or fewer, or a larger rig (e.g. --rig grid --grid 12x12)")
        if self.object_distance_m <= 0:
            raise ConfigError("object distance must be positive (metres)")
        if self.pitch_m is not None and not self.pitch_m > 0:
            raise ConfigError(f"camera spacing {self.pitch_m!r} m must be positive")
        if self.converge_m is not None and not self.converge_m > 0:
            raise ConfigError(f"--converge-m {self.converge_m!r} must be a positive distance in front of the "
                              "rig (inf: cameras aimed straight forward)")
        if self.reference_camera is not None and not 0 <= self.reference_camera < self.camera_count:
            raise ConfigError(f"reference camera {self.reference_camera} is not one of the rig's "
                              f"{self.camera_count} cameras (0..{self.camera_count - 1})")

    def _holes(self) -> int:
        if self.preset == "file":
            return len(self.specs)
        preset = RIG_PRESET_TABLE[self.preset]
        if preset.holes == "grid":
            rows, cols = preset.grid or (self.grid_rows, self.grid_cols)
            return rows * cols
        return len(RIG_PRESETS[preset.holes]())

    @property
    def camera_count(self) -> int:
        """How many cameras the rig has: ``cameras``, or every hole of the layout."""
        return self.cameras if self.cameras is not None else self._holes()

    @property
    def spacing_m(self) -> float:
        """The grid's camera spacing (rig files place their cameras themselves)."""
        return self.pitch_m if self.pitch_m is not None else RIG_PRESET_TABLE.get(self.preset, _FILE).spacing_m

    @property
    def default_lens(self) -> LensConfig:
        return self.lens if self.lens is not None else RIG_PRESET_TABLE.get(self.preset, _FILE).lens

    @property
    def focal_length_m(self) -> float:
        """The default lens's focal length, m."""
        return self.default_lens.focal_length_m

    @property
    def aim_distance_m(self) -> float:
        """Where on the rig's axis the cameras aim, m (``inf``: straight forward)."""
        if self.converge_m is not None:
            return self.converge_m
        return self.object_distance_m if RIG_PRESET_TABLE.get(self.preset, _FILE).converge else math.inf

    @property
    def pixel_pitch_at_resolution_m(self) -> float:
        """Pixel pitch when rendering below the native 640 px width (same field of view)."""
        return self.pixel_pitch_m * NATIVE_RESOLUTION[0] / self.resolution[0]


_FILE = RigPreset("file", MOUNT_PITCH_M, LensConfig(), False)  # a rig file's defaults: its own lens, no aim


def check_exposure(exposure_s: float, fps: float, what: str) -> None:
    """An exposure is a positive multiple of 205 µs that fits in a frame period (CVPR04 §3.1)."""
    if not math.isfinite(exposure_s):
        raise ConfigError(f"{what} {exposure_s} s is not a finite number; use a multiple of 205 µs, "
                          f"e.g. --exposure {HIGH_SPEED_EXPOSURE_S:.6g}")
    steps = exposure_s / EXPOSURE_STEP_S
    if exposure_s <= 0 or abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        raise ConfigError(f"{what} {exposure_s:g} s is not a positive multiple of 205 µs; "
                          f"use e.g. {'--exposure ' if what == 'exposure' else ''}{max(1, round(steps)) * EXPOSURE_STEP_S:.6g}")
    if exposure_s > 1.0 / fps + 1e-12:
        raise ConfigError(f"{what} {exposure_s:g} s is longer than the frame period {1 / fps:.6g} s")


@dataclass(frozen=True)
class TimingConfig:
    """Triggers, exposure and the electronic rolling shutter.

    ``row_time_s`` is the native sensor's (480-row) row time; rendering at a
    lower height bins rows, so a rendered row lasts ``row_time_s·480/height``
    and the frame still reads out over the same 24.6 ms (CVPR04 §4).

    Trigger error (CVPR04 §3.1: frequency-locked cameras, "accurate to within 200ns across the entire
    array"): each board fires at its commanded instant + a **fixed** board skew + a small per-trigger jitter.
    ``board_skew_max_s`` bounds how far any two boards' errors (skew + jitter) may differ; each board's skew
    is drawn once per capture, uniform in ±(``board_skew_max_s``/2 − ``trigger_jitter_s``), and each trigger's
    jitter uniform in ±``trigger_jitter_s``, so two boards never differ by more than ``board_skew_max_s``.
    """

    fps: float = FRAME_RATE_HZ
    order: str = "adjacent"
    exposure_s: float = HIGH_SPEED_EXPOSURE_S
    row_time_s: float = NATIVE_ROW_TIME_S
    shutter: str = "rolling"
    board_skew_max_s: float = TRIGGER_ACCURACY_S  #: bound on any two boards' trigger errors' difference, s
    trigger_jitter_s: float = TRIGGER_JITTER_S  #: per-trigger jitter half-width (uniform), s
    phase_offsets_s: tuple[float, ...] = ()
    exposures_s: tuple[float, ...] = ()  #: per camera index (empty: ``exposure_s`` for every camera)
    trigger: str = "staggered"  #: "staggered" (slot k at k/h: CVPR04 §3.2) or "synchronous" (every camera at once)

    def __post_init__(self) -> None:
        if self.trigger not in TRIGGERS:
            raise ConfigError(f"unknown trigger {self.trigger!r}; choose one of: {', '.join(TRIGGERS)}")
        if self.order not in FIRING_ORDERS:
            raise ConfigError(f"unknown firing order {self.order!r}; choose one of: {', '.join(FIRING_ORDERS)}")
        if self.shutter not in ("rolling", "global"):
            raise ConfigError(f"unknown shutter {self.shutter!r}; choose 'rolling' or 'global'")
        if self.fps <= 0:
            raise ConfigError(f"fps {self.fps} must be positive")
        check_exposure(self.exposure_s, self.fps, "exposure")
        for k, e in enumerate(self.exposures_s):
            check_exposure(e, self.fps, f"camera {k}'s exposure")
        if self.row_time_s < 0 or self.trigger_jitter_s < 0 or self.board_skew_max_s < 0:
            raise ConfigError("row time, board skew and trigger jitter must be non-negative")
        if 2 * self.trigger_jitter_s > self.board_skew_max_s:
            raise ConfigError(f"trigger jitter ±{self.trigger_jitter_s:g} s alone can exceed the board skew bound "
                              f"{self.board_skew_max_s:g} s between two boards; use a jitter of at most "
                              f"{self.board_skew_max_s / 2:g} s")

    def camera_exposure_s(self, camera: int) -> float:
        """Camera ``camera``'s exposure, s."""
        return self.exposures_s[camera] if self.exposures_s else self.exposure_s

    def camera_timing(self, n: int) -> tuple[CameraTiming, ...]:
        """Every camera's exposure and trigger phase as rendered, by camera index: the one place they are
        resolved (per-camera ``exposures_s`` over ``exposure_s``; ``phase_offsets_s`` shifted together so that
        the earliest is 0 and no trigger precedes t = 0). The render records them in its manifest."""
        if self.exposures_s and len(self.exposures_s) != n:
            raise ConfigError(f"exposures_s has {len(self.exposures_s)} entries for {n} cameras")
        if self.phase_offsets_s and len(self.phase_offsets_s) != n:
            raise ConfigError(f"phase_offsets_s has {len(self.phase_offsets_s)} entries for {n} cameras")
        phases = self.phase_offsets_s or (0.0,) * n
        lead = max(0.0, -min(phases))
        return tuple(CameraTiming(self.camera_exposure_s(k), float(p) + lead) for k, p in enumerate(phases))

    def with_exposure(self, exposure_s: float) -> TimingConfig:
        """This timing with every camera at ``exposure_s`` (per-camera exposures dropped): what a capture at
        one commanded exposure (``camarray run --overlap K``'s low-light captures, say) must use, so that a rig
        file's own exposures cannot silently survive it."""
        return dataclasses.replace(self, exposure_s=exposure_s, exposures_s=())

    @property
    def shortest_exposure_s(self) -> float:
        return min(self.exposures_s) if self.exposures_s else self.exposure_s

    @property
    def board_skew_half_width_s(self) -> float:
        """Each board's fixed skew is uniform in ± this: what the bound leaves after the jitter."""
        return max(0.0, self.board_skew_max_s / 2 - self.trigger_jitter_s)

    @property
    def exposure_steps(self) -> int:
        return round(self.exposure_s / EXPOSURE_STEP_S)


@dataclass(frozen=True)
class RenderConfig:
    """Monte Carlo and time-sampling settings.

    ``max_motion_px`` bounds how far any image point may move between two time
    samples of an exposure: the number of time bins adapts to the scene's speed.
    One pixel suffices because each sample also integrates the pixel's box
    footprint: an edge moving 12 px during an exposure matched its analytic
    time integral within the Monte Carlo noise (max error 0.006 on a 0.8
    step, vs 0.0076 at 0.05 px; ``tests/test_render.py``).
    ``gt_exposure_s`` defaults to 1/h (one high-speed frame time).
    ``integrator``: ``direct`` (default; every emitter sampled at every shading point, one bounce:
    :mod:`simulator.integrator`, 6× less noise than ``path`` at equal spp) or ``path`` (Mitsuba's path
    tracer to ``max_depth``).

    Static-pixel reuse (:mod:`simulator.static_mask`): with ``static_reuse`` on, the pixels whose radiance the
    scene's motion can change by at most ``static_tolerance`` (linear radiance, Mitsuba units) are rendered
    once per camera, at ``static_spp`` samples (None: min(frames × spp, max(spp, ground-truth spp)) — as many
    samples as the truth's, never more than rendering every frame would have spent), and written into every frame.
    The default tolerance, 10⁻³, is 0.15 % of the fan and balloon scenes' white level at the subject
    (0.65); it passes the fan's occlusion of the ambient behind it
    (≤ 3·10⁻⁴) and stops every shadow the moving objects cast from the area lights.

    Static-light reuse (``static_light_reuse``, with static-pixel reuse; issue 28, item 2): at a dynamic pixel
    that no moving object can cover — its primary hit is static, only its lighting changes
    (:func:`simulator.static_mask.dynamic_causes`) — the light of the emitters that no moving object can hide
    there (together below ε, the mask's own guarantee), and the light seen directly, is rendered once with the
    static pixels; only the hideable emitters' light is time-sliced (by their shadow rays alone where the
    surface has no delta lobe), and the two add up. Off by default: on the fan it is slower
    (README, "Benchmarks": the once-per-take part costs more than the per-instant savings).
    """

    spp: int = 4
    integrator: str = "direct"
    max_depth: int = 4
    max_motion_px: float = 1.0
    variant: str = DEFAULT_VARIANT
    batch_pixels: int = 1 << 18
    gt_exposure_s: float | None = None
    gt_spp: int | None = None
    static_reuse: bool = True
    static_tolerance: float = 1e-3
    static_spp: int | None = None
    static_light_reuse: bool = False
    #: write, beside every camera frame, its ground truth (``ground_truth/cameras/``): each pixel's z-depth and
    #: object id at its own row's mid-exposure, and its motion vector to ``motion_to_s`` (None: one frame
    #: period later); traced in row bands short enough that the scene moves ≤ ``truth_band_motion_px``
    camera_truth: bool = False
    motion_to_s: float | None = None
    truth_band_motion_px: float = 0.25
    #: ZIP every EXR the render writes (:data:`simulator.capture.EXR_COMPRESSION`): the truth's frames to 0.65 of
    #: their size, the camera frames' noise to 0.97, for about 3× the write time; default uncompressed
    small_files: bool = False

    def __post_init__(self) -> None:
        if not (self.truth_band_motion_px > 0 and math.isfinite(self.truth_band_motion_px)):
            raise ConfigError(f"truth_band_motion_px {self.truth_band_motion_px!r} must be a positive number of pixels")
        if self.motion_to_s is not None and not math.isfinite(self.motion_to_s):
            raise ConfigError(f"motion_to_s {self.motion_to_s!r} must be an instant in seconds (or left out)")
        if not (self.static_tolerance >= 0 and math.isfinite(self.static_tolerance)):
            raise ConfigError(f"--static-tolerance {self.static_tolerance!r} must be a non-negative radiance "
                              "(0 gives the strictly conservative mask)")
        if self.static_light_reuse and not self.static_reuse:
            raise ConfigError("static_light_reuse reuses the static lights of dynamic pixels and needs static-pixel "
                              "reuse: drop --no-static-reuse (static_reuse = false) or --static-light-reuse")
        if self.static_spp is not None and self.static_spp < 1:
            raise ConfigError(f"static_spp {self.static_spp} must be at least 1 (leave it out for the default)")
        if self.spp < 1:
            raise ConfigError(f"--spp {self.spp} must be at least 1")
        most = max(self.spp, self.gt_spp or 4 * self.spp, self.static_spp or 0)
        if most * self.batch_pixels >= MAX_LANES:  # a render call is batch_pixels × spp lanes at most
            raise ConfigError(f"--spp {self.spp} (or --gt-spp) is too many samples: one render call of "
                              f"{self.batch_pixels} pixels would exceed Dr.Jit's 2³² lanes; use --spp ≤ "
                              f"{(MAX_LANES - 1) // self.batch_pixels // 4}")
        if self.gt_spp is not None and self.gt_spp < 1:
            raise ConfigError(f"--gt-spp {self.gt_spp} must be at least 1 (leave it out for 4×spp)")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"--integrator {self.integrator!r} is not one of {', '.join(INTEGRATORS)}")
        if self.max_motion_px <= 0:
            raise ConfigError("max_motion_px must be positive")
        if self.gt_exposure_s is not None and self.gt_exposure_s <= 0:
            raise ConfigError("ground-truth exposure must be positive")


@dataclass(frozen=True)
class CaptureConfig:
    """Everything one ``camarray render`` needs; saved verbatim in the manifest."""

    scene: str = "fan"
    scene_params: dict = field(default_factory=dict)
    duration_s: float = 1.0 / FRAME_RATE_HZ
    seed: int = 0
    rig: RigConfig = field(default_factory=RigConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    gt_times_s: tuple[float, ...] = ()
    #: render only these cameras' frames (indices; empty: every camera). The whole rig is still planned, drawn
    #: and recorded, so a take of a few cameras is of the same physical cameras as a take of all of them.
    only_cameras: tuple[int, ...] = ()
    #: render only these frame indices of each kept camera (empty: all): with ``only_cameras``, one part of a
    #: capture rendered in parts (:mod:`simulator.parts`)
    only_frames: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        n = self.rig.camera_count
        if any(k < 0 for k in self.only_frames):
            raise ConfigError(f"only_frames: frame indices must be non-negative, not {min(self.only_frames)}")
        strays = [k for k in self.only_cameras if not 0 <= k < n]
        if strays:
            raise ConfigError(f"only_cameras: camera {strays[0]} is not one of the rig's {n} cameras (0..{n - 1})")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise ConfigError(f"--duration {self.duration_s} must be a positive number of seconds")
        if self.seed < 0:
            raise ConfigError(f"--seed {self.seed} must be non-negative")
        outside = [t for t in self.gt_times_s if not 0 <= t < self.duration_s]
        if outside:
            raise ConfigError(f"--gt-times {outside[0]:g} s lies outside the capture [0, {self.duration_s:g}) s; "
                              "give instants within --duration")


def to_dict(cfg) -> dict:
    """A config as plain JSON-able data."""
    return dataclasses.asdict(cfg)


def _plain(values: dict) -> dict:
    """JSON lists back to tuples."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}


def _lens(d: dict | None) -> LensConfig | None:
    return None if d is None else LensConfig(**d)


def rig_config_from_dict(d: dict) -> RigConfig:
    """The inverse of :func:`to_dict` for a :class:`RigConfig` (``rig.json``'s ``config``)."""
    d = dict(d)
    if "focal_length_m" in d:  # manifests before rig files: one lens, its focal length a field of the rig
        focal = d.pop("focal_length_m")
        if d.get("lens") is None and focal != FOCAL_LENGTH_M:
            d["lens"] = {**to_dict(LensConfig()), "focal_length_m": focal}
    if d.get("pitch_m") == MOUNT_PITCH_M and d.get("preset") in ("stanford-52", "grid"):
        d["pitch_m"] = None  # the same rig: its preset's spacing
    specs = tuple(CameraSpec(**{**c, "position_m": tuple(c["position_m"]), "lens": _lens(c.get("lens"))})
                  for c in d.pop("specs", ()))
    lens = _lens(d.pop("lens", None))
    return RigConfig(**_plain(d), lens=lens, specs=specs)


def capture_config_from_dict(d: dict) -> CaptureConfig:
    """The inverse of :func:`to_dict` for a :class:`CaptureConfig` (e.g. a manifest's ``config``)."""
    timing = _plain(d["timing"])
    if "board_skew_max_s" not in timing and "trigger_jitter_s" in timing:
        # manifests before version 3: the jitter was the whole trigger error, independent per trigger, so two
        # boards differed by up to 2·jitter; that is this bound with no board skew, which replays their draws
        timing["board_skew_max_s"] = 2 * timing["trigger_jitter_s"]
    render = _plain(d["render"])
    render.setdefault("static_reuse", False)  # manifests before version 4 time-sliced every pixel
    nested = {"rig": rig_config_from_dict(d["rig"]), "timing": TimingConfig(**timing),
              "render": RenderConfig(**render)}
    return CaptureConfig(**_plain({k: v for k, v in d.items() if k not in nested}), **nested)
