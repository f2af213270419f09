"""The engine: the loaded models and their thread pools; a decoded panorama and options in,
one typed result with its own timings out.

The HTTP routes, the command line (in-process and batch) and the evaluation commands all call
it, so they cannot drift. Model choices are the API's names (``vectorup``, ``anglesup``),
mapped to manifests once, here; depth models are chosen by name too (``depth_model``): the
default one and any others loaded (``pipeline.panorama_depth``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from service.errors import InputError
from service.geometry import resample, sphere
from service.inference.axis import DEFAULT_AXIS_MODEL, AxisClassifier
from service.inference.calibration import ConfidenceCalibration
from service.inference.depth import DepthPrediction
from service.inference.manifest import (
    DEFAULT_MODELS_DIR,
    DEFAULT_UPRIGHT_MODEL,
    load_manifest,
    manifest_path,
)
from service.inference.sessions import CPU, DEFAULT_PROVIDERS, Providers, provider_names
from service.inference.upright import UprightEstimator
from service.inference.views import DEFAULT_VIEWS_MODEL, ViewJudge
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG, PipelineResult, run_pipeline
from service.pipeline.metric import DEFAULT_CAMERA_HEIGHT_M
from service.pipeline.orientation import DEFAULT_ORIENTATION, centred_on, orientation_prior
from service.pipeline.panorama_depth import DepthModel, PerspectiveOptions, load_depth_model
from service.pipeline.photo_sphere import DEFAULT_METADATA_USE, MetadataPose
from service.pipeline.upright import UprightResult, estimate_upright

UPRIGHT_CHOICES = ("vectorup", "anglesup")


@dataclass(frozen=True)
class ModelNames:
    """Manifest names (files ``<name>.json`` in the models folder) behind each choice;
    ``views`` empty: no second opinion on the axis."""

    vectorup: str = DEFAULT_UPRIGHT_MODEL
    anglesup: str = "upright-angles"
    axis: str = DEFAULT_AXIS_MODEL
    depth: str = "depth"
    views: str = DEFAULT_VIEWS_MODEL


@dataclass(frozen=True)
class UprightOptions:
    """How to estimate the up vector: which model, test-time augmentation, the lines, the
    orientation prior (``pipeline.orientation``: ``upright`` or ``any``) and the use of a pose
    in the file's metadata (``pipeline.photo_sphere``: ``prior``, ``use`` or ``ignore``)."""

    model: str = "vectorup"
    augment: bool = True
    refine: bool = True
    orientation: str = DEFAULT_ORIENTATION
    metadata: str = DEFAULT_METADATA_USE


@dataclass(frozen=True)
class PipelineOptions:
    """The depth pipeline's options; ``vector``: the caller's up vector (e.g. an IMU's),
    which skips the estimate; ``camera_height_m``: the camera's height above the floor,
    metres, for depth in metres from the floor (``pipeline.metric``; None: relative depth);
    ``depth_model``: the name of a loaded depth model (None: the default one)."""

    upright: UprightOptions = field(default_factory=UprightOptions)
    threshold_deg: float = DEFAULT_THRESHOLD_DEG
    derotate: bool = True
    vector: np.ndarray | None = None
    camera_height_m: float | None = DEFAULT_CAMERA_HEIGHT_M
    depth_model: str | None = None


def depth_model_name(entry: str) -> str:
    """The name a depth model is chosen by: its manifest's file name without ``.json``
    (an entry of the settings is a manifest name in the models folder, or a path)."""
    return Path(entry).name.removesuffix(".json")


def depth_manifest_path(models_dir: str | Path, entry: str) -> Path:
    """The manifest behind a settings entry: a path to a ``.json`` file, or a name in
    ``models_dir``."""
    if entry.endswith(".json"):
        return Path(entry)
    return manifest_path(models_dir, entry)


def parse_upright_vector(text: str | None) -> np.ndarray | None:
    """A caller's up vector ``"x,y,z"`` (any length, normalised), or None;
    ``InputError("invalid_upright")`` if malformed."""
    if text is None:
        return None
    try:
        return sphere.as_unit_vector([float(x) for x in text.split(",")])
    except ValueError as exc:
        raise InputError("invalid_upright", f"upright must be 'x,y,z': {exc}") from exc


class Engine:
    """Upright estimators by choice name, the AxisUp that decides their axis and sign (needed
    for the refinement) and the views model that gives a second opinion on it (optional), depth
    models by name (``depth``: the default one, named ``default_depth``; ``depth_models``:
    others), the confidence calibration (loaded from ``confidence.json`` beside the models
    when there is one), the execution providers the sessions run on, and the threads they use.

    ``image_threads``: threads of one full-size resampling (0: all cores). The engine's two
    helper threads detect a request's line segments while the CNN runs, and run the second half
    of its batches of views. ``close`` ends them.
    """

    def __init__(
        self,
        upright: Mapping[str, UprightEstimator],
        axis: AxisClassifier | None,
        depth: DepthModel | None = None,
        image_threads: int = 1,
        calibration: ConfidenceCalibration | None = None,
        depth_models: Mapping[str, DepthModel] | None = None,
        default_depth: str = "depth",
        providers: Sequence[str] = DEFAULT_PROVIDERS,
        views: ViewJudge | None = None,
    ) -> None:
        self.upright = dict(upright)
        self.axis = axis
        self.views = views
        self.calibration = calibration
        self.default_depth = default_depth
        self.depth_models = {**({default_depth: depth} if depth else {}), **(depth_models or {})}
        self.providers = tuple(providers)
        self.image_threads = image_threads
        # two helper threads for the work inside one request: the line detection's parts, the
        # halves of a batch of CNN views
        self._helpers = ThreadPoolExecutor(max_workers=2, thread_name_prefix="upright360-help")

    @classmethod
    def load(
        cls,
        models_dir: str | Path = DEFAULT_MODELS_DIR,
        names: ModelNames | None = None,
        upright_threads: int = 1,
        depth_threads: int = 1,
        image_threads: int = 1,
        with_depth: bool = True,
        depth_views: int | None = None,
        depth_models: Sequence[str] = (),
        providers: Providers = CPU,
        perspective: PerspectiveOptions | None = None,
    ) -> Engine:
        """Load every model of ``names`` from ``models_dir``, and the further depth models
        ``depth_models`` (manifest names in ``models_dir`` or paths, ``depth_manifest_path``);
        ``ValueError`` naming the file that is missing or unreadable, or the execution
        provider of ``providers`` that this onnxruntime lacks. Every manifest and model file
        is checked for presence before any session is made, so a missing one stops a start at
        once. ``depth_views``: an
        equirectangular depth model's test-time views (None: its manifest's);
        ``perspective``: how perspective depth models see a panorama."""
        names = names or ModelNames()
        providers = Providers(provider_names(providers.names), providers.options)
        wanted = [*UPRIGHT_CHOICES, "axis", *(["views"] if names.views else [])]
        manifests = {
            choice: load_manifest(manifest_path(models_dir, getattr(names, choice)))
            for choice in wanted
        }
        entries = [names.depth, *depth_models] if with_depth else []
        depth_manifests = {}
        for entry in entries:
            name = depth_model_name(entry)
            if name in depth_manifests:
                raise ValueError(f"two depth models are named {name!r}")
            depth_manifests[name] = load_manifest(depth_manifest_path(models_dir, entry))
        for manifest in [*manifests.values(), *depth_manifests.values()]:
            if not manifest.path.is_file():
                raise ValueError(f"model file not found: {manifest.path}")
        upright = {
            c: UprightEstimator(manifests[c], upright_threads, providers) for c in UPRIGHT_CHOICES
        }
        axis = AxisClassifier(manifests["axis"], upright_threads, providers)
        views = ViewJudge(manifests["views"], upright_threads, providers) if names.views else None
        calibration = ConfidenceCalibration.beside_models(models_dir)
        perspective = perspective or PerspectiveOptions(threads=image_threads)
        loaded = {
            name: load_depth_model(manifest, depth_threads, depth_views, perspective, providers)
            for name, manifest in depth_manifests.items()
        }
        default = depth_model_name(names.depth)
        depth = loaded.pop(default, None)
        return cls(
            upright,
            axis,
            depth,
            image_threads,
            calibration,
            loaded,
            default,
            providers.names,
            views,
        )

    def estimator(self, choice: str) -> UprightEstimator:
        """The upright estimator behind a choice name; ``ValueError`` for an unknown one."""
        if choice not in self.upright:
            raise ValueError(f"model must be one of {sorted(self.upright)}. Got {choice!r}.")
        return self.upright[choice]

    def estimate_upright(
        self,
        image: np.ndarray,
        options: UprightOptions | None = None,
        model_input: np.ndarray | None = None,
        pose: MetadataPose | None = None,
        valid: np.ndarray | None = None,
    ) -> UprightResult:
        """f_u(I) of a decoded H x 2H panorama (``pipeline.upright.estimate_upright``);
        ``model_input``: the image at the model's input size, if the caller has it; ``pose``:
        the file's, the prior's centre unless ``options.metadata`` is ``ignore``; ``valid``:
        the captured pixels of a partial panorama (None: all)."""
        options = options or UprightOptions()
        prior = orientation_prior(options.orientation)
        if pose is not None and options.metadata != "ignore":
            prior = centred_on(prior, pose.vector)
        return estimate_upright(
            image,
            self.estimator(options.model),
            self.axis,
            options.augment,
            options.refine,
            model_input=model_input,
            pool=self._helpers,
            calibration=self.calibration,
            orientation=prior,
            valid=valid,
            views_model=self.views,
        )

    def estimate_depth(
        self, image: np.ndarray, valid: np.ndarray | None = None, depth_model: str | None = None
    ) -> DepthPrediction:
        """Depth of the panorama as given (no alignment), at its own size, by the depth model
        named ``depth_model`` (None: the default); ``valid``: the captured pixels of a partial
        panorama, the depth 0 elsewhere."""
        prediction = self.depth_model(depth_model).predict(image, self._helpers)
        if valid is None:
            return prediction
        return replace(prediction, depth=prediction.depth * valid)

    def upright_source(
        self, options: UprightOptions, vector: np.ndarray | None, pose: MetadataPose | None
    ) -> tuple[np.ndarray | None, str]:
        """The vector to use without an estimate and where it comes from: the caller's
        (``request``), the file's pose with ``metadata=use`` (``metadata``), or (None,
        ``image``): estimate it."""
        if vector is not None:
            return vector, "request"
        if pose is not None and options.metadata == "use":
            return pose.vector, "metadata"
        return None, "image"

    def answer_upright(
        self,
        image: np.ndarray,
        options: UprightOptions,
        pose: MetadataPose | None = None,
        valid: np.ndarray | None = None,
    ) -> tuple[np.ndarray, UprightResult | None]:
        """/upright's vector and its estimate: the file's ``pose`` as it is under
        ``metadata=use`` (no estimate: None), else ``estimate_upright``'s."""
        v, _ = self.upright_source(options, None, pose)
        if v is not None:
            return v, None
        result = self.estimate_upright(image, options, pose=pose, valid=valid)
        return result.vector, result

    def run_pipeline(
        self,
        image: np.ndarray,
        options: PipelineOptions | None = None,
        pose: MetadataPose | None = None,
        valid: np.ndarray | None = None,
    ) -> PipelineResult:
        """D = R^-1(f_d(R(I, f_u(I))), f_u(I)) (``pipeline.depth.run_pipeline``); ``pose``:
        the file's (``estimate_upright``, ``upright_source``); ``valid``: the captured pixels
        of a partial panorama, the depth 0 elsewhere."""
        options = options or PipelineOptions()
        depth_model = self.depth_model(options.depth_model)
        result = None
        v, source = self.upright_source(options.upright, options.vector, pose)
        if v is None:
            result = self.estimate_upright(image, options.upright, pose=pose, valid=valid)
            v = result.vector
        return run_pipeline(
            image,
            v,
            depth_model,
            options.threshold_deg,
            options.derotate,
            result,
            self.image_threads,
            self._helpers,
            options.camera_height_m,
            source,
            valid,
            options.depth_model or self.default_depth,
        )

    def align(self, image: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The panorama rotated so that its up vector ``v`` points up: rotate(I, Q(v))."""
        return resample.rotate(image, sphere.align_rotation(v), threads=self.image_threads)

    def align_answer(
        self, image: np.ndarray, v: np.ndarray, result: UprightResult | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The panorama aligned with an answer's vector ``v`` and the aligned image's up
        vector (+z); where its estimate ``result`` abstained, the panorama as it is (as
        ``/pipeline`` leaves it) and None (its up vector unknown)."""
        if result is not None and result.abstained:
            return image, None
        return self.align(image, v), sphere.UP.copy()

    def warm_up(self) -> None:
        """One small pass through every model (the first call of a session is slow)."""
        blank = np.zeros((64, 128, 3), np.uint8)
        for estimator in self.upright.values():
            estimator.estimate(blank)
        if self.axis is not None:
            self.axis.decide(blank)
        if self.views is not None:
            self.views.judge(blank, np.eye(3))
        for model in self.depth_models.values():
            model.predict(blank)

    def manifests(self) -> dict[str, dict]:
        """The loaded models' manifests by choice name (and ``depth``, the default depth
        model's, its ``output.views`` the views served, which a setting may have changed);
        ``depth_models``: every depth model by name with what it is (``describe``: projection,
        kind, invariance, metric, size, providers) and its manifest; ``execution_providers``:
        the providers the sessions were asked to run on, in order."""
        out = {name: e.manifest.to_json() for name, e in self.upright.items()}
        if self.axis is not None:
            out["axis"] = self.axis.manifest.to_json()
        if self.views is not None:
            out["views"] = self.views.manifest.to_json()
        if self.depth is not None:
            depth = self.depth.manifest.to_json()
            views = self.depth.describe().get("views", 1)
            out["depth"] = {**depth, "output": {**depth["output"], "views": views}}
        out["depth_models"] = {
            name: {
                **model.describe(),
                "default": name == self.default_depth,
                "manifest": model.manifest.to_json(),
            }
            for name, model in self.depth_models.items()
        }
        out["execution_providers"] = list(self.providers)
        return out

    def depth_unit(self, depth_model: str | None = None) -> str:
        """The unit of the depth model named ``depth_model`` (None: the default)."""
        return self.depth_model(depth_model).unit

    @property
    def depth(self) -> DepthModel | None:
        """The default depth model, or None without one."""
        return self.depth_models.get(self.default_depth)

    def depth_model(self, name: str | None = None) -> DepthModel:
        """The depth model named ``name`` (None: the default); ``InputError``
        (``unknown_depth_model``) for a name not loaded, ``ValueError`` without any."""
        if not self.depth_models:
            raise ValueError("this engine was loaded without a depth model")
        name = self.default_depth if name is None else name
        if name not in self.depth_models:
            raise InputError(
                "unknown_depth_model",
                f"depth_model must be one of {sorted(self.depth_models)}. Got {name!r}.",
            )
        return self.depth_models[name]

    def close(self) -> None:
        """End the engine's threads (waits for work in progress)."""
        self._helpers.shutdown(wait=True)
