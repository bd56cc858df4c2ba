"""Mitsuba's scene objects as ours: shapes → meshes, BSDFs → :class:`~scenes.base.Material`, emitters →
:class:`~scenes.base.AreaLight` and the ambient (what :mod:`simulator.user_scene` reads; its docstring lists
what is supported). Units: metres, world (rig) frame; colours linear sRGB, Mitsuba's units.

Every function takes the loaded ``mitsuba`` module ``mi`` (:func:`simulator.mitsuba_env.load_mitsuba`) and a
``where`` that names the object in messages; anything camarray's back end cannot render as Mitsuba would is
refused with a one-line :class:`~simulator.config.ConfigError` naming what is supported.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET

import numpy as np

from common.errors import ConfigError
from scenes.base import AreaLight, Material
from scenes.geometry import grid_faces

__all__ = ["load_scene", "source_order", "shape_mesh", "shape_material", "area_light", "ambient", "BSDF_KINDS",
           "SPHERE_GRID", "DISK_GRID", "MIRROR_KEEPS_NORMAL"]

BSDF_KINDS = {"SmoothDiffuse": "diffuse", "SmoothPlastic": "plastic", "RoughPlastic": "roughplastic"}
REFLECTANCE = {"diffuse": "reflectance", "plastic": "diffuse_reflectance", "roughplastic": "diffuse_reflectance"}
DEFAULT_ETA = 1.49 / 1.000277  #: Mitsuba's plastic default: polypropylene in air (what the back end renders)
#: (latitudes, longitudes) of a tessellated sphere: chords within 1 − cos(π/96) = 0.05 % of the radius
SPHERE_GRID = (48, 96)
DISK_GRID = (4, 96)  #: (rings, segments) of a tessellated disk: its rim within 0.05 % of the radius
#: analytic shapes whose normal a mirroring to_world leaves as M⁻ᵀ·n (Mitsuba 3.9, measured by ray casts in
#: tests/test_user_scene.py): their faces turn; a rectangle's normal follows its edges' cross product and a
#: sphere's stays outward, as the transformed faces' already do
MIRROR_KEEPS_NORMAL = ("Disk",)


def load_scene(mi, source: str | dict, where: str):
    """Mitsuba's scene, loaded in file order with nothing merged; its refusal as one line."""
    try:
        if isinstance(source, dict):
            return mi.load_dict(source, parallel=False, optimize=False)
        return mi.load_file(os.fspath(source), parallel=False, optimize=False)
    except Exception as exc:  # Mitsuba raises RuntimeError, nanobind TypeError: either way the file's fault
        lines = [ln for ln in str(exc).splitlines() if ln.strip()] or [type(exc).__name__]
        first = re.sub(r"^\[[\w.]+:\d+\]\s*", "", lines[0].strip())  # drop Mitsuba's source location
        raise ConfigError(f"{where}: Mitsuba cannot load it: {first}") from None


def source_order(source: str | dict) -> tuple[dict[str, int], set[str]]:
    """Shape ids in the order the file (or dict) gives them, and the ids of shapes with ``flip_normals``."""
    if isinstance(source, dict):
        ids = [k for k, v in source.items() if isinstance(v, dict)]
        return {k: i for i, k in enumerate(ids)}, {k for k in ids if source[k].get("flip_normals") is True}
    order, flipped = {}, set()
    try:
        root = ET.parse(source).getroot()
    except (ET.ParseError, OSError):
        return order, flipped
    for el in root.iter("shape"):
        name = el.get("id")
        if name and name not in order:
            order[name] = len(order)
            if any(c.tag == "boolean" and c.get("name") == "flip_normals" and c.get("value", "").lower()
                   in ("true", "1") for c in el):
                flipped.add(name)
    return order, flipped


def _to_world(mi, shape) -> np.ndarray:
    return np.array(mi.traverse(shape)["to_world"].matrix, float).reshape(4, 4)


def shape_mesh(mi, shape, flip: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """World-space (V, 3) vertices [m], (F, 3) faces facing Mitsuba's normals, (V, 2) uv or None."""
    params = mi.traverse(shape)
    if "vertex_positions" in params:
        v = np.array(params["vertex_positions"], float).reshape(-1, 3)
        f = np.array(params["faces"], np.int64).reshape(-1, 3)
        uv = np.array(params["vertex_texcoords"], float) if "vertex_texcoords" in params else np.zeros(0)
        uv = uv.reshape(-1, 2) if uv.size == 2 * len(v) else None
    else:
        v, f, uv = _tessellate(shape.class_name(), _to_world(mi, shape), f"shape {shape.id()!r}")
    return v, (f[:, [0, 2, 1]] if flip else f), uv


def _tessellate(cls: str, to_world: np.ndarray, where: str):
    """An analytic shape in its local frame (Mitsuba's: rectangle [−1, 1]² and disk of radius 1 in z = 0
    facing +z; unit sphere, outward), with Mitsuba's uv, mapped to the world."""
    if cls == "Rectangle":
        n_a, n_b = 1, 1
        a, b = np.meshgrid(np.linspace(0, 1, n_a + 1), np.linspace(0, 1, n_b + 1))
        local = np.stack([2 * a - 1, 2 * b - 1, np.zeros_like(a)], -1)
        uv = np.stack([a, b], -1)
    elif cls == "Disk":
        n_b, n_a = DISK_GRID
        r, phi = np.meshgrid(np.linspace(0, 2 * np.pi, n_a + 1), np.linspace(0, 1, n_b + 1))[::-1]
        local = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros_like(r)], -1)
        uv = np.stack([r, phi / (2 * np.pi)], -1)
    elif cls == "Sphere":
        n_b, n_a = SPHERE_GRID
        phi, theta = np.meshgrid(np.linspace(0, 2 * np.pi, n_a + 1), np.linspace(0, np.pi, n_b + 1))
        local = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
        uv = np.stack([phi / (2 * np.pi), theta / np.pi], -1)
    else:
        raise ConfigError(f"{where}: a {cls} is not supported; use a mesh (obj, ply, serialized, cube, …), a "
                          "rectangle, a disk or a sphere")
    local, uv = local.reshape(-1, 3), uv.reshape(-1, 2)
    faces = grid_faces(n_a, n_b)
    tri = local[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    keep = np.linalg.norm(normal, axis=1) > 1e-12  # the poles' and the disk centre's degenerate triangles
    outward = tri.mean(1) if cls == "Sphere" else np.array([0.0, 0.0, 1.0])
    faces = np.where((np.einsum("ij,ij->i", normal, np.broadcast_to(outward, normal.shape)) < 0)[:, None],
                     faces[:, [0, 2, 1]], faces)[keep]
    world = local @ to_world[:3, :3].T + to_world[:3, 3]
    if cls in MIRROR_KEEPS_NORMAL and np.linalg.det(to_world[:3, :3]) < 0:
        faces = faces[:, [0, 2, 1]]
    return world, faces, uv


def shape_material(mi, bsdf, uv: np.ndarray | None, where: str) -> tuple[Material, np.ndarray | None]:
    """Our :class:`Material` from a Mitsuba BSDF, and the uv its texture is looked up with."""
    cls = bsdf.class_name()
    if cls not in BSDF_KINDS:
        hint = " (camarray's BSDFs are one-sided: face the surface toward the cameras)" if cls.startswith("TwoSided") else ""
        raise ConfigError(f"{where}: BSDF {cls} is not supported{hint}; use diffuse, plastic or roughplastic "
                          "with an rgb or bitmap reflectance")
    kind = BSDF_KINDS[cls]
    text, params = str(bsdf), mi.traverse(bsdf)
    prefix = REFLECTANCE[kind]
    allowed = {f"{prefix}.value", f"{prefix}.data", f"{prefix}.to_uv", "eta", "specular_reflectance.value", "alpha"}
    extra = sorted(k for k in params.keys() if k not in allowed or (k == "alpha" and kind != "roughplastic"))
    if extra:
        raise ConfigError(f"{where}: {cls} parameter {extra[0]!r} is not supported; give {prefix} as an rgb "
                          "value or a bitmap (plastics: default eta and specular reflectance)")
    if "eta" in params and abs(float(np.ravel(params["eta"])[0]) - DEFAULT_ETA) > 1e-4:
        raise ConfigError(f"{where}: a {kind} with int_ior/ext_ior other than polypropylene in air (1.49) is not "
                          "supported; leave them at the default")
    if "specular_reflectance.value" in params and np.any(np.abs(np.ravel(params["specular_reflectance.value"]) - 1) > 1e-6):
        raise ConfigError(f"{where}: a {kind}'s specular_reflectance must be 1 (the default)")
    if re.search(r"nonlinear = 1", text) or (kind == "roughplastic" and "distribution = beckmann" not in text):
        raise ConfigError(f"{where}: only the default roughplastic/plastic (beckmann, nonlinear = false) is "
                          "supported")
    roughness = _floats(np.ravel(params["alpha"]))[0] if "alpha" in params else 0.1
    if f"{prefix}.value" in params:
        rgb = np.broadcast_to(np.ravel(np.array(params[f"{prefix}.value"], float)), 3)
        return Material(kind, _floats(rgb), roughness=roughness), uv
    if f"{prefix}.data" not in params:
        raise ConfigError(f"{where}: its {prefix} must be an rgb value or a bitmap (other textures are not "
                          "supported)")
    if uv is None:
        raise ConfigError(f"{where}: has a bitmap {prefix} but no texture coordinates; give the mesh uv")
    texture = _bitmap(np.array(params[f"{prefix}.data"]), raw=bool(re.search(r"raw = 1", text)))
    to_uv = np.array(params[f"{prefix}.to_uv"].matrix, float).reshape(3, 3) if f"{prefix}.to_uv" in params \
        else np.eye(3)
    uv = uv @ to_uv[:2, :2].T + to_uv[:2, 2]  # Mitsuba looks textures up at to_uv(uv); ours at uv: move them
    return Material(kind, tuple(float(x) for x in texture.mean((0, 1))), texture=texture,
                    roughness=roughness), uv


def _bitmap(data: np.ndarray, raw: bool) -> np.ndarray:
    """(H, W, 3) linear reflectance from a bitmap texture's stored data: 8-bit values are sRGB-encoded
    unless ``raw`` (Mitsuba decodes them at lookup); float data is linear already."""
    data = data.reshape(data.shape[0], data.shape[1], -1)
    rgb = np.repeat(data, 3, axis=2) if data.shape[2] == 1 else data[..., :3]
    if rgb.dtype.kind in "ui":
        rgb = rgb.astype(float) / np.iinfo(rgb.dtype).max
        if not raw:
            rgb = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    return np.clip(rgb.astype(float), 0.0, 1.0)


def _floats(values) -> tuple[float, ...]:
    """Mitsuba's float32 values as Python floats, rounded to float32's 7 significant digits (0.45, not
    0.44999998807907104)."""
    return tuple(float(f"{float(x):.7g}") for x in values)


def _radiance(mi, emitter, where: str) -> tuple[float, float, float]:
    params = mi.traverse(emitter)
    if "radiance.value" not in params:
        raise ConfigError(f"{where}: its radiance must be an rgb or uniform value (textured emitters are not "
                          "supported)")
    return _floats(np.broadcast_to(np.ravel(np.array(params["radiance.value"], float)), 3))


def area_light(mi, shape, flip: bool, where: str) -> AreaLight:
    """An area-emitting rectangle as our :class:`AreaLight`, if the back end's light frame reproduces it."""
    from simulator.mitsuba_scene import _light  # noqa: PLC0415 — the back end's own light frame

    cls, emitter = shape.class_name(), shape.emitter()
    if cls != "Rectangle" or emitter.class_name() != "AreaLight":
        raise ConfigError(f"{where}: an {emitter.class_name()} on a {cls} is not supported; emitters go on "
                          "rectangles (area) or the environment (constant)")
    m = _to_world(mi, shape)
    a, b, centre = m[:3, 0], m[:3, 1], m[:3, 3]
    normal = np.cross(a, b) * np.sign(np.linalg.det(m[:3, :3])) * (-1 if flip else 1)
    if not np.linalg.norm(normal) > 0 or abs(a @ b) > 1e-6 * np.linalg.norm(a) * np.linalg.norm(b):
        raise ConfigError(f"{where}: its to_world shears the rectangle; lights must stay rectangles")
    normal /= np.linalg.norm(normal)
    corners = np.array([centre + sa * a + sb * b for sa in (-1, 1) for sb in (-1, 1)])
    radiance = _radiance(mi, emitter, where)
    for size in ((2 * np.linalg.norm(a), 2 * np.linalg.norm(b)), (2 * np.linalg.norm(b), 2 * np.linalg.norm(a))):
        light = AreaLight(_floats(centre), tuple(map(float, normal)), _floats(size), radiance)
        ours = np.array(_light(mi, light)["to_world"].matrix, float).reshape(4, 4)
        ours_corners = np.array([ours[:3, :3] @ [sa, sb, 0] + ours[:3, 3] for sa in (-1, 1) for sb in (-1, 1)])
        gap = np.linalg.norm(corners[:, None] - ours_corners[None], axis=2).min(1).max()
        if gap <= 1e-5 * max(size):
            return light
    raise ConfigError(f"{where}: the rectangle is turned about its normal; camarray's area lights keep one edge "
                      "perpendicular to the normal and the z axis (the y axis for lights facing along z): align "
                      "its edges with the world axes")


def ambient(mi, mi_scene, where: str) -> tuple[float, float, float]:
    """The sum of the constant environments' radiance (none: black); other emitters are refused."""
    total = np.zeros(3)
    for emitter in mi_scene.emitters():
        cls = emitter.class_name()
        if cls == "AreaLight":
            continue  # on a shape: read there
        if cls != "ConstantBackgroundEmitter":
            raise ConfigError(f"{where}: emitter {cls} is not supported; use area emitters on rectangles and a "
                              "constant environment")
        total += _radiance(mi, emitter, f"{where}: constant emitter")
    return _floats(total)
