"""A dataset's config (TOML): which scenes, rigs, sensors and parameter variations, all from one root seed.

Every combination scene × rig × sensor × variation is one sample; samples are numbered s0000, s0001, … in
that order (scenes outermost). A sample's seed is drawn from the root seed and the sample's own content (its
scene, rig, sensor and variation), so adding a scene to the config does not change the other samples' seeds.
The worked example is ``docs/examples/dataset.toml``; every key is checked, and a bad one is refused in one
line before anything is rendered.

::

    [dataset]
    seed = 2026              # root seed
    duration_s = 0.0334      # each capture's length, s
    cameras_per_task = 4     # a render task's cameras (the unit of work, of resuming and of memory; default 26)
    frames_per_task = 0      # and its frames per camera (0: all)

    [render]                 # simulator.config.RenderConfig fields for every sample, e.g.
    spp = 2

    [timing]                 # simulator.config.TimingConfig fields, e.g.
    order = "adjacent"

    [[scene]]                # a built-in scene and its parameters ...
    name = "fan"
    params = { rev_per_s = 5.0 }
    rigs = ["stanford-52"]   # optional: only through these rigs (their labels: the preset, grid-RxC or the
                             # rig file's name; default: every [[rig]])

    [[rig]]                  # a rig preset or a rig file, with simulator.config.RigConfig fields
    preset = "stanford-52"
    cameras = 4
    resolution = [64, 48]

    [[sensor]]               # the sensor pass (camarray capture): preset, stream, bitrate_bps, gop, seed
    preset = "ov8610"
    stream = "raw"

    [vary]                   # lists; one sample per combination of their values
    "render.spp" = [1, 2]

    [pipeline]               # optional: reconstruct and score every sample each stage can run on
    highspeed = true         # the high-speed chain (camarray run: calibrate, retime, slice, score); staggered
    depth = true             # the reference view's depth (camarray depth: calibrate, plane sweep, HCI metrics)
    refocus = [1.5, 3.0]     # a focal stack at these depths, m (true: 5 from half to twice the object plane),
                             # each scored where the truth's depth is in focus and where it is not
    sap = true               # seeing through foliage (camarray sap): the foliage scene's samples
    mosaic = true            # the HDR mosaic (camarray mosaic): the vista's samples
    interpolate = [[0.5, 0.5, 0.04]]  # views at (x, y camera spacings from the reference, t s) (true: 8
                             # random ones; camarray interpolate): grid rigs, 3 frame periods or more

A stage that cannot run on a sample (``sap`` on the fan, ``highspeed`` with synchronous triggers) leaves it
unscored by that stage and says why in ``sample.json``'s ``stages``; a value of the wrong form is refused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
from dataclasses import dataclass, field

import numpy as np

import scenes
from camarray.cameras.sensor_pass import check_sensor_options
from common.errors import ConfigError, SensorError
from common.tables import read_toml, reject_unknown
from sensors.presets import DEFAULT_SENSOR
from sensors.stream import DEFAULT_GOP
from simulator.config import CaptureConfig, RenderConfig, RigConfig, TimingConfig
from simulator.parts import DEFAULT_PART_CAMERAS
from simulator.rig_file import is_rig_file, load_rig_file, rig_timing

__all__ = ["DatasetSpec", "Sample", "load_dataset_config", "DATASET_SECTIONS"]

DATASET_SECTIONS = ("dataset", "render", "timing", "scene", "rig", "sensor", "vary", "cluster", "pipeline")
PIPELINE_KEYS = ("highspeed", "depth", "refocus", "sap", "mosaic", "interpolate")  #: the stages, in the order run
REFOCUS_STACK = (0.5, 2.0, 5)  #: ``refocus = true``: 5 depths from 0.5× to 2× the object plane, even in 1/Z
DATASET_KEYS = ("seed", "duration_s", "cameras_per_task", "frames_per_task", "name")
SENSOR_KEYS = ("preset", "stream", "bitrate_bps", "gop", "seed")
SCENE_KEYS = ("name", "params", "xml", "motion", "rigs")
VARY_PREFIXES = ("render", "timing", "rig", "scene", "sensor")
CLUSTER_KEYS = ("kind", "jobs", "slurm")


@dataclass(frozen=True)
class Sample:
    """One sample of a dataset: what it renders (``config``) and how its cameras' electronics turn that into
    frames (``sensor``); ``describe`` is the plain record of its scene, rig, sensor and variation."""

    id: str
    seed: int
    config: CaptureConfig
    sensor: dict
    describe: dict


@dataclass(frozen=True)
class DatasetSpec:
    """A parsed dataset config: its samples, task sizes and the cluster section (if any)."""

    path: str
    seed: int
    cameras_per_task: int
    frames_per_task: int
    samples: list[Sample]
    raw: dict
    cluster: dict = field(default_factory=dict)
    pipeline: dict = field(default_factory=dict)


def _fail(path: str, message: str):
    raise ConfigError(f"{path}: {message}")


def _fields(cls) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def _sample_seed(root: int, describe: dict) -> int:
    digest = hashlib.sha256(json.dumps(describe, sort_keys=True).encode()).digest()
    words = np.frombuffer(digest[:16], dtype=np.uint32).tolist()
    return int(np.random.SeedSequence([root, *words]).generate_state(1)[0] >> 1)


def _scene(path: str, entry: dict, base: str) -> tuple[str, dict, str]:
    """(scene name, params, label) of a ``[[scene]]`` entry."""
    reject_unknown(entry, SCENE_KEYS, f"{path}: [[scene]]")
    if "xml" in entry:
        from simulator.user_scene import user_scene_params  # noqa: PLC0415

        xml = os.path.join(base, entry["xml"])
        motion = os.path.join(base, entry["motion"]) if entry.get("motion") else None
        return "user", user_scene_params(xml, motion), os.path.basename(xml)
    if "motion" in entry:
        _fail(path, "a [[scene]] motion file needs an xml scene (xml = \"my_scene.xml\")")
    if "name" not in entry:
        _fail(path, "every [[scene]] needs a name (a built-in scene) or an xml file")
    params = entry.get("params", {})
    if not isinstance(params, dict):
        _fail(path, f"scene {entry['name']!r}: params must be a table, e.g. params = {{ rev_per_s = 5.0 }}")
    return entry["name"], dict(params), entry["name"]


def _rig(path: str, entry: dict, base: str) -> tuple[RigConfig, str]:
    entry = dict(entry)
    if "grid" in entry:  # grid = [rows, cols]
        rows, cols = entry.pop("grid")
        entry.update(grid_rows=int(rows), grid_cols=int(cols))
    rig_file = entry.pop("file", None)
    allowed = tuple(k for k in _fields(RigConfig) if k not in ("specs", "lens"))
    reject_unknown(entry, allowed + ("grid", "file"), f"{path}: [[rig]]")
    entry = _tuples(entry)
    if rig_file is not None:
        rig_path = os.path.join(base, rig_file)
        if not is_rig_file(rig_path):
            _fail(path, f"rig file {rig_file!r} must be a .toml or .json rig file (simulator/rig_file.py)")
        return load_rig_file(rig_path, **{k: v for k, v in entry.items() if k != "preset"}), rig_label("file", rig_file=rig_path)
    rig = RigConfig(**entry)
    return rig, rig_label(rig.preset, rig.grid_rows, rig.grid_cols)


def rig_label(preset: str, rows: int = 0, cols: int = 0, rig_file: str | None = None) -> str:
    """A rig's label in a dataset (its samples' ``rig``, a scene's ``rigs``): the rig file's name, the preset,
    or ``grid-RxC``."""
    if rig_file is not None:
        return os.path.basename(rig_file)
    return f"grid-{rows}x{cols}" if preset == "grid" else preset


def _entry_label(entry: dict) -> str:
    """:func:`rig_label` of a ``[[rig]]`` table as written (before any variation)."""
    rows, cols = entry.get("grid", (entry.get("grid_rows", 8), entry.get("grid_cols", 8)))
    return rig_label(entry.get("preset", "stanford-52"), rows, cols, entry.get("file"))


def _apply_variation(variation: dict, render: dict, timing: dict, rig: dict, scene: dict, sensor: dict,
                     top: dict) -> None:
    tables = {"render": render, "timing": timing, "rig": rig, "scene": scene, "sensor": sensor}
    for key, value in variation.items():
        section, _, name = key.partition(".")
        if name:
            tables[section][name] = value
        else:
            top[section] = value


def _check_vary(path: str, vary: dict) -> None:
    for key, values in vary.items():
        section, dot, name = key.partition(".")
        if not (key == "duration_s" or (dot and name and section in VARY_PREFIXES)):
            _fail(path, f"[vary] key {key!r} must be duration_s or SECTION.FIELD with SECTION one of "
                        f"{', '.join(VARY_PREFIXES)} (e.g. \"render.spp\" = [1, 2])")
        if not isinstance(values, list) or not values:
            _fail(path, f"[vary] {key!r} must be a non-empty list of values, e.g. [1, 2]")


def _pipeline(path: str, table: dict) -> dict:
    """The ``[pipeline]`` stages asked for, in :data:`PIPELINE_KEYS`' order: {stage: True, or refocus's depths
    (m), or interpolate's views [(x, y, t s)]}; a stage set false is left out."""
    reject_unknown(table, PIPELINE_KEYS, f"{path}: [pipeline] (its stages)")
    stages = {}
    for key in PIPELINE_KEYS:
        value = table.get(key, False)
        if value is False:
            continue
        if key == "refocus" and isinstance(value, list):
            if not value or not all(isinstance(z, int | float) and not isinstance(z, bool) and z > 0 for z in value):
                _fail(path, "[pipeline] refocus is true or a list of focal depths > 0 m, e.g. refocus = [1.5, 3.0]")
            value = [float(z) for z in value]
        elif key == "interpolate" and isinstance(value, list):
            if not value or not all(isinstance(v, list) and len(v) == 3 and all(
                    isinstance(x, int | float) and not isinstance(x, bool) for x in v) and v[2] >= 0 for v in value):
                _fail(path, "[pipeline] interpolate is true or a list of views [x, y, t] (x, y in camera spacings "
                            "from the reference camera, t ≥ 0 s), e.g. interpolate = [[0.5, 0.5, 0.04]]")
            value = [tuple(float(x) for x in v) for v in value]
        elif value is not True:
            form = {"refocus": " or a list of depths, m", "interpolate": " or a list of views [x, y, t]"}.get(key, "")
            _fail(path, f"[pipeline] {key} = {value!r}: give true or false{form}")
        stages[key] = value
    return stages


def _through(path: str, scene_entry: dict, rig_labels: list[str]) -> set[str]:
    """The rig labels a ``[[scene]]`` is rendered through: its ``rigs`` (each one a [[rig]]'s label), or all."""
    chosen = scene_entry.get("rigs")
    if chosen is None:
        return set(rig_labels)
    if not isinstance(chosen, list) or not chosen or not all(isinstance(r, str) for r in chosen):
        _fail(path, "a [[scene]]'s rigs is a list of [[rig]] labels, e.g. rigs = [\"grid-2x2\"]")
    unknown = sorted(set(chosen) - set(rig_labels))
    if unknown:
        _fail(path, f"[[scene]] rigs: no [[rig]] is labelled {unknown[0]!r}; the rigs are "
                    f"{', '.join(dict.fromkeys(rig_labels))} (a preset, grid-RxC or a rig file's name)")
    return set(chosen)


def load_dataset_config(path: str) -> DatasetSpec:
    """Parse and check a dataset config; every sample's :class:`CaptureConfig` is built (and so validated)."""
    raw = read_toml(path, "dataset config", "docs/examples/dataset.toml")
    base = os.path.dirname(os.path.abspath(path))
    reject_unknown(raw, DATASET_SECTIONS, f"{path}: the file (its sections)")
    top = raw.get("dataset", {})
    reject_unknown(top, DATASET_KEYS, f"{path}: [dataset]")
    for section in ("render", "timing"):
        cls = RenderConfig if section == "render" else TimingConfig
        reject_unknown(raw.get(section, {}), _fields(cls), f"{path}: [{section}]")
    cluster = raw.get("cluster", {})
    reject_unknown(cluster, CLUSTER_KEYS, f"{path}: [cluster]")
    pipeline = _pipeline(path, raw.get("pipeline", {}))
    scenes_, rigs, sensors = raw.get("scene", []), raw.get("rig", []), raw.get("sensor", [{"preset": DEFAULT_SENSOR}])
    for what, items in (("scene", scenes_), ("rig", rigs), ("sensor", sensors)):
        if not isinstance(items, list) or not items:
            _fail(path, f"give at least one [[{what}]] table")
    for s in sensors:
        reject_unknown(s, SENSOR_KEYS, f"{path}: [[sensor]]")
    vary = raw.get("vary", {})
    _check_vary(path, vary)
    root = top.get("seed", 0)
    per_task = top.get("cameras_per_task", DEFAULT_PART_CAMERAS), top.get("frames_per_task", 0)
    if not all(isinstance(x, int) and x >= 0 for x in (root, *per_task)):
        _fail(path, "[dataset] seed, cameras_per_task and frames_per_task must be whole numbers ≥ 0")

    samples = []
    keys = list(vary)
    labels = [_entry_label(r) for r in rigs]
    through = [_through(path, s, labels) for s in scenes_]
    for (i, scene_entry), (j, rig_entry), sensor_entry, values in itertools.product(
            enumerate(scenes_), enumerate(rigs), sensors, itertools.product(*(vary[k] for k in keys))):
        if labels[j] not in through[i]:
            continue
        variation = dict(zip(keys, values, strict=True))
        render, timing = dict(raw.get("render", {})), dict(raw.get("timing", {}))
        rig_t, scene_t, sensor_t = dict(rig_entry), dict(scene_entry), dict(sensor_entry)
        scene_params = dict(scene_t.get("params", {}))
        run = {"duration_s": top.get("duration_s", 1 / 30)}
        _apply_variation(variation, render, timing, rig_t, scene_params, sensor_t, run)
        scene_t["params"] = scene_params
        sid = f"s{len(samples):04d}"
        try:
            name, params, scene_label = _scene(path, scene_t, base)
            rig, rig_label = _rig(path, rig_t, base)
            timing_cfg = rig_timing(rig, **_tuples(timing))
            describe = {"scene": scene_label, "scene_params": params if name != "user" else {},
                        "rig": rig_label, "rig_config": dataclasses.asdict(rig), "sensor": sensor_t,
                        "variation": variation}
            seed = _sample_seed(root, json.loads(json.dumps(describe, default=str)))
            cfg = CaptureConfig(scene=name, scene_params=params, duration_s=float(run["duration_s"]), seed=seed,
                                rig=rig, timing=timing_cfg, render=RenderConfig(**_tuples(render)))
            if name != "user":
                scenes.scene_config(name, rig.object_distance_m, **params)  # an unknown scene or parameter
        except (ConfigError, ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: sample {sid} ({scene_t.get('name') or scene_t.get('xml')} × "
                              f"{rig_t.get('preset') or rig_t.get('file')}): {exc}") from None
        sensor = {"preset": sensor_t.get("preset", DEFAULT_SENSOR), "stream": sensor_t.get("stream", "raw"),
                  "bitrate_bps": sensor_t.get("bitrate_bps"),  # None: the default for the frame size
                  "gop": sensor_t.get("gop", DEFAULT_GOP), "seed": sensor_t.get("seed", seed % 1000)}
        try:
            check_sensor_options(sensor["preset"], sensor["stream"], sensor["bitrate_bps"], sensor["seed"],
                                 cfg.rig.resolution, sensor["gop"])
        except SensorError as exc:
            raise ConfigError(f"{path}: sample {sid}: {exc}") from None
        samples.append(Sample(sid, seed, cfg, sensor, {"scene": scene_label, "rig": rig_label,
                                                       "sensor": sensor["preset"], "variation": variation}))
    return DatasetSpec(os.path.abspath(path), root, per_task[0], per_task[1], samples, raw, cluster, pipeline)
