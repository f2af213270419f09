"""ONNX Runtime sessions for the shipped models, created once and shared."""

from __future__ import annotations

from concurrent.futures import Executor

import numpy as np
import onnxruntime as ort

from service.inference.manifest import ModelManifest

MIN_SPLIT_BATCH = 4  # with a pool, a batch of at least this many images runs in two halves


def create_session(manifest: ModelManifest, threads: int = 0) -> ort.InferenceSession:
    """A CPU session for ``manifest.path``; ``threads`` = intra-op threads (0 = ORT default).

    Raises ``ValueError`` naming the file when it is missing, corrupt, or its input name does
    not match the manifest.
    """
    if not manifest.path.is_file():
        raise ValueError(f"model file not found: {manifest.path}")
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # Idle intra-op threads sleep instead of spinning: with concurrent requests on few cores a
    # spinning pool burns the CPU that the other requests need.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        session = ort.InferenceSession(
            str(manifest.path), sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # ORT raises its own exception types for unreadable graphs
        raise ValueError(f"model file {manifest.path} could not be loaded: {exc}") from exc
    names = [i.name for i in session.get_inputs()]
    if manifest.input.name not in names:
        raise ValueError(
            f"model file {manifest.path}: input '{manifest.input.name}' not in graph ({names})"
        )
    return session


def run_single_output(
    session: ort.InferenceSession,
    manifest: ModelManifest,
    batch: np.ndarray,
    pool: Executor | None = None,
) -> np.ndarray:
    """Run the session on a float32 NCHW batch and return the manifest's named output.

    With a ``pool``, a batch of at least ``MIN_SPLIT_BATCH`` images runs as two halves at once,
    the second on a thread of the pool (ONNX Runtime releases the GIL), joined in order: each
    image's output is computed on its own, so the result is the whole batch's
    (``tests/test_refine.py``).
    """
    output_name = manifest.output.get("name") or session.get_outputs()[0].name

    def run(part: np.ndarray) -> np.ndarray:
        return session.run([output_name], {manifest.input.name: part})[0]

    if pool is None or len(batch) < MIN_SPLIT_BATCH:
        return run(batch)
    half = len(batch) // 2
    second = pool.submit(run, batch[half:])
    return np.concatenate([run(batch[:half]), second.result()])
