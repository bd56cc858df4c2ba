"""``camarray_translucent``: a thin Lambertian leaf that reflects ``reflectance`` and diffusely transmits
``transmittance`` (a leaf lit from behind glows green; Mitsuba 3 has no diffuse transmitter of its own).

Both sides alike: light arriving on the side of the viewer is reflected, ρ/π·|cos θo|; light arriving on the
other side is transmitted, τ/π·|cos θo|. Sampling picks reflection or transmission in proportion to the mean of
ρ and τ, then a cosine-weighted direction on that side.
"""

from __future__ import annotations

import drjit as dr

from simulator.mitsuba_env import load_mitsuba

__all__ = ["TRANSLUCENT_NAME", "register"]

TRANSLUCENT_NAME = "camarray_translucent"


def register(variant: str) -> None:
    """Register ``camarray_translucent`` with Mitsuba for ``variant`` (idempotent)."""
    mi, _ = load_mitsuba(variant)

    class Translucent(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.rho = mi.Color3f(props["reflectance"])
            self.tau = mi.Color3f(props["transmittance"])
            r, t = (sum(props[k]) / 3 for k in ("reflectance", "transmittance"))
            self.p_reflect = r / (r + t) if r + t > 0 else 1.0
            sides = mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            self.m_components = [mi.BSDFFlags.DiffuseReflection | sides, mi.BSDFFlags.DiffuseTransmission | sides]
            self.m_flags = self.m_components[0] | self.m_components[1]

        def _terms(self, si, wo):
            cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            same = cos_i * cos_o > 0
            density = dr.abs(cos_o) * dr.inv_pi
            value = dr.select(same, self.rho, self.tau) * density
            pdf = dr.select(same, self.p_reflect, 1.0 - self.p_reflect) * density
            return value, pdf

        def sample(self, ctx, si, sample1, sample2, active):
            reflect = sample1 < self.p_reflect
            local = mi.warp.square_to_cosine_hemisphere(sample2)  # +z side
            side = dr.sign(mi.Frame3f.cos_theta(si.wi))
            wo = mi.Vector3f(local.x, local.y, local.z * dr.select(reflect, side, -side))
            bs = mi.BSDFSample3f()
            bs.wo = wo
            bs.pdf = dr.select(reflect, self.p_reflect, 1.0 - self.p_reflect) * local.z * dr.inv_pi
            bs.eta = 1.0
            bs.sampled_component = dr.select(reflect, mi.UInt32(0), mi.UInt32(1))
            bs.sampled_type = dr.select(reflect, mi.UInt32(+mi.BSDFFlags.DiffuseReflection),
                                        mi.UInt32(+mi.BSDFFlags.DiffuseTransmission))
            weight = dr.select(reflect, self.rho / self.p_reflect, self.tau / dr.maximum(1.0 - self.p_reflect, 1e-6))
            ok = active & (bs.pdf > 0)
            return bs, dr.select(ok, weight, 0.0)

        def eval(self, ctx, si, wo, active):
            return dr.select(active, self._terms(si, wo)[0], 0.0)

        def pdf(self, ctx, si, wo, active):
            return dr.select(active, self._terms(si, wo)[1], 0.0)

        def eval_pdf(self, ctx, si, wo, active):
            value, pdf = self._terms(si, wo)
            return dr.select(active, value, 0.0), dr.select(active, pdf, 0.0)

        def traverse(self, callback):
            callback.put("reflectance", self.rho, mi.ParamFlags.NonDifferentiable)
            callback.put("transmittance", self.tau, mi.ParamFlags.NonDifferentiable)

        def to_string(self):
            return f"Translucent[reflectance={self.rho}, transmittance={self.tau}]"

    mi.register_bsdf(TRANSLUCENT_NAME, lambda props: Translucent(props))
