"""The README as a tested path: it quotes results/ right — every table copied from a results file matches that
file row for row, and the figures the README states in its text are the ones in the benchmark files (each
listed here with the file and field it comes from). A regenerated result that moves a figure fails here until
the README says the new one."""

import json
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _tables(text: str) -> list[list[str]]:
    """Every markdown table in ``text``: its lines, header first."""
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append(line.strip())
        elif current:
            tables.append(current)
            current = []
    return tables + ([current] if current else [])


RESULT_TABLES = {path: _tables(path.read_text()) for path in sorted((ROOT / "results").glob("**/*.md"))}


def _quoted_tables() -> list[tuple[int, list[str]]]:
    """The README's tables whose header is a results file's table header: (first line number, lines)."""
    headers = {t[0] for tables in RESULT_TABLES.values() for t in tables}
    out = []
    for table in _tables(README):
        if table[0] in headers:
            out.append((README.splitlines().index(table[0]) + 1, table))
    return out


def test_the_readme_quotes_tables_from_results():
    assert len(_quoted_tables()) >= 4  # the fan, the fan at 640x480, the balloon and its rupture table at least


@pytest.mark.parametrize("line, table", _quoted_tables(), ids=lambda v: f"README:{v}" if isinstance(v, int) else "")
def test_every_table_quoted_from_results_matches_its_file(line, table):
    """Some results file holds every row of the README's table (the header alone may be shared)."""
    rows = set(table[2:])
    holders = [path for path, tables in RESULT_TABLES.items() if any(rows <= set(t[2:]) for t in tables)]
    assert holders, (f"README.md line {line}: no file under results/ has all of this table's rows; the rows "
                     f"no results table has: {sorted(r for r in rows if not any(r in t for ts in RESULT_TABLES.values() for t in ts))}")


def _field(path: str, key: str) -> float:
    """The number at ``key`` (dotted) in a JSON file; ``key/1e6`` reads it in millions."""
    key, _, divisor = key.partition("/")
    value = json.loads((ROOT / path).read_text())
    for part in key.split("."):
        value = value[part]
    return float(value) / float(divisor or 1)


#: figures the README states in its text: (the README's words with {} for each figure, format, [(file, field)])
FIGURES = [
    ("**103.2 s vs 59.7 s, efficiency per worker T₁/(2·T₂) = {}**", "{:.2f}",
     [("results/benchmarks/dataset.json", "efficiency_per_worker")]),
    ("**{} s vs", "{:.1f}", [("results/benchmarks/dataset.json", "workers_1.wall_s")]),
    ("a task's process start is {} s (", "{:.2f}", [("results/benchmarks/dataset.json", "workers_1.process_start_s_mean")]),
    ("({} s with two workers)", "{:.2f}", [("results/benchmarks/dataset.json", "workers_2.process_start_s_mean")]),
    ("**{} ms per frame, ratio {}**", "{:.3g}", [("results/benchmarks/sensor.json", "sensor_ms_per_frame"),
                                                ("results/benchmarks/sensor.json", "ratio_sensor_to_render")]),
    ("63.9 M samples in {} s", "{:.1f}", [("results/benchmarks/render.json", "per_sample.wall_s")]),
    ("| {} M/s vs {} M/s: **{}** |", "{:.2f}", [("results/benchmarks/render.json", "per_sample.samples_per_s/1e6"),
                                               ("results/benchmarks/render.json", "per_sample.plain_mitsuba_samples_per_s/1e6"),
                                               ("results/benchmarks/render.json", "per_sample.ratio")]),
    ("| {} M/s vs {} M/s: **{}** |", "{:.2f}", [("results/benchmarks/render.json", "effective.pixel_frames_per_s/1e6"),
                                               ("results/benchmarks/render.json", "effective.plain_mitsuba_pixel_frames_per_s/1e6"),
                                               ("results/benchmarks/render.json", "effective.ratio")]),
    ("| {} M/s vs {} M/s: **{}**, {}× static-pixel reuse alone |", "{:.2f}", [
        ("results/benchmarks/render.json", "effective_static_light_reuse.pixel_frames_per_s/1e6"),
        ("results/benchmarks/render.json", "effective_static_light_reuse.plain_mitsuba_pixel_frames_per_s/1e6"),
        ("results/benchmarks/render.json", "effective_static_light_reuse.ratio"),
        ("results/benchmarks/render.json", "effective_static_light_reuse.ratio_to_static_pixel_reuse_alone")]),
    ("and still {}× over a 1 s take", "{:.2f}", [
        ("results/benchmarks/render_long_take.json", "effective_static_light_reuse.ratio_to_static_pixel_reuse_alone")]),
    ("`render_long_take.json`: {} s against {} s)", "{:.1f}", [
        ("results/benchmarks/render_long_take.json", "effective.wall_s"),
        ("results/benchmarks/render_long_take.json", "effective_static_light_reuse.wall_s")]),
    ("| peak memory (process RSS) | {} GB |", "{:.2f}", [("results/benchmarks/render.json", "peak_memory_gb")]),
    ("one frame peaks **{} MB** above", "{:.1f}", [("results/benchmarks/loader.json", "one_frame_peak_mb")]),
    ("the whole sample's frames, {} MB.", "{:.1f}", [("results/benchmarks/loader.json", "whole_sample_peak_mb")]),
    ("(MPEG-2; {} MB on disk", "{:.0f}", [("results/benchmarks/loader.json", "sample_mb_on_disk")]),
]


@pytest.mark.parametrize("words, fmt, fields", FIGURES, ids=[w[:40] for w, _, _ in FIGURES])
def test_every_figure_the_readme_states_is_its_files(words, fmt, fields):
    text = words.format(*(fmt.format(_field(path, key)) for path, key in fields))
    assert text in README, f"README.md should say {text!r} ({', '.join(f'{p}: {k}' for p, k in fields)})"


def _quick_start_lines() -> list[tuple[list[str], bool]]:
    """The Quick start's lines after set-up (continuations joined): each line's shell commands (``&&`` split)
    and whether its comment marks it *long*."""
    block = README.split("## Quick start", 1)[1].split("```bash", 2)[2].split("```", 1)[0]
    lines = []
    for line in re.sub(r"\\\n\s*", " ", block).splitlines():
        code, _, comment = line.partition("#")
        if code.strip():
            lines.append(([part.strip() for part in code.split("&&")], comment.strip().startswith("long")))
    return lines


def _quick_start_commands() -> list[str]:
    """The Quick start's ``.venv/bin/camarray …`` commands, arguments only."""
    return [part[len(".venv/bin/camarray "):] for parts, _ in _quick_start_lines() for part in parts
            if part.startswith(".venv/bin/camarray ")]


def test_the_quick_start_has_its_commands():
    assert len(_quick_start_commands()) >= 20


@pytest.mark.parametrize("command", _quick_start_commands())
def test_every_quick_start_command_parses_as_written(command):
    """Each Quick-start command is one the command line accepts as typed (options and values); that it also
    runs is what the tests of each command check at small sizes."""
    import shlex

    from camarray.cli import build_parser

    parser, handlers = build_parser()
    args = parser.parse_args(shlex.split(command))
    assert args.command in handlers


def test_every_quick_start_input_is_made_by_an_earlier_step():
    """A Quick-start command that reads a directory (``--method NAME=DIR``, a capture, a run) reads one that an
    earlier line writes: the README runs as written, in order."""
    block = README.split("## Quick start", 1)[1].split("```bash", 2)[2].split("```", 1)[0]
    made = set()
    for line in re.sub(r"\\\n\s*", " ", block).splitlines():
        code = line.split("#", 1)[0]
        for m in re.finditer(r"--method \w+=(\S+)", code):
            assert m.group(1) in made, f"{m.group(1)} is read before any step makes it: {line.strip()}"
        made |= set(re.findall(r"--out (\S+)", code)) | set(re.findall(r"cp -r \S+ (\S+)", code))


@pytest.mark.slow
def test_the_quick_start_runs_as_written_in_order(tmp_path, monkeypatch, capfd):
    """Every Quick-start line not marked *long* runs as written, in order (in this process, through
    :func:`camarray.cli.main`), from a scratch directory with a link to the repository's ``docs/``: it exits 0
    and each ``--out`` it names holds a finished output."""
    import shlex

    from conftest import run_main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "docs").symlink_to(ROOT / "docs")
    ran = []
    for parts, long in _quick_start_lines():
        if long:
            continue
        for part in parts:
            assert part.startswith(".venv/bin/camarray "), f"only camarray commands run here: {part}"
            argv = shlex.split(part)[1:]
            p = run_main(argv, capfd, timeout_s=300)
            assert p.returncode == 0, f"{part}: {p.stderr[-2000:]}"
            out = pathlib.Path(argv[argv.index("--out") + 1] if "--out" in argv else argv[argv.index("--plot") + 1])
            manifest = out / "manifest.json"
            assert (json.loads(manifest.read_text())["complete"] if manifest.exists() else any(out.iterdir())), part
            ran.append(argv[0])
    assert len(ran) >= 4, ran  # the quick renders (scene, rig, user scene) and the sampling plots
