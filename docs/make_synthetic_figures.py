"""Figures of the synthetic panorama generator, to compare its look with real panoramas.

Writes ``docs/synthetic_contact_sheet.jpg`` (generated scenes above real panoramas, labelled)
and ``docs/synthetic_depth.png`` (one scene's RGB above its colour-coded depth).

    python docs/make_synthetic_figures.py [--real /work/shared/data/panoramas] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from service.io import codecs
from service.synthetic import generate

DOCS = Path(__file__).resolve().parent
CELL_W, CELL_H, BAR = 512, 256, 22


def to_rgb8(image: np.ndarray) -> np.ndarray:
    """Any image read by ``codecs.read_image`` as RGB uint8."""
    if image.dtype == np.uint16:
        image = (image // 257).astype(np.uint8)
    elif image.dtype != np.uint8:
        image = (np.clip(image, 0, 1) * 255).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return np.ascontiguousarray(image[:, :, :3])


def labelled(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` resized to a cell with a caption bar above it."""
    cell = cv2.resize(to_rgb8(image), (CELL_W, CELL_H), interpolation=cv2.INTER_AREA)
    bar = np.full((BAR, CELL_W, 3), 24, np.uint8)
    cv2.putText(bar, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (235, 235, 235), 1,
                cv2.LINE_AA)  # fmt: skip
    return np.vstack([bar, cell])


# Only images whose own licence allows redistribution: ZInD's sample tour (Apache-2.0). The
# MIT repositories ship images of data sets with their own, non-commercial terms.
PERMISSIVE = {"Apache-2.0"}


def real_panoramas(folder: Path, count: int) -> list[tuple[str, np.ndarray]]:
    """Up to ``count`` indoor panoramas of ``folder`` whose licence allows redistribution
    (``PERMISSIVE`` in its SOURCES.tsv), evenly spread over the sorted list."""
    from service.evaluation.datasets import real_panoramas as listed

    files = [
        p.path
        for p in sorted(listed(folder), key=lambda p: p.path.name)
        if p.kind == "indoor" and p.licence in PERMISSIVE
    ]
    picks = [files[int(i)] for i in np.linspace(0, len(files) - 1, count)] if files else []
    return [(f"REAL: {path.stem[:58]}", codecs.read_image(path)) for path in dict.fromkeys(picks)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--real", type=Path, default=Path("/work/shared/data/panoramas"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--height", type=int, default=512, help="render height")
    args = parser.parse_args()

    kinds = ["indoor"] * 6 + ["outdoor"] * 2
    cells = []
    for i, kind in enumerate(kinds):
        scene = generate(args.seed + i, args.height, kind)
        shape = scene.params["room_shape"]
        cells.append(labelled(scene.rgb, f"SYNTHETIC seed {args.seed + i}: {kind}, {shape}"))
    reals = real_panoramas(args.real, 4) if args.real.is_dir() else []
    cells += [labelled(image, name) for name, image in reals]
    while len(cells) % 4:
        cells.append(np.zeros_like(cells[0]))
    rows = [np.hstack(cells[i : i + 4]) for i in range(0, len(cells), 4)]
    sheet = np.vstack(rows)
    codecs.write_image(DOCS / "synthetic_contact_sheet.jpg", sheet, quality=85)

    scene = generate(args.seed + 1, 384, "indoor")
    figure = np.vstack([scene.rgb, codecs.depth_preview(scene.depth)])
    codecs.write_image(DOCS / "synthetic_depth.png", figure)
    print(f"wrote {DOCS / 'synthetic_contact_sheet.jpg'} ({sheet.shape[1]}x{sheet.shape[0]})")
    print(f"wrote {DOCS / 'synthetic_depth.png'} (depth {scene.depth.min():.2f}..."
          f"{scene.depth.max():.2f} m)")  # fmt: skip


if __name__ == "__main__":
    main()
