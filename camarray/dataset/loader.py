"""Reading a dataset made by ``camarray dataset``: :class:`ArrayDataset`, plain Python in the style of a
PyTorch ``Dataset`` (``len`` and indexing; no framework needed, wrap it in one if you like).

>>> from camarray.dataset.loader import ArrayDataset                                       # doctest: +SKIP
>>> ds = ArrayDataset("out/datasets/small")
>>> len(ds)                        # its complete samples
8
>>> s = ds[0]
>>> s["frames"][0].shape           # camera 0's frames as the host received them: (F, H, W, 3) uint8
(2, 48, 64, 3)
>>> s["timing"][0]["row_start_s"].shape   # when each row of each frame began its exposure, s: (F, H)
(2, 48)
>>> s["calibration"]["K"].shape    # every camera's true intrinsics (N, 3, 3), R (N, 3, 3), centre (N, 3) m
(4, 3, 3)
>>> s["truth"]["depth_m"].shape    # the reference view's ground truth: rgb, depth_m, ids, times_s
(3, 48, 64)

The frames are the host's (the sensor pass's output: Bayer, response, noise, MPEG-2 if the config asked for
it), their timing the host's (commanded triggers, the row time and exposure registers); ``calibration`` and
``truth`` come from the simulator's records and are what a method is scored against, never an input to it.
"""

from __future__ import annotations

import json
import os

import numpy as np

from camarray.dataset.build import DATASET_KIND
from common.errors import ConfigError

__all__ = ["ArrayDataset", "ArrayFrames", "batches"]


class ArrayDataset:
    """The complete samples of a ``camarray dataset`` directory.

    Parameters
    ----------
    root
        The dataset directory (holding ``dataset.json``).
    truth
        Also load each sample's ground truth (the reference view's frames, depth and object ids).
    """

    def __init__(self, root: str, truth: bool = True):
        path = os.path.join(root, "dataset.json")
        try:
            with open(path) as f:
                index = json.load(f)
        except (OSError, ValueError):
            raise ConfigError(f"{root} is not a camarray dataset (no readable dataset.json); make one with "
                              "camarray dataset CONFIG.toml") from None
        if not isinstance(index, dict) or index.get("kind") != DATASET_KIND:
            raise ConfigError(f"{path} is not a camarray dataset index (kind {DATASET_KIND!r})")
        self.root, self.index, self.truth = root, index, truth
        self.samples = [s for s in index["samples"] if self._complete(s)]
        self.incomplete = [s["id"] for s in index["samples"] if not self._complete(s)]

    def _complete(self, entry: dict) -> bool:
        try:
            with open(os.path.join(self.root, entry["path"], "sample.json")) as f:
                return bool(json.load(f).get("complete"))
        except (OSError, ValueError):
            return False

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> dict:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of a dataset of {len(self)}")
        entry = self.samples[i]
        directory = os.path.join(self.root, entry["path"])
        with open(os.path.join(directory, "sample.json")) as f:
            record = json.load(f)
        out = {"id": record["id"], "seed": record["seed"], "scene": record["scene"], "rig": record["rig"],
               "sensor": record["sensor_settings"], "variation": record["variation"], "config": record["config"],
               "path": directory}
        out["frames"], out["timing"] = _host_frames(os.path.join(directory, record["sensor_capture"]))
        capture = os.path.join(directory, record["capture"])
        out["calibration"] = _true_geometry(capture)
        if self.truth:
            out["truth"] = _truth(capture)
        return out

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    # --- lazily: one frame, one camera, one crop, without reading the rest ------------------------------

    def _record(self, i: int) -> tuple[str, dict]:
        directory = os.path.join(self.root, self.samples[i]["path"])
        with open(os.path.join(directory, "sample.json")) as f:
            return directory, json.load(f)

    def host_capture(self, i: int):
        """Sample ``i``'s host-side capture (:class:`pipeline.streams.HostCapture`: its manifest only)."""
        from pipeline.streams import load_host_capture  # noqa: PLC0415

        directory, record = self._record(i)
        return load_host_capture(os.path.join(directory, record["sensor_capture"]))

    def frame(self, i: int, camera: int, frame: int, crop: tuple[slice, slice] | None = None,
              capture=None) -> np.ndarray:
        """Camera ``camera``'s frame ``frame`` of sample ``i`` as the host received it, (H, W, 3) uint8 —
        ``crop`` (rows, columns) of it — reading only that frame's file (raw) or its camera's stream
        (MPEG-2); ``capture``: sample i's :meth:`host_capture`, when the caller holds it already."""
        from pipeline.streams import read_streamed_frame  # noqa: PLC0415

        rgb = read_streamed_frame(capture or self.host_capture(i), camera, frame)[1]
        return np.ascontiguousarray(rgb[crop] if crop is not None else rgb)

    def geometry(self, i: int) -> dict:
        """Sample ``i``'s true camera geometry: K (N, 3, 3), R (N, 3, 3), center_m (N, 3), reference."""
        directory, record = self._record(i)
        return _true_geometry(os.path.join(directory, record["capture"]))


class ArrayFrames:
    """Every camera frame of a dataset's complete samples, one item each — map-style, as PyTorch's
    ``DataLoader`` takes a dataset (``len`` and ``getitem`` returning NumPy; no torch imported here): item j is
    a dict of ``image`` (H, W, 3) uint8 (or its ``crop``), ``row_start_s`` (H,) when each row began its
    exposure, ``exposure_s``, ``trigger_s``, the camera's true ``K``, ``R``, ``center_m``, and ``sample``,
    ``camera``, ``frame``. Reading an item reads that frame only (:meth:`ArrayDataset.frame`)."""

    def __init__(self, root: str, crop: tuple[slice, slice] | None = None):
        self.dataset, self.crop = ArrayDataset(root, truth=False), crop
        self.items = [(i, int(e["camera"]), int(e["frame"])) for i in range(len(self.dataset))
                      for e in sorted(self.dataset.host_capture(i).manifest["frames"],
                                      key=lambda e: (e["camera"], e["frame"]))]
        self._geometry: dict[int, dict] = {}
        self._hosts: dict[int, object] = {}

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, j: int) -> dict:
        if not -len(self) <= j < len(self):
            raise IndexError(f"frame {j} of {len(self)}")
        i, camera, frame = self.items[j]
        if i not in self._geometry:  # (small: each sample's manifest and rig once)
            self._geometry[i], self._hosts[i] = self.dataset.geometry(i), self.dataset.host_capture(i)
        g, host = self._geometry[i], self._hosts[i]
        f = host.frame(camera, frame)
        image = self.dataset.frame(i, camera, frame, self.crop, host)
        rows = np.arange(self.crop[0].start or 0, (self.crop[0].start or 0) + image.shape[0]) if self.crop else \
            np.arange(image.shape[0])
        return {"image": image, "row_start_s": f.trigger_s + f.row_time_s * rows, "exposure_s": f.exposure_s,
                "trigger_s": f.trigger_s, "K": g["K"][camera], "R": g["R"][camera], "center_m": g["center_m"][camera],
                "sample": i, "camera": camera, "frame": frame}


def batches(dataset, batch_size: int):
    """Batches of a map-style dataset without a framework: each a dict of its items' values stacked (NumPy
    arrays and numbers; what PyTorch's default collate makes of them, as arrays)."""
    for start in range(0, len(dataset), batch_size):
        items = [dataset[j] for j in range(start, min(start + batch_size, len(dataset)))]
        yield {key: np.stack([np.asarray(item[key]) for item in items]) for key in items[0]}


def _host_frames(sensor_dir: str) -> tuple[dict[int, np.ndarray], dict[int, dict]]:
    """Per camera: its frames (F, H, W, 3) uint8 in frame order, and their timing (host registers)."""
    from pipeline.streams import read_streamed_frames  # noqa: PLC0415

    by_camera: dict[int, list] = {}
    for entry, rgb in read_streamed_frames(sensor_dir):
        by_camera.setdefault(entry["camera"], []).append((entry, rgb))
    frames, timing = {}, {}
    for cam, items in sorted(by_camera.items()):
        items.sort(key=lambda x: x[0]["frame"])
        frames[cam] = np.stack([rgb for _, rgb in items])
        trig = np.array([e["trigger_s"] for e, _ in items])
        row = np.array([e["row_time_s"] for e, _ in items])
        h = frames[cam].shape[1]
        timing[cam] = {"frame": np.array([e["frame"] for e, _ in items]), "trigger_s": trig, "row_time_s": row,
                       "exposure_s": np.array([e["exposure_s"] for e, _ in items]),
                       "row_start_s": trig[:, None] + row[:, None] * np.arange(h)[None, :]}
    return frames, timing


def _true_geometry(capture: str) -> dict:
    from evaluation.truth import load_rig  # noqa: PLC0415

    rig = load_rig(capture)
    return {"K": np.stack([c.K for c in rig.cameras]), "R": np.stack([c.R for c in rig.cameras]),
            "center_m": np.stack([c.center_m for c in rig.cameras]), "reference": rig.reference}


def _truth(capture: str) -> dict:
    from evaluation.truth import load_ground_truth  # noqa: PLC0415

    gt = load_ground_truth(capture)
    return {"rgb": gt.rgb, "depth_m": gt.depth_m, "ids": gt.ids, "times_s": gt.times_s,
            "object_ids": gt.manifest.get("object_ids", {})}


def describe(root: str) -> str:
    """A few lines per sample of what the loader gives (``python -m camarray.dataset.loader DATASET``)."""
    ds = ArrayDataset(root)
    lines = [f"{root}: {len(ds)} complete samples" + (f", incomplete: {', '.join(ds.incomplete)}" if ds.incomplete
                                                       else "")]
    for s in ds:
        cams = sorted(s["frames"])
        f0, t0, truth = s["frames"][cams[0]], s["timing"][cams[0]], s["truth"]
        lines.append(
            f"{s['id']} {s['scene']} × {s['rig']} {s['variation']} seed {s['seed']}: {len(cams)} cameras, frames "
            f"{f0.shape} {f0.dtype} per camera, row_start_s {t0['row_start_s'].shape} (row time "
            f"{t0['row_time_s'][0] * 1e6:.1f} µs, first trigger {t0['trigger_s'][0] * 1e3:.3f} ms), K "
            f"{s['calibration']['K'].shape}, truth rgb {truth['rgb'].shape} depth {truth['depth_m'].shape} "
            f"ids {sorted(truth['object_ids'].values())}")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(describe(sys.argv[1] if len(sys.argv) > 1 else "out/datasets/dataset"))
