"""What sharpens a line-free answer (``pipeline.upright.sharpen_line_free``): the weak
vertical's thresholds and gate, then the horizon lines' gate, length and sectors, against
the CNN's answer alone.

On the training split's two folds (fit, where the shipped thresholds were chosen, and
selection, which moved the weak vertical's gate from 10 to 20 degrees; the validation split
is not read): each outdoor panorama level twice (a random yaw and mirror) and at two
handheld tilts under the ``upright`` prior, and each panorama at three poses over the sphere
(``dealt_poses``) under ``any``. Only the answers weighed as line-free count. For each
candidate it prints how many of them it moves, the shares under 5 and 12 degrees of the
truth before and after, and how many it makes bad (under 5 degrees before, not after) and
good. The weak vertical's candidates are alone; the horizon lines' follow the shipped weak
vertical, where it finds nothing.

    python -m bench.sharpen_line_free --images ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import replace

import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.geometry.vanishing import MIN_CONVERGING_LINES, detect_segments, line_image
from service.io import pixels
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.upright import SHARPENING, sharpen_line_free

SHIPPED = SHARPENING
LOOSER = SHIPPED.thresholds | {
    "min_inliers": 6,
    "min_inlier_length_deg": 20.0,
    "min_lines": 4,
    "min_support_share": 0.2,
}
WEAK_ONLY = replace(SHIPPED, horizon_gate_deg=None)
CANDIDATES = {
    f"weak vertical, gate {g:.0f}": replace(WEAK_ONLY, gate_deg=g) for g in (10.0, 20.0, 30.0)
}
CANDIDATES |= {
    f"weak vertical but {MIN_CONVERGING_LINES} converging lines": replace(
        WEAK_ONLY, thresholds=SHIPPED.thresholds | {"min_converging_lines": MIN_CONVERGING_LINES}
    ),
    "weak vertical, looser": replace(WEAK_ONLY, thresholds=LOOSER),
    "then horizon lines, shipped": SHIPPED,
    "then horizon lines, gate 10": replace(SHIPPED, horizon_gate_deg=10.0),
    f"then horizon lines, {SHIPPED.horizon_min_sectors - 1} sectors": replace(
        SHIPPED, horizon_min_sectors=SHIPPED.horizon_min_sectors - 1
    ),
    f"then horizon lines, {SHIPPED.horizon_min_sectors + 1} sectors": replace(
        SHIPPED, horizon_min_sectors=SHIPPED.horizon_min_sectors + 1
    ),
    "then horizon lines, 90 deg long": replace(SHIPPED, horizon_min_length_deg=90.0),
}


def line_free_views(engine: Engine, panoramas: list, protocol: str) -> list:
    """(truth, the CNN's line-free answer before it is sharpened, segments) per view."""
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
            if result.kind == "refined":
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
    for name, candidate in CANDIDATES.items():
        after, moved = before.copy(), 0
        for i, (truth, cnn, segments) in enumerate(views):
            found = sharpen_line_free(cnn, segments, candidate)
            if found is not None:
                after[i], moved = sphere.angular_error_deg(found.vector, truth), moved + 1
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
