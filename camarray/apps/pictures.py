"""Pictures of a capture: tone mapping, contact sheets and MP4 videos; and the score files beside them.

Linear radiance is shown through a fixed exposure scale and the sRGB transfer
curve (IEC 61966-2-1), so brightness is comparable between images.
"""

from __future__ import annotations

import errno
import os

import numpy as np

from common.jsonio import write_atomic, write_json

__all__ = ["UNMEASURED_RGB", "CLIPPED_RGB", "u8", "u8_marked", "to_srgb8", "hdr_pictures", "hatched", "legend", "draw_label", "contact_sheet", "text_panel", "colour_bar", "false_colour",
           "write_png", "write_mp4", "write_scores"]


def u8(x: np.ndarray) -> np.ndarray:
    """Float DN → 8-bit (NaN, where no camera saw, as 0)."""
    return np.clip(np.nan_to_num(x), 0, 255).astype(np.uint8)


def u8_marked(x: np.ndarray) -> np.ndarray:
    """Float DN (H, W, 3) → 8-bit, the pixels no camera saw (NaN in any channel) in :data:`UNMEASURED_RGB`:
    drawn as unmeasured, never as a dark part of the scene."""
    tile = u8(x)
    tile[~np.isfinite(x).all(-1)] = UNMEASURED_RGB
    return tile


def to_srgb8(linear: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Linear RGB → 8-bit sRGB (clipped)."""
    x = np.clip(np.asarray(linear, np.float64) * scale, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


UNMEASURED_RGB = (153, 0, 153)  #: every picture's pixels that nothing measured (no ray, no exposure): magenta
CLIPPED_RGB = (255, 255, 255)  #: an HDR picture's pixels that every camera seeing them recorded saturated
HATCH_PERIOD_PX = 8  #: the diagonal stripes of an HDR picture's unseen pixels: magenta and dark grey
HATCH_DARK_RGB = (48, 0, 48)


def hatched(shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8: the hatch that marks pixels no camera saw — magenta and dark diagonal stripes, never
    mistaken for a dark part of the scene (:data:`UNMEASURED_RGB` names it in legends)."""
    y, x = np.mgrid[0 : shape[0], 0 : shape[1]]
    stripe = ((x + y) % HATCH_PERIOD_PX) < HATCH_PERIOD_PX // 2
    return np.where(stripe[..., None], np.uint8(UNMEASURED_RGB), np.uint8(HATCH_DARK_RGB)).astype(np.uint8)


def hdr_pictures(images: list[np.ndarray], clipped: list[np.ndarray | None]) -> list[np.ndarray]:
    """Linear HDR RGB images (H, W, 3), NaN where nothing measured, → 8-bit RGB through one tone map: OpenCV's
    Reinhard operator (global; ``cv2.createTonemapReinhard``, γ 2.2), over all the images together so that
    their brightness compares. The display rule of an HDR picture, where an image measured nothing: white
    (:data:`CLIPPED_RGB`) where its ``clipped`` share — of the cameras that saw the pixel, those that recorded
    it saturated (:func:`pipeline.mosaic.stitch.clipped_share`) — is positive; black where cameras saw it and
    it was too dark for every one (clipped low); :func:`hatched` where no camera saw it (``clipped`` NaN, or
    None for the whole image: a truth render has no unseen pixels)."""
    import cv2  # noqa: PLC0415

    finite = np.concatenate([im[np.isfinite(im).all(-1)] for im in images])
    fill = np.median(finite, axis=0) if len(finite) else np.zeros(3)
    row = np.concatenate([np.where(np.isfinite(im), np.maximum(im, 0), fill) for im in images], 1).astype(np.float32)
    mapped = cv2.createTonemapReinhard(gamma=2.2, intensity=0.0, light_adapt=0.0, color_adapt=0.0).process(
        np.ascontiguousarray(row[..., ::-1]))[..., ::-1]
    out, x = [], 0
    for im, share in zip(images, clipped, strict=True):
        w = im.shape[1]
        rgb = np.round(np.clip(np.nan_to_num(mapped[:, x : x + w]), 0, 1) * 255).astype(np.uint8)
        x += w
        hole = ~np.isfinite(im).all(-1)
        if share is None:
            share = np.where(hole, np.nan, 0.0)
        seen = np.isfinite(share)
        rgb[hole & seen & (share > 0)] = CLIPPED_RGB
        rgb[hole & seen & ~(share > 0)] = 0
        unseen = hole & ~seen
        rgb[unseen] = hatched(im.shape[:2])[unseen]
        out.append(rgb)
    return out
LABEL_BAND_GAIN = 0.3  #: a label's band keeps this share of the picture's light under it: white text reads on any
#: background (255 on ≤ 77)
LABEL_MARGIN_PX = 2  #: the label's text stays this far inside the band and the frame
LABEL_MIN_SCALE = 0.3  #: the smallest legible font scale (≈ 7 px capitals); a longer label is cut short


def draw_label(tile: np.ndarray, text: str) -> np.ndarray:
    """``text`` in white on a darkened band across the top of the 8-bit RGB ``tile`` (in place; returned): the
    figure standard's label, inside the frame (sized to the tile's width, never clipped at an edge) and readable
    on a white picture as on a black one."""
    import cv2  # noqa: PLC0415

    h, w = tile.shape[:2]
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, max(0.3, min(w / 400, 0.8))
    (tw, th), base = cv2.getTextSize(text, font, scale, 1)
    while tw > w - 2 * LABEL_MARGIN_PX and scale > LABEL_MIN_SCALE:  # a long label shrinks to fit the width
        scale = max(LABEL_MIN_SCALE, scale * 0.9)
        (tw, th), base = cv2.getTextSize(text, font, scale, 1)
    if tw > w - 2 * LABEL_MARGIN_PX:  # and, at the smallest legible size, is cut short with "..."
        text = next((t for t in (text[:n].rstrip() + "..." for n in range(len(text) - 1, 0, -1))
                     if cv2.getTextSize(t, font, scale, 1)[0][0] <= w - 2 * LABEL_MARGIN_PX), "...")
        (tw, th), base = cv2.getTextSize(text, font, scale, 1)
    band = min(h, th + base + 2 * LABEL_MARGIN_PX)
    tile[:band] = (tile[:band].astype(np.float32) * LABEL_BAND_GAIN).astype(np.uint8)
    cv2.putText(tile, text, (LABEL_MARGIN_PX, LABEL_MARGIN_PX + th), font, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def false_colour(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """8-bit RGB of ``values`` on viridis from ``lo`` (dark blue) to ``hi`` (yellow), clipped (+inf: ``hi``)."""
    import cv2  # noqa: PLC0415

    x = np.clip((np.nan_to_num(values, posinf=hi) - lo) / (hi - lo), 0, 1)
    return cv2.applyColorMap((x * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[..., ::-1].copy()


def colour_bar(width: int, lo: float, hi: float, title: str, colours=None, ticks: int = 5,
               swatches: tuple[tuple[tuple[int, int, int], str], ...] = ()) -> np.ndarray:
    """A figure's colour scale as an 8-bit RGB strip ``width`` px wide, to put under a sheet of false-colour
    tiles: the ramp from ``lo`` to ``hi`` (``colours``: values → 8-bit RGB, default :func:`false_colour`),
    ``ticks`` labelled values, ``title`` with the unit, and ``swatches`` ((RGB, meaning) for the values off
    the scale, e.g. unmeasured), left to right. The figure standard's colour bar (white on the sheet's dark)."""
    import cv2  # noqa: PLC0415

    colours = colours or (lambda v: false_colour(v, lo, hi))
    font, scale, height = cv2.FONT_HERSHEY_SIMPLEX, 0.42, 58
    strip = np.full((height, width, 3), 32, np.uint8)
    x0, x1 = 12, max(width // 2, min(width - 12, 420))
    ramp = colours(np.linspace(lo, hi, x1 - x0)[None, :].repeat(12, 0))
    strip[22:34, x0:x1] = ramp
    for k in range(ticks):
        v = lo + (hi - lo) * k / (ticks - 1)
        x = x0 + round((x1 - x0 - 1) * k / (ticks - 1))
        cv2.line(strip, (x, 34), (x, 38), (255, 255, 255), 1)
        text = f"{v:.3g}"
        tw = cv2.getTextSize(text, font, scale, 1)[0][0]
        cv2.putText(strip, text, (min(max(x - tw // 2, 0), width - tw), 52), font, scale, (255, 255, 255), 1,
                    cv2.LINE_AA)
    cv2.putText(strip, title, (x0, 15), font, scale, (255, 255, 255), 1, cv2.LINE_AA)
    _draw_swatches(strip, x1 + 24, swatches)
    return strip


def legend(width: int, title: str, swatches: tuple[tuple[object, str], ...]) -> np.ndarray:
    """A figure's legend as an 8-bit RGB strip ``width`` px wide: ``title``, then each swatch — an RGB colour, or
    a 12×12 RGB patch (e.g. :func:`hatched`'s) — with its meaning, left to right, on as many lines as the width
    needs (white on the sheet's dark)."""
    import cv2  # noqa: PLC0415

    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.42
    lines, line, x = [], [], 12
    for patch, meaning in swatches:
        step = 30 + cv2.getTextSize(meaning, font, scale, 1)[0][0]
        if line and x + step > width:
            lines.append(line)
            line, x = [], 12
        line.append((patch, meaning))
        x += step
    lines.append(line)
    strip = np.full((22 + 18 * len(lines), width, 3), 32, np.uint8)
    cv2.putText(strip, title, (12, 15), font, scale, (255, 255, 255), 1, cv2.LINE_AA)
    for k, items in enumerate(lines):
        _draw_swatches(strip, 12, items, 22 + 18 * k)
    return strip


def _draw_swatches(strip: np.ndarray, x: int, swatches, top: int = 22) -> None:
    import cv2  # noqa: PLC0415

    font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.42
    for patch, meaning in swatches:
        if x + 12 > strip.shape[1]:
            return
        strip[top:top + 12, x:x + 12] = patch
        cv2.putText(strip, meaning, (x + 18, top + 11), font, scale, (255, 255, 255), 1, cv2.LINE_AA)
        x += 30 + cv2.getTextSize(meaning, font, scale, 1)[0][0]


def contact_sheet(images: list[np.ndarray], labels: list[str] | None = None, cols: int = 8,
                  pad: int = 2, caption: str | None = None) -> np.ndarray:
    """Tile equally sized 8-bit RGB images into one, each with its label (:func:`draw_label`); fewer images
    than ``cols`` make one row of them (no empty panels beside them), and ``caption`` — what the figure is, in
    words — fills the last row's empty slots, so that no panel is left blank."""
    cols = max(1, min(cols, len(images)))
    h, w = images[0].shape[:2]
    rows = int(np.ceil(len(images) / cols))
    sheet = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 32, np.uint8)
    for k, img in enumerate(images):
        r, c = divmod(k, cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        tile = np.array(img, np.uint8)  # a copy: the caller's picture is not drawn on
        if labels:
            draw_label(tile, labels[k])
        sheet[y : y + h, x : x + w] = tile
    empty = rows * cols - len(images)
    if caption and empty:
        r, c = divmod(len(images), cols)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        _draw_text(sheet[y:y + h, x:x + empty * (w + pad) - pad], caption)
    return sheet


def text_panel(shape: tuple[int, int], text: str) -> np.ndarray:
    """An (H, W, 3) 8-bit panel with ``text`` on it, wrapped: what stands where a picture could not be made."""
    panel = np.full((*shape, 3), 32, np.uint8)
    _draw_text(panel[max(LABEL_MARGIN_PX * 4, shape[0] // 8):], text)  # below the label a sheet draws on it
    return panel


def _draw_text(area: np.ndarray, text: str) -> None:
    """``text`` in white on ``area`` (8-bit RGB, in place), wrapped at words to its width, from its top left."""
    import cv2  # noqa: PLC0415

    font, scale = cv2.FONT_HERSHEY_SIMPLEX, max(0.35, min(area.shape[1] / 600, 0.5))
    lines, line = [], ""
    for word in text.split():
        trial = f"{line} {word}".strip()
        if line and cv2.getTextSize(trial, font, scale, 1)[0][0] > area.shape[1] - 2 * LABEL_MARGIN_PX:
            lines.append(line)
            trial = word
        line = trial
    lines.append(line)
    step = cv2.getTextSize("Ag", font, scale, 1)[0][1] + 6
    for k, t in enumerate(lines):
        cv2.putText(area, t, (LABEL_MARGIN_PX, LABEL_MARGIN_PX + step * (k + 1)), font, scale, (255, 255, 255), 1,
                    cv2.LINE_AA)


def write_scores(out: str, lines: list[str], scores: dict, made_by: dict | None = None) -> None:
    """``out/scores.md`` (the lines, for people) and ``out/scores.json`` (the scores, for programs), last;
    ``made_by``: :func:`camarray.apps.common.provenance`'s arguments but the files' folder ({"render_dir",
    "files", and the command's own terms}) — the scores then carry it, ``scores.md`` among the files."""
    with open(os.path.join(out, "scores.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    if made_by is not None:
        from camarray.apps.common import provenance  # noqa: PLC0415 — common imports this module

        what = {k: v for k, v in made_by.items() if k not in ("render_dir", "files")}
        scores = {**scores, "provenance": provenance(made_by["render_dir"], out,
                                                     ["scores.md", *made_by.get("files", ())], **what)}
    write_json(os.path.join(out, "scores.json"), scores)


def write_png(path: str, image8: np.ndarray) -> None:
    """Write an 8-bit RGB (H, W, 3) or single-channel (H, W) image — e.g. a raw Bayer mosaic — as PNG."""
    import cv2  # noqa: PLC0415

    pixels = image8 if image8.ndim == 2 else image8[..., ::-1]  # OpenCV writes BGR
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(pixels))
    if not ok:
        raise OSError(errno.EIO, "PNG encoding failed", path)
    write_atomic(path, encoded.tobytes())  # Python's own write: a full disk is an OSError with its errno


def write_mp4(path: str, frames: list[np.ndarray], fps: float = 30.0) -> None:
    """Encode 8-bit RGB frames as H.264 (yuv420p) with PyAV; sizes are padded to even.

    The encoder runs in a fresh process: in a process where Dr.Jit has run kernels, the same frames came
    out as different bytes from one call to the next (x264's floating-point decisions depend on the thread's
    floating-point state, which the JIT's threads leave changed), so the video was not reproducible."""
    import multiprocessing  # noqa: PLC0415
    from concurrent.futures import ProcessPoolExecutor  # noqa: PLC0415

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pool.submit(_encode_mp4, path, frames, fps).result()


def _encode_mp4(path: str, frames: list[np.ndarray], fps: float) -> None:
    import av  # noqa: PLC0415

    h, w = frames[0].shape[:2]
    h2, w2 = h + h % 2, w + w % 2
    tmp = path + ".partial.mp4"
    with av.open(tmp, mode="w") as container:
        stream = container.add_stream("libx264", rate=int(round(fps)))
        stream.width, stream.height, stream.pix_fmt = w2, h2, "yuv420p"
        stream.options = {"crf": "23", "threads": "1"}  # x264's frame threads made the bytes vary run to run
        for f in frames:
            img = np.zeros((h2, w2, 3), np.uint8)
            img[:h, :w] = f
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    os.replace(tmp, path)
