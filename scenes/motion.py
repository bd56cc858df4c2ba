"""Motion files: how the shapes of a user scene move, written in TOML.

One table per shape, named by the shape's id in the scene file. Times are seconds from the capture's
start, lengths metres, in the world (rig) frame of :mod:`scenes.base`: x right, y down, z forward.
Angles follow the right-hand rule in that frame (a positive turn about +z takes +x toward +y:
clockwise as the cameras see it).

.. code-block:: toml

    [ball]                                  # constant rates
    velocity_m_per_s = [1.5, 0.0, 0.0]
    spin = { axis = [0, 1, 0], rev_per_s = 2.0 }   # centre_m: default the shape's bounding-box centre

    [box]                                   # rigid keyframes
    pivot_m = [0.0, 0.0, 3.0]               # rotations turn about it (default: the bounding-box centre)
    [[box.keyframe]]
    time_s = 0.0
    [[box.keyframe]]
    time_s = 0.02
    translate_m = [0.1, 0.0, 0.0]           # from where the scene file puts it
    euler_xyz_deg = [0.0, 30.0, 0.0]        # about x, then y, then z (fixed axes); or axis + angle_deg

    [cloth]                                 # vertex animation
    vertices = "cloth.npz"                  # relative to this file

Three kinds of motion, one per shape:

* **rigid keyframes** — at each ``time_s`` a translation and a rotation about ``pivot_m``: a point at rest
  position p is at R·(p − pivot) + pivot + T. Between keyframes T is interpolated linearly and R by
  spherical linear interpolation (constant angular speed, the shorter way round: a turn of 180° or more
  between two keyframes needs a keyframe between); before the first and after the last it holds.
* **constant rates** — ``velocity_m_per_s`` and/or a ``spin`` about a fixed ``axis`` through ``centre_m``
  at ``rev_per_s``: p(t) = R(2π·rev·t)·(p − c) + c + v·t.
* **vertex animation** — an ``.npz`` with ``times_s`` (K,) increasing and ``vertices`` (K, V, 3) world
  metres, every vertex of the shape in its loaded order, interpolated linearly and held outside.

Each gives a bound on the speed of any point (``max_speed_m_per_s``), which the renderer uses to slice
time and to bound the shape's sweep: keyframes max over segments of (|ΔT| + θ·r)/Δt with θ the segment's
turn and r the farthest vertex from the pivot; rates |v| + 2π·|rev|·(farthest vertex from the axis);
vertex animation the largest vertex step over its segment's time (all exact or upper bounds).

Malformed TOML, an unknown key, a missing or malformed value end in one :class:`MotionError` line naming
the file, and the place or the allowed keys.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from common.errors import ConfigError
from common.tables import number, read_toml, reject_unknown

from .geometry import rotation_about_axis

__all__ = ["MotionError", "BoundMotion", "Keyframes", "Rates", "VertexAnimation", "Motion", "load_motion",
           "parse_motion", "vertex_files", "SHAPE_KEYS", "KEYFRAME_KEYS", "SPIN_KEYS"]

SHAPE_KEYS = ("keyframe", "pivot_m", "velocity_m_per_s", "spin", "vertices")  #: a shape's table
KEYFRAME_KEYS = ("time_s", "translate_m", "euler_xyz_deg", "axis", "angle_deg")  #: one keyframe
SPIN_KEYS = ("axis", "rev_per_s", "centre_m")  #: a spin table
VERTEX_FILE_KEYS = ("times_s", "vertices")  #: the arrays of a vertex-animation .npz


class MotionError(ConfigError):
    """A motion file cannot be used; the message names the file, the place and the fix."""


@dataclass(frozen=True)
class BoundMotion:
    """A motion applied to one shape's rest vertices: what a :class:`scenes.base.SceneObject` takes.

    ``transform_at(t)`` (rigid: a 4×4 map from rest to world positions) or ``vertices_at(t)`` ((V, 3) world
    metres); ``max_speed_m_per_s`` bounds every point's speed, m/s."""

    transform_at: Callable[[float], np.ndarray] | None
    vertices_at: Callable[[float], np.ndarray] | None
    max_speed_m_per_s: float


def _centre(rest: np.ndarray) -> np.ndarray:
    """The bounding-box centre of (V, 3) rest vertices, m."""
    return (rest.min(0) + rest.max(0)) / 2


def _segment(times_s: np.ndarray, t: float) -> tuple[int, float]:
    """Keyframe segment k and its fraction s ∈ [0, 1] at ``t``, held before the first and after the last."""
    if len(times_s) == 1 or t <= times_s[0]:
        return 0, 0.0
    if t >= times_s[-1]:
        return len(times_s) - 2, 1.0
    k = int(np.searchsorted(times_s, t, side="right")) - 1
    return k, float((t - times_s[k]) / (times_s[k + 1] - times_s[k]))


# --- rotations as unit quaternions (w, x, y, z) -----------------------------------------------------------

def _quat_axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle_rad / 2)], math.sin(angle_rad / 2) * a])


def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, v1, w2, v2 = p[0], p[1:], q[0], q[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions with q0·q1 ≥ 0 (the shorter way)."""
    theta = math.acos(min(1.0, float(q0 @ q1)))
    if theta < 1e-9:
        return q0
    return (math.sin((1 - s) * theta) * q0 + math.sin(s * theta) * q1) / math.sin(theta)


def _rigid(rotation: np.ndarray, pivot: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """4×4 map p ↦ R·(p − pivot) + pivot + T."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = pivot + translation - rotation @ pivot
    return m


# --- the three kinds of motion ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Keyframes:
    """Rigid keyframes: ``times_s`` (K,) strictly increasing, ``translations_m`` (K, 3), ``rotations`` (K, 4)
    unit quaternions (w, x, y, z), each consecutive pair on the same hemisphere; ``pivot_m`` (3,) or None
    (the shape's bounding-box centre)."""

    times_s: np.ndarray
    translations_m: np.ndarray
    rotations: np.ndarray
    pivot_m: np.ndarray | None = None

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(3, 3) rotation and (3,) translation, m, at ``t`` [s]."""
        k, s = _segment(self.times_s, t)
        if len(self.times_s) == 1:
            return _quat_matrix(self.rotations[0]), self.translations_m[0].copy()
        q = _slerp(self.rotations[k], self.rotations[k + 1], s)
        return _quat_matrix(q), (1 - s) * self.translations_m[k] + s * self.translations_m[k + 1]

    def bind(self, rest: np.ndarray, name: str = "") -> BoundMotion:
        pivot = _centre(rest) if self.pivot_m is None else self.pivot_m
        reach = float(np.linalg.norm(rest - pivot, axis=1).max())
        speed = 0.0
        for k in range(len(self.times_s) - 1):
            dt = self.times_s[k + 1] - self.times_s[k]
            turn = 2 * math.acos(min(1.0, float(self.rotations[k] @ self.rotations[k + 1])))
            step = float(np.linalg.norm(self.translations_m[k + 1] - self.translations_m[k]))
            speed = max(speed, (step + turn * reach) / dt)

        def transform_at(t: float) -> np.ndarray:
            rotation, translation = self.pose(t)
            return _rigid(rotation, pivot, translation)

        return BoundMotion(transform_at, None, speed)


@dataclass(frozen=True)
class Rates:
    """Constant rates: ``velocity_m_per_s`` (3,); a spin about unit ``axis`` (3,) or None through
    ``centre_m`` (3,) or None (the bounding-box centre) at ``rev_per_s`` revolutions per second."""

    velocity_m_per_s: np.ndarray
    axis: np.ndarray | None = None
    rev_per_s: float = 0.0
    centre_m: np.ndarray | None = None

    def bind(self, rest: np.ndarray, name: str = "") -> BoundMotion:
        centre = _centre(rest) if self.centre_m is None else self.centre_m
        omega = 2 * math.pi * self.rev_per_s  # rad/s
        speed = float(np.linalg.norm(self.velocity_m_per_s))
        if self.axis is not None:
            arm = rest - centre
            radial = arm - np.outer(arm @ self.axis, self.axis)  # each vertex's offset from the axis
            speed += abs(omega) * float(np.linalg.norm(radial, axis=1).max())
        axis = self.axis

        def transform_at(t: float) -> np.ndarray:
            rotation = np.eye(3) if axis is None else rotation_about_axis(axis, omega * t)
            return _rigid(rotation, centre, self.velocity_m_per_s * t)

        return BoundMotion(transform_at, None, speed)


@dataclass(frozen=True)
class VertexAnimation:
    """Vertex animation: ``times_s`` (K,) strictly increasing, ``vertices_m`` (K, V, 3) world positions;
    ``where`` names its source for messages."""

    times_s: np.ndarray
    vertices_m: np.ndarray
    where: str = "vertices"

    def bind(self, rest: np.ndarray, name: str = "") -> BoundMotion:
        if self.vertices_m.shape[1] != len(rest):
            raise MotionError(f"{self.where}: {self.vertices_m.shape[1]} vertices per frame, but shape {name!r} "
                              f"has {len(rest)}; give every vertex, in the order Mitsuba loads them "
                              "(PLY: the file's order; simulator.user_scene.load_user_scene shows them)")
        frames, times = self.vertices_m, self.times_s
        speed = 0.0
        if len(times) > 1:  # piecewise linear: the largest vertex step over its segment's duration is exact
            steps = np.linalg.norm(np.diff(frames, axis=0), axis=2).max(axis=1)
            speed = float(np.max(steps / np.diff(times)))

        def vertices_at(t: float) -> np.ndarray:
            k, s = _segment(times, t)
            if len(times) == 1:
                return frames[0].copy()
            return (1 - s) * frames[k] + s * frames[k + 1]

        return BoundMotion(None, vertices_at, speed)


Motion = Keyframes | Rates | VertexAnimation


# --- parsing ----------------------------------------------------------------------------------------------

def load_motion(path: str) -> dict[str, Motion]:
    """The motions of a TOML motion file, by shape id (vertex files are read relative to it)."""
    data = read_toml(path, "motion file", "docs/examples/user_scene/motion.toml", MotionError)
    return parse_motion(data, os.path.dirname(os.path.abspath(path)), path)


def parse_motion(data: dict, base_dir: str = ".", source: str = "motion") -> dict[str, Motion]:
    """The motions of a parsed motion table (``{shape id: table}``), by shape id; ``base_dir`` resolves
    vertex files; ``source`` names it in messages."""
    out: dict[str, Motion] = {}
    for name, table in data.items():
        where = f"{source}: [{name}]"
        if not isinstance(table, dict):
            raise MotionError(f"{source}: {name!r} must be a table of a shape's motion ([{name}] with one of: "
                              f"{', '.join(SHAPE_KEYS)})")
        reject_unknown(table, SHAPE_KEYS, where, MotionError)
        kinds = [k for k, keys in (("keyframe", ("keyframe",)), ("rates", ("velocity_m_per_s", "spin")),
                                   ("vertices", ("vertices",))) if any(key in table for key in keys)]
        if len(kinds) != 1:
            given = "no motion" if not kinds else "both " + " and ".join(kinds)
            raise MotionError(f"{where} gives {given}; give one kind per shape: keyframe (with pivot_m), "
                              "velocity_m_per_s and/or spin, or vertices")
        if "pivot_m" in table and kinds[0] != "keyframe":
            raise MotionError(f"{where}: pivot_m applies to keyframes; a spin turns about its own centre_m")
        if kinds[0] == "keyframe":
            out[name] = _keyframes(table, name, where)
        elif kinds[0] == "rates":
            out[name] = _rates(table, where)
        else:
            out[name] = _vertex_animation(table["vertices"], base_dir, where)
    return out


def vertex_files(data: dict, base_dir: str = ".") -> list[str]:
    """The vertex-animation files a parsed motion table names, absolute (for content hashes)."""
    return [os.path.join(base_dir, t["vertices"]) for t in data.values()
            if isinstance(t, dict) and isinstance(t.get("vertices"), str)]


def _vector(value, what: str, where: str, nonzero: bool = False) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise MotionError(f"{where}: {what} must be a list of 3 numbers, e.g. [0, 0, 1], got {value!r}")
    v = np.array([number(x, what, where, MotionError) for x in value])
    if nonzero and not np.linalg.norm(v) > 0:
        raise MotionError(f"{where}: {what} must not be zero")
    return v


def _rotation(frame: dict, where: str) -> np.ndarray:
    """One keyframe's rotation as a unit quaternion: Euler angles about fixed x, y, z, or an axis and angle."""
    if "euler_xyz_deg" in frame and ("axis" in frame or "angle_deg" in frame):
        raise MotionError(f"{where}: give euler_xyz_deg or axis with angle_deg, not both")
    if "euler_xyz_deg" in frame:
        rx, ry, rz = np.radians(_vector(frame["euler_xyz_deg"], "euler_xyz_deg", where))
        q = _quat_axis_angle(np.array([1.0, 0, 0]), rx)
        q = _quat_mul(_quat_axis_angle(np.array([0, 1.0, 0]), ry), q)
        return _quat_mul(_quat_axis_angle(np.array([0, 0, 1.0]), rz), q)
    if ("axis" in frame) != ("angle_deg" in frame):
        raise MotionError(f"{where}: axis and angle_deg go together (e.g. axis = [0, 1, 0], angle_deg = 30)")
    if "axis" in frame:
        axis = _vector(frame["axis"], "axis", where, nonzero=True)
        return _quat_axis_angle(axis, math.radians(number(frame["angle_deg"], "angle_deg", where, MotionError)))
    return np.array([1.0, 0.0, 0.0, 0.0])


def _increasing(times: list[float], where: str) -> np.ndarray:
    t = np.asarray(times, float)
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise MotionError(f"{where}: times must increase strictly; {t[k + 1]:g} s follows {t[k]:g} s")
    return t


def _keyframes(table: dict, name: str, where: str) -> Keyframes:
    frames = table["keyframe"]
    if not isinstance(frames, list) or not frames or not all(isinstance(f, dict) for f in frames):
        raise MotionError(f"{where}: keyframe must be one or more tables ([[{name}.keyframe]] with time_s = …)")
    times, moves, turns = [], [], []
    for k, frame in enumerate(frames, start=1):
        at = f"{where} keyframe {k}"
        reject_unknown(frame, KEYFRAME_KEYS, at, MotionError)
        if "time_s" not in frame:
            raise MotionError(f"{at}: time_s is missing (seconds from the capture's start)")
        times.append(number(frame["time_s"], "time_s", at, MotionError))
        moves.append(_vector(frame.get("translate_m", [0, 0, 0]), "translate_m", at))
        q = _rotation(frame, at)
        if turns and q @ turns[-1] < 0:  # the same rotation, on the previous one's hemisphere
            q = -q
        turns.append(q)
    pivot = None if "pivot_m" not in table else _vector(table["pivot_m"], "pivot_m", where)
    return Keyframes(_increasing(times, where), np.array(moves), np.array(turns), pivot)


def _rates(table: dict, where: str) -> Rates:
    velocity = _vector(table.get("velocity_m_per_s", [0, 0, 0]), "velocity_m_per_s", where)
    if "spin" not in table:
        return Rates(velocity)
    spin, at = table["spin"], f"{where} spin"
    if not isinstance(spin, dict):
        raise MotionError(f"{at} must be a table, e.g. spin = {{ axis = [0, 1, 0], rev_per_s = 2 }}")
    reject_unknown(spin, SPIN_KEYS, at, MotionError)
    for key in ("axis", "rev_per_s"):
        if key not in spin:
            raise MotionError(f"{at}: {key} is missing (e.g. spin = {{ axis = [0, 1, 0], rev_per_s = 2 }})")
    axis = _vector(spin["axis"], "axis", at, nonzero=True)
    centre = None if "centre_m" not in spin else _vector(spin["centre_m"], "centre_m", at)
    return Rates(velocity, axis / np.linalg.norm(axis), number(spin["rev_per_s"], "rev_per_s", at, MotionError), centre)


def _vertex_animation(value, base_dir: str, where: str) -> VertexAnimation:
    if not isinstance(value, str):
        raise MotionError(f"{where}: vertices must be a file name, e.g. vertices = \"cloth.npz\"")
    at = f"{where} vertices {value}"
    try:
        npz = np.load(os.path.join(base_dir, value), allow_pickle=False)
    except OSError as exc:
        raise MotionError(f"{at}: cannot be read ({exc.strerror or exc}); give an .npz beside the motion "
                          "file with times_s (K,) and vertices (K, V, 3)") from None
    except ValueError as exc:
        raise MotionError(f"{at}: is not a readable .npz ({exc})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise MotionError(f"{at}: is one array, not an .npz of times_s (K,) and vertices (K, V, 3)")
    with npz:
        arrays = {k: np.asarray(npz[k], float) for k in VERTEX_FILE_KEYS if k in npz.files}
    missing = [k for k in VERTEX_FILE_KEYS if k not in arrays]
    if missing:
        raise MotionError(f"{at}: has no {missing[0]!r} array; it needs times_s (K,) and vertices (K, V, 3)")
    times, frames = arrays["times_s"], arrays["vertices"]
    if not (times.ndim == 1 and len(times) >= 1 and frames.ndim == 3 and frames.shape[0] == len(times)
            and frames.shape[2] == 3):
        raise MotionError(f"{at}: times_s must be (K,) and vertices (K, V, 3); got {times.shape} and "
                          f"{frames.shape}")
    if not (np.isfinite(times).all() and np.isfinite(frames).all()):
        raise MotionError(f"{at}: holds a value that is not finite")
    return VertexAnimation(_increasing(times, at), frames, at)
