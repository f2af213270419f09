"""Video files through FFmpeg's libraries (PyAV): what a file holds, its frames decoded one at
a time as pixel planes, frames encoded, and the audio packets copied as they are.

``probe`` reads the container's header only and refuses, with an ``InputError`` code, what is
not a video this service can read: ``unsupported_format`` (415: not a video container, a still
image, no decoder), ``corrupt_video`` (422: unreadable or cut off), ``no_video`` (422: no
video stream), ``empty_video`` (422: no frame), ``video_too_large`` (413: frames wider or
taller than the limits) and ``video_too_long`` (413: longer than the limits, or more frames
than they allow). Decoding raises ``corrupt_video`` where FFmpeg finds the data broken, and
where a frame's size differs from the stream's.

A decoded frame is handed over as its planes (``planes``): NumPy views of each plane, uint8
or uint16, (h, w) or (h, w, c) for planes of interleaved components (NV12's chroma); a
frame is made again from such planes with the input's format, timing and colour
(``frame_from_planes``). The output keeps the input's size, frame rate (every frame's
timestamp) and pixel format (where the encoder cannot write it, the nearest one it can, said
in ``VideoWriter.notes``), encoded with H.264 (libx264) or H.265 (libx265) at a constant rate
factor. Audio streams are muxed packet for packet, never decoded. Data and subtitle streams
are dropped, and ``VideoInfo.dropped`` says so. The container's metadata is copied, without
its location unless asked.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from service.errors import InputError

# FFmpeg demuxer names read as videos
CONTAINERS = {
    "mov,mp4,m4a,3gp,3g2,mj2": "mp4",
    "matroska,webm": "matroska",
    "mpegts": "mpegts",
    "avi": "avi",
}
ENCODERS = {"h264": "libx264", "h265": "libx265"}
DEFAULT_CRF = {"h264": 18, "h265": 20}  # visually lossless for most content at 8 bits
PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow")
DEFAULT_PRESET = "veryfast"
AUDIO_RATE = 48000  # the sample rate of the audio ``encode_frames`` writes
LOCATION_KEYS = ("location", "location-eng", "com.apple.quicktime.location.iso6709")


@dataclass(frozen=True)
class VideoLimits:
    """The largest video read: frame width and height (pixels), duration (seconds) and
    number of frames."""

    max_width: int = 7680
    max_height: int = 3840
    max_seconds: float = 1800.0
    max_frames: int = 108_000


@dataclass(frozen=True)
class AudioInfo:
    """An audio stream: its index in the file, codec, sample rate and channels."""

    index: int
    codec: str
    sample_rate: int
    channels: int


@dataclass(frozen=True)
class VideoInfo:
    """What a file's header says: ``container`` (``mp4``, ``matroska``, ``mpegts``, ``avi``),
    the video stream's ``codec``, ``width``, ``height``, ``pixel_format``, ``frame_rate``
    (frames per second, the stream's average), ``frames`` (declared, or estimated from the
    duration), ``duration_s``, the ``audio`` streams, and the streams ``dropped``."""

    container: str
    codec: str
    width: int
    height: int
    pixel_format: str
    frame_rate: Fraction
    frames: int
    duration_s: float
    audio: tuple[AudioInfo, ...] = ()
    dropped: tuple[str, ...] = ()
    index: int = 0


def _open(path: str | Path) -> av.container.InputContainer:
    try:
        return av.open(str(path), metadata_errors="ignore")
    except (av.error.InvalidDataError, av.error.EOFError) as exc:
        raise InputError("corrupt_video", f"the file cannot be read as a video: {exc}") from exc
    except av.FFmpegError as exc:
        raise InputError("unsupported_format", f"not a video FFmpeg can read: {exc}") from exc


def probe(path: str | Path, limits: VideoLimits) -> VideoInfo:
    """The header of the video at ``path``, checked against ``limits`` (module docstring for
    the codes raised)."""
    with _open(path) as container:
        return _describe(container, limits)


def _describe(container: av.container.InputContainer, limits: VideoLimits) -> VideoInfo:
    name = container.format.name
    if name not in CONTAINERS:
        still = name.endswith("_pipe") or name in ("image2", "gif", "apng", "webp")
        what = "a still image" if still else f"a {name} file"
        raise InputError(
            "unsupported_format", f"{what}: send an MP4, MOV, MKV, WebM, MPEG-TS or AVI video"
        )
    if not container.streams.video:
        raise InputError("no_video", "the file has no video stream")
    stream = container.streams.video[0]
    context = stream.codec_context
    if context is None or not context.name:
        raise InputError("unsupported_format", "no decoder for the video stream's codec")
    counted = CONTAINERS[name] == "mp4"  # MP4 lists its samples; others may not say
    if not stream.frames and (counted or not _duration_s(container, stream)):
        raise InputError("empty_video", "the video stream has no frames")
    width, height = int(context.width), int(context.height)
    if width <= 0 or height <= 0 or context.format is None:
        raise InputError("corrupt_video", f"the video stream declares {width}x{height} frames")
    if width > limits.max_width or height > limits.max_height:
        raise InputError(
            "video_too_large",
            f"frames of {width}x{height} are over the limit of "
            f"{limits.max_width}x{limits.max_height}",
        )
    rate = stream.average_rate or stream.guessed_rate or stream.base_rate
    if not rate or rate <= 0:
        raise InputError("corrupt_video", "the video stream has no frame rate")
    duration = _duration_s(container, stream)
    frames = int(stream.frames) if stream.frames else round(duration * float(rate))
    if duration > limits.max_seconds or frames > limits.max_frames:
        raise InputError(
            "video_too_long",
            f"{duration:.1f} s and {frames} frames; the limits are {limits.max_seconds:g} s "
            f"and {limits.max_frames} frames",
        )
    audio = tuple(
        AudioInfo(s.index, s.codec_context.name, int(s.sample_rate or 0), _channels(s))
        for s in container.streams.audio
    )
    dropped = tuple(
        f"stream {s.index} ({s.type}{', ' + s.codec_context.name if s.codec_context else ''})"
        for s in container.streams
        if s.type not in ("video", "audio") or (s.type == "video" and s.index != stream.index)
    )
    return VideoInfo(
        CONTAINERS[name],
        context.name,
        width,
        height,
        context.format.name,
        Fraction(rate),
        max(frames, 0),
        duration,
        audio,
        dropped,
        stream.index,
    )


def _duration_s(container: av.container.InputContainer, stream: av.VideoStream) -> float:
    if stream.duration and stream.time_base:
        return float(stream.duration * stream.time_base)
    if container.duration:
        return container.duration / av.time_base
    return 0.0


def _channels(stream: av.AudioStream) -> int:
    layout = getattr(stream.codec_context, "layout", None)
    return int(getattr(layout, "nb_channels", 0) or 0)


class VideoReader:
    """An open video: its frames decoded in order (``frames``), or its frames and its audio
    packets in file order (``frames_and_audio``). ``threads``: FFmpeg's decoding threads
    (0: FFmpeg's choice). Use as a context manager."""

    def __init__(self, path: str | Path, limits: VideoLimits, threads: int = 0) -> None:
        self.container = _open(path)
        try:
            self.info = _describe(self.container, limits)
        except InputError:
            self.container.close()
            raise
        self.limits = limits
        self.stream = self.container.streams.video[0]
        self.stream.thread_type = "AUTO"
        self.stream.codec_context.thread_count = threads
        self.audio = list(self.container.streams.audio)

    def __enter__(self) -> VideoReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.container.close()

    def frames(self) -> Iterator[av.VideoFrame]:
        """Every decoded frame, in presentation order."""
        for kind, item in self.frames_and_audio(audio=False):
            if kind == "video":
                yield item

    def frames_and_audio(self, audio: bool = True) -> Iterator[tuple[str, object]]:
        """(``video``, frame) and, with ``audio``, (``audio``, packet) in the file's order;
        the decoder's last frames after the end of the file."""
        streams = [self.stream, *(self.audio if audio else [])]
        count = 0
        try:
            for packet in self.container.demux(*streams):
                if packet.stream.type == "audio":
                    if packet.size:
                        yield "audio", packet
                    continue
                for frame in self.stream.decode(packet):
                    count += 1
                    self._check(frame, count)
                    yield "video", frame
        except av.FFmpegError as exc:
            raise InputError(
                "corrupt_video", f"the video cannot be decoded after frame {count}: {exc}"
            ) from exc
        declared = int(self.stream.frames or 0)
        if count < declared - max(2, declared // 50):  # an edit list may hide a few
            raise InputError(
                "corrupt_video",
                f"the video ends after {count} of the {declared} frames its header lists "
                "(cut off?)",
            )

    def _check(self, frame: av.VideoFrame, count: int) -> None:
        if (frame.width, frame.height) != (self.info.width, self.info.height):
            raise InputError(
                "corrupt_video",
                f"frame {count} is {frame.width}x{frame.height}, the stream "
                f"{self.info.width}x{self.info.height}",
            )
        if count > self.limits.max_frames:
            raise InputError(
                "video_too_long", f"more than the limit of {self.limits.max_frames} frames"
            )


def _plane_layout(format_name: str) -> list[tuple[int, int]]:
    """(channels, bytes per sample) of each plane of a pixel format whose planes are each a
    grid of equal pixels (planar YUV and RGB, NV12-like); ``ValueError`` for others (packed
    4:2:2, bitstreams, palettes, big-endian samples)."""
    fmt = av.VideoFormat(format_name, 64, 32)  # a size, for the components' subsampling
    if fmt.is_bit_stream or fmt.has_palette or fmt.is_big_endian or fmt.is_bayer:
        raise ValueError(f"pixel format {format_name} is not held as planes")
    planes: dict[int, list[tuple[int, int, int]]] = {}
    for component in fmt.components:
        planes.setdefault(component.plane, []).append(
            (component.bits, component.width, component.height)
        )
    layout = []
    for index in range(len(planes)):
        components = planes.get(index)
        if components is None or len(set(components)) != 1 or components[0][0] > 16:
            raise ValueError(f"pixel format {format_name} is not held as planes")
        layout.append((len(components), 1 if components[0][0] <= 8 else 2))
    return layout


def planar(format_name: str) -> bool:
    """Whether frames of this pixel format can be handed over as planes (``planes``)."""
    try:
        _plane_layout(format_name)
    except ValueError:
        return False
    return True


def planes(frame: av.VideoFrame) -> list[np.ndarray]:
    """Views of a frame's planes: (h, w) or (h, w, c), uint8 or uint16 (little-endian)."""
    out = []
    for plane, (channels, size) in zip(frame.planes, _plane_layout(frame.format.name), strict=True):
        rows = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)
        used = rows[:, : plane.width * channels * size]
        values = used.view(np.uint16) if size == 2 else used
        out.append(values.reshape(plane.height, plane.width, channels) if channels > 1 else values)
    return out


def frame_from_planes(
    values: list[np.ndarray], like: av.VideoFrame, format_name: str
) -> av.VideoFrame:
    """A frame of ``format_name`` holding ``values`` (as ``planes`` gives them), with the
    timing and colour of ``like``."""
    frame = av.VideoFrame(like.width, like.height, format_name)
    for plane, value in zip(frame.planes, values, strict=True):
        rows = np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)
        data = np.ascontiguousarray(value).view(np.uint8).reshape(plane.height, -1)
        rows[:, : data.shape[1]] = data
    frame.pts = like.pts
    if like.time_base is not None:
        frame.time_base = like.time_base
    for name in ("color_range", "colorspace", "color_primaries", "color_trc"):
        setattr(frame, name, getattr(like, name))
    return frame


def small(frame: av.VideoFrame, hw: tuple[int, int], format_name: str) -> np.ndarray:
    """The frame at ``hw`` (rows, columns), area-averaged, as an array of ``format_name``
    (``gray``: (h, w) uint8; ``rgb24``: (h, w, 3) uint8)."""
    scaled = frame.reformat(width=hw[1], height=hw[0], format=format_name, interpolation="AREA")
    return scaled.to_ndarray()


@dataclass(frozen=True)
class EncodeOptions:
    """The output's ``codec`` (``h264`` or ``h265``), constant rate factor ``crf`` (None:
    ``DEFAULT_CRF``; lower is better, 0 lossless) and encoder ``preset``."""

    codec: str = "h264"
    crf: int | None = None
    preset: str = DEFAULT_PRESET

    def __post_init__(self) -> None:
        if self.codec not in ENCODERS:
            raise ValueError(f"codec must be one of {sorted(ENCODERS)}. Got {self.codec!r}.")
        if self.crf is not None and not 0 <= self.crf <= 51:
            raise ValueError(f"crf must be within 0-51. Got {self.crf}.")
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}. Got {self.preset!r}.")

    @property
    def quality(self) -> int:
        """The constant rate factor used."""
        return DEFAULT_CRF[self.codec] if self.crf is None else self.crf


def output_format(codec: str, wanted: str) -> str:
    """The pixel format the encoder of ``codec`` writes for input frames of ``wanted``: the
    same where it can, else 4:2:0 at 8 or 10 bits."""
    supported = [f.name for f in av.codec.Codec(ENCODERS[codec], "w").video_formats or []]
    if wanted in supported:
        return wanted
    deep = "10" in wanted or "12" in wanted or "16" in wanted
    fallback = "yuv420p10le" if deep and "yuv420p10le" in supported else "yuv420p"
    return fallback


@dataclass
class VideoWriter:
    """An MP4 (or QuickTime, ``container`` ``mov``) file being written: the video encoded
    from frames (``write``), the ``reader``'s audio streams copied packet by packet
    (``copy``). ``threads``: the encoder's (0: its choice). ``notes``: what differs from the
    input. Use as a context manager; ``close`` flushes the encoder."""

    path: Path
    reader: VideoReader
    options: EncodeOptions = field(default_factory=EncodeOptions)
    container: str = "mp4"
    threads: int = 0
    keep_location: bool = False
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        source = self.reader.stream
        self.format = output_format(self.options.codec, self.reader.info.pixel_format)
        if self.format != self.reader.info.pixel_format:
            self.notes.append(
                f"pixel format {self.reader.info.pixel_format} written as {self.format} "
                f"(the {self.options.codec} encoder cannot write it)"
            )
        self.out = av.open(str(self.path), "w", format=self.container)
        metadata = dict(self.reader.container.metadata)
        if not self.keep_location:
            for key in [k for k in metadata if k.lower() in LOCATION_KEYS]:
                del metadata[key]
                self.notes.append("the container's location metadata is not carried over")
        self.out.metadata.update(metadata)
        encoder = ENCODERS[self.options.codec]
        self.video = self.out.add_stream(encoder, rate=self.reader.info.frame_rate)
        context = self.video.codec_context
        context.width, context.height = self.reader.info.width, self.reader.info.height
        context.pix_fmt = self.format
        context.time_base = source.time_base
        self.video.time_base = source.time_base
        context.thread_count = self.threads
        for name in ("color_range", "colorspace", "color_primaries", "color_trc"):
            setattr(context, name, getattr(source.codec_context, name))
        options = {"crf": str(self.options.quality), "preset": self.options.preset}
        if self.options.codec == "h265":
            options["x265-params"] = "log-level=error"
            self.video.codec_tag = "hvc1"  # the tag Apple's players need
        context.options = options
        self.audio = {}
        for stream in self.reader.audio:
            copied = self.out.add_stream_from_template(stream)
            copied.metadata.update(dict(stream.metadata))
            self.audio[stream.index] = copied
        self._pts = 0
        try:
            self.out.start_encoding()  # the header: a stream the container cannot hold fails here
        except Exception:
            self.out.close()
            raise

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(self, frame: av.VideoFrame) -> None:
        """Encode one frame (its pixel format converted where the encoder needs another)."""
        if frame.format.name != self.format:
            frame = frame.reformat(format=self.format)
        if frame.pts is None:  # a stream without timestamps: frames at the frame rate
            frame.pts = round(self._pts / (self.reader.info.frame_rate * self.video.time_base))
            frame.time_base = self.video.time_base
        self._pts += 1
        for packet in self.video.encode(frame):
            self.out.mux(packet)

    def copy(self, packet: av.Packet) -> None:
        """Mux one audio packet of the reader's as it is."""
        stream = self.audio.get(packet.stream.index)
        if stream is None:
            return
        packet.stream = stream
        self.out.mux(packet)

    def close(self) -> None:
        """Flush the encoder and finish the file (once)."""
        if self.out is None:
            return
        try:
            for packet in self.video.encode(None):
                self.out.mux(packet)
        finally:
            self.out.close()
            self.out = None


def frame_time_s(frame: av.VideoFrame, index: int, rate: Fraction) -> float:
    """A frame's presentation time in seconds (its timestamp; index / rate without one)."""
    if frame.pts is None or frame.time_base is None:
        return index / float(rate)
    return float(frame.pts * frame.time_base)


def encode_frames(
    path: str | Path,
    frames: Iterable[np.ndarray],
    fps: int,
    audio: np.ndarray | None = None,
    crf: int = 18,
    pixel_format: str = "yuv420p",
    codec: str = "libx264",
) -> None:
    """RGB frames (H, W, 3) uint8 encoded into a new file at ``path`` (its suffix names the
    container) at ``fps``, with ``codec`` at ``crf`` in ``pixel_format``; with ``audio``,
    (channels, n) float32 samples at ``AUDIO_RATE``, an AAC stream of them too."""
    frames = iter(frames)
    first = next(frames)
    with av.open(str(path), "w") as out:
        stream = out.add_stream(codec, rate=fps)
        stream.width, stream.height = first.shape[1], first.shape[0]
        stream.pix_fmt = pixel_format
        stream.codec_context.options = {"crf": str(crf), "preset": "veryfast"}
        sound = None
        if audio is not None:
            sound = out.add_stream("aac", rate=AUDIO_RATE)
            sound.layout = "stereo" if len(audio) == 2 else "mono"
        for rgb in itertools.chain([first], frames):
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
        if sound is None:
            return
        block = 1024
        for start in range(0, audio.shape[1], block):
            samples = np.ascontiguousarray(audio[:, start : start + block])
            frame = av.AudioFrame.from_ndarray(samples, format="fltp", layout=sound.layout)
            frame.sample_rate, frame.pts = AUDIO_RATE, start
            for packet in sound.encode(frame):
                out.mux(packet)
        for packet in sound.encode():
            out.mux(packet)
