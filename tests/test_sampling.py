"""Spatiotemporal sampling (SIG05 §5.1, eq. 1, figs. 9–10): the time step, the trigger patterns, and how
well each samples (x, y, t)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from pipeline.viewinterp.sampling import (
    default_q,
    nearest_sample_distance,
    normalised_samples,
    relative_depth,
    staggered_phases,
    synchronous_phases,
    tiled_phases,
    time_step_s,
)


def _array(rows=8, cols=12, spacing=0.0762):
    r, c = np.mgrid[0:rows, 0:cols]
    holes = np.c_[r.ravel(), c.ravel()]
    return holes, (holes[:, ::-1] - holes[:, ::-1].mean(0)) * spacing


def test_time_step_equates_the_near_planes_motion_with_the_neighbours_parallax():
    dx, z_near, z0, v = 0.0762, 1.0, 3.0, 2.0
    dt = time_step_s(dx, z_near, z0, v)
    assert dt == pytest.approx(dx * z_near / (v * z0))
    # the motion of a point on the near plane over dt, seen from z0 + z_near … versus the parallax of eq. 1's
    # derivation (narrow field: both on the reference plane)
    assert v * dt * z0 / (z0 + z_near) == pytest.approx(dx * relative_depth(z_near, z0))
    with pytest.raises(ValueError, match="speed_m_s must be positive"):
        time_step_s(dx, z_near, z0, 0.0)


def test_staggered_triggers_use_every_start_time_and_separate_neighbours():
    for n in (12, 52, 96):
        q = default_q(n)
        assert math.gcd(q, n) == 1 and abs(q - n / 3) <= 2
        p = staggered_phases(n)
        assert len(np.unique(np.round(p * n))) == n  # every one of the N start times (SIG05 fig. 9b)
        step = np.abs(np.diff(p))
        assert np.min(np.minimum(step, 1 - step)) > 0.25  # neighbours about a third of a frame apart
    with pytest.raises(ValueError, match="coprime"):
        staggered_phases(96, 12)


def test_the_tile_replicates_nine_staggers_a_ninth_of_a_frame_apart():
    holes, _ = _array()
    p = tiled_phases(holes)
    assert np.allclose(np.unique(p), np.arange(9) / 9)  # 1/270 s apart at 30 Hz
    block = p.reshape(8, 12)[:3, 3:6]
    assert sorted(block.ravel()) == pytest.approx(np.arange(9) / 9)  # every 3×3 block holds all nine


@pytest.mark.parametrize("speed", [2.0, 0.02])
def test_staggering_samples_space_time_better_when_motion_dominates(speed):
    holes, pos = _array()
    dt = time_step_s(0.0762, 1.0, 3.0, speed)
    frame = 1 / 30
    period = frame / dt
    rng = np.random.default_rng(0)
    d = {name: nearest_sample_distance(normalised_samples(pos, ph, 0.0762, dt, frame, 3), (period, 2 * period), rng)
         for name, ph in (("sync", synchronous_phases(96)), ("stagger", staggered_phases(96)),
                          ("tile", tiled_phases(holes)))}
    if speed > 1:  # fast: the frame is 2.6 time steps; synchronous rows leave gaps (fig. 9b)
        for name in ("stagger", "tile"):
            assert d[name]["mean"] < 0.9 * d["sync"]["mean"] and d[name]["max"] < 0.85 * d["sync"]["max"]
    else:  # slow: the frame is a fraction of a time step; the pattern makes little difference (fig. 9a)
        for name in ("stagger", "tile"):
            assert d[name]["mean"] == pytest.approx(d["sync"]["mean"], rel=0.05)


def test_camarray_sampling_prints_plots_and_refuses_a_bad_q(tmp_path):
    cli = [sys.executable, "-m", "camarray.cli", "sampling"]
    p = subprocess.run([*cli, "--plot", str(tmp_path), "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    import json

    out = json.loads(p.stdout)
    assert out["cameras"] == 96 and out["time_step_s"] == pytest.approx(0.0127)
    for name in ("sampling-xt.png", "sampling-xy.png", "sampling.json"):
        assert (tmp_path / name).stat().st_size > 500
    from simulator.rig_file import load_rig_file, timing_from_specs

    rig = load_rig_file(str(tmp_path / "staggered.toml"))  # the rig, its cameras carrying the stagger
    phases = timing_from_specs(rig, 0.000615)["phase_offsets_s"]
    assert rig.camera_count == 96 and rig.converge_m == 3.0 and rig.lens.name == "Sunex DSL841B"
    assert np.allclose(phases, staggered_phases(96) / 30)
    bad = subprocess.run([*cli, "--q", "12"], capture_output=True, text=True)
    assert bad.returncode == 2 and "coprime" in bad.stderr and "Traceback" not in bad.stderr
    other = subprocess.run([*cli, "--rig", "stanford-52"], capture_output=True, text=True)
    assert other.returncode == 2 and "grid rig" in other.stderr
