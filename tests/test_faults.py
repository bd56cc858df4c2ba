"""What camarray promises under faults, each promise tested by injecting its fault and checked against an
undisturbed run's bytes (README "What camarray promises under faults"):

* a full disk: one line, exit 2, nothing complete; run again after space is freed: identical bytes;
* two writers on one ``--out``: the second exits at once naming the first; a dead writer's lock is taken over;
* SIGTERM (a scheduler stopping the job): one line within seconds, exit 143, nothing complete, no traceback,
  no process left; run again: identical bytes;
* a part truncated after its rename (a power cut): detected on resume, rendered again, never assembled.

The killed render (SIGKILL) is ``tests/test_parts.py``'s; the killed Dask worker is ``tests/test_dataset.py``'s.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import run_main, tree_bytes

from common.outputs import lock_path
from simulator.parts import PARTS_DIR, plan_parts, render_part, start

#: a small render: 8 cameras at 32×24, two parts of 4 cameras (so that it can also be resumed part by part)
RENDER = ["render", "fan", "--cameras", "8", "--resolution", "32x24", "--spp", "1", "--duration", "0.05", "--quiet"]
CAMARRAY = [sys.executable, "-m", "camarray.cli"]


@pytest.fixture(scope="module")
def undisturbed(module_tmp):
    """The bytes of the render nothing happened to."""
    out = module_tmp("undisturbed") / "cap"
    p = subprocess.run([*CAMARRAY, *RENDER, "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return tree_bytes(str(out))


def _same_bytes(out, undisturbed) -> None:
    got = tree_bytes(str(out))
    assert sorted(got) == sorted(undisturbed)
    assert [k for k in got if got[k] != undisturbed[k]] == []


def _complete(out) -> bool:
    try:
        with open(os.path.join(out, "manifest.json")) as f:
            return bool(json.load(f).get("complete"))
    except (OSError, ValueError):
        return False


@contextlib.contextmanager
def _small_disk(path, size: str):
    """A file system of ``size`` at ``path`` (a tmpfs: needs root), or None where it cannot be mounted."""
    path.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                             capture_output=True).returncode == 0
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_a_full_disk_is_one_line_and_a_rerun_after_freeing_space_matches(tmp_path, undisturbed, capfd,
                                                                        monkeypatch):
    disk = tmp_path / "disk"
    with _small_disk(disk, "256k") as mounted:
        out = disk / "cap"
        if not mounted:  # not root: the same fault through the writer, after N files
            import simulator.exr as exr

            real, calls = exr.os.replace, []

            def replace(src, dst):
                calls.append(dst)
                if len(calls) > 20:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), dst)
                return real(src, dst)

            monkeypatch.setattr(exr.os, "replace", replace)
        p = run_main([*RENDER, "--out", str(out)], capfd)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1, p.stderr
        assert "No space left on device" in lines[0] and "run the same command again" in lines[0], lines[0]
        assert "Traceback" not in p.stderr and not _complete(out)  # nothing claims completeness
        monkeypatch.undo()
        if mounted:  # space freed: the same file system, larger
            assert subprocess.run(["mount", "-o", "remount,size=64m", str(disk)]).returncode == 0
        p = run_main([*RENDER, "--out", str(out)], capfd)
        assert p.returncode == 0, p.stderr
        _same_bytes(out, undisturbed)


def test_a_disk_clearly_too_small_is_refused_before_rendering(tmp_path, capfd):
    disk = tmp_path / "disk"
    with _small_disk(disk, "64k") as mounted:
        if not mounted:
            pytest.skip("needs root to mount a small tmpfs")
        p = run_main([*RENDER, "--out", str(disk / "cap")], capfd)
        assert p.returncode == 2 and "MB are free there" in p.stderr, p.stderr
        assert not (disk / "cap").exists()


def _wait_for(predicate, proc, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None and not predicate():
        time.sleep(0.02)
    assert proc.poll() is None, "the first writer finished before the fault: give it more work"


def test_a_second_writer_exits_at_once_naming_the_first(tmp_path, undisturbed, capfd):
    out = tmp_path / "cap"
    first = subprocess.Popen([*CAMARRAY, *RENDER, "--out", str(out)], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: (out / "manifest.json").exists(), first)
    t0 = time.monotonic()
    p = run_main([*RENDER, "--out", str(out)], capfd)
    assert p.returncode == 2 and time.monotonic() - t0 < 10, p.stderr
    assert f"is being written by process {first.pid}" in p.stderr and "choose another --out" in p.stderr, p.stderr
    _, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    _same_bytes(out, undisturbed)  # the loser changed nothing
    assert not os.path.exists(lock_path(str(out)))  # released


def test_a_dead_writers_lock_is_taken_over_and_said(tmp_path, capfd):
    out = tmp_path / "cap"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a process id that is gone
    with open(lock_path(str(out)), "w") as f:
        json.dump({"pid": dead.pid, "since": time.time() - 60}, f)
    p = run_main([*RENDER, "--out", str(out)], capfd)
    assert p.returncode == 0 and f"taking over {out} from process {dead.pid}, which is gone" in p.stderr, p.stderr


def _children(pid: int) -> list[int]:
    p = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(x) for x in p.stdout.split()]


def test_sigterm_stops_within_seconds_in_one_line_and_a_rerun_matches(tmp_path, undisturbed, capfd):
    out = tmp_path / "cap"
    proc = subprocess.Popen([*CAMARRAY, *RENDER, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    _wait_for(lambda: (out / "manifest.json").exists(), proc)  # rendering (its parts)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 10, "SIGTERM took more than 10 s to stop the render"
    lines = stderr.strip().splitlines()
    assert proc.returncode == 143 and len(lines) == 1 and lines[0].startswith("camarray: terminated"), stderr
    assert "run the same command again" in lines[0] and "Traceback" not in stderr
    assert not _complete(out) and not _children(proc.pid)
    p = run_main([*RENDER, "--out", str(out)], capfd)
    assert p.returncode == 0, p.stderr
    _same_bytes(out, undisturbed)


def test_a_truncated_part_is_rendered_again_never_assembled(tmp_path, capfd):
    from camarray.cli import build_parser
    from camarray.cli.options import capture_config_from_args

    out = tmp_path / "cap"
    parser, _ = build_parser()
    cfg = capture_config_from_args(parser.parse_args([*RENDER, "--out", str(out)]))
    parts = plan_parts(cfg, 4)
    start(str(out), cfg, parts)
    path, _ = render_part(cfg, str(out), parts[0])  # one part finished, renamed into place ...
    frame = os.path.join(path, "cameras", sorted(os.listdir(os.path.join(path, "cameras")))[0])
    victim = os.path.join(frame, sorted(os.listdir(frame))[0])
    with open(victim, "r+b") as f:  # ... then a power cut: its file is short
        f.truncate(os.path.getsize(victim) // 2)
    p = run_main([*RENDER, "--part-cameras", "4", "--out", str(out)], capfd)
    assert p.returncode == 0 and "parts were already rendered" not in p.stdout, p.stdout + p.stderr
    assert not os.path.exists(os.path.join(out, PARTS_DIR))
    assert run_main([*RENDER, "--part-cameras", "4", "--out", str(tmp_path / "ref")], capfd).returncode == 0
    _same_bytes(out, tree_bytes(str(tmp_path / "ref")))  # as the same parts rendered undisturbed


def test_one_command_writing_two_outputs_into_one_directory_locks_it_once(tmp_path):
    """``camarray report DIR --out X/page.html --screenshot X/shot.png`` checks X twice: the lock is re-entrant
    within a process (it refused itself once), and still excludes another process."""
    from common.outputs import OutputBusy, output_lock

    out = str(tmp_path / "pages")
    with output_lock(out), output_lock(out):
        probe = subprocess.run([sys.executable, "-c", "import sys; from common.outputs import output_lock\n"
                                f"with output_lock({out!r}): pass"], capture_output=True, text=True,
                               cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        assert probe.returncode != 0 and OutputBusy.__name__ in probe.stderr, probe.stderr
    assert not os.path.exists(lock_path(out))
