"""Independent work on every core, its results in order: for per-camera steps whose cameras each draw from
their own seeded random stream, so that running them side by side gives the same bytes as one after the other.

Threads, not processes: the heavy parts (NumPy, SciPy's special functions, OpenCV, the MPEG-2 encoder) release
the GIL, and the inputs (frames, sensors) are shared without copying.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor

__all__ = ["ordered_map"]


def ordered_map(fn: Callable, items: Iterable, workers: int | None = None) -> Iterator:
    """``fn(item)`` for every item, on up to ``workers`` threads (default: the machine's cores), yielded in the
    items' order. If the caller stops early — an error in ``fn``, Ctrl-C, SIGTERM — the items not yet started
    are cancelled, so that the process ends as soon as the running ones finish."""
    items = list(items)
    n = max(1, min(len(items), workers or os.cpu_count() or 1))
    pool = ThreadPoolExecutor(n)
    try:
        futures = [pool.submit(fn, item) for item in items]
        for future in futures:
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
