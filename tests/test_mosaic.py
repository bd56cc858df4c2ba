"""High-resolution and high-dynamic-range mosaics (SIG05 §4.1): the splayed telephoto rig and the vista."""

import numpy as np
import pytest

from simulator.config import RigConfig
from simulator.rig import build_rig


def _view_angles(rig):
    axes = np.array([c.R[2] for c in rig.cameras])  # each camera's optical axis in the world
    return np.degrees(np.arctan2(axes[:, 0], axes[:, 2])), np.degrees(np.arctan2(axes[:, 1], axes[:, 2]))


@pytest.mark.parametrize("preset, overlap", [("sig05-mosaic", 0.5), ("sig05-mosaic-10", 0.1)])
def test_mosaic_rig_splays_telephoto_views_to_overlap_by_its_fraction(preset, overlap):
    """12×8 cameras at 34 mm with 50 mm lenses (4.55° × 3.41° at 640×480 of 6.2 µm), turned so that adjacent
    views overlap by ``overlap``: the whole array sees ≈ 30° × 15° at 50 % (SIG05 §4.1)."""
    rig = build_rig(RigConfig(preset=preset, object_distance_m=120.0, variation=False), np.random.default_rng(0))
    assert len(rig.cameras) == 96
    assert rig.cameras[0].K[0, 0] == pytest.approx(0.050 / 6.2e-6)
    hfov = 2 * np.degrees(np.arctan(320 / rig.cameras[0].K[0, 0]))
    vfov = 2 * np.degrees(np.arctan(240 / rig.cameras[0].K[0, 0]))
    assert hfov == pytest.approx(4.55, abs=0.01) and vfov == pytest.approx(3.41, abs=0.01)
    axis = {c.hole: c.R[2] for c in rig.cameras}  # each camera's optical axis in the world

    def angle(a, b):
        return np.degrees(np.arccos(np.clip(axis[a] @ axis[b], -1, 1)))

    across = [angle((r, c), (r, c + 1)) for r, c in axis if (r, c + 1) in axis]
    down = [angle((r, c), (r + 1, c)) for r, c in axis if (r + 1, c) in axis]
    np.testing.assert_allclose(down, vfov * (1 - overlap), rtol=1e-6)  # adjacent views overlap by `overlap`
    tilt = 3.5 * vfov * (1 - overlap)  # pan, then tilt: a row tilted by θ pans by cos θ as much (more overlap)
    assert hfov * (1 - overlap) * np.cos(np.radians(tilt)) * (1 - 1e-3) <= min(across)
    assert max(across) <= hfov * (1 - overlap) * (1 + 1e-6)
    yaw, pitch = _view_angles(rig)
    total = (yaw.max() - yaw.min() + hfov, pitch.max() - pitch.min() + vfov)
    if overlap == 0.5:
        assert total == pytest.approx((30.0, 15.0), abs=1.0)  # SIG05: "30 degrees horizontally and 15 degrees vertically"
    positions = np.array([c.center_m for c in rig.cameras])
    assert np.ptp(positions[:, 0]) == pytest.approx(11 * 0.034) and np.ptp(positions[:, 1]) == pytest.approx(7 * 0.034)
