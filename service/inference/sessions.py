"""ONNX Runtime sessions for the shipped models, created once and shared, on the execution
providers the settings list (CPU by default)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
import onnxruntime as ort

from service.inference.manifest import ModelManifest

MIN_SPLIT_BATCH = 4  # with a pool, a batch of at least this many images runs in two halves
DEFAULT_PROVIDERS = ("CPUExecutionProvider",)
PROVIDER_ALIASES = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "tensorrt": "TensorrtExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
}
"""Short names a setting may use for ONNX Runtime's execution providers."""
GPU_PROVIDERS = {"CUDAExecutionProvider", "TensorrtExecutionProvider"}


@dataclass(frozen=True)
class Providers:
    """The execution providers sessions run on, in order of preference (names as in
    ``provider_names``), and each one's options by its ONNX Runtime name."""

    names: Sequence[str] = DEFAULT_PROVIDERS
    options: Mapping[str, Mapping[str, str]] = field(default_factory=dict)


CPU = Providers()
"""ONNX Runtime's CPU provider alone: the default."""


def provider_names(names: Sequence[str]) -> tuple[str, ...]:
    """ONNX Runtime's names of ``names`` (its own or ``PROVIDER_ALIASES``), in order;
    ``ValueError`` for an empty list or a provider this onnxruntime does not have, saying
    which it has."""
    if not names:
        raise ValueError("the execution provider list is empty")
    full = tuple(PROVIDER_ALIASES.get(name.lower(), name) for name in names)
    available = ort.get_available_providers()
    missing = [name for name in full if name not in available]
    if missing:
        raise ValueError(
            f"execution provider {', '.join(missing)} is not in this onnxruntime "
            f"{ort.__version__} (it has {', '.join(available)}); CUDA and TensorRT come with "
            "onnxruntime-gpu, OpenVINO with onnxruntime-openvino"
        )
    return full


def create_session(
    manifest: ModelManifest, threads: int = 0, providers: Providers = CPU
) -> ort.InferenceSession:
    """A session for ``manifest.path`` on ``providers``; ``threads`` = intra-op threads (0 =
    ORT default).

    Raises ``ValueError`` naming the file when it is missing, corrupt, its input name does not
    match the manifest, or a provider asked for could not run it.
    """
    if not manifest.path.is_file():
        raise ValueError(f"model file not found: {manifest.path}")
    names = provider_names(providers.names)
    if GPU_PROVIDERS & set(names) and hasattr(ort, "preload_dlls"):
        ort.preload_dlls()  # CUDA and cuDNN from the nvidia-* wheels, where pip put them
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # Idle intra-op threads sleep instead of spinning: with concurrent requests on few cores a
    # spinning pool burns the CPU that the other requests need.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    chosen = [(name, dict(providers.options.get(name, {}))) for name in names]
    try:
        session = ort.InferenceSession(str(manifest.path), sess_options=options, providers=chosen)
    except Exception as exc:  # ORT raises its own exception types for unreadable graphs
        raise ValueError(f"model file {manifest.path} could not be loaded: {exc}") from exc
    unused = [name for name in names if name not in session.get_providers()]
    if unused:
        raise ValueError(
            f"model file {manifest.path}: execution provider {', '.join(unused)} could not "
            f"run it (the session runs on {', '.join(session.get_providers())})"
        )
    inputs = [i.name for i in session.get_inputs()]
    if manifest.input.name not in inputs:
        raise ValueError(
            f"model file {manifest.path}: input '{manifest.input.name}' not in graph ({inputs})"
        )
    return session


def run_outputs(
    session: ort.InferenceSession,
    feeds: Mapping[str, np.ndarray],
    output_names: Sequence[str],
    pool: Executor | None = None,
) -> list[np.ndarray]:
    """Run the session on ``feeds`` (every input batched along its first axis) and return the
    named outputs.

    With a ``pool``, a batch of at least ``MIN_SPLIT_BATCH`` images runs as two halves at once,
    the second on a thread of the pool (ONNX Runtime releases the GIL), joined in order: each
    image's output is computed on its own, so the result is the whole batch's
    (``tests/test_refine.py``). A graph whose batch axis is a fixed size gets batches of that
    size, one after the other.
    """
    count = len(next(iter(feeds.values())))

    def run(part: slice) -> list[np.ndarray]:
        return session.run(list(output_names), {k: v[part] for k, v in feeds.items()})

    fixed = session.get_inputs()[0].shape[0]
    if isinstance(fixed, int) and 0 < fixed < count:
        parts = [run(slice(k, k + fixed)) for k in range(0, count, fixed)]
        return [np.concatenate(column) for column in zip(*parts, strict=True)]
    if pool is None or count < MIN_SPLIT_BATCH:
        return run(slice(None))
    half = count // 2
    second = pool.submit(run, slice(half, None))
    first = run(slice(None, half))
    return [np.concatenate(pair) for pair in zip(first, second.result(), strict=True)]


def run_single_output(
    session: ort.InferenceSession,
    manifest: ModelManifest,
    batch: np.ndarray,
    pool: Executor | None = None,
) -> np.ndarray:
    """Run the session on a float32 batch (the manifest's layout) and return the manifest's
    named output (``run_outputs``)."""
    output_name = manifest.output.get("name") or session.get_outputs()[0].name
    return run_outputs(session, {manifest.input.name: batch}, [output_name], pool)[0]
