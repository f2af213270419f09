"""The error model of the CNN's line-free answers (``orientation.LINE_FREE_ERRORS``), refitted.

On the training split's selection fold (never the validation split), each panorama gives
``--views`` level views (a random yaw and mirror) and as many handheld poses (3-30 degrees),
every second one under the ``camera`` condition; the service's estimate runs under the
``any`` prior, and the answers weighed as line-free are kept: those the lines did not refine,
and those a weak vertical sharpened (``pipeline.upright.sharpen_line_free``). Their angular
errors are fitted by EM as two isotropic Gaussians on the tangent plane (Rayleigh densities
of the error magnitude): the core's share and spread, and the tail's spread, degrees.

    python -m bench.fit_line_free_errors --data ../shared/data/panoramas ../shared/data/hdri
"""

from __future__ import annotations

import argparse

import numpy as np

from service.evaluation import conditions, datasets, poses
from service.geometry import sphere
from service.pipeline.engine import Engine, UprightOptions


def rayleigh_mixture(errors: np.ndarray, iterations: int = 200) -> tuple[float, float, float]:
    """(core share, core sigma, tail sigma) of a two-component Rayleigh mixture, by EM."""
    share, core, tail = 0.6, 2.5, 15.0
    for _ in range(iterations):
        a = share * errors / core**2 * np.exp(-(errors**2) / (2 * core**2))
        b = (1 - share) * errors / tail**2 * np.exp(-(errors**2) / (2 * tail**2))
        g = a / (a + b)
        share = float(g.mean())
        core = float(np.sqrt((g * errors**2).sum() / (2 * g.sum())))
        tail = float(np.sqrt(((1 - g) * errors**2).sum() / (2 * (1 - g).sum())))
    return share, core, tail


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True, help="panorama folders (SOURCES.tsv)")
    parser.add_argument("--views", type=int, default=8, help="level views (and poses) per image")
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    train, _ = datasets.split_real(datasets.real_panoramas(*args.data))
    _, select = datasets.selection_fold(train)
    engine = Engine.load(with_depth=False)
    handheld = poses.handheld_poses(args.views, len(select), args.seed)
    errors = []
    for i, panorama in enumerate(select):
        upright = poses.load_rgb_panorama(panorama.path)
        for k in range(args.views):
            for level in (True, False):
                rng = np.random.default_rng([args.seed, i, k, level])
                view = poses.level_view(upright, rng) if level else upright
                v = sphere.UP if level else handheld[i, k]
                condition = "camera" if k % 2 else "none"
                image = conditions.captured(view, v, condition, rng)
                result = engine.estimate_upright(image, UprightOptions(orientation="any"))
                if result.kind != "refined":
                    errors.append(float(sphere.angular_error_deg(result.vector, v)))
    engine.close()
    share, core, tail = rayleigh_mixture(np.array(errors))
    print(
        f"{len(errors)} line-free answers of {len(select)} selection-fold panoramas; "
        f"core share {share:.3f}, core {core:.2f} deg, tail {tail:.2f} deg; "
        f"median error {np.median(errors):.2f} deg"
    )


if __name__ == "__main__":
    main()
