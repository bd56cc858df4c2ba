"""``camarray report`` of a dataset: its seed and configuration, a table of its samples, their scores.

A dataset directory holds ``dataset.json`` (kind ``camarray-dataset``: ``seed``, ``config``, ``complete``
and ``samples``, each with ``id``, ``scene``, ``rig``, ``sensor``, ``variation``, ``seed``, ``path`` and
``complete``) and, per sample, ``PATH/sample.json`` (kind ``camarray-sample``, its own ``complete`` and
optional ``scores``: {method: {metric: value}}) and an optional ``PATH/preview.png``. A sample is complete
when its ``sample.json`` says so (or, without one, its entry does), missing when its folder is absent.
"""

from __future__ import annotations

import math
import os
from collections import Counter

from camarray.report.files import link, media, picture_blocks, video_block
from camarray.report.html import esc, finite_number, flatten, fmt, kv_table, score_table
from common.jsonio import read_json_object

__all__ = ["dataset_blocks", "sample_state", "scores_markdown"]


def sample_state(d: str, entry: dict) -> tuple[str, dict | None]:
    """(``'complete'`` | ``'incomplete'`` | ``'missing'``, the sample's ``sample.json`` or None)."""
    sdir = os.path.join(d, str(entry.get("path") or os.path.join("samples", str(entry.get("id", "")))))
    if not os.path.isdir(sdir):
        return "missing", None
    sample = read_json_object(os.path.join(sdir, "sample.json"))
    done = sample.get("complete") if sample is not None else entry.get("complete")
    return ("complete" if done is True else "incomplete"), sample


def _variation(v) -> str:
    if isinstance(v, dict):
        return ", ".join(f"{esc(k)}={fmt(x)}" for k, x in v.items()) or "—"
    return fmt(v)


def _counts(samples: list[dict], key: str) -> str:
    c = Counter(str(s.get(key, "?")) for s in samples)
    return ", ".join(f"{k} ×{n}" for k, n in sorted(c.items()))


def _mean_scores(scored: list[tuple[str, dict]]) -> list[tuple[list[str], dict, object]]:
    sums: dict[str, dict[str, list[float]]] = {}
    for _, scores in scored:
        for method, m in scores.items():
            for k, v in (m.items() if isinstance(m, dict) else ()):
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                    sums.setdefault(method, {}).setdefault(k, []).append(float(v))
    rows = []
    for method, metrics in sums.items():
        n = max(len(v) for v in metrics.values())
        rows.append(([method, str(n)], {k: sum(v) / len(v) for k, v in metrics.items()}, None))
    return rows


def _stage_of(stages) -> dict[str, str]:
    """{method label: its stage} from a sample's ``stages`` ({stage: {"methods": [labels]} or {"note"}})."""
    if not isinstance(stages, dict):
        return {}
    return {m: name for name, st in stages.items() if isinstance(st, dict) for m in st.get("methods") or ()}


def _by_stage(scored: list[tuple[str, dict, bool, object]]) -> tuple[dict, list[tuple[str, str, str]]]:
    """The samples' scores grouped by stage, {stage: [(sample, method, metrics, complete)]}, and the stages
    that could not run on a sample, [(sample, stage, why)]."""
    by_stage: dict[str, list[tuple[str, str, dict, bool]]] = {}
    notes = []
    for sid, scores, ok, stages in scored:
        of = _stage_of(stages)
        for method, m in scores.items():
            if isinstance(m, dict):
                by_stage.setdefault(of.get(method, "scores"), []).append((sid, method, m, ok))
        notes += [(sid, name, st["note"]) for name, st in (stages or {}).items() if isinstance(st, dict) and "note" in st]
    return by_stage, notes


def _score_blocks(scored: list[tuple[str, dict, bool, object]]) -> list[tuple[str, str]]:
    """One pair of tables per stage (high-speed, depth, refocus, …): its methods' means over the complete
    samples, then per sample; and the stages that could not run on a sample, with why."""
    note = ('<p class="note">↑ higher is better, ↓ lower is better; the best value of each column is marked '
            "green (per sample in the second table).</p>")
    by_stage, notes = _by_stage(scored)
    blocks = []
    for stage, rows in by_stage.items():
        title = "Scores" if stage == "scores" else f"Scores: {stage}"
        done: dict[str, dict] = {}
        for sid, method, m, ok in rows:
            if ok:
                done.setdefault(sid, {})[method] = m
        if done:
            blocks.append((f"{title}, mean over {len(done)} complete samples",
                           note + score_table(_mean_scores(list(done.items())), ["method", "samples"])))
        blocks.append((f"{title}, per sample", score_table([([sid, method], m, sid) for sid, method, m, _ in rows],
                                                           ["sample", "method"])))
    if notes:
        items = "".join(f"<li>{esc(sid)} · {esc(stage)}: {esc(text)}</li>" for sid, stage, text in notes)
        blocks.append(("Stages not run", f'<ul class="notes">{items}</ul>'))
    return blocks


def scores_markdown(d: str) -> str:
    """The dataset ``d``'s scores as markdown (``OUT/scores.md``): a table per stage, a row per sample and
    method, its numbers to 4 significant digits; then the stages not run and why."""
    from camarray.apps.common import markdown_table  # noqa: PLC0415 — the applications' table, loaded when used

    ds = read_json_object(os.path.join(d, "dataset.json"), required=True)
    scored = []
    for s in ds.get("samples", []):
        state, sample = sample_state(d, s)
        if sample and isinstance(sample.get("scores"), dict):
            scored.append((f"{s['id']} ({s.get('scene')} × {s.get('rig')})", sample["scores"], state == "complete",
                           sample.get("stages")))
    by_stage, notes = _by_stage(scored)
    lines = [f"# Scores of the dataset {os.path.basename(os.path.abspath(d))}", "",
             "Regenerated by `camarray dataset` from each sample's `sample.json`; an incomplete sample is marked *."]
    for stage, rows in by_stage.items():
        cols = list(dict.fromkeys(k for _, _, m, _ in rows for k, v in m.items() if finite_number(v) is not None))
        table = [[sid + ("" if ok else " *"), method, *(_cell(m.get(c)) for c in cols)] for sid, method, m, ok in rows]
        lines += ["", f"## {stage}", "", *markdown_table(["sample", "method", *cols], table)]
    if notes:
        lines += ["", "## Stages not run", "", *(f"- {sid} · {stage}: {why}" for sid, stage, why in notes)]
    return "\n".join(lines) + "\n"


def _cell(v) -> str:
    return "—" if finite_number(v) is None else f"{v:.4g}"


def dataset_blocks(d: str, base: str, exclude: set[str]) -> list[tuple[str, str]]:
    """The blocks of a dataset's page (see the module's docstring)."""
    ds = read_json_object(os.path.join(d, "dataset.json"), required=True)
    samples = [s for s in ds.get("samples", []) if isinstance(s, dict)] if isinstance(ds.get("samples"), list) else []
    states = [sample_state(d, s) for s in samples]
    n = Counter(state for state, _ in states)
    summary = [("kind", ds.get("kind")), ("version", ds.get("version")), ("seed", ds.get("seed")),
               ("dataset complete", ds.get("complete")), ("samples", len(samples)),
               ("complete", n["complete"]), ("incomplete", n["incomplete"]), ("missing (no folder)", n["missing"]),
               ("scenes", _counts(samples, "scene")), ("rigs", _counts(samples, "rig")),
               ("sensors", _counts(samples, "sensor"))]
    done = n["complete"] == len(samples) and ds.get("complete") is True
    verdict = (f'<p class="{"ok" if done else "bad"}">{n["complete"]} of {len(samples)} samples complete'
               + ("" if done else " — an unfinished dataset: run its command again to finish it") + "</p>")
    blocks = [("Summary", verdict + f'<div class="cols">{kv_table(summary)}</div>')]
    if isinstance(ds.get("config"), dict) and ds["config"]:
        blocks.append(("Configuration (dataset.json's config)", kv_table(flatten(ds["config"]))))
    rows, scored = [], []
    for s, (state, sample) in zip(samples, states, strict=True):
        sdir = os.path.join(d, str(s.get("path") or os.path.join("samples", str(s.get("id", "")))))
        prev = os.path.join(sdir, str((sample or {}).get("preview") or "preview.png"))
        thumb = (f'<a href="{esc(link(prev, base))}"><img class="thumb" src="{esc(link(prev, base))}" '
                 f'alt="preview of {esc(s.get("id"))}" loading="lazy"></a>' if os.path.isfile(prev) else "—")
        ident = (f'<a href="{esc(link(sdir, base))}/">{esc(s.get("id"))}</a>' if state != "missing"
                 else esc(s.get("id")))
        mark = {"complete": '<span class="ok">complete</span>', "incomplete": '<span class="bad">incomplete</span>',
                "missing": '<span class="bad">missing</span>'}[state]
        rows.append(f"<tr><td>{thumb}</td><th>{ident}</th><td>{fmt(s.get('scene'))}</td><td>{fmt(s.get('rig'))}</td>"
                    f"<td>{fmt(s.get('sensor'))}</td><td>{_variation(s.get('variation'))}</td>"
                    f'<td class="num">{fmt(s.get("seed"))}</td>'
                    f'<td class="num">{fmt((sample or {}).get("cameras"))}</td>'
                    f'<td class="num">{fmt((sample or {}).get("frames"))}</td><td>{mark}</td></tr>')
        scores = (sample or {}).get("scores") or s.get("scores")
        if isinstance(scores, dict) and scores:
            scored.append((str(s.get("id")), scores, state == "complete", (sample or {}).get("stages")))
    head = "".join(f"<th>{h}</th>" for h in ("preview", "id", "scene", "rig", "sensor", "variation", "seed", "cameras",
                                                  "frames", "state"))
    blocks.append((f"Samples ({len(samples)})", f'<div class="scroll"><table class="scores samples"><thead><tr>{head}'
                   f'</tr></thead><tbody>{"".join(rows)}</tbody></table></div>'))
    if scored:
        blocks += _score_blocks(scored)
    pngs, mp4s = media(d, exclude)
    return [*blocks, video_block(mp4s, base), *picture_blocks(pngs, base)]
