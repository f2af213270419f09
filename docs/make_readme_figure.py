"""The README's picture: a real panorama tilted through the rotation core, and its aligned version.

    python docs/make_readme_figure.py [--image PATH] [--pitch 25 --roll -15]

The tilted input is I_v(d) = I(Q(v) d); the aligned version is rotate(I_v, Q(v_hat)) with v_hat
the up vector given by ``--estimate`` (``known``: the true v; ``model``: the service's VectorUp
with TTA and the vanishing-point refinement, as the service runs it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from service.geometry import resample, sphere
from service.io import codecs

DEFAULT_IMAGE = (
    Path(__file__).resolve().parents[2]
    / "shared/data/panoramas/zillow__zind__floor_01_partial_room_05_pano_26.jpg"
)


def label(image: np.ndarray, text: str) -> np.ndarray:
    out = image.copy()
    cv2.rectangle(out, (0, 0), (12 * len(text) + 16, 30), (0, 0, 0), -1)
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default=str(DEFAULT_IMAGE))
    parser.add_argument("--pitch", type=float, default=25.0)
    parser.add_argument("--roll", type=float, default=-15.0)
    parser.add_argument("--estimate", choices=["known", "model"], default="model")
    parser.add_argument("--out", default=str(Path(__file__).with_name("tilted_aligned.jpg")))
    args = parser.parse_args()

    image = codecs.read_image(args.image)[..., :3]
    v = sphere.pitch_roll_to_vector(args.pitch, args.roll)
    tilted = resample.rotate(image, sphere.align_rotation(v).T)
    if args.estimate == "model":
        from service.pipeline.engine import Engine

        engine = Engine.load(with_depth=False)
        v_hat = engine.estimate_upright(tilted).vector
    else:
        v_hat = v
    aligned = resample.rotate(tilted, sphere.align_rotation(v_hat))
    small = [cv2.resize(x, (1024, 512), interpolation=cv2.INTER_AREA) for x in (tilted, aligned)]
    error = sphere.angular_error_deg(v_hat, v)
    sheet = np.concatenate(
        [
            label(small[0], f"input, tilted: pitch {args.pitch:g}, roll {args.roll:g} deg"),
            label(small[1], f"aligned ({args.estimate} up vector, error {error:.2f} deg)"),
        ],
        axis=0,
    )
    codecs.write_image(args.out, sheet, quality=85)
    print(f"wrote {args.out}: estimated up vector {error:.2f} deg from the truth")


if __name__ == "__main__":
    main()
