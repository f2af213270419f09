"""``upright360 video IN OUT``: level a 360 video, in this process or through a server
(``--url``), with a progress bar.

Writes ``OUT`` (an MP4: the levelled frames, the input's audio, spherical metadata), and
beside it ``<OUT stem>.track.csv`` and ``<OUT stem>.track.json``: each frame's up vector, the
key frames' answers and the job's figures (``pipeline.up_track``). ``--up-track CSV`` levels
along a known track instead (an IMU's, or a track written here and edited).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

from service.api import jobs
from service.api.client import UprightClient
from service.api.settings import Settings
from service.io import files
from service.io.video import PRESETS
from service.pipeline.orientation import DEFAULT_ORIENTATION, ORIENTATIONS
from service.pipeline.up_track import TrackSettings, read_known_track, track_csv, track_json
from service.pipeline.video import Progress, level_video


def track_paths(output: Path) -> tuple[Path, Path]:
    """Where the track files of an output video go: beside it, named after it."""
    return output.with_suffix(".track.csv"), output.with_suffix(".track.json")


class _Bar:
    """One tqdm bar per phase, over its frames."""

    def __init__(self, quiet: bool) -> None:
        self.quiet, self.bar, self.phase = quiet, None, None

    def __call__(self, phase: str, done: int, total: int) -> None:
        if self.quiet:
            return
        if phase != self.phase:
            self.close()
            self.phase = phase
            self.bar = tqdm(total=total, desc=phase, unit="frame")
        if self.bar.total != total:
            self.bar.total = total
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _local(args: argparse.Namespace, output: Path, bar: _Bar) -> dict:
    settings = Settings()
    engine = jobs.video_engine(settings)
    try:
        known = None if args.up_track is None else read_known_track(Path(args.up_track).read_text())
        options = jobs.video_options(settings, _options(args))

        def progress(p: Progress) -> None:
            bar(p.phase, p.frames_done, p.frames_total)

        result = level_video(args.input, output, engine, options, known, progress)
    finally:
        engine.close()
    csv_path, json_path = track_paths(output)
    files.write_whole(csv_path, track_csv(result.track).encode())
    files.write_whole(json_path, json.dumps(track_json(result.track), indent=1).encode())
    return {"summary": result.track.summary(), "notes": result.notes, "timings_s": result.timings_s}


def _options(args: argparse.Namespace) -> dict:
    """The request's options, as ``POST /video`` takes them."""
    return {
        "orientation": args.orientation,
        "codec": args.codec,
        "crf": args.crf,
        "preset": args.preset,
        "key_interval": args.key_interval,
    }


def _remote(args: argparse.Namespace, output: Path, bar: _Bar) -> dict:
    with UprightClient(args.url, timeout=600.0) as client:
        job = client.submit_video(args.input, args.up_track, **_options(args))
        job = client.wait(job.id, on_progress=lambda j: bar(j.phase, j.frames_done, j.frames_total))
        if job.state != "done":
            error = job.error.message if job.error else job.state
            raise ValueError(f"the job {job.id} is {job.state}: {error}")
        csv_path, json_path = track_paths(output)
        client.download(job.id, "video", output)
        client.download(job.id, "track.csv", csv_path)
        client.download(job.id, "track.json", json_path)
        client.delete_job(job.id)
    return {
        "summary": job.summary.model_dump(),
        "notes": job.input.notes,
        "timings_s": job.timings_s,
    }


def _video(args: argparse.Namespace) -> int:
    output = Path(args.output)
    if output.suffix.lower() not in (".mp4", ".m4v", ".mov"):
        raise ValueError(f"the output is an MP4: name it .mp4 (got {output.name})")
    bar = _Bar(args.quiet)
    try:
        report = (_remote if args.url else _local)(args, output, bar)
    finally:
        bar.close()
    summary = report["summary"]
    largest = summary["largest_correction"]
    what = (
        "no frame levelled"
        if largest is None
        else (f"largest correction {largest['tilt_deg']:.1f} deg at {largest['time_s']:.2f} s")
    )
    csv_path, json_path = track_paths(output)
    print(
        f"wrote {output}, {csv_path.name}, {json_path.name}: {summary['levelled_frames']} of "
        f"{summary['frames']} frames levelled, {summary['key_frames']} key frames "
        f"({summary['abstained']} abstained, {summary['rejected']} rejected); {what}"
    )
    for note in report["notes"]:
        print(f"note: {note}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``video`` on the CLI."""
    p = sub.add_parser(
        "video",
        help="level a 360 video (the up vector frame by frame, smooth in time)",
        description=__doc__,
    )
    p.add_argument("input", help="an equirectangular 360 video (MP4, MOV, MKV, WebM, TS, AVI)")
    p.add_argument("output", help="the levelled MP4")
    p.add_argument("--up-track", help="a known up track (CSV) to level along instead")
    p.add_argument("--orientation", choices=ORIENTATIONS, default=DEFAULT_ORIENTATION)
    p.add_argument("--codec", choices=["h264", "h265"], default="h264")
    p.add_argument("--crf", type=int, help="constant rate factor (default 18 h264, 20 h265)")
    p.add_argument("--preset", choices=PRESETS, default="veryfast")
    p.add_argument("--key-interval", type=int, default=TrackSettings.key_interval)
    p.add_argument("--url", help="level it on a server (http://host:8000) instead")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_video)
