"""Our depth model on real photographs, for the model card: RGB above the colour depth
(``real_depth.jpg``), and renders of each room's point cloud (``real_pointclouds.jpg``: from
above with the ceiling cut away, and obliquely from behind the camera).

    python docs/make_depth_figures.py [--real ../shared/data/panoramas]

Uses ZInD panoramas only (Apache-2.0, redistributable), upright as captured. There is no real
ground-truth depth here: the figures show what the model makes of real rooms, nothing more.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from service.evaluation import poses
from service.evaluation.datasets import real_panoramas
from service.geometry import pointcloud
from service.inference.depth import DepthEstimator
from service.io import codecs

DOCS = Path(__file__).resolve().parent
VIEW = 384  # pixels, each render is VIEW x VIEW
CEILING_CUT_M = 0.3  # points higher than this above the camera are left out


def splat(uv: np.ndarray, colours: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Points drawn as 2x2 squares in ``order`` (the last drawn wins), on white."""
    image = np.full((VIEW, VIEW, 3), 255, np.uint8)
    uv, colours = np.round(uv[order]).astype(int), colours[order]
    for du in (0, 1):
        for dv in (0, 1):
            u, v = uv[:, 0] + du, uv[:, 1] + dv
            inside = (u >= 0) & (u < VIEW) & (v >= 0) & (v < VIEW)
            image[v[inside], u[inside]] = colours[inside]
    return image


def top_view(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Orthographic view from above (x up the image, y to the left), highest point on top."""
    scale = 0.45 * VIEW / max(float(np.percentile(np.abs(p[:, :2]), 98)), 1e-3)
    uv = np.stack([VIEW / 2 - p[:, 1] * scale, VIEW / 2 - p[:, 0] * scale], 1)
    return splat(uv, c, np.argsort(p[:, 2]))


def oblique_view(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Perspective view (70 degrees wide) from behind and above the camera, looking at it."""
    reach = float(np.percentile(np.linalg.norm(p[:, :2], axis=1), 90))
    eye = np.array([-1.2 * reach, 0.0, 1.0 * reach])
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    q = (p - eye) @ np.stack([right, down, forward], 1)
    ahead = q[:, 2] > 0.1
    q, c = q[ahead], c[ahead]
    focal = VIEW / 2 / np.tan(np.radians(35))
    uv = VIEW / 2 + focal * q[:, :2] / q[:, 2:3]
    return splat(uv, c, np.argsort(-q[:, 2]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", type=Path, default=DOCS.parents[1] / "shared/data/panoramas")
    args = parser.parse_args()
    depth = DepthEstimator.from_models_dir()
    zind = [p for p in real_panoramas(args.real) if p.licence == "Apache-2.0"][::4][:3]
    rows, renders = [], []
    for p in zind:
        rgb = cv2.resize(poses.load_rgb_panorama(p.path), (768, 384), interpolation=cv2.INTER_AREA)
        predicted = depth.predict(rgb).depth
        rows.append(np.vstack([rgb, codecs.depth_preview(predicted)]))
        points, colours = pointcloud.coloured_points(predicted, rgb, np.eye(3), step=1)
        below = points[:, 2] < CEILING_CUT_M  # the ceiling cut away
        points, colours = points[below], colours[below]
        renders.append(np.vstack([top_view(points, colours), oblique_view(points, colours)]))
    codecs.write_image(DOCS / "real_depth.jpg", np.hstack(rows), quality=85)
    codecs.write_image(DOCS / "real_pointclouds.jpg", np.hstack(renders), quality=85)
    print(f"wrote {DOCS / 'real_depth.jpg'} and real_pointclouds.jpg ({len(rows)} ZInD panoramas)")


if __name__ == "__main__":
    main()
