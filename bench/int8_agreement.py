"""How closely the shipped int8 VectorUp follows the graph it quantises and the float model.

On ``--scenes`` tilted synthetic scenes (the scenes of ``tests/test_quantize.py``, seeds from
``--seed``), prints the angle between the answers of the fused int8 kernels (ONNX Runtime's
optimisations on, what the service runs) and of the graph's QDQ semantics in float
(optimisations off: the same on every CPU), then between the float model and the int8 copy
(the service's single-view estimate), and each one's median error against the truth.

    python -m bench.int8_agreement [--scenes 12] [--seed 4100000]
"""

from __future__ import annotations

import argparse

import numpy as np
import onnxruntime as ort

from tests.test_quantize import float_vs_int8, fused_vs_qdq_deg, tilted_scenes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--seed", type=int, default=4_100_000)
    args = parser.parse_args()
    scenes = tilted_scenes(args.scenes, args.seed)
    gaps = fused_vs_qdq_deg(scenes)
    print(
        f"fused int8 kernels vs QDQ semantics: median {np.median(gaps):.2f}, max {gaps.max():.2f}"
    )
    gaps, errors = float_vs_int8(scenes)
    print(f"float vs int8 model: median {np.median(gaps):.2f}, max {gaps.max():.2f} deg")
    print(
        f"median error against the truth: float {np.median(errors[:, 0]):.2f}, "
        f"int8 {np.median(errors[:, 1]):.2f} deg ({args.scenes} scenes, ort {ort.__version__})"
    )


if __name__ == "__main__":
    main()
