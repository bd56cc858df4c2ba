"""Choosing a safe Mitsuba variant: never let Dr.Jit pick libLLVM 15 (it aborts the process)."""

import common.jit as jit
import simulator.mitsuba_env as env


def test_prefers_newest_llvm_at_least_16(monkeypatch, tmp_path):
    files = {}
    for name in ("libLLVM-15.so.1", "libLLVM.so.19.1", "libLLVM-17.so", "libLLVM-14.0.6.so.1"):
        p = tmp_path / name
        p.write_text("")
        files[name] = str(p)
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.setattr(jit, "_SEARCH_GLOBS", (str(tmp_path / "libLLVM*.so*"),))
    assert jit.find_libllvm() == files["libLLVM.so.19.1"]
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", files["libLLVM-15.so.1"])  # too old: ignored
    assert jit.find_libllvm() == files["libLLVM.so.19.1"]


def test_no_new_llvm_means_scalar(monkeypatch, tmp_path):
    (tmp_path / "libLLVM-15.so.1").write_text("")
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.setattr(jit, "_SEARCH_GLOBS", (str(tmp_path / "libLLVM*.so*"),))
    assert jit.find_libllvm() is None
    assert env.choose_variant("llvm_ad_rgb", None) == "scalar_rgb"
    assert env.choose_variant("llvm_ad_rgb", "/x/libLLVM.so.19") == "llvm_ad_rgb"
    assert env.choose_variant("scalar_rgb", None) == "scalar_rgb"


def test_scalar_fallback_renders_with_one_line_warning(tmp_path):
    """Without a usable libLLVM, camarray warns once and renders with scalar_rgb — the same image."""
    import json
    import os
    import subprocess
    import sys

    import numpy as np

    from simulator.exr import read_exr

    args = ["render", "white", "--rig", "grid", "--grid", "1x1", "--resolution", "12x9", "--spp", "16",
            "--gt-spp", "1", "--duration", "0.001", "--no-variation", "--quiet"]
    env = {k: v for k, v in os.environ.items() if k not in ("DRJIT_LIBLLVM_PATH", "CAMARRAY_VARIANT")}
    images = {}
    for name, extra in (("scalar", {"CAMARRAY_LIBLLVM_SEARCH": str(tmp_path / "none*.so")}), ("llvm", {})):
        out = tmp_path / name
        p = subprocess.run([sys.executable, "-m", "camarray.cli", *args, "--out", str(out)],
                           capture_output=True, text=True, env={**env, **extra, "PYTHONFAULTHANDLER": "1"})
        assert p.returncode == 0, p.stderr
        warnings = [x for x in p.stderr.splitlines() if "warning" in x]
        assert len(warnings) == (1 if name == "scalar" else 0), p.stderr
        assert name != "scalar" or "scalar_rgb" in warnings[0]
        frame = json.loads((out / "manifest.json").read_text())["frames"][0]["path"]
        images[name] = read_exr(str(out / frame))[0]
    # same scene, same camera: the same picture up to Monte Carlo noise
    assert abs(images["scalar"].mean() - images["llvm"].mean()) < 0.02 * images["llvm"].mean()
    assert np.corrcoef(images["scalar"].ravel(), images["llvm"].ravel())[0, 1] > 0.9
