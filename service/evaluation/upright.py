"""``upright360 eval-upright``: the paper's upright-estimation figures on a folder of panoramas.

Every upright image of the folder is tilted to poses of one Fibonacci lattice
(``poses.dealt_poses``: ``--poses`` per image, all different), each model estimates the up
vector, and the angular errors are summarised as in the paper: the share under 1, 2, 5 and 12
degrees, mean and median, the share of inverted estimates (error > 90 degrees), and the median
error in each pitch/roll cell (Fig. 5) with its maximum, and per kind (indoor/outdoor) and per
image; the percentile curve (Fig. 4) and the per-cell maps are written as PNG.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.evaluation import plots, poses
from service.evaluation.datasets import real_panoramas, split_real
from service.geometry import sphere
from service.inference.manifest import DEFAULT_MODELS_DIR, DEFAULT_UPRIGHT_MODEL
from service.inference.upright import UprightEstimator
from service.pipeline.engine import Engine, UprightOptions

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff"}
PITCH_EDGES = np.linspace(-90, 90, 13)  # 15 degree cells
ROLL_EDGES = np.linspace(-180, 180, 25)
MIN_CELL_SAMPLES = 3


@dataclass(frozen=True)
class Variant:
    """One evaluated configuration: a model, whether test-time augmentation is on (the
    horizon views, or the exact shift/mirror views), and whether the lines refine it."""

    label: str
    model: str
    augment: bool
    refine: bool = False
    exact_views: bool = False


VARIANTS = {
    "vectorup": Variant("VectorUp", "upright", False),
    "vectorup-tta": Variant("VectorUp + TTA", "upright", True),
    "vectorup-exact-tta": Variant("VectorUp + exact TTA", "upright", True, exact_views=True),
    "vectorup-tta-refine": Variant("VectorUp + TTA + lines", "upright", True, True),
    "int8-tta": Variant("VectorUp int8 + TTA", DEFAULT_UPRIGHT_MODEL, True),
    "int8-tta-refine": Variant("VectorUp int8 + TTA + lines", DEFAULT_UPRIGHT_MODEL, True, True),
    "anglesup": Variant("AnglesUp", "upright-angles", False),
    "anglesup-tta": Variant("AnglesUp + TTA", "upright-angles", True),
}


def by_group(errors: np.ndarray, groups: np.ndarray) -> dict[str, dict]:
    """Per group label (one per sample): count, share under 5 degrees, median error."""
    return {
        group: {
            "count": int(np.sum(groups == group)),
            "under_5": float(np.mean(errors[groups == group] < 5)),
            "median_deg": float(np.median(errors[groups == group])),
        }
        for group in sorted(set(groups.tolist()))
    }


def summarise(
    errors: np.ndarray,
    vectors: np.ndarray,
    kinds: np.ndarray | None = None,
    model_errors: np.ndarray | None = None,
    images: np.ndarray | None = None,
) -> dict:
    """The paper's statistics of angular errors (degrees) at ground-truth up vectors.

    With ``kinds`` or ``images`` (one per sample) also ``by_kind`` or ``by_image`` shares and
    medians (``by_group``); with ``model_errors`` (the CNN's own errors, for a refined
    variant) the share of samples that the refinement made worse by more than 2 degrees.
    """
    pitch_roll = np.array([sphere.vector_to_pitch_roll(v) for v in vectors])
    grid = cell_medians(errors, pitch_roll)
    extra: dict = {}
    if kinds is not None:
        extra["by_kind"] = by_group(errors, kinds)
    if images is not None:
        extra["by_image"] = by_group(errors, images)
    if model_errors is not None:
        extra["worse_by_2deg"] = float(np.mean(errors > model_errors + 2.0))
    return {
        **extra,
        "count": int(errors.size),
        **{f"under_{t}": float(np.mean(errors < t)) for t in (1, 2, 5, 12)},
        "mean_deg": float(errors.mean()),
        "median_deg": float(np.median(errors)),
        "inverted": float(np.mean(errors > 90)),
        "max_cell_median_deg": float(np.nanmax(grid)) if np.isfinite(grid).any() else None,
        "cell_medians": grid,
    }


def cell_medians(errors: np.ndarray, pitch_roll: np.ndarray) -> np.ndarray:
    """Median error per pitch (rows) x roll (columns) cell; NaN where under 3 samples."""
    rows = np.clip(np.digitize(pitch_roll[:, 0], PITCH_EDGES) - 1, 0, len(PITCH_EDGES) - 2)
    cols = np.clip(np.digitize(pitch_roll[:, 1], ROLL_EDGES) - 1, 0, len(ROLL_EDGES) - 2)
    grid = np.full((len(PITCH_EDGES) - 1, len(ROLL_EDGES) - 1), np.nan)
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            cell = errors[(rows == r) & (cols == c)]
            if cell.size >= MIN_CELL_SAMPLES:
                grid[r, c] = np.median(cell)
    return grid


def image_paths(folders: list[Path], split: str) -> list[tuple[Path, str]]:
    """(image, kind) of the ``folders``; with ``split`` validation/train, the SOURCES.tsv
    split of them (``datasets.split_real``) with their indoor/outdoor kinds (kind "all"
    otherwise)."""
    if split == "all":
        files = [
            p
            for folder in folders
            for p in sorted(folder.iterdir())
            if p.suffix.lower() in IMAGE_SUFFIXES
        ]
        return [(p, "all") for p in files]
    train, val = split_real(real_panoramas(*folders))
    return [(p.path, p.kind) for p in (val if split == "validation" else train)]


def evaluate(args: argparse.Namespace) -> dict:
    """Run every variant on every tilted image; returns the summaries (and writes figures)."""
    paths = image_paths([Path(folder) for folder in args.images], args.split)
    if not paths:
        raise ValueError(f"no images found in {args.images} (split {args.split})")
    variants = [VARIANTS[name] for name in args.variants]
    estimators = {
        v.model: UprightEstimator.from_models_dir(args.models, v.model, args.threads)
        for v in variants
    }
    engine = Engine(estimators)  # the service's engine, with the manifests' names as choices
    lattice = poses.dealt_poses(args.poses, len(paths), args.seed)
    truth, kinds, names = [], [], []
    errors = {v.label: [] for v in variants}
    model_errors = {v.label: [] for v in variants if v.refine}
    jobs = [(i, k) for i in range(len(paths)) for k in range(args.poses)]
    current: tuple[int, np.ndarray] | None = None
    for i, k in tqdm(jobs, desc="eval-upright"):
        if current is None or current[0] != i:
            current = (i, poses.load_rgb_panorama(paths[i][0]))
        v = lattice[i, k]
        tilted = poses.tilt(current[1], v)
        truth.append(v)
        kinds.append(paths[i][1])
        names.append(paths[i][0].name)
        small = {}  # input size -> the tilted image resized to it, once
        estimates = {}  # (model, augment, exact) -> the CNN's vector, shared by the variants
        for variant in variants:
            model = estimators[variant.model]
            if model.input_hw not in small:
                small[model.input_hw] = model.model_input(tilted)
            key = (variant.model, variant.augment, variant.exact_views)
            if key not in estimates:
                model_input = small[model.input_hw]
                estimates[key] = model.estimate(
                    model_input, variant.augment, variant.exact_views
                ).vector
            vector = estimates[key]
            if variant.refine:  # as the service does; lines from the full-size tilted image
                model_errors[variant.label].append(sphere.angular_error_deg(vector, v))
                options = UprightOptions(variant.model, variant.augment, refine=True)
                vector = engine.estimate_upright(tilted, options, small[model.input_hw]).vector
            errors[variant.label].append(sphere.angular_error_deg(vector, v))
    truth_arr, kinds_arr = np.array(truth), np.array(kinds)
    results = {
        label: summarise(
            np.array(e),
            truth_arr,
            kinds_arr,
            np.array(model_errors[label]) if label in model_errors else None,
            np.array(names),
        )
        for label, e in errors.items()
    }
    write_figures(Path(args.out), results, errors)
    return results


def write_figures(out: Path, results: dict, errors: dict) -> None:
    """Fig. 4 (percentile vs error), Fig. 5 (median error per pitch/roll cell), results JSON."""
    out.mkdir(parents=True, exist_ok=True)
    curve = {}
    for label, e in errors.items():
        sorted_e = np.sort(np.asarray(e))
        curve[label] = (sorted_e, np.linspace(0, 100, sorted_e.size))
    plots.line_chart(
        out / "upright_percentiles.png",
        curve,
        (0, 20),
        (0, 100),
        "angular error (deg)",
        "percentile",
        "Upright error percentiles (paper Fig. 4)",
    )
    plots.heatmap(
        out / "upright_cells.png",
        {k: r["cell_medians"] for k, r in results.items()},
        PITCH_EDGES,
        ROLL_EDGES,
        "pitch -90 (top) .. 90",
        "roll",
        "Median error per cell (Fig. 5)",
        vmax=10.0,
    )
    serialisable = {
        k: {
            **{m: v for m, v in r.items() if m != "cell_medians"},
            "cell_medians": np.where(np.isnan(r["cell_medians"]), None, r["cell_medians"]).tolist(),
        }
        for k, r in results.items()
    }
    (out / "upright_results.json").write_text(json.dumps(serialisable, indent=2))


def format_table(results: dict) -> str:
    """The results as a fixed-width table, one row per variant."""
    head = (
        f"{'variant':<28} {'n':>5} {'<1':>6} {'<2':>6} {'<5':>6} {'<12':>6} "
        f"{'mean':>7} {'median':>7} {'inv':>6} {'maxcell':>8}"
    )
    lines = [head]
    for label, r in results.items():
        lines.append(
            f"{label:<28} {r['count']:>5} {100 * r['under_1']:>5.1f}% {100 * r['under_2']:>5.1f}% "
            f"{100 * r['under_5']:>5.1f}% {100 * r['under_12']:>5.1f}% {r['mean_deg']:>7.2f} "
            f"{r['median_deg']:>7.2f} {100 * r['inverted']:>5.1f}% "
            f"{r['max_cell_median_deg'] or float('nan'):>8.2f}"
        )
    for label, r in results.items():
        kinds = ", ".join(
            f"{kind} {100 * k['under_5']:.1f}% <5 (median {k['median_deg']:.2f}, n {k['count']})"
            for kind, k in r.get("by_kind", {}).items()
        )
        worse = r.get("worse_by_2deg")
        tail = f"; made >2 deg worse than the CNN: {100 * worse:.1f}%" if worse is not None else ""
        lines.append(f"  {label}: {kinds}{tail}")
    images = sorted({name for r in results.values() for name in r.get("by_image", {})})
    if images:
        lines.append("share under 5 deg per image (columns: the variants above, in order)")
        for name in images:
            shares = [r.get("by_image", {}).get(name, {}).get("under_5") for r in results.values()]
            cells = " ".join("     -" if x is None else f"{100 * x:5.1f}%" for x in shares)
            lines.append(f"  {name[:40]:<40} {cells}")
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval-upright`` on the CLI."""
    p = sub.add_parser("eval-upright", help="upright accuracy on tilted copies of a folder")
    p.add_argument("--images", nargs="+", required=True, help="folders of upright panoramas")
    p.add_argument(
        "--split",
        choices=["all", "validation", "train"],
        default="all",
        help="with a SOURCES.tsv in each folder: evaluate only that split",
    )
    p.add_argument("--poses", type=int, default=112, help="poses per image")
    p.add_argument(
        "--variants",
        nargs="+",
        choices=sorted(VARIANTS),
        default=[
            "vectorup",
            "vectorup-tta",
            "vectorup-exact-tta",
            "vectorup-tta-refine",
            "int8-tta",
            "int8-tta-refine",
            "anglesup",
            "anglesup-tta",
        ],
    )
    p.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--out", default="eval-upright")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    results = evaluate(args)
    print(format_table(results))
    print(f"figures and JSON in {args.out}")
    return 0
