"""The ``upright360`` command line: one sub-command per capability, thin wrappers only."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from service.api.responses import with_metadata
from service.api.settings import Settings
from service.cli import archive, batch
from service.cli import synthetic as synth_cli
from service.cli import training as training_commands
from service.cli import video as video_cli
from service.evaluation import depth as eval_depth
from service.evaluation import upright as eval_upright
from service.evaluation import video as eval_video
from service.geometry import resample, sphere
from service.io import codecs
from service.io.decode import oriented
from service.io.header import read_header
from service.io.metadata import read_metadata

METADATA_FORMATS = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png", ".webp": "webp"}


def _rotate(args: argparse.Namespace) -> int:
    """Rotate a panorama as it is shown (its EXIF orientation applied). A JPEG, PNG or WebP
    output carries the input's EXIF and ICC profile and Photo Sphere XMP giving its own pose:
    level after ``--align``, the tilt given otherwise."""
    data = Path(args.input).read_bytes()
    header = read_header(data)
    image = oriented(codecs.decode_image(data), header.orientation)
    if args.pitch_roll is not None:
        v = sphere.pitch_roll_to_vector(*args.pitch_roll)
    else:
        v = sphere.as_unit_vector(args.align if args.align is not None else args.tilt)
    q = sphere.align_rotation(v)
    # aligning an image with up vector v is rotate(I, Q(v)); tilting an upright one so that
    # its up vector becomes v is I_v(d) = I(Q(v) d) = rotate(I, Q(v)^T).
    matrix = q if args.align is not None else q.T
    out_hw = (args.height, 2 * args.height) if args.height else None
    rotated = resample.rotate(image, matrix, out_hw, interpolation=args.interpolation, threads=0)
    output = Path(args.output)
    image_format = METADATA_FORMATS.get(output.suffix.lower())
    if image_format is None:
        codecs.write_image(output, rotated)
    else:
        up = sphere.UP if args.align is not None else v
        found = read_metadata(data, header.format)
        encoded = codecs.encode_image(rotated, output.suffix.lower())
        keep_location = Settings().keep_location
        written, _ = with_metadata(found, encoded, rotated.shape, up, image_format, keep_location)
        output.write_bytes(written)
    print(f"wrote {args.output} (tilt {sphere.tilt_deg(v):.2f} deg)")
    return 0


def _add_rotate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rotate",
        help="rotate a panorama: align it to a known up vector, or tilt an upright one",
        description="Rotate an equirectangular panorama with the rotation core.",
    )
    p.add_argument("input")
    p.add_argument("output")
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--align",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the input's up vector; the output is gravity-aligned",
    )
    which.add_argument(
        "--tilt",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="make an upright input look as if its up vector were this one",
    )
    which.add_argument(
        "--pitch-roll",
        nargs=2,
        type=float,
        metavar=("PITCH", "ROLL"),
        help="like --tilt, with the up vector given as pitch and roll in degrees",
    )
    p.add_argument("--height", type=int, default=0, help="output height (default: input's)")
    p.add_argument(
        "--interpolation", default="bilinear", choices=["nearest", "bilinear", "bicubic", "lanczos"]
    )
    p.set_defaults(func=_rotate)


def _serve(args: argparse.Namespace) -> int:
    """Run uvicorn; with several workers, their metrics meet in a fresh folder
    (``PROMETHEUS_MULTIPROC_DIR``, prometheus_client's multiprocess mode). On SIGTERM it stops
    accepting connections and lets requests in flight finish (``graceful_timeout_s``)."""
    import uvicorn

    with tempfile.TemporaryDirectory(prefix="upright360-metrics-") as metrics_dir:
        if args.workers > 1:
            os.environ["PROMETHEUS_MULTIPROC_DIR"] = metrics_dir
        uvicorn.run(
            "service.api.app:create_app",
            factory=True,
            host=args.host,
            port=args.port,
            workers=args.workers,
            timeout_graceful_shutdown=Settings().graceful_timeout_s,
        )
    return 0


def _add_serve(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the HTTP service with the bundled models")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    p.set_defaults(func=_serve)


def _add_training(sub: argparse._SubParsersAction) -> None:
    """Training commands (they need the ``train`` extra when they run)."""
    training_commands.add_commands(sub)


def _add_synth(sub: argparse._SubParsersAction) -> None:
    """Synthetic RGB-D panoramas (``service.synthetic``)."""
    synth_cli.add_parser(sub)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered."""
    parser = argparse.ArgumentParser(prog="upright360", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_serve(sub)
    _add_rotate(sub)
    batch.add_parsers(sub)
    archive.add_parser(sub)
    video_cli.add_parser(sub)
    eval_upright.add_parser(sub)
    eval_depth.add_parser(sub)
    eval_video.add_parser(sub)
    _add_training(sub)
    _add_synth(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``upright360`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        print(f"upright360 {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
