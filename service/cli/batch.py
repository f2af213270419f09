"""``upright360 upright|depth|pipeline FILES/DIRS``: many panoramas, in-process or via a server.

For every input ``NAME.ext`` the command writes into ``--out``:
``NAME.json`` (the API's JSON answer, without the base64 images), ``NAME.aligned.jpg``
(upright with ``--aligned``, pipeline; with its Photo Sphere XMP, EXIF and ICC profile),
``NAME.depth.exr`` (float32, channel Y: metres where the JSON says ``depth_metric``) and
``NAME.depth.png`` (colour preview) for depth and pipeline, with ``--ply`` a coloured point
cloud (``camera``: the input's frame; ``gravity``: the aligned frame, z up) and with ``--glb``
a textured glTF mesh, upright in the gravity frame (``geometry.mesh``). In process, the same
engine and response builder as the HTTP service answer.
"""

from __future__ import annotations

import argparse
import base64
import json
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.api.client import UprightClient
from service.api.responses import (
    aligned_file,
    exr_attributes,
    gltf_scene,
    pipeline_response,
    upright_response,
)
from service.api.settings import Settings
from service.geometry import mesh, pointcloud
from service.io import codecs
from service.io.decode import DecodeLimits, decode_panorama
from service.io.pixels import to_rgb8
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import (
    UPRIGHT_CHOICES,
    PipelineOptions,
    UprightOptions,
    parse_upright_vector,
)
from service.pipeline.metric import DEFAULT_CAMERA_HEIGHT_M
from service.pipeline.orientation import DEFAULT_ORIENTATION, ORIENTATIONS
from service.pipeline.photo_sphere import DEFAULT_METADATA_USE, METADATA_USES, metadata_pose

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff"}


def input_files(items: list[str]) -> list[Path]:
    """Files given directly, and the images inside given folders (sorted)."""
    out: list[Path] = []
    for item in items:
        path = Path(item)
        if path.is_dir():
            out += sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        elif path.is_file():
            out.append(path)
        else:
            raise ValueError(f"no such file or folder: {item}")
    return out


class LocalRunner:
    """The engine in this process (models loaded once)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.settings = Settings()
        self.engine = self.settings.load_engine(
            image_threads=0, with_depth=args.command in ("depth", "pipeline")
        )

    def run(self, args: argparse.Namespace, path: Path) -> Iterator[tuple[str, object]]:
        start = time.perf_counter()
        decoded = decode_panorama(path.read_bytes(), self.settings.decode_limits())
        decode_ms = (time.perf_counter() - start) * 1000.0
        image, valid = decoded.image, decoded.valid
        pose = metadata_pose(decoded.metadata.photo_sphere)
        options = UprightOptions(
            args.model, not args.no_augment, not args.no_refine, args.orientation, args.metadata
        )
        keep_location = self.settings.keep_location
        if args.command == "upright":
            v, result = self.engine.answer_upright(image, options, pose, valid)
            aligned = None
            if args.aligned:  # first, so that the JSON notes what it does not carry over
                aligned, up = self.engine.align_answer(image, v, result)
                aligned, notes = aligned_file(decoded, aligned, up, "jpeg", keep_location)
                decoded.notes.extend(notes)
            yield "json", upright_response(decoded, result, decode_ms, v).model_dump()
            if aligned is not None:
                yield "aligned", aligned
        elif args.command == "depth":
            yield "depth", (self.engine.estimate_depth(image, valid, args.depth_model).depth, None)
        else:
            pipeline = PipelineOptions(
                options,
                args.threshold,
                not args.no_derotate,
                parse_upright_vector(args.upright),
                None if args.relative else args.camera_height,
                args.depth_model,
            )
            result = self.engine.run_pipeline(image, pipeline, pose, valid)
            aligned, notes = aligned_file(
                decoded, result.aligned_image, result.output_vector, "jpeg", keep_location
            )
            decoded.notes.extend(notes)
            body = pipeline_response(decoded, result, args.threshold, decode_ms, "jpeg", None, None)
            yield "json", body.model_dump(exclude={"aligned_image", "depth"})
            yield "aligned", aligned
            yield "depth", (result.depth, exr_attributes(result))
            in_aligned_frame = result.depth_in_aligned_frame
            colours = result.aligned_image if in_aligned_frame else image
            trusted = result.vector_trusted
            yield "geometry", (result.vector, result.depth, colours, in_aligned_frame, trusted)


class RemoteRunner:
    """A running server, through ``service.api.client``."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.client = UprightClient(args.url)

    def run(self, args: argparse.Namespace, path: Path) -> Iterator[tuple[str, object]]:
        options = {
            "model": args.model,
            "augment": not args.no_augment,
            "refine": not args.no_refine,
            "orientation": args.orientation,
            "metadata": args.metadata,
        }
        if args.command == "upright":
            result = self.client.upright(path, **options)
            yield "json", result.model_dump()
            if args.aligned:
                yield "aligned", self.client.aligned_image(path, **options)
        elif args.command == "depth":
            depth = self.client.depth(path, depth_model=args.depth_model)
            yield "depth", (codecs.decode_depth_exr(depth), None)
        else:
            result = self.client.pipeline(
                path,
                threshold_deg=args.threshold,
                derotate=not args.no_derotate,
                upright=args.upright,
                metric=not args.relative,
                camera_height_m=args.camera_height,
                depth_model=args.depth_model,
                **options,
            )
            aligned_bytes = base64.b64decode(result.aligned_image.data)
            aligned = codecs.decode_image(aligned_bytes)
            depth = codecs.decode_depth_exr(base64.b64decode(result.depth.data))
            yield "json", result.model_dump(exclude={"aligned_image", "depth"})
            yield "aligned", aligned_bytes
            yield "depth", (depth, None)
            in_aligned_frame = result.applied and not result.derotated
            # the input as the server saw it: EXIF orientation applied, a partial one placed
            colours = aligned
            if not in_aligned_frame:
                colours = decode_panorama(path.read_bytes(), DecodeLimits()).image
            yield (
                "geometry",
                (np.array(result.upright), depth, colours, in_aligned_frame, not result.abstained),
            )


def run(args: argparse.Namespace) -> int:
    """Process every input; a failing file is reported and the others go on."""
    files = input_files(args.inputs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runner = RemoteRunner(args) if args.url else LocalRunner(args)
    failures = 0
    for path in tqdm(files, desc=args.command):
        try:
            for kind, value in runner.run(args, path):
                _write(out, path.stem, kind, value, args)
        except Exception as exc:  # one bad file must not stop a batch
            failures += 1
            print(f"\n{path}: {exc}")
    print(f"{len(files) - failures} of {len(files)} done; results in {out}")
    return 1 if failures else 0


def _write(out: Path, stem: str, kind: str, value: object, args: argparse.Namespace) -> None:
    if kind == "json":
        (out / f"{stem}.json").write_text(json.dumps(value, indent=2))
    elif kind == "aligned":  # the encoded JPEG with its metadata
        (out / f"{stem}.aligned.jpg").write_bytes(value)
    elif kind == "depth":  # (depth, EXR header attributes or None)
        depth, attributes = value
        codecs.write_depth_exr(out / f"{stem}.depth.exr", depth, attributes)
        codecs.write_image(out / f"{stem}.depth.png", codecs.depth_preview(depth))
    elif kind == "geometry":
        v, depth, colours, in_aligned_frame, trusted = value
        if args.ply:
            frame = pointcloud.point_frame(v, in_aligned_frame, args.ply)
            ply = pointcloud.encode_ply(depth, to_rgb8(colours), frame, args.ply_step)
            (out / f"{stem}.ply").write_bytes(ply)
        if args.glb:
            glb = gltf_scene(v, depth, colours, in_aligned_frame, trusted, args.glb_columns)
            (out / f"{stem}.glb").write_bytes(glb)


def add_glb_options(p: argparse.ArgumentParser) -> None:
    """``--glb`` and ``--glb-columns``: the pipeline's glTF scene (``geometry.mesh``)."""
    p.add_argument("--glb", action="store_true", help="also write NAME.glb (glTF mesh)")
    p.add_argument(
        "--glb-columns",
        type=int,
        default=mesh.DEFAULT_COLUMNS,
        help="the mesh's quads around the sphere (rows: half as many)",
    )


def add_depth_model_option(p: argparse.ArgumentParser) -> None:
    """``--depth-model``: a loaded depth model by name (``UPRIGHT360_DEPTH_MODELS``)."""
    p.add_argument(
        "--depth-model",
        default=None,
        help="the depth model by name (GET /models; default: the service's default)",
    )


def add_metric_options(p: argparse.ArgumentParser) -> None:
    """``--camera-height`` and ``--relative``: the pipeline's depth in metres from the floor."""
    p.add_argument(
        "--camera-height",
        type=float,
        default=DEFAULT_CAMERA_HEIGHT_M,
        help="metres above the floor, for depth in metres from the floor",
    )
    p.add_argument("--relative", action="store_true", help="no metric scale")


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``upright``, ``depth`` and ``pipeline``."""
    for name, text in (
        ("upright", "estimate the up vector of panoramas"),
        ("depth", "depth of panoramas as given (no alignment)"),
        ("pipeline", "align, estimate depth, de-rotate (paper Eq. 2)"),
    ):
        p = sub.add_parser(name, help=text)
        p.add_argument("inputs", nargs="+", help="image files or folders")
        p.add_argument("--out", default="upright360-out")
        p.add_argument("--url", default=None, help="use a running server instead of local models")
        p.add_argument("--model", choices=UPRIGHT_CHOICES, default="vectorup")
        p.add_argument("--no-augment", action="store_true", help="no test-time augmentation")
        p.add_argument("--no-refine", action="store_true", help="no vanishing-point refinement")
        p.add_argument(
            "--orientation",
            choices=ORIENTATIONS,
            default=DEFAULT_ORIENTATION,
            help="the prior over the camera's pose (upright: level or handheld captures)",
        )
        p.add_argument(
            "--metadata",
            choices=METADATA_USES,
            default=DEFAULT_METADATA_USE,
            help="a pose in the file's Photo Sphere XMP: the prior's centre, used as it is, or "
            "ignored",
        )
        if name == "upright":
            p.add_argument("--aligned", action="store_true", help="also write the aligned image")
        else:
            add_depth_model_option(p)
        if name == "pipeline":
            p.add_argument(
                "--threshold", type=float, default=DEFAULT_THRESHOLD_DEG, help="psi in degrees"
            )
            p.add_argument("--no-derotate", action="store_true", help="keep the aligned depth")
            add_metric_options(p)
            p.add_argument("--upright", default=None, help="a known up vector x,y,z (an IMU)")
            p.add_argument("--ply", choices=["camera", "gravity"], default=None)
            p.add_argument("--ply-step", type=int, default=2, help="keep every n-th pixel")
            add_glb_options(p)
        p.set_defaults(func=run)
