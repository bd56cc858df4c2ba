"""One dataset task in its own process: ``python -m camarray.dataset.task part|finish`` with its JSON on stdin.

``part`` renders one part of a sample's capture (:func:`simulator.parts.render_part`); ``finish`` assembles
the sample's capture from its parts, runs the sensor pass, draws the preview and writes ``sample.json`` with
``"complete": true`` — last, atomically. Prints one JSON line (its report) on success; on failure one line on
stderr and exit status 1. ``CAMARRAY_TASK_THREADS`` sets Dr.Jit's thread count (one worker, one core).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time

from common.jsonio import write_json
from simulator.config import capture_config_from_dict

__all__ = ["main"]


def _threads(variant: str) -> None:
    from simulator.mitsuba_env import load_mitsuba  # noqa: PLC0415 — sets the environment before Dr.Jit loads

    load_mitsuba(variant)
    import cv2  # noqa: PLC0415
    import drjit as dr  # noqa: PLC0415

    threads = int(os.environ.get("CAMARRAY_TASK_THREADS", "1"))
    dr.set_thread_count(threads)
    cv2.setNumThreads(threads)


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
    scored = _score_highspeed(payload, cfg) if payload.get("highspeed") else {}
    if payload.get("depth"):
        depth = _score_depth(payload, cfg)
        scored = {**scored, "depth": "depth", "scores": {**scored.get("scores", {}), **depth}}
    write_json(os.path.join(payload["dir"], "sample.json"), {
        "kind": SAMPLE_KIND, "version": 1, "complete": True, "id": payload["sample"], "seed": payload["seed"],
        **payload["describe"], "config": payload["config"], "sensor_settings": s, "capture": "capture",
        "sensor_capture": sensor_dir, "preview": "preview.png", "cameras": len(first),
        "frames": len(manifest["frames"]), "ground_truth_frames": len(manifest["ground_truth"]), **scored})
    return {"sample": payload["sample"], "finish_s": time.perf_counter() - t0, "pid": os.getpid(),
            "peak_rss_bytes": _peak_rss_bytes()}


def _score_highspeed(payload: dict, cfg) -> dict:
    """The high-speed chain on this sample's scene and rig (``camarray run`` into ``run/``: calibrated,
    captured with calibrated registers, retimed, reconstructed from host data, scored); its scalar scores per
    method. A sample whose triggers are not staggered has no high-speed video: it says so instead."""
    from camarray.apps.highspeed.run import run_highspeed  # noqa: PLC0415

    if cfg.timing.trigger != "staggered":
        return {"scores_note": f"not scored: the high-speed chain needs staggered triggers, not {cfg.timing.trigger}"}
    s = payload["sensor"]
    run = os.path.join(payload["dir"], "run")
    shutil.rmtree(run, ignore_errors=True)  # a killed attempt's leftovers: start the run afresh
    scores = run_highspeed(cfg.scene, run, cfg, s["preset"], s["seed"], s["stream"], progress=False, gop=s["gop"])
    table = {name: {k: v for k, v in m.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
             for name, m in scores["methods"].items()}
    return {"run": "run", "scores": table}


def _score_depth(payload: dict, cfg) -> dict:
    """``camarray depth`` on this sample (into ``depth/``: its render linked there, the rig calibrated — or the
    high-speed run's calibration reused — a calibrated sensor pass, the plane sweep): the whole frame's
    scores of each method, as {"depth <method>": {metric: value}}."""
    from camarray.apps.common import ensure_calibration, sense  # noqa: PLC0415
    from camarray.apps.depth.run import run_depth  # noqa: PLC0415

    capture, d = os.path.join(payload["dir"], "capture"), os.path.join(payload["dir"], "depth")
    shutil.rmtree(d, ignore_errors=True)  # a killed attempt's leftovers: start afresh
    for root, _, names in os.walk(capture):  # the render, linked (no copy) beside its own calibration
        rel = os.path.relpath(root, capture)
        if rel.split(os.sep)[0].startswith("sensor-") or rel.split(os.sep)[0] == "truth":
            continue  # the uncalibrated sensor pass stays the sample's own
        os.makedirs(os.path.join(d, rel), exist_ok=True)
        for name in names:
            os.link(os.path.join(root, name), os.path.join(d, rel, name))
    run = os.path.join(payload["dir"], "run")
    if os.path.exists(os.path.join(run, "calibration.json")):  # the high-speed stage calibrated this rig already
        shutil.copy(os.path.join(run, "calibration.json"), d)
        shutil.copytree(os.path.join(run, "targets"), os.path.join(d, "targets"), copy_function=os.link)
    s = payload["sensor"]
    cal, _ = ensure_calibration(d, s["preset"], s["seed"], progress=False, base=cfg)
    sense(d, cal, s["preset"], s["seed"], s["stream"], gop=s["gop"], bitrate_bps=s["bitrate_bps"])
    scores = run_depth(d, os.path.join(d, "scores"), progress=False)
    return {f"depth {name}": m["all"] for name, m in scores["methods"].items()}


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
