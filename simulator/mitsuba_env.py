"""Loading Mitsuba safely, on the back end that :mod:`common.jit` chooses.

Dr.Jit must be pointed at a libLLVM ≥ 16 before it is imported (:func:`common.jit.prepare_llvm`); when there
is none, an LLVM variant falls back to ``scalar_rgb`` (same images, slower) with a one-line warning. See
``docs/notes/mitsuba.md``.

Nothing happens on import; :func:`load_mitsuba` does the work once.
"""

from __future__ import annotations

import sys
from types import ModuleType

import numpy as np

from common.jit import (
    DEFAULT_VARIANT,
    MIN_LLVM_MAJOR,
    apply_thread_count,
    backend_of,
    prepare_llvm,
    requested_variant,
)

__all__ = ["choose_variant", "load_mitsuba", "to_jit"]

_loaded: tuple[ModuleType, str] | None = None


def choose_variant(prefer: str, libllvm: str | None) -> str:
    """The variant to use: ``prefer`` unless it needs LLVM and no libLLVM ≥ 16 exists."""
    if backend_of(prefer) == "llvm" and libllvm is None:
        return "scalar_rgb"
    return prefer


def load_mitsuba(prefer: str = DEFAULT_VARIANT) -> tuple[ModuleType, str]:
    """Import Mitsuba with a safe variant and return ``(mitsuba, variant)``.

    ``prefer`` is used when a suitable libLLVM exists (or it is not an LLVM
    variant); otherwise ``scalar_rgb`` is chosen and a warning printed to stderr.
    ``CAMARRAY_VARIANT`` in the environment overrides ``prefer``.
    """
    global _loaded
    if _loaded is not None:
        return _loaded
    prefer = requested_variant(prefer)
    lib = prepare_llvm() if backend_of(prefer) == "llvm" else None
    variant = choose_variant(prefer, lib)
    if lib is None and variant != prefer:
        print(
            f"camarray: warning: no libLLVM >= {MIN_LLVM_MAJOR} found (apt-get install libllvm19); "
            "using the slower scalar_rgb variant (and Mitsuba's noisier path integrator)",
            file=sys.stderr,
        )
    import mitsuba as mi  # noqa: PLC0415 — deliberately late: the environment must be set first

    mi.set_variant(variant)
    import drjit as dr  # noqa: PLC0415 — loaded by Mitsuba's variant above

    apply_thread_count(dr)
    _loaded = (mi, variant)
    return _loaded


def to_jit(array_type, values):
    """A Dr.Jit array that owns a copy of the NumPy ``values``.

    In the LLVM variants ``mi.Float(numpy_array)`` (and ``UInt32``, ``TensorXf``)
    *aliases* the NumPy buffer: when the NumPy array is freed, the Dr.Jit array
    (a mesh's vertices, a sensor's pixel list) silently reads reused memory, and
    renders change with the process's history. One opaque arithmetic operation,
    evaluated at once, makes Dr.Jit allocate and fill its own buffer.
    """
    import drjit as dr  # noqa: PLC0415 — only after load_mitsuba()

    if not dr.is_jit_v(array_type):  # scalar variants: plain dynamic arrays (they copy)
        values = np.asarray(values)
        return (dr.scalar.ArrayXu if values.dtype.kind in "ui" else dr.scalar.ArrayXf)(values)
    x = array_type(values)
    x = x + dr.opaque(array_type, 0)
    dr.eval(x)
    return x
