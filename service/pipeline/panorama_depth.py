"""Any depth model's depth of a panorama: the 360 adapter for perspective models, and the shift
of affine panorama models.

``load_depth_model`` turns a depth manifest into what the pipeline runs:

- an equirectangular model known up to a scale at most (the bundled one): its
  ``inference.depth.DepthEstimator`` as it is;
- an equirectangular model with an affine output: ``AffinePanorama``, its output's shift
  found from the floor (``pipeline.view_alignment``), then depth along the ray;
- a perspective model: ``PerspectiveDepth``. The gravity-aligned panorama is cut into the
  upright views of a ``geometry.view_sets.ViewSet`` (a cube with overlap or icosahedral
  tangent images; number, field of view and size from ``PerspectiveOptions``); the model runs
  on each (with its intrinsics where the manifest asks); each view's output becomes a value
  along the ray, the views' unknown scales and shifts are solved jointly on their overlaps
  (``view_alignment.align_views``), and the views are blended with feathered weights into an
  equirectangular depth of ``output_height`` rows (``view_sets.blend``).

Each answers ``predict_model_size`` (the depth of the panorama as given, which the pipeline
gives gravity-aligned) and ``predict`` (at the panorama's size), like the ``DepthEstimator``.
A metric model keeps its scale; a relative one is scaled from the floor by the pipeline
(``pipeline.metric``).
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from service.geometry import sphere, view_sets
from service.geometry.planes import grid_directions
from service.geometry.view_sets import DEFAULT_FOV_DEG, ViewSet
from service.inference.depth import (
    DepthEstimator,
    DepthPrediction,
    DepthSession,
    PerspectiveEstimator,
    at_input_size,
)
from service.inference.manifest import ModelManifest, depth_output
from service.inference.sessions import CPU, Providers
from service.io import pixels
from service.pipeline.view_alignment import align_views


@dataclass(frozen=True)
class PerspectiveOptions:
    """How a perspective model sees a panorama: ``views`` of the set (6: a cube, 20: the
    icosahedron's tangent images, 80: those of its once-subdivided faces), their horizontal
    field of view (None: the set's default, ``view_sets.DEFAULT_FOV_DEG``), their size in
    pixels where the model's is dynamic, the rows of the blended depth (columns: twice as
    many) and the threads blending uses (0: all cores)."""

    views: int = 20
    fov_deg: float | None = None
    view_size: int = 384
    output_height: int = 1024
    threads: int = 1


def ray_factor(session: DepthSession, cosines: np.ndarray | None) -> np.ndarray | float:
    """k of ``view_alignment``: a model output times k is a value along the ray. For a planar
    output, the ``cosines`` of the rays to the optical axis (inverse depth) or their inverse
    (depth); 1 for an output along the ray."""
    if session.output.distance == "ray" or cosines is None:
        return 1.0
    return cosines if session.output.inverse else 1.0 / cosines


def up_components(directions: np.ndarray, up: np.ndarray | None) -> np.ndarray:
    """The cosine of each of ``directions`` (..., 3) to the world's ``up`` (None: +z)."""
    if up is None or np.allclose(up, sphere.UP):
        return directions[..., 2]
    return directions @ np.asarray(up, directions.dtype)


class Adapter:
    """What the adapters share: the depth model they adapt (``estimator``), its manifest,
    metric flag and unit, and ``predict`` at a panorama's size."""

    def __init__(self, estimator: DepthSession) -> None:
        self.estimator = estimator
        self.manifest = estimator.manifest
        self.metric = estimator.metric

    @property
    def unit(self) -> str:
        return self.estimator.unit

    def predict_model_size(
        self, image: np.ndarray, pool: Executor | None = None, up: np.ndarray | None = None
    ) -> DepthPrediction:
        raise NotImplementedError

    def predict(self, image: np.ndarray, pool: Executor | None = None) -> DepthPrediction:
        """Depth of a panorama at its own size, no alignment (``at_input_size``)."""
        return at_input_size(self.predict_model_size(image, pool), image.shape[:2])


class PerspectiveDepth(Adapter):
    """A perspective depth model made a panorama depth model (module docstring)."""

    def __init__(self, estimator: PerspectiveEstimator, options: PerspectiveOptions) -> None:
        super().__init__(estimator)
        self.estimator: PerspectiveEstimator = estimator
        self.options = options
        fov = DEFAULT_FOV_DEG[options.views] if options.fov_deg is None else options.fov_deg
        self.view_set = ViewSet(options.views, fov, *estimator.view_hw(options.view_size))
        self.factor = ray_factor(estimator, self.view_set.ray_cosines)
        self.output_hw = (options.output_height, 2 * options.output_height)

    def predict_model_size(
        self, image: np.ndarray, pool: Executor | None = None, up: np.ndarray | None = None
    ) -> DepthPrediction:
        """Depth along the ray of a panorama at ``output_height``, its ``alignment`` the
        views' (``view_alignment.ViewAlignment``); ``image``: the panorama the views were
        cut from. ``up``: the world's up in the panorama's frame (None: +z, aligned)."""
        views = self.view_set
        cut, source = view_sets.cut_views(pixels.to_rgb8(image), views, self.options.threads)
        raw = self.estimator.run(cut, views.fov_deg, pool)
        alignment = align_views(
            raw.values,
            raw.usable,
            self.factor,
            up_components(views.directions, up),
            self.estimator.output.invariance,
            self.estimator.output.inverse,
            view_sets.overlaps(views),
        )
        distances = self.estimator.to_depth(raw, alignment.scales, alignment.shifts, self.factor)
        depth = view_sets.blend(
            distances.astype(np.float32),
            views,
            self.output_hw,
            raw.confidence,
            self.options.threads,
        )
        return DepthPrediction(depth, raw.inference_ms, source, alignment)

    def describe(self) -> dict[str, object]:
        views = self.view_set
        return {
            **self.estimator.describe(),
            "views": views.count,
            "view_fov_deg": views.fov_deg,
            "view_size": [views.height, views.width],
            "output_size": list(self.output_hw),
        }


class AffinePanorama(Adapter):
    """An equirectangular model whose output has an unknown shift as well as a scale: the
    shift from the floor below the camera (``view_alignment``), held at 0 without one."""

    def __init__(self, estimator: DepthEstimator) -> None:
        super().__init__(estimator)
        self.estimator: DepthEstimator = estimator

    def predict_model_size(
        self, image: np.ndarray, pool: Executor | None = None, up: np.ndarray | None = None
    ) -> DepthPrediction:
        """Depth along the ray of a panorama at the model's output size; ``up``: the world's
        up in the panorama's frame (None: +z, aligned)."""
        raw, seen = self.estimator.raw_model_size(image, pool)
        directions = grid_directions(*raw.values.shape[1:])[None]
        alignment = align_views(
            raw.values,
            raw.usable,
            1.0,
            up_components(directions, up),
            "affine",
            self.estimator.output.inverse,
        )
        depth = self.estimator.to_depth(raw, alignment.scales, alignment.shifts)[0]
        return DepthPrediction(depth.astype(np.float32), raw.inference_ms, seen, alignment)

    def describe(self) -> dict[str, object]:
        return self.estimator.describe()


DepthModel = DepthEstimator | AffinePanorama | PerspectiveDepth
"""What ``load_depth_model`` gives: a panorama's depth by ``predict_model_size``."""


def load_depth_model(
    manifest: ModelManifest,
    threads: int = 1,
    views: int | None = None,
    perspective: PerspectiveOptions | None = None,
    providers: Providers = CPU,
) -> DepthModel:
    """The depth model of a manifest (module docstring); ``threads``: its session's intra-op
    threads; ``views``: an equirectangular model's test-time views (None: its manifest's);
    ``perspective``: how a perspective model sees panoramas (None: ``PerspectiveOptions()``);
    ``providers``: ONNX Runtime's execution providers. ``ValueError`` naming the file for a
    manifest or model that cannot run."""
    if manifest.projection == "perspective":
        estimator = PerspectiveEstimator(manifest, threads, providers)
        return PerspectiveDepth(estimator, perspective or PerspectiveOptions())
    if depth_output(manifest).invariance == "affine":
        return AffinePanorama(DepthEstimator(manifest, threads, 1, providers))
    return DepthEstimator(manifest, threads, views, providers)
