"""``camarray report DIR``: one static HTML page of a run, a results directory, a capture or a dataset.

What DIR is comes from its files: ``dataset.json`` of kind ``camarray-dataset`` (a dataset), ``run.json`` of
kind ``camarray-run`` (a ``camarray run`` directory), ``manifest.json`` of kind ``camarray-capture`` (a
capture), or score files, summaries, pictures and videos (a results directory such as ``results/demo/``);
a directory of such directories (``results/``) gets one page with a section each. Anything else is a
one-line error.

The page shows the summary (seed, configuration, manifest), the score tables (``scores.json``'s ``methods``:
the best value of each metric marked, its direction from its name, :func:`camarray.report.html.direction`),
the notes of ``scores.md``, per-frame and per-view plots (inline SVG from the score file's ``*_per_frame``
and ``per_*`` lists), the videos side by side, the pictures grouped and captioned by file name, and links to
every file. It needs no server and no network (inline CSS, no script): open it with any browser, e.g.
``chromium results/report/demo.html``. Pictures and videos are relative links, so the page must stay where
it can reach DIR. It only reads files: no truth is computed here.
"""

from __future__ import annotations

import os
import pathlib

from camarray.report.browser import chromium, find_chromium
from camarray.report.dataset import dataset_blocks
from camarray.report.files import files_block, media, picture_blocks, video_block
from camarray.report.html import (
    direction,
    esc,
    flatten,
    fmt,
    kv_table,
    label,
    line_plot,
    page,
    score_table,
)
from common.errors import ConfigError
from common.jsonio import read_json_object

__all__ = ["detect", "check_dir", "build_report", "write_report", "report_path", "screenshot", "KINDS"]

KINDS = {"dataset": "dataset", "run": "camarray run directory", "capture": "capture",
         "results": "results directory", "collection": "directory of results"}
_RESULT_FILES = ("scores.json", "summary.json", "scores.md")


def _kind_of(d: str, path: str, kind: str) -> bool:
    data = read_json_object(os.path.join(d, path)) if os.path.isfile(os.path.join(d, path)) else None
    return bool(data) and data.get("kind") == kind


def detect(d: str, depth: int = 2) -> str | None:
    """What ``d`` is (a key of :data:`KINDS`), or None."""
    if not os.path.isdir(d):
        return None
    if _kind_of(d, "dataset.json", "camarray-dataset"):
        return "dataset"
    if _kind_of(d, "run.json", "camarray-run"):
        return "run"
    if _kind_of(d, "manifest.json", "camarray-capture"):
        return "capture"
    names = [n for n in os.listdir(d) if os.path.isfile(os.path.join(d, n))]
    if any(n in _RESULT_FILES or n.lower().endswith((".png", ".mp4")) for n in names) or any(
            n.endswith(".json") and read_json_object(os.path.join(d, n)) for n in names):
        return "results"
    if depth > 0 and _children(d, depth):
        return "collection"
    return None


def _children(d: str, depth: int) -> list[tuple[str, str]]:
    subs = sorted(n for n in os.listdir(d) if os.path.isdir(os.path.join(d, n)) and not n.startswith("."))
    return [(os.path.join(d, n), k) for n in subs if (k := detect(os.path.join(d, n), depth - 1))]


def _score_rows(methods: dict) -> list[tuple[list[str], dict, object]]:
    return [([name], m, None) for name, m in methods.items() if isinstance(m, dict)]


def _is_scores(value) -> bool:
    return isinstance(value, dict) and bool(value) and all(isinstance(m, dict) for m in value.values())


def score_blocks(scores: dict | None, source: str) -> list[tuple[str, str]]:
    """The score table of ``scores.json`` (its ``methods``) and its per-frame and per-view plots."""
    if not scores or not _is_scores(scores.get("methods")):
        return []
    methods = scores["methods"]
    note = (f'<p class="note">From <code>{esc(source)}</code>. ↑ higher is better, ↓ lower is better (from the '
            "metric's name); the best value of each column is marked green. Lists (per frame, per view) are "
            "plotted below; nested values are in the file.</p>")
    blocks = [("Scores", note + score_table(_score_rows(methods), ["method"]))]
    plots = _per_frame_plots(methods) + _per_item_plots(scores, list(methods))
    if plots:
        blocks.append(("Per-frame and per-view plots", f'<div class="cols">{"".join(plots)}</div>'))
    return blocks


def other_values_block(scores: dict | None) -> tuple[str, str] | None:
    """The score file's values beside its methods (folded: the file's own table of contents)."""
    if not scores or not _is_scores(scores.get("methods")):
        return None
    rest = [(k, v) for k, v in flatten(scores, skip=("methods",)) if not (isinstance(v, list) and len(v) > 8)]
    if not rest:
        return None
    return ("Other values of the score file",
            f"<details><summary>{len(rest)} values</summary>{kv_table(rest)}</details>")


def _better(metric: str) -> str:
    d = direction(metric)
    return f" ({d} is better)" if d else ""


def _per_frame_plots(methods: dict) -> list[str]:
    keys = [k for m in methods.values() for k, v in m.items() if k.endswith("_per_frame") and isinstance(v, list)
            and not k.endswith("time_s_per_frame")]
    plots = []
    for key in dict.fromkeys(keys):
        metric, series, in_ms = key[: -len("_per_frame")], {}, True
        for name, m in methods.items():
            ys = m.get(key)
            if not isinstance(ys, list):
                continue
            xs = m.get("ground_truth_time_s_per_frame") or m.get("time_s_per_frame")
            if isinstance(xs, list) and len(xs) == len(ys) and all(isinstance(x, (int, float)) for x in xs):
                series[name] = ([x * 1e3 for x in xs], ys)
            else:
                series[name], in_ms = (list(range(len(ys))), ys), False
        title = f"{label(metric)} per frame"
        plots.append(line_plot(series, title, "time, ms" if in_ms else "frame",
                               f"{label(metric)}{_better(metric)}"))
    return [p for p in plots if p]


def _per_item_plots(scores: dict, names: list[str]) -> list[str]:
    """``per_view``-style lists of {method: {metric: value}}: one plot per metric, one line per method."""
    plots = []
    for key, items in scores.items():
        if not (key.startswith("per_") and isinstance(items, list) and items and isinstance(items[0], dict)):
            continue
        metrics = dict.fromkeys(k for it in items for n in names if isinstance(it.get(n), dict)
                                for k, v in it[n].items() if isinstance(v, (int, float)))
        for metric in metrics:
            series = {n: (list(range(1, len(items) + 1)),
                          [it.get(n, {}).get(metric) if isinstance(it.get(n), dict) else None for it in items])
                      for n in names if any(isinstance(it.get(n), dict) and metric in it[n] for it in items)}
            plots.append(line_plot(series, f"{label(metric)} {key.replace('_', ' ')}", key[4:],
                                   f"{label(metric)}{_better(metric)}"))
    return [p for p in plots if p]


def notes_block(path: str) -> tuple[str, str] | None:
    """The prose of a ``scores.md`` (its table is the score table above): paragraphs and list items."""
    try:
        with open(path) as f:
            lines = [ln.rstrip() for ln in f]
    except OSError:
        return None
    out = []
    for ln in lines:
        if not ln or ln.startswith("|"):
            continue
        text = esc(ln.lstrip("-* #"))
        parts = text.split("`")
        text = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
        out.append(f"<li>{text}</li>" if ln.startswith(("- ", "* ")) else f'<p class="note">{text}</p>')
    body = "".join(out).replace("</p><li>", "</p><ul><li>").replace("</li><p", "</li></ul><p")
    body = ("<ul>" if body.startswith("<li>") else "") + body + ("</ul>" if body.endswith("</li>") else "")
    return ("Notes (scores.md)", body) if out else None


def capture_summary(d: str) -> dict:
    """A capture manifest's essentials: seed, completeness, configuration, sensor outputs (``d`` may be the
    capture or one of its sensor outputs, as ``run.json``'s captures name them)."""
    m = read_json_object(os.path.join(d, "manifest.json")) or {}
    if m.get("kind") == "camarray-sensor-capture":
        d = os.path.dirname(os.path.normpath(d))
        m = read_json_object(os.path.join(d, "manifest.json")) or {}
    cfg = m.get("config", {}) if isinstance(m.get("config"), dict) else {}
    rig, timing, render = (cfg.get(k, {}) if isinstance(cfg.get(k), dict) else {} for k in ("rig", "timing", "render"))
    row = {"complete": m.get("complete"), "seed": m.get("seed"), "scene": cfg.get("scene"),
           "rig": rig.get("preset") or rig.get("name"), "resolution": rig.get("resolution"),
           "duration_s": cfg.get("duration_s"), "fps": timing.get("fps"), "order": timing.get("order"),
           "trigger": timing.get("trigger"), "shutter": timing.get("shutter"), "exposure_s": timing.get("exposure_s"),
           "spp": render.get("spp"), "integrator": render.get("integrator"), "high_speed_hz": m.get("high_speed_hz"),
           "reference_camera": m.get("reference_camera")}
    for n in sorted(os.listdir(d)) if os.path.isdir(d) else []:
        s = read_json_object(os.path.join(d, n, "manifest.json")) if os.path.isdir(os.path.join(d, n)) else None
        if s and s.get("kind") == "camarray-sensor-capture":
            row |= {"sensor": s.get("preset"), "stream": s.get("stream"), "sensor_seed": s.get("seed"),
                    "compression_ratio": s.get("compression_ratio"), "mpeg2_psnr_db_mean": s.get("mpeg2_psnr_db_mean")}
    return {k: v for k, v in row.items() if v is not None} | ({"versions": m["versions"]} if "versions" in m else {})


def _captures_table(rows: dict[str, dict]) -> str:
    """One column per capture, one row per field."""
    fields = list(dict.fromkeys(k for r in rows.values() for k in r if k != "versions"))
    head = "".join(f"<th>{esc(c)}</th>" for c in ["field", *rows])
    body = "".join(f"<tr><th>{esc(f)}</th>" + "".join(f"<td>{_cell(r.get(f))}</td>" for r in rows.values())
                   + "</tr>" for f in fields)
    return f'<div class="scroll"><table class="scores"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _versions(v) -> str:
    if not isinstance(v, dict):
        return ""
    return '<p class="note">Versions: ' + " · ".join(f"{esc(k)} {fmt(x)}" for k, x in v.items()) + "</p>"


def _cell(v) -> str:
    if v is True:
        return '<span class="ok">yes</span>'
    if v is False:
        return '<span class="bad">no</span>'
    return fmt(v)


def _summary_block(pairs: list[tuple[str, object]], note: str = "") -> tuple[str, str]:
    half = (len(pairs) + 1) // 2
    cols = kv_table(pairs[:half]) + (kv_table(pairs[half:]) if len(pairs) > 1 else "")
    return "Summary", note + f'<div class="cols">{cols}</div>'


def results_blocks(d: str, base: str, exclude: set[str]) -> list[tuple[str, str]]:
    """A results directory: its summary, scores, notes, plots, videos, pictures and other JSON files."""
    scores, summary = read_json_object(os.path.join(d, "scores.json")), read_json_object(os.path.join(d, "summary.json"))
    blocks = []
    if summary:
        skip = ("scores", "files") if scores and _is_scores(scores.get("methods")) else ("files",)
        blocks.append(_summary_block(flatten(summary, skip=skip), '<p class="note">From <code>summary.json</code>.</p>'))
    blocks += score_blocks(scores, "scores.json")
    if summary and not (scores and _is_scores(scores.get("methods"))) and _is_scores(summary.get("scores")):
        blocks += score_blocks({"methods": summary["scores"]}, "summary.json")
    blocks.append(notes_block(os.path.join(d, "scores.md")))
    blocks += _media_blocks(d, base, exclude)
    blocks.append(other_values_block(scores))
    blocks += _json_blocks(d, ("scores.json", "summary.json"))
    return blocks


def _media_blocks(d: str, base: str, exclude: set[str]) -> list:
    pngs, mp4s = media(d, exclude)
    return [video_block(mp4s, base), *picture_blocks(pngs, base)]


def _json_blocks(d: str, skip: tuple[str, ...]) -> list[tuple[str, str]]:
    out = []
    for n in sorted(n for n in os.listdir(d) if n.endswith(".json") and n not in skip):
        data = read_json_object(os.path.join(d, n))
        if data and os.path.getsize(os.path.join(d, n)) < 200_000:
            table = kv_table([(k, v) for k, v in flatten(data)])
            out.append(f"<details><summary><code>{esc(n)}</code> ({len(flatten(data))} values)</summary>{table}</details>")
    return [("Other JSON files", "".join(out))] if out else []


def run_blocks(d: str, base: str, exclude: set[str]) -> list[tuple[str, str]]:
    """A ``camarray run`` directory: its summary and captures' manifests, scores, plots, videos, pictures,
    then the calibration (its numbers beside its pictures) and the reconstruction."""
    run = read_json_object(os.path.join(d, "run.json"), required=True)
    scores = read_json_object(os.path.join(d, "scores.json"))
    caps = run.get("captures", {}) if isinstance(run.get("captures"), dict) else {}
    rows = {n: capture_summary(os.path.join(d, str(p))) for n, p in caps.items()}
    pairs = flatten(run)
    half = (len(pairs) + 1) // 2
    body = f'<div class="cols">{kv_table(pairs[:half])}{kv_table(pairs[half:]) if half < len(pairs) else ""}'
    if rows:
        versions = next((r["versions"] for r in rows.values() if "versions" in r), None)
        body += f"<div>{_captures_table(rows)}{_versions(versions)}</div>"
    blocks = [("Summary", '<p class="note">From <code>run.json</code> and the manifests of the captures it '
               f"names.</p>{body}</div>")]
    blocks += score_blocks(scores, "scores.json")
    blocks.append(notes_block(os.path.join(d, "scores.md")))
    pngs, mp4s = media(d, exclude)
    calibration_pictures = [p for p in pngs if os.path.basename(p).startswith("calibration")]
    blocks += [video_block(mp4s, base), *picture_blocks([p for p in pngs if p not in calibration_pictures], base)]
    cal, ev = read_json_object(os.path.join(d, "calibration.json")), read_json_object(os.path.join(d, "calibration_eval.json"))
    cal_pairs = flatten(cal.get("summary", {})) if cal and isinstance(cal.get("summary"), dict) else []
    ev_pairs = flatten(ev.get("summary", {})) if ev and isinstance(ev.get("summary"), dict) else []
    if cal_pairs or ev_pairs or calibration_pictures:
        body = (f'<div class="cols"><div><h3>calibration.json (the host\'s estimates)</h3>{kv_table(cal_pairs)}</div>'
                f'<div><h3>calibration_eval.json (against the truth)</h3>{kv_table(ev_pairs)}</div></div>')
        body += "".join(b for _, b in picture_blocks(calibration_pictures, base))
        blocks.append(("Calibration", body))
    rec = read_json_object(os.path.join(d, "reconstruction.json"))
    if rec and isinstance(rec.get("methods"), dict):
        pairs = [(n, m.get("frames")) for n, m in rec["methods"].items() if isinstance(m, dict)]
        blocks.append(("Reconstruction", "<p class=\"note\">Frames written per method "
                       "(<code>frames/&lt;method&gt;/</code>).</p>" + kv_table(pairs)))
    blocks.append(other_values_block(scores))
    return blocks


def capture_blocks(d: str, base: str, exclude: set[str]) -> list[tuple[str, str]]:
    """A capture: its manifest's essentials (the frames themselves are EXR, not shown)."""
    row = capture_summary(d)
    versions = row.pop("versions", None)
    blocks = [_summary_block(list(row.items()), '<p class="note">From <code>manifest.json</code>.</p>'
                             + _versions(versions))]
    return blocks + _media_blocks(d, base, exclude)


_BUILDERS = {"dataset": dataset_blocks, "run": run_blocks, "capture": capture_blocks, "results": results_blocks}


def _blocks(d: str, kind: str, base: str, exclude: set[str]) -> list[tuple[str, str]]:
    return [b for b in _BUILDERS[kind](d, base, exclude) if b] + [files_block(d, base)]


def _section(title: str, body: str, level: int = 2) -> str:
    return f"<section><h{level}>{esc(title)}</h{level}>{body}</section>"


def check_dir(d: str) -> str:
    """What ``d`` is (a key of :data:`KINDS`); a one-line :class:`ConfigError` when it is none of them."""
    kind = detect(d)
    for name in ("dataset.json", "run.json", "manifest.json") if kind is None and os.path.isdir(d) else ():
        if os.path.isfile(os.path.join(d, name)):
            read_json_object(os.path.join(d, name), required=True)  # unreadable: say so, in one line
    if kind is None:
        what = "no such directory" if not os.path.exists(d) else "a file, not a directory" if not os.path.isdir(d) else (
            "not a run, dataset, capture or results directory: it has no run.json, dataset.json, manifest.json, "
            "scores.json, summary.json, pictures or videos")
        raise ConfigError(f"{d}: {what}; give one, e.g. camarray report results/demo")
    return kind


def build_report(d: str, out: str, exclude: set[str] = frozenset()) -> str:
    """The page (HTML text) for directory ``d``, its links relative to ``out``'s folder."""
    kind = check_dir(d)
    base = os.path.dirname(os.path.abspath(out))
    exclude = {os.path.abspath(p) for p in (out, *exclude)}
    name = os.path.basename(os.path.abspath(d))
    sub = f"<code>{esc(d)}</code> · <span class=\"badge\">{esc(KINDS[kind])}</span> · written by camarray report"
    if kind != "collection":
        sections = [_section(t, b) for t, b in _blocks(d, kind, base, exclude)]
    else:
        sections = []
        for child, k in _flatten_children(d):
            rel = os.path.relpath(child, d)
            inner = "".join(f"<h3>{esc(t)}</h3>{b}" for t, b in _blocks(child, k, base, exclude))
            sections.append(f'<section><h2>{esc(rel)} <span class="badge">{esc(KINDS[k])}</span></h2>{inner}</section>')
    return page(f"camarray report — {name}", sub, sections)


def _flatten_children(d: str, depth: int = 2) -> list[tuple[str, str]]:
    out = []
    for child, k in _children(d, depth):
        out += _flatten_children(child, depth - 1) if k == "collection" else [(child, k)]
    return out


def report_path(d: str, out: str | None) -> str:
    """Where the page goes: ``--out`` when it names an ``.html`` file, ``--out``/report.html for a folder,
    ``DIR/report.html`` by default."""
    if out is None:
        return os.path.join(d, "report.html")
    return out if out.lower().endswith((".html", ".htm")) else os.path.join(out, "report.html")


def write_report(d: str, out: str | None = None, exclude: set[str] = frozenset()) -> str:
    """Write the page of ``d``; return its path."""
    path = report_path(d, out)
    text = build_report(d, path, exclude)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".partial"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def screenshot(html_path: str, png_path: str, size: tuple[int, int] = (1280, 2000)) -> str:
    """Photograph the page with headless Chromium (:func:`camarray.report.browser.chromium`) into ``png_path``."""
    if find_chromium() is None:
        raise ConfigError("--screenshot needs chromium, and none was found; install Debian's chromium "
                          "(scripts/setup.sh does) or leave out --screenshot")
    os.makedirs(os.path.dirname(os.path.abspath(png_path)), exist_ok=True)
    if os.path.exists(png_path):
        os.remove(png_path)
    url = pathlib.Path(os.path.abspath(html_path)).as_uri()
    p = chromium([f"--screenshot={os.path.abspath(png_path)}", f"--window-size={size[0]},{size[1]}", url])
    if not os.path.exists(png_path):
        raise ConfigError(f"chromium wrote no screenshot of {html_path}: {p.stderr.strip().splitlines()[-1:]}")
    return png_path
