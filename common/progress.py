"""Progress bars, one home: tqdm on stderr, hidden when stderr is not a terminal (``disable=None``) and when
the caller asks for none (``--quiet``). Every long stage of a command shows one (renders, captures, calibration
fitting, reconstruction and scoring, datasets)."""

from __future__ import annotations

import sys
from collections.abc import Iterable

__all__ = ["progress_bar", "Stages"]


def progress_bar(desc: str, unit: str, iterable: Iterable | None = None, total: int | None = None,
                 enabled: bool = True):
    """A tqdm bar named ``desc`` counting ``unit``: over ``iterable`` (iterate it) or to ``total`` (call
    ``update``); a bar that shows nothing when ``enabled`` is false or stderr is not a terminal."""
    from tqdm import tqdm  # noqa: PLC0415  (tqdm only when a bar is made: the command line starts faster)

    return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, mininterval=0.5,
                dynamic_ncols=True, disable=None if enabled else True)


class Stages:
    """A bar over a job's named stages, for work done in a few long steps rather than many short ones
    (calibration fitting, reconstruction): ``with Stages("camarray calibrate", names) as s: s.start(name) …``;
    the bar names the stage in progress and advances as each one starts after the first."""

    def __init__(self, desc: str, names: Iterable[str], enabled: bool = True):
        self.names = list(names)
        self.bar = progress_bar(desc, "stage", total=len(self.names), enabled=enabled)
        self.done = -1

    def start(self, name: str) -> None:
        if name not in self.names:
            raise ValueError(f"unknown stage {name!r}; the stages are: {', '.join(self.names)}")
        if self.done >= 0:
            self.bar.update(1)
        self.done += 1
        self.bar.set_postfix_str(name, refresh=True)

    def __enter__(self) -> Stages:
        return self

    def __exit__(self, *exc) -> None:
        if self.done >= 0 and exc[0] is None:
            self.bar.update(1)
        self.bar.close()
