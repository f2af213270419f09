"""``upright360 synth``: write synthetic RGB-D panoramas (PNG + EXR depth + JSON) to a folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from tqdm import tqdm

from service.synthetic import KINDS, generate, save


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT. Got {text!r}.") from exc
    if height < 2 or width != 2 * height:
        raise argparse.ArgumentTypeError(f"size must have width = 2 * height. Got {text!r}.")
    return width, height


def run(args: argparse.Namespace) -> int:
    """Generate ``args.count`` scenes with seeds ``args.seed + i`` into ``args.out``."""
    if args.count < 1:
        raise ValueError(f"--count must be at least 1. Got {args.count}.")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _, height = args.size
    for i in tqdm(range(args.count), desc="synth"):
        save(generate(args.seed + i, height, args.kind), out, f"{i:05d}")
    print(f"wrote {args.count} scenes to {out}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the ``synth`` sub-command."""
    p = sub.add_parser(
        "synth",
        help="generate synthetic RGB-D panoramas with exact depth and up vector",
        description="Write NNNNN.png (RGB), NNNNN.exr (depth in metres along the ray, channel Y, "
        "0 = sky) and NNNNN.json (seed, scene parameters, up vector) per scene; "
        "scene i uses seed SEED + i.",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--count", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", type=_size, default=(1024, 512), help="WIDTHxHEIGHT (1024x512)")
    p.add_argument("--kind", default="indoor", choices=KINDS)
    p.set_defaults(func=run)
