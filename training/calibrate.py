"""``upright360 calibrate-confidence``: fit ``models/confidence.json`` on training-side data.

The service's whole upright estimate (the engine, the shipped models, no calibration, under
the ``--orientation`` prior) runs on tilted poses of the training split's *selection fold*
(``datasets.selection_fold``), half of them under a random capture condition (the camera
rendering among them), and on synthetic scenes the models never saw (seeds from 7,000,000).
The poses follow the prior's protocols (``--tilts``; by default the whole sphere for ``any``,
level and handheld in turn for ``upright``). The ``any`` tables are the file's top level,
another prior's its own section (``service.inference.calibration``); the rest of the file is
kept. Each answer's raw score and whether it is under 5 degrees feed one isotonic
fit per kind of answer (``UprightResult.kind``: ``refined``, ``line_free``), each value the
share of at least ``--min-count`` answers. The validation split is not used. It prints, per
kind, the count, the share under 5 degrees, the share flagged and the inverted answers
without the flag.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from service.geometry import sphere
from service.inference.calibration import DEFAULT_CALIBRATION, KINDS, isotonic
from service.inference.manifest import DEFAULT_MODELS_DIR
from service.pipeline.engine import Engine, UprightOptions
from training.upright_data import SelectionSamples

DEFAULT_TILTS = {"any": ("sphere",), "upright": ("level", "handheld")}
CALIBRATION_SCENES = 7_000_000  # first synthetic seed (training 1e6, quantize 6e6, eval-depth 4e6)


Answers = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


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
    off), angular errors (degrees) and flags on ``samples`` under the ``orientation`` prior."""
    engine.calibration = None  # the raw scores are what is being calibrated
    rows = {kind: [] for kind in KINDS}
    options = UprightOptions(orientation=orientation)
    for image, v, _ in tqdm(samples, desc="calibration"):
        result = engine.estimate_upright(image, options)
        error = sphere.angular_error_deg(result.vector, v)
        rows[result.kind].append((result.confidence or 0.0, error, result.flipped_suspect))
    return {
        kind: (
            np.array([r[0] for r in found], float),
            np.array([r[1] for r in found], float),
            np.array([r[2] for r in found], bool),
        )
        for kind, found in rows.items()
    }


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
    for kind, (scores, errors, flags) in records.items():
        knots, values = (
            isotonic(scores, errors < 5, args.min_count)
            if scores.size
            else (np.array([0.0]), np.array([0.0]))
        )
        tables[kind] = {"scores": knots.tolist(), "values": values.tolist(), "count": scores.size}
        if scores.size:
            print(
                f"{kind}: {scores.size} answers, {np.mean(errors < 5):.1%} under 5 deg, "
                f"{np.mean(flags):.1%} flagged, {np.sum((errors > 90) & ~flags)} inverted unflagged"
            )
    out = Path(args.out or models / DEFAULT_CALIBRATION)
    whole = json.loads(out.read_text()) if out.is_file() else {}
    if args.orientation == "any":
        whole.update(tables)
    else:
        whole[args.orientation] = tables
    out.write_text(json.dumps(whole, indent=2) + "\n")
    print(f"wrote {out}")
    return 0
