"""The calibration targets place themselves for the rig and the object distance they calibrate (issue 25).

Geometry only, nothing rendered: every target of ``camarray calibrate`` (as :func:`target_captures` sets it up)
projected through the true rig of its capture, at object distances from 1.5 m to 6 m, on the 52-camera rig
and on the issue's ``--cameras 20 --order distant`` rig at 320×240. The board that failed: at ``--distance 2``
the near checkerboard of plane + parallax, 0.84 m of 70 mm squares 1.2 m away, was wider than the 0.79 m view.
"""

import dataclasses
import json
import subprocess

import numpy as np
import pytest
from conftest import CAMARRAY_CLI, SMALL_RIG

from camarray.apps.calibration.placement import near_fraction, target_scenes
from camarray.apps.calibration.run import target_captures
from camarray.cli import build_parser, capture_config_from_args
from common.errors import ConfigError
from pipeline.calibration.calibrate import CHECKERBOARD_CORNERS, CHECKERBOARD_SQUARE_M
from pipeline.regions import CENTRE_FRACTION
from scenes import scene_config
from scenes.targets import (
    FLAT_SIZE_M,
    CheckerboardConfig,
    checkerboard_corners_world,
    colorchecker_patches,
)
from simulator.capture import plan_capture
from simulator.config import RigConfig

DISTANCES_M = (1.5, 2.0, 3.0, 4.0, 6.0)  #: the issue's range of object distances
RIGS = {  # the rig options of `camarray render/run …`
    "stanford-52": [],
    "20-distant-320": ["--cameras", "20", "--order", "distant", "--resolution", "320x240"],
}
#: a board is seen when every inner corner is at least one of its squares (as imaged) inside the frame: its
#: outer squares whole (the detector then found every board: 52 cameras at 3 m, results/calibration/)
BOARD_MARGIN_SQUARES = 1.0
#: the near board's share of the cameras that must see it, as built (their drawn aims and principal points
#: move it by up to 0.25 of its squares from the design that placed it)
NEAR_SEEN_SHARE = 0.9
#: the ColorChecker's patches are imaged within this factor of their size at 3 m, where it is found at
#: 320×240 (tests/test_calibration.py) and not at 192×144
PATCH_SIZE_TOLERANCE = 0.1


def _base(rig_args: list[str], distance_m: float):
    """The capture that ``camarray calibrate`` calibrates the rig of (the white card, as tests/conftest.py's
    calibrated rig: the fan scene refuses 6 m, behind its backdrop)."""
    args = build_parser()[0].parse_args(["render", "white", *rig_args, "--distance", str(distance_m), "--out", "unused"])
    return capture_config_from_args(args)


def _frame_margin_px(uv: np.ndarray, resolution) -> float:
    w, h = resolution
    return float(np.min(np.stack([uv[:, 0], w - uv[:, 0], uv[:, 1], h - uv[:, 1]])))


def _board_margins(rig, board: CheckerboardConfig) -> np.ndarray:
    """Per camera of ``rig``: the board's nearest inner corner to the frame's edge, in the board's squares as
    that camera images them."""
    pattern = CHECKERBOARD_CORNERS
    out = []
    for cam in rig.cameras:
        uv = cam.project(checkerboard_corners_world(board))
        square_px = np.mean(np.linalg.norm(np.diff(uv.reshape(pattern[1], pattern[0], 2), axis=1), axis=-1))
        out.append(_frame_margin_px(uv, rig.config.resolution) / square_px)
    return np.array(out)


def _on_plane(cam, pixels: np.ndarray, distance_m: float) -> np.ndarray:
    """Where the rays of ``pixels`` (N, 2) meet the plane z = ``distance_m``: (N, 2) x, y [m]."""
    q = np.c_[pixels, np.ones(len(pixels))] @ np.linalg.inv(cam.plane_matrix(distance_m)).T
    return q[:, :2] / q[:, 2:3]


def _targets(rig_args, distance_m):
    """Each target's scene config and the true rig its capture renders through."""
    out = {}
    for name, cfg in target_captures(_base(rig_args, distance_m)).items():
        out[name] = (scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params), plan_capture(cfg).rig)
    return out


def test_the_host_knows_the_default_board():
    """The host's own board (pipeline) is the scenes' default, which old target captures were rendered with."""
    board = CheckerboardConfig(distance_m=3.0)
    assert CHECKERBOARD_SQUARE_M == board.square_m
    assert CHECKERBOARD_CORNERS == tuple(n - 1 for n in board.squares)


@pytest.mark.parametrize("distance_m", DISTANCES_M)
@pytest.mark.parametrize("rig_name", RIGS)
def test_every_target_is_seen_where_it_is_used(rig_name, distance_m):
    targets = _targets(RIGS[rig_name], distance_m)
    board, rig = targets["checkerboard"]
    assert board.distance_m == distance_m

    # the checkerboard at the object plane: whole in every camera (each camera's homography comes from it)
    margins = _board_margins(rig, board)
    assert margins.min() >= BOARD_MARGIN_SQUARES, (rig_name, distance_m, np.sort(margins)[:5])

    # the near board of plane + parallax: the same board, nearer; whole in the reference and in nearly all
    near, near_rig = targets["checkerboard-near"]
    assert near.square_m == board.square_m and near.squares == board.squares
    assert near.distance_m < distance_m
    margins = _board_margins(near_rig, near)
    assert margins[near_rig.reference] >= BOARD_MARGIN_SQUARES, (rig_name, distance_m, margins[near_rig.reference])
    seen = np.mean(margins >= BOARD_MARGIN_SQUARES)
    assert seen >= NEAR_SEEN_SHARE, (rig_name, distance_m, seen, np.sort(margins)[:5])

    # the ColorChecker: every patch whole in every camera, imaged as large as at 3 m
    chart, chart_rig = targets["colorchecker"]
    half = chart.patch_m / 2
    corners = np.array([c + [dx, dy, 0] for _, _, c in colorchecker_patches(chart)
                        for dx in (-half, half) for dy in (-half, half)])
    for cam in chart_rig.cameras:
        assert _frame_margin_px(cam.project(corners), chart_rig.config.resolution) > 0, (rig_name, distance_m)
    patch_px = chart_rig.cameras[chart_rig.reference].K[0, 0] * chart.patch_m / chart.distance_m
    at_3m = chart_rig.cameras[chart_rig.reference].K[0, 0] * 0.08 / 3.0  # the default chart at the default plane
    assert abs(patch_px / at_3m - 1) <= PATCH_SIZE_TOLERANCE, (rig_name, distance_m, patch_px, at_3m)

    # the white card fills the centre third of every camera (where its exposure sweep measures)
    card, card_rig = targets["white"]
    w, h = card_rig.config.resolution
    lo, hi = (1 - CENTRE_FRACTION) / 2, (1 + CENTRE_FRACTION) / 2
    centre = np.array([[w * a, h * b] for a in (lo, hi) for b in (lo, hi)])
    for cam in card_rig.cameras:
        xy = _on_plane(cam, centre, card.distance_m)
        assert np.all(np.abs(xy) <= np.array(card.size_m) / 2), (rig_name, distance_m, cam.index, xy)

    # the light box fills every camera's whole frame
    box, box_rig = targets["flat"]
    w, h = box_rig.config.resolution
    frame = np.array([[0, 0], [w, 0], [0, h], [w, h]], float)
    for cam in box_rig.cameras:
        assert np.all(np.abs(_on_plane(cam, frame, box.distance_m)) <= FLAT_SIZE_M / 2), (rig_name, distance_m)



def test_a_reference_that_cannot_see_the_near_board_names_what_to_set():
    """A rig whose reference is far off the axis of straight cameras, 1 m from the plane: the near board
    fits its view nowhere between 0.6 and 0.8 of the distance; the error (before anything is rendered) names
    what the user can change."""
    rig = RigConfig(preset="grid", grid_rows=1, grid_cols=12, reference_camera=0, object_distance_m=1.0)
    with pytest.raises(ConfigError, match=r"--distance.*reference = N"):
        near_fraction(rig, CHECKERBOARD_SQUARE_M / 3)
    assert near_fraction(dataclasses.replace(rig, reference_camera=None), CHECKERBOARD_SQUARE_M / 3) > 0
    # a splayed rig (the mosaic's): its reference looks away from the axis, where the boards stand
    with pytest.raises(ConfigError, match=r"reference = N"):
        target_scenes(RigConfig(preset="sig05-mosaic"))


@pytest.mark.slow
def test_the_small_rig_calibrates_at_2m(tmp_path):
    """The issue's distance end to end (about 35 s on 2 cores): the suite's small rig (tests/conftest.py, 2×3
    at 320×240) rendered and calibrated at ``--distance 2``. Every camera is calibrated, plane + parallax
    included, as accurately as at 3 m (tests/test_calibration.py's bounds), and the host records the board it
    was given (47 mm squares), not the 3 m board's."""
    def cli(*args):
        p = subprocess.run([*CAMARRAY_CLI, *args], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-3000:]

    d = tmp_path / "rig"
    cli("render", "white", *SMALL_RIG, "--distance", "2", "--spp", "1", "--gt-spp", "1", "--duration", "0.001",
        "--quiet", "--out", str(d))
    cli("calibrate", str(d), "--quiet")
    cal = json.loads((d / "calibration.json").read_text())
    scores = json.loads((d / "calibration_eval.json").read_text())
    assert cal["object_distance_m"] == 2.0 and cal["summary"]["excluded"] == {}
    pp = cal["summary"]["plane_parallax"]
    assert pp["cameras"] == 6 and pp["missing"] == [] and pp["rank1_energy"] > 0.998
    assert pp["square_m"] == pytest.approx(0.07 * 2 / 3, abs=1e-4)
    s = scores["summary"]
    assert s["true_homography_error_rms_px_max"] < 0.1
    assert s["position_error_m_median"] <= 1e-3 and s["position_error_m_max"] <= 3e-3, s
