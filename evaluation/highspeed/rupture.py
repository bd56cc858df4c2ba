"""Where the balloon's burst first shows (CVPR04 figs. 9–10): sliced, at the tack; unsliced, lower down.

Evaluation side: the tack's position comes from the scene and the true reference camera, the balloon's
extent from the ground-truth object ids.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation, binary_erosion, gaussian_filter

import scenes
from scenes.balloon import puncture_point
from simulator.rig import Rig

__all__ = ["burst_frames", "BURST_SHOWN", "rupture_origins", "MOTION_THRESHOLD_DN", "MOVING_ID"]

MOTION_THRESHOLD_DN = 30.0  #: differs from the static background by more than this: a moving object
MOVING_ID = 1  #: the fan, the balloon: the scene's subject


BEFORE_FRAMES, AFTER_FRAMES, MIN_PIXELS = 4, 8, 20  #: the balloon whole in the first 4, gone in the last 8


def _first_cleared(seq: np.ndarray, roi: np.ndarray) -> tuple[np.ndarray | None, str]:
    """(y, x) centroid of the balloon pixels (inside ``roi``) that disappear first: by the frame when the
    first tenth of them has gone (and stays gone for three frames); or None and why it cannot be seen."""
    if len(seq) < BEFORE_FRAMES + AFTER_FRAMES:
        return None, (f"burst not seen: {len(seq)} frames, fewer than the {BEFORE_FRAMES} before and "
                      f"{AFTER_FRAMES} after it that it needs (more cameras or a longer --duration)")
    smooth = gaussian_filter(np.nan_to_num(seq), (0, 1.5, 1.5, 0))  # against noise flicker
    background = np.median(smooth[-AFTER_FRAMES:], axis=0)  # after the burst the background shows
    present = (np.linalg.norm(smooth - background, axis=-1) > MOTION_THRESHOLD_DN) & roi
    initial = binary_erosion(present[:BEFORE_FRAMES].all(axis=0), iterations=2)  # not the anti-aliased rim
    if initial.sum() < MIN_PIXELS:
        return None, (f"burst not seen: {int(initial.sum())} balloon pixels stand out in all of the first "
                      f"{BEFORE_FRAMES} frames (at least {MIN_PIXELS} are needed): the burst began before the "
                      "sequence, or it ends before the balloon is gone")
    absent = ~present
    stays = absent[:-2] & absent[1:-1] & absent[2:]  # gone for good, not a flicker (highlights, noise)
    gone = np.where(stays.any(axis=0), np.argmax(stays, axis=0), len(seq))
    # the frame by which the first tenth of the balloon has gone: robust to single early pixels
    first = np.sort(gone[initial])[max(0, int(0.1 * initial.sum()) - 1)]
    ys, xs = np.nonzero(initial & (gone <= first))
    return np.array([ys.mean(), xs.mean()]), ""


BURST_SHOWN = 4  #: the burst's frames shown in comparison.png and listed in scores.md
BURST_AREA = (0.05, 0.95)  #: a frame is of the burst while the balloon's true area is between these shares of its first


def burst_frames(ids: np.ndarray, gt_index: list[int], n: int = BURST_SHOWN) -> list[int]:
    """Up to ``n`` positions in ``gt_index`` (scored frames → ground-truth frames) that show the burst: the
    frame before it (the balloon whole), frames during it — the true balloon (id :data:`MOVING_ID`) has lost
    some of its area but not all (:data:`BURST_AREA`), spread evenly, the first and the last included — and
    the frame after it (gone); none when no scored frame catches the balloon breaking."""
    area = np.array([(ids[j] == MOVING_ID).sum() for j in gt_index], float)
    if not len(area) or area[0] == 0:
        return []
    during = np.nonzero((area > BURST_AREA[0] * area[0]) & (area < BURST_AREA[1] * area[0]))[0]
    if not len(during):
        return []
    inner = max(1, n - 2)
    spread = during if len(during) <= inner else during[np.round(np.linspace(0, len(during) - 1, inner)).astype(int)]
    around = {int(during[0]) - 1, int(during[-1]) + 1}
    return sorted({int(i) for i in spread} | {i for i in around if 0 <= i < len(area)})


def rupture_origins(sequences: dict, ideal: np.ndarray, ids: np.ndarray, scene_config: dict, rig: Rig) -> dict:
    """Where the burst first shows, per method and in ground truth, against where the tack struck (CVPR04
    figures 9–10: unsliced, the balloon seems to pop from the bottom; sliced, from the puncture).

    ``scene_config`` is the manifest's recorded balloon config (its ``distance_m`` included)."""
    cfg = scenes.scene_config("balloon", rig.config.object_distance_m, **scene_config)
    u, v = rig.cameras[rig.reference].project(puncture_point(cfg)[None])[0]
    tack = np.array([v, u])  # (row, column)
    roi = binary_dilation(ids[0] == MOVING_ID, iterations=3)  # evaluation side: where the balloon was
    found = {"ground_truth": _first_cleared(ideal, roi)}
    found.update({name: _first_cleared(seq, roi) for name, (seq, _) in sequences.items()})
    result = {"tack_row_col_px": tack.tolist()}
    for name, (yx, why) in found.items():
        if yx is None:
            result[name] = {"status": why}
            continue
        result[name] = {"first_cleared_row_col_px": yx.tolist(), "distance_to_tack_px": float(np.linalg.norm(yx - tack)),
                        "rows_below_tack": float(yx[0] - tack[0])}
    return result
