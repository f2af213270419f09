"""Holes only where the depth really jumps: the glTF mesh and the point cloud against the
synthetic rooms' exact geometry (which surface each ray hits, and where)."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry import pointcloud, sphere
from service.geometry.depth_edges import MAX_DEPTH_RATIO, depth_jumps, flying
from service.geometry.mesh import DEFAULT_COLUMNS, grid_depth, kept_triangles, mesh_arrays
from service.synthetic import describe, raycast


def surface_changes(surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether neighbours of the grid lie on two surfaces of the scene (across, columns
    wrapping; down): where they lie on one, the depth cannot jump."""
    return surface != np.roll(surface, -1, 1), surface[:-1] != surface[1:]


def ratios(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The depth ratio (far / near) of neighbours of the grid (across; down)."""
    pairs = ((depth, np.roll(depth, -1, 1)), (depth[:-1], depth[1:]))
    return tuple(np.maximum(a, b) / np.minimum(a, b) for a, b in pairs)


ROOMS = (4_000_300, 4_000_301, 4_000_302)


def room_grid(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A room's exact depth and surfaces at the default mesh's vertices (256 columns)."""
    hits = raycast.cast(describe(seed, "indoor"), 512)
    rows = DEFAULT_COLUMNS // 2
    depth = grid_depth(hits.depth, rows, DEFAULT_COLUMNS)[:, :-1]
    surface = grid_depth(hits.surface, rows, DEFAULT_COLUMNS)[:, :-1]
    return depth, surface


@pytest.fixture(scope="module")
def rooms() -> list[tuple[np.ndarray, np.ndarray]]:
    return [room_grid(seed) for seed in ROOMS]


def test_jumps_are_the_rooms_occlusions_not_its_grazing_floor(rooms):
    """Over three rooms: neighbours on two surfaces clearly apart (over 15%) are cut, but for
    a few where a surface seen edge-on joins them (a box's side between its front and the
    wall: a sheet the room has); neighbours on one surface, a floor or a wall seen at a
    grazing angle, are left whole, unlike the 8% rule the mesh had."""
    cut = occlusions = within = old_rule = 0
    for depth, surface in rooms:
        for jumps, change, ratio in zip(
            depth_jumps(depth), surface_changes(surface), ratios(depth), strict=True
        ):
            occlusion = change & (ratio > 1.15)
            cut, occlusions = cut + jumps[occlusion].sum(), occlusions + occlusion.sum()
            within += (jumps & ~change).sum()  # a cut within one surface: a false hole
            old_rule += ((ratio > MAX_DEPTH_RATIO) & ~change).sum()
    assert cut > 0.9 * occlusions
    assert old_rule > 200 and within < 0.15 * old_rule


def test_a_grazing_plane_stays_whole_and_a_step_is_cut():
    lat = np.radians(np.linspace(-80, -1, 80))
    floor = np.repeat((1.4 / -np.sin(lat))[:, None], 16, axis=1)  # 1.4 m below, to 80 m
    across, down = depth_jumps(floor)
    assert not across.any() and not down.any()
    floor[40:, 5:9] = 0.8  # a box standing on it, nearer than the floor behind
    across, down = depth_jumps(floor)
    assert down[39, 5:9].all() and across[40:, 4].all() and across[40:, 8].all()
    assert down.sum() == 4 and across.sum() == 2 * 40


def test_a_diagonal_outline_keeps_the_triangles_on_each_side():
    """Whole quads cut step by step round a diagonal edge; triangles follow it."""
    depth = np.full((33, 64), 4.0)
    rows, cols = np.mgrid[0:33, 0:64]
    depth[(cols - 16) > rows] = 2.0  # a near surface whose outline runs diagonally
    depth[:, 48:] = 4.0
    index = np.arange(33 * 64).reshape(33, 64)
    corners = np.stack(
        [index[:-1], np.roll(index, -1, 1)[:-1], np.roll(index, -1, 1)[1:], index[1:]], -1
    )
    across, down = depth_jumps(depth)
    triangles = kept_triangles(corners, across, down)
    spans = depth.ravel()[triangles]
    assert (spans.max(axis=1) <= MAX_DEPTH_RATIO * spans.min(axis=1)).all()  # none across
    whole_quads = (~across[:-1] & ~across[1:] & ~down & ~np.roll(down, -1, 1)).sum()
    assert len(triangles) > 2 * whole_quads + 20  # one triangle kept per quad on the diagonal


def test_the_default_mesh_of_a_room_is_whole_where_the_room_is(rooms):
    depth, surface = rooms[0]
    image_depth = np.repeat(np.repeat(depth, 2, 0), 2, 1).astype(np.float32)  # 256 x 512
    _, _, triangles = mesh_arrays(image_depth, DEFAULT_COLUMNS)
    quads = DEFAULT_COLUMNS * (DEFAULT_COLUMNS // 2)
    missing = 2 * quads - len(triangles)
    edges = sum(c.sum() for c in surface_changes(surface))
    assert missing < 2 * edges  # holes only along the outlines: at most a quad per edge


def test_points_floating_between_two_surfaces_are_left_out():
    depth = np.full((20, 40), 3.0, np.float32)
    depth[:, 20:] = 1.0
    depth[:, 19] = 2.0  # one column blurred half way across the step: flying
    depth[5, 5] = 0.5  # a thin thing in front: no flying point
    depth[:, 30:34] = 1.0 / np.linspace(1.0, 0.625, 4)  # a steep plane (w linear): no jump
    floating = flying(depth)
    assert floating[:, 19].all() and floating.sum() == 20
    colours = np.zeros((20, 40, 3), np.uint8)
    points, _ = pointcloud.coloured_points(depth, colours, np.eye(3))
    assert len(points) == 20 * 40 - 20
    d = sphere.equirect_directions(20, 40)[5, 5] * 0.5
    assert np.min(np.linalg.norm(points - d, axis=1)) < 1e-6  # the thin thing is kept
