"""SIG05 fig. 10's baseline and its measure: the one-camera dissolve (a cross-dissolve of one camera's two
subsequent 30 Hz frames, :meth:`pipeline.viewinterp.interpolate.ArrayViews.dissolve_pair`) on a synthetic tiled
capture, and the ghost IE (:func:`evaluation.viewinterp.ghost_ie`) on synthetic doubled edges."""

import numpy as np
import pytest

from common.errors import ConfigError
from evaluation.viewinterp import GHOST_REACH_OF_WIDTH, ghost_ie, ghost_region, interpolation_errors
from pipeline.calibration.file import Calibration
from pipeline.viewinterp.interpolate import ArrayViews, SourceFrame
from pipeline.viewinterp.sampling import tiled_phases

SPACING, PERIOD, STEP = 0.0762, 1 / 30, 1 / 270  # m, s, s: the 3 in mount, 30 Hz, the tile's stagger
SIZE = (40, 30)  # px
ROW_TIME = PERIOD / 2 / SIZE[1]  # s: the readout takes half a frame


def _tiled_capture():
    """3×3 cameras (4 the reference, at (0, 0) spacings), the 3×3 tile's nine trigger phases, three frames each,
    identity homographies; each frame a flat image of its own value, 10·camera + frame DN (and 100 + that in
    green, 200 − that in blue)."""
    holes = [(r, c) for r in range(3) for c in range(3)]
    positions = {k: np.array([c - 1.0, r - 1.0]) * SPACING for k, (r, c) in enumerate(holes)}
    cal = Calibration(reference=4, homographies={k: np.eye(3) for k in positions}, registers={}, luts={}, ccms={},
                      excluded={}, positions_m=positions, plane_from_reference=np.diag([0.5, 0.5, 1.0]),
                      plane_unit_m=0.01, object_distance_m=3.0)
    phases = tiled_phases(np.array(holes))
    frames, images = [], {}
    for k in range(len(holes)):
        for f in range(3):
            frames.append(SourceFrame(k, f, (f + phases[k]) * PERIOD, ROW_TIME, 0.0))
            v = 10.0 * k + f
            images[(k, f)] = np.full((SIZE[1], SIZE[0], 3), [v, 100 + v, 200 - v], np.float32)
    return ArrayViews(cal, frames, SIZE, SPACING, STEP), images


def test_the_one_camera_dissolve_mixes_the_nearest_cameras_own_two_subsequent_frames_linearly_in_time():
    views, images = _tiled_capture()
    x, y = 0.9, 0.1  # nearest camera 5, at (1, 0) spacings
    own = sorted(views.sample_time_s(f) for f in views.frames if f.camera == 5)
    t = own[1] + 0.3 * (own[2] - own[1])  # 30 % of the way from its frame 1 to its frame 2
    # another camera has a frame nearer t than either of camera 5's: the dissolve must not take it
    others = [abs(views.sample_time_s(f) - t) for f in views.frames if f.camera != 5]
    assert min(others) < min(t - own[1], own[2] - t)
    made = views.interpolate(images, (x, y, t), "cross-dissolve")
    picked = [views.frames[i] for i in made.sources]
    assert [(f.camera, f.frame) for f in picked] == [(5, 1), (5, 2)]
    assert made.weights == pytest.approx([0.7, 0.3])
    np.testing.assert_allclose(made.image, 0.7 * images[(5, 1)] + 0.3 * images[(5, 2)], atol=1e-4)
    # at its frame's own instant the dissolve is that frame alone
    at_frame = views.interpolate(images, (x, y, own[1]), "cross-dissolve")
    np.testing.assert_allclose(at_frame.image, images[(5, 1)], atol=1e-4)
    # the nearest camera changes with (x, y): camera 0 at (−1, −1)
    assert {views.frames[i].camera for i in views.dissolve_pair(-0.8, -0.7, t)[0]} == {0}
    with pytest.raises(ValueError, match="outside camera 5's frames"):
        views.dissolve_pair(x, y, own[0] - 1e-3)


# --- the ghost IE on synthetic doubled edges --------------------------------------------------------------------

W, H = 320, 240
BACKGROUND_DN, SUBJECT_DN, RADIUS_PX = 50.0, 200.0, 20.0


def _disc(cx: float, cy: float = H / 2) -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W] + 0.5
    return (u - cx) ** 2 + (v - cy) ** 2 <= RADIUS_PX**2


def _picture(disc: np.ndarray) -> np.ndarray:
    return np.repeat(np.where(disc, SUBJECT_DN, BACKGROUND_DN)[..., None], 3, -1)


def _doubled(separation_px: float) -> np.ndarray:
    """The subject as a dissolve shows it: two half-weight copies ±separation/2 about its true place."""
    return 0.5 * _picture(_disc(W / 2 - separation_px / 2)) + 0.5 * _picture(_disc(W / 2 + separation_px / 2))


def test_a_perfect_copy_scores_zero_and_a_doubled_edge_worse_than_a_single_sharp_one_the_wider_the_worse():
    subject, everywhere = _disc(W / 2), np.ones((H, W), bool)
    truth = _picture(subject)
    assert ghost_ie(truth.copy(), truth, subject, everywhere) == 0.0
    sharp = truth + np.random.default_rng(0).normal(0, 2.0, truth.shape)  # single, sharp, a little noise
    scores = [ghost_ie(_doubled(s), truth, subject, everywhere) for s in (4.0, 8.0, 16.0)]
    assert ghost_ie(sharp, truth, subject, everywhere) < 2.5 < scores[0] < scores[1] < scores[2]


def test_a_ghost_beside_the_subject_counts_though_the_ie_on_the_subjects_own_pixels_misses_it():
    subject, everywhere = _disc(W / 2), np.ones((H, W), bool)
    truth = _picture(subject)
    ghost = _disc(W / 2 + 2 * RADIUS_PX) & ~subject  # a half-weight copy one diameter on, on the background
    est = truth.copy()
    est[ghost] = (SUBJECT_DN + BACKGROUND_DN) / 2
    assert interpolation_errors(est, truth, subject)["ie_dn"] == 0.0
    assert ghost_ie(est, truth, subject, everywhere) > 10.0
    # beyond the reach (16 px at 320 wide) nothing counts: an error in the far corner scores 0
    far = truth.copy()
    far[:20, :20] += 100.0
    assert GHOST_REACH_OF_WIDTH * W == pytest.approx(16.0)
    assert ghost_ie(far, truth, subject, everywhere) == 0.0
    # and pixels outside the scored mask do not count either
    assert ghost_ie(est, truth, subject, ~ghost) == 0.0


def test_the_ghost_region_is_the_subject_grown_by_the_reach_and_bad_input_is_refused_in_one_line():
    dot = np.zeros((15, 15), bool)
    dot[7, 7] = True
    assert ghost_region(dot, 3.0).sum() == 29  # the pixel centres within 3 px, by column: 1 + 5 + 5 + 7 + 5 + 5 + 1
    assert not ghost_region(np.zeros((5, 5), bool), 3.0).any()
    truth = _picture(_disc(W / 2))
    with pytest.raises(ConfigError, match="one shape") as info:
        ghost_ie(truth[:, :-1], truth, _disc(W / 2), np.ones((H, W), bool))
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="reach"):
        ghost_region(dot, -1.0)
