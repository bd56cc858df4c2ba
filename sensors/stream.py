"""What a camera board streams to the host (SIG05 §3): MPEG-2 video, or raw Bayer frames.

The boards compress each camera's video with an MPEG-2 encoder at a set bit
rate (4 Mb/s in the paper: SIG05 §3, "≈ 17.5:1" for 640×480 at 30 fps), so the
array can stream for minutes; they also keep raw frames for sanity checks.
camarray's board: demosaic the 8-bit Bayer frame (bilinear, as a board's ASIC
would), convert to YUV 4:2:0 and encode with PyAV's ``mpeg2video``; the host
decodes back to 8-bit RGB. The compression ratio is the 8-bit raw Bayer size
over the encoded size.
"""

from __future__ import annotations

import io

import numpy as np

from sensors.cfa import demosaic

__all__ = ["encode_mpeg2", "decode_mpeg2", "board_rgb", "DEFAULT_BITRATE_BPS"]

DEFAULT_BITRATE_BPS = 4_000_000  #: SIG05 §3: 4 Mb/s MPEG-2 streams


def board_rgb(raw: np.ndarray, cfa: str) -> np.ndarray:
    """The board's colour image: bilinear demosaic of the raw mosaic, 8-bit."""
    return np.clip(np.round(demosaic(raw, cfa, "bilinear")), 0, 255).astype(np.uint8)


def encode_mpeg2(frames: list[np.ndarray], fps: float, bitrate_bps: int) -> bytes:
    """MPEG-2 elementary stream of 8-bit RGB frames (H, W, 3), in an MPEG-TS-free raw container."""
    import av  # noqa: PLC0415

    h, w = frames[0].shape[:2]
    buf = io.BytesIO()
    try:
        _encode_into(buf, frames, fps, bitrate_bps)
    except av.FFmpegError as exc:  # e.g. a constant rate far above what frames this small can carry
        from sensors.presets import SensorError  # noqa: PLC0415

        raise SensorError(f"MPEG-2 at {bitrate_bps / 1e6:g} Mb/s cannot be encoded for {w}x{h} frames ({exc}); "
                          "use a lower --bitrate, a larger --resolution or --stream raw") from None
    return buf.getvalue()


def _encode_into(buf, frames: list[np.ndarray], fps: float, bitrate_bps: int) -> None:
    import av  # noqa: PLC0415

    h, w = frames[0].shape[:2]
    with av.open(buf, mode="w", format="mpeg") as container:
        stream = container.add_stream("mpeg2video", rate=int(round(fps)))
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.bit_rate = int(bitrate_bps)
        stream.codec_context.thread_count = 1  # the same bytes on every machine, whatever its cores
        # constant bit rate with a small VBV buffer (1/8 s of data), like the boards' hardware encoders:
        # short clips then stay at the set rate instead of spending a whole second's budget at once
        rate = str(int(bitrate_bps))
        stream.codec_context.options = {"minrate": rate, "maxrate": rate, "bufsize": str(int(bitrate_bps) // 8)}
        for f in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def decode_mpeg2(data: bytes) -> list[np.ndarray]:
    """Decode a stream written by :func:`encode_mpeg2` back to 8-bit RGB frames."""
    import av  # noqa: PLC0415

    with av.open(io.BytesIO(data), mode="r", format="mpeg") as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
