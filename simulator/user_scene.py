"""User scenes: a Mitsuba scene (an XML file or a dict) plus a motion file, as a :class:`scenes.base.Scene`.

Mitsuba loads the scene (``mi.load_file`` / ``mi.load_dict``: includes, defaults, meshes and textures resolve
as Mitsuba resolves them); camarray then reads what its own back end renders and turns it into the
renderer-agnostic :class:`~scenes.base.Scene` every built-in scene is, so the capture's ground truth (depth Z,
object ids, motion vectors) comes with it. World frame = rig frame, metres: x right, y down, z forward; the
cameras sit in the plane z = 0 looking toward +z.

What is read, and what is refused with a one-line :class:`~simulator.config.ConfigError`:

* **shapes** — every mesh plugin (``obj``, ``ply``, ``serialized``, ``cube``, …) by its world-space vertex,
  face and uv buffers; ``rectangle``, ``disk`` and ``sphere`` tessellated in Mitsuba's local frames with
  Mitsuba's uv (:mod:`simulator.mitsuba_import`). Each becomes one object named by its ``id``
  (required), ground-truth ids 1..N in file order. Shading normals are not carried (smooth meshes shade
  per face); ``flip_normals`` is honoured. Instances and shape groups are refused.
* **BSDFs** — ``diffuse``, ``plastic`` and ``roughplastic`` (default ``beckmann`` distribution and index of
  refraction) with an ``rgb`` / uniform value or a ``bitmap`` reflectance (bilinear, clamped at the edge);
  anything else, ``twosided`` included, is refused. Mitsuba's BSDFs are one-sided: a rectangle faces its
  local +z, so one facing the cameras needs a turn (``<rotate y="1" angle="180"/>``).
* **emitters** — an ``area`` emitter on a rectangle becomes an :class:`~scenes.base.AreaLight` (its own
  surface black; its edges along the frame :mod:`simulator.mitsuba_scene` gives lights, which holds for
  rectangles aligned with the world axes); ``constant`` environments add to the ambient (none: black).
* **ignored** — sensors, films, samplers and the integrator: the rig is the camera and camarray renders.

Motion comes from a TOML motion file (:mod:`scenes.motion`), by shape id.

A capture config names a user scene as ``CaptureConfig(scene="user", scene_params=user_scene_params(xml,
motion))``: absolute paths and the sha256 of every file involved, so that the config (and every content hash
made of it) changes when a file does; :func:`build_scene` refuses files that changed since.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import tomllib

import scenes
from common.errors import ConfigError
from common.jit import DEFAULT_VARIANT
from common.outputs import file_sha256
from scenes.base import Scene, SceneObject
from scenes.motion import MotionError, load_motion, parse_motion, vertex_files
from simulator.mitsuba_import import (
    ambient,
    area_light,
    load_scene,
    shape_material,
    shape_mesh,
    source_order,
)

__all__ = ["USER_SCENE", "UserSceneConfig", "is_scene_file", "user_scene_params", "build_scene", "check_scene",
           "load_user_scene"]

USER_SCENE = "user"  #: ``CaptureConfig.scene`` of a user scene
SCENE_PARAMS = ("xml", "motion", "sha256")  #: its ``scene_params``
RESERVED = re.compile(r"^(integrator|ambient|light_\d+|.*_group|.*_instance)$")  #: mitsuba_scene's own keys


@dataclass(frozen=True)
class UserSceneConfig:
    """A user scene's record (the manifest's ``scene_config``): its files (absolute paths), their sha256 and
    the object plane's depth, m."""

    xml: str
    motion: str | None
    sha256: dict
    distance_m: float


def is_scene_file(name: str) -> bool:
    """Whether a scene argument names a Mitsuba scene file rather than a built-in scene."""
    return name.lower().endswith(".xml")


# --- the capture's side: configs, hashes, one entry point -------------------------------------------------

def user_scene_params(xml: str, motion: str | None = None) -> dict:
    """``scene_params`` for ``CaptureConfig(scene="user")``: absolute paths and every file's sha256 (the
    scene file, what it references, the motion file and its vertex files). The motion file is parsed here,
    so a malformed one is refused before anything renders."""
    for path, what in ((xml, "scene file"), (motion, "--motion file")):
        if path is not None and not os.path.isfile(path):
            raise ConfigError(f"{what} {path} does not exist; give an existing file"
                              + (" (a Mitsuba scene, .xml)" if what == "scene file" else " (TOML)"))
    xml = os.path.abspath(xml)
    motion = None if motion is None else os.path.abspath(motion)
    if motion is not None:
        try:
            load_motion(motion)
        except MotionError as exc:
            raise ConfigError(str(exc)) from None
    return {"xml": xml, "motion": motion, "sha256": _file_hashes(xml, motion)}


def build_scene(cfg) -> tuple[Scene, object]:
    """The :class:`~scenes.base.Scene` of a capture config and its record (a frozen dataclass for the
    manifest): a built-in scene from :mod:`scenes`, or a user scene (``cfg.scene == "user"``)."""
    if cfg.scene != USER_SCENE:
        _check_known(cfg.scene)
        return (scenes.make_scene(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params),
                scenes.scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params))
    params = cfg.scene_params
    extra = sorted(set(params) - set(SCENE_PARAMS))
    if extra or "xml" not in params:
        raise ConfigError(f"scene 'user' takes scene_params {', '.join(SCENE_PARAMS)} "
                          f"({'unknown: ' + extra[0] if extra else 'xml is missing'}); give the scene file "
                          "itself: camarray render my_scene.xml")
    xml, motion = params["xml"], params.get("motion")
    if not os.path.isfile(xml):
        raise ConfigError(f"scene file {xml} does not exist; give an existing Mitsuba scene (.xml)")
    now = _file_hashes(xml, motion)
    for path, digest in (params.get("sha256") or {}).items():
        if now.get(path) != digest:
            raise ConfigError(f"{path} is missing or changed since this capture's config was made (its sha256 "
                              "differs); make the config again (camarray render with the files as they are now)")
    scene = load_user_scene(xml, motion, distance_m=cfg.rig.object_distance_m, variant=cfg.render.variant)
    return scene, UserSceneConfig(xml, motion, dict(params.get("sha256") or now), cfg.rig.object_distance_m)


def check_scene(cfg) -> None:
    """Refuse a config's scene before any work starts: an unknown name or parameter of a built-in scene (its
    config alone is made: cheap), or a user scene's files as Mitsuba loads them and its motion's shapes."""
    if cfg.scene == USER_SCENE:
        build_scene(cfg)
        return
    _check_known(cfg.scene)
    try:
        scenes.scene_config(cfg.scene, cfg.rig.object_distance_m, **cfg.scene_params)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _check_known(name: str) -> None:
    if name not in scenes.SCENES:
        raise ConfigError(f"unknown scene {name!r}; choose one of {', '.join(scenes.SCENES)}, or give a Mitsuba "
                          "scene file (my_scene.xml)")


def _file_hashes(xml: str, motion: str | None) -> dict[str, str]:
    """sha256 of the scene file, the files it names (``filename`` strings, includes: those that exist), the
    motion file and its vertex files; by absolute path."""
    paths = [xml, *_referenced_files(xml, set())]
    if motion is not None:
        paths.append(motion)
        try:
            data = _read_toml(motion)
        except MotionError:
            data = {}
        paths += vertex_files(data, os.path.dirname(motion))
    return {p: file_sha256(p) for p in dict.fromkeys(os.path.abspath(p) for p in paths) if os.path.isfile(p)}


def _read_toml(path: str) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MotionError(str(exc)) from None


def _referenced_files(xml: str, seen: set) -> list[str]:
    """Files a scene file names, relative to its directory, following includes."""
    if xml in seen:
        return []
    seen.add(xml)
    try:
        root = ET.parse(xml).getroot()
    except (ET.ParseError, OSError):
        return []  # Mitsuba's own message will name the problem
    base, out = os.path.dirname(xml), []
    for el in root.iter():
        name = el.get("filename") if el.tag == "include" else (
            el.get("value") if el.tag == "string" and el.get("name") == "filename" else None)
        if name:
            path = os.path.join(base, name)
            out.append(path)
            if el.tag == "include":
                out += _referenced_files(os.path.abspath(path), seen)
    return out


# --- Mitsuba's scene → ours ---------------------------------------------------------------------------------

def load_user_scene(source: str | dict, motion: str | dict | None = None, *, distance_m: float,
                    variant: str = DEFAULT_VARIANT) -> Scene:
    """A Mitsuba scene (an XML path or a ``mi.load_dict`` dict) and its motion (a TOML path, a parsed table
    ``{shape id: {...}}`` or None) as a :class:`~scenes.base.Scene` with its subject plane at ``distance_m``
    [m]. ``scene.objects[k].vertices`` are each shape's rest vertices, world metres, in the order a vertex
    animation must give them."""
    from simulator.mitsuba_env import load_mitsuba  # noqa: PLC0415

    mi, _ = load_mitsuba(variant)
    where = "scene dict" if isinstance(source, dict) else f"scene file {source}"
    mi_scene = load_scene(mi, source, where)
    order, flipped = source_order(source)
    shapes = sorted(enumerate(mi_scene.shapes()), key=lambda s: (order.get(s[1].id(), len(order) + s[0])))
    try:
        motions = _motions(motion)
    except MotionError as exc:
        raise ConfigError(str(exc)) from None
    lights, bodies = _lights_and_bodies(mi, [s for _, s in shapes], flipped, where)
    names = [s.id() for s in bodies]
    for name in motions:
        if name not in names:
            what = "an emitting shape (lights do not move)" if any(s.id() == name for _, s in shapes) else \
                "not a shape"
            source_m = "motion" if isinstance(motion, dict) else f"motion file {motion}"
            raise ConfigError(f"{source_m}: [{name}] is {what} of {where}; its shapes are "
                              f"{', '.join(names) or '(none)'}")
    objects = []
    for object_id, shape in enumerate(bodies, start=1):
        name = shape.id()
        vertices, faces, uv = shape_mesh(mi, shape, name in flipped)
        material, uv = shape_material(mi, shape.bsdf(), uv, f"{where}: shape {name!r}")
        obj = SceneObject(name, object_id, vertices, faces, material, uv)
        if name in motions:
            try:
                bound = motions[name].bind(vertices, name)
            except MotionError as exc:
                raise ConfigError(str(exc)) from None
            obj.transform_at, obj.vertices_at = bound.transform_at, bound.vertices_at
            obj.max_speed_m_per_s = bound.max_speed_m_per_s
        objects.append(obj)
    return Scene(USER_SCENE, objects, lights, ambient(mi, mi_scene, where), distance_m=float(distance_m))


def _lights_and_bodies(mi, shapes: list, flipped: set[str], where: str) -> tuple[list, list]:
    """The area lights the emitting shapes make, and the other shapes (the objects), in order."""
    lights, bodies = [], []
    for shape in shapes:
        name, cls = shape.id(), shape.class_name()
        if cls in ("Instance", "ShapeGroup"):
            raise ConfigError(f"{where}: shape {name or cls!r} is an instance; instances and shape groups are "
                              "not supported: give each shape on its own")
        if shape.emitter() is not None:
            lights.append(area_light(mi, shape, name in flipped, f"{where}: emitting shape {name or cls!r}"))
        elif not name:
            raise ConfigError(f"{where}: a {cls} shape has no id; give every shape one (<shape type=... "
                              "id=\"name\">): ids name the objects in the ground truth and the motion file")
        elif RESERVED.match(name):
            raise ConfigError(f"{where}: shape id {name!r} is reserved by camarray's back end; rename it "
                              "(not integrator, ambient, light_N, *_group, *_instance)")
        else:
            bodies.append(shape)
    return lights, bodies


def _motions(motion: str | dict | None) -> dict:
    if motion is None:
        return {}
    if isinstance(motion, dict):
        return parse_motion(motion, os.getcwd(), "motion")
    return load_motion(motion)
