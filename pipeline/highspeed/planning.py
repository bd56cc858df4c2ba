"""Planning tools from the papers: alignment depth of field and the array's data budget.

Depth of field of homography alignment (CVPR04 §3.3): cameras a apart, aligned for the plane at s,
see an object at s' with a disparity error f·a·|1/s' − 1/s| at the image plane; allowing c pixels
(c·pitch metres) gives 1/s' = 1/s ± c·pitch/(f·a). With the lab's numbers (s = 3 m, a = 251 mm, f = 6 mm,
6.2 µm pixels, ±1 px) the limits are 2.963 m and 3.036 m (7.3 cm); with an adjacent firing order the
frame-to-frame baseline is one diagonal pitch (47 mm) and the depth of field ~40 cm.

Data budget (CVPR04 §3.1, SIG05 §3): 640×480 one-byte Bayer pixels at 30 fps are 9.2 MB/s per camera
(52 cameras: 457 MB/s, MiB as the paper counts), MPEG-2 at 4 Mb/s brings the array to 26 MB/s (18:1);
30 cameras per IEEE 1394 bus in practice (SIG05 §3) and one host PC per 26 cameras (CVPR04 §3.1).
"""

from __future__ import annotations

import math

__all__ = ["alignment_depth_of_field", "data_budget", "CAMERAS_PER_BUS", "CAMERAS_PER_HOST", "MIB"]

CAMERAS_PER_BUS = 30  #: SIG05 §3: "limits us to 30 cameras per bus"
CAMERAS_PER_HOST = 26  #: CVPR04 §3.1: "just one PC per 26 cameras"
MIB = 2**20  #: the paper's MB for the raw rate (9.216e6 B/s × 52 = 457 MiB/s)


def alignment_depth_of_field(distance_m: float, baseline_m: float, focal_length_m: float,
                             pixel_pitch_m: float, tolerance_px: float) -> dict:
    """Near and far limits (m) and depth of field (m) within ±``tolerance_px`` of alignment error."""
    for name, v in (("distance", distance_m), ("baseline", baseline_m), ("focal length", focal_length_m),
                    ("pixel pitch", pixel_pitch_m), ("tolerance", tolerance_px)):
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive number, got {v}")
    k = tolerance_px * pixel_pitch_m / (focal_length_m * baseline_m)  # 1/m
    near = 1.0 / (1.0 / distance_m + k)
    far = math.inf if k >= 1.0 / distance_m else 1.0 / (1.0 / distance_m - k)
    return {"near_m": near, "far_m": far, "depth_of_field_m": far - near}


def data_budget(cameras: int, fps: float, bitrate_bps: float = 4e6, width: int = 640, height: int = 480,
                bytes_per_pixel: float = 1.0) -> dict:
    """High-speed rate and data rates of an array of ``cameras`` running at ``fps``."""
    if cameras < 1 or fps <= 0 or bitrate_bps <= 0:
        raise ValueError("cameras, fps and bitrate must be positive")
    raw_per_camera = width * height * bytes_per_pixel * fps  # B/s
    compressed_per_camera = bitrate_bps / 8
    return {
        "high_speed_fps": cameras * fps,
        "raw_MB_per_s_per_camera": raw_per_camera / 1e6,
        "raw_MiB_per_s": cameras * raw_per_camera / MIB,
        "compressed_MB_per_s": cameras * compressed_per_camera / 1e6,
        "compression_ratio": raw_per_camera / compressed_per_camera,
        "ieee1394_buses": math.ceil(cameras / CAMERAS_PER_BUS),
        "host_pcs": math.ceil(cameras / CAMERAS_PER_HOST),
    }
