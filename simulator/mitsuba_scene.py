"""Mitsuba back end for :mod:`scenes`: build a scene once, move it to any time t.

Following the measured facts in ``docs/notes/mitsuba.md``: the scene graph is
fixed after loading, so every object is created up front; rigidly moving
objects live in a ``shapegroup`` + ``instance`` so that moving them only
rebuilds the top-level BVH (≈ 3 ms); deforming objects have their
``vertex_positions`` rewritten (keep them small). A box filter is used
everywhere (bit-reproducible; no blending of rows with different exposures).
"""

from __future__ import annotations

import numpy as np

from common.jit import DEFAULT_VARIANT
from scenes.base import AreaLight, Material, Scene, SceneObject
from simulator.mitsuba_env import load_mitsuba, to_jit

__all__ = ["MitsubaScene"]


def _bsdf(mi, m: Material) -> dict:
    if m.kind == "translucent":
        if m.texture is not None:
            raise ValueError("a translucent material takes one colour (rgb), not a texture")
        from simulator.translucent import TRANSLUCENT_NAME, register  # noqa: PLC0415

        register(mi.variant())
        return {"type": TRANSLUCENT_NAME, "reflectance": list(map(float, m.rgb)),
                "transmittance": list(map(float, m.transmittance))}
    if m.texture is not None:
        tex = np.ascontiguousarray(np.clip(m.texture, 0.0, 1.0), dtype=np.float32)
        refl = {
            "type": "bitmap",
            "bitmap": mi.Bitmap(tex),  # copies the pixels (mi.TensorXf(numpy) would alias them)
            "raw": True,
            "filter_type": "nearest" if m.nearest else "bilinear",
            "wrap_mode": "clamp",
        }
    else:
        refl = {"type": "rgb", "value": list(map(float, m.rgb))}
    if m.kind == "diffuse":
        return {"type": "diffuse", "reflectance": refl}
    if m.kind == "plastic":
        return {"type": "plastic", "diffuse_reflectance": refl, "nonlinear": False}
    if m.kind == "roughplastic":
        return {"type": "roughplastic", "diffuse_reflectance": refl, "alpha": float(m.roughness)}
    raise ValueError(f"unknown material kind {m.kind!r}")


def _mesh(mi, obj: SceneObject, vertices: np.ndarray, bsdf):
    """A Mitsuba mesh from numpy arrays, with its BSDF attached."""
    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(obj.faces, dtype=np.uint32)
    props = mi.Properties()
    props["bsdf"] = bsdf
    has_uv = obj.uv is not None
    mesh = mi.Mesh(obj.name, len(v), len(f), props=props, has_vertex_texcoords=has_uv)
    params = mi.traverse(mesh)
    params["vertex_positions"] = to_jit(mi.Float, v.ravel())
    params["faces"] = to_jit(mi.UInt32, f.ravel())
    if has_uv:
        params["vertex_texcoords"] = to_jit(mi.Float, np.ascontiguousarray(obj.uv, dtype=np.float32).ravel())
    params.update()
    return mesh


def _light(mi, light: AreaLight) -> dict:
    n = np.asarray(light.normal, float)
    n /= np.linalg.norm(n)
    c = np.asarray(light.center, float)
    up = [0, 0, 1] if abs(n[2]) < 0.9 else [0, 1, 0]
    # rectangle: local +z is its emitting normal; scale the [-1,1]² square to size.
    to_world = mi.ScalarTransform4f().look_at(origin=c.tolist(), target=(c + n).tolist(), up=up)
    to_world = to_world @ mi.ScalarTransform4f().scale([light.size_m[0] / 2, light.size_m[1] / 2, 1.0])
    return {
        "type": "rectangle",
        "to_world": to_world,
        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": list(map(float, light.radiance))}},
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}},
    }


def _integrator(variant: str, name: str, max_depth: int) -> dict:
    """``direct``: :mod:`simulator.integrator` (every emitter at every shading point; low noise);
    ``path``: Mitsuba's path tracer to ``max_depth`` — also in the ``scalar_rgb`` fallback, where a Python
    integrator runs one Python call per ray from Mitsuba's threads (slow, and it crashed there
    intermittently); the fallback's warning says so. Same mean, more noise."""
    if name == "path" or variant.startswith("scalar"):
        return {"type": "path", "max_depth": int(max_depth)}
    from simulator.integrator import INTEGRATOR_NAME, register  # noqa: PLC0415

    register(variant)
    return {"type": INTEGRATOR_NAME}


class MitsubaScene:
    """A :class:`scenes.base.Scene` loaded into Mitsuba, movable in time.

    Attributes
    ----------
    mi_scene
        The loaded ``mitsuba.Scene``.
    shape_object_ids
        ``(pointer id array, object id array)``: maps Mitsuba's shape registry ids
        (``dr.reinterpret_array(UInt32, si.shape)``) to the scene's object ids.
    """

    def __init__(self, scene: Scene, max_depth: int = 4, variant: str = DEFAULT_VARIANT,
                 integrator: str = "direct"):
        mi, self.variant = load_mitsuba(variant)
        self.mi = mi
        self.scene = scene
        self.time_s: float | None = None
        d: dict = {
            "type": "scene",
            "integrator": _integrator(self.variant, integrator, max_depth),
            "ambient": {"type": "constant", "radiance": {"type": "rgb", "value": list(scene.ambient)}},
        }
        self._meshes: dict[str, object] = {}
        for obj in scene.objects:
            base = obj.vertices if obj.vertices_at is None else obj.vertices_at(0.0)
            mesh = _mesh(mi, obj, base, mi.load_dict(_bsdf(mi, obj.material)))
            self._meshes[obj.name] = mesh
            if obj.transform_at is not None:
                d[f"{obj.name}_group"] = {"type": "shapegroup", obj.name: mesh}
                d[f"{obj.name}_instance"] = {
                    "type": "instance",
                    "shapegroup": {"type": "ref", "id": f"{obj.name}_group"},
                    "to_world": mi.ScalarTransform4f(np.asarray(obj.transform_at(0.0), float).tolist()),
                }
            else:
                d[obj.name] = mesh
        for i, light in enumerate(scene.lights):
            d[f"light_{i}"] = mi.load_dict(_light(mi, light), parallel=False)  # objects keep dict order
        # parallel loading orders the scene's emitters by thread completion: light sampling (and so
        # the noise) would change from run to run
        self.mi_scene = mi.load_dict(d, parallel=False)
        self.params = mi.traverse(self.mi_scene)
        self._dynamic = [o for o in scene.objects if not o.is_static]
        self.shape_object_ids = self._buildshape_object_ids()

    def _buildshape_object_ids(self) -> tuple[np.ndarray, np.ndarray]:
        import drjit as dr  # noqa: PLC0415 — loaded after load_mitsuba() set up the environment

        mi = self.mi
        ptrs, ids = [], []
        if not dr.is_jit_v(mi.Float):  # the scalar fallback maps shapes by name instead
            return np.array(ptrs, np.int64), np.array(ids, np.int32)
        for obj in self.scene.objects:
            ptr = dr.reinterpret_array(mi.UInt32, mi.ShapePtr(self._meshes[obj.name]))
            ptrs.append(int(np.asarray(ptr).ravel()[0]))
            ids.append(obj.object_id)
        return np.array(ptrs, np.int64), np.array(ids, np.int32)

    def set_time(self, t: float) -> None:
        """Move every dynamic object to time ``t`` (seconds)."""
        if not self._dynamic or t == self.time_s:
            self.time_s = t
            return
        mi = self.mi
        for obj in self._dynamic:
            if obj.transform_at is not None:
                self.params[f"{obj.name}_instance.to_world"] = mi.Transform4f(
                    np.asarray(obj.transform_at(t), float).tolist()
                )
            else:
                key = f"{obj.name}.vertex_positions"
                self.params[key] = to_jit(mi.Float, np.ascontiguousarray(obj.vertices_at(t), np.float32).ravel())
        self.params.update()
        self.time_s = t

    def object_ids(self, shape_ptr_ids: np.ndarray) -> np.ndarray:
        """Map Mitsuba shape registry ids (0 = no hit) to scene object ids (0 = none)."""
        ptrs, ids = self.shape_object_ids
        out = np.zeros(shape_ptr_ids.shape, np.int32)
        for p, i in zip(ptrs, ids, strict=True):
            out[shape_ptr_ids == p] = i
        return out
