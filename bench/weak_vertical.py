"""The weak vertical that sharpens a line-free answer (``pipeline.upright.sharpen_line_free``):
its thresholds and gate, against the CNN's answer alone.

On the training split's two folds (fit, where the shipped thresholds were chosen, and
selection, which moved the gate from 10 to 20 degrees; the validation split is not read):
each outdoor panorama level twice (a random yaw and mirror) and at two handheld tilts under
the ``upright`` prior, and each panorama at three poses over the sphere (``dealt_poses``)
under ``any``. Only the answers weighed as line-free count. For each candidate (thresholds,
gate) it prints how many of them the weak vertical moves, the shares under 5 and 12 degrees
of the truth before and after, and how many it makes bad (under 5 degrees before, not
after) and good.

    python -m bench.weak_vertical --images ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.geometry.vanishing import (
    MIN_CONVERGING_LINES,
    detect_segments,
    line_image,
    refine_upright,
)
from service.io import pixels
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.upright import WEAK_GATE_DEG, WEAK_VERTICAL

LOOSER = WEAK_VERTICAL | {
    "min_inliers": 6,
    "min_inlier_length_deg": 20.0,
    "min_lines": 4,
    "min_support_share": 0.2,
}
CANDIDATES = {f"shipped, gate {g:.0f}": (WEAK_VERTICAL, g) for g in (10.0, 20.0, 30.0)}
CANDIDATES |= {
    f"shipped but {MIN_CONVERGING_LINES} converging lines, gate {WEAK_GATE_DEG:.0f}": (
        WEAK_VERTICAL | {"min_converging_lines": MIN_CONVERGING_LINES},
        WEAK_GATE_DEG,
    ),
    f"looser, gate {WEAK_GATE_DEG:.0f}": (LOOSER, WEAK_GATE_DEG),
}


def line_free_views(engine: Engine, panoramas: list, protocol: str) -> list:
    """(truth, the CNN's line-free answer before any weak vertical, segments) per view."""
    if protocol == "sphere":
        tilts, options = poses.dealt_poses(3, len(panoramas), 11), UprightOptions(orientation="any")
    else:
        panoramas = [p for p in panoramas if p.kind == "outdoor"]
        tilts, options = poses.handheld_poses(2, len(panoramas), 5), UprightOptions()
    out = []
    for k, panorama in enumerate(panoramas):
        upright = pixels.resize_image(poses.load_rgb_panorama(panorama.path), (512, 1024))
        views = [(t, poses.tilt(upright, t)) for t in tilts[k]]
        if protocol != "sphere":
            rng = np.random.default_rng(k)
            views = [(sphere.UP, poses.level_view(upright, rng)) for _ in range(2)] + views
        for truth, image in views:
            result = engine.estimate_upright(image, options)
            found = result.refinement
            if found is not None and found.refined and not found.weak:
                continue
            cnn = result.estimate.vector * np.sign(result.estimate.vector @ result.vector)
            out.append((truth, cnn, detect_segments(line_image(image))))
    return out


def report(views: list) -> None:
    """The CNN's shares under 5 and 12 degrees, then each candidate's: how many answers it
    moves, the shares after, and how many it makes bad and good."""
    before = np.array([sphere.angular_error_deg(cnn, t) for t, cnn, _ in views])
    print(
        f"{len(views)} line-free answers, the CNN's {np.mean(before < 5):.1%} under 5 deg, "
        f"{np.mean(before < 12):.1%} under 12"
    )
    for name, (thresholds, gate) in CANDIDATES.items():
        after, moved = before.copy(), 0
        for i, (truth, cnn, segments) in enumerate(views):
            weak = refine_upright(None, cnn, gate, segments=segments, **thresholds)
            if weak.refined:
                after[i], moved = sphere.angular_error_deg(weak.vector, truth), moved + 1
        bad, good = np.sum((before < 5) & (after >= 5)), np.sum((before >= 5) & (after < 5))
        print(
            f"  {name}: moves {moved}; {np.mean(after < 5):.1%} under 5 deg, "
            f"{np.mean(after < 12):.1%} under 12; made bad {bad}, made good {good}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="+", required=True, help="real panorama folders")
    folds = datasets.training_folds(*parser.parse_args().images)
    engine = Engine.load(with_depth=False)
    for fold, protocol in itertools.product(folds, ("level and handheld", "sphere")):
        print(f"{fold} fold, {protocol}: ", end="")
        report(line_free_views(engine, folds[fold], protocol))
    engine.close()


if __name__ == "__main__":
    main()
