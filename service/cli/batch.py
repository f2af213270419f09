"""``upright360 upright|depth|pipeline FILES/DIRS``: many panoramas, in-process or via a server.

For every input ``NAME.ext`` the command writes into ``--out``:
``NAME.json`` (the vector and the rest of the answer), ``NAME.aligned.jpg`` (upright with
``--aligned``, pipeline), ``NAME.depth.exr`` (float32 metres, channel Y) and ``NAME.depth.png``
(colour preview) for depth and pipeline, and with ``--ply`` a coloured point cloud in metres
(``camera``: the input's frame; ``gravity``: the aligned frame, z up).
"""

from __future__ import annotations

import argparse
import base64
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from service.api.client import UprightClient
from service.api.settings import Settings
from service.cli.progress import progress
from service.geometry import resample, sphere
from service.geometry.vanishing import refinement_fields
from service.inference.depth import DepthEstimator
from service.inference.upright import UprightEstimator, vector_summary
from service.io import codecs
from service.io.decode import decode_upload
from service.io.pixels import to_rgb8
from service.pipeline.depth import run_pipeline
from service.pipeline.upright import estimate_upright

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


def write_ply(path: Path, depth: np.ndarray, rgb: np.ndarray, frame: np.ndarray, step: int) -> int:
    """Binary PLY of points depth * direction (rotated by ``frame``), coloured; returns count."""
    directions = sphere.equirect_directions(*depth.shape)[::step, ::step] @ frame.T
    d = depth[::step, ::step]
    colours = rgb[::step, ::step]
    valid = d > 0
    points = (directions[valid] * d[valid][:, None]).astype("<f4")
    colour = colours[valid].astype(np.uint8)
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(points)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    record = np.empty(len(points), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    record["p"], record["c"] = points, colour
    path.write_bytes(header.encode("ascii") + record.tobytes())
    return len(points)


class LocalRunner:
    """The models in this process (loaded once)."""

    def __init__(self, args: argparse.Namespace) -> None:
        settings = Settings()
        name = settings.upright_model if args.model == "vectorup" else settings.angles_model
        self.upright = UprightEstimator.from_models_dir(settings.models_dir, name)
        self.depth = (
            DepthEstimator.from_models_dir(settings.models_dir, settings.depth_model)
            if args.command in ("depth", "pipeline")
            else None
        )
        self.settings = settings

    def run(self, args: argparse.Namespace, path: Path) -> Iterator[tuple[str, object]]:
        decoded = decode_upload(path.read_bytes(), self.settings)
        image = decoded.image
        if args.command == "upright":
            result = estimate_upright(image, self.upright, not args.no_augment, not args.no_refine)
            yield (
                "json",
                {
                    **_vector_json(result.vector, result.estimate.model, decoded.notes),
                    **refinement_fields(result.refinement),
                    "confidence": result.confidence,
                },
            )
            if args.aligned:
                yield "aligned", resample.rotate(image, sphere.align_rotation(result.vector))
        elif args.command == "depth":
            yield "depth", self.depth.predict(image).depth
        else:
            result = run_pipeline(
                image,
                self.upright,
                self.depth,
                args.threshold,
                not args.no_derotate,
                _parse_upright(args.upright),
                not args.no_augment,
                not args.no_refine,
            )
            model = result.upright.estimate.model if result.upright else "caller"
            yield (
                "json",
                {
                    **_vector_json(result.vector, model, decoded.notes),
                    **refinement_fields(result.upright.refinement if result.upright else None),
                    "applied": result.applied,
                    "derotated": result.derotated,
                },
            )
            yield "aligned", result.aligned_image
            yield "depth", result.depth
            in_aligned_frame = result.applied and not result.derotated
            colours = result.aligned_image if in_aligned_frame else image
            yield "ply", (result.vector, result.depth, colours, in_aligned_frame)


class RemoteRunner:
    """A running server, through ``service.client``."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.client = UprightClient(args.url)

    def run(self, args: argparse.Namespace, path: Path) -> Iterator[tuple[str, object]]:
        options = {
            "model": args.model,
            "augment": not args.no_augment,
            "refine": not args.no_refine,
        }
        if args.command == "upright":
            result = self.client.upright(path, **options)
            yield "json", result.model_dump()
            if args.aligned:
                yield "aligned", codecs.decode_image(self.client.aligned_image(path, **options))
        elif args.command == "depth":
            yield "depth", codecs.decode_depth_exr(self.client.depth(path))
        else:
            result = self.client.pipeline(
                path,
                threshold_deg=args.threshold,
                derotate=not args.no_derotate,
                upright=args.upright,
                **options,
            )
            aligned = codecs.decode_image(base64.b64decode(result.aligned_image.data))
            depth = codecs.decode_depth_exr(base64.b64decode(result.depth.data))
            yield "json", result.model_dump(exclude={"aligned_image", "depth"})
            yield "aligned", aligned
            yield "depth", depth
            in_aligned_frame = result.applied and not result.derotated
            colours = aligned if in_aligned_frame else codecs.read_image(path)
            yield "ply", (np.array(result.upright), depth, colours, in_aligned_frame)


def _vector_json(v: np.ndarray, model: str, notes: list[str]) -> dict:
    return {**vector_summary(v), "model": model, "notes": notes}


def _parse_upright(text: str | None) -> np.ndarray | None:
    return None if text is None else sphere.as_unit_vector([float(x) for x in text.split(",")])


def run(args: argparse.Namespace) -> int:
    """Process every input; a failing file is reported and the others go on."""
    files = input_files(args.inputs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runner = RemoteRunner(args) if args.url else LocalRunner(args)
    failures = 0
    for path in progress(files, label=args.command):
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
    elif kind == "aligned":
        codecs.write_image(out / f"{stem}.aligned.jpg", value)
    elif kind == "depth":
        codecs.write_depth_exr(out / f"{stem}.depth.exr", value)
        codecs.write_image(out / f"{stem}.depth.png", codecs.depth_preview(value))
    elif kind == "ply" and args.ply:
        v, depth, colours, in_aligned_frame = value
        write_ply(
            out / f"{stem}.ply",
            depth,
            to_rgb8(colours),
            _ply_frame(v, in_aligned_frame, args.ply),
            args.ply_step,
        )


def _ply_frame(v: np.ndarray, in_aligned_frame: bool, wanted: str) -> np.ndarray:
    """Rotation from the frame the depth is in to the wanted one (camera, or gravity: z up).

    Camera-frame points p map to gravity-aligned Q(v) p; aligned-frame points to Q(v)^T p.
    """
    q = sphere.align_rotation(v)
    if in_aligned_frame:
        return np.eye(3) if wanted == "gravity" else q.T
    return q if wanted == "gravity" else np.eye(3)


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
        p.add_argument("--model", choices=["vectorup", "anglesup"], default="vectorup")
        p.add_argument("--no-augment", action="store_true", help="no test-time augmentation")
        p.add_argument("--no-refine", action="store_true", help="no vanishing-point refinement")
        if name == "upright":
            p.add_argument("--aligned", action="store_true", help="also write the aligned image")
        if name == "pipeline":
            p.add_argument("--threshold", type=float, default=14.0, help="psi in degrees")
            p.add_argument("--no-derotate", action="store_true", help="keep the aligned depth")
            p.add_argument("--upright", default=None, help="a known up vector x,y,z (an IMU)")
            p.add_argument("--ply", choices=["camera", "gravity"], default=None)
            p.add_argument("--ply-step", type=int, default=2, help="keep every n-th pixel")
        p.set_defaults(func=run)
