"""What a run shows: the score table, the comparison pictures and video, the per-frame plot, and the
reconstructed frames themselves (``frames/<method>/frame_NNNN.png``, written by ``camarray reconstruct`` too).
"""

from __future__ import annotations

import os

import numpy as np

from camarray.apps.common import markdown_table
from camarray.apps.pictures import (
    UNMEASURED_RGB,
    contact_sheet,
    legend,
    u8,
    u8_marked,
    write_mp4,
    write_png,
)

__all__ = ["write_table", "write_pictures", "write_burst", "plot_per_frame", "overlap_table_lines", "write_frame",
           "USER_MARK"]

USER_MARK = "†"  #: after a user's method's name in ``scores.md``


def write_frame(out: str, method: str, i: int, frame: np.ndarray) -> None:
    """One reconstructed frame as an 8-bit PNG: ``out/frames/<method>/frame_NNNN.png``."""
    d = os.path.join(out, "frames", method)
    os.makedirs(d, exist_ok=True)
    write_png(os.path.join(d, f"frame_{i:04d}.png"), u8(frame))


def _num(value, fmt: str) -> str:
    return "—" if value is None else format(value, fmt)


def write_table(out: str, scores: dict, extra_lines: list[str] = ()) -> None:
    """``scores.md``: one row per method (a user's marked :data:`USER_MARK`, with where it came from); the
    rupture table for the balloon; then ``extra_lines``. Written to a temporary name and renamed."""
    user = {name: s["user_method"] for name, s in scores["methods"].items() if "user_method" in s}
    lines = markdown_table(
        ["method", "frames", "PSNR dB", "PSNR centre dB", "PSNR in DoF dB", "PSNR off plane dB", "PSNR subject dB",
         "SSIM", "SSIM centre", "SSIM in DoF", "moving IoU centre", "timing error, row times (median / max)"],
        [[f"{name} {USER_MARK}" if name in user else name, str(s["frames"]), f"{s['psnr_db']:.2f}",
          f"{s['psnr_center_db']:.2f}", f"{s['psnr_dof_db']:.2f}", f"{s['psnr_off_plane_db']:.2f}",
          f"{s['psnr_moving_db']:.2f}", f"{s['ssim']:.3f}", f"{s['ssim_center']:.3f}", f"{s['ssim_dof']:.3f}",
          f"{s['moving_iou_center']:.3f}",
          f"{_num(s['timing_error_rows_median'], '.2f')} / {_num(s['timing_error_rows_max'], '.2f')}"]
         for name, s in scores["methods"].items()])
    if user:
        lines += [""] + [f"{USER_MARK} {name}: your method, from {u.get('source', 'python')} ({u['frames_given']} "
                         "frames given; scored on the ground-truth frames naive is scored on; timing error not known)"
                         for name, u in user.items()]
    if "rupture" in scores:
        r = scores["rupture"]
        lines += ["", f"Rupture: the tack struck at row {r['tack_row_col_px'][0]:.0f}, column {r['tack_row_col_px'][1]:.0f}.",
                  ""]
        lines += markdown_table(
            ["sequence", "burst first seen at (row, col)", "distance to the tack px", "rows below the tack"],
            [[name, v["status"], "", ""] if "status" in v else
             [name, "({:.0f}, {:.0f})".format(*v["first_cleared_row_col_px"]), f"{v['distance_to_tack_px']:.1f}",
              f"{v['rows_below_tack']:.1f}"] for name, v in r.items() if name != "tack_row_col_px"])
    if scores.get("burst_frames", {}).get("sliced_frame"):
        b = scores["burst_frames"]
        lines += ["", "The burst, frame by frame (the rows of comparison.png): PSNR in the centre third, dB, of each "
                      "method's frame nearest the ground-truth instant:", ""]
        lines += markdown_table(
            ["ground-truth instant ms", *b["psnr_center_db"]],
            [[f"{t * 1e3:.2f}", *(f"{v[k]:.2f}" for v in b["psnr_center_db"].values())]
             for k, t in enumerate(b["ground_truth_time_s"])])
    lines += ["", "Background colour errors, frame to frame (CVPR04 §5, the sliding pattern after slicing): the scroll "
              "that best matches one frame's change to the next, and that correlation (unshifted in brackets):", ""]
    for name, s in scores["methods"].items():
        c = s["colour_error_scroll"]
        slide = "no scroll" if np.isnan(c["rows_per_frame"]) else f"{c['rows_per_frame']:+.0f} rows/frame"
        lines.append(f"- {name}: {slide}, correlation {c['correlation']:.2f} ({c['correlation_unshifted']:.2f})")
    dof = scores["depth_of_field_m"]
    lines += ["", f"Depth of field of the alignment (±1 px over the {dof['baseline_m'] * 1e3:.0f} mm baseline): "
              f"{dof['near_m']:.3f}–{dof['far_m']:.3f} m."]
    lines += list(extra_lines)
    path = os.path.join(out, "scores.md")
    with open(path + ".partial", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(path + ".partial", path)


BURST_HOLD_FRAMES = 8  #: comparison.mp4 holds each frame of the burst this many video frames (at 15 fps, about
#: half a second: the burst lasts 2 ms, three frames of the 1560 fps sequence)
CLOSE_UP_PX = 240  #: burst.png's close-ups are scaled up (by a whole factor: each pixel a block) to about this height
METHOD_LABELS = ("ground truth (ideal camera)", "naive interleave", "retimed", "retimed + sliced")


def _row_tiles(sequences: dict, ideal: np.ndarray, i: int, j: int) -> list[np.ndarray]:
    """Frame ``i`` of the retimed + sliced sequence (ground-truth frame ``j``) beside the truth and the naive and
    retimed sequences' frames nearest it in time: 8-bit RGB tiles in :data:`METHOD_LABELS`' order, the pixels no
    camera saw in :data:`camarray.apps.pictures.UNMEASURED_RGB`."""
    tiles = [u8_marked(ideal[j])]
    for name in ("naive", "retimed"):
        seq, sidx = sequences[name]
        tiles.append(u8_marked(seq[int(np.argmin(np.abs(np.array(sidx) - j)))]))
    return [*tiles, u8_marked(sequences["retimed_sliced"][0][i])]


UNMEASURED_MEANING = "no camera saw the pixel (outside the views that reach the reference view)"


def write_pictures(out: str, sequences: dict, ideal: np.ndarray, rows_at: dict[int, str] | None = None) -> None:
    """``comparison.png`` and ``comparison.mp4``: ground truth | naive | retimed | retimed + sliced; the picture's
    rows at ``rows_at`` ({frame of the retimed + sliced sequence: when it is}: the balloon's burst, each held
    :data:`BURST_HOLD_FRAMES` in the video), else four spread over the sequence."""
    _, idx = sequences["retimed_sliced"]
    rows, frames = [], []
    for i, j in enumerate(idx):
        tiles = _row_tiles(sequences, ideal, i, j)
        frames += [np.concatenate(tiles, axis=1)] * (BURST_HOLD_FRAMES if rows_at and i in rows_at else 1)
        if (i in rows_at) if rows_at else (i % max(1, len(idx) // 4) == 0 and len(rows) < 16):
            rows += tiles
    labels = list(METHOD_LABELS) * (len(rows) // 4)
    if rows_at:  # the burst: each row says when it is
        when = [rows_at[i] for i in sorted(rows_at) for _ in range(4)]
        labels = [f"{label}, {w}" for label, w in zip(labels, when, strict=True)]
    sheet = contact_sheet(rows, labels, cols=4)
    key = legend(sheet.shape[1], "each row one instant: the truth, then each method's frame nearest it in time",
                 ((UNMEASURED_RGB, UNMEASURED_MEANING),))
    write_png(os.path.join(out, "comparison.png"), np.concatenate([sheet, key], axis=0))
    write_mp4(os.path.join(out, "comparison.mp4"), frames, fps=15)


def write_burst(out: str, sequences: dict, ideal: np.ndarray, burst: dict, tack_row_col: list[float]) -> None:
    """``burst.png``: the balloon close up in every frame of the burst (``burst``: scores.json's
    ``burst_frames``), truth | naive | retimed | retimed + sliced, each pixel a block, with a ring where the tack
    struck — so that the reader sees where each sequence has the skin split first (CVPR04 fig. 10)."""
    import cv2  # noqa: PLC0415

    r0, r1, c0, c1 = burst["balloon_box_rows_cols_px"]
    k = max(1, round(CLOSE_UP_PX / (r1 - r0)))
    ring = (round((tack_row_col[1] - c0 + 0.5) * k), round((tack_row_col[0] - r0 + 0.5) * k))  # (x, y) in the close-up

    def close_up(tile: np.ndarray) -> np.ndarray:
        big = np.ascontiguousarray(np.repeat(np.repeat(tile[r0:r1, c0:c1], k, 0), k, 1))
        cv2.circle(big, ring, 3 * k, (0, 0, 0), 3, cv2.LINE_AA)  # dark under light: seen on any background
        cv2.circle(big, ring, 3 * k, (255, 255, 255), 1, cv2.LINE_AA)
        return big

    _, idx = sequences["retimed_sliced"]
    tiles, labels = [], []
    for i, t in zip(burst["sliced_frame"], burst["ground_truth_time_s"], strict=True):
        tiles += [close_up(x) for x in _row_tiles(sequences, ideal, i, idx[i])]
        labels += [f"{name}, {t * 1e3:.2f} ms" for name in METHOD_LABELS]
    sheet = contact_sheet(tiles, labels, cols=4)
    swatch = np.full((12, 12, 3), 32, np.uint8)
    cv2.circle(swatch, (6, 6), 4, (255, 255, 255), 1, cv2.LINE_AA)
    key = legend(sheet.shape[1], f"the balloon close up (rows {r0}-{r1 - 1}, columns {c0}-{c1 - 1} of the reference "
                 f"view, each pixel a {k}x{k} block), one row per frame of the burst",
                 ((swatch, "where the tack struck (the puncture point, projected into the reference camera)"),
                  (UNMEASURED_RGB, UNMEASURED_MEANING)))
    write_png(os.path.join(out, "burst.png"), np.concatenate([sheet, key], axis=0))


def plot_per_frame(out: str, scores: dict) -> None:
    """``scores_per_frame.png``: PSNR and moving-object IoU in the centre third, frame by frame."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    per_frame = {name: (s["ground_truth_time_s_per_frame"], s["psnr_center_db_per_frame"],
                        s["moving_iou_center_per_frame"]) for name, s in scores["methods"].items()}
    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for name, (t, psnr, iou_) in per_frame.items():
        user = "user_method" in scores["methods"][name]  # a user's method: dashed, marked
        style, label = ("x--", f"{name} (yours)") if user else (".-", name)
        a.plot(np.asarray(t) * 1e3, psnr, style, lw=0.8, ms=3, label=label)
        b.plot(np.asarray(t) * 1e3, iou_, style, lw=0.8, ms=3, label=label)
    a.set_ylabel("PSNR centre third, dB")
    b.set_ylabel("moving-object IoU, centre third")
    b.set_xlabel("ground-truth instant, ms")
    a.legend(fontsize=8)
    a.set_title("each reconstruction against the ground truth through the ideal camera")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "scores_per_frame.png"), dpi=100)
    plt.close(fig)


def overlap_table_lines(r: dict, deconvolution: dict) -> list[str]:
    """The overlapped-exposure table, the lines :func:`write_table` appends to ``scores.md``."""
    lines = ["", f"Overlapped exposures under {r['light_factor']:.3g} of the light (retimed + sliced):", "",
             ]
    lines += markdown_table(
        ["capture", "exposure µs", "frames", "PSNR centre dB", "PSNR subject dB", "edge contrast vs ideal, centre",
         "edge contrast vs ideal, subject"],
        [[name, f"{v['exposure_s'] * 1e6:.0f}", str(v["frames"]), f"{v['psnr_center_db']:.2f}",
          f"{v['psnr_subject_db']:.2f}", f"{v['edge_contrast_center']:.3f}", f"{v['edge_contrast_subject']:.3f}"]
         for name, v in r.items() if isinstance(v, dict)])
    for name, d in deconvolution.items():
        lines += ["", f"{name}: Huber space-time regulariser, L-curve corners (R, G, B): "
                      f"λ_t = {', '.join(f'{v:.3g}' for v in d['lambda_t'])}; "
                      f"λ_s = {', '.join(f'{v:.3g}' for v in d['lambda_s'])}; "
                      f"noise σ = {', '.join(f'{v:.2f}' for v in d['noise_sigma_dn'])} DN."]
    return lines
