"""Partial photo spheres: the up vector from a crop, placed in its full canvas, against the
full panorama's answer.

Each scene is tilted by a handheld amount (3-30 degrees, seeded), or with ``--tilts level``
left level (a random yaw, mirrored half the time), and estimated whole; then
each crop of ``CROPS`` (the part a phone's photo sphere or a stitcher keeps) is placed in its
canvas as a GPano file's cropped-area fields place it (``io.partial``) and estimated with its
``valid`` mask. Printed per crop and kind of scene: the share within 1 degree of the full
answer, the shares of the full and the partial answers within 5 degrees of the truth, and the
shares that ``/pipeline`` would rotate (tilt at least psi, not abstained).
Scenes: synthetic indoor rooms never trained on, and with ``--images`` the real panoramas of
the training split (the validation split is not read).

    python -m bench.bench_partial [--rooms 30] [--tilts handheld|level] [--images DIR ...]

(``DIR``: ``../shared/data/panoramas`` and ``../shared/data/hdri``)
"""

from __future__ import annotations

import argparse

import numpy as np

from service.evaluation import datasets, poses
from service.geometry import sphere
from service.io import codecs, pixels
from service.io.partial import CroppedArea, place
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import Engine
from service.pipeline.upright import UprightResult
from service.synthetic import generate

FIRST_SEED = 8_100_000
# (name, share of the width, top row share, bottom row share): left edges vary per scene
CROPS = (
    ("360 x 126 deg (no poles)", 1.0, 0.15, 0.85),
    ("270 x 126 deg", 0.75, 0.15, 0.85),
    ("180 x 90 deg", 0.5, 0.25, 0.75),
)


def crop_area(width: int, height: int, crop: tuple, rng: np.random.Generator) -> CroppedArea:
    """The cropped area of ``crop`` in a ``width`` x ``height`` canvas, its left edge random."""
    _, share, top, bottom = crop
    columns = round(share * width)
    left = int(rng.integers(0, width)) if columns < width else 0
    rows = slice(round(top * height), round(bottom * height))
    return CroppedArea(width, height, columns, rows.stop - rows.start, left, rows.start)


def cropped(image: np.ndarray, area: CroppedArea) -> np.ndarray:
    columns = (area.left + np.arange(area.width)) % area.full_width
    return image[area.top : area.top + area.height][:, columns]


def rotated(result: UprightResult) -> bool:
    """Whether ``/pipeline`` would rotate the panorama by this answer."""
    return sphere.tilt_deg(result.vector) >= DEFAULT_THRESHOLD_DEG and not result.abstained


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=30)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--images", nargs="*", default=[], help="real panorama folders")
    parser.add_argument("--tilts", choices=("handheld", "level"), default="handheld")
    args = parser.parse_args()
    engine = Engine.load(with_depth=False)
    scenes = [
        (f"room {FIRST_SEED + k}", generate(FIRST_SEED + k, height=args.height, kind="indoor").rgb)
        for k in range(args.rooms)
    ]
    if args.images:
        train, _ = datasets.split_real(datasets.real_panoramas(*args.images))
        for panorama in train:
            image = pixels.to_rgb8(codecs.read_image(panorama.path))
            image = pixels.resize_image(image, (args.height, 2 * args.height))
            scenes.append((f"{panorama.kind} {panorama.path.name}", image))
    vectors = poses.handheld_poses(len(scenes), 1, 23)[0]
    if args.tilts == "level":
        vectors = np.tile(sphere.UP, (len(scenes), 1))
    angles: dict[str, list[tuple]] = {name: [] for name, *_ in CROPS}
    worst: dict[str, tuple[float, str]] = {name: (0.0, "") for name, *_ in CROPS}
    for k, (label, upright) in enumerate(scenes):
        rng = np.random.default_rng(k)
        if args.tilts == "level":
            tilted = poses.level_view(upright, rng)
        else:
            tilted = poses.tilt(upright, vectors[k])
        full = engine.estimate_upright(tilted)
        for crop in CROPS:
            area = crop_area(tilted.shape[1], tilted.shape[0], crop, rng)
            canvas, valid = place(cropped(tilted, area), area)
            part = engine.estimate_upright(canvas, valid=valid)
            angle = float(sphere.angular_error_deg(part.vector, full.vector))
            errors = [float(sphere.angular_error_deg(r.vector, vectors[k])) for r in (full, part)]
            turned = [rotated(full), rotated(part)]
            angles[crop[0]].append((label.split()[0], angle, *errors, *turned))
            worst[crop[0]] = max(worst[crop[0]], (angle, label))
    tilts = "level (yaw, mirror)" if args.tilts == "level" else "handheld tilts 3-30 deg"
    print(f"{len(scenes)} scenes ({args.rooms} synthetic rooms), {tilts}")
    for name, rows in angles.items():
        print(
            f"{name}: median {np.median([r[1] for r in rows]):.2f} deg from the full answer, "
            f"worst {worst[name][0]:.1f} deg ({worst[name][1]})"
        )
        for group in ("room", "indoor", "outdoor", "all"):
            values = np.array([r[1:] for r in rows if group in (r[0], "all")])
            if len(values):
                print(
                    f"  {group:<8} {len(values):4d}: within 1 deg of the full answer "
                    f"{100 * np.mean(values[:, 0] < 1):5.1f}%; under 5 deg of the truth: full "
                    f"{100 * np.mean(values[:, 1] < 5):5.1f}%, partial "
                    f"{100 * np.mean(values[:, 2] < 5):5.1f}%; rotated: full "
                    f"{100 * np.mean(values[:, 3]):5.1f}%, partial "
                    f"{100 * np.mean(values[:, 4]):5.1f}%"
                )


if __name__ == "__main__":
    main()
