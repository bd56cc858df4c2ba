"""The figure standard's label (camarray.apps.pictures.draw_label): inside the frame, readable on a white
picture as on a black one, a long label shrunk to fit; and contact sheets drawn without touching the caller's
pictures."""

import numpy as np
import pytest

from camarray.apps.pictures import LABEL_BAND_GAIN, LABEL_MARGIN_PX, contact_sheet, draw_label


@pytest.mark.parametrize("background", [0, 255])
@pytest.mark.parametrize("text", ["k=3 cam 12", "virtual view at camera (1.9, -0.9), 16.5 ms after the first trigger"])
def test_a_label_is_inside_the_frame_and_readable_on_any_background(background, text):
    tile = np.full((150, 200, 3), background, np.uint8)
    draw_label(tile, text)
    grey = np.median(tile, axis=(1, 2))
    band_h = int(np.argmax(grey > 128)) if background == 255 else 40  # white: the darkened rows at the top
    assert background == 0 or 6 <= band_h <= 30
    text_px = tile[:band_h].min(axis=-1) > 200  # the white text
    rows, cols = np.nonzero(text_px)
    assert rows.size > 20, "no text drawn"
    assert rows.min() >= 1 and cols.min() >= 1 and cols.max() <= 198  # not clipped at the frame's edges
    under = np.median(tile[:band_h].astype(float))
    assert under <= LABEL_BAND_GAIN * 255 + 1  # the band is dark, even on white
    assert tile[:band_h][text_px].max() >= 250 and np.percentile(tile[:band_h][text_px], 75) - under > 130  # readable
    assert np.all(tile[max(band_h, rows.max() + 1) + LABEL_MARGIN_PX + 2:] == background)  # the rest untouched


def test_a_contact_sheet_labels_copies_not_the_callers_pictures():
    pictures = [np.full((60, 80, 3), v, np.uint8) for v in (0, 128, 255)]
    sheet = contact_sheet(pictures, ["a", "b", "c"], cols=3)
    assert all(np.all(p == v) for p, v in zip(pictures, (0, 128, 255), strict=True))
    assert sheet.shape == (64, 3 * 82 + 2, 3) and (sheet.min(axis=-1) > 200).sum() > 0
