"""What the user sees of the depth: holes in the glTF mesh, and whether upsampling the model's
depth guided by the image's edges would pay.

Held-out synthetic rooms, tilted by a handheld amount (``poses.handheld_poses``), go through
the service's pipeline with the bundled depth model and their true up vector, and through
the same mesh grid as their exact depth (the default 256 columns). With the scene's own
surfaces as the truth (which surface each vertex's ray hits), for the mesh's rule now
(``depth_edges``: a jump breaks the surfaces on both sides) and the rule before it (any two
neighbours more than 8% apart): the share of edges within one surface that are cut (false
holes) and the share of edges between two surfaces clearly apart (over 15%) that are left
whole (sheets), of the exact depth, of the bundled model's and of a sharp perspective model's
(the affine perspective oracle of ``tests/oracle_models.py`` on 20 views of the depth-coded
room).

Then the upsampling: the model's depth at its own size (512 x 256, aligned frame) brought to
the panorama's size by the service's depth-safe bilinear resampling, and by a guided filter
of its log on the aligned image's grey levels (He et al.; radius and eps varied), each
against the room's exact depth: Abs Rel over every pixel and over the pixels within 3 of an
occlusion (after one scale per panorama), and the mesh's sheets and false holes.

    python -m bench.bench_depth_edges [--rooms 20] [--height 512]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from service.evaluation import poses
from service.evaluation.depth_metrics import image_metrics
from service.geometry import resample, sphere
from service.geometry.depth_edges import MAX_DEPTH_RATIO, depth_jumps
from service.geometry.mesh import DEFAULT_COLUMNS, grid_depth
from service.inference.depth import resample_depth
from service.io import pixels
from service.pipeline.engine import Engine, PipelineOptions
from service.synthetic import describe, raycast, render
from tests.oracle_models import encode_depth, oracle_model

FIRST_SEED = 4_000_400
GUIDES = ((4, 1e-3), (8, 1e-3), (8, 1e-2))  # (radius in pixels, eps on grey levels in 0..1)


def guided_filter(guide: np.ndarray, source: np.ndarray, radius: int, eps: float) -> np.ndarray:
    """He et al.'s guided filter of ``source`` (float) by the grey ``guide`` (0..1)."""
    size = (2 * radius + 1, 2 * radius + 1)

    def box(x: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(x, -1, size, borderType=cv2.BORDER_REFLECT)

    mean_i, mean_p = box(guide), box(source)
    covariance = box(guide * source) - mean_i * mean_p
    variance = box(guide * guide) - mean_i * mean_i
    a = covariance / (variance + eps)
    b = mean_p - a * mean_i
    return box(a) * guide + box(b)


def edge_rates(
    depth: np.ndarray,
    truth: np.ndarray,
    surface: np.ndarray,
    rules: tuple[str, ...] = ("now", "8%"),
) -> dict[str, tuple[int, int]]:
    """(count, of) of false holes and of sheets of ``depth`` on the default mesh grid, by
    each of ``rules`` (``now``: ``depth_edges``; ``8%``: the ratio rule before), the scene's
    exact ``truth`` and ``surface`` (same frame) saying where the room is whole."""
    rows = DEFAULT_COLUMNS // 2

    def grid(x: np.ndarray) -> np.ndarray:
        return grid_depth(x, rows, DEFAULT_COLUMNS)[:, :-1]

    d, t, s = grid(depth), grid(truth), grid(surface)
    changes = (s != np.roll(s, -1, 1), s[:-1] != s[1:])
    pairs = ((d, np.roll(d, -1, 1)), (d[:-1], d[1:]))
    true_pairs = ((t, np.roll(t, -1, 1)), (t[:-1], t[1:]))
    out = {f"{kind} {rule}": (0, 0) for kind in ("false holes", "sheets") for rule in rules}
    for jumps, change, (a, b), (ta, tb) in zip(
        depth_jumps(d), changes, pairs, true_pairs, strict=True
    ):
        occlusion = change & (np.maximum(ta, tb) > 1.15 * np.minimum(ta, tb))
        cuts = {"now": jumps, "8%": np.fmax(a, b) > MAX_DEPTH_RATIO * np.fmin(a, b)}
        for rule in rules:
            add(out, {
                f"false holes {rule}": ((cuts[rule] & ~change).sum(), (~change).sum()),
                f"sheets {rule}": ((~cuts[rule] & occlusion).sum(), occlusion.sum()),
            })  # fmt: skip
    return out


def near_occlusions(depth: np.ndarray, surface: np.ndarray, reach: int = 3) -> np.ndarray:
    """Pixels within ``reach`` of a neighbour on another surface more than 15% apart."""
    edge = np.zeros(depth.shape, bool)
    for axis in (0, 1):
        other_d, other_s = np.roll(depth, -1, axis), np.roll(surface, -1, axis)
        step = (surface != other_s) & (
            np.maximum(depth, other_d) > 1.15 * np.minimum(depth, other_d)
        )
        edge |= step | np.roll(step, 1, axis)
    kernel = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    return cv2.dilate(edge.astype(np.uint8), kernel).astype(bool)


def add(total: dict, part: dict) -> None:
    """Sum ``part``'s (count, of) into ``total``'s, key by key."""
    for key, (count, of) in part.items():
        c, o = total.get(key, (0, 0))
        total[key] = (c + int(count), o + int(of))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=20)
    parser.add_argument("--height", type=int, default=512)
    args = parser.parse_args()
    oracle = oracle_model(Path(tempfile.mkdtemp(prefix="upright360-oracle-")), "oracle")
    engine = Engine.load(depth_models=[str(oracle)])
    vectors = poses.handheld_poses(args.rooms, 1, 23)[0]
    exact, model, views = {}, {}, {}
    upsampled: dict[str, list[tuple[float, float]]] = {}
    for k in range(args.rooms):
        scene_description = describe(FIRST_SEED + k, "indoor")
        scene = render(scene_description, args.height)
        hits = raycast.cast(scene_description, args.height)
        v = vectors[k]
        tilt = sphere.align_rotation(v).T
        tilted = resample.rotate(scene.rgb, tilt)
        result = engine.run_pipeline(tilted, PipelineOptions(vector=v, threshold_deg=0.0))
        # the scene's truth in the aligned frame (the upright room) and in the input's
        truth_aligned, surface_aligned = scene.depth, hits.surface
        add(exact, edge_rates(truth_aligned, truth_aligned, surface_aligned))
        add(model, edge_rates(result.aligned_depth, truth_aligned, surface_aligned))
        coded = encode_depth(resample.rotate_depth(truth_aligned, tilt))
        options = PipelineOptions(vector=v, threshold_deg=0.0, depth_model="oracle")
        sharp = engine.run_pipeline(coded, options).aligned_depth
        add(views, edge_rates(sharp, truth_aligned, surface_aligned))
        small = result.model_depth  # the model's, aligned frame, model size (scaled)
        band = near_occlusions(truth_aligned, surface_aligned)
        grey = pixels.to_rgb8(result.aligned_image).astype(np.float32).mean(axis=2) / 255.0
        plain = resample_depth(small, np.eye(3), truth_aligned.shape)
        candidates = {"depth-safe bilinear (shipped)": plain}
        log_plain = np.log(np.maximum(plain, 1e-3)).astype(np.float32)
        for radius, eps in GUIDES:
            guided = np.exp(guided_filter(grey, log_plain, radius, eps)).astype(np.float32)
            candidates[f"guided r={radius} eps={eps:g}"] = np.where(plain > 0, guided, 0.0)
        for name, depth in candidates.items():
            everywhere = image_metrics(depth, truth_aligned)["abs_rel"]
            masked = np.where(band, truth_aligned, 0.0)
            at_edges = image_metrics(depth, masked)["abs_rel"]
            upsampled.setdefault(name, []).append((everywhere, at_edges))
            if name.startswith("guided"):
                rates = edge_rates(depth, truth_aligned, surface_aligned, ("now",))
                add(model, {f"{key} ({name})": value for key, value in rates.items()})
    print(f"{args.rooms} synthetic rooms ({2 * args.height}x{args.height}), mesh of "
          f"{DEFAULT_COLUMNS} columns, the truth from the scene's surfaces")  # fmt: skip
    for label, rates in (
        ("exact depth", exact),
        ("the bundled model's depth", model),
        ("the perspective oracle's depth (20 views)", views),
    ):
        for key, (count, of) in rates.items():
            print(f"  {label}: {key}: {count}/{of} = {100 * count / max(of, 1):.2f}%")
    print("upsampling the model's depth (aligned frame), Abs Rel after one scale per panorama:")
    for name, values in upsampled.items():
        everywhere, at_edges = np.mean(values, axis=0)
        print(f"  {name}: every pixel {everywhere:.4f}, within 3 px of an occlusion {at_edges:.4f}")


if __name__ == "__main__":
    main()
