"""``camarray_direct``: direct lighting from every emitter at every shading point, MIS with the BSDF.

Why not Mitsuba's ``path``: its next-event estimation picks *one* emitter at random per vertex. The
scenes have four area lights (key, fill, two washes) plus the ambient, whose contributions differ by an
order of magnitude from place to place, so the random pick dominates the variance: 47 % relative RMS
noise per pixel at 4 spp on the fan scene. A real sensor integrates the light exactly; that noise is an
artefact of the simulator and it swamped everything the high-speed evaluation measures (the ground
truth itself was at 15–18 dB PSNR). Sampling every emitter once per shading point (a shadow ray each)
and one BSDF direction (multiple importance sampling, power heuristic; the only technique for smooth
specular coats) gives 8 % at 4 spp for 1.5× the time per sample (measured on the fan, 320×240,
against a 1024-spp reference; ``tests/test_integrator.py`` checks the mean against ``path``).

One bounce: interreflection is left out. Measured on the fan scene it adds 0.1 % to the mean
(``path`` at max_depth 4 vs 2); on the balloon 0.4 %. The scenes' constant ambient stands in for the
room.
"""

from __future__ import annotations

import drjit as dr

from simulator.light_sources import NEE_ONLY_BIT, SEEN_BIT
from simulator.mitsuba_env import load_mitsuba

__all__ = ["INTEGRATOR_NAME", "register"]

INTEGRATOR_NAME = "camarray_direct"


def _emitter_bit(mi, scene, emitter):
    """Per lane: 1 << k for the emitter ``scene.emitters()[k]`` that ``emitter`` points to (0 for none)."""
    bit = mi.UInt32(0)
    for k, e in enumerate(scene.emitters()):
        bit = dr.select(emitter == mi.EmitterPtr(e), 1 << k, bit)
    return bit


def _power_heuristic(pdf_a, pdf_b):
    a2, b2 = dr.square(pdf_a), dr.square(pdf_b)
    return dr.select(a2 + b2 > 0, a2 / (a2 + b2), 0.0)


def register(variant: str) -> None:
    """Register ``camarray_direct`` with Mitsuba for ``variant`` (a JIT variant; idempotent)."""
    mi, _ = load_mitsuba(variant)

    class AllEmittersDirect(mi.SamplingIntegrator):
        def sample(self, scene, sampler, ray, medium=None, active=True):
            return self.sample_sources(scene, sampler, ray, None, active), active, []

        def sample_sources(self, scene, sampler, ray, sources=None, active=True):
            """The radiance along ``ray`` from the light sources ``sources`` only: per lane, a mask of
            :mod:`simulator.light_sources` (:data:`SEEN_BIT` the light seen directly; bit k the light of
            ``scene.emitters()[k]`` reached from the hit, by its shadow ray and by the BSDF direction that hits
            it). None: every source (as :meth:`sample`). The sources' estimates add up to the whole one: the sampler draws the same
            numbers whatever the mask.

            With :data:`NEE_ONLY_BIT`, where the hit's BSDF has no delta lobe, the listed emitters' light is
            estimated by their shadow rays alone (weight 1; their samples cover every direction the emitter
            lights) and no BSDF direction is traced: still unbiased, and one ray fewer — but then the light of
            the other emitters must come from a call without it (whose BSDF direction counts them only), never
            from the same call."""
            on = (lambda bit: True) if sources is None else (lambda bit: (sources & bit) != 0)
            ray = mi.Ray3f(ray)
            si = scene.ray_intersect(ray, active)
            hit = active & si.is_valid()
            result = mi.Spectrum(0.0)
            seen = si.emitter(scene, active)  # lights and the ambient, seen directly
            result += dr.select(active & on(SEEN_BIT), seen.eval(si, active), 0.0)
            bsdf = si.bsdf(ray)
            ctx = mi.BSDFContext()
            smooth = hit & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
            traced = hit  # the lanes that trace a BSDF direction
            if sources is not None:
                nee_only = hit & on(NEE_ONLY_BIT) & ~mi.has_flag(bsdf.flags(), mi.BSDFFlags.Delta)
                traced = hit & ~nee_only
            for k, emitter in enumerate(scene.emitters()):  # every emitter, one sample each
                ds, weight = emitter.sample_direction(si, sampler.next_2d(hit), smooth)
                wanted = smooth & on(1 << k)
                visible = wanted & (ds.pdf > 0) & ~scene.ray_test(si.spawn_ray_to(ds.p), wanted)
                value, pdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), visible)
                mis = dr.select(ds.delta, 1.0, _power_heuristic(ds.pdf, pdf))
                if sources is not None:
                    mis = dr.select(nee_only, 1.0, mis)
                result += dr.select(visible, value * weight * mis, 0.0)
            # one BSDF direction: smooth specular coats and the other half of the MIS pair
            bs, bsdf_weight = bsdf.sample(ctx, si, sampler.next_1d(hit), sampler.next_2d(hit), traced)
            si_bsdf = scene.ray_intersect(si.spawn_ray(si.to_world(bs.wo)), traced)
            emitter = si_bsdf.emitter(scene, traced)
            ds = mi.DirectionSample3f(scene, si_bsdf, si)
            delta = mi.has_flag(bs.sampled_type, mi.BSDFFlags.Delta)
            light_pdf = dr.select(delta, 0.0, emitter.pdf_direction(si, ds, traced & ~delta))
            lit = traced & (emitter != None)  # noqa: E711 — Dr.Jit pointer test, not Python identity
            if sources is not None:  # only the listed emitters' light
                lit &= on(_emitter_bit(mi, scene, emitter))
            result += dr.select(lit, bsdf_weight * emitter.eval(si_bsdf, lit)
                                * _power_heuristic(bs.pdf, light_pdf), 0.0)
            return result

        def to_string(self):
            return "AllEmittersDirect[]"

    mi.register_integrator(INTEGRATOR_NAME, lambda props: AllEmittersDirect(props))
