"""A horizon fit for line-free outdoor scenes, tried against the CNN's answer and not shipped.

For each column, the strongest bright-over-dark step (sky above ground) within ``BAND_DEG``
of the horizon of the CNN's answer; a great circle through those points by RANSAC (inliers
within ``INLIER_DEG``), refitted to its inliers; its normal, signed like the answer, is the
fit's up vector. Run on the outdoor panoramas of the training split's two folds (fit and
selection; the validation split is not read), each level (a random yaw and mirror) and at two
handheld tilts, through the service's estimate; only the views it answers without lines
count. Printed per fold: the shares under 5 degrees of the truth of the CNN's answer and of
the fit, over all such views and over those whose fit holds at least ``GATE`` of its points.

    python -m bench.horizon_fit --images ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
import math

import cv2
import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.io import codecs, pixels
from service.pipeline.engine import Engine

BAND_DEG = 25.0
INLIER_DEG = 1.5
MIN_STEP = 8.0  # grey levels: a weaker step in a column is no horizon point
GATE = 0.35  # inlier share, chosen by eye on the fit fold
FIT_HEIGHT = 128


def horizon_points(rgb: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """(N, 3) directions of the sky-to-ground steps near the horizon of up vector ``v0``."""
    small = pixels.resize_image(pixels.to_rgb8(rgb), (FIT_HEIGHT, 2 * FIT_HEIGHT))
    grey = cv2.GaussianBlur(small.astype(np.float32).mean(axis=2), (0, 0), 1.0)
    height, width = grey.shape
    step = grey[2:] - grey[:-2]  # rows 1 .. H-2: below minus above
    lam = sphere.longitudes(width)
    horizon = np.arctan2(-(np.cos(lam) * v0[0] - np.sin(lam) * v0[1]), v0[2])
    centre_rows = (np.pi / 2 - horizon) * height / np.pi - 0.5
    rows = np.arange(1, height - 1)
    columns, found = [], []
    for u in range(width):
        near = np.abs(rows - centre_rows[u]) <= BAND_DEG * height / 180.0
        if near.any() and step[near, u].min() < -MIN_STEP:
            columns.append(u)
            found.append(rows[near][int(np.argmin(step[near, u]))])
    lon, lat = sphere.pixel_to_lonlat(
        np.array(columns, float), np.array(found, float), width, height
    )
    return sphere.lonlat_to_direction(lon, lat).reshape(-1, 3)


def fit_great_circle(
    points: np.ndarray, v0: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, float] | None:
    """The normal of the great circle through most ``points`` (signed like ``v0``) and the
    share of them within ``INLIER_DEG`` of it; None for too few points."""
    if len(points) < FIT_HEIGHT // 2:
        return None
    tolerance = math.sin(math.radians(INLIER_DEG))
    best = None
    for _ in range(300):
        a, b = rng.choice(len(points), 2, replace=False)
        normal = np.cross(points[a], points[b])
        if np.linalg.norm(normal) < 1e-6:
            continue
        inliers = np.abs(points @ (normal / np.linalg.norm(normal))) < tolerance
        if best is None or inliers.sum() > best.sum():
            best = inliers
    normal = np.linalg.svd(points[best], full_matrices=False)[2][-1]
    normal = normal if normal @ v0 >= 0 else -normal
    return normal, float(np.mean(np.abs(points @ normal) < tolerance))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="+", required=True, help="real panorama folders")
    args = parser.parse_args()
    engine = Engine.load(with_depth=False)
    for fold, panoramas in datasets.training_folds(*args.images).items():
        outdoor = [p for p in panoramas if p.kind == "outdoor"]
        tilts = poses.handheld_poses(len(outdoor), 2, 5)
        rows = []  # (CNN error, fit error or None, inlier share)
        for k, panorama in enumerate(outdoor):
            upright = pixels.resize_image(
                pixels.to_rgb8(codecs.read_image(panorama.path)), (512, 1024)
            )
            rng = np.random.default_rng(k)
            views = [(sphere.UP, poses.level_view(upright, rng))]
            views += [(tilts[j][k], poses.tilt(upright, tilts[j][k])) for j in range(2)]
            for truth, image in views:
                answer = engine.estimate_upright(image)
                if answer.refinement is not None and answer.refinement.refined:
                    continue
                fit = fit_great_circle(horizon_points(image, answer.vector), answer.vector, rng)
                cnn = float(sphere.angular_error_deg(answer.vector, truth))
                error = None if fit is None else float(sphere.angular_error_deg(fit[0], truth))
                rows.append((cnn, error, 0.0 if fit is None else fit[1]))
        gated = [r for r in rows if r[1] is not None and r[2] >= GATE]
        fitted = sum(r[1] is not None and r[1] < 5 for r in rows)
        print(
            f"{fold} fold: {len(rows)} line-free views; under 5 deg: the CNN "
            f"{sum(r[0] < 5 for r in rows)}, the fit {fitted}; "
            f"{len(gated)} with an inlier share >= {GATE}: the CNN {sum(r[0] < 5 for r in gated)}, "
            f"the fit {sum(r[1] < 5 for r in gated)}, good CNN answers made bad "
            f"{sum(r[0] < 5 <= r[1] for r in gated)}"
        )


if __name__ == "__main__":
    main()
