"""One module chooses the Dr.Jit back end (common/jit.py); the renderer and the reconstruction kernels follow the
requested variant, LLVM by default (issue 28, item 4)."""

from __future__ import annotations

import os
import pathlib
import re

import pytest

import common.jit as jit
from common.errors import ConfigError

ROOT = pathlib.Path(__file__).parent.parent
LAYERS = ("common", "scenes", "simulator", "sensors", "pipeline", "evaluation", "camarray")
NAMES_A_BACKEND = re.compile(r"\b(?:drjit|dr)\.(?:llvm|cuda)\b|\bimport\s+(?:llvm|cuda)\b")


def test_no_module_but_common_jit_names_a_backend():
    offenders = []
    for layer in LAYERS:
        for path in sorted((ROOT / layer).rglob("*.py")):
            if path == ROOT / "common" / "jit.py":
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if NAMES_A_BACKEND.search(line):
                    offenders.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_the_scan_finds_a_backend_named_by_module():  # the scan itself can fail
    for line in ("import drjit.llvm as jit", "x = dr.cuda.Float(1)", "from drjit.cuda import Float"):
        assert NAMES_A_BACKEND.search(line), line
    assert not NAMES_A_BACKEND.search("import drjit as dr  # the LLVM back end")


def test_a_variant_names_its_backend():
    assert jit.backend_of("llvm_ad_rgb") == "llvm"
    assert jit.backend_of("cuda_ad_rgb") == "cuda"
    assert jit.backend_of("cuda_rgb") == "cuda"
    assert jit.backend_of("scalar_rgb") is None


def test_the_environment_chooses_the_variant(monkeypatch):
    monkeypatch.delenv(jit.VARIANT_ENV, raising=False)
    assert jit.requested_variant() == jit.DEFAULT_VARIANT == "llvm_ad_rgb"
    assert jit.requested_variant("scalar_rgb") == "scalar_rgb"
    monkeypatch.setenv(jit.VARIANT_ENV, "cuda_ad_rgb")
    assert jit.requested_variant() == "cuda_ad_rgb"
    assert jit.requested_variant("scalar_rgb") == "cuda_ad_rgb"


def test_the_kernels_follow_the_requested_backend(monkeypatch):
    from pipeline import kernels

    monkeypatch.delenv(jit.VARIANT_ENV, raising=False)
    dr, arrays = kernels._dr()
    assert arrays.__name__ == "drjit.llvm"
    monkeypatch.setenv(jit.VARIANT_ENV, "cuda_ad_rgb")
    if dr.has_backend(dr.JitBackend.CUDA):  # a GPU machine: the kernels move there
        assert kernels._dr()[1].__name__ == "drjit.cuda"
    else:  # no GPU: one line that says so and how to go back, never a crash
        with pytest.raises(ConfigError, match=r"CAMARRAY_VARIANT=cuda_ad_rgb .* unset CAMARRAY_VARIANT"):
            kernels._dr()


def test_the_thread_count_is_asked_for_in_the_environment(monkeypatch):
    """CAMARRAY_THREADS sets Dr.Jit's threads (the suite's workers and a dataset's tasks share the cores); a bad
    value is one ConfigError that names it; unset leaves Dr.Jit's own default."""
    import subprocess
    import sys

    monkeypatch.delenv(jit.THREADS_ENV, raising=False)
    assert jit.requested_threads() is None
    for bad in ("0", "two", "-1", "²"):
        monkeypatch.setenv(jit.THREADS_ENV, bad)
        with pytest.raises(ConfigError, match=f"{jit.THREADS_ENV}={bad}: give a whole number"):
            jit.requested_threads()
    script = ("from simulator.mitsuba_env import load_mitsuba; load_mitsuba(); import drjit as dr; "
              "print(dr.thread_count())")
    for threads in ("1", "3"):
        env = {**os.environ, jit.THREADS_ENV: threads}
        p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT)
        assert p.returncode == 0 and p.stdout.split()[-1] == threads, p.stderr[-2000:]
