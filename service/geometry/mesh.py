"""A panorama and its depth as a textured mesh in a binary glTF 2.0 scene (``.glb``) that a 3D
engine, WebXR or a headset opens.

The mesh is a grid of ``rows`` x ``columns`` quads over the sphere (vertex rows from the
zenith to the nadir, columns around it, the seam's column doubled so that the texture does
not wrap across it), each vertex at the depth along its ray, the camera at the origin. Its
triangles leave out the edges where the depth really jumps (``depth_edges``: no sheet is
stretched between a chair and the wall behind it, while a floor or a ceiling seen at a
grazing angle stays whole), and a quad that a jump cuts off at one corner keeps the triangle
of its other three, so that an outline runs along the diagonals instead of stepping round
whole quads. The frame is glTF's
(+Y up, +Z forward, +X left: ours x forward, y left, z up map to glTF Z, X, Y, a proper
rotation), so depth in the gravity-aligned frame stands upright in the scene. The
panorama is the unlit base colour texture (JPEG, ``KHR_materials_unlit``), double-sided.
Units are the depth's: metres where it is metric. Written with pygltflib (MIT).
"""

from __future__ import annotations

import numpy as np
import pygltflib

from service.geometry import sphere
from service.geometry.depth_edges import depth_jumps
from service.io import codecs, pixels

DEFAULT_COLUMNS = 256  # quads around the sphere; rows are half as many
MAX_COLUMNS = 2048
TEXTURE_WIDTH = 2048  # the texture is at most this wide (area downscale)
TO_GLTF = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # ours -> glTF axes
UNLIT = "KHR_materials_unlit"


def grid_depth(depth: np.ndarray, rows: int, columns: int) -> np.ndarray:
    """The depth (H, W) at the ``(rows + 1) x (columns + 1)`` vertices of the grid (latitude
    from +90 down to -90 degrees, longitude from -180 to 180), nearest pixel: no depth is
    mixed across an edge."""
    height, width = depth.shape
    r = np.clip(np.round(np.linspace(-0.5, height - 0.5, rows + 1)).astype(int), 0, height - 1)
    c = np.round(np.linspace(-0.5, width - 0.5, columns + 1)).astype(int) % width
    return depth[np.ix_(r, c)]


def mesh_arrays(
    depth: np.ndarray, columns: int = DEFAULT_COLUMNS, to_gravity: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (N, 3) float32 in glTF's frame, texture coordinates (N, 2) float32, triangle
    indices (M, 3) uint32) of a depth map (H, 2H, 0 = invalid) on a grid of ``columns``
    quads around (module docstring); ``to_gravity``: the rotation from the depth's frame to
    the gravity-aligned one, applied to the positions (the texture stays the depth's)."""
    rows = max(1, columns // 2)
    d = grid_depth(depth, rows, columns)
    lat = np.linspace(np.pi / 2, -np.pi / 2, rows + 1)
    lon = np.linspace(-np.pi, np.pi, columns + 1)
    directions = sphere.lonlat_to_direction(*np.meshgrid(lon, lat))
    frame = TO_GLTF if to_gravity is None else TO_GLTF @ np.asarray(to_gravity, float)
    positions = (directions * d[..., None]) @ frame.T
    u, v = np.meshgrid(np.linspace(0.0, 1.0, columns + 1), np.linspace(0.0, 1.0, rows + 1))
    index = np.arange((rows + 1) * (columns + 1)).reshape(rows + 1, columns + 1)
    corners = np.stack([index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]], -1)
    triangles = kept_triangles(corners, *depth_jumps(d[:, :-1]))
    mask = np.zeros(index.size, bool)
    mask[triangles] = True
    used = np.flatnonzero(mask)  # the vertices of kept triangles, in order
    remap = np.cumsum(mask) - 1
    uv = np.stack([u, v], -1).reshape(-1, 2)
    return (
        positions.reshape(-1, 3)[used].astype(np.float32),
        uv[used].astype(np.float32),
        remap[triangles].astype(np.uint32),
    )


def kept_triangles(corners: np.ndarray, across: np.ndarray, down: np.ndarray) -> np.ndarray:
    """The triangles (M, 3) of quads whose ``corners`` (R, C, 4: top left, top right, bottom
    right, bottom left vertex indices) are cut by the jumps ``across`` (R + 1, C: the edge
    from each vertex to its right, columns wrapping) and ``down`` (R, C + 1 or C): a
    triangle is kept where none of its two sides along the grid is a jump; each quad is split
    along the diagonal that keeps more (top left to bottom right where both keep as many)."""
    columns = corners.shape[1]
    top, bottom = across[:-1], across[1:]
    left, right = down[:, :columns], down[:, np.r_[1:columns, 0]]
    # diagonal top left - bottom right: (0, 1, 2) needs top and right, (0, 2, 3) left, bottom
    first = np.stack([~top & ~right, ~left & ~bottom], -1)
    # diagonal top right - bottom left: (0, 1, 3) needs top and left, (1, 2, 3) right, bottom
    second = np.stack([~top & ~left, ~right & ~bottom], -1)
    use_second = second.sum(-1) > first.sum(-1)
    out = []
    for keep, chosen, order in (
        (first[..., 0], ~use_second, [0, 1, 2]),
        (first[..., 1], ~use_second, [0, 2, 3]),
        (second[..., 0], use_second, [0, 1, 3]),
        (second[..., 1], use_second, [1, 2, 3]),
    ):
        out.append(corners[keep & chosen][:, order])
    return np.concatenate(out)


def encode_glb(
    depth: np.ndarray,
    rgb: np.ndarray,
    columns: int = DEFAULT_COLUMNS,
    to_gravity: np.ndarray | None = None,
    quality: int = 90,
) -> bytes:
    """The ``.glb`` bytes of a depth map (H, 2H) and the panorama it belongs to (RGB, any 2:1
    size, the same frame), ``columns`` quads around (2 to ``MAX_COLUMNS``), turned by
    ``to_gravity`` (``mesh_arrays``). ``ValueError`` when no quad has valid depth."""
    if not 2 <= columns <= MAX_COLUMNS:
        raise ValueError(f"columns must be 2 to {MAX_COLUMNS}. Got {columns}.")
    positions, uv, triangles = mesh_arrays(depth, columns, to_gravity)
    if triangles.size == 0:
        raise ValueError("no valid depth to build a mesh of")
    rgb = pixels.to_rgb8(rgb)
    if rgb.shape[1] > TEXTURE_WIDTH:
        rgb = pixels.resize_image(rgb, (TEXTURE_WIDTH // 2, TEXTURE_WIDTH))
    texture = codecs.encode_image(rgb, ".jpg", quality)
    chunks = [positions.tobytes(), uv.tobytes(), triangles.tobytes(), texture]
    offsets = np.concatenate([[0], np.cumsum([_padded(len(c)) for c in chunks])])
    blob = b"".join(c + b"\0" * (_padded(len(c)) - len(c)) for c in chunks)
    views = [
        pygltflib.BufferView(buffer=0, byteOffset=int(o), byteLength=len(c), target=t)
        for o, c, t in zip(
            offsets[:-1],
            chunks,
            [pygltflib.ARRAY_BUFFER, pygltflib.ARRAY_BUFFER, pygltflib.ELEMENT_ARRAY_BUFFER, None],
            strict=True,
        )
    ]
    accessors = [
        pygltflib.Accessor(
            bufferView=0,
            componentType=pygltflib.FLOAT,
            count=len(positions),
            type=pygltflib.VEC3,
            min=positions.min(axis=0).tolist(),
            max=positions.max(axis=0).tolist(),
        ),
        pygltflib.Accessor(
            bufferView=1, componentType=pygltflib.FLOAT, count=len(uv), type=pygltflib.VEC2
        ),
        pygltflib.Accessor(
            bufferView=2,
            componentType=pygltflib.UNSIGNED_INT,
            count=triangles.size,
            type=pygltflib.SCALAR,
        ),
    ]
    primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(POSITION=0, TEXCOORD_0=1), indices=2, material=0
    )
    material = pygltflib.Material(
        name="panorama",
        doubleSided=True,
        pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorTexture=pygltflib.TextureInfo(index=0), metallicFactor=0.0
        ),
        extensions={UNLIT: {}},
    )
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(generator="upright360", version="2.0"),
        extensionsUsed=[UNLIT],
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0])],
        nodes=[pygltflib.Node(mesh=0, name="panorama")],
        meshes=[pygltflib.Mesh(primitives=[primitive])],
        materials=[material],
        textures=[pygltflib.Texture(sampler=0, source=0)],
        samplers=[pygltflib.Sampler(magFilter=pygltflib.LINEAR, minFilter=pygltflib.LINEAR)],
        images=[pygltflib.Image(bufferView=3, mimeType="image/jpeg")],
        accessors=accessors,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(blob)
    return b"".join(gltf.save_to_bytes())


def _padded(length: int) -> int:
    """``length`` rounded up to a multiple of 4 (glTF aligns every buffer view)."""
    return (length + 3) // 4 * 4
