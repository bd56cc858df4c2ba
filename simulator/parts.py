"""A capture rendered in parts, so that a killed render resumes where it stopped.

A part is a block of the capture — a range of cameras × a range of frame indices — rendered on its own by
:func:`simulator.capture.render_capture` (with ``only_cameras`` / ``only_frames``; the whole rig is still
planned, so every part's cameras, triggers and exposures are those of the whole take). Each part is keyed by
a content hash of its inputs (its config, whether it carries the reference's ground truth, the manifest
version), rendered into a temporary directory and renamed into place atomically, so a part directory either
is complete or does not exist. When every part is on disk, :func:`assemble` links their files into the
capture directory and writes its manifest with ``"complete": true`` — the capture's one claim of completeness
(Kubric's pattern: a sample counts only when its metadata says so).

Layout while it renders::

    OUT/manifest.json            "complete": false (so OUT is recognisably a capture being rendered)
    OUT/.parts/<key>/            a finished part: a complete capture of its cameras and frames
    OUT/.parts/<key>.partial-PID one being rendered (by process PID); ignored and replaced on resume

Each part's Monte Carlo noise depends on which pixels it renders together (the time slices' seeds are per
batch), so a capture rendered in parts differs in its noise from one rendered whole, but the same
config and the same part sizes give the same bytes however often it is killed and resumed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from dataclasses import dataclass

from common.errors import CaptureError, ConfigError
from common.jsonio import read_json, write_json
from common.outputs import file_sha256
from simulator.capture import MANIFEST_KIND, MANIFEST_VERSION, plan_capture, render_capture
from simulator.config import CaptureConfig, to_dict

__all__ = ["DEFAULT_PART_CAMERAS", "Part", "plan_parts", "part_dir", "part_is_done", "render_part", "assemble", "render_in_parts",
           "PARTS_DIR"]

PARTS_DIR = ".parts"


DEFAULT_PART_CAMERAS = 26  #: cameras per part of a camarray render (each part resumable on its own): half the
#: Stanford array. Smaller parts cost render time: 52 cameras at 320×240, two frame periods, took 35.5 s whole,
#: 36.8 s in parts of 26 and 53.6 s in parts of 8 (each part steps through every time slice of the take)


@dataclass(frozen=True)
class Part:
    """One block of a capture: its cameras, its frame indices, whether it renders the ground truth."""

    cameras: tuple[int, ...]
    frames: tuple[int, ...]
    ground_truth: bool

    def config(self, cfg: CaptureConfig) -> CaptureConfig:
        """``cfg`` restricted to this part."""
        return dataclasses.replace(cfg, only_cameras=self.cameras, only_frames=self.frames)

    def key(self, cfg: CaptureConfig) -> str:
        """A content hash of everything this part's files depend on."""
        inputs = {"config": to_dict(self.config(cfg)), "ground_truth": self.ground_truth,
                  "manifest_version": MANIFEST_VERSION}
        return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:20]

    def label(self) -> str:
        frames = f"frames {self.frames[0]}–{self.frames[-1]}" if self.frames else "all frames"
        return f"cameras {self.cameras[0]}–{self.cameras[-1]}, {frames}" + (" + truth" if self.ground_truth else "")


def _chunks(items: list[int], size: int) -> list[tuple[int, ...]]:
    size = size if size > 0 else max(1, len(items))
    return [tuple(items[i:i + size]) for i in range(0, len(items), size)]


def plan_parts(cfg: CaptureConfig, cameras_per_part: int, frames_per_part: int = 0) -> list[Part]:
    """The capture's parts: its cameras in blocks of ``cameras_per_part`` × its frame indices in blocks of
    ``frames_per_part`` (0: every frame in one block); the first part also renders the ground truth."""
    if cameras_per_part < 0 or frames_per_part < 0:
        raise ConfigError(f"parts of {cameras_per_part} cameras × {frames_per_part} frames: give positive "
                          "sizes (0: all in one part)")
    if cfg.only_cameras or cfg.only_frames:
        raise ConfigError("a capture rendered in parts sets only_cameras / only_frames itself; leave them out")
    plan = plan_capture(cfg)
    cameras = sorted({f.camera for f in plan.frames})
    frame_blocks = _chunks(sorted({f.frame for f in plan.frames}), frames_per_part)
    if frames_per_part == 0:
        frame_blocks = [()]  # every frame: the part's config stays free of a frame list
    parts = []
    for cams in _chunks(cameras, cameras_per_part):
        for frames in frame_blocks:
            has = [f for f in plan.frames if f.camera in cams and (not frames or f.frame in frames)]
            if has:
                parts.append(Part(cams, frames, ground_truth=not parts))
    return parts


def part_dir(out: str, cfg: CaptureConfig, part: Part) -> str:
    return os.path.join(out, PARTS_DIR, part.key(cfg))


def _files(manifest: dict) -> list[str]:
    """Every file a capture's manifest lists: camera frames, their truth, ground-truth frames."""
    return ([f["path"] for f in manifest["frames"]] + [f["truth_path"] for f in manifest["frames"] if "truth_path" in f]
            + [g["path"] for g in manifest["ground_truth"]] + ["rig.json"])


def part_is_done(path: str) -> bool:
    """Whether the part in ``path`` is whole: complete, and every file it lists there with the size and
    SHA-256 its manifest recorded (a file truncated or changed after the rename — a power cut, a bad disk —
    makes the part not done: it is rendered again, never assembled)."""
    try:
        with open(os.path.join(path, "manifest.json")) as f:
            m = json.load(f)
        if not m.get("complete") or not isinstance(m.get("checksums"), dict):
            return False
        return all(os.path.getsize(os.path.join(path, rel)) == size and file_sha256(os.path.join(path, rel)) == digest
                   for rel, (size, digest) in m["checksums"].items())
    except (OSError, ValueError, AttributeError, TypeError):
        return False


def render_part(cfg: CaptureConfig, out: str, part: Part, progress: bool = False) -> tuple[str, dict | None]:
    """Render ``part`` of ``cfg`` into ``out/.parts/<key>`` unless it is there; return (its path, its render
    stats, or None when it was already done)."""
    final = part_dir(out, cfg, part)
    if part_is_done(final):
        return final, None
    tmp = f"{final}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    manifest = render_capture(part.config(cfg), tmp, progress=progress, ground_truth=part.ground_truth)
    record = {k: v for k, v in manifest.items() if not k.startswith("_")}
    record["checksums"] = {rel: [os.path.getsize(os.path.join(tmp, rel)), file_sha256(os.path.join(tmp, rel))]
                           for rel in _files(record)}  # what part_is_done checks on every resume
    write_json(os.path.join(tmp, "manifest.json"), record)
    if os.path.exists(final):  # a part that is there but not whole (truncated, corrupted): replaced
        shutil.rmtree(final, ignore_errors=True)
    try:
        os.rename(tmp, final)  # atomic: the part exists whole or not at all
    except OSError:  # another process finished the same part first (same inputs, same bytes): keep its
        shutil.rmtree(tmp, ignore_errors=True)
        if not part_is_done(final):
            raise
    return final, manifest["_stats"]


def _link(src: str, dst: str) -> None:
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    if os.path.exists(dst):
        os.remove(dst)
    try:
        os.link(src, dst)
    except OSError:  # another file system, or no hard links: copy
        shutil.copyfile(src, dst)


def _merge_static_reuse(manifests: list[dict]) -> dict:
    """The parts' per-camera static-reuse lists (None for the cameras a part does not render), merged."""
    merged = dict(manifests[0]["static_reuse"])
    for key in ("static_fraction_per_camera", "static_spp_per_camera", "lighting_only_fraction_per_camera"):
        lists = [m["static_reuse"].get(key) for m in manifests if m["static_reuse"].get(key)]
        if lists:
            merged[key] = [next((v[k] for v in lists if v[k] is not None), None) for k in range(len(lists[0]))]
    return merged


def assemble(cfg: CaptureConfig, out: str, parts: list[Part], cameras_per_part: int, frames_per_part: int) -> dict:
    """Link every finished part's files into the capture ``out`` and write its complete manifest."""
    paths = [part_dir(out, cfg, p) for p in parts]
    missing = [p.label() for p, path in zip(parts, paths, strict=True) if not part_is_done(path)]
    if missing:
        raise CaptureError(f"capture {out}: {len(missing)} parts are not rendered yet (e.g. {missing[0]}); "
                           "render it again to finish them")
    manifests = [read_json(os.path.join(p, "manifest.json"), CaptureError, f"part {p} is unreadable; delete it")
                 for p in paths]
    for sub in ("cameras", "ground_truth"):
        shutil.rmtree(os.path.join(out, sub), ignore_errors=True)
    for path, m in zip(paths, manifests, strict=True):
        for rel in _files(m)[:-1]:  # (rig.json: once, below)
            _link(os.path.join(path, rel), os.path.join(out, rel))
    shutil.copyfile(os.path.join(paths[0], "rig.json"), os.path.join(out, "rig.json"))
    manifest = {k: v for k, v in manifests[0].items() if k != "checksums"}
    manifest["config"] = to_dict(cfg)
    manifest["frames"] = sorted((f for m in manifests for f in m["frames"]), key=lambda f: (f["trigger_s"], f["camera"]))
    manifest["static_reuse"] = _merge_static_reuse(manifests)
    lattices = sorted({m["time_lattice_s"] for m in manifests}, key=lambda x: (x is None, x))
    manifest["time_lattice_s"] = lattices[0] if len(lattices) == 1 else lattices
    manifest["parts"] = {"cameras_per_part": cameras_per_part, "frames_per_part": frames_per_part,
                         "keys": [os.path.basename(p) for p in paths]}
    manifest["complete"] = True
    write_json(os.path.join(out, "manifest.json"), manifest)
    return manifest


def _same_capture(out: str, cfg: CaptureConfig, cameras_per_part: int, frames_per_part: int) -> bool:
    try:
        with open(os.path.join(out, "manifest.json")) as f:
            m = json.load(f)
    except (OSError, ValueError):
        return False
    return (bool(m.get("complete")) and m.get("config") == json.loads(json.dumps(to_dict(cfg)))
            and (m.get("parts") or {}).get("cameras_per_part") == cameras_per_part
            and (m.get("parts") or {}).get("frames_per_part") == frames_per_part)


def start(out: str, cfg: CaptureConfig, parts: list[Part]) -> None:
    """Make ``out`` a capture in progress (refusing a directory that is something else); drop what is in its
    parts directory and is not one of ``parts``: other configs' parts, dead processes' partials."""
    manifest = os.path.join(out, "manifest.json")
    if os.path.exists(out):
        if not os.path.isdir(out):
            raise CaptureError(f"--out {out} exists and is a file; choose a new directory")
        if os.listdir(out):
            found = read_json(manifest, CaptureError, f"--out {out} exists and is not a camarray capture; choose a "
                              "new directory")
            if not isinstance(found, dict) or found.get("kind") != MANIFEST_KIND:
                raise CaptureError(f"--out {out} exists and is not a camarray capture; choose a new directory")
    os.makedirs(os.path.join(out, PARTS_DIR), exist_ok=True)
    write_json(manifest, {"kind": MANIFEST_KIND, "version": MANIFEST_VERSION, "complete": False, "seed": cfg.seed,
                          "config": to_dict(cfg), "frames": [], "ground_truth": []})
    keys = {p.key(cfg) for p in parts}
    for entry in os.listdir(os.path.join(out, PARTS_DIR)):
        if entry not in keys:
            shutil.rmtree(os.path.join(out, PARTS_DIR, entry), ignore_errors=True)


def render_in_parts(cfg: CaptureConfig, out: str, cameras_per_part: int, frames_per_part: int = 0,
                    progress: bool = True, log=print) -> dict:
    """Render ``cfg`` into ``out`` part by part, skipping the parts already there (a killed render resumes);
    return the capture's manifest with ``_stats`` (samples and wall time of the parts rendered now, and how
    many were resumed)."""
    parts = plan_parts(cfg, cameras_per_part, frames_per_part)
    if _same_capture(out, cfg, cameras_per_part, frames_per_part):
        manifest = read_json(os.path.join(out, "manifest.json"), CaptureError, f"{out}/manifest.json is unreadable")
        shutil.rmtree(os.path.join(out, PARTS_DIR), ignore_errors=True)  # killed after its manifest was written
        manifest["_stats"] = {"samples": 0, "wall_s": 0.0, "parts": len(parts), "parts_done_before": len(parts)}
        return manifest
    start(out, cfg, parts)
    samples, wall, before = 0, 0.0, 0
    for k, part in enumerate(parts):
        if part_is_done(part_dir(out, cfg, part)):
            before += 1
            continue
        log(f"part {k + 1}/{len(parts)}: {part.label()}")
        _, stats = render_part(cfg, out, part, progress)
        samples, wall = samples + stats["samples"], wall + stats["wall_s"]
    manifest = assemble(cfg, out, parts, cameras_per_part, frames_per_part)
    shutil.rmtree(os.path.join(out, PARTS_DIR), ignore_errors=True)
    manifest["_stats"] = {"samples": samples, "wall_s": wall, "parts": len(parts), "parts_done_before": before}
    return manifest
