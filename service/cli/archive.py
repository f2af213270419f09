"""``upright360 batch SRC DST``: the pipeline over a whole archive, in one process or on Ray.

SRC is a folder of panoramas or a listing file (one path or ``file://`` URI a line). For each
input ``NAME`` the job writes into DST ``NAME.aligned.jpg``, ``NAME.depth.exr`` (float32 metres,
channel Y) and ``NAME.json`` (the API's /pipeline answer, with the images as files instead of
base64), or ``NAME.error.json`` (the error code and message) for an input that fails; at the
end ``results.parquet``, one row per input with every field and timing, and ``manifest.json``
(models, settings, options, code version). Files are written under a temporary name and
renamed, the JSON last, so an input is done exactly when its JSON exists.

Resuming: a rerun with the same models skips the inputs whose JSON exists; with other models
(their manifests differ from ``manifest.json``) it processes everything again.

Engines: ``local`` (the default) runs the engine in this process; ``ray`` reads the inputs
lazily with Ray Data and runs ``map_batches`` on a pool of actors, each holding one engine
(one ONNX session per model), one CPU each, sized to the cluster's CPUs (``--workers`` to
choose); Ray Data's streaming executor bounds what is in flight. Both call ``process_one``,
so their outputs are the same.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from service import __version__
from service.api.responses import aligned_file, exr_attributes, pipeline_response, scene_mesh
from service.api.settings import Settings
from service.cli.batch import (
    add_depth_model_option,
    add_glb_options,
    add_metric_options,
    input_files,
)
from service.errors import InputError
from service.inference.manifest import load_manifest
from service.io import codecs
from service.io.decode import decode_panorama
from service.io.files import write_whole
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import (
    UPRIGHT_CHOICES,
    Engine,
    PipelineOptions,
    UprightOptions,
    depth_manifest_path,
    depth_model_name,
)
from service.pipeline.metric import DEFAULT_CAMERA_HEIGHT_M
from service.pipeline.orientation import DEFAULT_ORIENTATION, ORIENTATIONS
from service.pipeline.photo_sphere import metadata_pose

RAY_HINT = "the Ray engine needs the ray extra: pip install -e '.[ray]'"
TABLE_HINT = "the results table needs pyarrow: pip install -e '.[ray]'"


@dataclass(frozen=True)
class Job:
    """What every worker needs to process an input: where outputs go, and how."""

    dst: str
    model: str = "vectorup"
    augment: bool = True
    refine: bool = True
    threshold_deg: float = DEFAULT_THRESHOLD_DEG
    orientation: str = DEFAULT_ORIENTATION
    camera_height_m: float | None = DEFAULT_CAMERA_HEIGHT_M
    glb_columns: int | None = None  # with a number, NAME.glb too (the glTF scene)
    depth_model: str | None = None  # a loaded depth model by name (None: the default)


def inputs(src: str) -> list[str]:
    """The panoramas of a folder (sorted), or the paths of a listing file (``file://`` URIs
    turned into paths; blank lines and ``#`` comments skipped)."""
    source = Path(src)
    if source.is_dir():
        return [str(p) for p in input_files([src])]
    if source.is_file():
        lines = [line.strip() for line in source.read_text().splitlines()]
        return [line.removeprefix("file://") for line in lines if line and not line.startswith("#")]
    raise ValueError(f"no such folder or listing file: {src}")


def output_names(paths: list[str]) -> dict[str, str]:
    """A file name stem per input: its own stem, with a hash of its path where two inputs
    share one."""
    stems = [Path(p).stem for p in paths]
    repeated = {s for s in stems if stems.count(s) > 1}
    return {
        p: f"{s}-{hashlib.sha1(p.encode()).hexdigest()[:8]}" if s in repeated else s
        for p, s in zip(paths, stems, strict=True)
    }


def model_versions(settings: Settings, depth_model: str | None = None) -> dict[str, dict]:
    """Each model the job runs: its manifest name and the SHA-256 of its ONNX file (``depth``:
    the depth model ``depth_model`` names, the default one for None)."""
    names = asdict(settings.model_names())
    if depth_model is not None:
        names["depth"] = next(
            (e for e in settings.depth_models if depth_model_name(e) == depth_model), depth_model
        )
    out = {}
    for choice, name in names.items():
        manifest = load_manifest(depth_manifest_path(settings.models_dir, name))
        digest = hashlib.sha256(manifest.path.read_bytes()).hexdigest()
        out[choice] = {"name": manifest.name, "sha256": digest}
    return out


def process_one(engine: Engine, settings: Settings, job: Job, path: str, name: str) -> dict:
    """Run the pipeline on one input and write its outputs; returns its results row (an
    ``error.json`` and an error row for an input that fails)."""
    dst = Path(job.dst)
    started = time.perf_counter()
    try:
        data = Path(path).read_bytes()
        start = time.perf_counter()
        decoded = decode_panorama(data, settings.decode_limits())
        decode_ms = (time.perf_counter() - start) * 1000.0
        options = PipelineOptions(
            UprightOptions(job.model, job.augment, job.refine, job.orientation),
            job.threshold_deg,
            camera_height_m=job.camera_height_m,
            depth_model=job.depth_model,
        )
        pose = metadata_pose(decoded.metadata.photo_sphere)
        result = engine.run_pipeline(decoded.image, options, pose, decoded.valid)
        aligned, notes = aligned_file(
            decoded, result.aligned_image, result.output_vector, "jpeg", settings.keep_location
        )
        decoded.notes.extend(notes)
        exr = codecs.encode_depth_exr(
            result.depth, settings.exr_mantissa_bits, exr_attributes(result)
        )
        body = pipeline_response(decoded, result, job.threshold_deg, decode_ms, "jpeg", None, None)
        answer = body.model_dump()
        write_whole(dst / f"{name}.aligned.jpg", aligned)
        write_whole(dst / f"{name}.depth.exr", exr)
        if job.glb_columns:
            write_whole(dst / f"{name}.glb", scene_mesh(decoded.image, result, job.glb_columns))
        write_whole(dst / f"{name}.json", json.dumps(answer, indent=2).encode())
        (dst / f"{name}.error.json").unlink(missing_ok=True)
        return table_row(path, name, answer, None, time.perf_counter() - started)
    except (InputError, OSError) as exc:
        error = {"code": getattr(exc, "code", "unreadable_file"), "message": str(exc)}
    except Exception as exc:  # one bad input must not stop an archive
        error = {"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"}
    write_whole(dst / f"{name}.error.json", json.dumps(error).encode())
    return table_row(path, name, None, error, time.perf_counter() - started)


def table_row(
    path: str, name: str, answer: dict | None, error: dict | None, seconds: float
) -> dict:
    """One row of ``results.parquet``: the input, its status, every field and timing."""
    row: dict = {"path": path, "name": name, "status": "error" if error else "ok"}
    row["error_code"] = error["code"] if error else None
    row["error_message"] = error["message"] if error else None
    row["seconds"] = seconds
    answer = answer or {}
    for axis, value in zip("xyz", answer.get("upright") or [None] * 3, strict=True):
        row[f"upright_{axis}"] = value
    for key in (
        "tilt_deg", "pitch_deg", "roll_deg", "confidence", "spread_deg", "flipped_suspect",
        "refined", "inliers", "refine_reason", "model", "orientation", "abstained",
        "abstain_reason", "applied", "applied_reason", "derotated", "threshold_deg",
        "depth_metric", "scale_source", "camera_height_m", "floor_inlier_share", "room_height_m",
    ):  # fmt: skip
        row[key] = answer.get(key)
    info = answer.get("input") or {}
    row.update({f"input_{k}": info.get(k) for k in ("width", "height", "format")})
    row["input_notes"] = "; ".join(info.get("notes", []))
    for step in ("decode", "upright", "refine", "align", "depth", "derotate"):
        row[f"{step}_ms"] = (answer.get("timings_ms") or {}).get(step)
    return row


class PanoramaWorker:
    """A Ray actor: one engine for its lifetime; each call processes a batch of inputs."""

    def __init__(self, job: dict) -> None:
        self.settings = Settings()
        self.engine = self.settings.load_engine()
        self.job = Job(**job)

    def __call__(self, batch: dict) -> dict:
        rows = [
            process_one(self.engine, self.settings, self.job, str(path), str(name))
            for path, name in zip(batch["path"], batch["name"], strict=True)
        ]
        return {"row": [json.dumps(row) for row in rows]}


def run_local(job: Job, todo: list[tuple[str, str]]) -> Iterator[dict]:
    """The inputs one after another in this process."""
    settings = Settings()
    engine = settings.load_engine()
    for path, name in todo:
        yield process_one(engine, settings, job, path, name)


def run_ray(
    job: Job, todo: list[tuple[str, str]], address: str | None, workers: int
) -> Iterator[dict]:
    """The inputs on a Ray cluster (``address``; a local one when None) with Ray Data."""
    try:
        import ray
    except ModuleNotFoundError as exc:
        raise ValueError(RAY_HINT) from exc
    ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    try:
        size = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        items = [{"path": path, "name": name} for path, name in todo]
        rows = ray.data.from_items(items, override_num_blocks=max(1, len(items))).map_batches(
            PanoramaWorker,
            fn_constructor_kwargs={"job": asdict(job)},
            batch_size=1,
            num_cpus=1,
            concurrency=size,
        )
        for record in rows.iter_rows():
            yield json.loads(record["row"])
    finally:
        ray.shutdown()


def write_table(dst: Path, names: list[tuple[str, str]]) -> int:
    """``results.parquet`` from every input's JSON or error JSON in ``dst``; returns rows."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as exc:
        raise ValueError(TABLE_HINT) from exc
    rows = []
    for path, name in names:
        answer_file, error_file = dst / f"{name}.json", dst / f"{name}.error.json"
        if answer_file.is_file():
            rows.append(
                table_row(path, name, json.loads(answer_file.read_text()), None, float("nan"))
            )
        elif error_file.is_file():
            rows.append(
                table_row(path, name, None, json.loads(error_file.read_text()), float("nan"))
            )
    pq.write_table(pa.Table.from_pylist(rows), dst / "results.parquet")
    return len(rows)


def run(args: argparse.Namespace) -> int:
    """The ``batch`` command: process what is not done yet, then write the table."""
    dst = Path(args.dst)
    dst.mkdir(parents=True, exist_ok=True)
    paths = inputs(args.src)
    names = output_names(paths)
    job = Job(
        str(dst),
        args.model,
        not args.no_augment,
        not args.no_refine,
        args.threshold,
        args.orientation,
        None if args.relative else args.camera_height,
        args.glb_columns if args.glb else None,
        args.depth_model,
    )
    settings = Settings()
    versions = model_versions(settings, args.depth_model)
    manifest = {
        "models": versions,
        "options": asdict(job),
        "settings": {k: str(v) for k, v in settings.model_dump(exclude={"api_key"}).items()},
        "code_version": __version__,
        "engine": args.engine,
    }
    previous = dst / "manifest.json"
    same_models = previous.is_file() and json.loads(previous.read_text())["models"] == versions
    todo = [(p, n) for p, n in names.items() if not (same_models and (dst / f"{n}.json").is_file())]
    write_whole(previous, json.dumps(manifest, indent=2).encode())
    print(f"{len(paths)} inputs, {len(paths) - len(todo)} done before, {len(todo)} to do")
    runner = (
        run_ray(job, todo, args.address, args.workers)
        if args.engine == "ray"
        else run_local(job, todo)
    )
    failed = sum(row["status"] == "error" for row in runner)
    count = write_table(dst, list(names.items()))
    print(f"{count} rows in {dst / 'results.parquet'}; {failed} failed in this run")
    return 1 if failed else 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``batch``."""
    p = sub.add_parser("batch", help="the pipeline over an archive (local or on Ray)")
    p.add_argument("src", help="a folder of panoramas, or a file listing paths / file:// URIs")
    p.add_argument("dst", help="output folder")
    p.add_argument("--engine", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None, help="a Ray cluster (default: start a local one)")
    p.add_argument(
        "--workers", type=int, default=0, help="Ray actors (default: the cluster's CPUs)"
    )
    p.add_argument("--model", choices=UPRIGHT_CHOICES, default="vectorup")
    p.add_argument("--no-augment", action="store_true")
    p.add_argument("--no-refine", action="store_true")
    p.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD_DEG, help="psi in degrees")
    p.add_argument("--orientation", choices=ORIENTATIONS, default=DEFAULT_ORIENTATION)
    add_metric_options(p)
    add_glb_options(p)
    add_depth_model_option(p)
    p.set_defaults(func=run)
