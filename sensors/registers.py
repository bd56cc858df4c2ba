"""Camera registers: what the host sets on each board (CVPR04 §3.1, §3.4; SIG05 §3).

The paper's host configures every camera through registers — per-channel
analog gains and offsets (the values its colour calibration adjusts), the
exposure in 205 µs steps and the trigger phase. camarray's registers:

=================  ==================  =====================================
register           range               meaning
=================  ==================  =====================================
``gain[c]``        integer 0…63        analog gain 1 + code/16 (×1…×4.94)
``offset[c]``      integer 0…127       black level added before the ADC, DN
``exposure``       integer 1…162       exposure = steps · 205 µs (≤ 33.3 ms)
``phase_s``        |phase| < 1/30 s    trigger phase shift, seconds
=================  ==================  =====================================

``c`` runs over the CFA colours R, G, B (both greens share one register).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from common.errors import SensorError

__all__ = ["Registers", "GAIN_CODE_MAX", "OFFSET_MAX_DN", "EXPOSURE_STEP_S", "analog_gain"]

GAIN_CODE_MAX = 63  #: 6-bit gain register (assumed width)
OFFSET_MAX_DN = 127  #: 7-bit offset register (assumed width)
EXPOSURE_STEP_S = 205e-6  #: CVPR04 §3.1: "increments of 205µs"
EXPOSURE_MAX_STEPS = 162  #: 162 · 205 µs = 33.2 ms ≤ one frame at 30 fps
PHASE_MAX_S = 1 / 30  #: a phase beyond a frame period is meaningless at 30 fps
CHANNELS = ("R", "G", "B")


def analog_gain(code: int) -> float:
    """Analog gain factor of a gain register code."""
    return 1.0 + code / 16.0


@dataclass(frozen=True)
class Registers:
    """One camera's register file; validated on construction."""

    gain: tuple[int, int, int] = (8, 8, 8)
    offset: tuple[int, int, int] = (16, 16, 16)
    exposure: int = 3
    phase_s: float = 0.0

    def __post_init__(self) -> None:
        for name, values, top in (("gain", self.gain, GAIN_CODE_MAX), ("offset", self.offset, OFFSET_MAX_DN)):
            if len(values) != 3:
                raise SensorError(f"register {name} needs 3 values (R, G, B), got {len(values)}")
            for c, v in zip(CHANNELS, values, strict=True):
                if int(v) != v or not 0 <= v <= top:
                    raise SensorError(f"register {name}[{c}] = {v} is outside 0..{top}")
        if int(self.exposure) != self.exposure or not 1 <= self.exposure <= EXPOSURE_MAX_STEPS:
            raise SensorError(f"register exposure = {self.exposure} steps is outside 1..{EXPOSURE_MAX_STEPS} "
                              "(205 µs each)")
        if not abs(self.phase_s) < PHASE_MAX_S:  # (also refuses NaN)
            raise SensorError(f"register phase_s = {self.phase_s} is not within ±1/30 s")

    @property
    def exposure_s(self) -> float:
        return self.exposure * EXPOSURE_STEP_S

    @staticmethod
    def exposure_steps(exposure_s: float) -> int:
        """Register steps for an exposure in seconds; it must be a positive multiple of 205 µs."""
        steps = exposure_s / EXPOSURE_STEP_S
        if exposure_s <= 0 or abs(steps - round(steps)) > 1e-6:
            raise SensorError(f"exposure {exposure_s:g} s is not a positive multiple of 205 µs")
        return round(steps)

    def gains(self) -> tuple[float, float, float]:
        return tuple(analog_gain(g) for g in self.gain)

    def with_(self, **kw) -> Registers:
        return Registers(**{**asdict(self), **kw})

    def to_json(self) -> dict:
        d = asdict(self)
        d["gain"], d["offset"] = list(self.gain), list(self.offset)
        return d

    def updated(self, given: dict) -> Registers:
        """These registers with those in ``given`` written over them — the one reader of a registers JSON
        object (``--registers``, a calibration's overrides, a host manifest): ``gain`` and ``offset`` [R, G, B],
        ``exposure`` (205 µs steps) or ``exposure_s`` (s, a multiple of 205 µs), ``phase_s`` (s). Anything
        malformed is a :class:`SensorError` showing the expected form."""
        try:
            o = dict(given)
            if "exposure_s" in o:
                o["exposure"] = Registers.exposure_steps(float(o.pop("exposure_s")))
            return Registers(tuple(o.get("gain", self.gain)), tuple(o.get("offset", self.offset)),
                             o.get("exposure", self.exposure), float(o.get("phase_s", self.phase_s)))
        except SensorError:
            raise
        except (TypeError, ValueError):
            raise SensorError(f"registers {given!r} are malformed; give an object like "
                              '{"gain": [8, 8, 8], "offset": [16, 16, 16], "exposure": 3, "phase_s": 0.0}') from None
