"""Abstaining on the calibrated confidence too, under the ``upright`` prior: what it would
save and cost on the training split (both folds; the validation split is not read).

Each training panorama gives 2 level views (a random yaw and mirror) and 2 handheld poses
(3-30 degrees), the second of each under the ``camera`` condition. The service answers
under ``upright`` as shipped; the candidate rule also abstains where an answer 5 degrees or
more from level has a confidence under the prior's threshold (0.9). Per protocol it prints
how many answers ``/pipeline`` would rotate (tilt at least psi, not abstained), how many of
those rotations are harmful (the answer further from the truth than the input's own tilt)
and how many good (under 5 degrees), as shipped and with the rule, and lists the answers the
rule adds to the abstentions.

    python -m bench.abstain_on_confidence --images ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse

import numpy as np

from service.evaluation import conditions, datasets, poses
from service.geometry import sphere
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.orientation import PRIORS

VIEWS = 2  # level views and handheld poses per panorama
SEED = 4242


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", nargs="+", required=True, help="real panorama folders")
    panoramas = [
        p for fold in datasets.training_folds(*parser.parse_args().images).values() for p in fold
    ]
    prior = PRIORS["upright"]
    engine = Engine.load(with_depth=False)
    handheld = poses.handheld_poses(VIEWS, len(panoramas), SEED)
    counts = {}
    for i, panorama in enumerate(panoramas):
        upright = poses.load_rgb_panorama(panorama.path)
        for protocol in ("level", "handheld"):
            for k in range(VIEWS):
                rng = np.random.default_rng([SEED, i, k, protocol == "level"])
                level = protocol == "level"
                v = sphere.UP if level else handheld[i, k]
                view = poses.level_view(upright, rng) if level else upright
                image = conditions.captured(view, v, "camera" if k % 2 else "none", rng)
                result = engine.estimate_upright(image, UprightOptions(orientation="upright"))
                error = sphere.angular_error_deg(result.vector, v)
                tilt = sphere.tilt_deg(result.vector)
                unsure = (
                    result.confidence or 0.0
                ) < prior.abstain_below and tilt >= prior.level_deg
                for rule, abstained in (
                    ("shipped", result.abstained),
                    ("with the rule", result.abstained or unsure),
                ):
                    rotated = tilt >= DEFAULT_THRESHOLD_DEG and not abstained
                    row = counts.setdefault((protocol, rule), np.zeros(4, int))
                    row += [
                        1,
                        rotated,
                        rotated and error > sphere.tilt_deg(v),
                        rotated and error < 5,
                    ]
                if unsure and not result.abstained:
                    print(
                        f"  also abstains: {panorama.path.name} ({protocol}, {result.kind}): "
                        f"{error:.1f} deg off, tilt {tilt:.1f}, confidence {result.confidence:.3f}"
                    )
    engine.close()
    for (protocol, rule), (n, rotated, harmful, good) in counts.items():
        print(
            f"{protocol}, {rule}: {n} answers, {rotated} rotated ({harmful} harmful, {good} good)"
        )


if __name__ == "__main__":
    main()
