"""The parts of ``camarray report``'s page: escaped text, score tables, SVG plots, figures, videos.

Pure string functions, no I/O: every value taken from a file goes through :func:`esc` (or :func:`fmt`, which
escapes), so a scene named ``<script>`` shows as text. The page needs no server, no script and no network:
CSS is inline, plots are inline SVG, pictures and videos are relative links.

Metric directions (which way is better) come from the metric's name (:func:`direction`): the score files
name their metrics consistently (``psnr_*``, ``ssim*``, ``*iou*`` higher; ``*error*``, ``ie_*``, ``nie``,
``*flip``, ``unmeasured*`` lower); a name matching neither has no direction and no best value.
"""

from __future__ import annotations

import html
import math
import re

__all__ = ["esc", "fmt", "finite_number", "label", "direction", "score_table", "kv_table", "line_plot", "figure", "video",
           "page", "CSS"]

_LOWER = re.compile(r"unmeasured|error|(^|_)n?ie(_|$)|flip|delta_e|residual|(^|_)rmse?(_|$)|(^|_)mae(_|$)|noise|badpix|"
                    r"(^|_)mse|unknown")
_HIGHER = re.compile(r"psnr|ssim|iou|covered|(^|_)within_|visible|dynamic_range|precision|recall|accuracy")
_WORDS = {"psnr": "PSNR", "ssim": "SSIM", "iou": "IoU", "db": "dB", "dof": "DoF", "ie": "IE", "nie": "NIE",
          "dn": "DN", "flip": "FLIP", "hdr": "HDR", "px": "px", "rms": "RMS", "log2": "log₂", "s": "s",
          "center": "centre", "rows": "row times"}
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")  # Okabe-Ito


def esc(value) -> str:
    """``value`` as HTML text (quotes escaped too: safe inside attributes)."""
    return html.escape(str(value), quote=True)


def fmt(value) -> str:
    """A cell's text: 4 significant digits for floats, ``—`` for NaN or nothing, yes/no for booleans."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, (dict, list)) and not value:
        return "none"
    if isinstance(value, dict):
        return esc(f"{{{len(value)} entries}}")
    if isinstance(value, list):
        if len(value) > 8 or any(isinstance(v, (list, dict)) for v in value):
            return esc(f"[{len(value)} values]")
        return esc(", ".join(fmt(v) for v in value))
    return esc(value)


def label(key: str) -> str:
    """``psnr_center_db`` → ``PSNR centre dB`` (escaped)."""
    return esc(" ".join(_WORDS.get(w, w) for w in str(key).split("_")))


def direction(metric: str) -> str | None:
    """``'higher'``, ``'lower'`` or None (no known direction) for a metric's name."""
    m = str(metric).lower()
    if _LOWER.search(m):
        return "lower"
    if _HIGHER.search(m):
        return "higher"
    return None


def finite_number(v) -> float | None:
    """``v`` as a float when it is a finite number (not a bool), else None."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def score_columns(rows: list[dict]) -> list[str]:
    """The metrics with a number in any row, in first-seen order (lists and nested dicts are not columns)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k, v in r.items() if k not in cols and isinstance(v, (int, float)) and not isinstance(v, bool)]
    return cols


def score_table(rows: list[tuple[list[str], dict, object]], heads: list[str], caption: str = "") -> str:
    """A score table: ``rows`` are (label cells, {metric: value}, group); the best value of each metric with a
    direction is marked (``class="best"``) within each group of rows, among two or more numbers."""
    cols = score_columns([r[1] for r in rows])
    best: dict[tuple[object, str], float] = {}
    for col in cols:
        d = direction(col)
        for group in {r[2] for r in rows}:
            vals = [x for r in rows if r[2] == group and (x := finite_number(r[1].get(col))) is not None]
            if d and len(vals) >= 2 and min(vals) != max(vals):
                best[group, col] = max(vals) if d == "higher" else min(vals)
    arrow = {"higher": " ↑", "lower": " ↓", None: ""}
    out = ['<div class="scroll"><table class="scores">']
    if caption:
        out.append(f"<caption>{caption}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{esc(h)}</th>" for h in heads) + "".join(
        f'<th title="{esc(c)}{esc(" (" + direction(c) + " is better)") if direction(c) else ""}">'
        f"{label(c)}{arrow[direction(c)]}</th>" for c in cols) + "</tr></thead><tbody>")
    for cells, metrics, group in rows:
        tds = []
        for col in cols:
            v, b = metrics.get(col), best.get((group, col))
            cls = "num best" if b is not None and finite_number(v) == b else "num"
            tds.append(f'<td class="{cls}">{fmt(v)}</td>')
        out.append("<tr>" + "".join(f"<th>{esc(c)}</th>" for c in cells) + "".join(tds) + "</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def flatten(d: dict, prefix: str = "", skip: tuple[str, ...] = ()) -> list[tuple[str, object]]:
    """Nested dicts as (``a.b.c``, value) pairs, leaves only; a dict of more than 12 entries (one per camera,
    say) stays one leaf, shown as its count."""
    out = []
    for k, v in d.items():
        if k in skip:
            continue
        key = f"{prefix}{k}"
        if isinstance(v, dict) and 0 < len(v) <= 12:
            out += flatten(v, key + ".")
        elif isinstance(v, list) and 0 < len(v) <= 12 and all(isinstance(x, dict) for x in v):
            for i, x in enumerate(v):
                out += flatten(x, f"{key}[{i}].")
        else:
            out.append((key, v))
    return out


def kv_table(pairs: list[tuple[str, object]], cls: str = "kv") -> str:
    """A two-column table of names and values (a value's text is :func:`fmt`'s)."""
    body = "".join(f"<tr><th>{esc(k)}</th><td>{fmt(v)}</td></tr>"
                   for k, v in pairs)
    return f'<table class="{cls}"><tbody>{body}</tbody></table>'


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    if not hi > lo:
        lo, hi = lo - 1, hi + 1
    raw = (hi - lo) / n
    mag = 10 ** math.floor(math.log10(raw))
    step = min((s * mag for s in (1, 2, 2.5, 5, 10) if s * mag >= raw), default=10 * mag)
    first = math.ceil(lo / step) * step
    return [first + i * step for i in range(int((hi - first) / step + 1e-9) + 1)]


def line_plot(series: dict[str, tuple[list[float], list[float]]], title: str, xlabel: str, ylabel: str,
              width: int = 560, height: int = 260) -> str:
    """An inline SVG line chart: one line per series (x, y), NaNs leave gaps; a legend below the title."""
    pts = [(x, y) for xs, ys in series.values() for x, y in zip(xs, ys, strict=False) if finite_number(x) is not None
           and finite_number(y) is not None]
    if not pts:
        return ""
    x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    xt, yt = _ticks(x0, x1), _ticks(y0, y1)
    x0, x1, y0, y1 = min(x0, xt[0]), max(x1, xt[-1]), min(y0, yt[0]), max(y1, yt[-1])
    left, right, top, bottom = 56, 12, 44, 40
    pw, ph = width - left - right, height - top - bottom

    def sx(x):
        return left + (x - x0) / ((x1 - x0) or 1) * pw

    def sy(y):
        return top + ph - (y - y0) / ((y1 - y0) or 1) * ph

    s = [f'<svg class="plot" xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width} {height}" width="{width}" '
         f'height="{height}" role="img"><title>{esc(title)}</title>',
         f'<text x="{left}" y="16" class="ptitle">{esc(title)}</text>',
         f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" class="frame"/>']
    for t in xt:
        s.append(f'<line x1="{sx(t):.1f}" x2="{sx(t):.1f}" y1="{top}" y2="{top + ph}" class="grid"/>'
                 f'<text x="{sx(t):.1f}" y="{top + ph + 14}" class="tick" text-anchor="middle">{t:g}</text>')
    for t in yt:
        s.append(f'<line x1="{left}" x2="{left + pw}" y1="{sy(t):.1f}" y2="{sy(t):.1f}" class="grid"/>'
                 f'<text x="{left - 4}" y="{sy(t) + 4:.1f}" class="tick" text-anchor="end">{t:g}</text>')
    s.append(f'<text x="{left + pw / 2}" y="{height - 6}" class="axis" text-anchor="middle">{esc(xlabel)}</text>'
             f'<text transform="translate(13,{top + ph / 2}) rotate(-90)" class="axis" text-anchor="middle">'
             f"{esc(ylabel)}</text>")
    lx = left
    for i, (name, (xs, ys)) in enumerate(series.items()):
        colour = PALETTE[i % len(PALETTE)]
        segs: list[list[tuple[float, float]]] = [[]]
        for x, y in zip(xs, ys, strict=False):
            if finite_number(x) is None or finite_number(y) is None:
                segs.append([])
            else:
                segs[-1].append((sx(x), sy(y)))
        for seg in (g for g in segs if g):
            pts_text = " ".join(f"{px:.1f},{py:.1f}" for px, py in seg)
            s.append(f'<polyline points="{pts_text}" fill="none" stroke="{colour}" stroke-width="1.6"/>')
            if len(xs) <= 40:  # few points (one per view, say): each one marked
                s += [f'<circle cx="{px:.1f}" cy="{py:.1f}" r="2.6" fill="{colour}"/>' for px, py in seg]
        s.append(f'<rect x="{lx}" y="26" width="14" height="4" fill="{colour}"/>'
                 f'<text x="{lx + 18}" y="32" class="legend">{esc(name)}</text>')
        lx += 26 + 7 * len(str(name))
    s.append("</svg>")
    return "".join(s)


def figure(href: str, caption: str, size: tuple[int, int] | None = None, wide: bool = False) -> str:
    """A picture linked to itself at full size, with its caption (``caption`` is HTML, already escaped)."""
    wh = f' width="{size[0]}" height="{size[1]}"' if size else ""
    return (f'<figure class="{"wide" if wide else "pic"}"><a href="{esc(href)}"><img src="{esc(href)}" '
            f'alt="{esc(href)}"{wh} loading="lazy"></a><figcaption>{caption}</figcaption></figure>')


def video(href: str, caption: str) -> str:
    """A ``<video controls>`` of an MP4 file with its caption (HTML, already escaped)."""
    return (f'<figure class="vid"><video controls muted loop preload="auto" src="{esc(href)}"></video>'
            f'<figcaption>{caption} · <a href="{esc(href)}">{esc(href.rsplit("/", 1)[-1])}</a></figcaption></figure>')


CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:0;color:#1b1f24;
 background:#f6f7f9}
header{background:#1f2a36;color:#fff;padding:14px 28px}header h1{margin:0;font-size:22px}
header p{margin:4px 0 0;color:#c9d3dd}header code{color:#fff}
main{padding:4px 28px 40px;max-width:1500px}
section{background:#fff;border:1px solid #dde1e6;border-radius:6px;padding:6px 18px 14px;margin:14px 0}
h2{font-size:18px;margin:10px 0 8px;border-bottom:1px solid #e6e9ed;padding-bottom:4px}h3{font-size:15px;margin:12px 0 6px}
.scroll{overflow-x:auto}table{border-collapse:collapse;margin:6px 0}caption{text-align:left;color:#555;padding:2px 0}
th,td{border:1px solid #d6dbe1;padding:3px 8px;vertical-align:top}thead th{background:#eef1f4;font-weight:600;
 text-align:center;font-size:13px}tbody th{text-align:left;font-weight:600;background:#fafbfc;white-space:nowrap}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.best{background:#d9f2dc;font-weight:700}
table.kv td{font-variant-numeric:tabular-nums}table.kv th{font-weight:500}
.cols{display:flex;flex-wrap:wrap;gap:18px;align-items:flex-start}
.note{color:#555;font-size:13px;margin:4px 0}
.badge{display:inline-block;padding:1px 8px;border-radius:10px;background:#3c6e9e;color:#fff;font-size:12px}
.ok{color:#17692b;font-weight:600}.bad{color:#a3271d;font-weight:600}
.gallery{display:flex;flex-wrap:wrap;gap:14px;align-items:flex-start}
figure{margin:0}figure.pic{flex:1 1 380px;max-width:640px}figure.wide{flex:1 1 100%}
figure img{max-width:100%;height:auto;border:1px solid #d6dbe1;background:#eee;display:block}
figure.vid{flex:1 1 420px;max-width:720px}figure video{width:100%;background:#000;display:block}
figcaption{font-size:12.5px;color:#444;margin-top:3px}
svg.plot{background:#fff;max-width:100%;height:auto}svg .frame{fill:none;stroke:#99a2ad}
svg .grid{stroke:#e3e7eb}svg .tick{font-size:10px;fill:#555}svg .axis{font-size:11px;fill:#333}
svg .ptitle{font-size:13px;font-weight:600;fill:#1b1f24}svg .legend{font-size:11px;fill:#333}
img.thumb{max-width:200px;max-height:150px;display:block}
details summary{cursor:pointer;color:#3c6e9e;margin:4px 0}pre{background:#f3f4f6;padding:6px;overflow-x:auto}
ul.files{columns:3;margin:4px 0}
"""


def page(title: str, subtitle: str, sections: list[str]) -> str:
    """The whole document: ``title`` is plain text (escaped here), ``subtitle`` and ``sections`` are HTML."""
    return ("<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"generator\" content=\"camarray report\"><title>{esc(title)}</title>"
            f"<style>{CSS}</style></head><body><header><h1>{esc(title)}</h1><p>{subtitle}</p></header><main>"
            + "\n".join(s for s in sections if s) + "</main></body></html>\n")
