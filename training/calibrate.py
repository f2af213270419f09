"""``upright360 calibrate-confidence``: fit ``models/confidence.json`` on training-side data.

The service's whole upright estimate (the engine, the shipped models, no calibration, under
the ``--orientation`` prior) runs on tilted poses of the training split's *selection fold*
(``datasets.selection_fold``) and of its ``camera/`` photos, which no model trained on, half
of them under a random capture condition (the camera rendering among them), and on synthetic
scenes the models never saw (seeds from 7,000,000).
The poses follow the prior's protocols (``--tilts``; by default the whole sphere for ``any``,
level and handheld in turn for ``upright``). The ``any`` tables are the file's top level,
another prior's its own section (``service.inference.calibration``); the rest of the file is
kept. Each answer's raw score and whether it is under 5 degrees feed one isotonic
fit per kind of answer (``UprightResult.kind``: ``refined``, ``line_free``), each value the
share of at least ``--min-count`` answers. The validation split is not used. It prints, per
kind, the count, the share under 5 degrees, the share flagged and the inverted answers
without the flag, and per source type (camera photos, HDRIs, renderings) the share under 5
degrees and the share under 5 degrees of the answers that the fitted tables give at least
the published threshold (``calibration.PUBLISHED_THRESHOLD``), with the share that reach it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.geometry import sphere
from service.inference.calibration import (
    DEFAULT_CALIBRATION,
    KINDS,
    PUBLISHED_THRESHOLD,
    isotonic,
)
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.pipeline.engine import Engine, UprightOptions
from training.upright_data import SelectionSamples

DEFAULT_TILTS = {"any": ("sphere",), "upright": ("level", "handheld")}
CALIBRATION_SCENES = 7_000_000  # first synthetic seed (training 1e6, quantize 6e6, eval-depth 4e6)


Answers = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def selection_samples(args: argparse.Namespace) -> SelectionSamples:
    """The samples the command fits its tables on, for its arguments ``args``."""
    return SelectionSamples.from_data(
        args.data,
        args.poses,
        args.condition_share,
        args.synthetic,
        CALIBRATION_SCENES,
        args.seed,
        tuple(args.tilts or DEFAULT_TILTS[args.orientation]),
    )


def answers(engine: Engine, samples: SelectionSamples, orientation: str) -> Answers:
    """Per kind of answer (``UprightResult.kind``), the engine's raw scores (its calibration
    off), angular errors (degrees), flags and source types on ``samples`` under the
    ``orientation`` prior."""
    engine.calibration = None  # the raw scores are what is being calibrated
    rows = {kind: [] for kind in KINDS}
    options = UprightOptions(orientation=orientation)
    for image, v, _, source in tqdm(samples, desc="calibration"):
        result = engine.estimate_upright(image, options)
        error = sphere.angular_error_deg(result.vector, v)
        rows[result.kind].append((result.confidence or 0.0, error, result.flipped_suspect, source))
    return {
        kind: (
            np.array([r[0] for r in found], float),
            np.array([r[1] for r in found], float),
            np.array([r[2] for r in found], bool),
            np.array([r[3] for r in found], str),
        )
        for kind, found in rows.items()
    }


def print_by_source(calibrated: list[tuple[float, float, str]]) -> None:
    """Per source type: the share under 5 degrees, and of the answers at or above the
    published threshold under the fitted tables, the share under 5 and the share reaching it
    (on the samples the tables were fitted on, so a check of the fit, not an evaluation)."""
    confidence, errors, sources = (np.array(x) for x in zip(*calibrated, strict=True))
    for source in sorted(set(sources.tolist())):
        inside = sources == source
        above = inside & (confidence >= PUBLISHED_THRESHOLD)
        share = f"{np.mean(errors[above] < 5):.1%}" if above.any() else "-"
        print(
            f"{source}: {inside.sum()} answers, {np.mean(errors[inside] < 5):.1%} under 5 deg; "
            f"at {PUBLISHED_THRESHOLD}: {share} under 5, reached by "
            f"{above.sum() / inside.sum():.1%}"
        )


def run(args: argparse.Namespace) -> int:
    """The ``calibrate-confidence`` command (arguments in ``service.cli.training``)."""
    models = Path(args.models or DEFAULT_MODELS_DIR)
    engine = Engine.load(models, with_depth=False)
    samples = selection_samples(args)
    records = answers(engine, samples, args.orientation)
    engine.close()
    tables = {
        "data": f"selection fold of {' '.join(args.data)}, {args.poses} poses each "
        f"({' and '.join(samples.tilts)} in turn, share {args.condition_share} under a capture "
        f"condition), {args.synthetic} synthetic scenes from seed {CALIBRATION_SCENES}, "
        f"orientation prior {args.orientation}",
        "seed": args.seed,
        "min_count": args.min_count,
    }
    calibrated = []  # (calibrated confidence, error, source type) of every answer
    for kind, (scores, errors, flags, sources) in records.items():
        knots, values = (
            isotonic(scores, errors < 5, args.min_count)
            if scores.size
            else (np.array([0.0]), np.array([0.0]))
        )
        tables[kind] = {"scores": knots.tolist(), "values": values.tolist(), "count": scores.size}
        calibrated += zip(np.interp(scores, knots, values), errors, sources, strict=True)
        if scores.size:
            print(
                f"{kind}: {scores.size} answers, {np.mean(errors < 5):.1%} under 5 deg, "
                f"{np.mean(flags):.1%} flagged, {np.sum((errors > 90) & ~flags)} inverted unflagged"
            )
    print_by_source(calibrated)
    out = Path(args.out or models / DEFAULT_CALIBRATION)
    whole = json.loads(out.read_text()) if out.is_file() else {}
    if args.orientation == "any":
        whole.update(tables)
    else:
        whole[args.orientation] = tables
    out.write_text(json.dumps(whole, indent=2) + "\n")
    print(f"wrote {out}")
    return 0
