"""One dataset task in its own process: ``python -m camarray.dataset.task part|finish`` with its JSON on stdin.

``part`` renders one part of a sample's capture (:func:`simulator.parts.render_part`); ``finish`` assembles
the sample's capture from its parts, runs the sensor pass, draws the preview and writes ``sample.json`` with
``"complete": true`` — last, atomically. Prints one JSON line (its report) on success; on failure one line on
stderr and exit status 1. ``CAMARRAY_THREADS`` (:data:`common.jit.THREADS_ENV`), which :func:`camarray.dataset.
build.run_task` sets, is Dr.Jit's and OpenCV's thread count (one worker, one core).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time

from common.jit import requested_threads
from common.jsonio import write_json
from simulator.config import capture_config_from_dict

__all__ = ["main"]


def _threads(variant: str) -> None:
    from simulator.mitsuba_env import load_mitsuba  # noqa: PLC0415 — sets the environment before Dr.Jit loads

    load_mitsuba(variant)  # Dr.Jit's threads: CAMARRAY_THREADS, which run_task sets
    import cv2  # noqa: PLC0415

    cv2.setNumThreads(requested_threads() or 1)


def part(payload: dict) -> dict:
    from simulator.parts import Part, render_part  # noqa: PLC0415

    cfg = capture_config_from_dict(payload["config"])
    _threads(cfg.render.variant)
    p = payload["part"]
    t0 = time.perf_counter()
    _, stats = render_part(cfg, payload["capture"], Part(tuple(p["cameras"]), tuple(p["frames"]), p["ground_truth"]))
    return {"sample": payload["sample"], "cameras": p["cameras"], "samples": stats["samples"] if stats else 0,
            "render_s": time.perf_counter() - t0, "skipped": stats is None, "pid": os.getpid(),
            "peak_rss_bytes": _peak_rss_bytes()}


def finish(payload: dict) -> dict:
    # (imports here, as in every task: a worker process loads only what its task runs; Mitsuba's environment
    # is set before Dr.Jit loads)
    from camarray.apps.pictures import contact_sheet, write_png  # noqa: PLC0415
    from camarray.cameras.sensor_pass import apply_sensors  # noqa: PLC0415
    from camarray.dataset.build import SAMPLE_KIND  # noqa: PLC0415
    from pipeline.streams import read_streamed_frames  # noqa: PLC0415
    from simulator.parts import PARTS_DIR, assemble, plan_parts  # noqa: PLC0415

    t0 = time.perf_counter()
    cfg = capture_config_from_dict(payload["config"])
    _threads(cfg.render.variant)
    k, f = payload["cameras_per_task"], payload["frames_per_task"]
    capture = os.path.join(payload["dir"], "capture")
    manifest = assemble(cfg, capture, plan_parts(cfg, k, f), k, f)
    shutil.rmtree(os.path.join(capture, PARTS_DIR), ignore_errors=True)
    s = payload["sensor"]
    host = apply_sensors(capture, s["preset"], s["stream"], s["bitrate_bps"], s["seed"], None, gop=s["gop"])
    sensor_dir = os.path.relpath(host["_dir"], payload["dir"])
    frames = read_streamed_frames(host["_dir"])
    first = {}
    for entry, rgb in frames:
        first.setdefault(entry["camera"], rgb)
    write_png(os.path.join(payload["dir"], "preview.png"),
              contact_sheet([first[c] for c in sorted(first)], [f"cam {c}" for c in sorted(first)],
                            cols=min(8, len(first))))
    stages, scores = _run_stages(payload, cfg)
    write_json(os.path.join(payload["dir"], "sample.json"), {
        "kind": SAMPLE_KIND, "version": 1, "complete": True, "id": payload["sample"], "seed": payload["seed"],
        **payload["describe"], "config": payload["config"], "sensor_settings": s, "capture": "capture",
        "sensor_capture": sensor_dir, "preview": "preview.png", "cameras": len(first),
        "frames": len(manifest["frames"]), "ground_truth_frames": len(manifest["ground_truth"]),
        **({"stages": stages, "scores": scores} if stages else {})})
    return {"sample": payload["sample"], "finish_s": time.perf_counter() - t0, "pid": os.getpid(),
            "peak_rss_bytes": _peak_rss_bytes()}


class _NotHere(Exception):
    """A stage that cannot run on this sample (its scene, rig or triggers): the sample stays unscored by it."""


def _run_stages(payload: dict, cfg) -> tuple[dict, dict]:
    """Every ``[pipeline]`` stage, in order, each into its own directory of the sample: ({stage: {"dir",
    "methods"} or {"note"}}, {method label: {metric: value}}) — the labels ``<stage> <method>``, the high-speed
    chain's unprefixed (naive, retimed, retimed_sliced)."""
    stages, scores = {}, {}
    for name, value in payload.get("pipeline", {}).items():
        t0 = time.perf_counter()
        try:
            directory, methods = _STAGES[name](payload, cfg, value)
        except _NotHere as why:
            stages[name] = {"note": f"not scored: {why}"}
            continue
        prefix = "" if name == "highspeed" else f"{name} "
        table = {prefix + method: {k: v for k, v in m.items() if isinstance(v, int | float) and not isinstance(v, bool)}
                 for method, m in methods.items()}
        stages[name] = {"dir": directory, "methods": sorted(table), "seconds": round(time.perf_counter() - t0, 1)}
        scores.update(table)
    return stages, scores


def _fresh(payload: dict, name: str) -> str:
    """The stage's directory in the sample, emptied (a killed attempt's leftovers: start it afresh)."""
    d = os.path.join(payload["dir"], name)
    shutil.rmtree(d, ignore_errors=True)
    return d


def _link_render(payload: dict, cfg, dest: str) -> None:
    """The sample's render hard-linked (no copy) into ``dest`` when ``cfg`` is the very config it was rendered
    with — an application then reuses it instead of rendering it again; otherwise the application renders its
    own. The sample's own (uncalibrated) sensor pass and truth stay the sample's."""
    from simulator.config import to_dict  # noqa: PLC0415

    capture = os.path.join(payload["dir"], "capture")
    with open(os.path.join(capture, "manifest.json")) as f:
        if json.load(f)["config"] != json.loads(json.dumps(to_dict(cfg))):
            return
    for root, _, names in os.walk(capture):
        top = os.path.relpath(root, capture).split(os.sep)[0]
        if top.startswith("sensor-") or top == "truth":
            continue
        os.makedirs(os.path.join(dest, os.path.relpath(root, capture)), exist_ok=True)
        for n in names:
            os.link(os.path.join(root, n), os.path.join(dest, os.path.relpath(root, capture), n))


def _reuse_calibration(payload: dict, dest: str) -> None:
    """An earlier stage's calibration of this rig (the high-speed run's or the calibrated capture's), linked
    into ``dest`` so that the stage does not render and fit the targets again."""
    for earlier in ("run", "calibrated"):
        src = os.path.join(payload["dir"], earlier)
        if os.path.exists(os.path.join(src, "calibration.json")):
            os.makedirs(dest, exist_ok=True)
            shutil.copy(os.path.join(src, "calibration.json"), dest)
            shutil.copytree(os.path.join(src, "targets"), os.path.join(dest, "targets"), copy_function=os.link)
            return


def _shared_view(cfg, what: str) -> None:
    """Refuse (as not for this sample) a splayed rig — the mosaic's: its cameras share no plane to calibrate
    their homographies on, which ``what`` needs."""
    from simulator.config import RIG_PRESET_TABLE  # noqa: PLC0415

    preset = RIG_PRESET_TABLE.get(cfg.rig.preset)
    if preset is not None and preset.splay_overlap:
        raise _NotHere(f"{what} needs cameras that share a view; the {cfg.rig.preset} rig is splayed to tile one")


def _highspeed(payload: dict, cfg, _value) -> tuple[str, dict]:
    """The high-speed chain (``camarray run`` into ``run/``: calibrated, captured with calibrated registers,
    retimed, reconstructed from host data, scored). Needs staggered triggers."""
    from camarray.apps.highspeed.run import run_highspeed  # noqa: PLC0415

    if cfg.timing.trigger != "staggered":
        raise _NotHere(f"the high-speed chain needs staggered triggers, not {cfg.timing.trigger}")
    _shared_view(cfg, "the high-speed chain")
    s = payload["sensor"]
    scores = run_highspeed(cfg.scene, _fresh(payload, "run"), cfg, s["preset"], s["seed"], s["stream"],
                           progress=False, gop=s["gop"])
    return "run", scores["methods"]


def _calibrated(payload: dict, cfg) -> str:
    """``calibrated/``: the sample's render linked, the rig calibrated (or an earlier stage's calibration
    reused) and passed through the sensors with the calibrated registers — the host-side capture that
    ``camarray depth`` and ``camarray refocus`` read; made once for both."""
    from camarray.apps.common import ensure_calibration, sense  # noqa: PLC0415

    _shared_view(cfg, "a calibrated capture (depth, refocus)")
    d = os.path.join(payload["dir"], "calibrated")
    done = os.path.join(d, "calibrated.json")
    if os.path.exists(done):
        return d
    d = _fresh(payload, "calibrated")
    _link_render(payload, cfg, d)
    _reuse_calibration(payload, d)
    s = payload["sensor"]
    cal, _ = ensure_calibration(d, s["preset"], s["seed"], progress=False, base=cfg)
    capture = sense(d, cal, s["preset"], s["seed"], s["stream"], gop=s["gop"], bitrate_bps=s["bitrate_bps"])
    write_json(done, {"capture": os.path.relpath(capture, d)})  # last: a calibrated/ without it is redone
    return d


def _depth(payload: dict, cfg, _value) -> tuple[str, dict]:
    """``camarray depth`` on the calibrated capture into ``depth/``: the whole frame's scores per method."""
    from camarray.apps.depth.run import run_depth  # noqa: PLC0415

    calibrated = _calibrated(payload, cfg)
    scores = run_depth(calibrated, _fresh(payload, "depth"), progress=False)
    return "depth", {name: m["all"] for name, m in scores["methods"].items()}


def _refocus(payload: dict, cfg, depths) -> tuple[str, dict]:
    """A focal stack of the calibrated capture at ``depths`` (m; True: :data:`REFOCUS_STACK` about the object
    plane) into ``refocus/``, each picture scored where the truth's depth is in its focus and where not."""
    from camarray.apps.aperture.refocus import scored_focal_stack, stack_depths  # noqa: PLC0415
    from camarray.dataset.config import REFOCUS_STACK  # noqa: PLC0415

    if depths is True:
        near, far, n = REFOCUS_STACK
        depths = stack_depths(near * cfg.rig.object_distance_m, far * cfg.rig.object_distance_m, n)
    scores = scored_focal_stack(_calibrated(payload, cfg), _fresh(payload, "refocus"), depths)
    return "refocus", scores["methods"]


def _sap(payload: dict, cfg, _value) -> tuple[str, dict]:
    """``camarray sap`` into ``sap/`` (the sample's render reused): one camera, plain and matted synthetic
    apertures against the leaf-free truth. Needs the foliage scene."""
    from camarray.apps.aperture.foliage import run_foliage  # noqa: PLC0415

    if cfg.scene != "foliage":
        raise _NotHere(f"seeing through foliage needs the foliage scene, not {cfg.scene}")
    d = _fresh(payload, "sap")
    _link_render(payload, cfg, os.path.join(d, "capture"))
    _reuse_calibration(payload, os.path.join(d, "capture"))
    s = payload["sensor"]
    return "sap", run_foliage(d, cfg, preset=s["preset"], sensor_seed=s["seed"], progress=False)["methods"]


def _mosaic(payload: dict, cfg, _value) -> tuple[str, dict]:
    """``camarray mosaic`` into ``mosaic/``: uniform, metered and four-exposure mosaics against the wide truth.
    Needs the vista scene (through a splayed rig such as sig05-mosaic)."""
    from camarray.apps.mosaic.run import run_mosaic  # noqa: PLC0415

    if cfg.scene != "vista":
        raise _NotHere(f"the mosaic is scored on the vista (its wide truth), not {cfg.scene}")
    d = _fresh(payload, "mosaic")
    one = dataclasses.replace(cfg, duration_s=1.0 / cfg.timing.fps)  # what camarray mosaic renders
    _link_render(payload, one, os.path.join(d, "capture"))
    s = payload["sensor"]
    return "mosaic", run_mosaic(d, cfg, s["preset"], s["seed"], progress=False, compare=False)["methods"]


def _interpolate(payload: dict, cfg, views) -> tuple[str, dict]:
    """``camarray interpolate`` into ``interpolate/`` at ``views`` ([(x, y, t s)]; True: its random views),
    without videos: flow, blend and the two dissolves against the truth at each view, averaged. Needs a
    grid rig, a rigid subject (the ball or the blocks) and three frame periods."""
    from camarray.apps.viewinterp.run import check_interpolation, run_interpolation  # noqa: PLC0415
    from common.errors import ConfigError  # noqa: PLC0415

    _shared_view(cfg, "view interpolation")
    try:
        check_interpolation(cfg.scene, cfg, None)
    except ConfigError as exc:
        raise _NotHere(str(exc)) from None
    d = _fresh(payload, "interpolate")
    _reuse_calibration(payload, os.path.join(d, "calibration"))
    s = payload["sensor"]
    scores = run_interpolation(cfg.scene, d, cfg, None, video_frames=0, preset=s["preset"], sensor_seed=s["seed"],
                               progress=False, at=None if views is True else [tuple(v) for v in views])
    return "interpolate", scores["methods"]


_STAGES = {"highspeed": _highspeed, "depth": _depth, "refocus": _refocus, "sap": _sap, "mosaic": _mosaic,
           "interpolate": _interpolate}  #: [pipeline]'s stages (camarray.dataset.config.PIPELINE_KEYS)


def _peak_rss_bytes() -> int:
    import resource  # noqa: PLC0415

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB


def main(argv: list[str]) -> int:
    kind = argv[0] if argv else ""
    if kind not in ("part", "finish"):
        print("camarray.dataset.task: give part or finish, with the task's JSON on stdin", file=sys.stderr)
        return 2
    try:
        report = (part if kind == "part" else finish)(json.load(sys.stdin))
    except Exception as exc:  # noqa: BLE001 — the parent reports the task's last line
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
