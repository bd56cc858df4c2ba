"""`camarray demo` — the README's first command — end to end on a small resolution."""

import json
import subprocess
import sys


def test_demo_writes_its_pictures_and_scores(tmp_path):
    out, run = tmp_path / "results", tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "camarray.cli", "demo", "--out", str(out), "--run-dir", str(run),
                        "--resolution", "320x240", "--spp", "1"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    for name in summary["files"]:
        assert (out / name).stat().st_size > 0, name
    assert set(summary["scores"]) == {"naive", "retimed", "retimed_sliced"}
    assert summary["seed"] == 0
