"""Choosing the video track's parameters on training-side data: the key-frame interval, the
smoothing, the height of the frames estimated, and the gyroscope on or off.

    python -m bench.tune_video --images ../shared/data/panoramas ../shared/data/hdri \\
        --split train --synthetic 6 --real 6 --seconds 6

The test videos of ``upright360 eval-video`` (synthetic rooms and streets, and real panoramas
of the split, along random trajectories with glitches) are made once; each variant runs the
first pass of the levelling (``pipeline.video.analyse``: the track, which is all a variant
changes) on every one of them. Per variant and kind of scene: the per-frame error (median, 95th
percentile, maximum, frames over 10 degrees), the jitter (95th percentile, maximum), the key
frames per second of video and the seconds of estimate per second of video (its cost).
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from service.evaluation import video as evaluation
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.io.video import probe
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.up_track import TrackSettings
from service.pipeline.video import VideoOptions, analyse


def _variant(k: int, turn: float, smooth: float, **more: object) -> dict:
    return {"key_interval": k, "key_motion_deg": turn, "smoothing_s": smooth, **more}


VARIANTS = {  # k: key_interval, turn: key_motion_deg, smooth: smoothing_s
    "k20 turn 30 smooth 0.5 (shipped)": _variant(20, 30.0, 0.5),
    "k10 turn 8 smooth 2 (first)": _variant(10, 8.0, 2.0),
    "k5 turn 8 smooth 2": _variant(5, 8.0, 2.0),
    "k20 turn 8 smooth 2": _variant(20, 8.0, 2.0),
    "k30 turn 8 smooth 2": _variant(30, 8.0, 2.0),
    "k10 turn 8 smooth 0.25": _variant(10, 8.0, 0.25),
    "k10 turn 8 smooth 0.5": _variant(10, 8.0, 0.5),
    "k10 turn 8 smooth 1": _variant(10, 8.0, 1.0),
    "k10 turn 8 smooth 5": _variant(10, 8.0, 5.0),
    "k20 turn 8 smooth 0.5": _variant(20, 8.0, 0.5),
    "k30 turn 8 smooth 0.5": _variant(30, 8.0, 0.5),
    "k10 turn 30 smooth 0.5": _variant(10, 30.0, 0.5),
    "k30 turn 30 smooth 0.5": _variant(30, 30.0, 0.5),
    "k20 turn 30 smooth 0.5, estimate 256": _variant(20, 30.0, 0.5, estimate_height=256),
    "k20 turn 30 smooth 0.5, estimate 384": _variant(20, 30.0, 0.5, estimate_height=384),
    "k10 no gyroscope": _variant(10, 8.0, 2.0, use_motion=False),
    "k3 no gyroscope": _variant(3, 8.0, 2.0, use_motion=False),
}


def options(base: VideoOptions, change: dict) -> VideoOptions:
    """``base`` with one variant's changes (a track setting or the estimate's height)."""
    change = dict(change)
    height = change.pop("estimate_height", base.estimate_height)
    return replace(base, track=replace(base.track, **change), estimate_height=height)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--images", nargs="*", default=[])
    parser.add_argument("--split", default="train", choices=["train", "fit", "selection"])
    parser.add_argument("--synthetic", type=int, default=6)
    parser.add_argument("--real", type=int, default=6)
    parser.add_argument("--seconds", type=float, default=6.0)
    parser.add_argument("--fps", type=int, default=30)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--max-tilt", type=float, default=30.0)
    parser.add_argument("--glitches", type=float, default=0.02)
    parser.add_argument("--orientation", default="upright", choices=["upright", "any"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    engine = Engine.load(DEFAULT_MODELS_DIR, with_depth=False)
    base = VideoOptions(UprightOptions(orientation=args.orientation), TrackSettings())
    with tempfile.TemporaryDirectory(prefix="upright360-tune-video-") as folder:
        made = []
        for n, (name, kind, upright) in enumerate(evaluation.upright_sources(args)):
            rng = np.random.default_rng([args.seed, n])
            trajectory = evaluation.random_trajectory(rng, args.max_tilt)
            path = Path(folder) / f"{n}.mp4"
            truth = evaluation.write_test_video(
                path, upright, trajectory, args.seconds, args.fps, args.height, args.glitches, rng
            )
            made.append((name, kind.split()[0], path, truth))
        print(f"{len(made)} videos of {args.seconds:g} s at {2 * args.height}x{args.height}")
        for label in args.variants:
            chosen = options(base, VARIANTS[label])
            rows = []
            for _, kind, path, truth in made:
                info = probe(path, chosen.limits)
                track, estimate_s = analyse(path, engine, chosen, info)
                row = evaluation.scores(track.vectors, truth)
                row.update(kind=kind, keys=len(track.answers), estimate_s=estimate_s)
                rows.append(row)
            for group in [*sorted({r["kind"] for r in rows}), "all"]:
                picked = [r for r in rows if group == "all" or r["kind"] == group]
                print(_line(label, group, picked, args.seconds))


def _line(label: str, group: str, rows: list[dict], seconds: float) -> str:
    error = evaluation.pooled(rows, "errors")
    jitter = evaluation.pooled(rows, "jitters")
    over = sum(int((r["errors"] > 10).sum()) for r in rows)
    video_s = seconds * len(rows)
    keys = sum(r["keys"] for r in rows) / video_s
    cost = sum(r["estimate_s"] for r in rows) / video_s
    return (
        f"{label:38s} {group:9s} error median {error['median']:.3f} p95 {error['p95']:.3f} "
        f"max {error['max']:.2f} >10: {over:4d}; jitter p95 {jitter['p95']:.4f} max "
        f"{jitter['max']:.3f}; {keys:.1f} keys/s, {cost:.2f} s estimate / s"
    )


if __name__ == "__main__":
    main()
