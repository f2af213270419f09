"""Coloured point clouds of depth maps, as binary little-endian PLY (metres)."""

from __future__ import annotations

import numpy as np

from service.geometry import sphere


def encode_ply(depth: np.ndarray, rgb: np.ndarray, frame: np.ndarray, step: int = 1) -> bytes:
    """PLY bytes of the points depth * direction of every ``step``-th pixel with depth > 0,
    turned by the rotation ``frame`` (p -> frame @ p), coloured by ``rgb`` (H, W, 3) uint8."""
    directions = sphere.equirect_directions(*depth.shape)[::step, ::step] @ frame.T
    d = depth[::step, ::step]
    colours = rgb[::step, ::step]
    valid = d > 0
    record = np.empty(int(valid.sum()), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    record["p"] = directions[valid] * d[valid][:, None]
    record["c"] = colours[valid]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(record)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    return header.encode("ascii") + record.tobytes()


def point_frame(v: np.ndarray, depth_in_aligned_frame: bool, wanted: str) -> np.ndarray:
    """The rotation from the frame a depth map is in to the ``wanted`` one: ``camera`` (the
    input's frame) or ``gravity`` (aligned, z up). Camera-frame points p map to gravity-aligned
    Q(v) p; aligned-frame points to Q(v)^T p."""
    if wanted not in ("camera", "gravity"):
        raise ValueError(f"frame must be 'camera' or 'gravity'. Got {wanted!r}.")
    q = sphere.align_rotation(v)
    if depth_in_aligned_frame:
        return np.eye(3) if wanted == "gravity" else q.T
    return q if wanted == "gravity" else np.eye(3)
