"""What a camera board streams to the host (SIG05 §3): MPEG-2 video, or raw Bayer frames.

The boards compress each camera's video with an MPEG-2 encoder at a set bit
rate (4 Mb/s in the paper: SIG05 §3, "≈ 17.5:1" for 640×480 at 30 fps), so the
array can stream for minutes; they also keep raw frames for sanity checks.
camarray's board: demosaic the 8-bit Bayer frame (bilinear, as a board's ASIC
would), convert to YUV 4:2:0 and encode with PyAV's ``mpeg2video``; the host
decodes back to 8-bit RGB. Constant rate: each elementary stream carries the set
rate × the clip's duration (:func:`encode_mpeg2`); an I-frame every 12 frames, or
I-frames only (SIG05 §3.1: "we are free to alter the bit rate or even stream
I-frame only video"). The compression ratio is the 8-bit raw Bayer size over the
encoded size: the elementary stream's, or the whole .mpg file's, whose program
stream adds ≈ 1 % (:func:`stream_info` measures both).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from common.errors import SensorError
from sensors.cfa import demosaic

__all__ = ["encode_mpeg2", "decode_mpeg2", "board_rgb", "stream_info", "StreamInfo", "DEFAULT_BITRATE_BPS",
           "DEFAULT_GOP", "default_bitrate_bps", "BITRATE_DEFAULT_HELP"]

DEFAULT_BITRATE_BPS = 4_000_000  #: SIG05 §3: 4 Mb/s MPEG-2 streams, for 640×480 at 30 fps
PAPER_PIXEL_RATE_PX_S = 640 * 480 * 30  #: SIG05 §3: the pixel rate those 4 Mb/s carry (VGA at 30 fps), pixel/s
#: what ``--help`` says of the default rate (the one wording of :func:`default_bitrate_bps`)
BITRATE_DEFAULT_HELP = "4 Mb/s at 640x480 and 30 fps (SIG05 §3), scaled with the pixel rate"
DEFAULT_GOP = 12  #: frames per group of pictures (an I-frame, then P-frames); 1: I-frame only (SIG05 §3.1)
SEQUENCE_END_CODE = b"\x00\x00\x01\xb7"


def default_bitrate_bps(resolution: tuple[int, int], fps: float) -> int:
    """The boards' default MPEG-2 rate for frames of ``resolution`` at ``fps``: the paper's 4 Mb/s for VGA at
    30 fps, scaled with the pixel rate — the same bits per pixel (≈ 0.43, the paper's ≈ 17.5:1 on 8-bit
    Bayer), whatever the frame size. 320×240 at 30 fps: 1 Mb/s; 160×120: 250 kb/s."""
    w, h = (int(v) for v in resolution)
    return int(round(DEFAULT_BITRATE_BPS * w * h * float(fps) / PAPER_PIXEL_RATE_PX_S))


def board_rgb(raw: np.ndarray, cfa: str) -> np.ndarray:
    """The board's colour image: bilinear demosaic of the raw mosaic, 8-bit."""
    return np.clip(np.round(demosaic(raw, cfa, "bilinear")), 0, 255).astype(np.uint8)


def encode_mpeg2(frames: list[np.ndarray], fps: float, bitrate_bps: int, gop: int = DEFAULT_GOP) -> bytes:
    """Constant-rate MPEG-2 of 8-bit RGB frames (H, W, 3), in an MPEG program stream: the elementary
    stream holds ``bitrate_bps`` × the clip's duration (to the byte, whenever the content allows), one
    I-frame every ``gop`` frames (1: I-frame only). The same frames give the same bytes."""
    import av  # noqa: PLC0415

    h, w = frames[0].shape[:2]
    if not (isinstance(gop, int) and gop >= 1):
        raise SensorError(f"GOP {gop!r} must be a whole number of frames, at least 1 (1: I-frame only)")
    try:
        packets = _rate_held_packets(frames, fps, bitrate_bps, gop)
        return _mux(packets, w, h, fps, bitrate_bps, gop)
    except av.FFmpegError as exc:  # e.g. a constant rate far above what frames this small can carry

        raise SensorError(f"MPEG-2 at {bitrate_bps / 1e6:g} Mb/s cannot be encoded for {w}x{h} frames ({exc}); "
                          "use a lower --bitrate, a larger --resolution or --stream raw") from None


def _vbv_bits(bitrate_bps: int) -> int:
    """The VBV buffer: 1/8 s of data, like the boards' hardware encoders (short clips stay at the set rate
    instead of spending a whole second's budget at once)."""
    return int(bitrate_bps) // 8


def _rate_held_packets(frames, fps: float, bitrate_bps: int, gop: int) -> list[tuple[bytes, int, int, bool]]:
    """The encoded pictures (data, pts, dts, key frame) of a stream that holds the set rate.

    A constant-rate stream of N pictures carries ``initial VBV occupancy + N·R/fps − final occupancy``
    bits. FFmpeg's one-pass rate control starts the buffer ¾ full and steers it towards half, wherever
    it ends: on a clip of a few frames that alone is ≈ ±10 % of the whole (16.7:1 instead of 18.4:1 on
    the rendered fan at 4 Mb/s). So, as a hardware CBR encoder does: try initial occupancies (the
    stream's ``vbv_delay``) from ¾ of the buffer down to one frame's worth, keep the first whose stream
    fits in R × duration, and fill the rest with zero-byte stuffing (allowed before any start code, and
    what FFmpeg's own CBR stuffing writes) and a sequence end code. The last picture may take the
    stuffing without underflowing the VBV: the buffer ends at the chosen initial occupancy, ≥ one frame.
    """
    rate = int(round(fps))
    target = int(bitrate_bps) * len(frames) // (8 * rate)  # bytes of R × duration
    buffer_bits, frame_bits = _vbv_bits(bitrate_bps), -(-int(bitrate_bps) // rate)
    ladder = sorted({max(frame_bits, min(buffer_bits, buffer_bits * sixteenths // 16))
                     for sixteenths in range(12, 3, -1)}, reverse=True)
    best = None
    for occupancy in ladder:
        packets = _encode_packets(frames, rate, bitrate_bps, gop, occupancy)
        size = sum(len(p[0]) for p in packets)
        if best is None or size < best[0]:
            best = (size, packets)
        if size + len(SEQUENCE_END_CODE) <= target:
            break
    size, packets = best
    data, pts, dts, key = packets[-1]
    stuffing = bytes(max(0, target - size - len(SEQUENCE_END_CODE)))
    packets[-1] = (data + stuffing + SEQUENCE_END_CODE, pts, dts, key)
    return packets


def _encode_packets(frames, rate: int, bitrate_bps: int, gop: int, occupancy_bits: int):
    import av  # noqa: PLC0415

    h, w = frames[0].shape[:2]
    ctx = av.CodecContext.create("mpeg2video", "w")
    ctx.width, ctx.height, ctx.pix_fmt = w, h, "yuv420p"
    ctx.time_base, ctx.framerate = Fraction(1, rate), Fraction(rate, 1)
    ctx.bit_rate, ctx.gop_size, ctx.max_b_frames = int(bitrate_bps), gop, 0
    ctx.thread_count = 1  # the same bytes on every machine, whatever its cores
    r = str(int(bitrate_bps))
    ctx.options = {"minrate": r, "maxrate": r, "bufsize": str(_vbv_bits(bitrate_bps)),
                   "rc_init_occupancy": str(int(occupancy_bits))}
    out = []
    for i, f in enumerate([*frames, None]):
        frame = None
        if f is not None:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")
            frame.pts, frame.time_base = i, Fraction(1, rate)
        out += [(bytes(p), p.pts, p.dts, bool(p.is_keyframe)) for p in ctx.encode(frame)]
    return out


def _mux(packets, w: int, h: int, fps: float, bitrate_bps: int, gop: int) -> bytes:
    import av  # noqa: PLC0415

    buf = io.BytesIO()
    rate = int(round(fps))
    with av.open(buf, mode="w", format="mpeg") as container:
        stream = container.add_stream("mpeg2video", rate=rate)
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.bit_rate = int(bitrate_bps)
        stream.codec_context.thread_count, stream.codec_context.gop_size = 1, gop
        r = str(int(bitrate_bps))
        stream.codec_context.options = {"minrate": r, "maxrate": r, "bufsize": str(_vbv_bits(bitrate_bps))}
        for data, pts, dts, key in packets:
            p = av.Packet(data)
            p.pts, p.dts, p.time_base, p.is_keyframe, p.stream = pts, dts, Fraction(1, rate), key, stream
            container.mux(p)
    return buf.getvalue()


@dataclass(frozen=True)
class StreamInfo:
    """What one MPEG-2 stream holds: its elementary stream apart from the program stream around it."""

    frames: int
    es_bytes: int  #: the video elementary stream (sum of the demuxed packets' payloads)
    file_bytes: int  #: the whole .mpg file, with the program stream's pack and PES headers
    picture_types: str  #: e.g. ``IPPPPPPPPPPPI…``
    stuffing_bytes: int  #: zero bytes before start codes in the elementary stream: padding, no picture data

    def bitrate_bps(self, fps: float, which: str = "es") -> float:
        """Delivered bits per second over the clip's duration (``frames / fps``): ``es`` or ``file``."""
        size = self.es_bytes if which == "es" else self.file_bytes
        return 8.0 * size * fps / self.frames


def stream_info(data: bytes) -> StreamInfo:
    """Measure a stream written by :func:`encode_mpeg2`: elementary-stream and file sizes, picture types."""
    import av  # noqa: PLC0415
    from av.video.frame import PictureType  # noqa: PLC0415

    with av.open(io.BytesIO(data), mode="r", format="mpeg") as container:
        es = b"".join(bytes(p) for p in container.demux(video=0))
    with av.open(io.BytesIO(data), mode="r", format="mpeg") as container:
        types = "".join(PictureType(int(f.pict_type)).name for f in container.decode(video=0))
    stuffing = sum(len(m.group()) for m in re.finditer(rb"\x00+(?=\x00\x00\x01)", es))
    return StreamInfo(len(types), len(es), len(data), types, stuffing)


def decode_mpeg2(data: bytes) -> list[np.ndarray]:
    """Decode a stream written by :func:`encode_mpeg2` back to 8-bit RGB frames."""
    import av  # noqa: PLC0415

    with av.open(io.BytesIO(data), mode="r", format="mpeg") as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
