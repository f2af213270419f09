"""Our depth model on real photographs: RGB above the colour depth, for the model card.

    python docs/make_depth_figures.py [--real ../shared/data/panoramas]

Uses ZInD panoramas only (Apache-2.0, redistributable). There is no real ground-truth depth
here: the figure shows what the model makes of real rooms, nothing more.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from service.evaluation import poses
from service.evaluation.datasets import real_panoramas
from service.inference.depth import DepthEstimator
from service.io import codecs

DOCS = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", type=Path, default=DOCS.parents[1] / "shared/data/panoramas")
    args = parser.parse_args()
    depth = DepthEstimator.from_models_dir()
    zind = [p for p in real_panoramas(args.real) if p.licence == "Apache-2.0"][::4][:3]
    rows = []
    for p in zind:
        rgb = cv2.resize(poses.load_rgb_panorama(p.path), (768, 384), interpolation=cv2.INTER_AREA)
        rows.append(np.vstack([rgb, codecs.depth_preview(depth.predict(rgb).depth)]))
    codecs.write_image(DOCS / "real_depth.jpg", np.hstack(rows), quality=85)
    print(f"wrote {DOCS / 'real_depth.jpg'} ({len(rows)} ZInD panoramas)")


if __name__ == "__main__":
    main()
