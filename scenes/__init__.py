"""Renderer-agnostic scene descriptions and their registry.

Every scene puts its subject (the fan's hub, the balloon's centre, the target)
on the object plane z = ``object_distance_m`` that the caller gives — normally
the rig's ``object_distance_m``, where the host aims and aligns the array.
The subject's lights follow it; backdrops and foreground objects keep their own
depths (scene design: e.g. the fan's backdrop at 4.5 m, its post at 2.2 m).

>>> scene = make_scene("fan", 2.5, rev_per_s=10.0)   # hub at z = 2.5 m   # doctest: +SKIP
>>> cfg = scene_config("fan", 2.5, rev_per_s=10.0)    # frozen dataclass, JSON via asdict
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from .ball import BallConfig, make_ball
from .balloon import BalloonConfig, make_balloon
from .base import AreaLight, Material, Scene, SceneObject
from .fan import FanConfig, make_fan
from .foliage import FoliageConfig, make_foliage
from .room import RoomConfig, make_room
from .targets import (
    CheckerboardConfig,
    ColorCheckerConfig,
    FlatFieldConfig,
    LensChartConfig,
    RegistrationWallConfig,
    WhiteCardConfig,
    make_checkerboard,
    make_colorchecker,
    make_flat_field,
    make_lens_chart,
    make_registration_wall,
    make_white_card,
)
from .top import TopConfig, make_top
from .vista import VistaConfig, make_vista

__all__ = [
    "SCENES",
    "scene_names",
    "scene_config",
    "make_scene",
    "Scene",
    "SceneObject",
    "Material",
    "AreaLight",
]

SCENES: dict[str, tuple[type, Callable[[Any], Scene]]] = {
    "fan": (FanConfig, make_fan),
    "balloon": (BalloonConfig, make_balloon),
    "foliage": (FoliageConfig, make_foliage),
    "room": (RoomConfig, make_room),
    "vista": (VistaConfig, make_vista),
    "ball": (BallConfig, make_ball),
    "top": (TopConfig, make_top),
    "checkerboard": (CheckerboardConfig, make_checkerboard),
    "colorchecker": (ColorCheckerConfig, make_colorchecker),
    "white": (WhiteCardConfig, make_white_card),
    "flat": (FlatFieldConfig, make_flat_field),
    "lens-chart": (LensChartConfig, make_lens_chart),
    "registration-wall": (RegistrationWallConfig, make_registration_wall),
}


def scene_names() -> list[str]:
    """Registered scene names, in registry order."""
    return list(SCENES)


def scene_config(name: str, object_distance_m: float, **overrides: Any) -> Any:
    """The frozen config of scene ``name`` on the object plane, with ``overrides`` applied.

    Parameters
    ----------
    name
        A registered scene (see :func:`scene_names`).
    object_distance_m
        Depth of the object plane, m (> 0): the config's ``distance_m``, where
        the scene's subject is placed.
    **overrides
        Config fields to change. Lists given for tuple-valued fields (e.g. from
        JSON or a CLI) become tuples. An explicit ``distance_m`` wins over
        ``object_distance_m``: it puts the subject off the caller's object plane
        on purpose (e.g. ``--set distance_m=2.5``), and it lets a config
        recorded with :func:`dataclasses.asdict` be rebuilt as it was.

    Returns
    -------
    The scene's config dataclass instance.

    Raises
    ------
    ValueError
        For an unknown scene name, an override key the config lacks, or a
        subject distance that is not in front of the array (and, where the
        scene has one, of its backdrop).
    """
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; choose one of {', '.join(SCENES)}")
    cls = SCENES[name][0]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    params: dict[str, Any] = {"distance_m": float(object_distance_m)}
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(
                f"unknown parameter {key!r} for scene {name!r}; choose one of {', '.join(sorted(fields))}"
            )
        default = fields[key].default
        _check_type(name, key, default, value)
        params[key] = tuple(value) if isinstance(default, tuple) and isinstance(value, list) else value
    return cls(**params)


def _check_type(scene: str, key: str, default: Any, value: Any) -> None:
    """Refuse an override whose type does not match the field's default (a number for a number, a list of the
    same length for a tuple, true/false for a flag), so that a typo ends in a one-line error, not deep inside."""
    def number(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float) or default is dataclasses.MISSING:
        ok, kind = number(value), "a number"
    elif isinstance(default, tuple):
        ok = isinstance(value, (tuple, list)) and len(value) == len(default) and all(map(number, value))
        kind = f"a list of {len(default)} numbers, e.g. {list(default)}"
    else:
        return
    if not ok:
        raise ValueError(f"scene {scene!r}: --set {key}={value!r} must be {kind}")


def make_scene(name: str, object_distance_m: float, **overrides: Any) -> Scene:
    """Build scene ``name`` with its subject on the object plane z = ``object_distance_m`` [m].

    ``overrides`` as for :func:`scene_config` (an explicit ``distance_m`` wins).
    """
    cfg = scene_config(name, object_distance_m, **overrides)
    return SCENES[name][1](cfg)
