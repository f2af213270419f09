"""Levelling speed and memory of 360 video, end to end (decode, estimate, rotate, encode).

    python -m bench.bench_video --scene PANO --seconds 10 --memory-seconds 10 60

A test video of ``--seconds`` at 1920x960, 30 fps (``upright360 eval-video``'s trajectory
over ``--scene``, an upright panorama, or a synthetic room; H.264 CRF 18 with an AAC track)
is levelled by ``pipeline.video.level_video`` with the shipped settings, and, as the baseline
in the same run, transcoded as it is (decoded and encoded again with the same codec, preset
and quality, audio copied: ``io.video`` alone). Each prints frames per second; the ratio is
what levelling costs over a plain re-encode. ``--memory-seconds``: the peak resident memory of
a process that levels videos of those lengths (each in a process of its own), to show that it
does not grow with the video's length.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from service.api import jobs
from service.api.settings import Settings
from service.evaluation import poses
from service.evaluation import video as evaluation
from service.io import pixels
from service.io.video import EncodeOptions, VideoLimits, VideoReader, VideoWriter
from service.pipeline.orientation import DEFAULT_ORIENTATION
from service.pipeline.up_track import TrackSettings
from service.pipeline.video import level_video
from service.synthetic import generate

FPS = 30


def make_video(path: Path, scene: str | None, seconds: float, height: int, seed: int) -> None:
    """The test video: a wobbling, drifting, turning camera over the scene."""
    if scene:
        upright = poses.load_rgb_panorama(scene)
        if upright.shape[0] > 2 * height:
            upright = pixels.resize_image(upright, (2 * height, 4 * height))
    else:
        upright = generate(seed, height=height, kind="indoor").rgb
    rng = np.random.default_rng(seed)
    trajectory = evaluation.random_trajectory(rng)
    evaluation.write_test_video(path, upright, trajectory, seconds, FPS, height, 0.0, rng)


def transcode(source: Path, target: Path, options: EncodeOptions) -> float:
    """Decode and encode again as it is, the audio copied; frames per second."""
    start = time.perf_counter()
    frames = 0
    with VideoReader(source, VideoLimits()) as reader, VideoWriter(target, reader, options) as out:
        for kind, item in reader.frames_and_audio():
            if kind == "audio":
                out.copy(item)
            else:
                out.write(item)
                frames += 1
    return frames / (time.perf_counter() - start)


def level(source: Path, target: Path) -> dict:
    """Level as the service does, with its default settings and options (the engine loaded
    and warmed up first); its figures."""
    settings = Settings()
    engine = jobs.video_engine(settings)
    engine.warm_up()
    options = {
        "orientation": DEFAULT_ORIENTATION,
        "codec": settings.video_codec,
        "crf": settings.video_crf,
        "preset": settings.video_preset,
        "key_interval": TrackSettings.key_interval,
    }
    start = time.perf_counter()
    result = level_video(source, target, engine, jobs.video_options(settings, options))
    seconds = time.perf_counter() - start
    frames = len(result.track.times)
    summary = result.track.summary()
    return {
        "frames": frames,
        "fps": frames / seconds,
        "timings_s": result.timings_s,
        "key_frames": summary["key_frames"],
    }


def _child(source: str, target: str) -> None:
    """In a process of its own: level, then print the figures and the peak memory."""
    import resource

    figures = level(Path(source), Path(target))
    figures["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(figures))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", help="an upright panorama to film (default: a synthetic room)")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--height", type=int, default=960)
    parser.add_argument("--memory-seconds", type=float, nargs="*", default=[10.0, 60.0])
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(*args.child)
        return
    with tempfile.TemporaryDirectory(prefix="upright360-bench-video-") as folder:
        folder = Path(folder)
        source = folder / "in.mp4"
        make_video(source, args.scene, args.seconds, args.height, args.seed)
        size = f"{2 * args.height}x{args.height}"
        baseline = transcode(source, folder / "plain.mp4", EncodeOptions())
        figures = level(source, folder / "levelled.mp4")
        print(f"{size}, {figures['frames']} frames, {figures['key_frames']} key frames")
        print(f"transcode (decode + encode, the baseline): {baseline:.1f} frames/s")
        print(
            f"level (decode, estimate, rotate, encode): {figures['fps']:.1f} frames/s "
            f"({figures['fps'] / baseline:.2f}x the baseline); timings {figures['timings_s']}"
        )
        for seconds in args.memory_seconds:
            path = folder / f"memory-{seconds:g}.mp4"
            make_video(path, args.scene, seconds, args.height, args.seed)
            run = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "bench.bench_video",
                    "--child",
                    str(path),
                    str(folder / "m.mp4"),
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            child = json.loads(run.stdout.strip().splitlines()[-1])
            print(
                f"memory: {seconds:g} s ({child['frames']} frames): peak RSS "
                f"{child['peak_rss_mb']:.0f} MB, {child['fps']:.1f} frames/s"
            )


if __name__ == "__main__":
    main()
