"""``upright360 eval-video``: the up track of levelled videos against exact truth.

Each test video is one upright panorama (a synthetic room of ``service.synthetic``, or a real
panorama of a folder's training or validation split) seen by a camera moving along a
``Trajectory``: a slow drift of its tilt (up to ``max_tilt_deg``), a wobble of pitch and
roll at 0.5-3 Hz, and a turning heading. Frame t is I_t(d) = I_up(Rz(heading) Q(v_t) d),
``resample.rotate(I_up, (Rz Q)^T)``, so its true up vector is v_t and levelling it by Q(v_t)
gives I_up turned by the heading: the camera's heading is kept. A share of *glitch* frames is
replaced by the frame upside down (turned half a turn about x). Videos are encoded as H.264
with an AAC tone, as a camera's would be.

``level_video`` levels each one as the service does; the scores are each frame's angle
between the track's up vector and the truth (glitch frames included, against the
trajectory's truth, so that a track pulled by a glitch counts), and the *jitter*: the angle
between consecutive frames' residuals Q(v̂_t) v_t, the up vector the levelled frame still
has (how much the levelled horizon moves from frame to frame).
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.evaluation import poses
from service.evaluation.datasets import real_panoramas, selection_fold, split_real
from service.geometry import resample, sphere
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.io import pixels, video
from service.io.video import AUDIO_RATE
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.orientation import DEFAULT_ORIENTATION, ORIENTATIONS
from service.pipeline.up_track import TrackSettings
from service.pipeline.video import VideoOptions, level_video
from service.synthetic import generate

FLIP = np.diag([1.0, -1.0, -1.0])  # half a turn about x: the frame upside down


@dataclass(frozen=True)
class Trajectory:
    """A camera's pose in time: the tilt's drift (``drift_deg`` pitch and roll amplitudes at
    ``drift_hz``, about ``offset_deg``), its wobble (``wobble_deg`` at ``wobble_hz``), the
    heading's turn (``turn_deg_s``) and the phases (radians)."""

    offset_deg: tuple[float, float]
    drift_deg: tuple[float, float]
    drift_hz: float
    wobble_deg: tuple[float, float]
    wobble_hz: float
    turn_deg_s: float
    phases: tuple[float, float, float, float]

    def pitch_roll(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pitch and roll (degrees, ``docs/conventions.md``) at times ``t`` (seconds)."""
        t = np.asarray(t, float)
        angles = []
        for axis in (0, 1):
            drift = self.drift_deg[axis] * np.sin(
                2 * math.pi * self.drift_hz * t + self.phases[axis]
            )
            wobble = self.wobble_deg[axis] * np.sin(
                2 * math.pi * self.wobble_hz * t + self.phases[axis + 2]
            )
            angles.append(self.offset_deg[axis] + drift + wobble)
        return angles[0], angles[1]

    def up(self, t: np.ndarray) -> np.ndarray:
        """The true up vectors (n, 3) at times ``t``."""
        pitch, roll = self.pitch_roll(t)
        return np.array(
            [sphere.pitch_roll_to_vector(p, r) for p, r in zip(pitch, roll, strict=True)]
        )

    def heading_rad(self, t: np.ndarray) -> np.ndarray:
        """The heading (radians) at times ``t``."""
        return np.radians(self.turn_deg_s * np.asarray(t, float))


def random_trajectory(
    rng: np.random.Generator,
    max_tilt_deg: float = 30.0,
    wobble_hz: tuple[float, float] = (0.5, 3.0),
    wobble_deg: tuple[float, float] = (0.5, 3.0),
) -> Trajectory:
    """A handheld or mounted camera's trajectory: a tilt that drifts within ``max_tilt_deg``
    (the bound on pitch and roll together), a wobble in ``wobble_hz`` of ``wobble_deg``."""
    wobble = tuple(float(a) for a in rng.uniform(*wobble_deg, 2))
    room = max_tilt_deg / math.sqrt(2) - max(wobble)
    drift = tuple(float(a) for a in rng.uniform(0.2, 0.5, 2) * room)
    offset = tuple(float(a) for a in rng.uniform(-1, 1, 2) * (room - np.array(drift)))
    return Trajectory(
        offset,
        drift,
        float(rng.uniform(0.03, 0.15)),
        wobble,
        float(rng.uniform(*wobble_hz)),
        float(rng.uniform(-30.0, 30.0)),
        tuple(float(p) for p in rng.uniform(0, 2 * math.pi, 4)),
    )


@dataclass
class VideoTruth:
    """A test video's truth: each frame's up vector (``up`` (n, 3)) and whether it is a
    glitch (``glitch`` (n,))."""

    up: np.ndarray
    glitch: np.ndarray
    trajectory: Trajectory


def frame_at(
    upright: np.ndarray, up: np.ndarray, heading_rad: float, hw: tuple[int, int]
) -> np.ndarray:
    """An upright panorama as a camera with up vector ``up`` and this heading sees it, at
    ``hw`` (rotated at the panorama's own size, then area-resized)."""
    pose = sphere.yaw_matrix(heading_rad) @ sphere.align_rotation(up)
    frame = resample.rotate(upright, pose.T)
    return frame if frame.shape[:2] == hw else pixels.resize_image(frame, hw)


def write_test_video(
    path: Path,
    upright: np.ndarray,
    trajectory: Trajectory,
    seconds: float,
    fps: int,
    height: int,
    glitch_share: float,
    rng: np.random.Generator,
    audio: bool = True,
    crf: int = 18,
) -> VideoTruth:
    """Encode the video of ``trajectory`` over ``upright`` (``io.video.encode_frames``, with
    a ``tone``); ``glitch_share`` of its frames (none of the first and last two) upside down."""
    count = round(seconds * fps)
    times = np.arange(count) / fps
    up = trajectory.up(times)
    headings = trajectory.heading_rad(times)
    glitch = np.zeros(count, bool)
    glitches = round(glitch_share * count)
    if glitches and count > 4:
        glitch[rng.choice(np.arange(2, count - 2), glitches, replace=False)] = True
    hw = (height, 2 * height)

    def frames() -> Iterator[np.ndarray]:
        for i in range(count):
            frame = frame_at(upright, up[i], headings[i], hw)
            yield resample.rotate(frame, FLIP) if glitch[i] else frame

    video.encode_frames(path, frames(), fps, tone(seconds, rng) if audio else None, crf=crf)
    return VideoTruth(up, glitch, trajectory)


def tone(seconds: float, rng: np.random.Generator) -> np.ndarray:
    """A stereo chirp with a little noise, (2, n) float32 at ``io.video.AUDIO_RATE``."""
    t = np.arange(round(seconds * AUDIO_RATE)) / AUDIO_RATE
    wave = 0.2 * np.sin(2 * math.pi * (220 + 40 * t) * t) + 0.01 * rng.standard_normal(t.shape)
    return np.stack([wave, np.roll(wave, 7)]).astype(np.float32)


def scores(estimated: np.ndarray, truth: VideoTruth) -> dict:
    """Per-frame errors (degrees; a frame left as it is counts its tilt) and jitter of one
    video, summarised: median, 95th percentile and maximum, over every frame and over the
    frames that are not glitches."""
    up = truth.up
    filled = np.where(np.isfinite(estimated), estimated, sphere.UP)
    error = np.atleast_1d(sphere.angular_error_deg(filled, up))
    residual = np.array([sphere.align_rotation(v) @ u for v, u in zip(filled, up, strict=True)])
    jitter = np.atleast_1d(sphere.angular_error_deg(residual[1:], residual[:-1]))
    levelled = np.isfinite(estimated[:, 0])
    both = levelled[1:] & levelled[:-1]
    clean = ~truth.glitch
    return {
        "frames": len(up),
        "glitches": int(truth.glitch.sum()),
        "error_deg": summary(error),
        "error_clean_deg": summary(error[clean]),
        "jitter_deg": summary(jitter),
        "jitter_levelled_deg": summary(jitter[both]),
        "tilt_deg": summary(np.atleast_1d(sphere.angular_error_deg(up, sphere.UP))),
        "left_as_is": int((~np.isfinite(estimated[:, 0])).sum()),
        "errors": error,
        "jitters": jitter,
        "levelled_jitters": jitter[both],
    }


def summary(values: np.ndarray) -> dict:
    """Median, 95th percentile and maximum of some values (None where there are none)."""
    if not len(values):
        return {"median": None, "p95": None, "max": None}
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(np.max(values)),
    }


def upright_sources(args: argparse.Namespace) -> list[tuple[str, str, np.ndarray]]:
    """(name, kind, upright panorama) of each test video's scene: ``--synthetic`` rooms and
    streets, and the real panoramas of ``--images`` in ``--split``, at most ``--real``."""
    sources = []
    rng = np.random.default_rng([args.seed, 1])
    for i in range(args.synthetic):
        kind = "outdoor" if i % 4 == 3 else "indoor"
        scene = generate(args.seed * 1000 + i, height=2 * args.height, kind=kind)
        sources.append((f"synthetic-{kind}-{i}", f"synthetic {kind}", scene.rgb))
    if args.images:
        train, validation = split_real(real_panoramas(*args.images))
        fit, select = selection_fold(train)
        chosen = {"train": train, "fit": fit, "selection": select, "validation": validation}
        panoramas = chosen[args.split]
        picked = rng.permutation(len(panoramas))[: args.real]
        for i in sorted(picked):
            panorama = panoramas[i]
            image = poses.load_rgb_panorama(panorama.path)
            if image.shape[0] > 2 * args.height:
                image = pixels.resize_image(image, (2 * args.height, 4 * args.height))
            sources.append((panorama.path.name, f"real {panorama.kind}", image))
    return sources


def pooled(rows: list[dict], key: str) -> dict:
    """The summary of one score over the frames of every row."""
    return summary(np.concatenate([row[key] for row in rows]) if rows else np.array([]))


def run(args: argparse.Namespace) -> dict:
    """Make, level and score every test video; print one line each and the pooled figures."""
    engine = Engine.load(args.models, with_depth=False)
    track = TrackSettings(
        key_interval=args.key_interval,
        smoothing_s=args.smoothing_s,
        use_motion=not args.no_motion,
    )
    options = VideoOptions(
        UprightOptions(orientation=args.orientation),
        track,
        estimate_height=args.estimate_height,
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="upright360-eval-video-") as folder:
        sources = upright_sources(args)
        for n, (name, kind, upright) in enumerate(tqdm(sources, desc="videos", unit="video")):
            rng = np.random.default_rng([args.seed, n])
            trajectory = random_trajectory(rng, args.max_tilt)
            source, target = Path(folder) / "in.mp4", Path(folder) / "out.mp4"
            truth = write_test_video(
                source, upright, trajectory, args.seconds, args.fps, args.height, args.glitches, rng
            )
            start = time.perf_counter()
            result = level_video(source, target, engine, options)
            seconds = time.perf_counter() - start
            row = scores(result.track.vectors, truth)
            row.update(name=name, kind=kind, seconds=seconds, summary=result.track.summary())
            row["trajectory"] = asdict(trajectory)
            rows.append(row)
            tqdm.write(_line(row))
    options_used = {k: v for k, v in vars(args).items() if k != "func"}
    report = {"options": options_used, "videos": []}
    for row in rows:
        arrays = ("errors", "jitters", "levelled_jitters")
        video = {k: v for k, v in row.items() if k not in arrays}
        video |= {k: np.round(row[k], 4).tolist() for k in arrays}  # to pool in other ways
        report["videos"].append(video)
    sources = sorted({row["kind"].split()[0] for row in rows})
    kinds = sorted({row["kind"] for row in rows})
    for group in [*sources, *(k for k in kinds if k not in sources), "all"]:
        chosen = [r for r in rows if group == "all" or r["kind"].startswith(group)]
        report[group] = {
            "videos": len(chosen),
            "frames": sum(r["frames"] for r in chosen),
            "error_deg": pooled(chosen, "errors"),
            "jitter_deg": pooled(chosen, "jitters"),
            "jitter_levelled_deg": pooled(chosen, "levelled_jitters"),
            "over_10_deg": int(sum((r["errors"] > 10).sum() for r in chosen)),
            "left_as_is": sum(r["left_as_is"] for r in chosen),
        }
        print(_pooled_line(group, report[group]))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1))
    return report


def _line(row: dict) -> str:
    e, c, j = row["error_deg"], row["error_clean_deg"], row["jitter_deg"]
    s = row["summary"]
    return (
        f"{row['name'][:48]:48s} error median {e['median']:.2f} p95 {e['p95']:.2f} max "
        f"{e['max']:.2f} (clean max {c['max']:.2f}); jitter p95 {j['p95']:.3f} max "
        f"{j['max']:.3f}; keys {s['key_frames']}, abstained {s['abstained']}, rejected "
        f"{s['rejected']}, untracked {s['untracked_frames']}, left as they are "
        f"{row['left_as_is']}, {row['seconds']:.1f} s"
    )


def _pooled_line(group: str, figures: dict) -> str:
    e, j, lj = figures["error_deg"], figures["jitter_deg"], figures["jitter_levelled_deg"]
    levelled = "none" if lj["median"] is None else f"p95 {lj['p95']:.4f} max {lj['max']:.4f}"
    return (
        f"{group}: {figures['videos']} videos, {figures['frames']} frames "
        f"({figures['left_as_is']} left as they are): error median {e['median']:.3f} p95 "
        f"{e['p95']:.3f} max {e['max']:.3f} deg, {figures['over_10_deg']} frames over 10 deg; "
        f"jitter median {j['median']:.4f} p95 {j['p95']:.4f} max {j['max']:.4f} deg/frame "
        f"(levelled frames: {levelled})"
    )


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval-video`` on the CLI."""
    p = sub.add_parser(
        "eval-video", help="the video up track against exact truth (synthetic and real scenes)"
    )
    p.add_argument("--synthetic", type=int, default=8, help="synthetic scenes (1 in 4 outdoor)")
    p.add_argument("--images", nargs="*", default=[], help="folders of upright panoramas")
    p.add_argument(
        "--split",
        choices=["train", "fit", "selection", "validation"],
        default="train",
        help="which split of --images (a SOURCES.tsv in each folder)",
    )
    p.add_argument("--real", type=int, default=8, help="real panoramas drawn from the split")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--height", type=int, default=512, help="the videos' frame height")
    p.add_argument("--max-tilt", type=float, default=30.0, help="degrees")
    p.add_argument("--glitches", type=float, default=0.02, help="share of upside-down frames")
    p.add_argument("--orientation", choices=ORIENTATIONS, default=DEFAULT_ORIENTATION)
    p.add_argument("--key-interval", type=int, default=TrackSettings.key_interval)
    p.add_argument("--smoothing-s", type=float, default=TrackSettings.smoothing_s)
    p.add_argument("--estimate-height", type=int, default=VideoOptions.estimate_height)
    p.add_argument("--no-motion", action="store_true", help="no gyroscope: key frames only")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    p.add_argument("--out", help="write the report as JSON here")
    p.set_defaults(func=run)
