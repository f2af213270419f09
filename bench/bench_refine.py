"""Benchmark of the vanishing-point refinement (``service.refine``) on synthetic panoramas.

Indoor rooms from the synthetic generator (seeds from 1000 up, disjoint from the tests' and
examples' 0..10) are tilted to a random up vector (tilt uniform in [0, ``--max-tilt``]
degrees, random azimuth); the prior v0 is the truth turned by a random 5..15 degrees in a
random direction, as a coarse CNN would give. Prints the refined error (median, p90, p99,
max), the share of accepted refinements, the prior's error, the refinement time per
1024 x 512 input (median ms, single call, after one warm-up) and the fallbacks on outdoor
scenes, a gradient and noise. The same rooms also go through the service's whole
refinement (``pipeline.upright.refine_estimate``: line detection, ``refine_upright``, and
AxisUp's choice of the axis on the aligned views, one ONNX Runtime thread): its error and
time. Timings are only valid on an otherwise idle machine.

    python bench/bench_refine.py --scenes 150
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from service import synthetic
from service.geometry import resample, sphere
from service.geometry.vanishing import detect_segments, refine_upright
from service.inference.axis import AxisClassifier
from service.pipeline.upright import refine_estimate


def random_tilt(rng: np.random.Generator, max_tilt_deg: float) -> np.ndarray:
    """An up vector with tilt uniform in [0, max_tilt_deg] and a uniform azimuth."""
    tilt = math.radians(rng.uniform(0.0, max_tilt_deg))
    azimuth = rng.uniform(-math.pi, math.pi)
    return np.array(
        [math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)]
    )


def perturb(rng: np.random.Generator, v: np.ndarray, low_deg: float, high_deg: float) -> np.ndarray:
    """``v`` turned by a random angle in [low, high] degrees about a random axis ⟂ v."""
    axis = np.cross(v, rng.normal(size=3))
    return sphere.axis_angle_matrix(axis, math.radians(rng.uniform(low_deg, high_deg))) @ v


def scene_or_none(seed: int, height: int, kind: str):
    """The generator's scene, or None where the generator itself fails (reported)."""
    try:
        return synthetic.generate(seed, height, kind=kind)
    except Exception as error:  # a generator bug must not hide the benchmark
        print(f"  generator failed on seed {seed} ({kind}): {error!r}; skipped")
        return None


def tilt_and_prior(rng: np.random.Generator, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A random true up vector and a prior 5..15 degrees off it, as a coarse CNN would give."""
    v = random_tilt(rng, max_tilt_deg)
    return v, perturb(rng, v, 5.0, 15.0)


def refined_error(rgb: np.ndarray, v: np.ndarray, v0: np.ndarray) -> tuple[bool, float]:
    """(refined, error in degrees) of the refinement of ``rgb`` tilted to ``v`` from ``v0``."""
    result = refine_upright(resample.rotate(rgb, sphere.align_rotation(v).T), v0)
    return result.refined, sphere.angular_error_deg(result.vector, v)


def timed(refine, image: np.ndarray, v0: np.ndarray):
    """(``refine(image, v0)``, its wall time in ms)."""
    start = time.perf_counter()
    result = refine(image, v0)
    return result, (time.perf_counter() - start) * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=150)
    parser.add_argument("--outdoor", type=int, default=20)
    parser.add_argument("--max-tilt", type=float, default=35.0)
    parser.add_argument("--height", type=int, default=512, help="panorama rows (W = 2H)")
    parser.add_argument("--first-seed", type=int, default=1000)
    args = parser.parse_args()
    rng = np.random.default_rng(2024)

    axis = AxisClassifier.from_models_dir(threads=1)

    def service_refinement(image: np.ndarray, v0: np.ndarray):
        return refine_estimate(v0, detect_segments(image), axis, axis.model_input(image))[0]

    errors, prior_errors, accepted, times, rejected = [], [], [], [], []
    service_errors, service_times = [], []
    for k in range(args.scenes):
        seed = args.first_seed + k
        scene = scene_or_none(seed, args.height, "indoor")
        v, v0 = tilt_and_prior(rng, args.max_tilt)
        if scene is None:
            continue
        image = resample.rotate(scene.rgb, sphere.align_rotation(v).T)
        if not times:
            service_refinement(image, v0)  # warm-up: view maps are cached per input size
        result, ms = timed(refine_upright, image, v0)
        times.append(ms)
        checked, ms = timed(service_refinement, image, v0)
        service_times.append(ms)
        service_errors.append(sphere.angular_error_deg(checked.vector, v))
        errors.append(sphere.angular_error_deg(result.vector, v))
        prior_errors.append(sphere.angular_error_deg(v0, v))
        accepted.append(result.refined)
        if not result.refined:
            rejected.append((seed, scene.params["room_shape"], result.reason))
    errors, prior_errors = np.array(errors), np.array(prior_errors)
    acc = np.array(accepted)
    print(
        f"indoor scenes: {len(errors)} at {2 * args.height}x{args.height}, tilt <= "
        f"{args.max_tilt:g} deg, prior 5..15 deg off (median {np.median(prior_errors):.2f})"
    )
    print(f"accepted refinements: {acc.mean():.1%} ({acc.sum()}/{len(acc)})")
    for name, sel in (("all scenes", np.ones_like(acc)), ("accepted only", acc)):
        e = errors[sel]
        if len(e):
            print(
                f"error {name:13s} median {np.median(e):.3f}  p90 {np.percentile(e, 90):.3f}  "
                f"p99 {np.percentile(e, 99):.3f}  max {e.max():.3f} deg"
            )
    for seed, shape, reason in rejected:
        print(f"  kept v0: seed {seed} ({shape}): {reason}")
    print(
        f"time per {2 * args.height}x{args.height} input: median {np.median(times):.1f} ms, "
        f"p90 {np.percentile(times, 90):.1f} ms"
    )
    print(
        f"with AxisUp's choice ({axis.manifest.name}): error median "
        f"{np.median(service_errors):.3f}, p99 {np.percentile(service_errors, 99):.3f} deg; "
        f"time median {np.median(service_times):.1f} ms, "
        f"p90 {np.percentile(service_times, 90):.1f} ms"
    )

    outdoor = []
    for k in range(args.outdoor):
        scene = scene_or_none(args.first_seed + k, args.height, "outdoor")
        v, v0 = tilt_and_prior(rng, args.max_tilt)
        if scene is not None:
            outdoor.append(refined_error(scene.rgb, v, v0))
    if outdoor:
        refined = [e for r, e in outdoor if r]
        print(
            f"outdoor scenes: {len(outdoor)}, refined {len(refined)}"
            + (
                f" (error median {np.median(refined):.3f}, max {max(refined):.3f} deg)"
                if refined
                else ""
            )
        )
    bare = []  # outdoor scenes without any prism (buildings, trees, poles, road): ground, sky
    for k in range(args.outdoor):
        described = synthetic.describe(args.first_seed + k, "outdoor")
        image = synthetic.render(dataclasses.replace(described, prisms=[], spheres=[]), args.height)
        v, v0 = tilt_and_prior(rng, args.max_tilt)
        bare.append(refined_error(image.rgb, v, v0))
    if bare:
        refined = [e for r, e in bare if r]
        print(
            f"outdoor scenes with all objects removed (ground and sky): {len(bare)}, "
            f"refined {len(refined)}"
            + (f" (errors {', '.join(f'{e:.2f}' for e in refined)} deg)" if refined else "")
        )
    h = args.height
    gradient = np.repeat(np.linspace(0, 255, 2 * h, dtype=np.uint8)[None], h, axis=0)
    noise = np.random.default_rng(0).integers(0, 256, (h, 2 * h, 3), dtype=np.uint8)
    for name, image in (("gradient", gradient), ("noise", noise)):
        result = refine_upright(image, [0.1, 0.2, 1.0])
        print(f"{name}: refined={result.refined} ({result.reason})")


if __name__ == "__main__":
    main()
