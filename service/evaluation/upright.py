"""``upright360 eval-upright``: the paper's upright-estimation figures on a folder of panoramas.

Every upright image of the folder is tilted to poses of one Fibonacci lattice
(``poses.dealt_poses``: ``--poses`` per image, all different), each model estimates the up
vector, and the angular errors are summarised as in the paper: the share under 1, 2, 5 and 12
degrees, mean and median, the share of inverted estimates (error > 90 degrees), and the median
error in each pitch/roll cell (Fig. 5) with its maximum, and per kind (indoor/outdoor) and per
image; the percentile curve (Fig. 4) and the per-cell maps are written as PNG.

``--tilts`` chooses the poses (``poses.TILT_PROTOCOLS``): ``sphere`` (the paper's lattice),
``handheld`` (tilts of 3-30 degrees) or ``level`` (the panorama as it is, at a random yaw and
mirror per view), and ``--orientation`` the service's prior (``pipeline.orientation``). Every
row gives the share *sideways* (60-120 degrees off) and *upside down* (over 120), the share
that ``/pipeline`` would rotate (tilt at least ``--psi`` and not abstained; for level inputs,
"rotated although level") and the share that abstained.

``--conditions`` captures every pose under each named capture condition too
(``conditions.captured``, seeded per image, pose and condition) and prints one row per
variant and condition. Every row also counts the answers the service *flags*
(``flipped_suspect``): ``under_5_unflagged`` counts a flagged answer as an error, and
``inverted_unflagged`` counts only the inverted answers without the flag. The share under 5
degrees per confidence band is printed, and ``upright_reliability.png`` plots, for each
confidence threshold, the share under 5 degrees of the answers above it and the share of
answers that reach it. Every row is also broken down by source type
(``datasets.SOURCE_TYPES``: camera photos, HDRIs, renderings) and indoor/outdoor within each:
the share under 5 degrees, sideways and upside down (and those on a wrong axis without the
flag), rotated and abstained, and the share under 5 degrees of the answers at the published
confidence threshold with the share that reach it. ``--synthetic`` adds scenes of the
generator that no model trained on (source type ``render``).
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.evaluation import conditions, plots, poses
from service.evaluation.datasets import (
    held_out_fold,
    real_panoramas,
    selection_fold,
    split_real,
)
from service.geometry import sphere
from service.inference.axis import DEFAULT_AXIS_MODEL, AxisClassifier
from service.inference.calibration import PUBLISHED_THRESHOLD, ConfidenceCalibration
from service.inference.manifest import DEFAULT_MODELS_DIR, DEFAULT_UPRIGHT_MODEL
from service.inference.upright import UprightEstimator
from service.inference.views import DEFAULT_VIEWS_MODEL, ViewJudge
from service.pipeline.depth import DEFAULT_THRESHOLD_DEG
from service.pipeline.engine import Engine, UprightOptions
from service.pipeline.orientation import DEFAULT_ORIENTATION, ORIENTATIONS
from service.synthetic import generate

EVAL_SCENES = 10_000_000  # the synthetic scenes' first seed (no training run uses it)
IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff"}
PITCH_EDGES = np.linspace(-90, 90, 13)  # 15 degree cells
ROLL_EDGES = np.linspace(-180, 180, 25)
MIN_CELL_SAMPLES = 3
CONFIDENCE_BANDS = (0.0, 0.5, 0.8, 0.9, 0.95, 0.99, 1.0)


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


def by_source(
    errors: np.ndarray,
    sources: np.ndarray,
    kinds: np.ndarray,
    confidence: np.ndarray,
    flagged: np.ndarray,
    rotated: np.ndarray,
    abstained: np.ndarray,
) -> dict[str, dict]:
    """Per source type, and per source type and kind (``camera indoor``...): count, shares
    under 5 degrees, sideways, upside down, on a wrong axis (60 degrees or more off) without
    the flag, rotated, abstained, and at ``PUBLISHED_THRESHOLD`` the share under 5 degrees of
    the answers that reach it (None if none) and the share that reach it."""
    labels = {}
    for s in sorted(set(sources.tolist())):
        labels[s] = sources == s
        for k in sorted(set(kinds[sources == s].tolist())):
            labels[f"{s} {k}"] = (sources == s) & (kinds == k)
    out = {}
    for label, inside in labels.items():
        e, above = errors[inside], confidence[inside] >= PUBLISHED_THRESHOLD
        out[label] = {
            "count": int(inside.sum()),
            "under_5": float(np.mean(e < 5)),
            "sideways": float(np.mean((e >= 60) & (e <= 120))),
            "upside_down": float(np.mean(e > 120)),
            "wrong_axis_unflagged": float(np.mean((e >= 60) & ~flagged[inside])),
            "rotated": float(np.mean(rotated[inside])),
            "abstained": float(np.mean(abstained[inside])),
            "threshold_under_5": float(np.mean(e[above] < 5)) if above.any() else None,
            "threshold_reach": float(np.mean(above)),
        }
    return out


def summarise(
    errors: np.ndarray,
    vectors: np.ndarray,
    kinds: np.ndarray | None = None,
    model_errors: np.ndarray | None = None,
    images: np.ndarray | None = None,
    confidence: np.ndarray | None = None,
    flagged: np.ndarray | None = None,
    rotated: np.ndarray | None = None,
    abstained: np.ndarray | None = None,
    sources: np.ndarray | None = None,
) -> dict:
    """The paper's statistics of angular errors (degrees) at ground-truth up vectors.

    With ``kinds`` or ``images`` (one per sample) also ``by_kind`` or ``by_image`` shares and
    medians (``by_group``); with ``model_errors`` (the CNN's own errors, for a refined
    variant) the share of samples that the refinement made worse by more than 2 degrees;
    with ``flagged`` (bool per sample) the flagged share, the share under 5 degrees counting
    flagged answers as errors, and the inverted share among unflagged answers; with
    ``confidence`` (per sample, NaN where none) the bands and the reliability curve
    (``reliability``); with ``rotated`` and ``abstained`` (bool per sample) their shares; with
    ``sources`` (source type per sample) and ``kinds``, ``by_source``.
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
    if flagged is not None:
        extra["flagged"] = float(np.mean(flagged))
        extra["under_5_unflagged"] = float(np.mean((errors < 5) & ~flagged))
        extra["inverted_unflagged"] = float(np.mean((errors > 90) & ~flagged))
    if confidence is not None and np.isfinite(confidence).any():
        extra["confidence"] = reliability(errors, confidence)
    if rotated is not None:
        extra["rotated"] = float(np.mean(rotated))
    if abstained is not None:
        extra["abstained"] = float(np.mean(abstained))
    if sources is not None and kinds is not None:
        none = np.zeros(errors.shape, bool)
        extra["by_source"] = by_source(
            errors,
            sources,
            kinds,
            np.zeros(errors.shape) if confidence is None else np.nan_to_num(confidence, nan=0.0),
            none if flagged is None else flagged,
            none if rotated is None else rotated,
            none if abstained is None else abstained,
        )
    return {
        **extra,
        "count": int(errors.size),
        **{f"under_{t}": float(np.mean(errors < t)) for t in (1, 2, 5, 12)},
        "mean_deg": float(errors.mean()),
        "median_deg": float(np.median(errors)),
        "inverted": float(np.mean(errors > 90)),
        "sideways": float(np.mean((errors >= 60) & (errors <= 120))),
        "upside_down": float(np.mean(errors > 120)),
        "max_cell_median_deg": float(np.nanmax(grid)) if np.isfinite(grid).any() else None,
        "cell_medians": grid,
    }


def reliability(errors: np.ndarray, confidence: np.ndarray) -> dict:
    """Share under 5 degrees per ``CONFIDENCE_BANDS`` band, and for each threshold t the share
    under 5 degrees of the answers with confidence >= t and the share of answers reaching t;
    ``threshold_99``: the lowest t above which at least 99% are under 5 degrees (None if no t
    reaches it)."""
    good = errors < 5
    bands = []
    for low, high in itertools.pairwise(CONFIDENCE_BANDS):
        inside = (confidence >= low) & ((confidence < high) | (high == 1.0))
        share = float(np.mean(good[inside])) if inside.any() else None
        bands.append({"low": low, "high": high, "count": int(inside.sum()), "under_5": share})
    thresholds = np.round(np.linspace(0.0, 1.0, 101), 2)
    curve = []
    for t in thresholds:
        above = confidence >= t
        curve.append(
            (float(t), float(np.mean(good[above])) if above.any() else None, float(above.mean()))
        )
    passing = [t for t, share, reach in curve if share is not None and share >= 0.99 and reach > 0]
    return {
        "bands": bands,
        "curve": curve,
        "threshold_99": min(passing) if passing else None,
        "reach_99": next((r for t, _, r in curve if passing and t == min(passing)), None),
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


@dataclass(frozen=True)
class EvalSource:
    """One upright panorama to evaluate: its name, indoor/outdoor ``kind``, source type and
    a loader of its RGB pixels."""

    name: str
    kind: str
    source_type: str
    load: Callable[[], np.ndarray]


def synthetic_sources(count: int) -> list[EvalSource]:
    """``count`` synthetic scenes no model trained on (seeds from ``EVAL_SCENES``, outdoor
    and indoor in turn, 1024x512), source type ``render``."""
    out = []
    for k in range(count):
        kind = "indoor" if k % 2 else "outdoor"
        seed = EVAL_SCENES + k
        load = functools.partial(lambda s, t: generate(s, height=512, kind=t).rgb, seed, kind)
        out.append(EvalSource(f"synthetic-{seed}", kind, "render", load))
    return out


def image_paths(folders: list[Path], split: str) -> list[tuple[Path, str, str]]:
    """(image, kind, source type) of the ``folders``; with ``split`` validation/train, the
    SOURCES.tsv split of them (``datasets.split_real``) with their indoor/outdoor kinds and
    source types (both "all" otherwise); ``selection``: the training split's selection fold
    (``datasets.selection_fold``), for choosing parameters without the validation split;
    ``held-out``: that fold and the training split's ``camera/`` photos, which no model
    trained on."""
    if split == "all":
        files = [
            p
            for folder in folders
            for p in sorted(folder.iterdir())
            if p.suffix.lower() in IMAGE_SUFFIXES
        ]
        return [(p, "all", "all") for p in files]
    train, val = split_real(real_panoramas(*folders))
    chosen = {
        "validation": val,
        "train": train,
        "selection": selection_fold(train)[1],
        "held-out": held_out_fold(train),
    }
    return [(p.path, p.kind, p.source_type) for p in chosen[split]]


def evaluate(args: argparse.Namespace) -> dict:
    """Run every variant on every tilted image; returns the summaries (and writes figures)."""
    paths = [
        EvalSource(path.name, kind, source, functools.partial(poses.load_rgb_panorama, path))
        for path, kind, source in image_paths([Path(folder) for folder in args.images], args.split)
    ]
    paths += synthetic_sources(args.synthetic)
    if not paths:
        raise ValueError(f"no images found in {args.images} (split {args.split})")
    variants = [VARIANTS[name] for name in args.variants]
    estimators = {
        v.model: UprightEstimator.from_models_dir(args.models, v.model, args.threads)
        for v in variants
    }
    axis = (
        AxisClassifier.from_models_dir(args.models, args.axis_model, args.threads)
        if any(v.refine for v in variants)
        else None
    )
    views = (
        ViewJudge.from_models_dir(args.models, args.views_model, args.threads)
        if axis is not None and args.views_model
        else None
    )
    # the service's engine (the manifests' names as choices), its confidence calibrated as served
    calibration = ConfidenceCalibration.beside_models(args.models)
    engine = Engine(estimators, axis, calibration=calibration, views=views)
    lattice = poses.protocol_poses(args.tilts, args.poses, len(paths), args.seed)
    rows = [(variant, condition) for condition in args.conditions for variant in variants]
    fields = ("error", "cnn", "confidence", "flag", "rotated", "abstained")
    records = {row_label(v, c): {key: [] for key in fields} for v, c in rows}
    truth, kinds, names, sources = [], [], [], []
    jobs = [(i, k) for i in range(len(paths)) for k in range(args.poses)]
    current: tuple[int, np.ndarray] | None = None
    for i, k in tqdm(jobs, desc="eval-upright"):
        if current is None or current[0] != i:
            current = (i, paths[i].load())
        v = lattice[i, k]
        truth.append(v)
        kinds.append(paths[i].kind)
        sources.append(paths[i].source_type)
        names.append(paths[i].name)
        upright = current[1]
        if args.tilts == "level":
            upright = poses.level_view(upright, np.random.default_rng([args.seed, i, k, 99]))
        for c, condition in enumerate(args.conditions):
            rng = np.random.default_rng([args.seed, i, k, c])
            tilted = conditions.captured(upright, v, condition, rng)
            run_variants(
                engine, variants, condition, tilted, v, records, args.orientation, args.psi
            )
    truth_arr, kinds_arr, names_arr = np.array(truth), np.array(kinds), np.array(names)
    sources_arr = np.array(sources)
    results = {}
    for variant, condition in rows:
        record = {
            key: np.array(values) for key, values in records[row_label(variant, condition)].items()
        }
        results[row_label(variant, condition)] = summarise(
            record["error"],
            truth_arr,
            kinds_arr,
            record["cnn"] if variant.refine else None,
            names_arr,
            record["confidence"].astype(float),
            record["flag"].astype(bool),
            record["rotated"].astype(bool),
            record["abstained"].astype(bool),
            sources_arr,
        )
    write_figures(Path(args.out), results, {label: r["error"] for label, r in records.items()})
    return results


def row_label(variant: Variant, condition: str) -> str:
    """A table row's label: the variant, and the capture condition unless ``none``."""
    return variant.label if condition == "none" else f"{variant.label} | {condition}"


def run_variants(
    engine: Engine,
    variants: list[Variant],
    condition: str,
    tilted: np.ndarray,
    v: np.ndarray,
    records: dict,
    orientation: str = DEFAULT_ORIENTATION,
    psi: float = DEFAULT_THRESHOLD_DEG,
) -> None:
    """Every variant's answer for one tilted capture, recorded against the truth ``v``: the
    error, the CNN's own error (refined variants), the confidence (NaN if none), the flag,
    whether ``/pipeline`` would rotate it (tilt >= ``psi``, not abstained) and whether it
    abstained. Refined variants run under the ``orientation`` prior."""
    small = {}  # input size -> the tilted image resized to it, once
    estimates = {}  # (model, augment, exact) -> the CNN's estimate, shared by the variants
    for variant in variants:
        model = engine.upright[variant.model]
        if model.input_hw not in small:
            small[model.input_hw] = model.model_input(tilted)
        key = (variant.model, variant.augment, variant.exact_views)
        if key not in estimates:
            estimates[key] = model.estimate(
                small[model.input_hw], variant.augment, variant.exact_views
            )
        estimate = estimates[key]
        vector, confidence, flag = estimate.vector, estimate.confidence, estimate.flipped_suspect
        abstained = False
        record = records[row_label(variant, condition)]
        if variant.refine:  # as the service does; lines from the full-size tilted image
            record["cnn"].append(sphere.angular_error_deg(vector, v))
            options = UprightOptions(variant.model, variant.augment, True, orientation)
            result = engine.estimate_upright(tilted, options, small[model.input_hw])
            vector, confidence, flag = result.vector, result.confidence, result.flipped_suspect
            abstained = result.abstained
        record["error"].append(sphere.angular_error_deg(vector, v))
        record["confidence"].append(np.nan if confidence is None else confidence)
        record["flag"].append(flag)
        record["rotated"].append(sphere.tilt_deg(vector) >= psi and not abstained)
        record["abstained"].append(abstained)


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
    curves = {}
    for label, r in results.items():
        if "confidence" not in r or " | " in label:
            continue
        points = [(t, share, reach) for t, share, reach in r["confidence"]["curve"] if share]
        thresholds = np.array([t for t, _, _ in points])
        curves[f"{label}: under 5"] = (thresholds, 100 * np.array([p[1] for p in points]))
        curves[f"{label}: reached"] = (thresholds, 100 * np.array([p[2] for p in points]))
    if curves:
        plots.line_chart(
            out / "upright_reliability.png",
            curves,
            (0, 1),
            (0, 100),
            "confidence threshold",
            "% under 5 deg above it / % of answers above it",
            "Reliability of the confidence",
        )


def _percent(value: float | None) -> str:
    return "     -" if value is None else f"{100 * value:5.1f}%"


def _share(value: float | None) -> str:
    return _percent(value).strip()


def format_table(results: dict) -> str:
    """The results as a fixed-width table, one row per variant (and condition); then per kind,
    per image, and the confidence bands."""
    width = max([28, *(len(label) for label in results)])
    head = (
        f"{'variant':<{width}} {'n':>5} {'<1':>6} {'<2':>6} {'<5':>6} {'<12':>6} "
        f"{'mean':>7} {'median':>7} {'inv':>6} {'maxcell':>8} {'flag':>6} {'<5ok':>6} {'invok':>6}"
        f" {'side':>6} {'updn':>6} {'rot':>6} {'abst':>6}"
    )
    lines = [head]
    for label, r in results.items():
        lines.append(
            f"{label:<{width}} {r['count']:>5} {_percent(r['under_1'])} {_percent(r['under_2'])} "
            f"{_percent(r['under_5'])} {_percent(r['under_12'])} {r['mean_deg']:>7.2f} "
            f"{r['median_deg']:>7.2f} {_percent(r['inverted'])} "
            f"{r['max_cell_median_deg'] or float('nan'):>8.2f} {_percent(r.get('flagged'))} "
            f"{_percent(r.get('under_5_unflagged'))} {_percent(r.get('inverted_unflagged'))} "
            f"{_percent(r['sideways'])} {_percent(r['upside_down'])} "
            f"{_percent(r.get('rotated'))} {_percent(r.get('abstained'))}"
        )
    lines.append(
        "flag: flipped_suspect set; <5ok: under 5 deg and not flagged; invok: inverted, not "
        "flagged; side: 60-120 deg off; updn: over 120 deg off; rot: /pipeline would rotate it "
        "(tilt >= psi, not abstained: on level inputs, rotated although level); abst: abstained"
    )
    for label, r in results.items():
        kinds = ", ".join(
            f"{kind} {100 * k['under_5']:.1f}% <5 (median {k['median_deg']:.2f}, n {k['count']})"
            for kind, k in r.get("by_kind", {}).items()
        )
        worse = r.get("worse_by_2deg")
        tail = f"; made >2 deg worse than the CNN: {100 * worse:.1f}%" if worse is not None else ""
        lines.append(f"  {label}: {kinds}{tail}")
    for label, r in results.items():
        for group, g in r.get("by_source", {}).items():
            lines.append(
                f"  {label} | {group}: n {g['count']}, <5 {_share(g['under_5'])}, side "
                f"{_share(g['sideways'])}, updn {_share(g['upside_down'])}, wrong axis unflagged "
                f"{_share(g['wrong_axis_unflagged'])}, rot {_share(g['rotated'])}, abst "
                f"{_share(g['abstained'])}; at {PUBLISHED_THRESHOLD:.2f}: "
                f"{_share(g['threshold_under_5'])} <5, reached by {_share(g['threshold_reach'])}"
            )
    images = sorted({name for r in results.values() for name in r.get("by_image", {})})
    if images:
        lines.append("share under 5 deg per image (columns: the variants above, in order)")
        for name in images:
            shares = [r.get("by_image", {}).get(name, {}).get("under_5") for r in results.values()]
            cells = " ".join("     -" if x is None else f"{100 * x:5.1f}%" for x in shares)
            lines.append(f"  {name[:40]:<40} {cells}")
    for label, r in results.items():
        if "confidence" not in r:
            continue
        bands = ", ".join(
            f"[{b['low']:.2f}, {b['high']:.2f}) {_percent(b['under_5']).strip()} of {b['count']}"
            for b in r["confidence"]["bands"]
        )
        t99, reach = r["confidence"]["threshold_99"], r["confidence"]["reach_99"]
        above = "none" if t99 is None else f"{t99:.2f} (reached by {100 * reach:.1f}%)"
        lines.append(f"  {label}: under 5 deg per confidence band {bands}; 99% from {above}")
    return "\n".join(lines)


def condition_name(text: str) -> str:
    """A ``--conditions`` value: a condition's name, or ``scene+capture``."""
    try:
        conditions.split_condition(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return text


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``eval-upright`` on the CLI."""
    p = sub.add_parser("eval-upright", help="upright accuracy on tilted copies of a folder")
    p.add_argument("--images", nargs="+", required=True, help="folders of upright panoramas")
    p.add_argument(
        "--split",
        choices=["all", "validation", "train", "selection", "held-out"],
        default="all",
        help="with a SOURCES.tsv in each folder: evaluate only that split (selection: the "
        "training split's selection fold; held-out: it and the training split's camera/ "
        "photos, which no model trained on)",
    )
    p.add_argument("--poses", type=int, default=112, help="poses (or level views) per image")
    p.add_argument(
        "--synthetic",
        type=int,
        default=0,
        help="synthetic scenes no model trained on, evaluated too (source type render)",
    )
    p.add_argument(
        "--tilts",
        choices=poses.TILT_PROTOCOLS,
        default="sphere",
        help="sphere: every orientation (the paper's); handheld: tilts of 3-30 deg; level: "
        "the panorama as it is, at a random yaw and mirror per view",
    )
    p.add_argument(
        "--orientation",
        choices=ORIENTATIONS,
        default=DEFAULT_ORIENTATION,
        help="the orientation prior of the refined variants (as the API's option)",
    )
    p.add_argument(
        "--psi",
        type=float,
        default=DEFAULT_THRESHOLD_DEG,
        help="the tilt from which /pipeline rotates (for the rotated share)",
    )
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
    p.add_argument(
        "--conditions",
        nargs="+",
        type=condition_name,
        default=["none"],
        help="capture conditions, each a row per variant: "
        f"{', '.join(conditions.CONDITIONS)}, or scene+capture (service.evaluation.conditions)",
    )
    p.add_argument("--models", default=str(DEFAULT_MODELS_DIR))
    p.add_argument("--axis-model", default=DEFAULT_AXIS_MODEL, help="AxisUp manifest name")
    p.add_argument(
        "--views-model",
        default=DEFAULT_VIEWS_MODEL,
        help="the views model's manifest name ('' for AxisUp alone)",
    )
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--out", default="eval-upright")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    results = evaluate(args)
    print(format_table(results))
    print(f"figures and JSON in {args.out}")
    return 0
