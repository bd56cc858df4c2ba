"""camarray export: COLMAP (read back by pycolmap), nerfstudio (checked against the dataparser's schema and
projection convention) and the HCI light-field layout (its disparity convention checked on a plane off the
focus distance); PFM files; the host-side cameras against the rig's truth; bad inputs in one line."""

from __future__ import annotations

import configparser
import json
import shutil
import struct

import numpy as np
import pytest
from conftest import CAMARRAY_CLI, run_main

from common.errors import InputError
from common.pfm import read_pfm, write_pfm

pytestmark = pytest.mark.slow

# --- PFM -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(5, 7), (4, 6, 3)])
def test_pfm_round_trips_and_stores_rows_bottom_up_little_endian(tmp_path, shape, rng):
    image = rng.normal(size=shape).astype(np.float32)
    path = tmp_path / "x.pfm"
    write_pfm(str(path), image)
    raw = path.read_bytes()
    header = b"%s\n%d %d\n-1.0\n" % (b"PF" if len(shape) == 3 else b"Pf", shape[1], shape[0])
    assert raw.startswith(header)  # negative scale: little-endian
    first = struct.unpack("<f", raw[len(header):len(header) + 4])[0]
    assert first == image[-1].ravel()[0]  # the file begins with the image's bottom row
    back = read_pfm(str(path))
    assert back.dtype == np.float32 and np.array_equal(back, image)


def test_a_truncated_or_foreign_pfm_is_refused_by_name(tmp_path):
    path = tmp_path / "x.pfm"
    write_pfm(str(path), np.zeros((4, 4)))
    path.write_bytes(path.read_bytes()[:-8])
    with pytest.raises(InputError, match="needs 64 bytes"):
        read_pfm(str(path))
    path.write_bytes(b"P6\n4 4\n255\n" + bytes(48))
    with pytest.raises(InputError, match="not Pf or PF"):
        read_pfm(str(path))


# --- COLMAP and nerfstudio on the suite's small run (2×3 cameras, calibrated) --------------------------------


@pytest.fixture(scope="module")
def exports(small_run, module_tmp):
    """The small run exported host-side and as truth, to COLMAP and nerfstudio."""
    import subprocess

    base = module_tmp("exports")
    out = {}
    for fmt in ("colmap", "nerfstudio"):
        for truth in (False, True):
            d = base / f"{fmt}-{'truth' if truth else 'host'}"
            p = subprocess.run([*CAMARRAY_CLI, "export", str(small_run[0]), "--format", fmt, "--out", str(d),
                                *(["--truth"] if truth else [])], capture_output=True, text=True)
            assert p.returncode == 0, p.stderr[-2000:]
            assert "exported" in p.stdout and (d / "export.json").exists()
            out[fmt, truth] = d
    return out


def test_colmap_reads_back_the_cameras_and_poses_written(small_run, exports):
    import pycolmap  # a test dependency (pyproject.toml): installed by scripts/setup.sh

    from camarray.export.source import read_source

    for truth in (False, True):
        src = read_source(str(small_run[0]), truth)
        rec = pycolmap.Reconstruction(str(exports["colmap", truth]))
        assert sorted(rec.cameras) == sorted(rec.images) == [k + 1 for k in sorted(src.cameras)]
        for k, cam in src.cameras.items():
            c, image = rec.cameras[k + 1], rec.images[k + 1]
            assert c.model.name == "OPENCV" and (c.width, c.height) == src.resolution
            assert np.allclose(c.params, [cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2], cam.k1, 0, 0, 0],
                               rtol=0, atol=1e-9)
            pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
            assert np.allclose(pose.rotation.matrix(), cam.R, atol=1e-9)
            assert np.allclose(pose.translation, cam.t, atol=1e-9)
            assert (exports["colmap", truth] / image.name).exists()
        record = json.loads((exports["colmap", truth] / "export.json").read_text())
        assert record["cameras_from"].startswith("truth" if truth else "host") and record["seed"] == 0
        assert set(record["files"]) >= {"cameras.txt", "images.txt", "points3D.txt"}


def test_the_host_side_cameras_agree_with_the_truth_in_the_reference_frame(small_run):
    """The host knows its lens's nominal focal length, the calibrated homographies and the plane + parallax
    positions; the poses they give match the rig's (expressed in the reference camera's frame)."""
    from camarray.export.source import read_source

    host, truth = read_source(str(small_run[0])), read_source(str(small_run[0]), truth=True)
    ref = truth.cameras[truth.reference]
    for k, cam in host.cameras.items():
        t = truth.cameras[k]
        position = ref.R @ (t.center_m - ref.center_m)
        rotation = t.R @ ref.R.T
        angle = np.degrees(np.arccos(np.clip((np.trace(cam.R @ rotation.T) - 1) / 2, -1, 1)))
        assert np.linalg.norm(cam.center_m - position) < 1.5e-3, k  # measured ≤ 0.6 mm on a 4×4 rig
        assert angle < 1.0, (k, angle)  # measured ≤ 0.7°: the nominal principal point


def _nerfstudio_check(directory) -> dict:
    """transforms.json as nerfstudio's `nerfstudio-data` dataparser reads it (nerfstudio/data/dataparsers/
    nerfstudio_dataparser.py, docs.nerf.studio data conventions): a camera model it knows, per frame a
    file_path that exists and a 4×4 transform_matrix, intrinsics fl_x fl_y cx cy w h per frame or at the top,
    distortion k1 k2 p1 p2 for OPENCV, depth_file_path images that exist."""
    import cv2

    data = json.loads((directory / "transforms.json").read_text())
    assert data["camera_model"] in {"SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV",
                                    "OPENCV_FISHEYE", "EQUIRECTANGULAR"}
    assert data["frames"]
    for frame in data["frames"]:
        assert (directory / frame["file_path"]).exists()
        m = np.array(frame["transform_matrix"], float)
        assert m.shape == (4, 4) and np.allclose(m[3], [0, 0, 0, 1])
        assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-9)
        for key in ("fl_x", "fl_y", "cx", "cy", "w", "h"):
            assert key in frame or key in data, key
        for key in ("k1", "k2", "p1", "p2"):
            assert isinstance(frame.get(key, data.get(key, 0.0)), float)
        assert 0.0 <= frame["time"] <= 1.0
        if "depth_file_path" in frame:
            depth = cv2.imread(str(directory / frame["depth_file_path"]), cv2.IMREAD_UNCHANGED)
            assert depth.dtype == np.uint16 and depth.shape == (frame["h"], frame["w"])
    return data


def test_nerfstudio_transforms_follow_the_dataparser_and_project_as_the_rig_does(small_run, exports):
    from evaluation.truth import load_rig

    rig = load_rig(str(small_run[0] / "naive"))
    data = _nerfstudio_check(exports["nerfstudio", True])
    points = np.array([[0.1, -0.05, 3.0], [-0.2, 0.1, 2.5], [0.0, 0.0, 4.0]])
    for frame in data["frames"]:
        cam = rig.cameras[frame["camarray"]["camera"]]
        c2w = np.array(frame["transform_matrix"])
        local = (points - c2w[:3, 3]) @ c2w[:3, :3]  # OpenGL camera axes: x right, y up, looking down −z
        u = frame["fl_x"] * local[:, 0] / -local[:, 2] + frame["cx"]
        v = frame["fl_y"] * -local[:, 1] / -local[:, 2] + frame["cy"]
        assert np.allclose(np.stack([u, v], 1), cam.project(points), atol=1e-6)
        shutter = frame["camarray"]
        assert shutter["row_time_s"] > 0 and shutter["exposure_s"] > 0 and shutter["trigger_s"] >= 0
    reference = [f for f in data["frames"] if f["camarray"]["camera"] == rig.reference]
    assert [("depth_file_path" in f) for f in data["frames"]].count(True) == 1 and "depth_file_path" in reference[0]
    _nerfstudio_check(exports["nerfstudio", False])


# --- HCI: a plane off the focus distance through a 3×3 grid ----------------------------------------------

BOARD_M, FOCUS_M = 2.4, 3.0  #: the checkerboard's depth and the object plane's


@pytest.fixture(scope="module")
def hci(module_tmp):
    import subprocess

    base = module_tmp("hci")
    cap, out = base / "plane", base / "hci"
    for argv in (["render", "checkerboard", "--rig", "grid", "--grid", "3x3", "--resolution", "160x120",
                  "--trigger", "synchronous", "--duration", "0.0333", "--no-variation", "--spp", "4",
                  "--gt-spp", "2", "--set", f"distance_m={BOARD_M}", "--distance", str(FOCUS_M), "--quiet",
                  "--out", str(cap)],
                 ["capture", str(cap), "--quiet"],
                 ["export", str(cap), "--format", "hci", "--truth", "--out", str(out)]):
        p = subprocess.run([*CAMARRAY_CLI, *argv], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr[-2000:]
    return cap, out


def test_hci_disparity_is_the_benchmarks_and_the_views_move_by_it(hci):
    import cv2

    _, out = hci
    cfg = configparser.ConfigParser()
    cfg.read(out / "parameters.cfg")
    w = int(cfg["intrinsics"]["image_resolution_x_px"])
    f_px = float(cfg["intrinsics"]["focal_length_mm"]) * w / float(cfg["intrinsics"]["sensor_size_mm"])
    baseline_m = float(cfg["extrinsics"]["baseline_mm"]) / 1e3
    assert (cfg["extrinsics"]["num_cams_x"], cfg["extrinsics"]["num_cams_y"]) == ("3", "3")
    assert float(cfg["extrinsics"]["focus_distance_m"]) == FOCUS_M
    disp, depth = read_pfm(str(out / "gt_disp_lowres.pfm")), read_pfm(str(out / "gt_depth_lowres.pfm"))
    board = np.abs(depth - BOARD_M) < 0.01
    assert board.mean() > 0.2  # the plane fills the centre view's middle
    expected = baseline_m * f_px / BOARD_M - baseline_m * f_px / FOCUS_M  # the toolkit's depth2disp
    assert np.allclose(disp[board], expected, rtol=1e-5) and expected > 0.5  # nearer than focus: d > 0 (0.67 px)
    views = {i: cv2.imread(str(out / f"input_Cam{i:03d}.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
             for i in (1, 3, 4, 5, 7)}
    rows, cols = np.nonzero(board)
    crop = (slice(rows.min() + 8, rows.max() - 8), slice(cols.min() + 8, cols.max() - 8))
    for i, axis, step in ((5, 0, 1), (3, 0, -1), (7, 1, 1), (1, 1, -1)):  # right, left, below, above
        moved = _content_shift(views[4], views[i], crop, axis)
        assert abs(moved + step * expected) < 0.15, (i, moved, expected)  # one step along +axis: −d


def _content_shift(centre: np.ndarray, view: np.ndarray, crop, axis: int) -> float:
    """How far ``view``'s content lies from ``centre``'s along ``axis`` (0: x, 1: y), px: the shift s
    (0.05 px steps) for which ``centre`` moved by s best matches ``view`` over ``crop``."""
    import cv2

    def error(s: float) -> float:
        M = np.float32([[1, 0, s if axis == 0 else 0], [0, 1, s if axis == 1 else 0]])
        moved = cv2.warpAffine(centre, M, centre.shape[::-1], flags=cv2.INTER_CUBIC)
        return float(np.mean((moved[crop] - view[crop]) ** 2))

    shifts = np.arange(-2.0, 2.0001, 0.05)
    return float(shifts[int(np.argmin([error(s) for s in shifts]))])


# --- bad input ---------------------------------------------------------------------------------------------


def test_an_export_that_cannot_be_made_is_one_line(small_run, hci, tmp_path, capfd):
    cap, _ = hci
    cases = [
        ([str(small_run[0]), "--format", "hci"], "needs a full grid of cameras with odd rows and columns"),
        ([str(cap), "--format", "colmap"], "has no calibration.json: a host-side export needs the calibrated"),
        ([str(cap), "--format", "colmap", "--truth", "--frame", "3"], "the capture has no frame 3"),
        ([str(tmp_path / "nothing"), "--format", "colmap"], "is not a directory"),
    ]
    for argv, needle in cases:
        out = tmp_path / "out"
        p = run_main(["export", *argv, "--out", str(out)], capfd)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr
        assert not (out / "export.json").exists()
        shutil.rmtree(out, ignore_errors=True)
    p = run_main(["export", str(cap), "--format", "ply", "--out", str(tmp_path / "x")], capfd)
    assert p.returncode == 2 and "invalid choice: 'ply'" in p.stderr


def test_the_command_line_knows_every_export_format():
    from camarray.cli.export import FORMATS
    from camarray.export import FORMATS as EXPORTS

    assert FORMATS == EXPORTS
