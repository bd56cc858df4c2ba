"""Where the calibration targets stand and how big they are, for the rig and object plane they calibrate.

The built-in targets (the defaults of :mod:`scenes.targets`) are sized for the 3 m object plane of
CVPR04 §3.3: there the 12×9 checkerboard of 70 mm squares covers the central third of every view. At another
``--distance`` the operator uses the same targets made to that distance's scale — every length times
distance / 3 m (:func:`target_scale`) — so that each target fills the same part of every view and its squares
and patches cover the same number of pixels as at 3 m, where calibration is tested. A fixed-size board does
not: at 2 m the near board of plane + parallax (1.2 m away) is wider than the view (0.84 m of squares in a
0.79 m view), at 1.5 m the board at the object plane leaves the outer cameras' views, and at 6 m its squares
are 5.6 px at 320×240 (``tests/test_target_placement.py``).

The near board of plane + parallax is the same board, nearer: at the nearest of :data:`NEAR_TARGET_FRACTIONS`
of the object distance where every camera of the rig *as designed* sees all of it — every inner corner at least
:data:`BOARD_MARGIN_SQUARES` from its frame's edge, with the mount's nominal positions and aims and the lens's
nominal focal length (what the operator knows; not the cameras as built). The nearer the board, the larger
the parallax that measures the cameras' positions; the farther, the more of the views it fits. Where no
fraction fits every camera (a splayed rig), the one that fits the most, the nearest of those. The reference
camera must see both boards whole, or the rig cannot be calibrated: :func:`target_scenes` says so before
anything is rendered, and what to change.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from common.errors import ConfigError
from scenes.targets import (
    CheckerboardConfig,
    ColorCheckerConfig,
    WhiteCardConfig,
    checkerboard_corners_world,
)
from simulator.config import RigConfig
from simulator.constants import OBJECT_DISTANCE_M
from simulator.rig import Camera, build_rig

__all__ = ["target_scale", "target_scenes", "near_fraction", "corner_margins_squares", "reference_camera",
           "TARGET_DESIGN_DISTANCE_M",
           "NEAR_TARGET_FRACTIONS", "BOARD_MARGIN_SQUARES", "SIZE_DECIMALS"]

#: the object distance the built-in targets are sized for, m (CVPR04 §3.3's 3 m plane: the checkerboard
#: covers the central third of every view there)
TARGET_DESIGN_DISTANCE_M = OBJECT_DISTANCE_M
#: where the near board may stand, as fractions of the object distance, nearest first: 0.6 gives 7 px of
#: parallax per 33 mm of camera offset at 640×480 and 3 m (and at 1.5 m with 0.75); past 0.8 the parallax is
#: under half of 0.6's
NEAR_TARGET_FRACTIONS = (0.6, 0.65, 0.7, 0.75, 0.8)
#: a board is in a camera's view when each of its inner corners is at least this many of its squares (as
#: imaged) from the frame's edge: the outer squares whole. The detector found every near board at 1.01
#: squares (all 52 cameras at 3 m) and every one of the 96-camera SIG05 rig (results/calibration*/)
BOARD_MARGIN_SQUARES = 1.0
SIZE_DECIMALS = 4  #: target sizes are made to 0.1 mm (rounded to this many decimals of a metre)


def target_scale(object_distance_m: float) -> float:
    """The targets' scale for an object plane ``object_distance_m`` [m] away: 1 at 3 m."""
    return object_distance_m / TARGET_DESIGN_DISTANCE_M


def _scaled(cls, names: tuple[str, ...], scale: float) -> dict:
    """The fields ``names`` of the target config ``cls``, its defaults times ``scale`` (m, to 0.1 mm)."""
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    out = {}
    for name in names:
        v = defaults[name]
        out[name] = ([round(x * scale, SIZE_DECIMALS) for x in v] if isinstance(v, tuple)
                     else round(v * scale, SIZE_DECIMALS))
    return out


def corner_margins_squares(cameras, corners_m: np.ndarray, pattern: tuple[int, int],
                           resolution: tuple[int, int]) -> np.ndarray:
    """Per camera, how far inside its frame the board's inner corners ``corners_m`` ((N, 3), m, row-major with
    ``pattern`` = (columns, rows)) lie: the nearest corner's distance to the frame's edge in the board's
    squares as that camera images them (negative: outside)."""
    w, h = resolution
    out = []
    for cam in cameras:
        uv = cam.project(corners_m)
        grid = uv.reshape(pattern[1], pattern[0], 2)
        square_px = np.mean(np.linalg.norm(np.diff(grid, axis=1), axis=-1))
        edge = np.min(np.stack([uv[:, 0], w - uv[:, 0], uv[:, 1], h - uv[:, 1]]))
        out.append(edge / square_px)
    return np.array(out)


def _designed(rig: RigConfig) -> tuple[tuple[Camera, ...], int]:
    """The rig's cameras as designed (no manufacturing variation: nothing is drawn) and its reference."""
    nominal = build_rig(dataclasses.replace(rig, variation=False), np.random.default_rng(0))
    return nominal.cameras, nominal.reference


def reference_camera(rig: RigConfig) -> int:
    """The rig's reference camera (the one every camera is calibrated to), by the mount's design: known before
    anything is rendered."""
    return _designed(rig)[1]


def _board_margins(cameras, resolution: tuple[int, int], distance_m: float, square_m: float) -> np.ndarray:
    """:func:`corner_margins_squares` of the default board (12×9 squares) of ``square_m`` at ``distance_m``."""
    board = CheckerboardConfig(distance_m=distance_m, square_m=square_m)
    pattern = tuple(n - 1 for n in board.squares)
    return corner_margins_squares(cameras, checkerboard_corners_world(board), pattern, resolution)


def near_fraction(rig: RigConfig, square_m: float) -> float:
    """Where the near board of ``square_m`` squares stands, as a fraction of the rig's object distance (see
    the module's docstring). Raises :class:`ConfigError` when the reference camera sees it at none."""
    cameras, ref = _designed(rig)
    d = rig.object_distance_m
    seen = []
    for f in NEAR_TARGET_FRACTIONS:
        inside = _board_margins(cameras, rig.resolution, d * f, square_m) >= BOARD_MARGIN_SQUARES
        if inside.all():
            return f
        seen.append((int(inside.sum()) if inside[ref] else -1, f))
    best, f = max(seen, key=lambda s: (s[0], -s[1]))
    if best < 0:
        offset = np.linalg.norm(cameras[ref].center_m[:2])
        raise ConfigError(f"the reference camera {ref} ({offset:.3f} m off the rig's axis) cannot see the whole "
                          f"near checkerboard of plane + parallax anywhere from {NEAR_TARGET_FRACTIONS[0]} to "
                          f"{NEAR_TARGET_FRACTIONS[-1]} × --distance {d:g} m; give a larger --distance, or a rig "
                          "file whose reference (reference = N) is a camera nearer the rig's centre")
    return f


def target_scenes(rig: RigConfig) -> dict[str, tuple[str, dict]]:
    """Each calibration target's scene and parameters for ``rig``: sized for its object distance
    (:func:`target_scale`), the near board placed by :func:`near_fraction`. The white card only grows: it must
    cover the centre third of every camera, which at a nearer plane the cameras' offsets (fixed in metres) move
    farther across it — the 3 m card covers them at 1.5 m. The light box (``flat``) is 12 m across: it fills
    every view at any distance as it is."""
    d = rig.object_distance_m
    s = target_scale(d)
    board = _scaled(CheckerboardConfig, ("square_m",), s)
    cameras, ref = _designed(rig)
    if _board_margins(cameras, rig.resolution, d, board["square_m"])[ref] < BOARD_MARGIN_SQUARES:
        raise ConfigError(f"the reference camera {ref} does not see the whole checkerboard on the rig's axis at "
                          f"the object plane ({d:g} m): its view is turned away from it (a splayed rig?); camarray "
                          "calibrate needs a reference that looks at the axis: a rig file whose reference "
                          "(reference = N) does")
    return {
        "checkerboard": ("checkerboard", board),
        "colorchecker": ("colorchecker", _scaled(ColorCheckerConfig, ("patch_m", "gap_m"), s)),
        "white": ("white", _scaled(WhiteCardConfig, ("size_m",), max(s, 1.0))),
        "checkerboard-near": ("checkerboard", {**board,
                                               "distance_m": d * near_fraction(rig, board["square_m"])}),
        "flat": ("flat", {}),
    }
