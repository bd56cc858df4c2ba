"""Shared fixtures: tiny rigs and captures so that the suite stays fast on 2 cores."""

import numpy as np
import pytest

from simulator.config import CaptureConfig, RenderConfig, RigConfig, TimingConfig


def tree_bytes(root: str) -> dict[str, bytes]:
    """Every file under ``root`` (relative path → its bytes): to compare two outputs byte for byte."""
    import os  # noqa: PLC0415

    out = {}
    for d, _, names in os.walk(root):
        for n in names:
            with open(os.path.join(d, n), "rb") as f:
                out[os.path.relpath(os.path.join(d, n), root)] = f.read()
    return out


def tiny_config(**kw) -> CaptureConfig:
    """A 2×2-camera rig at 48×36 px: enough to exercise every code path quickly."""
    rig = kw.pop("rig", RigConfig(preset="grid", grid_rows=2, grid_cols=2, resolution=(48, 36)))
    timing = kw.pop("timing", TimingConfig())
    render = kw.pop("render", RenderConfig(spp=2, gt_spp=2))
    kw.setdefault("duration_s", 1 / 30)  # one frame period: every camera fires once
    return CaptureConfig(rig=rig, timing=timing, render=render, **kw)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
