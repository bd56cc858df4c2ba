"""Static calibration targets at the object plane, facing the array, lit uniformly.

Each target lies on the plane z = ``distance_m`` that the caller gives (see
:func:`scenes.make_scene`); its configs have no default depth.

* :func:`make_checkerboard` — black/white squares (nearest-filtered texture,
  one texel per square) with a white border; corners from
  :func:`checkerboard_corners_world`.
* :func:`make_colorchecker` — the 24-patch ColorChecker (colour-science
  reference data) on a dark board; patches from :func:`colorchecker_patches`.
* :func:`make_white_card` — a uniform white card.
* :func:`make_flat_field` — a light box; :func:`make_lens_chart` — the light box behind tilted black squares
  (slanted edges and glare).
* :func:`make_registration_wall` — a wall painted with fractal texture, filling every view of a splayed rig
  at its depth: what a fixed mount is registered on once (SIG05 §4.1's cameras are rigidly mounted).

Each sits in front of a plain grey wall ``WALL_BEHIND_M`` behind it (the wall and
the lights move with the target). Ids:
target 1, wall 2 (checkerboard, white card); patches 1, board 2, wall 3
(ColorChecker).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from types import ModuleType

import numpy as np

from .backdrop import make_backdrop
from .base import AreaLight, Material, Scene, SceneObject, check_subject_distance
from .geometry import merge, rectangle
from .lighting import uniform_lights

__all__ = [
    "CheckerboardConfig",
    "ColorCheckerConfig",
    "WhiteCardConfig",
    "make_checkerboard",
    "make_colorchecker",
    "make_white_card",
    "checkerboard_corners_world",
    "colorchecker_patches",
    "COLORCHECKER_NAME",
    "FlatFieldConfig",
    "make_flat_field",
    "LensChartConfig",
    "make_lens_chart",
    "RegistrationWallConfig",
    "make_registration_wall",
]

BLACK, WHITE = 0.05, 0.85  # reflectance of printed black / matte white paper (typical)
BOARD_REFLECTANCE = 0.03  # ColorChecker's black board (X-Rite: near-black, ≈ 3 %)
WALL_RGB = (0.3, 0.3, 0.3)  # plain grey wall behind the targets (reflectance)
WALL_BEHIND_M = 1.5  # m, wall distance behind the target plane
BOARD_BEHIND_M = 0.002  # m, ColorChecker board behind its patches (no z-fighting)
TARGET_WHITE_LEVEL = 0.6  # linear radiance of a white Lambertian at the target (+ ambient)
COLORCHECKER_NAME = "ColorChecker24 - After November 2014"  # colour-science data set
COLORCHECKER_GRID = (6, 4)  # (columns, rows)


def _colour() -> ModuleType:
    """Import colour-science without its "Matplotlib not available" usage warning."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message='"Matplotlib" related API')
        import colour
    return colour


def _scene(name: str, distance_m: float, objects: list[SceneObject]) -> Scene:
    """``objects`` (a target at depth ``distance_m`` [m]) before the grey wall, lit uniformly."""
    wall = make_backdrop(distance_m + WALL_BEHIND_M, textured=False, rgb=WALL_RGB,
                         object_id=max(o.object_id for o in objects) + 1, name="wall")
    lights = uniform_lights((0.0, 0.0, distance_m), TARGET_WHITE_LEVEL)
    return Scene(name, [*objects, wall], lights, distance_m=distance_m)


@dataclass(frozen=True, kw_only=True)
class CheckerboardConfig:
    """``squares`` = (columns, rows); ``square_m`` side [m]; border in squares; ``distance_m`` (required)
    the board's depth [m], the caller's object plane. Keyword-only.

    The default 0.84 m × 0.63 m board covers the central third of every camera's view at the rig's
    default 3 m object plane (the region the papers care about), so homographies are measured where they
    are used, not extrapolated. Its size does not follow ``distance_m``.
    """

    squares: tuple[int, int] = (12, 9)
    square_m: float = 0.07
    distance_m: float
    border_squares: int = 1

    def __post_init__(self) -> None:
        check_subject_distance("checkerboard", self.distance_m)


def checkerboard_texture(cfg: CheckerboardConfig) -> np.ndarray:
    """(rows + 2b, cols + 2b, 3) float32 texture, one texel per square; top-left square black."""
    nx, ny = cfg.squares
    b = cfg.border_squares
    i, j = np.mgrid[0:ny, 0:nx]
    tex = np.full((ny + 2 * b, nx + 2 * b), WHITE, np.float32)
    tex[b:b + ny, b:b + nx] = np.where((i + j) % 2 == 0, BLACK, WHITE)
    return np.repeat(tex[:, :, None], 3, axis=2)


def make_checkerboard(cfg: CheckerboardConfig) -> Scene:
    """Checkerboard (id 1) centred on the axis at ``distance_m``, wall (id 2) behind."""
    nx, ny = cfg.squares
    b = cfg.border_squares
    mesh = rectangle((nx + 2 * b) * cfg.square_m, (ny + 2 * b) * cfg.square_m,
                     (0.0, 0.0, cfg.distance_m))
    mat = Material("diffuse", texture=checkerboard_texture(cfg), nearest=True)
    board = SceneObject("checkerboard", 1, mesh.vertices, mesh.faces, mat, uv=mesh.uv)
    return _scene("checkerboard", cfg.distance_m, [board])


def checkerboard_corners_world(cfg: CheckerboardConfig) -> np.ndarray:
    """((cols−1)·(rows−1), 3) inner-corner positions [m], OpenCV order.

    Row-major from the top-left as seen from the array: x (right) fastest, then
    y (down) — ``findChessboardCorners`` with pattern size (cols−1, rows−1).
    """
    nx, ny = cfg.squares
    x = (np.arange(1, nx) - nx / 2) * cfg.square_m
    y = (np.arange(1, ny) - ny / 2) * cfg.square_m
    yy, xx = np.meshgrid(y, x, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, cfg.distance_m)], 1)


@dataclass(frozen=True, kw_only=True)
class ColorCheckerConfig:
    """Patch side and gap [m]; ``distance_m`` (required) the patches' depth [m], the caller's object plane.
    Keyword-only."""

    patch_m: float = 0.08
    gap_m: float = 0.015
    distance_m: float

    def __post_init__(self) -> None:
        check_subject_distance("colorchecker", self.distance_m)


def colorchecker_patches(cfg: ColorCheckerConfig) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(name, linear-sRGB reflectance (3,), centre (3,) [m])`` for the 24 patches.

    Row-major from the top-left as seen from the array: 'dark skin' first; the
    last row holds the greys, white → black. xyY (D50) from colour-science →
    XYZ → Bradford D50 → D65 → linear sRGB, clipped to [0, 1].
    """
    colour = _colour()
    data = colour.CCS_COLOURCHECKERS[COLORCHECKER_NAME]
    names = list(data.data)
    xyz = colour.xyY_to_XYZ(np.array([data.data[n] for n in names]))
    rgb = colour.XYZ_to_RGB(xyz, "sRGB", illuminant=data.illuminant,
                            chromatic_adaptation_transform="Bradford", apply_cctf_encoding=False)
    rgb = np.clip(rgb, 0.0, 1.0)
    nc, nr = COLORCHECKER_GRID
    pitch = cfg.patch_m + cfg.gap_m
    out = []
    for k, name in enumerate(names):
        r, c = divmod(k, nc)
        centre = np.array([(c - (nc - 1) / 2) * pitch, (r - (nr - 1) / 2) * pitch, cfg.distance_m])
        out.append((name, rgb[k], centre))
    return out


def make_colorchecker(cfg: ColorCheckerConfig) -> Scene:
    """24 patches (id 1, one mesh, 6 × 4 nearest texture), dark board (id 2), wall (id 3)."""
    nc, nr = COLORCHECKER_GRID
    patches = colorchecker_patches(cfg)
    tex = np.stack([p[1] for p in patches]).reshape(nr, nc, 3).astype(np.float32)
    quads = []
    for k, (_, _, centre) in enumerate(patches):
        r, c = divmod(k, nc)
        q = rectangle(cfg.patch_m, cfg.patch_m, tuple(centre))
        # sample only the middle half of texel (r, c): immune to filtering at texel edges
        uv = np.column_stack([(c + 0.25 + 0.5 * q.uv[:, 0]) / nc, (r + 0.25 + 0.5 * q.uv[:, 1]) / nr])
        quads.append(q._replace(uv=uv))
    mesh = merge(*quads)
    patch_obj = SceneObject("colorchecker", 1, mesh.vertices, mesh.faces,
                            Material("diffuse", texture=tex, nearest=True), uv=mesh.uv)
    w = nc * cfg.patch_m + (nc + 1) * cfg.gap_m
    h = nr * cfg.patch_m + (nr + 1) * cfg.gap_m
    bm = rectangle(w, h, (0.0, 0.0, cfg.distance_m + BOARD_BEHIND_M))
    board = SceneObject("board", 2, bm.vertices, bm.faces,
                        Material("diffuse", rgb=(BOARD_REFLECTANCE,) * 3), uv=bm.uv)
    return _scene("colorchecker", cfg.distance_m, [patch_obj, board])


@dataclass(frozen=True, kw_only=True)
class WhiteCardConfig:
    """Card (width, height) [m], reflectance; ``distance_m`` (required) the card's depth [m], the caller's
    object plane. Keyword-only."""

    size_m: tuple[float, float] = (1.2, 0.9)
    reflectance: float = 0.9
    distance_m: float

    def __post_init__(self) -> None:
        check_subject_distance("white", self.distance_m)


def make_white_card(cfg: WhiteCardConfig) -> Scene:
    """Uniform diffuse card (id 1) at ``distance_m``, wall (id 2) behind."""
    mesh = rectangle(*cfg.size_m, (0.0, 0.0, cfg.distance_m))
    card = SceneObject("white_card", 1, mesh.vertices, mesh.faces,
                       Material("diffuse", rgb=(cfg.reflectance,) * 3), uv=mesh.uv)
    return _scene("white", cfg.distance_m, [card])


FLAT_RADIANCE = 0.35  #: the light box's radiance (linear): about 140 DN at the calibration exposure
FLAT_SIZE_M = 12.0  #: the light box's side, m: it fills the view of every camera of any rig in front of it


@dataclass(frozen=True, kw_only=True)
class FlatFieldConfig:
    """A uniform light box filling every view (a diffuser on a light panel): the flat-field target that
    measures each camera's vignetting. ``distance_m`` (required) its depth [m]; ``radiance`` (linear)."""

    radiance: float = FLAT_RADIANCE
    distance_m: float

    def __post_init__(self) -> None:
        check_subject_distance("flat", self.distance_m)
        if not self.radiance > 0:
            raise ValueError(f"scene 'flat': radiance {self.radiance!r} must be positive")


def make_flat_field(cfg: FlatFieldConfig) -> Scene:
    """One emitter of uniform radiance facing the array, nothing else (no ambient)."""
    light = AreaLight(center=(0.0, 0.0, cfg.distance_m), normal=(0.0, 0.0, -1.0), size_m=(FLAT_SIZE_M,) * 2,
                      radiance=(cfg.radiance,) * 3)
    return Scene("flat", [], [light], ambient=(0.0, 0.0, 0.0), distance_m=cfg.distance_m)


CHART_SQUARE_M = 0.03  #: the lens chart's black squares, m: 80 px across in a 50 mm camera at 3 m
CHART_PITCH_M = 0.06  #: their pitch, m: every 0.24 × 0.18 m view of a 50 mm camera at 3 m holds 6–12 whole squares
CHART_TILT_DEG = 5.0  #: their tilt: ISO 12233's slanted edge (a few degrees off the pixel grid)
CHART_EXTENT_M = 3.0  #: the side of the chart's square field of squares, m
CHART_IN_FRONT_M = 0.005  #: the squares hang this far in front of the light box, m


@dataclass(frozen=True, kw_only=True)
class LensChartConfig:
    """The light box behind a grid of opaque black squares tilted by ``tilt_deg``: the slanted-edge chart that
    measures each camera's sharpness (ISO 12233) and its veiling glare (no light comes from a square: what a
    camera reads inside one is glare). ``distance_m`` (required) its depth [m]."""

    distance_m: float
    radiance: float = FLAT_RADIANCE
    square_m: float = CHART_SQUARE_M
    pitch_m: float = CHART_PITCH_M
    tilt_deg: float = CHART_TILT_DEG
    extent_m: float = CHART_EXTENT_M

    def __post_init__(self) -> None:
        check_subject_distance("lens-chart", self.distance_m)
        if not 0 < self.square_m < self.pitch_m < self.extent_m:
            raise ValueError(f"scene 'lens-chart': need 0 < square_m ({self.square_m}) < pitch_m ({self.pitch_m}) "
                             f"< extent_m ({self.extent_m})")


def make_lens_chart(cfg: LensChartConfig) -> Scene:
    """The light box of :func:`make_flat_field` with the black squares (id 1) just in front of it."""
    from .geometry import rigid_transform, rotation_about_axis, transform_mesh  # noqa: PLC0415

    box = make_flat_field(FlatFieldConfig(radiance=cfg.radiance, distance_m=cfg.distance_m))
    n = int(cfg.extent_m / cfg.pitch_m)
    centres = (np.arange(n) - (n - 1) / 2) * cfg.pitch_m
    turn = rotation_about_axis((0.0, 0.0, 1.0), np.deg2rad(cfg.tilt_deg))
    z = cfg.distance_m - CHART_IN_FRONT_M
    squares = merge(*[transform_mesh(rectangle(cfg.square_m, cfg.square_m), rigid_transform(turn, (x, y, z)))
                      for y in centres for x in centres])
    chart = SceneObject("squares", 1, squares.vertices, squares.faces, Material("diffuse", rgb=(0.0, 0.0, 0.0)))
    return Scene("lens-chart", [chart], box.lights, ambient=(0.0, 0.0, 0.0), distance_m=cfg.distance_m)


WALL_FIELD_DEG = (60.0, 36.0)  #: the registration wall's extent seen from the rig, degrees (every splayed rig here:
#: sig05-mosaic-10 spans ≈ 50° × 25°)
WALL_TEXELS = 2400  #: texels per distance_m: 5 cm at 120 m, 3.4 of the mosaic cameras' pixels (8065 px focal length)
WALL_ALBEDO = (0.15, 0.75)  #: the paint's reflectance range (the fractal's 0 … 1)
WALL_SEED = 20050704  #: fixed: the wall is the same in every run
WALL_ROUGHNESS = 1.0  #: every octave of the wall's fractal as strong as the coarser one (the vista's: 0.8)


@dataclass(frozen=True, kw_only=True)
class RegistrationWallConfig:
    """A plane at ``distance_m`` (required) facing the array, painted grey with fractal noise and spots (detail
    at every scale, never repeating), lit only by a uniform sky of ``sky_level`` (linear radiance): its mean
    radiance is about the light box's (``FLAT_RADIANCE``), so the flat field's exposure reads it mid-range.
    In the field, a textured facade or a projected pattern at the scene's depth; here, what every camera of a
    splayed telephoto rig can be registered on, the sky-only views included."""

    distance_m: float
    sky_level: float = 0.68

    def __post_init__(self) -> None:
        check_subject_distance("registration-wall", self.distance_m)
        if not self.sky_level > 0:
            raise ValueError(f"scene 'registration-wall': sky_level {self.sky_level!r} must be positive")


def registration_wall_texture(aspect: tuple[float, float]) -> np.ndarray:
    """(H, W, 3) float32 grey reflectance, :data:`WALL_TEXELS` × ``aspect`` wide; read-only: fractal noise of
    equal contrast at every scale (:data:`WALL_ROUGHNESS`), equalised over the paint's range, under dark and
    pale spots — distinct detail from 2 texels up wherever a camera looks."""
    import cv2  # noqa: PLC0415

    from .textures import fractal_noise, scatter_spots  # noqa: PLC0415

    rng = np.random.default_rng(WALL_SEED)
    shape = (round(WALL_TEXELS * aspect[1]), round(WALL_TEXELS * aspect[0]))
    noise = cv2.equalizeHist(np.round(255 * fractal_noise(shape, rng, WALL_ROUGHNESS)).astype(np.uint8)) / 255.0
    lo, hi = WALL_ALBEDO
    img = (lo + (hi - lo) * noise)[..., None].astype(np.float32)
    scatter_spots(img, rng, 4.0, 1.0, 200.0)  # a spot of up to 4 texels per 200 texels²
    out = np.repeat(np.clip(img, 0.02, 0.95), 3, -1).astype(np.float32)
    out.setflags(write=False)
    return out


def make_registration_wall(cfg: RegistrationWallConfig) -> Scene:
    """The painted wall (id 1) under a uniform sky (the scene's ambient); no lights, no shadows."""
    size = tuple(2 * np.tan(np.radians(a / 2)) for a in WALL_FIELD_DEG)  # per metre of depth
    mesh = rectangle(size[0] * cfg.distance_m, size[1] * cfg.distance_m, (0.0, 0.0, cfg.distance_m))
    wall = SceneObject("wall", 1, mesh.vertices, mesh.faces,
                       Material("diffuse", texture=registration_wall_texture(size)), uv=mesh.uv)
    return Scene("registration-wall", [wall], [], ambient=(cfg.sky_level,) * 3, distance_m=cfg.distance_m)
