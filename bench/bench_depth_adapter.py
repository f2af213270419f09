"""The depth adapters on oracle models, through /pipeline: exact depth back, up to one scale?

Three oracle ONNX graphs (``tests/oracle_models.py``) read the true distance from a
depth-coded panorama: a perspective one answering planar inverse depth with a scale in
[0.5, 2] and a shift of up to 20% of its range of its own in every view and 1% noise
(affine), a metric perspective one (planar depth in metres, 1% noise) and an
equirectangular affine one (inverse distance, one scale and shift, 1% noise). A real
``upright360 serve`` loads them beside the bundled model (``UPRIGHT360_DEPTH_MODELS``) with
its default settings otherwise (20 icosahedral views of 90 degrees, 384 pixels, blended at
2048 x 1024). Each of ``--rooms`` held-out synthetic rooms is tilted by a handheld amount
(3-30 degrees, ``poses.handheld_poses``), depth-coded, sent as PNG to ``/pipeline`` with its
true up vector (``upright=``) and its true camera height, and its depth compared with the
tilted room's true depth: Abs Rel after one scale per panorama (median scaling), after one
scale for all rooms, and as it came (metres: the metric model's own scale, or the floor's).
For the perspective models, the depth kept in the views' frame (``derotate=false``) gives
the seams: gradients of log depth within a pixel of a view's border against inside the
views, where the truth is smooth (``depth_metrics.seam_ratios``).

    python -m bench.bench_depth_adapter [--rooms 20] [--height 512] [--first-seed 4000000]
"""

from __future__ import annotations

import argparse
import base64
import json
import tempfile
from pathlib import Path

import httpx
import numpy as np

from service.api.settings import Settings
from service.evaluation import poses
from service.evaluation.depth_metrics import global_scale, image_metrics, seam_ratios
from service.geometry import resample, sphere, view_sets
from service.inference.manifest import load_manifest
from service.io import codecs
from service.pipeline.panorama_depth import load_depth_model
from service.synthetic import generate
from tests.oracle_models import encode_depth, oracle_model
from tests.server import ROOT, running_server

ORACLES = {
    "oracle-perspective-affine": ("perspective", True),
    "oracle-perspective-metric": ("perspective", False),
    "oracle-panorama-affine": ("equirectangular", True),
}
POSE_SEED = 11


def pipeline_depth(
    http: httpx.Client, url: str, png: bytes, params: dict[str, object]
) -> tuple[np.ndarray, dict]:
    """The depth of a /pipeline answer (decoded EXR) and its JSON."""
    response = http.post(f"{url}/pipeline", files={"image": ("room.png", png)}, params=params)
    answer = response.raise_for_status().json()
    depth = codecs.decode_depth_exr(base64.b64decode(answer["depth"]["data"]))
    return depth, answer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=20)
    parser.add_argument("--height", type=int, default=512)
    parser.add_argument("--first-seed", type=int, default=4_000_000)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="upright360-oracles-"))
    manifests = {
        name: oracle_model(folder, name, projection, affine)
        for name, (projection, affine) in ORACLES.items()
    }
    settings = Settings()
    borders = {}
    for name, path in manifests.items():
        model = load_depth_model(load_manifest(path), perspective=settings.perspective())
        if hasattr(model, "view_set"):
            hw = (args.height, 2 * args.height)
            borders[name] = view_sets.view_borders(model.view_set, hw)
    env = {
        "UPRIGHT360_MODELS_DIR": str(ROOT / "models"),
        "UPRIGHT360_DEPTH_MODELS": json.dumps([str(p) for p in manifests.values()]),
        "UPRIGHT360_EXR_MANTISSA_BITS": "23",
    }
    vectors = poses.handheld_poses(args.rooms, 1, POSE_SEED)[0]
    rows: dict[str, list[dict]] = {name: [] for name in manifests}
    preds: dict[str, list[np.ndarray]] = {name: [] for name in manifests}
    truths = []
    with running_server(env, timeout_s=180) as (url, _), httpx.Client(timeout=300) as http:
        for k in range(args.rooms):
            scene = generate(args.first_seed + k, height=args.height, kind="indoor")
            v = vectors[k]
            truth = resample.rotate_depth(scene.depth, sphere.align_rotation(v).T)
            truths.append(truth)
            png = codecs.encode_image(encode_depth(truth), ".png")
            base = {"upright": ",".join(f"{x:.9f}" for x in v)}
            base["camera_height_m"] = float(scene.scene.camera[2])
            for name in manifests:
                depth, answer = pipeline_depth(http, url, png, {**base, "depth_model": name})
                metrics = image_metrics(depth, truth)
                row = {
                    "abs_rel": metrics["abs_rel"],
                    "abs_rel_unscaled": metrics["abs_rel_unscaled"],
                    "scale_source": answer["scale_source"],
                    "shift_source": (answer["depth_alignment"] or {}).get("shift_source"),
                    "tilt_deg": answer["tilt_deg"],
                    "applied": answer["applied"],
                }
                preds[name].append(depth)
                if name in borders:
                    kept, answer = pipeline_depth(
                        http, url, png, {**base, "depth_model": name, "derotate": "false"}
                    )
                    frame_truth = scene.depth if answer["applied"] else truth
                    row["seams"] = seam_ratios(kept, frame_truth, *borders[name])
                rows[name].append(row)
    print(
        f"{args.rooms} synthetic rooms (seeds {args.first_seed}-{args.first_seed + args.rooms - 1}"
        f", {2 * args.height}x{args.height}), handheld tilts "
        f"{min(r['tilt_deg'] for r in rows[next(iter(rows))]):.1f}-"
        f"{max(r['tilt_deg'] for r in rows[next(iter(rows))]):.1f} deg, through /pipeline"
    )
    for name, found in rows.items():
        factor = global_scale(np.stack(preds[name]), np.stack(truths))
        one_scale = np.mean(
            [
                image_metrics(p * np.float32(factor), t, median_scaling=False)["abs_rel"]
                for p, t in zip(preds[name], truths, strict=True)
            ]
        )
        line = (
            f"{name}: Abs Rel {np.mean([r['abs_rel'] for r in found]):.4f} (one scale per "
            f"panorama; worst {max(r['abs_rel'] for r in found):.4f}), {one_scale:.4f} (one "
            f"scale for all, x{factor:.4f}), {np.mean([r['abs_rel_unscaled'] for r in found]):.4f}"
            f" as it came; scale from {sorted({r['scale_source'] for r in found})}, shift from "
            f"{sorted({str(r['shift_source']) for r in found})}; rotated in "
            f"{sum(r['applied'] for r in found)}/{len(found)}"
        )
        print(line)
        if "seams" in found[0]:
            seams = {key: [r["seams"][key] for r in found] for key in found[0]["seams"]}
            print(
                f"  seams: gradient of log depth across view borders / inside the views: "
                f"{np.mean(seams['depth']):.3f} (worst {max(seams['depth']):.3f}); over the "
                f"truth's own ratio {np.mean(seams['relative']):.3f} (worst "
                f"{max(seams['relative']):.3f}); of the error {np.mean(seams['error']):.3f} "
                f"(worst {max(seams['error']):.3f})"
            )


if __name__ == "__main__":
    main()
