"""The service's settings, read once from the environment (prefix ``UPRIGHT360_``).

Nothing else in the project reads environment variables.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from pydantic import AliasChoices, Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.geometry.view_sets import VIEW_COUNTS
from service.inference.axis import DEFAULT_AXIS_MODEL
from service.inference.manifest import DEFAULT_MODELS_DIR, DEFAULT_UPRIGHT_MODEL
from service.inference.sessions import DEFAULT_PROVIDERS, Providers
from service.inference.views import DEFAULT_VIEWS_MODEL
from service.io.decode import DecodeLimits
from service.io.video import DEFAULT_PRESET, ENCODERS, PRESETS, VideoLimits
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import Engine, ModelNames
from service.pipeline.metric import DEFAULT_CAMERA_HEIGHT_M
from service.pipeline.panorama_depth import PerspectiveOptions


class Settings(BaseSettings):
    """Model paths, input limits, and the inference pool."""

    model_config = SettingsConfigDict(env_prefix="UPRIGHT360_", protected_namespaces=())

    models_dir: Path = Field(DEFAULT_MODELS_DIR, description="folder of ONNX models + manifests")
    upright_model: str = Field(
        DEFAULT_UPRIGHT_MODEL,
        description="VectorUp manifest name in models_dir (upright: the float model, slower)",
    )
    angles_model: str = Field("upright-angles", description="AnglesUp manifest name")
    axis_model: str = Field(
        DEFAULT_AXIS_MODEL, description="AxisUp manifest name (which signed axis is up)"
    )
    depth_model: str = Field(
        "depth", description="the default depth model: a manifest name in models_dir, or a path"
    )
    depth_models: list[str] = Field(
        [],
        description="further depth models to load, chosen per request with depth_model= by "
        "their manifest's file name: names in models_dir or paths to manifests (JSON list)",
    )
    execution_providers: list[str] = Field(
        list(DEFAULT_PROVIDERS),
        description="ONNX Runtime execution providers of every model, in order of preference "
        "(CPUExecutionProvider, CUDAExecutionProvider, TensorrtExecutionProvider, "
        "OpenVINOExecutionProvider, or cpu, cuda, tensorrt, openvino); one this onnxruntime "
        "lacks stops the start",
    )
    provider_options: dict[str, dict[str, str]] = Field(
        {},
        description="options of each execution provider by its ONNX Runtime name, e.g. "
        '{"CUDAExecutionProvider": {"device_id": "1"}}',
    )
    perspective_views: int = Field(
        20,
        description="views a perspective depth model sees of a panorama: 6 (a cube with "
        "overlap), 20 (icosahedral tangent images) or 80 (the icosahedron subdivided once)",
    )
    perspective_fov_deg: float | None = Field(
        None,
        gt=0,
        lt=180,
        description="their horizontal field of view, degrees (None: 110 for 6, 90 for 20, "
        "55 for 80)",
    )
    perspective_view_size: int = Field(
        384,
        ge=16,
        le=4096,
        description="their size in pixels, square, where the model's input size is dynamic "
        "(a model of fixed size gets its own)",
    )
    perspective_depth_height: int = Field(
        1024,
        ge=16,
        le=4096,
        description="rows of the equirectangular depth the views are blended into (columns: "
        "twice as many), before it is rotated back onto the input",
    )
    views_model: str = Field(
        DEFAULT_VIEWS_MODEL,
        description="the views model's manifest name (a second opinion on the axis, from "
        "pinhole views that see objects); empty: AxisUp alone",
    )
    max_upload_bytes: int = Field(50_000_000, description="larger uploads get 413")
    max_width: int = Field(12000, description="wider images get 413 (read from the header)")
    max_height: int = Field(6000, description="taller images get 413 (read from the header)")
    upright_threads: int = Field(
        1,
        description="ONNX Runtime intra-op threads of the upright sessions (0: all cores); "
        "the 320x160 model is too small to gain from a second one",
    )
    depth_threads: int = Field(
        1,
        description="ONNX Runtime intra-op threads of the depth session (0: all cores); "
        "with one, concurrent requests use the other core",
    )
    depth_views: int | None = Field(
        None,
        description="test-time views of the depth model (1 the image; 2 and its mirror; 4 and "
        "their half turns), geometric mean; None: the manifest's. GET /models shows the served one",
    )
    image_threads: int = Field(
        1,
        ge=0,
        description="threads one request's image resampling and OpenCV calls may use (0: all "
        "cores); the service gets its parallelism from concurrent requests",
    )
    exr_mantissa_bits: int = Field(
        12,
        ge=1,
        le=23,
        description="mantissa bits kept in depth EXR answers (23: exact float32; 12: relative "
        "precision 1.2e-4, 0.6 mm at 5 m, and a 4x smaller file)",
    )
    exr_zip_level: int = Field(
        1,
        ge=1,
        le=9,
        description="zlib level of depth EXR answers (1: fastest; OpenEXR's default 4 writes a "
        "2048x1024 depth about 25 ms slower for a 20% smaller file, bench/bench_service.py)",
    )
    exr_threads: int = Field(
        2,
        ge=0,
        description="OpenEXR's process-wide threads compressing depth EXR answers (0: the "
        "request's own thread)",
    )
    inference_workers: int = Field(3, description="requests computed at the same time")
    max_queue: int = Field(16, description="requests waiting beyond the workers before 503")
    retry_after_s: int = Field(2, description="Retry-After of a 503 when the queue is full")
    default_threshold_deg: float = Field(
        DEFAULT_THRESHOLD_DEG, description="psi: no rotation below this tilt"
    )
    camera_height_m: float = Field(
        DEFAULT_CAMERA_HEIGHT_M,
        gt=0,
        le=10,
        description="the camera's height above the floor, metres, where a /pipeline request "
        "gives none: depth in metres from the floor",
    )
    keep_location: bool = Field(
        False,
        description="carry the input's EXIF GPS position into aligned images (off: aligned "
        "images of homes are often shared, and where a home is should not leak with them)",
    )
    api_key: SecretStr | None = Field(
        None,
        description="when set, every endpoint but /healthz and /readyz needs it in X-API-Key",
    )
    cors_origins: list[str] = Field(
        [], description="origins allowed to call the API from a browser (CORS off when empty)"
    )
    graceful_timeout_s: int = Field(
        30, ge=0, description="seconds in-flight requests may take to finish after SIGTERM"
    )
    job_dir: Path = Field(
        Path(tempfile.gettempdir()) / "upright360-jobs",
        description="where video jobs keep their files (the upload, the levelled video, the "
        "track); share it between replicas that share jobs. A tmpfs in docker-compose.yml",
    )
    max_video_bytes: int = Field(
        1_000_000_000, ge=1, description="larger video uploads get 413 upload_too_large"
    )
    max_video_width: int = Field(7680, ge=1, description="wider video frames get 413")
    max_video_height: int = Field(3840, ge=1, description="taller video frames get 413")
    max_video_seconds: float = Field(1800.0, gt=0, description="longer videos get 413")
    max_video_frames: int = Field(108_000, ge=1, description="videos of more frames get 413")
    max_video_jobs: int = Field(
        4, ge=1, description="video jobs queued or running (in job_dir) before 429 queue_full"
    )
    video_workers: int = Field(
        1, ge=1, description="videos levelled at the same time, each in a worker process"
    )
    job_ttl_s: int = Field(
        3600,
        ge=1,
        description="a finished job's files are deleted this long after it finishes (or at "
        "DELETE /jobs/{id})",
    )
    video_stall_s: int = Field(
        300, ge=10, description="a job whose worker reports no progress this long is ended"
    )
    video_codec: str = Field(
        "h264", pattern=f"^({'|'.join(ENCODERS)})$", description="the default output codec"
    )
    video_crf: int | None = Field(
        None,
        ge=0,
        le=51,
        description="the default constant rate factor (None: 18 for h264, 20 for h265)",
    )
    video_preset: str = Field(
        DEFAULT_PRESET, pattern=f"^({'|'.join(PRESETS)})$", description="the encoder's preset"
    )
    video_threads: int = Field(
        0,
        ge=0,
        description="threads of a video worker's frame rotation and of FFmpeg (0: all cores)",
    )
    prometheus_multiproc_dir: Path | None = Field(
        None,
        validation_alias=AliasChoices("PROMETHEUS_MULTIPROC_DIR"),
        description="set by 'upright360 serve --workers N': where the workers' metrics meet",
    )

    @field_validator("perspective_views")
    @classmethod
    def _a_view_set(cls, views: int) -> int:
        if views not in VIEW_COUNTS:
            raise ValueError(f"perspective_views must be one of {VIEW_COUNTS}")
        return views

    def providers(self) -> Providers:
        """The execution providers of every model, with their options."""
        return Providers(tuple(self.execution_providers), self.provider_options)

    def perspective(self) -> PerspectiveOptions:
        """How perspective depth models see a panorama."""
        return PerspectiveOptions(
            self.perspective_views,
            self.perspective_fov_deg,
            self.perspective_view_size,
            self.perspective_depth_height,
            self.image_threads,
        )

    def model_names(self) -> ModelNames:
        """The manifests behind the API's model choices."""
        return ModelNames(
            self.upright_model,
            self.angles_model,
            self.axis_model,
            self.depth_model,
            self.views_model,
        )

    def load_engine(
        self,
        upright_threads: int = 1,
        depth_threads: int = 1,
        image_threads: int = 1,
        with_depth: bool = True,
    ) -> Engine:
        """The engine of these settings' models (the depth models among them, with
        ``with_depth``), execution providers and perspective views; ``ValueError`` naming a
        missing file or provider (``Engine.load``)."""
        return Engine.load(
            self.models_dir,
            self.model_names(),
            upright_threads,
            depth_threads,
            image_threads,
            with_depth=with_depth,
            depth_views=self.depth_views,
            depth_models=self.depth_models,
            providers=self.providers(),
            perspective=self.perspective(),
        )

    def decode_limits(self) -> DecodeLimits:
        """The largest image decoded, from ``max_width`` and ``max_height``."""
        return DecodeLimits(self.max_width, self.max_height)

    def video_limits(self) -> VideoLimits:
        """The largest video read, from the ``max_video_*`` settings."""
        return VideoLimits(
            self.max_video_width,
            self.max_video_height,
            self.max_video_seconds,
            self.max_video_frames,
        )
