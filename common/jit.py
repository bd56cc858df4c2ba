"""The Dr.Jit back end, chosen in one place: from the Mitsuba variant, LLVM (the CPU; the default, and CI's only
requirement) or CUDA (a GPU).

The renderer follows the variant it loads (``mi.Float`` is ``drjit.llvm.ad.Float`` or ``drjit.cuda.ad.Float``);
the reconstruction kernels (:mod:`pipeline.kernels`) use no Mitsuba and take their arrays from
:func:`jit_arrays`. Both read the same request: ``CAMARRAY_VARIANT`` in the environment, else
:data:`DEFAULT_VARIANT`. No other module names a back end (``tests/test_jit_backend.py`` checks).

Mitsuba 3.9's ``llvm_*`` variants need libLLVM ≥ 16: with the libLLVM 15 that Debian 12 ships, Dr.Jit aborts the
whole process (``LLVM ERROR: Cannot select: fminimum``) rather than raising. So camarray never lets Dr.Jit
search for a library itself: :func:`prepare_llvm` sets ``DRJIT_LIBLLVM_PATH`` to a libLLVM ≥ 16 it found
(``docs/notes/mitsuba.md``).
"""

from __future__ import annotations

import glob
import importlib
import os
import re
import sys

from common.errors import ConfigError

__all__ = ["DEFAULT_VARIANT", "VARIANT_ENV", "THREADS_ENV", "MIN_LLVM_MAJOR", "requested_variant", "backend_of",
           "find_libllvm", "prepare_llvm", "kernels_available", "jit_arrays", "requested_threads", "apply_thread_count"]

DEFAULT_VARIANT = "llvm_ad_rgb"  #: Mitsuba's vectorised CPU variant, with automatic differentiation
VARIANT_ENV = "CAMARRAY_VARIANT"  #: e.g. ``cuda_ad_rgb`` to render and reconstruct on a GPU
THREADS_ENV = "CAMARRAY_THREADS"  #: Dr.Jit's worker threads in this process (unset: one per core)
MIN_LLVM_MAJOR = 16  #: the first libLLVM that Dr.Jit 1.5 runs on (docs/notes/mitsuba.md)
_BACKENDS = ("llvm", "cuda")  #: a variant's prefix → Dr.Jit's array module ``drjit.<prefix>``
_SEARCH_GLOBS = (
    "/usr/lib/x86_64-linux-gnu/libLLVM*.so*",
    "/usr/lib/aarch64-linux-gnu/libLLVM*.so*",
    "/usr/lib/llvm-*/lib/libLLVM*.so*",
    "/usr/lib64/libLLVM*.so*",
    "/usr/local/lib/libLLVM*.so*",
)


def requested_variant(prefer: str = DEFAULT_VARIANT) -> str:
    """The Mitsuba variant asked for: ``CAMARRAY_VARIANT``, else ``prefer``."""
    return os.environ.get(VARIANT_ENV) or prefer


def backend_of(variant: str) -> str | None:
    """``"llvm"`` or ``"cuda"``: the Dr.Jit back end that ``variant`` runs on; ``None`` for the scalar variants."""
    prefix = variant.split("_", 1)[0]
    return prefix if prefix in _BACKENDS else None


def _major(path: str) -> int | None:
    match = re.search(r"libLLVM[-.]?(?:so\.)?(\d+)", os.path.basename(path))
    return int(match.group(1)) if match else None


def find_libllvm() -> str | None:
    """The newest libLLVM with major version ≥ 16 on this machine, or ``None``."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")  # a user's own choice wins when it is new enough
    if env and os.path.exists(env) and (_major(env) or 0) >= MIN_LLVM_MAJOR:
        return env
    found = []
    patterns = os.environ.get("CAMARRAY_LIBLLVM_SEARCH")  # colon-separated globs (tests use it)
    for pattern in patterns.split(":") if patterns is not None else _SEARCH_GLOBS:
        for path in glob.glob(pattern):
            major = _major(path)
            if major is not None and major >= MIN_LLVM_MAJOR and os.path.isfile(path):
                found.append((major, path))
    return max(found)[1] if found else None


def prepare_llvm() -> str | None:
    """Point Dr.Jit at a libLLVM ≥ 16 (``DRJIT_LIBLLVM_PATH``) before anything imports it; the library's path,
    or ``None`` where there is none (Dr.Jit's LLVM backend must then not be used)."""
    lib = find_libllvm()
    if lib is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = lib
    return lib


def requested_threads() -> int | None:
    """``CAMARRAY_THREADS``: how many threads Dr.Jit may run this process's kernels on, or ``None`` (unset: one
    per core, Dr.Jit's own default). Processes that share the cores set it — a dataset's task processes, the
    test suite's workers — so that their thread pools do not spin against each other."""
    text = os.environ.get(THREADS_ENV)
    if not text:
        return None
    if not text.isdecimal() or not text.isascii() or int(text) < 1:
        raise ConfigError(f"{THREADS_ENV}={text}: give a whole number of threads, at least 1, or unset it to use "
                          "every core")
    return int(text)


def apply_thread_count(dr) -> None:
    """Give Dr.Jit the thread count of :func:`requested_threads`, if one is asked for."""
    threads = requested_threads()
    if threads is not None and dr.thread_count() != threads:
        dr.set_thread_count(threads)


def kernels_available(variant: str | None = None) -> bool:
    """Whether the compiled reconstruction kernels can run on the requested back end: a libLLVM ≥ 16 for LLVM
    (prepared as a side effect), always for CUDA (:func:`jit_arrays` refuses a machine without a GPU)."""
    backend = backend_of(variant or requested_variant())
    if backend == "cuda":
        return True
    return prepare_llvm() is not None


def jit_arrays(variant: str | None = None):
    """``(drjit, arrays)``: Dr.Jit and its array module for the requested variant's back end (``drjit.llvm``
    or ``drjit.cuda``); a scalar variant's kernels run on LLVM. Refuses, in one line, a back end this machine
    cannot run."""
    variant = variant or requested_variant()
    backend = backend_of(variant) or "llvm"
    if backend == "llvm" and "drjit" not in sys.modules and prepare_llvm() is None:  # Dr.Jit would abort
        raise ConfigError(f"the compiled kernels need Dr.Jit's LLVM back end, and no libLLVM >= {MIN_LLVM_MAJOR} "
                          "was found: apt-get install libllvm19 (docs/notes/mitsuba.md)")
    import drjit as dr  # noqa: PLC0415 — only after DRJIT_LIBLLVM_PATH is set (module docstring)

    if not dr.has_backend(getattr(dr.JitBackend, backend.upper())):
        raise ConfigError(f"{VARIANT_ENV}={variant} asks for Dr.Jit's {backend.upper()} back end, which this "
                          f"machine does not have: unset {VARIANT_ENV} for the default {DEFAULT_VARIANT}")
    apply_thread_count(dr)
    return dr, importlib.import_module(f"drjit.{backend}")
