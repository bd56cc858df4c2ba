"""The enclosing tetrahedron of a virtual view (SIG05 §5.2) among an array's (x, y, t) samples."""

import numpy as np
import pytest

from pipeline.sampling import normalised_samples, staggered_phases, synchronous_phases, time_step_s
from pipeline.viewinterp import ViewSampler


def _samples(phases):
    r, c = np.mgrid[0:8, 0:12]
    pos = (np.c_[c.ravel(), r.ravel()] - [5.5, 3.5]) * 0.0762
    return normalised_samples(pos, phases, 0.0762, time_step_s(0.0762, 1.0, 3.0, 2.0), 1 / 30, 3)


@pytest.mark.parametrize("phases", [staggered_phases(96), synchronous_phases(96)])
def test_a_view_is_the_barycentric_mix_of_its_tetrahedrons_four_samples(phases):
    samples = _samples(phases)
    sampler = ViewSampler(samples)
    rng = np.random.default_rng(1)
    lo, hi = samples.min(0), samples.max(0)
    for view in rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), (50, 3)):
        src = sampler.sources(view)
        assert len(set(src.indices)) == 4 and np.all(src.weights >= 0) and src.weights.sum() == pytest.approx(1)
        assert src.weights @ samples[src.indices] == pytest.approx(view, abs=1e-6)
        # the four are near: within about a camera spacing and a frame of the view
        assert np.abs(samples[src.indices, :2] - view[:2]).max() < 2.5


def test_a_captured_view_is_its_own_source_and_a_view_outside_the_hull_is_refused():
    samples = _samples(staggered_phases(96))
    sampler = ViewSampler(samples)
    src = sampler.sources(tuple(samples[200]))
    assert src.weights.max() == pytest.approx(1.0) and src.indices[np.argmax(src.weights)] == 200
    with pytest.raises(ValueError, match="outside the captured views' convex hull"):
        sampler.sources((0.0, 0.0, samples[:, 2].max() + 1.0))
    with pytest.raises(ValueError, match="at least four"):
        ViewSampler(samples[:3])
