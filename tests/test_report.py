"""``camarray report DIR``: one static HTML page of a run, a results directory or a dataset.

Fake directories in the real formats (the score file has the shape of ``results/demo/scores.json``, NaN
included; tiny PNGs; one real two-frame MP4) are reported, and the page is parsed: the score table with the
best value of each metric marked in its direction, the plots, the videos, the pictures, and every link
relative and resolving to a file. Anything taken from a file is escaped (a scene named ``<script>``), and
the page fetches nothing from a network. Where Debian's chromium is installed, the page is photographed
headless and the screenshot must show the pictures (its magenta contact sheet) — not a blank page.
"""

import json
import math
import os
import subprocess
import sys
from html.parser import HTMLParser
from urllib.parse import unquote

import numpy as np
import pytest
from conftest import require_chromium

CAMARRAY = [sys.executable, "-m", "camarray.cli"]
HOSTILE = "<script>alert('x')</script>"
MAGENTA = (255, 0, 255)


class Page(HTMLParser):
    """The elements of a page: every start tag with its attributes, the text of each table cell and the
    class of each cell, by table."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.tables: list[list[list[tuple[str, str]]]] = []  # table → rows → (text, class) per cell
        self._cell: list | None = None
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th") and self.tables and self.tables[-1]:
            self._cell = [[], a.get("class") or ""]

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append(("".join(self._cell[0]).strip(), self._cell[1]))
            self._cell = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell[0].append(data)

    def all(self, tag: str) -> list[dict]:
        return [a for t, a in self.tags if t == tag]

    def table_with(self, first_header: str) -> list[list[tuple[str, str]]]:
        return next(t for t in self.tables if t and t[0] and t[0][0][0] == first_header)


def _png(path, colour=(40, 90, 160), size=(64, 48)):
    import cv2

    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[:] = colour[::-1]
    img[::8] = 255  # some structure
    os.makedirs(os.path.dirname(path), exist_ok=True)
    assert cv2.imwrite(str(path), img)


def _scores() -> dict:
    """The shape of results/demo/scores.json, three methods, a few frames."""
    rng = np.random.default_rng(0)

    def method(psnr, timing, frames):
        t = [0.02 + i / 1560 for i in range(frames)]
        return {"frames": frames, "psnr_db": psnr, "psnr_center_db": psnr + 0.5, "ssim": 0.3,
                "moving_iou_center": psnr / 100, "timing_error_rows_median": timing,
                "timing_error_rows_max": timing * 3,
                "colour_error_scroll": {"rows_per_frame": math.nan, "correlation": -0.1},
                "ground_truth_time_s_per_frame": t,
                "psnr_center_db_per_frame": list(psnr + rng.normal(0, 1, frames)),
                "moving_iou_center_per_frame": [math.nan] + list(rng.uniform(0.2, 0.4, frames - 1))}

    return {"ideal_camera": {"affine_3x4": [[1, 0, 0, 0]] * 3, "fit": "3×4 affine colour map"},
            "depth_of_field_m": {"near_m": 2.93, "far_m": 3.08},
            "methods": {"naive": method(19.6, 15.9, 6), "retimed": method(19.7, 0.27, 6),
                        "retimed_sliced": method(21.1, 0.02, 7)},
            "missing_frames": {"naive": [], "retimed": []}}


def _write_json(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(data, f)


@pytest.fixture(scope="module")
def run_dir(module_tmp):
    """A ``camarray run`` directory as the run leaves it, in miniature."""
    from camarray.apps.pictures import write_mp4

    d = module_tmp("report") / "run dir"  # a space: links must be quoted
    _write_json(d / "run.json", {"kind": "camarray-run", "scene": HOSTILE, "sensor": "ov8610", "sensor_seed": 3,
                                 "stream": "mpeg2", "retiming_phases_s": {str(i): i * 1e-4 for i in range(20)},
                                 "captures": {"naive": "naive/sensor-ov8610", "retimed": "retimed/sensor-ov8610"}})
    for cap in ("naive", "retimed"):
        _write_json(d / cap / "manifest.json", {
            "kind": "camarray-capture", "version": 4, "complete": cap == "naive", "seed": 7,
            "config": {"scene": "fan", "duration_s": 0.0667, "rig": {"preset": "stanford-52", "resolution": [32, 24]},
                       "timing": {"fps": 30.0, "order": "adjacent"}, "render": {"spp": 4}},
            "versions": {"camarray": "0.1.0"}, "high_speed_hz": 1560.0})
        _write_json(d / cap / "sensor-ov8610" / "manifest.json", {
            "kind": "camarray-sensor-capture", "complete": True, "seed": 3, "preset": "ov8610", "stream": "mpeg2",
            "compression_ratio": 18.4})
    _write_json(d / "calibration.json", {"kind": "camarray-calibration", "summary": {
        "cameras": 52, "excluded": {}, "delta_e00": {"before": {"mean": 5.6}, "after_step2": {"mean": 0.23}}}})
    _write_json(d / "calibration_eval.json", {"kind": "camarray-calibration-eval", "summary": {
        "position_error_m_median": 9e-5}})
    with open(d / "scores.json", "w") as f:
        json.dump(_scores(), f)  # NaN written as NaN, as the run writes it
    (d / "scores.md").write_text("| method | PSNR |\n|---|---|\n| naive | 19.6 |\n\nDepth of field `2.93–3.08 m`.\n"
                                 f"- naive: {HOSTILE}\n")
    _png(d / "calibration_colour.png", size=(300, 200))
    _png(d / "comparison.png", size=(256, 48))
    _png(d / "contact_sheet.png", MAGENTA, (128, 96))  # the first picture on the page
    _png(d / "scores_per_frame.png")
    _png(d / "frames" / "naive" / "frame_0000.png")  # a run's many frames: not on the page
    write_mp4(str(d / "comparison.mp4"), [np.full((24, 128, 3), v, np.uint8) for v in (128, 0)], fps=30)
    return d


def _report(d, out=None) -> tuple[str, Page]:
    from camarray.report.page import write_report

    path = write_report(str(d), None if out is None else str(out))
    with open(path, encoding="utf-8") as f:
        text = f.read()
    return path, Page(text)


def _links(page: Page) -> list[str]:
    return [a[k] for t, a in page.tags for k in ("src", "href") if k in a]


def test_a_run_reports_its_scores_plots_videos_and_pictures_with_links_that_resolve(run_dir):
    path, page = _report(run_dir)
    assert path == os.path.join(str(run_dir), "report.html")
    table = page.table_with("method")
    heads = [c[0] for c in table[0]]
    assert heads[:3] == ["method", "frames", "PSNR dB ↑"] and "timing error row times max ↓" in heads
    assert not any("per frame" in h for h in heads)  # lists are plotted, not tabulated
    rows = {r[0][0]: r for r in table[1:]}
    assert set(rows) == {"naive", "retimed", "retimed_sliced"}

    def best(col):
        i = heads.index(col)
        return sorted(name for name, r in rows.items() if "best" in r[i][1])

    assert best("PSNR centre dB ↑") == ["retimed_sliced"]  # higher is better
    assert best("timing error row times max ↓") == ["retimed_sliced"]  # lower is better
    assert best("frames") == [] and best("SSIM ↑") == []  # no direction; all equal
    assert len(page.all("svg")) == 2  # PSNR centre and IoU, per frame (the IoU's NaN leaves a gap)
    videos = page.all("video")
    assert [v["src"] for v in videos] == ["comparison.mp4"] and all("controls" in v for v in videos)
    imgs = sorted(a["src"] for a in page.all("img"))
    assert imgs == ["calibration_colour.png", "comparison.png", "contact_sheet.png", "scores_per_frame.png"]
    for link in _links(page):
        assert "://" not in link and not link.startswith("/"), link  # relative, no network
        assert os.path.exists(os.path.join(str(run_dir), unquote(link))), link
    text = "".join(page.text)
    assert HOSTILE in text and not page.all("script")  # escaped: shown as text, never run
    assert "Depth of field" in text and "2.93–3.08 m" in text  # the notes of scores.md
    captures = page.table_with("field")
    complete = next(r for r in captures if r[0][0] == "complete")
    assert [c[0] for c in complete[1:]] == ["yes", "no"]  # each capture's manifest, through its sensor folder
    assert "cameras" in text and "position_error_m_median" in text  # calibration, estimates and evaluation


def test_the_page_may_live_elsewhere_and_its_links_still_resolve(run_dir, tmp_path):
    out = tmp_path / "pages" / "the run.html"
    path, page = _report(run_dir, out)
    assert path == str(out)
    links = _links(page)
    assert links and all(os.path.exists(os.path.join(str(tmp_path / "pages"), unquote(x))) for x in links)
    assert any(x.startswith("../") for x in links)


def _dataset(d):
    samples = []
    for i, state in enumerate(("complete", "incomplete", "missing")):
        sid = f"s{i:04d}"
        samples.append({"id": sid, "scene": ["fan", "balloon", "fan"][i], "rig": "stanford-52", "sensor": "ov8610",
                        "variation": {"spp": 2 + i, "note": HOSTILE}, "seed": 100 + i, "path": f"samples/{sid}",
                        "complete": state == "complete"})
        if state == "missing":
            continue
        scores = {"flow": {"ie_dn": 8.0 + i, "psnr_db": 30.0}, "blend": {"ie_dn": 14.0, "psnr_db": 31.0 + i}}
        _write_json(d / "samples" / sid / "sample.json", {"kind": "camarray-sample", "complete": state == "complete",
                                                          "cameras": 4, "frames": 8, "scores": scores})
        _png(d / "samples" / sid / "preview.png", (200, 60, 40))
    _write_json(d / "dataset.json", {"kind": "camarray-dataset", "version": 1, "complete": False, "seed": 5,
                                     "config": {"seed": 5, "scene": [{"name": "fan"}, {"name": "balloon"}]},
                                     "samples": samples})


def test_a_dataset_reports_its_samples_their_state_previews_and_scores(tmp_path):
    _dataset(tmp_path / "ds")
    path, page = _report(tmp_path / "ds")
    text = "".join(page.text)
    assert "1 of 3 samples complete" in text and "run its command again" in text
    samples = page.table_with("preview")
    assert [c[0] for c in samples[0]] == ["preview", "id", "scene", "rig", "sensor", "variation", "seed", "cameras",
                                          "frames", "state"]
    states = {r[1][0]: r[-1][0] for r in samples[1:]}
    assert states == {"s0000": "complete", "s0001": "incomplete", "s0002": "missing"}
    thumbs = [a["src"] for a in page.all("img")]
    assert thumbs == ["samples/s0000/preview.png", "samples/s0001/preview.png"]
    assert all(os.path.exists(tmp_path / "ds" / t) for t in thumbs)
    assert HOSTILE in text and not page.all("script")
    assert "scene[1].name" in text  # the dataset's config, lists of tables too
    per = page.table_with("sample")
    assert [r[0][0] for r in per[1:]] == ["s0000", "s0000", "s0001", "s0001"]
    ie = [c[0] for c in per[0]].index("IE DN ↓")
    assert ["best" in r[ie][1] for r in per[1:]] == [True, False, True, False]  # the best within each sample
    mean = page.table_with("method")
    assert [r[0][0] for r in mean[1:]] == ["flow", "blend"] and mean[1][2][0] == "8"  # complete ones only


def test_the_committed_demo_results_and_a_directory_of_results_are_reported(tmp_path):
    from camarray.report.page import build_report, detect

    demo = os.path.join(os.path.dirname(__file__), "..", "results", "demo")
    page = Page(build_report(demo, str(tmp_path / "demo.html")))
    assert [r[0][0] for r in page.table_with("method")[1:]] == ["naive", "retimed", "retimed_sliced"]
    assert sorted(os.path.basename(v["src"]) for v in page.all("video")) == ["comparison.mp4", "demo.mp4"]
    assert {"contact_sheet.png", "sensors_sheet.png"} <= {os.path.basename(a["src"]) for a in page.all("img")}
    assert all(os.path.exists(os.path.join(str(tmp_path), unquote(x))) for x in _links(page))
    _dataset(tmp_path / "all" / "ds")
    (tmp_path / "all" / "pics").mkdir()
    _png(tmp_path / "all" / "pics" / "sheet.png")
    assert detect(str(tmp_path / "all")) == "collection"
    page = Page(build_report(str(tmp_path / "all"), str(tmp_path / "all" / "index.html")))
    assert [a["src"] for a in page.all("img")] == ["ds/samples/s0000/preview.png", "ds/samples/s0001/preview.png",
                                                   "pics/sheet.png"]


@pytest.mark.parametrize("name, expected", [
    ("psnr_center_db", "higher"), ("ssim_dof", "higher"), ("moving_iou_center", "higher"), ("covered", "higher"),
    ("within_0.1_stop_fraction", "higher"), ("dynamic_range_stops", "higher"),
    ("timing_error_rows_max", "lower"), ("ie_dn", "lower"), ("nie", "lower"), ("ie_subject_dn", "lower"),
    ("hdr_flip", "lower"), ("unmeasured_fraction", "lower"), ("log2_error_rms_stops", "lower"),
    ("frames", None), ("measured_gain", None)])
def test_metric_directions_come_from_their_names(name, expected):
    from camarray.report.html import direction

    assert direction(name) == expected


def _cli(*args):
    return subprocess.run([*CAMARRAY, "report", *map(str, args)], capture_output=True, text=True)


def test_what_is_no_report_ends_in_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "dataset.json").write_text("{not json")
    (tmp_path / "bad" / "notes.txt").write_text("x")
    for args, fragment in [((tmp_path / "nope",), "no such directory"),
                           ((tmp_path / "empty",), "not a run, dataset, capture or results directory"),
                           ((tmp_path / "bad",), "dataset.json cannot be read as JSON"),
                           ((tmp_path / "empty", "--screenshot", tmp_path / "x.jpg"), "not a run")]:
        p = _cli(*args)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("camarray: error: "), p.stderr
        assert fragment in lines[0] and "Traceback" not in p.stderr
    assert not os.listdir(tmp_path / "empty")  # nothing written


def test_the_command_writes_the_page_where_asked(run_dir, tmp_path):
    p = _cli(run_dir, "--out", tmp_path / "site")
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == str(tmp_path / "site" / "report.html") and os.path.isfile(p.stdout.strip())


def test_the_page_in_headless_chromium_shows_its_pictures(run_dir, tmp_path):
    """The screenshot (1280×2000, as the README's is taken) is not blank, and the magenta contact
    sheet is in it: the browser found the pictures by their relative links from file://."""
    import cv2

    from camarray.report.page import screenshot, write_report

    require_chromium()  # the page itself is checked by the other tests
    html = write_report(str(run_dir), str(tmp_path / "page.html"))
    png = screenshot(html, str(tmp_path / "shot.png"), (1280, 2000))
    img = cv2.imread(png)
    assert img.shape == (2000, 1280, 3)
    assert img.std() > 20  # a page, not a blank
    magenta = np.all(np.abs(img.astype(int) - [255, 0, 255]) < 30, axis=2).sum()
    assert magenta > 128 * 96 // 2, magenta  # most of the 128×96 picture, shown at its size
