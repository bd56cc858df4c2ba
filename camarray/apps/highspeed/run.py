"""``camarray run SCENE``, ``reconstruct`` and ``evaluate``: the high-speed chain end to end (CVPR04 §3–4).

1. calibrate the rig (targets → homographies, registers, colour corrections) — reused when present;
2. capture the scene with evenly staggered triggers (``naive/``), cameras configured by the calibration;
3. retime: each camera's trigger phase register cancels its vertical alignment shift; capture again
   (``retimed/``); with ``--overlap K`` also two low-light captures (exposures of 1 and K frame times);
4. reconstruct (:func:`pipeline.highspeed.reconstruct.reconstruct_run`, host-side data only — also ``camarray
   reconstruct RUN --out DIR``): naive interleave, retimed interleave, retimed + sliced, and the low-light
   sequences; each method to ``frames/<method>/``: every frame as 8-bit PNG (``frame_NNNN.png``), all of
   them as float32 DN (``frames.npy``) and their instants (``times.json``) — the form a user's own method is
   read in (:mod:`evaluation.highspeed.methods`);
5. evaluate against the ground truth of step 2 (:mod:`evaluation.highspeed.scores`; also ``camarray evaluate RUN``,
   which scores a user's methods beside the built-in ones with ``--method NAME=DIR``, and
   :func:`score_method`, the same from Python): ``scores.json``, ``scores.md``, ``comparison.png`` and
   ``comparison.mp4`` (ground truth | naive | retimed | sliced), ``scores_per_frame.png``.

``run.json`` is the host's record of the run (sensor preset and seed, stream, retiming phases, where each
host-side capture is), so that steps 4–5 can be redone from the files alone — and step 4 with every truth
file deleted.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile

import numpy as np

from camarray.apps.common import (
    ensure_calibration,
    host_capture_dir,
    ideal_colour_map,
    logger,
    provenance,
    sense,
)
from camarray.apps.highspeed.report import (
    overlap_table_lines,
    plot_per_frame,
    write_burst,
    write_frame,
    write_pictures,
    write_table,
)
from common.errors import ConfigError
from common.jit import MIN_LLVM_MAJOR, kernels_available
from common.jsonio import read_json, read_json_object, write_json
from common.progress import progress_bar
from evaluation.highspeed.methods import (
    capture_span_s,
    check_method,
    check_method_name,
    check_near_truth,
    read_method_dir,
)
from evaluation.highspeed.overlap import LOW_LIGHT_PRESET, score_overlap
from evaluation.highspeed.scores import score_methods
from evaluation.truth import load_config, load_ground_truth, load_rig
from pipeline.calibration.file import Calibration, load_calibration
from pipeline.highspeed.deconvolve import peak_memory_bytes
from pipeline.highspeed.reconstruct import FrameStore, Reconstruction, Sequence, reconstruct_run
from pipeline.highspeed.volume import AlignedVolume, Coverage, retiming_phases
from pipeline.streams import load_host_capture
from sensors.presets import DEFAULT_SENSOR
from sensors.registers import EXPOSURE_STEP_S
from sensors.stream import DEFAULT_GOP
from simulator.capture import available_memory_bytes, render_capture
from simulator.config import CaptureConfig
from simulator.timing import rendered_row_time_s

__all__ = ["run_highspeed", "check_overlap", "low_light_configs", "read_run_record", "reconstruct", "evaluate_run",
           "score_method", "RUN_KIND", "RECONSTRUCTION_KIND"]

RUN_KIND = "camarray-run"
RECONSTRUCTION_KIND = "camarray-reconstruction"


COVERAGE_FILE = "coverage.npz"  #: beside each method's frames: its :class:`Coverage`, for a reused reconstruction
_log = logger("run")


def _capture(cfg: CaptureConfig, out: str, cal: Calibration, preset: str, seed: int, stream: str, phases=None,
             ground_truth: bool = True, progress: bool = True, gop: int = DEFAULT_GOP,
             bitrate_bps: int | None = None) -> str:
    """Render and pass through the sensors; return the host-side sensor directory."""
    render_capture(cfg, out, progress=progress, ground_truth=ground_truth)
    return sense(out, cal, preset, seed, stream, phases, gop, bitrate_bps, progress)


def _low_light_exposures(hz: float, k: int) -> dict:
    """Exposures of 1 and ``k`` high-speed frame times, in 205 µs steps."""
    return {f"k{frames}": max(1, round(frames / hz / EXPOSURE_STEP_S)) * EXPOSURE_STEP_S for frames in (1, k)}


def low_light_configs(retimed: CaptureConfig, overlap: int) -> dict[str, CaptureConfig]:
    """CVPR04 §6: under low light, captures with exposures of 1 and of ``overlap`` high-speed frame times,
    retimed — every camera at that exposure, whatever exposures a rig file gave them (by capture name,
    ``lowlight-k1`` and ``lowlight-kK``; none when ``overlap`` < 2)."""
    if overlap < 2:
        return {}
    hz = retimed.rig.camera_count * retimed.timing.fps
    return {f"lowlight-{name}": dataclasses.replace(retimed, timing=retimed.timing.with_exposure(exposure))
            for name, exposure in _low_light_exposures(hz, overlap).items()}


def check_overlap(base: CaptureConfig, overlap: int) -> None:
    """Refuse, before any work starts, an ``--overlap K`` whose low-light exposures cannot be set: K is 0
    (off) or at least 2, and K high-speed frame times (in 205 µs steps) must fit in one frame period; the
    triggers must be staggered (the chain interleaves them) and every camera exposed alike."""
    if base.timing.trigger != "staggered":
        raise ConfigError(f"--trigger {base.timing.trigger}: the high-speed chain interleaves evenly staggered "
                          "triggers; use --trigger staggered (the default)")
    exposures = {base.timing.camera_exposure_s(k) for k in range(base.rig.camera_count)}
    if len(exposures) > 1:  # the alignment times every row at trigger + row·rt + exposure/2, one exposure
        raise ConfigError(f"the rig's cameras have {len(exposures)} different exposures; the high-speed chain "
                          "aligns one exposure for all cameras: drop exposure_s from the rig file's cameras "
                          "and give --exposure")
    if overlap == 0:
        return
    if overlap < 2:
        raise ConfigError(f"--overlap {overlap} must be 0 (off) or at least 2 (exposures of 1 and K frame times)")
    n, period = base.rig.camera_count, 1.0 / base.timing.fps

    def fits(k: int) -> bool:
        return _low_light_exposures(n * base.timing.fps, k)[f"k{k}"] <= period + 1e-12

    if not fits(overlap):
        best = next((k for k in range(min(overlap, n + 1), 1, -1) if fits(k)), None)
        fix = f"use --overlap {best} or less" if best else "use more cameras"
        raise ConfigError(f"--overlap {overlap}: an exposure of {overlap} high-speed frame times is longer than "
                          f"the {period * 1e3:.1f} ms frame period with {n} cameras; {fix}")
    # and the reconstruction must fit in memory: known now, before any rendering (at most this many frames)
    frames = n * math.ceil(base.duration_s * base.timing.fps - 1e-9)
    hz = n * base.timing.fps
    _check_memory(frames, base.rig.resolution, hz, _low_light_exposures(hz, overlap)[f"k{overlap}"],
                  rendered_row_time_s(base.timing, base.rig.resolution[1]), "nothing has been rendered yet")


def run_highspeed(scene: str, out: str, base: CaptureConfig, preset: str = DEFAULT_SENSOR, sensor_seed: int = 0,
                  stream: str = "mpeg2", progress: bool = True, overlap: int = 0, gop: int = DEFAULT_GOP,
                  bitrate_bps: int | None = None) -> dict:
    """Run the chain for ``scene`` into ``out``; return the scores. MPEG-2 streams have an I-frame every
    ``gop`` frames (1: I-frame only), at ``bitrate_bps`` per camera (None: the default for the frame size)."""
    check_overlap(base, overlap)
    os.makedirs(out, exist_ok=True)
    cal, _ = ensure_calibration(out, preset, sensor_seed, progress, base, _log)
    cfg = dataclasses.replace(base, scene=scene)
    w, h = cfg.rig.resolution
    n = len(cal.registers)
    _log(f"capturing {scene} with evenly staggered triggers")
    captures = {"naive": _capture(cfg, os.path.join(out, "naive"), cal, preset, sensor_seed, stream,
                                  progress=progress, gop=gop, bitrate_bps=bitrate_bps)}
    shifts = retiming_phases(cal.homographies, (w, h), rendered_row_time_s(cfg.timing, h))
    lead = max(0.0, -min(shifts.values()))  # phases ≥ 0: every camera is retimed relative to the latest
    phases = {k: round(shifts.get(k, 0.0) + lead, 9) for k in range(n)}
    _log("capturing again with retimed triggers")
    retimed = dataclasses.replace(cfg.timing, phase_offsets_s=tuple(phases[k] for k in range(n)))
    captures["retimed"] = _capture(dataclasses.replace(cfg, timing=retimed), os.path.join(out, "retimed"), cal,
                                   preset, sensor_seed, stream, phases, ground_truth=False, progress=progress,
                                   gop=gop, bitrate_bps=bitrate_bps)
    for name, low in low_light_configs(dataclasses.replace(cfg, timing=retimed), overlap).items():
        exposure = low.timing.exposure_s
        _log(f"low light, exposure {exposure * 1e6:.0f} µs ({exposure * n * cfg.timing.fps:.2f} frame times)")
        captures[name] = _capture(low, os.path.join(out, name), cal, LOW_LIGHT_PRESET, sensor_seed, stream, phases,
                                  ground_truth=False, progress=progress, gop=gop, bitrate_bps=bitrate_bps)
    write_json(os.path.join(out, "run.json"), {
        "kind": RUN_KIND, "scene": scene, "sensor": preset, "sensor_seed": sensor_seed, "stream": stream,
        **({"gop": gop} if stream == "mpeg2" else {}), "overlap": overlap,
        "retiming_phases_s": {str(k): v for k, v in phases.items()},
        "captures": {name: os.path.relpath(d, out) for name, d in captures.items()}})
    return evaluate_run(out, log=_log, progress=progress)


def read_run_record(run_dir: str) -> dict:
    """``run_dir``'s ``run.json``, or a :class:`ConfigError` when ``run_dir`` is not a camarray run."""
    path = os.path.join(run_dir, "run.json")
    run = read_json(path, ConfigError, f"{run_dir} is not a camarray run (no readable run.json); make one with "
                    f"camarray run SCENE --out {run_dir}")
    if not isinstance(run, dict) or run.get("kind") != RUN_KIND:
        raise ConfigError(f"{path} is not a camarray run file")
    return run


def _load_run(run_dir: str) -> tuple[dict, Calibration, dict]:
    """The host's record of a run, its calibration and its host-side captures (nothing else is read)."""
    run = read_run_record(run_dir)
    if not os.path.exists(os.path.join(run_dir, "calibration.json")):
        raise ConfigError(f"{run_dir} has no calibration.json: the run cannot be aligned; run camarray run again")
    captures = {}
    for name, d in run["captures"].items():
        if not os.path.exists(os.path.join(run_dir, d, "manifest.json")):
            raise ConfigError(f"{run_dir}: the {name} capture ({d}) is missing; run camarray run again")
        captures[name] = load_host_capture(os.path.join(run_dir, d))
    return run, load_calibration(os.path.join(run_dir, "calibration.json")), captures


def check_reconstruction_fits(captures: dict) -> None:
    """Stop with one line, before minutes of work, when the deconvolution of the longest low-light capture
    (its aligned volume and working memory: every other method streams) would not fit in the memory
    available now."""
    lowlight = [c for name, c in captures.items() if name.startswith("lowlight-k")]
    if len(lowlight) < 2:
        return
    longest = max(lowlight, key=lambda c: c.exposure_s)
    _check_memory(longest.n_frames,
                  longest.resolution, longest.n_cameras * longest.fps, longest.exposure_s, longest.row_time_s,
                  "the captures are kept, so camarray evaluate on this run can finish it where there is more memory")


def _check_memory(long_frames: int, resolution: tuple[int, int], hz: float,
                  long_exposure_s: float, row_time_s: float, note: str) -> None:
    w, h = resolution
    need = (long_frames * w * h * (AlignedVolume.BYTES_PER_SAMPLE_PIXEL + 3)  # + its decoded 8-bit frames
            + peak_memory_bytes(long_frames, (w, h), hz, long_exposure_s, row_time_s))
    have = available_memory_bytes()
    if have is not None and need > have:
        raise ConfigError(f"reconstructing this run needs about {need / 1e9:.1f} GB of memory (the deconvolution of "
                          f"the overlapped exposures at {w}x{h}) and {have / 1e9:.1f} GB is available; free memory "
                          f"or run at a lower resolution (--resolution 320x240); {note}")


def _tidy_frames(out: str, recon: Reconstruction) -> None:
    """Remove what an earlier reconstruction into ``out`` left that this one did not write: PNGs past each
    method's last frame, and the float frames of the former layout (``frames/<method>.npy``), so that
    ``frames/<method>/`` holds one method, self-contained."""
    for name, seq in recon.sequences.items():
        old = os.path.join(out, "frames", f"{name}.npy")
        if os.path.exists(old):
            os.remove(old)
        i = len(seq.times_s)
        while os.path.exists(path := os.path.join(out, "frames", name, f"frame_{i:04d}.png")):
            os.remove(path)
            i += 1


def _reconstruct(run_dir: str, out: str, loaded: tuple[dict, Calibration, dict] | None = None,
                 pictures: bool = True, log=_log) -> tuple[dict, Calibration, Reconstruction]:
    run, cal, captures = loaded or _load_run(run_dir)
    check_reconstruction_fits(captures)
    kernel = kernels_available()  # the compiled kernel runs on Dr.Jit (common.jit chooses the back end)
    if not kernel:
        log(f"no libLLVM >= {MIN_LLVM_MAJOR} (apt-get install libllvm19): slicing with the slower NumPy reference "
             "(the same frames to within 1e-3 DN)")
    on_frame = (lambda name, i, frame: write_frame(out, name, i, frame)) if pictures else None
    store = FrameStore(os.path.join(out, "frames"), on_frame=on_frame)
    recon = reconstruct_run(captures, cal, log=log, store=store, kernel=kernel)
    _tidy_frames(out, recon)
    for name, gaps in recon.missing_frames.items():
        if gaps:
            log(f"{name}: {len(gaps)} frames missing (camera, frame): {gaps[:8]}")
    for name, cov in recon.coverage.items():  # what scoring needs besides the frames: a reusable reconstruction
        np.savez(os.path.join(out, "frames", name, COVERAGE_FILE), **dataclasses.asdict(cov))
    write_json(os.path.join(out, "reconstruction.json"), {
        "kind": RECONSTRUCTION_KIND, "run": os.path.abspath(run_dir), "sensor_seed": run["sensor_seed"],
        "inputs_sha256": _inputs_digest(run_dir, run), "exposures_s": recon.exposures_s,
        "coverage": {name: f"frames/{name}/{COVERAGE_FILE}" for name in recon.coverage},
        "methods": {name: {"frames": len(seq.times_s), "times_s": seq.times_s.tolist(),
                           "dir": f"frames/{name}", "files": f"frames/{name}/frame_NNNN.png",
                           "float_frames": os.path.relpath(store.path(name), out),
                           "times_file": os.path.relpath(store.times_path(name), out)}
                    for name, seq in recon.sequences.items()},
        "missing_frames": recon.missing_frames, "deconvolution": recon.deconvolution, "excluded_cameras": {str(k): v for k, v in cal.excluded.items()}})
    return run, cal, recon


def _inputs_digest(run_dir: str, run: dict) -> str:
    """SHA-256 of what a reconstruction is made from: the run record, the calibration and every host-side
    capture's manifest (its frames, registers and streams' sizes)."""
    digest = hashlib.sha256()
    for rel in ["run.json", "calibration.json", *(os.path.join(d, "manifest.json") for d in run["captures"].values())]:
        with open(os.path.join(run_dir, rel), "rb") as f:
            digest.update(rel.encode() + b"\0" + f.read())
    return digest.hexdigest()


def _stored_reconstruction(run_dir: str, run: dict) -> Reconstruction | None:
    """The reconstruction ``run_dir`` holds already (``reconstruction.json``, every method's frames, times and
    coverage), if it was made from the very inputs the run has now; else None."""
    record = read_json_object(os.path.join(run_dir, "reconstruction.json"))
    if not record or record.get("inputs_sha256") != _inputs_digest(run_dir, run) or "coverage" not in record:
        return None
    sequences, coverage = {}, {}
    try:
        for name, m in record["methods"].items():
            frames, times = (os.path.join(run_dir, m[key]) for key in ("float_frames", "times_file"))
            sequences[name] = Sequence(np.load(frames, mmap_mode="r"), np.array(read_json(times)["times_s"]))
        for name, rel in record["coverage"].items():
            with np.load(os.path.join(run_dir, rel)) as c:
                coverage[name] = Coverage(**{k: c[k] for k in c.files})
    except (OSError, ValueError, KeyError, TypeError):  # a file gone or unreadable: reconstruct again
        return None
    return Reconstruction(sequences, coverage, record["missing_frames"], record["exposures_s"], record["deconvolution"])


def reconstruct(run_dir: str, out: str) -> Reconstruction:
    """``camarray reconstruct RUN --out DIR``: the pipeline alone, on the run's host-side data."""
    return _reconstruct(run_dir, out, log=logger("reconstruct"))[2]


def _score(run_dir: str, run: dict, cal: Calibration, recon: Reconstruction,
           user: dict[str, Sequence], log=_log, known: dict | None = None,
           progress: bool = False) -> tuple[dict, dict, np.ndarray]:
    """The scores of every method (and of ``user``'s; ``known``: methods scored already on these inputs, taken
    as they are), the scored sequences and the ideal camera's truth."""
    log("scoring against the ground truth")
    truth_dir = os.path.join(run_dir, "naive")
    cfg, rig, gt = load_config(truth_dir), load_rig(truth_dir), load_ground_truth(truth_dir)
    calibration = read_json(os.path.join(run_dir, "calibration.json"), ConfigError,
                            f"{run_dir}/calibration.json is unreadable")
    colour_map = ideal_colour_map(run_dir, cal, calibration)
    scores, sequences, ideal = score_methods(
        recon, gt, colour_map, cal.homographies, rig, cfg, user, known,
        each=lambda methods: progress_bar("camarray scoring", "method", methods, enabled=progress))
    scores["inputs_sha256"] = _inputs_digest(run_dir, run)  # what was scored: builtin_scores reuses them
    scores["retiming_phases_s"] = run["retiming_phases_s"]
    scores["missing_frames"] = {name: recon.missing_frames[name] for name in ("naive", "retimed")}
    scores["excluded_cameras"] = {str(k): v for k, v in cal.excluded.items()}
    if run["overlap"] > 1:
        scores["overlapped"] = score_overlap(recon, gt, colour_map, cal.registers[cal.reference]["exposure"])
        scores["deconvolution"] = recon.deconvolution
    scores["seed"] = cfg.seed
    scores["sensor_seed"] = run["sensor_seed"]
    return scores, sequences, ideal


def _builtin_scores(run_dir: str, run: dict, recon: Reconstruction) -> dict | None:
    """The built-in methods' entries of the run's ``scores.json`` when they were scored on the very inputs the
    run has now (its :func:`_inputs_digest`) and every one of ``recon``'s methods is there; else None."""
    previous = read_json_object(os.path.join(run_dir, "scores.json")) or {}
    methods = previous.get("methods")
    if previous.get("inputs_sha256") != _inputs_digest(run_dir, run) or not isinstance(methods, dict) \
            or not set(recon.sequences) <= set(methods):
        return None
    return {name: methods[name] for name in recon.sequences}


def _check_names(names) -> None:
    taken: set[str] = set()
    for name in names:
        check_method_name(name, taken)
        taken.add(name)


def _user_methods(methods: dict[str, str], captures: dict, run_dir: str) -> tuple[dict, dict]:
    """Each user's method read from its directory and checked against the run (before any work): its
    :class:`Sequence` and where it came from. Frames mapped from a file under ``run_dir/frames`` (which the
    reconstruction rewrites) are read into memory first."""
    resolution, span = captures["naive"].resolution, capture_span_s(captures)
    truth_dir, frames_dir = os.path.join(run_dir, "naive"), os.path.join(run_dir, "frames")
    user, sources = {}, {}
    for name, directory in methods.items():
        label = f"--method {name}={directory}"
        frames, times, source = read_method_dir(directory, label)
        frames, times = check_method(frames, times, resolution, span, label, os.path.basename(source))
        check_near_truth(times, truth_dir, label)
        if isinstance(frames, np.memmap) and os.path.realpath(source).startswith(os.path.realpath(frames_dir) + os.sep):
            frames = np.array(frames)
        user[name] = Sequence(frames, times)
        sources[name] = {"dir": os.path.abspath(directory), "source": os.path.abspath(source)}
    return user, sources


def evaluate_run(out: str, methods: dict[str, str] | None = None, log=None, progress: bool = True) -> dict:
    """``camarray evaluate RUN [--method NAME=DIR ...]``: rebuild every reconstruction from the run's
    host-side files (with ``methods``: reuse the one the run holds when it was made from the same captures and
    calibration, :func:`_stored_reconstruction`, and the built-in methods' scores when they were scored on those
    inputs, :func:`_builtin_scores`), score it — and each of a user's ``methods`` ({name: directory in the
    :mod:`evaluation.highspeed.methods` format}) beside them — against the ground truth; write ``scores.json``,
    ``scores.md`` (both replaced only once everything is scored) and pictures. A user's method that cannot be
    scored is refused (:class:`ConfigError`) before anything is written — or, when none of its frames is near
    a ground-truth frame that is scored (known once the built-in methods are reconstructed), before the
    scores are."""
    methods, log = methods or {}, log or logger("evaluate")
    _check_names(methods)
    loaded = _load_run(out)
    user, sources = _user_methods(methods, loaded[2], out)
    stored = _stored_reconstruction(out, loaded[0]) if methods else None
    known = None
    if stored is not None:  # adding a user's method: the built-in ones are what the run's files already hold
        log("reusing the run's reconstruction (made from the same captures and calibration)")
        run, cal, recon = loaded[0], loaded[1], stored
        known = _builtin_scores(out, run, recon)
        if known is not None:
            log(f"reusing the built-in methods' scores ({', '.join(known)}: scored on the same inputs)")
    else:
        run, cal, recon = _reconstruct(out, out, loaded, log=log)
    scores, sequences, ideal = _score(out, run, cal, recon, user, log, known, progress)
    for name, where in sources.items():
        scores["methods"][name]["user_method"].update(where)
    burst = scores.get("burst_frames") or {}
    write_pictures(out, sequences, ideal, {i: f"{t * 1e3:.2f} ms" for i, t in
                                           zip(burst.get("sliced_frame", []), burst.get("ground_truth_time_s", []),
                                               strict=True)} or None)
    if burst.get("balloon_box_rows_cols_px"):
        write_burst(out, sequences, ideal, burst, scores["rupture"]["tack_row_col_px"])
    plot_per_frame(out, scores)
    extra = overlap_table_lines(scores["overlapped"], recon.deconvolution) if "overlapped" in scores else []
    write_table(out, scores, extra)
    scores["provenance"] = provenance(os.path.dirname(host_capture_dir(out, None)), out,
                                      ["scores.md", "comparison.png", "comparison.mp4", "scores_per_frame.png"]
                                      + (["burst.png"] if burst.get("balloon_box_rows_cols_px") else []),
                                      command="camarray run / evaluate", methods=sorted(scores["methods"]))
    write_json(os.path.join(out, "scores.json"), scores)
    return scores


def score_method(run_dir: str, frames, times_s, name: str = "mine") -> dict:
    """Score your own reconstruction of a run's high-speed video with the metrics of ``camarray evaluate``,
    beside the built-in methods; nothing is written into ``run_dir`` (the built-in methods are
    reconstructed, again, into a temporary directory, from the run's host-side files).

    Parameters
    ----------
    run_dir : str
        A directory written by ``camarray run``.
    frames : array_like, (T, H, W, 3) floating point
        Your frames in the reference camera's view at the run's resolution, DN on the calibrated cameras'
        scale (the built-in methods': 0–255; ``frames/<method>/frames.npy``); NaN where you have no estimate.
        Scored as float32.
    times_s : array_like, (T,)
        The instant each frame stands for, seconds on the capture's clock (from its start), increasing.
    name : str
        Your method's name: a plain identifier, not a built-in method's.

    Returns
    -------
    dict
        The ``scores.json`` content: ``scores["methods"][name]`` has every metric the built-in methods have
        (``scores["methods"]["naive"]`` …), scored on the ground-truth frames the naive interleave is scored
        against (:func:`evaluation.highspeed.methods.match_method`), with ``user_method`` (frames given) and timing
        errors ``None`` (not known for frames from outside).

    Raises :class:`simulator.config.ConfigError`, naming the problem, for a bad name, frames of the wrong shape
    or type, a count that does not match the instants, instants outside the capture.

    Example::

        import json, numpy as np
        from camarray.apps.highspeed.run import score_method

        frames = np.load("out/run-fan/frames/naive/frames.npy")  # or your own (T, H, W, 3) float DN
        with open("out/run-fan/frames/naive/times.json") as f:
            times_s = json.load(f)["times_s"]
        scores = score_method("out/run-fan", frames, times_s, name="mine")
        print(scores["methods"]["mine"]["psnr_center_db"], scores["methods"]["naive"]["psnr_center_db"])  # equal
    """
    _check_names([name])
    loaded = _load_run(run_dir)
    label = f"score_method(name={name!r})"
    frames, times = check_method(frames, times_s, loaded[2]["naive"].resolution, capture_span_s(loaded[2]), label)
    check_near_truth(times, os.path.join(run_dir, "naive"), label)
    with tempfile.TemporaryDirectory(prefix="camarray-score-") as tmp:
        run, cal, recon = _reconstruct(run_dir, tmp, loaded, pictures=False)
        scores = _score(run_dir, run, cal, recon, {name: Sequence(frames, times)})[0]
    scores["methods"][name]["user_method"]["source"] = "python"
    return scores
