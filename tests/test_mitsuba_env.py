"""Choosing a safe Mitsuba variant: never let Dr.Jit pick libLLVM 15 (it aborts the process)."""

import simulator.mitsuba_env as env


def test_prefers_newest_llvm_at_least_16(monkeypatch, tmp_path):
    files = {}
    for name in ("libLLVM-15.so.1", "libLLVM.so.19.1", "libLLVM-17.so", "libLLVM-14.0.6.so.1"):
        p = tmp_path / name
        p.write_text("")
        files[name] = str(p)
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.setattr(env, "_SEARCH_GLOBS", (str(tmp_path / "libLLVM*.so*"),))
    assert env.find_libllvm() == files["libLLVM.so.19.1"]
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", files["libLLVM-15.so.1"])  # too old: ignored
    assert env.find_libllvm() == files["libLLVM.so.19.1"]


def test_no_new_llvm_means_scalar(monkeypatch, tmp_path):
    (tmp_path / "libLLVM-15.so.1").write_text("")
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    monkeypatch.setattr(env, "_SEARCH_GLOBS", (str(tmp_path / "libLLVM*.so*"),))
    assert env.find_libllvm() is None
    assert env.choose_variant("llvm_ad_rgb", None) == "scalar_rgb"
    assert env.choose_variant("llvm_ad_rgb", "/x/libLLVM.so.19") == "llvm_ad_rgb"
    assert env.choose_variant("scalar_rgb", None) == "scalar_rgb"
