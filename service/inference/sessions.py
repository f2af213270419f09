"""ONNX Runtime sessions for the shipped models, created once and shared."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort

from service.inference.manifest import ModelManifest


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
    session: ort.InferenceSession, manifest: ModelManifest, batch: np.ndarray
) -> np.ndarray:
    """Run the session on a float32 NCHW batch and return the manifest's named output."""
    output_name = manifest.output.get("name") or session.get_outputs()[0].name
    return session.run([output_name], {manifest.input.name: batch})[0]
