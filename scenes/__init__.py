"""Renderer-agnostic scene descriptions and their registry.

>>> scene = make_scene("fan", rev_per_s=10.0)          # doctest: +SKIP
>>> cfg = scene_config("fan", rev_per_s=10.0)          # frozen dataclass, JSON via asdict
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from .balloon import BalloonConfig, make_balloon
from .base import AreaLight, Material, Scene, SceneObject
from .fan import FanConfig, make_fan
from .targets import (
    CheckerboardConfig,
    ColorCheckerConfig,
    WhiteCardConfig,
    make_checkerboard,
    make_colorchecker,
    make_white_card,
)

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
    "checkerboard": (CheckerboardConfig, make_checkerboard),
    "colorchecker": (ColorCheckerConfig, make_colorchecker),
    "white": (WhiteCardConfig, make_white_card),
}


def scene_names() -> list[str]:
    """Registered scene names, in registry order."""
    return list(SCENES)


def scene_config(name: str, **overrides: Any) -> Any:
    """The frozen config of scene ``name`` with ``overrides`` applied.

    Lists given for tuple-valued fields (e.g. from JSON or a CLI) become tuples.

    Raises
    ------
    ValueError
        For an unknown scene name or an override key the config lacks.
    """
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; choose one of {', '.join(SCENES)}")
    cls = SCENES[name][0]
    default = cls()
    fields = {f.name for f in dataclasses.fields(cls)}
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(
                f"unknown parameter {key!r} for scene {name!r}; choose one of {', '.join(sorted(fields))}"
            )
        if isinstance(getattr(default, key), tuple) and isinstance(value, list):
            overrides[key] = tuple(value)
    return dataclasses.replace(default, **overrides)


def make_scene(name: str, **overrides: Any) -> Scene:
    """Build scene ``name`` from its default config with ``overrides`` applied."""
    cfg = scene_config(name, **overrides)
    return SCENES[name][1](cfg)
