"""Coloured point clouds of depth maps, as binary little-endian PLY (metres)."""

from __future__ import annotations

import numpy as np

from service.geometry import sphere
from service.geometry.depth_edges import flying


def coloured_points(
    depth: np.ndarray, rgb: np.ndarray, frame: np.ndarray, step: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) metres = depth * direction of every ``step``-th pixel with depth > 0,
    turned by the rotation ``frame`` (p -> frame @ p), and their colours (N, 3) from ``rgb``
    (H, W, 3) uint8. Points floating between two surfaces where the depth jumps
    (``depth_edges.flying``, among the pixels kept) are left out: no blur of points between a
    chair and the wall behind it."""
    directions = sphere.equirect_directions(*depth.shape)[::step, ::step] @ frame.T
    d = depth[::step, ::step]
    valid = (d > 0) & ~flying(d)
    return directions[valid] * d[valid][:, None], rgb[::step, ::step][valid]


def encode_ply(depth: np.ndarray, rgb: np.ndarray, frame: np.ndarray, step: int = 1) -> bytes:
    """PLY bytes of ``coloured_points`` (float32 x y z, uchar red green blue)."""
    points, colours = coloured_points(depth, rgb, frame, step)
    record = np.empty(len(points), dtype=[("p", "<f4", 3), ("c", "u1", 3)])
    record["p"] = points
    record["c"] = colours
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
