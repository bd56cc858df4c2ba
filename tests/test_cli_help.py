"""The command line tells the truth about itself: every ``--help`` default is the parser's own (the value the
command uses, derived from the presets table), and every error's advice names only options that exist —
on the command that failed, unless the advice names another command."""

import argparse
import ast
import pathlib
import re

import pytest
from conftest import run_main

from camarray.apps.presets import APP_PRESETS
from camarray.cli import build_parser

ROOT = pathlib.Path(__file__).resolve().parents[1]
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
COMMAND = re.compile(r"camarray ((?:sensor )?[a-z]+)")


def _commands() -> dict[str, argparse.ArgumentParser]:
    """Every command's parser by its name as typed (``sensor ptc`` included)."""
    parser, _ = build_parser()
    out = {}

    def walk(p: argparse.ArgumentParser, prefix: str) -> None:
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    out[f"{prefix}{name}"] = child
                    walk(child, f"{prefix}{name} ")

    walk(parser, "")
    return out


def _options(p: argparse.ArgumentParser) -> set[str]:
    return {s for a in p._actions for s in a.option_strings}


def test_every_stated_default_is_the_parsers_own():
    """A help string that states a value's default shows it with ``%(default)s`` (the parser's value, which
    is what the command runs with). Flags (``store_true``) and repeatable options describe their default in
    words; so does an option whose default is computed when the command runs (``None``: ``--gt-spp``)."""
    hand_written = []
    for name, p in _commands().items():
        for a in p._actions:
            text = a.help or ""
            if "default" not in text or a.default is None or a.nargs == 0 or isinstance(a.default, list):
                continue
            if "%(default)" not in text:
                hand_written.append(f"{name} {'/'.join(a.option_strings) or a.dest}: {text!r}")
    assert not hand_written, "\n".join(hand_written)


@pytest.mark.parametrize("command", ["render", "run", "sap", "hybrid", "mosaic", "interpolate"])
def test_capture_defaults_come_from_the_presets_table(command):
    """What ``--help`` shows is the preset's: the parser's defaults are the table's capture."""
    preset = APP_PRESETS[command].capture
    p = _commands()[command]
    assert p.get_default("scene") == preset.scene
    assert p.get_default("duration") == preset.duration_s
    assert tuple(p.get_default("resolution")) == tuple(preset.rig.resolution)
    assert p.get_default("spp") == preset.render.spp
    assert p.get_default("rig") == preset.rig.preset
    assert p.get_default("trigger") == preset.timing.trigger
    assert p.get_default("distance") == preset.rig.object_distance_m
    help_text = p.format_help()
    w, h = preset.rig.resolution
    assert f"(default {w}x{h})" in help_text and f"(default {preset.duration_s:.6g})" in help_text


def test_the_demo_help_shows_the_demo_presets_size():
    demo = APP_PRESETS["demo"].capture
    assert "(default {}x{})".format(*demo.rig.resolution) in _commands()["demo"].format_help()


def _advised(message: str, command: str) -> list[tuple[str, str]]:
    """``(command, --option)`` for every option the message names: the failing command's, unless the option
    follows a ``camarray OTHER`` in the same message."""
    out, owner = [], command
    for m in sorted([*OPTION.finditer(message), *COMMAND.finditer(message)], key=lambda m: m.start()):
        if m.group(0).startswith("camarray "):
            owner = m.group(1)
        else:
            out.append((owner, m.group(0)))
    return out


def _raised_messages() -> list[tuple[str, str]]:
    """``(where, text)`` of every string constant inside a ``raise`` in the code (f-strings' literal parts)."""
    found = []
    for path in sorted(ROOT.glob("*/**/*.py")):
        if path.parts[len(ROOT.parts)] in ("tests", ".venv", ".venv-emva", "out", "results"):
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and node.exc is not None:
                for c in ast.walk(node.exc):
                    if isinstance(c, ast.Constant) and isinstance(c.value, str):
                        found.append((f"{path.relative_to(ROOT)}:{node.lineno}", c.value))
    return found


def test_every_option_an_error_names_exists():
    """No error advises an option that no command has (e.g. the MPEG-2 encoder's ``--bitrate`` advice when
    ``camarray run`` had none): every ``--option`` in a raised message is some command's option."""
    commands = _commands()
    known = set().union(*(_options(p) for p in commands.values())) | _options(build_parser()[0])  # + camarray's own
    missing = [f"{where}: {opt} in {text!r}" for where, text in _raised_messages()
               for opt in OPTION.findall(text) if opt not in known]
    assert not missing, "\n".join(missing)


ADVICE_CASES = {  # errors whose advice names options: each must be an option of the command that failed
    "run-tiny-mpeg2": ["run", "fan", "--resolution", "8x6", "--stream", "mpeg2", "--bitrate", "0", "--out", "{out}"],
    "run-gop-with-raw": ["run", "fan", "--stream", "raw", "--gop", "3", "--out", "{out}"],
    "capture-not-a-dir": ["capture", "{out}/none"],
    "render-motion-to": ["render", "ball", "--motion-to", "0.01", "--out", "{out}"],
    "render-grid": ["render", "fan", "--grid", "4x4", "--out", "{out}"],
    "hybrid-trigger": ["hybrid", "--trigger", "staggered", "--out", "{out}"],
    "interpolate-short": ["interpolate", "ball", "--duration", "0.05", "--out", "{out}"],
    "run-overlap-too-long": ["run", "fan", "--overlap", "60", "--out", "{out}"],
    "render-duration-1e9": ["render", "fan", "--duration", "1e9", "--out", "{out}"],
}


@pytest.mark.parametrize("case", list(ADVICE_CASES))
def test_an_errors_advice_names_the_failing_commands_own_options(case, tmp_path, capfd):
    argv = [a.format(out=tmp_path / "o") for a in ADVICE_CASES[case]]
    p = run_main(argv, capfd)
    assert p.returncode == 2, p.stderr
    commands = _commands()
    name = argv[0]
    wrong = [(owner, opt) for owner, opt in _advised(p.stderr, name)
             if owner in commands and opt not in _options(commands[owner])]
    assert not wrong, (p.stderr, wrong)
