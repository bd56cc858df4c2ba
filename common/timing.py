"""One camera's timing as a record: its exposure and its trigger phase, the two registers that decide *when* a
camera gathers light (CVPR04 §3.1–3.3; SIG05 §3.1: "the trigger phase register … shifts a camera's frames in
time"). It has one owner on each side of the truth firewall:

* the simulator resolves it once per camera from the rig file, the registers and the defaults
  (:meth:`simulator.config.TimingConfig.camera_timing`) and records it once in the render's manifest
  (``camera_timing``: a list, by camera index);
* the host reads what it commanded through :attr:`pipeline.streams.HostCapture.camera_timing`.

Nothing else derives a camera's exposure or phase again.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CameraTiming"]


@dataclass(frozen=True)
class CameraTiming:
    """A camera's exposure ``exposure_s`` (s, a multiple of 205 µs) and trigger phase ``phase_s`` (s, ≥ 0
    after the render's shift that keeps every trigger at or after t = 0; added to every commanded trigger)."""

    exposure_s: float
    phase_s: float = 0.0

    def to_json(self) -> dict:
        return {"exposure_s": self.exposure_s, "phase_s": self.phase_s}

    @classmethod
    def from_json(cls, data: dict) -> CameraTiming:
        return cls(float(data["exposure_s"]), float(data.get("phase_s", 0.0)))
