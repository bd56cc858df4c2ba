"""Light-source masks: which of a pixel's light sources a render call estimates (static-light reuse).

A mask is a uint32 per pixel, read by ``camarray_direct``'s ``sample_sources`` (:mod:`simulator.integrator`):
bit k (k < :data:`MAX_EMITTERS`) the light of Mitsuba's ``scene.emitters()[k]`` reached from the primary hit
(its shadow ray, and the BSDF direction when it hits that emitter); :data:`SEEN_BIT` the light seen directly
at the primary hit; :data:`NEE_ONLY_BIT` the listed emitters by their shadow rays alone where the hit's BSDF
has no delta lobe (no BSDF direction traced). Renders of a partition of the sources, without
:data:`NEE_ONLY_BIT`, add up to the render of them all at one seed (the sampler draws the same numbers
whatever the mask); with it, in expectation.
"""

from __future__ import annotations

__all__ = ["ALL_SOURCES", "MAX_EMITTERS", "NEE_ONLY_BIT", "SEEN_BIT"]

SEEN_BIT = 1 << 31  #: the light seen directly at the primary hit
NEE_ONLY_BIT = 1 << 30  #: the listed emitters by shadow rays alone, where the BSDF has no delta lobe
MAX_EMITTERS = 30  #: emitters a mask can list (bits 0–29)
ALL_SOURCES = 0xFFFF_FFFF & ~NEE_ONLY_BIT  #: every source, multiple importance sampling as ``sample`` does
