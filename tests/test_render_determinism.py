"""Same config + seed ⇒ the same bytes, with static-pixel reuse on (issue 25).

Static pixels are rendered once per camera at many samples (by default frames × spp: 12 at spp 4 and
three frames). Summed in Mitsuba's film, an entry whose samples straddled two of Dr.Jit's parallel LLVM
blocks (cut at multiples of the SIMD width: 8 lanes with AVX2, 16 with AVX-512) came out an ulp apart
from run to run (:mod:`simulator.flat_sensor` notes). Each case renders its capture twice in a row, in
process (the same renderers: the second run replays the first's frozen kernels), and asks for the same
bytes. The static spp is set (12: the default's value for three frames; 100: more entries on block
boundaries), so that a one-frame global-shutter capture — a few time bins — is enough.
"""

import functools

import pytest
from conftest import tiny_config

import scenes
from simulator.capture import plan_capture
from simulator.config import RenderConfig, RigConfig, TimingConfig
from simulator.render import CaptureRenderer

CASES = {  # name: (grid rows × cols, resolution, static spp)
    "2cam-64x48-static-spp-12": ((1, 2), (64, 48), 12),
    "2cam-64x48-static-spp-100": ((1, 2), (64, 48), 100),
    "4cam-160x120-static-spp-12": ((2, 2), (160, 120), 12),
}


def render_twice(grid, resolution, static_spp):
    rig = RigConfig(preset="grid", grid_rows=grid[0], grid_cols=grid[1], resolution=resolution, variation=False)
    cfg = tiny_config(rig=rig, timing=TimingConfig(shutter="global"), duration_s=1 / 30,
                      render=RenderConfig(spp=4, gt_spp=4, static_spp=static_spp))
    r = CaptureRenderer(scenes.make_scene("fan", rig.object_distance_m), plan_capture(cfg), ground_truth=False)
    r.renderer_factory = functools.cache(r.renderer_factory)  # the second run replays the first's kernels
    runs = []
    for _ in range(2):
        out: dict = {}
        stats = r.run(7, functools.partial(keep, out), progress=False)
        assert stats["static_reuse"]["enabled"] and 0 < min(stats["static_reuse"]["static_fraction_per_camera"])
        runs.append(out)
    return runs


def keep(out: dict, e, image) -> None:
    out[e.key] = image


@pytest.mark.parametrize("case", CASES)
def test_render_twice_with_static_reuse_is_bit_identical(case):
    a, b = render_twice(*CASES[case])
    assert a.keys() == b.keys() and len(a) > 0
    differing = {k: int((a[k] != b[k]).any(-1).sum()) for k in a}
    assert not any(differing.values()), f"pixels differing between two identical renders: {differing}"
    assert all(a[k].tobytes() == b[k].tobytes() for k in a)
