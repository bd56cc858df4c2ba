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


def test_fewer_pictures_than_columns_make_one_row_without_empty_panels():
    pictures = [np.full((60, 80, 3), 200, np.uint8)] * 3
    assert contact_sheet(pictures, cols=8).shape == (64, 3 * 82 + 2, 3)


def test_a_sheets_empty_slots_carry_its_caption_not_a_blank_panel():
    pictures = [np.full((60, 80, 3), 100, np.uint8)] * 3
    bare = contact_sheet(pictures, cols=2)
    captioned = contact_sheet(pictures, cols=2, caption="three grey pictures, two to a row")
    slot = (slice(64, 124), slice(84, 164))  # the second row's second slot
    assert (bare[slot] == 32).all()  # without a caption: the sheet's dark, an empty panel
    assert (captioned[slot].min(axis=-1) > 200).sum() > 20  # with one: its words, in white


def test_a_colour_bar_ramps_from_its_low_to_its_high_colour_with_labelled_ticks_and_swatches():
    from camarray.apps.pictures import colour_bar, false_colour

    def grey(v):
        return (np.stack([np.clip(v / 2.0, 0, 1)] * 3, -1) * 255).astype(np.uint8)

    bar = colour_bar(600, 0.0, 2.0, "|log2 error|, stops", grey, swatches=(((153, 0, 153), "unmeasured"),))
    assert bar.shape[1] == 600
    ramp = bar[28, :, 0].astype(int)  # the ramp's middle row
    inside = ramp[12:420]
    assert inside[0] < 10 and inside[-1] > 245 and np.all(np.diff(inside) >= 0)  # black → white, monotonic
    assert (np.all(bar == (153, 0, 153), axis=-1)).sum() >= 100  # the unmeasured swatch
    assert (bar[36:, :420].min(axis=-1) > 200).sum() > 30 and (bar[:18].min(axis=-1) > 200).sum() > 30  # ticks, title
    viridis = colour_bar(300, 2.1, 6.3, "depth, m")
    np.testing.assert_array_equal(viridis[28, 12], false_colour(np.array([[2.1]]), 2.1, 6.3)[0, 0])


def test_an_hdr_picture_draws_clipped_white_too_dark_black_and_unseen_hatched():
    """The display rule of an HDR picture (issue 26, item 4): where a mosaic measured nothing, a pixel every
    camera saw saturated is white, one too dark for every camera black, one no camera saw hatched — never a
    black hole for a saturated one; the measured pixels keep their order of brightness through the tone map,
    within an image and between two (one tone map for all)."""
    from camarray.apps.pictures import CLIPPED_RGB, UNMEASURED_RGB, hatched, hdr_pictures

    h, w = 40, 60
    radiance = np.repeat(np.geomspace(0.01, 10.0, w, dtype=np.float32)[None, :, None], h, 0).repeat(3, -1)
    image, share = radiance.copy(), np.zeros((h, w), np.float32)
    image[0:10, 0:20], share[0:10, 0:20] = np.nan, 1.0  # saturated
    image[10:20, 0:20], share[10:20, 0:20] = np.nan, 0.0  # too dark
    image[20:40, 0:20], share[20:40, 0:20] = np.nan, np.nan  # seen by no camera
    out, brighter = hdr_pictures([image, radiance * 4], [share, None])
    assert (out[0:10, 0:20] == CLIPPED_RGB).all()
    assert (out[10:20, 0:20] == 0).all()
    assert np.array_equal(out[20:40, 0:20], hatched((h, w))[20:40, 0:20])
    assert (out[20:40, 0:20] == UNMEASURED_RGB).all(-1).mean() > 0.3  # stripes of both colours
    assert (out[20:40, 0:20] != UNMEASURED_RGB).any(-1).mean() > 0.3
    measured = out[:, 20:].astype(int).sum(-1)
    assert (np.diff(measured[30]) >= 0).all() and measured[30, -1] > measured[30, 0] + 200
    assert (brighter[:, 20:].astype(int).sum(-1) >= measured).all()
    assert (brighter[:, 20:].astype(int).sum(-1) > measured).mean() > 0.5


def test_a_legend_wraps_its_swatches_to_the_width():
    from camarray.apps.pictures import hatched, legend

    swatches = (((255, 255, 255), "saturated in every camera that saw it"), ((0, 0, 0), "too dark"),
                (hatched((12, 12)), "seen by no camera"))
    wide, narrow = legend(1200, "where nothing measured:", swatches), legend(200, "where nothing measured:", swatches)
    assert wide.shape[1] == 1200 and narrow.shape[1] == 200
    assert narrow.shape[0] > wide.shape[0]  # more lines, nothing cut


def test_a_text_panel_carries_its_words_and_is_never_blank():
    """What stands where a picture could not be made (e.g. OpenCV's stitcher failing) says so in white."""
    from camarray.apps.pictures import text_panel

    panel = text_panel((120, 200), "no panorama: a view of featureless sky")
    assert panel.shape == (120, 200, 3) and panel.dtype == np.uint8
    lit = (panel > 200).all(-1)
    assert lit.sum() > 100 and lit[:, 100:].any()  # words, wrapped across the width
    assert not (text_panel((120, 200), "") > 200).any()


def test_the_high_speed_comparison_draws_what_no_camera_saw_as_unmeasured_not_black():
    """comparison.png's tiles (camarray.apps.highspeed.report): a reconstructed pixel no camera saw (NaN) is
    UNMEASURED_RGB in every column; a measured black pixel stays black, and the legend names the colour."""
    from camarray.apps.highspeed.report import _row_tiles
    from camarray.apps.pictures import UNMEASURED_RGB

    frames = np.full((3, 24, 32, 3), 120.0, np.float32)
    frames[:, :, :5] = np.nan  # a border no camera saw
    frames[:, 10:12, 10:20] = 0.0  # measured black
    sequences = {name: (frames, [0, 1, 2]) for name in ("naive", "retimed", "retimed_sliced")}
    ideal = np.full((3, 24, 32, 3), 120.0, np.float32)
    for tile in _row_tiles(sequences, ideal, 1, 1)[1:]:
        assert (tile[:, :5] == UNMEASURED_RGB).all()
        assert (tile[10:12, 10:20] == 0).all() and (tile[:, 5:] != UNMEASURED_RGB).any(-1).all()
    assert not (_row_tiles(sequences, ideal, 1, 1)[0] == UNMEASURED_RGB).all(-1).any()  # the truth saw everything


def test_u8_marked_marks_a_pixel_missing_in_any_channel():
    from camarray.apps.pictures import UNMEASURED_RGB, u8_marked

    x = np.full((2, 2, 3), 300.0, np.float32)
    x[0, 0, 1] = np.nan
    out = u8_marked(x)
    assert tuple(out[0, 0]) == UNMEASURED_RGB and (out[1, 1] == 255).all()
