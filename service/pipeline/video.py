"""Levelling a 360 video: the up vector of every frame, then every frame rotated upright, the
audio and the spherical metadata kept.

Two passes over the file, so that no more than a few frames are ever held in memory and the
track can look ahead of every frame:

1. *Analyse*: each decoded frame, made small and grey, is chained to the last by the visual
   gyroscope (``up_track.MotionChain``); key frames (``up_track.KeySchedule``), made
   ``estimate_height`` rows high in RGB, go to the engine's upright estimate
   (``Engine.estimate_upright``) on a thread of their own while decoding goes on. The answers
   and the motion make the track (``up_track.fuse``). With a known track instead, this pass
   only reads each frame's time.
2. *Level*: each frame's planes (Y, U, V, or whatever the pixel format holds) are rotated by
   Q(v) of its up vector with the rotation core's maps (``resample.rotation_maps``), reused
   while the rotation moves less than ``reuse_deg`` from the one they were made for, and
   encoded (``io.video.VideoWriter``); audio packets are copied as they come. A frame whose
   up vector is unknown is written as it is.

The output is an MP4 with the moov first, the spherical metadata (V2 and V1,
``io.spherical``) written into it: monoscopic equirectangular, the input's heading in the
projection's pose and pitch and roll 0 (the frames are level now). The input must be one
equirectangular sphere: its own metadata says so, or, without any, its frames are 2:1 (said
in ``notes``).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import av
import numpy as np

from service import __version__
from service.errors import InputError
from service.geometry import motion, resample
from service.geometry.motion import FrameTracker, TrackerSettings
from service.io import spherical, video
from service.io.mp4 import Mp4Error
from service.io.spherical import SphericalVideo
from service.io.video import EncodeOptions, VideoInfo, VideoLimits, VideoReader, VideoWriter
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.up_track import (
    Answer,
    KeySchedule,
    KnownTrack,
    MotionChain,
    TrackSettings,
    UpTrack,
    answer_weight,
    fuse,
)

MIN_HEIGHT = 64
ESTIMATE_HEIGHT = 512  # the frames the upright estimate sees (bench.bench_video, results.md)
REUSE_DEG = 0.02  # rotation maps are remade when the rotation moves more than this
PENDING_ESTIMATES = 2  # key frames waiting for the estimate while decoding goes on
ANALYSE_SHARE = 0.4  # the first pass's share of the progress (its share of the time)


class CancelledError(Exception):
    """The caller asked the work to stop."""


@dataclass(frozen=True)
class VideoOptions:
    """How a video is levelled: the upright estimate's options (``upright``), the track's
    (``track``), the tracker's (``tracking``), the output's encoding (``encode``), the height
    of the frames estimated (``estimate_height``), the maps' reuse (``reuse_deg``), the threads
    of one frame's rotation (``threads``) and of FFmpeg (``codec_threads``, 0: its choice),
    the ``limits`` and whether the container's location metadata is carried over."""

    upright: UprightOptions = field(default_factory=UprightOptions)
    track: TrackSettings = field(default_factory=TrackSettings)
    tracking: TrackerSettings = field(default_factory=TrackerSettings)
    encode: EncodeOptions = field(default_factory=EncodeOptions)
    estimate_height: int = ESTIMATE_HEIGHT
    reuse_deg: float = REUSE_DEG
    threads: int = 2
    codec_threads: int = 0
    limits: VideoLimits = field(default_factory=VideoLimits)
    keep_location: bool = False


@dataclass(frozen=True)
class Progress:
    """Where the work is: ``phase`` (``analysing`` or ``levelling``), ``frames_done`` of
    ``frames_total`` (the header's estimate while analysing) and the ``fraction`` of the whole
    job done."""

    phase: str
    frames_done: int
    frames_total: int
    fraction: float


@dataclass
class VideoResult:
    """What was levelled: the input's ``info`` and ``spherical`` metadata (None without any),
    the ``track``, the output's pixel format, encoding and ``notes`` (what differs from the
    input), and ``timings_s``: ``analyse``, ``estimate`` (the estimates' own time, inside
    ``analyse``), ``level`` and ``total``."""

    info: VideoInfo
    spherical: SphericalVideo | None
    track: UpTrack
    pixel_format: str
    encode: EncodeOptions
    notes: list[str] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)


def read_input(
    path: str | Path, limits: VideoLimits
) -> tuple[VideoInfo, SphericalVideo | None, list[str]]:
    """The header of a video to level, its spherical metadata and notes on them;
    ``InputError`` where it cannot be levelled (``io.video.probe``'s codes, and
    ``not_equirectangular``, ``unsupported_projection``, ``video_too_small``)."""
    info = video.probe(path, limits)
    notes = [f"{what} dropped" for what in info.dropped]
    found = None
    if info.container == "mp4":
        try:
            found = spherical.read_spherical(path)
        except Mp4Error as exc:
            notes.append(f"spherical metadata not read: {exc}")
    if found is not None and not found.whole_sphere:
        what = f"{found.projection}, {found.stereo}"
        if any(found.bounds):
            what += ", a part of the sphere"
        raise InputError(
            "unsupported_projection",
            f"the video is {what}: only monoscopic equirectangular video of the whole sphere "
            "is levelled",
        )
    if info.width != 2 * info.height:
        said = "its spherical metadata says equirectangular, but " if found else ""
        raise InputError(
            "not_equirectangular",
            f"{said}frames of {info.width}x{info.height} are not 2:1 (equirectangular)",
        )
    if info.height < MIN_HEIGHT:
        raise InputError(
            "video_too_small", f"frames {info.height} pixels high; at least {MIN_HEIGHT} needed"
        )
    if found is None:
        notes.append("no spherical metadata: the 2:1 frames are taken as equirectangular")
    elif found.pitch_deg or found.roll_deg:
        notes.append(
            f"the input's projection pose (pitch {found.pitch_deg:g}, roll {found.roll_deg:g}) "
            "is not carried over: the frames themselves are levelled"
        )
    return info, found, notes


class FrameRotator:
    """Rotates a frame's planes, one set of maps per plane size (``resample.rotation_maps``),
    remade only when the rotation moves more than ``reuse_deg`` from theirs; ``made``: how
    many times they were."""

    def __init__(self, threads: int, reuse_deg: float) -> None:
        self.threads, self.reuse_deg = threads, reuse_deg
        self._rotation: np.ndarray | None = None
        self._maps: dict[tuple[int, int], resample.RotationMaps] = {}
        self.made = 0

    def __call__(self, planes: list[np.ndarray], rotation: np.ndarray) -> list[np.ndarray]:
        if self._rotation is None or (
            motion.rotation_angle_deg(rotation @ self._rotation.T) > self.reuse_deg
        ):
            self._rotation, self._maps = rotation, {}
            self.made += 1
        out = []
        for plane in planes:
            hw = plane.shape[:2]
            if hw not in self._maps:
                self._maps[hw] = resample.rotation_maps(self._rotation, hw, threads=self.threads)
            out.append(self._maps[hw].apply(plane))
        return out


class _Estimates:
    """Key frames estimated on a thread of their own, at most ``PENDING_ESTIMATES`` waiting."""

    def __init__(self, engine: Engine, options: UprightOptions) -> None:
        self.engine, self.options = engine, options
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="upright360-key")
        self._pending: deque[tuple[int, Future]] = deque()
        self.answers: list[Answer] = []
        self.seconds = 0.0

    def submit(self, frame: int, rgb: np.ndarray) -> None:
        while len(self._pending) >= PENDING_ESTIMATES:
            self._collect()
        self._pending.append((frame, self._pool.submit(self._estimate, rgb)))

    def _estimate(self, rgb: np.ndarray) -> tuple[object, float]:
        start = time.perf_counter()
        result = self.engine.estimate_upright(rgb, self.options)
        return result, time.perf_counter() - start

    def _collect(self) -> None:
        frame, future = self._pending.popleft()
        result, seconds = future.result()
        self.seconds += seconds
        self.answers.append(
            Answer(
                frame,
                np.asarray(result.vector, float),
                answer_weight(result.confidence, result.abstained),
                result.confidence,
                result.abstained,
                result.flipped_suspect,
            )
        )

    def finish(self) -> list[Answer]:
        """Every answer, once the estimates waiting are done."""
        while self._pending:
            self._collect()
        return self.answers

    def close(self) -> None:
        """End the thread (estimates not started are dropped)."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def _check(cancelled: Callable[[], bool] | None) -> None:
    if cancelled is not None and cancelled():
        raise CancelledError()


def analyse(
    source: str | Path,
    engine: Engine,
    options: VideoOptions,
    info: VideoInfo,
    progress: Callable[[Progress], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
    known: KnownTrack | None = None,
) -> tuple[UpTrack, float]:
    """The first pass (module docstring): the track of every frame, and the seconds the
    estimates took."""
    tracker = FrameTracker(options.tracking) if options.track.use_motion else None
    chain = MotionChain(tracker, options.track.max_gap)
    schedule = KeySchedule(options.track)
    estimates = None if known is not None else _Estimates(engine, options.upright)
    times: list[float] = []
    previous = None
    grey_hw = (options.tracking.height, 2 * options.tracking.height)
    rgb_hw = (options.estimate_height, 2 * options.estimate_height)
    share = ANALYSE_SHARE if known is None else ANALYSE_SHARE / 4
    try:
        with VideoReader(source, options.limits, options.codec_threads) as reader:
            for index, frame in enumerate(reader.frames()):
                _check(cancelled)
                times.append(video.frame_time_s(frame, index, info.frame_rate))
                if estimates is not None:
                    grey = video.small(frame, grey_hw, "gray") if tracker else None
                    status = chain.add(grey)
                    if schedule.wanted(index, status, chain, previous):
                        estimates.submit(index, video.small(frame, rgb_hw, "rgb24"))
                    previous = status
                if progress is not None:
                    total = max(info.frames, index + 1)
                    progress(Progress("analysing", index + 1, total, share * (index + 1) / total))
        answers = [] if estimates is None else estimates.finish()
    finally:
        if estimates is not None:
            estimates.close()
    if not times:
        raise InputError("empty_video", "no frame of the video could be decoded")
    start = np.asarray(times) - times[0]
    if estimates is None:
        return known.track(start), 0.0
    return fuse(start, chain.finish(), answers, options.track), estimates.seconds


def level_video(
    source: str | Path,
    target: str | Path,
    engine: Engine,
    options: VideoOptions | None = None,
    known: KnownTrack | None = None,
    progress: Callable[[Progress], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> VideoResult:
    """Level the video at ``source`` into an MP4 at ``target`` (module docstring): the
    ``known`` track, or the estimated one; ``progress`` is told every frame, ``cancelled``
    asked every frame (``CancelledError`` when it says so; nothing is left at ``target``).
    ``InputError`` where the input cannot be levelled (``read_input``, and ``corrupt_video``
    where its frames cannot be decoded)."""
    options = options or VideoOptions()
    began = time.perf_counter()
    info, found, notes = read_input(source, options.limits)
    track, estimate_s = analyse(source, engine, options, info, progress, cancelled, known)
    analysed = time.perf_counter()
    target = Path(target)
    muxed = target.with_name(target.name + ".muxed")
    try:
        pixel_format, written_notes = _level(source, muxed, track, options, progress, cancelled)
        meta = SphericalVideo(
            yaw_deg=found.yaw_deg if found else 0.0, software=f"upright360 {__version__}"
        )
        spherical.write_spherical(muxed, target, meta)
    finally:
        muxed.unlink(missing_ok=True)
    done = time.perf_counter()
    timings = {
        "analyse": analysed - began,
        "estimate": estimate_s,
        "level": done - analysed,
        "total": done - began,
    }
    notes += written_notes + unlevelled_notes(track, options.upright.orientation)
    return VideoResult(info, found, track, pixel_format, options.encode, notes, timings)


def unlevelled_notes(track: UpTrack, orientation: str) -> list[str]:
    """What says that frames were left as they are, and why."""
    left = int((~track.levelled).sum())
    if not left:
        return []
    abstained = sum(a.abstained for a in track.answers)
    why = f"{abstained} of {len(track.answers)} key-frame answers abstained"
    if abstained and orientation == "upright":
        why += " under the upright prior (orientation=any acts on them)"
    return [f"{left} of {len(track.times)} frames left as they are: no usable answer ({why})"]


def _level(
    source: str | Path,
    target: Path,
    track: UpTrack,
    options: VideoOptions,
    progress: Callable[[Progress], None] | None,
    cancelled: Callable[[], bool] | None,
) -> tuple[str, list[str]]:
    """The second pass (module docstring); the output's pixel format and notes."""
    rotate = FrameRotator(options.threads, options.reuse_deg)
    total = len(track.times)
    base = ANALYSE_SHARE if track.source == "image" else ANALYSE_SHARE / 4
    index = 0
    with VideoReader(source, options.limits, options.codec_threads) as reader:
        writer = _writer(target, reader, options)
        with writer:
            working = writer.format if not video.planar(reader.info.pixel_format) else None
            for kind, item in reader.frames_and_audio():
                if kind == "audio":
                    writer.copy(item)
                    continue
                _check(cancelled)
                if index >= total:
                    raise InputError(
                        "corrupt_video", "the video decoded to more frames the second time"
                    )
                writer.write(_levelled(item, track.rotation(index), rotate, working))
                index += 1
                if progress is not None:
                    fraction = base + (1.0 - base) * index / total
                    progress(Progress("levelling", index, total, fraction))
    if index != total:
        raise InputError("corrupt_video", f"the video decoded to {total} frames, then {index}")
    return writer.format, writer.notes


def _writer(target: Path, reader: VideoReader, options: VideoOptions) -> VideoWriter:
    try:
        return VideoWriter(
            target,
            reader,
            options.encode,
            threads=options.codec_threads,
            keep_location=options.keep_location,
        )
    except (av.FFmpegError, ValueError) as exc:
        codecs = ", ".join(a.codec for a in reader.info.audio) or "none"
        raise InputError(
            "unsupported_audio", f"the audio ({codecs}) cannot be copied into MP4: {exc}"
        ) from exc


def _levelled(
    frame: av.VideoFrame, rotation: np.ndarray | None, rotate: FrameRotator, working: str | None
) -> av.VideoFrame:
    """The frame rotated by ``rotation`` (None: as it is), through ``working``'s planes where
    its own format is not planar."""
    if rotation is None:
        return frame
    if working is not None:
        frame = frame.reformat(format=working)
    planes = rotate(video.planes(frame), rotation)
    return video.frame_from_planes(planes, frame, frame.format.name)
